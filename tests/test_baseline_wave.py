"""The wave-variable laws (``teleop_asp.reference.baselines.wave``) and the joint observer
they share with TDPA (``...baselines.filters``) against known answers: the cases of
``crates/teleop-core/src/control/filters.rs`` and ``crates/teleop-core/tests/baselines/wave.rs``
that are about the maths."""

from __future__ import annotations

import math
import random
from collections import deque

import numpy as np
import pytest

from teleop_asp.reference.baselines import filters, wave

DT = 1e-3


def test_observer_gains_put_a_triple_pole_at_exp_minus_bandwidth_dt() -> None:
    m, w = 4e-3, 80.0
    gains = filters.observer_gains(w, m, DT)
    A = np.array([[1.0, DT, DT * DT / (2 * m)], [0.0, 1.0, DT / m], [0.0, 0.0, 1.0]])
    C = np.array([[1.0, 0.0, 0.0]])
    F = (np.eye(3) - gains[:, None] @ C) @ A
    p = math.exp(-w * DT)
    np.testing.assert_allclose(np.poly(F), np.poly([p, p, p]), atol=1e-12)


def test_observer_recovers_a_constant_disturbance_exactly() -> None:
    m, d, u = 5e-3, 0.03, -0.01
    gains = filters.observer_gains(80.0, m, DT)
    q, qd = 0.1, 0.0
    x = np.array([q, 0.0, 0.0])
    for _ in range(2000):
        x = filters.joint_observer_predict(x, u, m, 0.0, 0.0, 1e-3, DT)
        a = (u + d) / m
        q += DT * qd + 0.5 * DT * DT * a
        qd += DT * a
        x = filters.joint_observer_update(x, q, gains)
    assert x[2] == pytest.approx(d, abs=1e-9)
    assert x[1] == pytest.approx(qd, rel=1e-9)
    assert x[0] == pytest.approx(q, rel=1e-12)


@pytest.mark.parametrize(("b", "qd", "v"), [(0.1, 0.3, -0.2), (2.0, -1.0, 0.7), (0.01, 0.0, 0.05)])
def test_the_master_end_satisfies_the_power_identity(b: float, qd: float, v: float) -> None:
    tau, u = wave.wave_master_force(b, qd, v)
    assert qd * tau == pytest.approx(0.5 * (u * u - v * v), abs=1e-12)
    assert v == pytest.approx((b * qd - tau) / math.sqrt(2 * b), abs=1e-12)


def test_the_slave_end_is_the_servo_at_the_decoded_reference() -> None:
    for b, u, q_sd, q, qd in [(0.1, 0.2, 0.3, 0.25, 0.1), (1.0, -0.5, 0.0, 0.1, -2.0)]:
        tau, qd_sd, v = wave.wave_decode_slave(b, 0.5, 5.0, u, q_sd, q, qd)
        assert qd_sd * tau == pytest.approx(0.5 * (u * u - v * v), abs=1e-12)
        assert tau == pytest.approx(5.0 * (qd_sd - qd) + 0.5 * (q_sd - q), abs=1e-12)


def test_a_static_contact_force_crosses_unchanged() -> None:
    b, e = 0.1, 0.08
    u = 0.5 * e / math.sqrt(2 * b)
    tau_s, qd_sd, v = wave.wave_decode_slave(b, 0.5, 5.0, u, 0.3 + e, 0.3, 0.0)
    assert tau_s == pytest.approx(0.04, abs=1e-15)
    assert abs(qd_sd) < 1e-15
    tau_m, u_m = wave.wave_master_force(b, 0.0, v)
    assert tau_m == pytest.approx(tau_s, abs=1e-15)
    assert u_m == pytest.approx(u, abs=1e-15)


def test_the_master_sends_the_wave_integral_its_position_implies() -> None:
    # At rest (q̇ = 0, τ = 0 throughout) a displaced master implies b Δq/√(2b) of wave.
    assert wave.master_wave_integral(0.1, 0.25, 0.05, 0.0) == pytest.approx(
        0.1 * 0.2 / math.sqrt(0.2), abs=1e-15
    )
    # Whatever the motion, u = (b q̇ + τ)/√(2b) integrates to it.
    b, q, q0, impulse, total = 0.2, 0.0, 0.0, 0.0, 0.0
    rng = random.Random(1)
    for _ in range(500):
        qd, v = rng.uniform(-1, 1), rng.uniform(-1, 1)
        tau, u = wave.wave_master_force(b, qd, v)
        q += qd * DT
        impulse += tau * DT
        total += u * DT
    assert wave.master_wave_integral(b, q, q0, impulse) == pytest.approx(total, abs=1e-12)


def test_the_sender_sums_the_wave_and_its_energy() -> None:
    sent = np.zeros(2)
    for w in (0.5, -1.0, 2.0):
        sent = wave.send(sent, w, DT)
    np.testing.assert_allclose(sent, [1.5 * DT, 0.5 * 5.25 * DT], rtol=1e-15)


def _receive(
    r: np.ndarray, x: float, w_int: float = 0.0, energy: float = 0.0, **kw: object
) -> tuple[np.ndarray, float]:
    s = {"cutoff": 0.0, "drift_gain": 0.0, "energy_limit": False} | kw
    return wave.receive(r, x, w_int, energy, dt=DT, **s)


def test_the_wave_filter_has_the_backward_euler_step_response() -> None:
    wc = 30.0
    r = np.zeros(3)
    g = 1.0 / (1.0 + wc * DT)
    for k in range(1, 201):
        r, out = _receive(r, 1.0, cutoff=wc)
        assert out == pytest.approx(1.0 - g**k, abs=1e-12)


def test_the_wave_filter_never_adds_energy() -> None:
    r = np.zeros(3)
    rng = random.Random(3)
    e_in = e_out = 0.0
    for _ in range(5000):
        w = rng.uniform(-1.0, 1.0)
        r, out = _receive(r, w, cutoff=30.0)
        e_in += w * w
        e_out += out * out
        assert e_out <= e_in
    assert e_out < 0.1 * e_in


def _scales(window: int, send_times: list[float]) -> list[float]:
    held: deque[float] = deque(maxlen=window + 1)
    out = []
    for s in send_times:
        held.append(s)
        out.append(wave.rate_scale(np.array(held), DT))
    return out


def test_rate_scaling_replays_each_arrivals_energy_in_one_tick() -> None:
    # One packet every 10 ticks, each covering the 10 ticks since the last.
    times = [(k // 10) * 10 * DT for k in range(100)]
    w = 0.3
    outs = [s * w for s in _scales(1, times)]
    assert outs[0] == w
    for k in range(1, 100):
        assert outs[k] == (pytest.approx(math.sqrt(10.0) * w, abs=1e-9) if k % 10 == 0 else 0.0)
    assert sum(0.5 * o * o * DT for o in outs[10:]) == pytest.approx(0.5 * w * w * 90 * DT)
    # Over 5 ticks the arrival spreads over 5 ticks at √2.
    outs = _scales(5, times[:30])
    assert outs[10] == pytest.approx(math.sqrt(2.0), abs=1e-12)
    assert outs[14] == pytest.approx(math.sqrt(2.0), abs=1e-12)
    assert outs[15] == 0.0
    # No window, no scaling.
    assert _scales(0, times[:30]) == [1.0] * 30


def test_the_energy_limit_caps_the_wave_at_what_was_sent() -> None:
    r, out = _receive(np.zeros(3), 1.0, energy=1e-4, energy_limit=True)
    assert out == pytest.approx(math.sqrt(2e-4 / DT), abs=1e-12)
    r, out = _receive(r, 1.0, energy=1e-4, energy_limit=True)
    assert abs(out) < 1e-6
    assert _receive(r, -1.0, energy=1e-3, energy_limit=True)[1] == -1.0


def test_drift_correction_puts_out_what_the_sender_integrated() -> None:
    r, out = _receive(np.zeros(3), 0.0, w_int=0.01, drift_gain=5.0)
    assert out == pytest.approx(0.05, abs=1e-15)
    for _ in range(3000):
        r, _ = _receive(r, 0.0, w_int=0.01, drift_gain=5.0)
    assert r[1] == pytest.approx(0.01, abs=1e-8)
