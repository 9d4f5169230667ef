"""The laws of A3 (``teleop_asp.reference.baselines.rbfnn``) against known answers: the
cases of ``crates/teleop-core/tests/baselines/rbfnn.rs`` that are about the maths."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from teleop_asp import Scenario
from teleop_asp.reference.baselines import rbfnn
from teleop_asp.reference.controllers import friction

DT = 1e-3
PAPER = Scenario().a3
CENTRES = np.array(PAPER.centres)
LAW = {k: getattr(PAPER, k) for k in ("lambda_", "k_v", "gamma_n", "width", "d_d", "c_d", "g_d")}


def law(w: np.ndarray, *state: float, **change: Any) -> rbfnn.LawTerms:
    return rbfnn.lewis_law(w, *state, centres=CENTRES, **(LAW | change))


def test_sign_is_zero_at_zero() -> None:
    assert rbfnn.sgn(0.0) == 0.0
    assert rbfnn.sgn(-0.0) == 0.0
    assert rbfnn.sgn(math.nan) == 0.0
    assert rbfnn.sgn(1e-300) == 1.0
    assert rbfnn.sgn(-3.0) == -1.0


def test_gaussians_match_known_values() -> None:
    # At z = 0: ‖c_j‖² = 5 c_j², h_j = exp(−125 c_j²).
    h = rbfnn.gaussians(np.zeros(5), CENTRES, 0.2)
    want = [math.exp(-x) for x in (2.8125, 1.25, 0.3125, 0.0, 0.3125, 1.25, 2.8125)]
    np.testing.assert_allclose(h, want, atol=1e-15)
    h = rbfnn.gaussians(np.full(5, 0.15), CENTRES, 0.2)
    assert h[6] == pytest.approx(1.0, abs=1e-15)
    assert h[5] == pytest.approx(math.exp(-0.3125), abs=1e-15)
    h = rbfnn.gaussians(np.array([0.0, 0.5, 0.0, 0.0, 0.0]), CENTRES, 0.2)
    assert h.max() <= math.exp(-((0.35 / 0.2) ** 2)) + 1e-15


def test_filtered_difference_has_the_first_order_step_and_ramp_responses() -> None:
    tau = 1.0 / 200.0
    a = tau / (tau + DT)
    v, prev = 0.0, 0.0
    for k in range(1, 201):
        v, prev = rbfnn.filtered_difference(v, prev, 2.0 * DT * k, 200.0, DT), 2.0 * DT * k
        assert v == pytest.approx(2.0 * (1.0 - a**k), abs=1e-12)
    v0 = rbfnn.filtered_difference(0.0, 0.0, 1.0, 200.0, DT)
    assert v0 == pytest.approx(1.0 / (tau + DT), abs=1e-12)
    assert rbfnn.filtered_difference(v0, 1.0, 1.0, 200.0, DT) == pytest.approx(a * v0, abs=1e-12)


def test_observer_recovers_a_constant_disturbance_exactly_in_steady_state() -> None:
    m, vv, vc = 5e-3, -1.5e-3, 1e-3
    v, t = 0.3, 0.02
    z = est = 0.0
    for _ in range(2000):
        z, est = rbfnn.external_torque(z, t, v, 200.0, m, vv, vc, 1e-3, DT)
    assert est == pytest.approx(friction(vv, vc, v, 1e-3) - t, abs=1e-14)
    acc, t, z = 4.0, -0.01, 0.0
    for k in range(2000):
        z, est = rbfnn.external_torque(z, t, acc * DT * k, 200.0, m, 0.0, 0.0, 1e-3, DT)
    assert est == pytest.approx(m * acc - t, abs=1e-12)
    z = 0.0
    for _ in range(5):
        z, est = rbfnn.external_torque(z, -1.0, 0.0, 200.0, m, 0.0, 0.0, 1e-3, DT)
    assert est == pytest.approx(1.0 - 1.2**-5, abs=1e-12)


def test_law_matches_a_hand_computation() -> None:
    q, qd, q_d, qd_d, qdd_d = 0.1, 0.2, 0.13, 0.1, 0.3
    w = np.zeros(7)
    t = law(w, q, qd, q_d, qd_d, qdd_d)
    e, ed = 0.03, -0.1
    r = ed + 5.0 * e
    assert t.r == pytest.approx(r, abs=1e-15)
    assert t.network == 0.0
    nominal = 1.8 * (qdd_d + 5.0 * ed) + 19.6 * math.cos(q)
    assert t.nominal == pytest.approx(nominal, abs=1e-14)
    assert t.feedback == pytest.approx(50.0 * r, abs=1e-14)
    assert t.robust == 0.3
    assert t.raw == pytest.approx(nominal + 50.0 * r + 0.3, abs=1e-13)
    h = rbfnn.gaussians(np.array([e, ed, q_d, qd_d, qdd_d]), CENTRES, 0.2)
    np.testing.assert_allclose(t.h, h, rtol=1e-14)
    w = rbfnn.weight_update(w, t.h, t.r, 2.5, 0.01, DT)
    np.testing.assert_allclose(w, DT * 2.5 * h * r, atol=1e-18)
    assert law(w, q, qd, q_d, qd_d, qdd_d).network == pytest.approx(float(w @ h), abs=1e-18)


def test_e_modification_converges_to_h_sgn_r_over_kappa() -> None:
    q_d = -0.01
    t = law(np.zeros(7), 0.0, 0.0, q_d, 0.0, 0.0)
    rho = DT * 100.0 * 1.0 * abs(t.r)
    w = np.zeros(7)
    for k in range(1, 3001):
        w = rbfnn.weight_update(w, t.h, t.r, 100.0, 1.0, DT)
        if k in (10, 100, 3000):
            want = -t.h * (1.0 - (1.0 - rho) ** k)
            np.testing.assert_allclose(w, want, atol=1e-12 * max(t.h.min(), 1e-3))
    # The printed gains: ‖Ŵ‖ stays below ‖h‖/κ.
    w = np.zeros(7)
    for _ in range(20_000):
        w = rbfnn.weight_update(w, t.h, t.r, 2.5, 0.01, DT)
        assert math.sqrt(w @ w) <= math.sqrt(t.h @ t.h) / 0.01


def test_feedback_and_robust_terms_are_dissipative_in_r() -> None:
    for i in range(-20, 21):
        t = law(np.zeros(7), 0.0, 0.0, 0.01 * i, 0.0, 0.0, d_d=0.0, c_d=0.0, g_d=0.0)
        assert t.raw * t.r >= 50.0 * t.r * t.r
        assert t.raw * t.r == pytest.approx(50.0 * t.r**2 + 0.3 * abs(t.r), abs=1e-12)


def test_printed_nominal_model_and_gain_saturate_the_torque() -> None:
    assert law(np.zeros(7), 0.0, 0.0, 0.0, 0.0, 0.0).nominal == 19.6
    t = law(np.zeros(7), 0.0, -0.004, 0.0, 0.0, 0.0, d_d=0.0, g_d=0.0)
    assert t.raw == pytest.approx(0.5, abs=1e-12)
    assert law(np.zeros(7), 0.0, 0.0, 0.0, 0.0, 1.0, g_d=0.0).nominal == pytest.approx(1.8)


def test_the_admittance_is_the_master_model_pushed_by_the_torques() -> None:
    q_d, qd_d, qdd_d = rbfnn.admittance(0.01, 0.0, 0.0, 0.05, 0.8, 5e-3, 0.0, DT)
    assert qdd_d == pytest.approx(-8.0, abs=1e-12)
    assert qd_d == pytest.approx(-8.0 * DT, abs=1e-15)
    assert q_d == pytest.approx(0.01 - 8.0 * DT * DT, abs=1e-15)
    # Damping alone brings a moving reference to rest.
    q_d, qd_d = 0.0, 1.0
    for _ in range(5000):
        q_d, qd_d, _ = rbfnn.admittance(q_d, qd_d, 0.0, 0.0, 0.8, 5e-3, 0.02, DT)
    assert abs(qd_d) < 1e-6
    assert q_d == pytest.approx(5e-3 / 0.02, rel=0.01)
