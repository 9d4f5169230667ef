"""The soft limits (``crates/teleop-core/src/control/limits.rs``, ``docs/faults.md``): no
setting the validation accepts runs a joint away, and a run that stops says why.

Before them, a partial scenario file (which then took a third set of observer settings)
against a wall of ``k_e = 4`` drove the slave to 1.6e3 rad with no fault recorded, and
direct force reflection on the printed settings to 4.1e3 rad: once the joint passed
``q_range`` every reading was refused and the hold ran on the observer's open-loop
prediction with the motor at its limit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, reject, settings
from hypothesis import strategies as st

import teleop_asp as ta
from teleop_asp import DelayObserverCfg, Observer, Scenario, Smc, scenarios

#: How far past its working range a joint may go before its side has stopped it, rad.
OVERSHOOT = 0.3


def third_set(**changes: Any) -> Scenario:
    """The observer settings ``Scenario()`` had before it became ``paper_tuned``: the
    generic tuned observers, the default delay observer and the paper's ``sgn``."""
    s = Scenario(name="partial")
    s.ieaob_m, s.ieaob_s, s.ieaob_v = Observer(), Observer(), Observer()
    s.delay_observer, s.smc = DelayObserverCfg(), Smc()
    return s.replace(**changes)


def excursions(r: ta.Run) -> tuple[float, float, float]:
    """``max |q_m|``, ``max |q_s|`` and ``max |q_intent|`` of a run."""
    return (
        float(np.max(np.abs(r.q_m))),
        float(np.max(np.abs(r.q_s))),
        float(np.max(np.abs(r.q_intent))),
    )


def assert_bounded(r: ta.Run) -> None:
    """Both joints finite; the slave within ``OVERSHOOT`` of the working range, the master
    too while the operator means to stay inside it; a joint past it means a recorded stop."""
    s = r.scenario
    limit = s.safety.q_limit
    for name in ("q_m", "q_s", "t_m", "t_s"):
        assert np.all(np.isfinite(getattr(r, name))), name
    q_m, q_s, q_i = excursions(r)
    seen = f"max |q_m| {q_m:.3f}, |q_s| {q_s:.3f}, |q_intent| {q_i:.3f}, limit {limit:.3f}"
    assert q_s <= limit + OVERSHOOT, (seen, r.fault)
    if q_i <= limit:
        assert q_m <= limit + OVERSHOOT, (seen, r.fault)
    if max(q_m, q_s) > limit:
        assert r.fault is not None, seen
        assert "fault" in {e["what"] for e in r.events}


def test_the_partial_file_of_the_issue_stops_at_the_soft_limit() -> None:
    # The observer settings of the issue's partial file, against the 4x wall: it still goes
    # unstable (those settings are not paper_tuned's), but now the slave's soft limit stops
    # it near 1 rad instead of 1.6e3, and the run says so.
    r = ta.Teleop(third_set(**{"wall.k_e": 4.0})).run()
    assert_bounded(r)
    assert r.fault is not None and "safety stop: slave soft limit" in r.fault
    _, q_s, _ = excursions(r)
    assert q_s < 1.05
    # After the stop both devices are held: the system's fault state (code 4) to the end.
    tick = int(r.counters["fault_tick"])
    assert np.all(np.asarray(r.safe_s)[tick:] == 4.0)
    # The same file today is paper_tuned with that wall: stable, no stop.
    text = 'name = "partial"\n[wall]\nk_e = 4.0\n'
    r = ta.Teleop(Scenario.from_toml(text)).run()
    assert r.fault is None and r.metrics()["stable"]
    assert_bounded(r)


def test_a_force_gain_of_three_stops_at_the_master_soft_limit() -> None:
    # paper_tuned with K_f = 3 drove the slave to 4.9 rad: now the master, which the loop
    # pushes against the operator, is stopped at its working range.
    r = ta.Teleop(scenarios.paper_tuned().replace(**{"gains.k_f": 3.0})).run()
    assert_bounded(r)
    assert r.fault is not None and "soft limit" in r.fault
    q_m, q_s, _ = excursions(r)
    assert q_m < 1.05 and q_s < 1.05


def test_direct_force_reflection_on_the_printed_settings_is_held() -> None:
    # It ran to 4.1e3 rad after the estimator trip: the system's hold pushed on a stale
    # reading once the joint had passed q_range.
    r = ta.Teleop(scenarios.paper().replace(controller="direct")).run()
    assert_bounded(r)
    assert r.fault is not None


def test_a_joint_found_out_of_range_stops_its_side() -> None:
    # After a blind spell the slave's encoder reads 4 rad, consistently with the time that
    # has passed: the joint is out of range (not a bad sensor), and the side stops.
    d = scenarios.paper_tuned().to_dict()
    slave = ta.Slave(d)
    slave.step(0.1)
    for _ in range(400):
        slave.step(math.nan)
    with pytest.raises(ta.SafetyError) as e:
        slave.step(4.0)
    assert (e.value.side, e.value.reason) == ("slave", "out_of_range")
    assert slave.stopped == "out_of_range"
    # Every later step is refused; the hold applies no torque without a consistent reading
    # for longer than t_max, and holds the joint on consistent ones.
    with pytest.raises(ta.SafetyError):
        slave.step(4.0)
    assert slave.hold(4.0) == 0.0  # where it stopped, at rest
    # Held where it stopped, K_p (q_hold − q) − B q̇ with B = M/(4 dt) = 1 N·m·s/rad for the
    # slave's model and q̇ low-passed over 4 ms (a fifth of a step of 0.1 rad/s), within the
    # torque limit: moving outwards at 1 rad/s for 30 ms it brakes in full.
    assert slave.hold(4.0 + 1e-4) == pytest.approx(0.5 * -1e-4 - 1.0 * 0.2 * 0.1, rel=1e-9)
    q = 4.0 + 1e-4
    for _ in range(30):
        q += 1e-3
        t = slave.hold(q)
    assert t == -0.5
    for _ in range(300):
        slave.hold(math.nan)
    assert slave.hold(math.nan) == 0.0
    assert slave.counters()["inconsistent"] == 400 + 301
    # A glitch beyond q_range is a bad sensor, not the joint: no stop.
    master = ta.Master(d)
    for k in range(50):
        master.step(10.0 if 20 <= k < 30 else 0.01)
    assert master.stopped is None
    assert master.counters()["inconsistent"] == 10
    assert master.counters()["out_of_range"] == 10


# --- the property -----------------------------------------------------------------------

log_uniform = st.floats(-3.0, 3.0).map(lambda e: 10.0**e)

CHANGES: dict[str, st.SearchStrategy[Any]] = {
    "controller": st.sampled_from(["a1", "a1", "direct", "a2", "a3", "wave", "tdpa"]),
    "duration": st.sampled_from([3.0, 8.0, 18.0]),
    "seed": st.integers(0, 2**32),
    "gains.k_p": st.floats(0.0, 200.0),
    "gains.k_v": st.floats(0.0, 50.0),
    "gains.k_f": st.floats(-1.5, 1.3).map(lambda e: 10.0**e),
    "smc.enabled": st.booleans(),
    "smc.k_l": st.floats(0.0, 10.0),
    "smc.k_s": st.floats(0.0, 5.0),
    "smc.phi": st.floats(0.0, 0.1),
    "wall.k_e": st.floats(-2.0, 3.0).map(lambda e: 10.0**e),
    "wall.b_e": st.floats(0.0, 1.0),
    "wall.position": st.floats(0.05, 0.9),
    "operator.k_h": st.floats(0.0, 5.0),
    "operator.b_h": st.floats(0.0, 0.5),
    "operator.intent.kind": st.sampled_from(["waypoints", "sine"]),
    "operator.intent.amplitude": st.floats(-1.5, 1.5),
    "operator.intent.period": st.floats(0.5, 10.0),
    "forward.delay.high": st.floats(0.2, 0.6),
    "feedback.delay.low": st.floats(0.0, 0.04),
    "forward.loss.kind": st.sampled_from(["none", "bernoulli"]),
    "forward.loss.p": st.floats(0.0, 0.5),
    "master_device.m": st.floats(2.5e-3, 1e-2),
    "slave_device.m": st.floats(2.5e-3, 1e-2),
    "slave_device.v_v": st.floats(-4e-3, 4e-3),
    "slave_device.v_c": st.floats(0.0, 5e-3),
    "master_device.torque_limit": st.floats(0.05, 5.0),
    "slave_device.torque_limit": st.floats(0.05, 5.0),
    "slave_device.noise_sigma": st.floats(0.0, 1e-3),
    "safety.q_limit": st.floats(0.3, 2.5),
    "safety.t_max": st.floats(0.01, 1.0) | st.just(math.inf),
    "safety.damping": st.floats(5e-3, 0.1),
    "ieaob_s.q[5]": log_uniform.map(lambda v: v * 1e-10),
    "ieaob_m.r": log_uniform.map(lambda v: v * 1e-8),
    "delay_observer.r": log_uniform.map(lambda v: v * 1e-6),
}

BASES = {"paper_tuned": scenarios.paper_tuned, "paper": scenarios.paper, "third": third_set}


@st.composite
def accepted(draw: st.DrawFn) -> Scenario:
    """A scenario the validation accepts: a base (``paper_tuned``, ``paper`` or the old
    third set) with up to 12 settings changed."""
    base = draw(st.sampled_from(sorted(BASES)))
    keys = draw(st.lists(st.sampled_from(sorted(CHANGES)), max_size=12, unique=True))
    changes = {k: draw(CHANGES[k]) for k in keys}
    try:
        s = BASES[base]().replace(**changes)
    except ta.ConfigError:
        reject()
    event(f"base {base}, controller {s.controller}")
    return s


@settings(
    max_examples=500,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(accepted())
def test_no_accepted_setting_runs_a_joint_away(s: Scenario) -> None:
    r = ta.Teleop(s).run()
    if r.fault is not None:
        event("stopped: " + r.fault.split(":")[1].strip()[:24])
    assert_bounded(r)
