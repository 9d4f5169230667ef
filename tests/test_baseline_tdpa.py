"""The NumPy twin of the TDPA baseline (``teleop_asp.reference.baselines.tdpa``): the
passivity observers and controllers against known answers (the same as the Rust unit
tests in ``crates/teleop-core/src/control/baselines/tdpa.rs``), the two sides' packets,
and a short closed loop with and without delay."""

from __future__ import annotations

import math
from collections import deque

import pytest

from teleop_asp import ConfigError
from teleop_asp.reference.baselines import tdpa, wave

DT = 1e-3


def test_the_observer_splits_power_into_input_and_output() -> None:
    p = tdpa.PortEnergy()
    assert tdpa.impedance_pc(p, 0.1, 0.5, DT, True) == (0.1, 0.0)
    assert p.e_in == pytest.approx(0.05 * DT, abs=1e-18)
    assert p.e_out == 0.0
    p.e_remote_in = 1e-3
    assert tdpa.impedance_pc(p, 0.1, -0.5, DT, True) == (0.1, 0.0)
    assert p.e_out == pytest.approx(0.05 * DT, abs=1e-18)
    assert p.w == pytest.approx(1e-3 - 5e-5, abs=1e-18)


def test_the_impedance_pc_dissipates_exactly_the_deficit() -> None:
    p = tdpa.PortEnergy(e_remote_in=2e-5)
    f, v = 0.1, -0.5
    f_pc, alpha = tdpa.impedance_pc(p, f, v, DT, True)
    assert alpha == pytest.approx(3e-5 / (0.25 * DT), abs=1e-12)
    assert -f_pc * v * DT == pytest.approx(2e-5, abs=1e-18)
    assert 0.0 < f_pc < f
    assert p.e_pc == pytest.approx(3e-5, abs=1e-18)
    assert abs(p.w) < 1e-18
    f_pc, _ = tdpa.impedance_pc(p, f, v, DT, True)
    assert abs(f_pc) < 1e-12
    f_off, _ = tdpa.impedance_pc(p, f, v, DT, False)
    assert f_off == f
    assert p.w < -4e-5


def test_the_admittance_pc_dissipates_exactly_the_deficit() -> None:
    p = tdpa.PortEnergy(e_remote_in=1e-5)
    f, v = 0.2, 0.3
    v_pc, beta = tdpa.admittance_pc(p, f, v, DT, True)
    assert beta == pytest.approx(-5e-5 / (0.04 * DT), abs=1e-9)
    assert f * v_pc * DT == pytest.approx(1e-5, abs=1e-18)
    assert 0.0 < v_pc < v
    assert p.e_pc == pytest.approx(5e-5, abs=1e-18)
    assert abs(p.w) < 1e-18
    assert tdpa.admittance_pc(p, f, -v, DT, True) == (-v, 0.0)
    assert p.e_in == pytest.approx(6e-5, abs=1e-18)


@pytest.mark.parametrize(
    ("settings", "common", "field"),
    [
        (tdpa.TdpaSettings(drift_gain=-1.0), wave.Common(), "tdpa.drift_gain"),
        (tdpa.TdpaSettings(drift_gain=2000.0), wave.Common(), "tdpa.drift_gain"),
        (
            tdpa.TdpaSettings(observer=wave.ObserverSettings(bandwidth=math.nan)),
            wave.Common(),
            "tdpa.observer.bandwidth",
        ),
        (tdpa.TdpaSettings(), wave.Common(slave_torque_limit=-1.0), "common.slave_torque_limit"),
    ],
)
def test_settings_errors_name_their_fields(
    settings: tdpa.TdpaSettings, common: wave.Common, field: str
) -> None:
    for side in (tdpa.TdpaMaster, tdpa.TdpaSlave):
        with pytest.raises(ConfigError) as e:
            side(settings, common)
        assert e.value.field == field


def _fb(seq: int, t_e: float, e_in: float = 0.0) -> wave.FeedbackPacket:
    return wave.FeedbackPacket(seq, seq * DT, 0.0, 0.0, t_e, 0.0, 0.0, aux=(e_in, 0.0, 0.0, 0.0))


def test_the_master_renders_the_scaled_force_and_holds_the_freshest() -> None:
    m = tdpa.TdpaMaster(tdpa.TdpaSettings(), wave.Common.paper())
    m.step(0.0, None)
    t, p = m.step(0.0, _fb(4, 0.05))
    assert t == pytest.approx(-0.8 * 0.05, abs=1e-15)
    assert p.aux == (0.0, 0.0, 0.0, 0.0)
    m.step(0.0, _fb(2, 0.5))
    assert m.out.t_e_recv == 0.05
    m.step(0.0, _fb(9, math.inf))  # dropped as if lost, counted
    assert (m.tick, m.rejected) == (4, 1)


def test_the_slave_tracks_the_master_sample() -> None:
    s = tdpa.TdpaSlave(tdpa.TdpaSettings(), wave.Common.paper())
    t0, p0 = s.step(0.0, None)
    assert t0 == 0.0
    assert p0.echo is None
    t1, p1 = s.step(0.0, wave.ForwardPacket(3, 3 * DT, 0.01, 0.02))
    assert t1 == pytest.approx(0.5 * 0.01 + 5.0 * 0.02, abs=1e-12)
    assert s.out.q_ref == 0.01
    assert p1.echo is not None and p1.echo.seq == 3
    assert s.delta == 0.0


def _loop(
    delay: int, control: bool, ticks: int = 4000
) -> tuple[tdpa.TdpaMaster, tdpa.TdpaSlave, float]:
    """A fixed ``delay`` (ticks) each way, the slave pushed into a wall at 0.25 rad
    (``K_e = 1``) by a master driven straight at 0.45 rad; returns the pair and the
    lowest PO either side saw."""
    from test_baseline_wave import _intent, _Joint

    c = wave.Common.paper()
    st = tdpa.TdpaSettings(passivity_control=control)
    m, s = tdpa.TdpaMaster(st, c), tdpa.TdpaSlave(st, c)
    jm, js = _Joint(), _Joint()
    fwd: deque[wave.ForwardPacket] = deque()
    back: deque[wave.FeedbackPacket] = deque()
    w_min = math.inf
    for k in range(ticks):
        qi, qdi = _intent(k * DT, 0.45)
        fb_in = back.popleft() if back and back[0].seq + delay + 1 <= k else None
        tm, pf = m.step(jm.measure(), fb_in)
        fwd.append(pf)
        fw_in = fwd.popleft() if fwd[0].seq + delay <= k else None
        ts, pb = s.step(js.measure(), fw_in)
        back.append(pb)
        w_min = min(w_min, m.port.w, s.port.w)
        jm.step(tm, lambda q, qd, qi=qi, qdi=qdi: 0.5 * (qi - q) + 0.02 * (qdi - qd))
        js.step(ts, lambda q, qd: -(q - 0.25) if q > 0.25 else 0.0)
    return m, s, w_min


def test_without_delay_the_slaves_pc_never_acts() -> None:
    m, s, w_min = _loop(0, True)
    assert s.port.e_pc == 0.0
    assert s.delta == 0.0
    assert m.port.e_pc < 5e-3 * m.port.e_in
    assert w_min > -1e-15


def test_with_delay_the_observer_never_goes_negative() -> None:
    m, s, w_min = _loop(55, True)
    assert w_min > -1e-15
    assert m.port.e_pc > 0.0 and s.port.e_pc > 0.0
    _, _, w_off = _loop(55, False)
    assert w_off < -1e-3
