"""The laws of baseline A2 (``teleop_asp.reference.baselines.cdob``, and the low-pass and
disturbance observer of ``...baselines.filters``) against known answers, the cases of
``crates/teleop-core/tests/baselines/cdob.rs`` that are about the maths, and the CDOB
taking the delay out of a networked loop and of a free motion (the two sides composed
from the laws as ``tests/test_baselines_twin.py`` composes them)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from teleop_asp import Scenario
from teleop_asp.reference.baselines import cdob, filters
from teleop_asp.reference.controllers import friction
from test_baselines_twin import Model, Plain, cdob_master, cdob_slave

DT = 1e-3


def test_low_pass_step_response_is_the_backward_euler_geometric_sequence() -> None:
    g, y = 25.0, 0.0
    for k in range(1, 401):
        y = filters.low_pass(y, 1.0, g, DT)
        assert y == pytest.approx(1.0 - (1.0 + g * DT) ** -k, abs=1e-14)
    assert abs(y - 1.0) < 6e-5
    # Element by element on arrays.
    np.testing.assert_array_equal(
        filters.low_pass(np.zeros(2), np.array([1.0, -2.0]), g, DT),
        [filters.low_pass(0.0, 1.0, g, DT), filters.low_pass(0.0, -2.0, g, DT)],
    )


def test_pseudo_derivative_of_a_ramp() -> None:
    g, r = 200.0, 0.3
    a = 1.0 + g * DT
    q, v = 0.0, 0.0
    for k in range(1, 50):
        y = r * k * DT
        q, v = cdob.pseudo_derivative(q, v, y, g, DT)
        assert q == y
        assert v == pytest.approx(r * (1.0 - a**-k), abs=1e-13)


def test_dob_recovers_a_constant_disturbance_exactly_in_steady_state() -> None:
    j, d, g = 5e-3, 0.03, 25.0
    z = v = torque = 0.0
    for _ in range(2000):
        z, torque = filters.disturbance_observer(z, torque, v, 0.0, g, j, DT)
        v += DT * (torque - d) / j
    assert torque == pytest.approx(d, abs=1e-14)
    # The type-0 velocity error of a DOB-held joint, −d(1 + g dt)/(J_n g) at backward Euler.
    assert v == pytest.approx(-d * (1.0 + g * DT) / (j * g), rel=1e-12)


def test_rtob_removes_the_modelled_friction_and_returns_the_external_torque() -> None:
    j, vv, vc, eps = 4e-3, -1.2e-3, 0.8e-3, 1e-3
    v, t_ext = 0.2, 0.05
    t_f = friction(vv, vc, v, eps)
    z = np.zeros(2)
    for _ in range(3000):
        z, dis, reac = cdob.acceleration_observers(
            z, t_ext + t_f, v, 25.0, 50.0, j, vv, vc, eps, DT
        )
    assert reac == pytest.approx(t_ext, abs=1e-13)
    assert dis == pytest.approx(t_ext + t_f, abs=1e-13)


def test_the_modes_of_the_four_channel_law() -> None:
    assert cdob.gain_scale("acceleration", 5e-3) == 1.0
    assert cdob.gain_scale("torque", 5e-3) == 200.0
    assert cdob.position_mode(0.01, 0.02, 0.5, 5.0, 2.0) == pytest.approx(0.21, abs=1e-15)
    assert cdob.force_mode(0.05, 0.01, 0.8, 5e-3) == pytest.approx(6.4, abs=1e-12)
    assert cdob.acceleration_torque(10.0, 0.01, 4e-3) == pytest.approx(0.05, abs=1e-16)


def test_cdob_removes_a_constant_lag_exactly_in_steady_state() -> None:
    r, lag = 0.4, 80
    xv, d = np.array([0.1, r]), np.zeros(2)
    for _ in range(1000):
        xv = cdob.virtual_slave(xv, 0.0, DT)
        assert xv[1] == r
        d, x_tilde = cdob.cdob_correct(d, xv, xv - [r * lag * DT, 0.0], 25.0, DT)
    assert d[0] == pytest.approx(r * lag * DT, abs=1e-12)
    np.testing.assert_allclose(x_tilde, xv, atol=1e-12)
    assert abs(d[1]) < 1e-15


def _networked_step(g_c: float | None, t1: int, t2: int) -> tuple[float, float]:
    """A PD loop around ``ẍ = u`` behind ``t1`` ticks forward, ``t2`` back, closed on the
    CDOB's estimate (``None``: on the delayed state). Returns the worst deviation from the
    undelayed loop delayed by ``t1``, and the final position."""
    k_p, k_v = 100.0, 20.0
    fwd: deque[float] = deque([0.0] * t1)
    back: deque[np.ndarray] = deque([np.zeros(2)] * t2)
    xv, d, a = np.zeros(2), np.zeros(2), 0.0
    x = v = xi = vi = 0.0
    ideal: list[float] = []
    worst = 0.0
    for k in range(3000):
        x_rx = back[0]
        xv = cdob.virtual_slave(xv, a, DT)
        if g_c is None:
            qt, vt = x_rx
        else:
            d, (qt, vt) = cdob.cdob_correct(d, xv, x_rx, g_c, DT)
        a = k_p * (1.0 - qt) - k_v * vt
        fwd.append(a)
        v += DT * fwd.popleft()
        x += DT * v
        back.append(np.array([x, v]))
        back.popleft()
        vi += DT * (k_p * (1.0 - xi) - k_v * vi)
        xi += DT * vi
        ideal.append(xi)
        worst = max(worst, abs(x - (ideal[k - t1] if k >= t1 else 0.0)))
    return worst, x


def test_cdob_takes_the_delay_out_of_a_networked_loop() -> None:
    dev, x = _networked_step(None, 50, 50)
    assert dev > 1e3 and abs(x) > 1e3
    dev, x = _networked_step(25.0, 50, 50)
    assert dev < 0.16 and abs(x - 1.0) < 0.02
    dev, _ = _networked_step(1000.0, 50, 50)
    assert dev < 4e-3
    dev, _ = _networked_step(1e5, 50, 50)
    assert dev < 1e-4


def _free_motion(table: object, lag: int) -> float:
    """3 s of free motion on frictionless exact joints (``M = 5e-3``), the operator
    ``K_h = 0.5``, ``B_h = 0.02`` on a 0 → 0.2 rad cosine move, packets ``lag`` ticks late
    each way; the sides' models are the paper's (the slave's 20 % low). Returns the worst
    ``|q_s − q_m(t − lag)|``."""
    c = Plain(
        1e-3,
        0.5,
        5.0,
        0.8,
        Model(5e-3, -1.5e-3, 1e-3, 0.5),
        Model(4e-3, -1.2e-3, 0.8e-3, 0.5),
        table,
    )
    master, slave = cdob_master(c), cdob_slave(c)
    next(master)
    next(slave)
    to_s: deque[SimpleNamespace] = deque()
    to_m: deque[SimpleNamespace] = deque()
    held_m = held_s = None
    qm = vm = qs = vs = 0.0
    hist: list[float] = []
    worst = 0.0
    for k in range(3000):
        t = k * DT
        q_i = 0.1 * (1.0 - math.cos(math.pi * min(t, 2.0) / 2.0))
        v_i = 0.05 * math.pi * math.sin(math.pi * t / 2.0) if t < 2.0 else 0.0
        held_m = to_m.popleft() if len(to_m) > lag else held_m
        tm = master.send((qm, held_m))
        to_s.append(SimpleNamespace(**tm.packet))
        held_s = to_s.popleft() if len(to_s) > lag else held_s
        ts = slave.send((qs, held_s))
        to_m.append(SimpleNamespace(**ts.packet))
        hist.append(qm)
        for _ in range(10):
            h = DT / 10
            vm += h * (tm.torque + 0.5 * (q_i - qm) + 0.02 * (v_i - vm)) / 5e-3
            qm += h * vm
            vs += h * ts.torque / 5e-3
            qs += h * vs
        worst = max(worst, abs(qs - (hist[-1 - lag] if len(hist) > lag else 0.0)))
    assert abs(qm - 0.2) < 0.05
    return worst


def test_free_motion_tracks_and_the_cdob_holds_it_under_delay() -> None:
    paper = Scenario().a2
    # Measured 8.7e-3 rad with a one-tick link: the master's DOB passes the operator's
    # torque above g_d, so the master leads, and K_p/K_v = 0.1 s⁻¹ closes the gap slowly.
    assert _free_motion(paper, 0) < 0.010
    # 100 ms each way: measured 0.0127 rad with the CDOB, 0.0276 without.
    assert _free_motion(paper, 100) < 0.014
    assert _free_motion(replace(paper, cdob=False), 100) > 0.025
