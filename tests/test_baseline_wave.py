"""The NumPy twin of the wave-variable baseline (``teleop_asp.reference.baselines.wave``):
its pieces against known answers, the same as the Rust unit tests in
``crates/teleop-core/src/control/baselines/wave.rs`` where they overlap, and a short
closed loop on a model joint."""

from __future__ import annotations

import math
import random
from collections.abc import Callable

import numpy as np
import pytest

from teleop_asp import ConfigError
from teleop_asp.reference.baselines import wave

DT = 1e-3


def test_observer_gains_put_a_triple_pole_at_exp_minus_bandwidth_dt() -> None:
    m, w = 4e-3, 80.0
    l1, l2, l3 = wave.observer_gains(w, m, DT)
    A = np.array([[1.0, DT, DT * DT / (2 * m)], [0.0, 1.0, DT / m], [0.0, 0.0, 1.0]])
    L = np.array([[l1], [l2], [l3]])
    C = np.array([[1.0, 0.0, 0.0]])
    F = (np.eye(3) - L @ C) @ A
    p = math.exp(-w * DT)
    np.testing.assert_allclose(np.poly(F), np.poly([p, p, p]), atol=1e-12)


def test_observer_recovers_a_constant_disturbance_exactly() -> None:
    o = wave.JointObserver(wave.ObserverSettings(), 5e-3, 0.0, 0.0, DT, "obs")
    m, d, u = 5e-3, 0.03, -0.01
    q, qd = 0.1, 0.0
    for _ in range(2000):
        o.update(q)
        o.propagate(u)
        a = (u + d) / m
        q += DT * qd + 0.5 * DT * DT * a
        qd += DT * a
    o.update(q)
    assert o.d == pytest.approx(d, abs=1e-9)
    assert o.qd == pytest.approx(qd, rel=1e-9)
    # A missing reading leaves the prediction.
    x = list(o.x)
    o.update(math.nan)
    assert o.x == x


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


def _bare(
    window: int = 0, cutoff: float = 0.0, drift: float = 0.0, limit: bool = False
) -> wave.WaveSettings:
    return wave.WaveSettings(
        rate_window=window, filter_cutoff=cutoff, drift_gain=drift, energy_limit=limit
    )


def test_the_wave_filter_has_the_backward_euler_step_response() -> None:
    wc = 30.0
    r = wave.WaveReceiver(_bare(cutoff=wc), DT)
    g = 1.0 / (1.0 + wc * DT)
    for k in range(1, 201):
        assert r.step((0.0, 1.0, 0.0, 0.0)) == pytest.approx(1.0 - g**k, abs=1e-12)


def test_the_wave_filter_never_adds_energy() -> None:
    r = wave.WaveReceiver(_bare(cutoff=30.0), DT)
    rng = random.Random(3)
    e_in = e_out = 0.0
    for _ in range(5000):
        w = rng.uniform(-1.0, 1.0)
        out = r.step((0.0, w, 0.0, 0.0))
        e_in += w * w
        e_out += out * out
        assert e_out <= e_in
    assert e_out < 0.1 * e_in


def test_rate_scaling_replays_each_arrivals_energy_in_one_tick() -> None:
    r = wave.WaveReceiver(_bare(window=1), DT)
    w = 0.3
    e_out = 0.0
    for k in range(100):
        out = r.step(((k // 10) * 10 * DT, w, 0.0, 0.0))
        if k == 0:
            assert out == w
        elif k % 10 == 0:
            assert out == pytest.approx(math.sqrt(10.0) * w, abs=1e-9)
        else:
            assert out == 0.0
        if k >= 10:
            e_out += 0.5 * out * out * DT
    assert e_out == pytest.approx(0.5 * w * w * 90 * DT, abs=1e-12)
    r = wave.WaveReceiver(_bare(window=5), DT)
    outs = [r.step(((k // 10) * 10 * DT, 1.0, 0.0, 0.0)) for k in range(30)]
    assert outs[10] == pytest.approx(math.sqrt(2.0), abs=1e-12)
    assert outs[14] == pytest.approx(math.sqrt(2.0), abs=1e-12)
    assert outs[15] == 0.0


def test_the_energy_limit_caps_the_wave_at_what_was_sent() -> None:
    r = wave.WaveReceiver(_bare(limit=True), DT)
    out = r.step((0.0, 1.0, 0.0, 1e-4))
    assert out == pytest.approx(math.sqrt(2e-4 / DT), abs=1e-12)
    assert abs(r.step((0.0, 1.0, 0.0, 1e-4))) < 1e-6
    assert r.step((DT, -1.0, 0.0, 1e-3)) == -1.0


def test_drift_correction_puts_out_what_the_sender_integrated() -> None:
    r = wave.WaveReceiver(_bare(drift=5.0), DT)
    assert r.step((0.0, 0.0, 0.01, 0.0)) == pytest.approx(0.05, abs=1e-15)
    for _ in range(3000):
        r.step((0.0, 0.0, 0.01, 0.0))
    assert r.integral == pytest.approx(0.01, abs=1e-8)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"b": 0.0}, "wave.b"),
        ({"rate_window": wave.MAX_RATE_WINDOW + 1}, "wave.rate_window"),
        ({"filter_cutoff": -1.0}, "wave.filter_cutoff"),
        ({"drift_gain": math.nan}, "wave.drift_gain"),
        ({"drift_gain": 1001.0}, "wave.drift_gain"),
        ({"observer": wave.ObserverSettings(bandwidth=0.0)}, "wave.observer.bandwidth"),
        ({"observer": wave.ObserverSettings(eps=math.inf)}, "wave.observer.eps"),
    ],
)
def test_settings_errors_name_their_fields(change: dict[str, object], field: str) -> None:
    s = wave.WaveSettings(**change)  # type: ignore[arg-type]
    with pytest.raises(ConfigError) as e:
        wave.WaveMaster(s, wave.Common.paper())
    assert e.value.field == field


def test_common_errors_name_their_fields() -> None:
    with pytest.raises(ConfigError) as e:
        wave.WaveSlave(wave.WaveSettings(), wave.Common(dt=0.0))
    assert e.value.field == "common.dt"


def _fb(seq: int, v: float) -> wave.FeedbackPacket:
    return wave.FeedbackPacket(
        seq=seq,
        sent=seq * DT,
        q=0.0,
        qd=0.0,
        t_e=0.0,
        torque=0.0,
        impulse=0.0,
        aux=(v, v * DT, 0.5 * v * v * DT, 0.0),
    )


def test_the_master_holds_the_freshest_packet_and_refuses_bad_ones() -> None:
    m = wave.WaveMaster(_bare(), wave.Common.paper())
    t0, p0 = m.step(0.0, None)
    assert (t0, p0.seq, p0.sent) == (0.0, 0, 0.0)
    t1, _ = m.step(0.0, _fb(5, 0.1))
    assert t1 == pytest.approx(math.sqrt(0.2) * 0.1, abs=1e-15)
    m.step(0.0, _fb(3, -0.1))
    assert m.held is not None and m.held.seq == 5
    assert m.receiver.out == 0.1
    bad = wave.FeedbackPacket(9, 9 * DT, 0.0, 0.0, 0.0, 0.0, 0.0, aux=(0, 0, math.nan, 0))
    m.step(0.0, bad)  # dropped as if lost, counted
    assert (m.tick, m.rejected) == (4, 1)
    t, p = m.step(math.nan, _fb(10, 100.0))
    assert t == 0.5
    assert math.isfinite(p.q) and math.isfinite(p.qd)


def test_the_slave_echoes_and_sends_its_impulse() -> None:
    s = wave.WaveSlave(_bare(), wave.Common.paper())
    t0, p0 = s.step(0.0, None)
    assert (t0, p0.impulse, p0.echo) == (0.0, 0.0, None)

    def fw(seq: int, u: float) -> wave.ForwardPacket:
        return wave.ForwardPacket(seq, seq * DT, 0.01, 0.0, (u, 0.0, 1.0, 0.0))

    t1, p1 = s.step(0.0, fw(4, 0.05))
    assert t1 == pytest.approx(5.0 * math.sqrt(0.2) * 0.05 / 0.1 / 51.0, abs=1e-15)
    assert p1.echo is not None and p1.echo.seq == 4
    _, p2 = s.step(0.0, fw(2, 9.0))
    assert p2.echo is not None and p2.echo.seq == 4
    assert p2.impulse == pytest.approx(t1 * DT, abs=1e-18)
    assert p2.aux[3] == p2.torque


# --- a closed loop on a model joint ---------------------------------------------------------


class _Joint:
    """A Phantom joint (section IV.A), semi-implicit Euler in 10 substeps, Karnopp friction,
    the 4.2e-4 rad encoder."""

    M, VV, VC, RES = 5e-3, -1.5e-3, 1e-3, 4.2e-4

    def __init__(self) -> None:
        self.q = 0.0
        self.qd = 0.0

    def measure(self) -> float:
        return round(self.q / self.RES) * self.RES

    def step(self, u: float, ext: Callable[[float, float], float]) -> None:
        u = min(max(u, -0.5), 0.5)
        h = DT / 10
        for _ in range(10):
            f = u + ext(self.q, self.qd) - self.VV * self.qd
            if abs(self.qd) <= 1e-3:
                if abs(f) <= self.VC:
                    self.qd = 0.0
                    continue
                self.qd += h * (f - self.VC * math.copysign(1.0, f)) / self.M
            else:
                nxt = self.qd + h * (f - self.VC * math.copysign(1.0, self.qd)) / self.M
                self.qd = 0.0 if nxt * self.qd < 0 else nxt
            self.q += h * self.qd


def _intent(t: float, peak: float) -> tuple[float, float]:
    """0 → peak over [0.5, 2] s (smoothstep), then held."""
    if t <= 0.5:
        return 0.0, 0.0
    if t >= 2.0:
        return peak, 0.0
    s = (t - 0.5) / 1.5
    return peak * s * s * (3 - 2 * s), peak * 6 * s * (1 - s) / 1.5


def test_without_delay_the_slave_follows_free_motion() -> None:
    c = wave.Common.paper()
    m, s = wave.WaveMaster(wave.WaveSettings(), c), wave.WaveSlave(wave.WaveSettings(), c)
    jm, js = _Joint(), _Joint()
    fb: wave.FeedbackPacket | None = None
    err = []
    for k in range(3000):
        t = k * DT
        qi, qdi = _intent(t, 0.2)
        tm, pf = m.step(jm.measure(), fb)
        ts, fb = s.step(js.measure(), pf)
        err.append(js.q - jm.q)
        jm.step(tm, lambda q, qd, qi=qi, qdi=qdi: 0.5 * (qi - q) + 0.02 * (qdi - qd))
        js.step(ts, lambda q, qd: 0.0)
    assert 0.15 < jm.q < 0.21
    # The same figure as the Rust test's free-motion run (< 12 mrad RMS).
    assert float(np.sqrt(np.mean(np.square(err)))) < 0.012
