"""Faults end to end: each row of the table in ``docs/faults.md`` is one test here.

Every run is ``paper_tuned`` (A1 with the tuned observers; ``docs/scenarios.md``) over the
paper's network, with one fault added. Each test asserts what the table says happened:
the run is ``stable`` (finite, within 0.2 rad of the intent, no oscillation), the event
was counted where it is counted, the safe states were entered and left when they should
be, and the torques stayed within the device limit on every tick.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from faults_bench import bench, both, sensor
from teleop_asp import Run, Scenario, Teleop, batch, scenarios

SEEDS = range(5)
LIMIT = 0.5  # the Phantom's torque limit, N·m
DT = 1e-3


def run(seed: int = 0, **changes: Any) -> Run:
    return Teleop(scenarios.paper_tuned(seed=seed).replace(**changes)).run()


def runs(**changes: Any) -> list[Run]:
    return batch.runs([scenarios.paper_tuned(seed=s).replace(**changes) for s in SEEDS])


def assert_sound(r: Run) -> None:
    """Stable, finite outputs, the torque limit held on every tick, no fault."""
    m = r.metrics()
    assert r.fault is None, r.fault
    assert m["stable"], {k: m[k] for k in ("finite", "excursion", "osc_rms")}
    # What the controllers commanded, before the device's own saturation.
    for name in ("t_m_cmd", "t_s_cmd", "t_m", "t_s"):
        torque = np.asarray(r[name])
        assert np.all(np.isfinite(torque)), name
        assert np.max(np.abs(torque)) <= LIMIT, name


def safe_windows(r: Run, side: str) -> list[tuple[float, float, str]]:
    """``(entered, left, why)`` of each safe state of ``side``, from the run's events."""
    out: list[tuple[float, float, str]] = []
    start: tuple[float, str] | None = None
    for e in r.events:
        if e["side"] != side:
            continue
        if e["what"].startswith("safe:") and start is None:
            start = (e["t"], e["what"])
        elif e["what"] == "resume" and start is not None:
            out.append((start[0], e["t"], start[1]))
            start = None
    if start is not None:
        out.append((start[0], float("inf"), start[1]))
    return out


# --- the network ---------------------------------------------------------------------


def test_no_fault_enters_no_safe_state_and_gates_nothing() -> None:
    for r in runs():
        assert_sound(r)
        c = r.counters
        for side in ("master", "slave"):
            for what in ("safe_entries", "gated", "reacquired", "packets_rejected"):
                assert c[f"{side}_{what}"] == 0, (side, what)
        assert c["ieaob_m_recoveries"] == c["ieaob_s_recoveries"] == 0
        assert not r.events


@pytest.mark.parametrize("p", [0.3, 0.5])
def test_bernoulli_loss(p: float) -> None:
    for r in runs(**both(**{"loss.kind": "bernoulli", "loss.p": p})):
        assert_sound(r)
        c = r.counters
        assert c["forward_lost"] == pytest.approx(p * c["forward_sent"], rel=0.05)
        assert c["master_safe_entries"] == c["slave_safe_entries"] == 0


def test_gilbert_elliott_bursts() -> None:
    # Bursts of 20 lost packets on average, 17 % of the packets lost.
    for r in runs(**both(**bench.GE)):
        assert_sound(r)
        c = r.counters
        assert 0.10 < c["feedback_lost"] / c["feedback_sent"] < 0.25
        assert c["master_safe_entries"] == 0


def test_duplication_and_reordering() -> None:
    # i.i.d. delays on [0.04, 0.2] s at 1 kHz reorder most packets: the stale count.
    for r in runs(**both(duplicate=0.2)):
        assert_sound(r)
        c = r.counters
        assert c["forward_duplicated"] == pytest.approx(0.2 * c["forward_sent"], rel=0.05)
        assert c["forward_stale"] > 0.5 * c["forward_sent"]


def test_a_delay_spike_above_t_max_enters_and_leaves_the_safe_state() -> None:
    # Both directions jump from 0.1 s to 0.6 s for the packets sent in [5, 5.5) s: the
    # receivers hear nothing fresh from 5.1 s until the first packet sent after 5.5 s.
    r = run(**both(**bench.SPIKE))
    assert_sound(r)
    for side in ("master", "slave"):
        (w,) = safe_windows(r, side)
        # The last packet sent before 5 s arrives at 5.1 s; t_max = 0.25 s later: 5.35 s.
        assert w[0] == pytest.approx(5.35, abs=2 * DT)
        assert w[2] == "safe:silence"
        assert 5.6 <= w[1] < 5.8
        assert np.all(np.asarray(r.safe_m)[int(5.36 / DT) : int(5.6 / DT)] > 0)


def test_a_two_second_outage_holds_both_sides_safe_and_resumes() -> None:
    clean = runs()
    cut = runs(**both(outages=[[7.0, 9.0]]))
    for seed, r0, r in zip(SEEDS, clean, cut, strict=True):
        assert_sound(r)
        c = r.counters
        assert c["forward_outage_lost"] == c["feedback_outage_lost"] == 2000
        # A clean resume: no step of the master's torque in the 1.5 s after the outage
        # larger than the largest of the whole run without it (measured: 0.010–0.018
        # against 0.026–0.110 N·m a tick), and the delay estimate back within 20 ms of
        # the effective round trip 0.5 s after.
        after = slice(int(9.0 / DT), int(10.5 / DT))
        jolt = np.max(np.abs(np.diff(np.asarray(r.t_m)[after])))
        assert jolt <= np.max(np.abs(np.diff(np.asarray(r0.t_m)))), (seed, jolt)
        k = int(9.5 / DT)
        assert abs(r.tau_hat[k] - r.rtt_eff[k]) < 0.02, (seed, r.tau_hat[k], r.rtt_eff[k])
        for side in ("master", "slave"):
            (w,) = safe_windows(r, side)
            # Silence from the last packet before 7 s (at most 0.2 s late) + t_max.
            assert 7.25 <= w[0] <= 7.46, (seed, side, w)
            # Back within a round trip of the first packet after 9 s, plus the peer's.
            assert 9.04 <= w[1] <= 9.45, (seed, side, w)
            assert c[f"{side}_safe_entries"] == 1
        # The master in its safe state: damping only, no force fed back.
        sl = slice(int(7.5 / DT), int(8.9 / DT))
        t_m, qd = np.asarray(r.t_m)[sl], np.asarray(r.qd_m_hat)[sl]
        np.testing.assert_allclose(t_m, -r.scenario.safety.damping * qd, atol=1e-12)
        # The slave holds its position of entry: it gives way to the wall's push against
        # its PD (no T̂_e is fed forward), about 11 mrad, and no more than 20.
        q_s = np.asarray(r.q_s)[sl]
        assert np.ptp(q_s) < 0.02, (seed, np.ptp(q_s))


def test_a_one_way_outage_takes_both_sides_to_the_safe_state() -> None:
    # Only master → slave is cut: the slave hears nothing, says so in its packets
    # (link_up false) and the master follows.
    r = run(**{"forward.outages": [[7.0, 9.0]]})
    assert_sound(r)
    (ws,) = safe_windows(r, "slave")
    (wm,) = safe_windows(r, "master")
    assert ws[2] == "safe:silence" and wm[2] == "safe:peer_silent"
    assert ws[0] < wm[0] < ws[0] + 0.21  # the slave's word takes one feedback delay


def test_corrupted_packets_are_dropped_and_counted() -> None:
    for r in runs(**both(corrupt=0.05)):
        assert_sound(r)
        c = r.counters
        assert c["forward_corrupted"] == pytest.approx(0.05 * c["forward_sent"], rel=0.15)
        # Most corrupted copies are stale anyway; those that would have been the freshest
        # reach a controller and are dropped there.
        for side, link in (("master", "feedback"), ("slave", "forward")):
            assert 0 < c[f"{side}_packets_rejected"] <= c[f"{link}_corrupted"]


# --- the sensors ---------------------------------------------------------------------


def test_a_short_nan_dropout_is_skipped_without_a_safe_state() -> None:
    r = run(**sensor("master", "nan", 3.0, 3.1))
    assert_sound(r)
    c = r.counters
    assert c["master_non_finite"] == 100
    assert c["ieaob_m_skipped"] == 100
    assert c["master_safe_entries"] == 0


def test_a_long_sensor_loss_enters_the_sensor_safe_state() -> None:
    # 0.5 s of NaN from the slave's encoder while it presses on the wall: after t_max of
    # readings not fused the slave applies no torque (it never drives the motor from the
    # observer's prediction, docs/faults.md), so the wall pushes it back while the observer
    # predicts it still pressing: the first good readings are gated until the observer
    # re-acquires, `reacquire` ticks after the fault ends.
    r = run(**sensor("slave", "nan", 7.0, 7.5))
    assert_sound(r)
    (w,) = safe_windows(r, "slave")
    reacquire = r.scenario.safety.reacquire
    assert w[0] == pytest.approx(7.25, abs=2 * DT) and w[2] == "safe:sensor"
    assert 7.5 - 2 * DT <= w[1] <= 7.5 + (reacquire + 2) * DT
    t = np.asarray(r.t)
    blind = (t >= 7.25 + 2 * DT) & (t < 7.5)
    assert np.all(np.asarray(r.t_s_cmd)[blind] == 0.0)
    assert r.counters["slave_non_finite"] == 500
    assert not safe_windows(r, "master")


def test_an_infinite_reading_is_skipped() -> None:
    r = run(**sensor("slave", "inf", 2.0, 2.05))
    assert_sound(r)
    assert r.counters["slave_non_finite"] == 50


def test_a_glitch_is_gated() -> None:
    # Five readings 0.2 rad off: far beyond the χ² gate and its floor.
    r = run(**sensor("master", "offset", 3.0, 3.005, offset=0.2))
    assert_sound(r)
    c = r.counters
    assert c["master_gated"] == 5 and c["master_reacquired"] == 0


def test_a_persistent_offset_is_reacquired() -> None:
    # A 0.1 rad step that stays 1 s: gated `reacquire − 1` times, then believed (the
    # observer re-acquires); the same again when the offset goes away.
    r = run(**sensor("slave", "offset", 12.0, 13.0, offset=0.1))
    c = r.counters
    assert c["slave_gated"] == 2 * (r.scenario.safety.reacquire - 1)
    assert c["slave_reacquired"] == 2
    # A re-acquisition is no health fault: the rest of the covariance is kept.
    assert c["ieaob_s_health_faults"] == 0
    assert c["ieaob_s_recoveries"] == c["slave_reacquired"]
    assert np.all(np.isfinite(np.asarray(r.t_s)))
    assert np.max(np.abs(np.asarray(r.t_s))) <= LIMIT


def test_an_out_of_range_reading_is_skipped() -> None:
    r = run(**sensor("master", "offset", 4.0, 4.02, offset=10.0))
    assert_sound(r)
    assert r.counters["master_out_of_range"] == 20


def test_a_frozen_sensor_is_caught_when_the_encoder_has_noise() -> None:
    # With noise two good readings are never identical; frozen_ticks = 20 flags the 20th
    # repeat of the last good reading on: of the 200 frozen readings, 181.
    s = {"master_device.noise_sigma": 1e-4, "slave_device.noise_sigma": 1e-4,
         "safety.frozen_ticks": 20, **sensor("slave", "frozen", 5.0, 5.2)}  # fmt: skip
    r = run(**s)
    assert_sound(r)
    assert r.counters["slave_frozen"] == 200 - 19
    assert r.counters["master_frozen"] == 0


# --- the estimators and the system ---------------------------------------------------


def test_repeated_recoveries_trip_the_controller_and_the_system_holds() -> None:
    # The printed settings of section IV.A (docs/scenarios.md) lose their observers at
    # the first contact; their recoveries pile up until the estimator trip stops the
    # controller, and the system holds both devices from their encoders.
    for r in batch.runs([scenarios.paper(seed=s) for s in SEEDS]):
        assert r.fault is not None and "observers failed repeatedly" in r.fault
        k = int(r.counters["fault_tick"])
        assert 1500 < k < 3500, k  # after the first contact (1.5 s)
        assert [e for e in r.events if e["what"] == "fault"] == [
            {"tick": k, "t": pytest.approx(k * DT), "side": "system", "what": "fault"}
        ]
        after = slice(k, None)
        for name in ("t_m_cmd", "t_s_cmd", "q_m", "q_s"):
            assert np.all(np.isfinite(np.asarray(r[name])[after])), name
        assert np.max(np.abs(np.asarray(r.t_s_cmd)[after])) <= LIMIT
        assert np.all(np.asarray(r.safe_m)[after] == 4.0)
        assert np.all(np.isnan(np.asarray(r.t_h_hat)[after]))
        # Held: neither joint leaves 0.6 rad (the intent peaks at 0.45).
        assert np.max(np.abs(np.asarray(r.q_s))) < 0.6
        assert not r.metrics()["stable"]  # a stopped controller is no stable loop


def test_an_overflowing_process_noise_is_refused() -> None:
    # q/dt beyond the doubles would make every propagation infinite: refused up front.
    from teleop_asp import ConfigError

    with pytest.raises(ConfigError) as e:
        run(**{"ieaob_s.q": [1e-14, 1e-10, 1e-20, 1e-20, 1e-20, 1e307]})
    assert e.value.field.endswith("q")


def test_safety_settings_are_validated_and_reach_the_core() -> None:
    from teleop_asp import ConfigError

    for key, bad in (("t_max", 0.0), ("chi2", float("nan")), ("reacquire", 0),
                     ("gate_floor", -1.0), ("damping", float("inf")),
                     ("recovery_limit", 0.0)):  # fmt: skip
        with pytest.raises(ConfigError) as e:
            Scenario().replace(**{f"safety.{key}": bad})
        assert e.value.field == f"safety.{key}"
    # t_max = inf turns the watchdog off: the outage then passes without a safe state.
    r = run(**both(outages=[[7.0, 9.0]]), **{"safety.t_max": float("inf")})
    assert r.counters["master_safe_entries"] == r.counters["slave_safe_entries"] == 0


def test_events_survive_save_and_load(tmp_path: Any) -> None:
    from teleop_asp import load

    r = run(**both(outages=[[7.0, 9.0]]), duration=10.0)
    # One entry and one exit per side: the change of reason (silence, then the peer's
    # silence while the other direction comes back) is no new entry.
    assert [e["what"] for e in r.events] == ["safe:silence", "safe:silence", "resume", "resume"]
    back = load(r.save(tmp_path / "run.npz"))
    assert back.events == r.events
    assert back.counters == r.counters


def test_one_forged_sequence_number_does_not_stop_the_link() -> None:
    # Issue 11: a packet with seq = 2^64 − 1 stood above every genuine packet, so the master
    # heard nothing fresh for the rest of the run and stayed in its safe state. A receiver
    # now takes sequence numbers within a window of the stream it holds (packet::Held).
    import teleop_asp as ta

    master = ta.Master(scenarios.paper_tuned().to_dict())

    def packet(seq: int) -> ta.FeedbackPacket:
        return ta.FeedbackPacket(seq, seq * DT, 0.0, 0.0, 0.0, 0.0, 0.0, seq, seq * DT, 0.0)

    for k in range(2000):
        p = packet(2**64 - 1) if k == 500 else packet(k)
        master.step(0.0, p)
        assert master.outputs()["safe"] == 0.0, k
    assert master.counters()["packets_rejected"] == 1
