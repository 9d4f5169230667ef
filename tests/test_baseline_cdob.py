"""The NumPy twin of baseline A2 (``teleop_asp.reference.baselines.cdob``): its pieces
against known answers, the same as the Rust unit tests in
``crates/teleop-core/src/control/baselines/cdob.rs`` where possible, its settings
validation, and a short closed loop.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import pytest

from teleop_asp import ConfigError
from teleop_asp.reference.baselines import cdob
from teleop_asp.reference.controllers import Gains, friction

DT = 1e-3


# --- pieces -----------------------------------------------------------------------------


def test_low_pass_step_response_is_the_backward_euler_geometric_sequence() -> None:
    g = 25.0
    lp = cdob.LowPass(g, DT, 0.0)
    for k in range(1, 401):
        y = lp.step(1.0)
        assert y == pytest.approx(1.0 - (1.0 + g * DT) ** -k, abs=1e-14)
    assert abs(lp.value() - 1.0) < 6e-5
    bad = (((0.0, DT, 0.0), "g"), ((1.0, math.nan, 0.0), "dt"), ((1.0, DT, math.inf), "y0"))
    for args, name in bad:
        with pytest.raises(ConfigError) as e:
            cdob.LowPass(*args)
        assert e.value.field == name


def test_pseudo_derivative_of_a_ramp_and_across_missing_readings() -> None:
    g, r = 200.0, 0.3
    a = 1.0 + g * DT
    pd = cdob.PseudoDerivative(g, DT)
    gapped = cdob.PseudoDerivative(g, DT)
    for k in range(50):
        y = r * k * DT
        q, v = pd.update(y)
        assert q == y
        assert v == pytest.approx(r * (1.0 - a**-k), abs=1e-13)
        qg, vg = gapped.update(math.nan if 10 <= k < 13 else y)
        if 10 <= k < 13:
            assert qg == r * 9 * DT
            assert vg == pytest.approx(r * (1.0 - a**-9), abs=1e-13)
        elif k == 13:
            # One filter step with the mean slope over the gap.
            assert vg == pytest.approx(r * (1.0 - a**-10), abs=1e-13)
    p = cdob.PseudoDerivative(g, DT)
    assert p.update(math.nan) == (0.0, 0.0)
    assert p.update(0.7) == (0.7, 0.0)


def test_dob_recovers_a_constant_disturbance_exactly_in_steady_state() -> None:
    j, d, g = 5e-3, 0.03, 25.0
    dob = cdob.DisturbanceObserver(g, j, DT)
    v = torque = 0.0
    for _ in range(2000):
        torque = dob.estimate(torque, v, 0.0)
        v += DT * (torque - d) / j
    assert dob.value() == pytest.approx(d, abs=1e-14)
    # The type-0 velocity error of a DOB-held joint, −d(1 + g dt)/(J_n g) at backward Euler.
    assert v == pytest.approx(-d * (1.0 + g * DT) / (j * g), rel=1e-12)
    with pytest.raises(ConfigError) as e:
        cdob.DisturbanceObserver(g, 0.0, DT)
    assert e.value.field == "j_n"


def test_rtob_removes_the_modelled_friction_and_returns_the_external_torque() -> None:
    j, vv, vc, eps = 4e-3, -1.2e-3, 0.8e-3, 1e-3
    v, t_ext = 0.2, 0.05
    t_f = friction(vv, vc, v, eps)
    rtob = cdob.DisturbanceObserver(50.0, j, DT)
    dob = cdob.DisturbanceObserver(25.0, j, DT)
    for _ in range(3000):
        rtob.estimate(t_ext + t_f, v, t_f)
        dob.estimate(t_ext + t_f, v, 0.0)
    assert rtob.value() == pytest.approx(t_ext, abs=1e-13)
    assert dob.value() == pytest.approx(t_ext + t_f, abs=1e-13)


def test_cdob_removes_a_constant_lag_exactly_in_steady_state() -> None:
    r, lag = 0.4, 80
    ob = cdob.NetworkDisturbanceObserver(25.0, DT)
    ob.advance(0.1)
    ob.drive(r / DT)
    ob.advance(0.1)
    ob.drive(0.0)
    last = (0.0, 0.0, 0.0, 0.0)
    for _ in range(1000):
        q_v, v_v = ob.advance(0.0)
        last = ob.correct(q_v - r * lag * DT, v_v)
        assert v_v == r
    q_t, v_t, d_q, d_v = last
    assert d_q == pytest.approx(r * lag * DT, abs=1e-12)
    assert q_t == pytest.approx(ob.state()[0], abs=1e-12)
    assert abs(d_v) < 1e-15 and v_t == pytest.approx(r, abs=1e-15)


def _networked_step(g_c: float | None, t1: int, t2: int) -> tuple[float, float]:
    """A PD loop around ``ẍ = u`` behind ``t1`` ticks forward, ``t2`` back (as in Rust)."""
    k_p, k_v = 100.0, 20.0
    ob = cdob.NetworkDisturbanceObserver(g_c if g_c is not None else 1.0, DT)
    fwd: deque[float] = deque([0.0] * t1)
    back: deque[tuple[float, float]] = deque([(0.0, 0.0)] * t2)
    x = v = xi = vi = 0.0
    ideal: list[float] = []
    worst = 0.0
    for k in range(3000):
        q_rx, v_rx = back[0]
        ob.advance(0.0)
        if g_c is not None:
            qt, vt, _, _ = ob.correct(q_rx, v_rx)
        else:
            qt, vt = q_rx, v_rx
        u = k_p * (1.0 - qt) - k_v * vt
        ob.drive(u)
        fwd.append(u)
        v += DT * fwd.popleft()
        x += DT * v
        back.append((x, v))
        back.popleft()
        vi += DT * (k_p * (1.0 - xi) - k_v * vi)
        xi += DT * vi
        ideal.append(xi)
        reference = ideal[k - t1] if k >= t1 else 0.0
        worst = max(worst, abs(x - reference))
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


# --- settings ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "name"),
    [
        ({"g_d": 0.0}, "g_d"),
        ({"g_reac": -1.0}, "g_reac"),
        ({"g_c": math.nan}, "g_c"),
        ({"g_v": math.inf}, "g_v"),
        ({"friction_eps": 0.0}, "friction_eps"),
        ({"j_f": 0.0}, "j_f"),
        ({"gain_dimension": "newton"}, "gain_dimension"),
    ],
)
def test_settings_errors_name_their_fields(change: dict[str, object], name: str) -> None:
    s = replace(cdob.CdobSettings.paper(), **change)  # type: ignore[arg-type]
    with pytest.raises(ConfigError) as e:
        s.validate("a2")
    assert e.value.field == f"a2.{name}"
    for cls in (cdob.CdobMaster, cdob.CdobSlave):
        with pytest.raises(ConfigError) as e:
            cls(s, cdob.Common.paper())
        assert e.value.field == f"cdob.{name}"


def test_common_errors_name_their_fields() -> None:
    ok = cdob.CdobSettings.paper()
    for change, name in (
        ({"dt": 0.0}, "common.dt"),
        ({"slave_torque_limit": -0.5}, "common.slave_torque_limit"),
        ({"gains": Gains(k_f=0.0)}, "common.gains.k_f"),
    ):
        with pytest.raises(ConfigError) as e:
            cdob.CdobMaster(ok, replace(cdob.Common.paper(), **change))  # type: ignore[arg-type]
        assert e.value.field == name
    assert cdob.CdobSettings.paper().g_v == 200.0
    cdob.Common(master_torque_limit=math.inf).validate("common")


# --- master and slave -------------------------------------------------------------------


def _fb(seq: int, q: float, qd: float, t_e: float) -> cdob.FeedbackPacket:
    return cdob.FeedbackPacket(seq, seq * DT, q, qd, t_e, 0.0, 0.0)


def _fwd(seq: int, q: float, qd: float, t_h: float) -> cdob.ForwardPacket:
    return cdob.ForwardPacket(seq, seq * DT, q, qd, (t_h, 0.0, 0.0, 0.0))


def test_master_at_rest_renders_the_received_torque_through_the_force_channel() -> None:
    m = cdob.CdobMaster(cdob.CdobSettings.paper(), cdob.Common.paper())
    t0, p0 = m.step(0.0, _fb(0, 0.0, 0.0, 0.02))
    assert t0 == pytest.approx(-0.4 * 0.02, abs=1e-15)
    o = m.outputs()
    assert (o.t_e_recv, o.t_fb, o.t_h_hat) == (0.02, 0.02, 0.0)
    assert (p0.seq, p0.sent, p0.q, p0.qd, p0.aux) == (0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0))
    m.step(0.0, _fb(0, 0.0, 0.0, 0.4))
    assert m.outputs().t_e_recv == 0.02
    _, p2 = m.step(0.0, _fb(5, 0.0, 0.0, 0.03))
    assert m.held is not None and m.held.seq == 5
    assert (p2.seq, p2.sent) == (2, 2 * DT)
    assert m.tick() == 3


def test_master_feels_the_operator_through_its_rtob() -> None:
    c = replace(cdob.Common.paper(), master_vv=0.0, master_vc=0.0)
    m = cdob.CdobMaster(cdob.CdobSettings.paper(), c)
    t_h = 0.04
    q = v = torque = 0.0
    for k in range(3000):
        torque, _ = m.step(q, _fb(k, q, v, 0.0))
        v += DT * (torque + t_h) / 5e-3
        q += DT * v
    assert m.outputs().t_h_hat == pytest.approx(t_h, rel=2e-3)
    assert (torque + t_h) / 5e-3 == pytest.approx(0.5 * 0.8 * t_h / 5e-3, abs=0.02)


def test_slave_law_echo_impulse_and_limit() -> None:
    s = cdob.CdobSlave(cdob.CdobSettings.paper(), cdob.Common.paper())
    t0, p0 = s.step(0.0, None)
    assert t0 == 0.0 and p0.echo is None and math.isnan(s.outputs().q_ref)
    t1, p1 = s.step(0.0, _fwd(0, 0.01, 0.02, 0.05))
    acc = 0.5 * (0.8 * 0.05 / 5e-3 + 0.5 * 0.01 + 5.0 * 0.02)
    assert p1.aux[0] == pytest.approx(acc, abs=1e-12)
    assert t1 == pytest.approx(4e-3 * acc + p1.aux[1], abs=1e-15)
    assert p1.echo == cdob.Echo(0, 0.0, 0.01)
    assert p1.impulse == 0.0
    t2, p2 = s.step(0.0, _fwd(1, 0.0, 0.0, 100.0))
    assert t2 == 0.5
    assert p2.impulse == pytest.approx((t0 + t1) * DT, abs=1e-18)
    _, p3 = s.step(0.0, _fwd(0, 0.3, 0.0, 0.0))
    assert p3.echo is not None and p3.echo.seq == 1
    assert p3.seq == 3


def test_missing_readings_and_bad_packets() -> None:
    s = cdob.CdobSlave(cdob.CdobSettings.paper(), cdob.Common.paper())
    m = cdob.CdobMaster(cdob.CdobSettings.paper(), cdob.Common.paper())
    for k in range(20):
        y = math.nan if k % 3 == 0 else 1e-3 * k
        ts, _ = s.step(y, _fwd(k, 0.05, 0.1, 0.02))
        tm, _ = m.step(y, _fb(k, 0.0, 0.0, 0.01))
        assert math.isfinite(ts) and math.isfinite(tm)
    q = s.outputs().q_hat
    s.step(math.nan, None)
    assert s.outputs().q_hat == q
    tick = s.tick()
    # An implausible packet is dropped as if lost and counted; the tick runs.
    s.step(0.0, _fwd(99, 0.0, 0.0, math.nan))
    assert (s.tick(), s.rejected) == (tick + 1, 1)
    assert s.held is not None and s.held.seq == 19
    tick = m.tick()
    m.step(0.0, _fb(99, math.inf, 0.0, 0.0))
    assert (m.tick(), m.rejected) == (tick + 1, 1)
    assert m.held is not None and m.held.seq == 19


# --- a short closed loop ----------------------------------------------------------------


def _free_motion(settings: cdob.CdobSettings, lag: int) -> float:
    """3 s of free motion on frictionless exact joints (``M = 5e-3``), the operator
    ``K_h = 0.5``, ``B_h = 0.02`` on a 0 → 0.2 rad cosine move, packets ``lag`` ticks late
    each way. Returns the worst ``|q_s − q_m(t − lag)|``."""
    m = cdob.CdobMaster(settings, cdob.Common.paper())
    s = cdob.CdobSlave(settings, cdob.Common.paper())
    to_s: deque[cdob.ForwardPacket] = deque()
    to_m: deque[cdob.FeedbackPacket] = deque()
    qm = vm = qs = vs = 0.0
    hist: list[float] = []
    worst = 0.0
    for k in range(3000):
        t = k * DT
        q_i = 0.1 * (1.0 - math.cos(math.pi * min(t, 2.0) / 2.0))
        v_i = 0.05 * math.pi * math.sin(math.pi * t / 2.0) if t < 2.0 else 0.0
        pm = to_m.popleft() if len(to_m) > lag else None
        tm, f = m.step(qm, pm)
        to_s.append(f)
        ps = to_s.popleft() if len(to_s) > lag else None
        ts, b = s.step(qs, ps)
        to_m.append(b)
        hist.append(qm)
        for _ in range(10):
            h = DT / 10
            vm += h * (tm + 0.5 * (q_i - qm) + 0.02 * (v_i - vm)) / 5e-3
            qm += h * vm
            vs += h * ts / 5e-3
            qs += h * vs
        ref = hist[-1 - lag] if len(hist) > lag else 0.0
        worst = max(worst, abs(qs - ref))
    assert abs(qm - 0.2) < 0.05
    return worst


def test_free_motion_tracks_and_the_cdob_holds_it_under_delay() -> None:
    paper = cdob.CdobSettings.paper()
    off = replace(paper, cdob=False)
    # Measured 8.7e-3 rad with a one-tick link: the master's DOB passes the operator's
    # torque above g_d, so the master leads, and K_p/K_v = 0.1 s⁻¹ closes the gap slowly.
    assert _free_motion(paper, 0) < 0.010
    # 100 ms each way: measured 0.0127 rad with the CDOB, 0.0276 without.
    assert _free_motion(paper, 100) < 0.014
    assert _free_motion(off, 100) > 0.025
