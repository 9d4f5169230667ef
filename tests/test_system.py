"""The A1 system end to end: the paper's experiment (issue 3's acceptance figures)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teleop_asp import Run, Teleop, _core, load, metrics, scenarios
from teleop_asp.scenario import Scenario

SEEDS = range(6)


@pytest.fixture(scope="module")
def tuned_runs() -> dict[int, Run]:
    return {seed: Teleop(scenarios.paper_tuned(seed)).run() for seed in SEEDS}


def _windows(run: Run, min_len: float = 0.05, merge: float = 0.3) -> list[tuple[float, float]]:
    """The contact windows of a run: runs of ``contact == 1``, gaps < ``merge`` s closed."""
    c = run.contact.astype(bool)
    t = run.t
    edges = np.flatnonzero(np.diff(c.astype(np.int8))) + 1
    bounds = np.concatenate(([0], edges, [len(c)]))
    out: list[list[float]] = []
    for a, b in itertools.pairwise(bounds):
        if not c[a]:
            continue
        if out and t[a] - out[-1][1] < merge:
            out[-1][1] = float(t[b - 1])
        else:
            out.append([float(t[a]), float(t[b - 1])])
    return [(a, b) for a, b in out if b - a > min_len]


@pytest.mark.parametrize("seed", SEEDS)
def test_paper_tuned_is_stable_and_identifies_the_slave(
    tuned_runs: dict[int, Run], seed: int
) -> None:
    run = tuned_runs[seed]
    m = run.metrics()
    assert run.fault is None
    assert m["stable"], (m["max_abs_q"], m["osc_rms"])
    err = m["slave_param_rel_err"]
    assert err["M"] < 0.05
    assert err["v_c"] < 0.05
    # v_v: the observer's own standard deviation after 18 s is ~8 % (the experiment holds
    # only ~6 s of free motion); the estimate is within 3 of them (docs/scenarios.md).
    assert err["v_v"] < 0.2
    assert abs(run.vv_hat_s[-1] - run.scenario.slave_device.v_v) < 3 * run.vv_sd_s[-1]
    assert abs(m["tau_bias"]) < 0.010
    assert m["tau_abs_err_mean"] < 0.02


def test_viscous_friction_converges_given_more_free_motion() -> None:
    # docs/scenarios.md: v_v is information-limited in 18 s; with the motion three times
    # (54 s) it is within 5 %, as its own standard deviation shrinks.
    for seed in (0, 2):
        s = scenarios.paper_tuned(seed)
        t0, p0 = s.operator.intent.times, s.operator.intent.positions
        times: list[float] = []
        pos: list[float] = []
        for k in range(3):
            for t, p in zip(t0, p0, strict=True):
                if not times or t + 18.0 * k > times[-1]:
                    times.append(t + 18.0 * k)
                    pos.append(p)
        s = s.replace(
            duration=54.0,
            **{"operator.intent.times": times, "operator.intent.positions": pos},
        )
        run = Teleop(s).run()
        err = run.metrics()["slave_param_rel_err"]
        assert err["v_v"] < 0.05, err
        assert run.vv_sd_s[-1] < 0.7 * Teleop(scenarios.paper_tuned(seed)).run().vv_sd_s[-1]


@pytest.mark.parametrize("seed", SEEDS)
def test_contact_windows_look_like_fig4(tuned_runs: dict[int, Run], seed: int) -> None:
    # Fig. 4: contact near [1.5, 4.2], [6.3, 11], [12.9, 16.5] s.
    w = _windows(tuned_runs[seed])
    assert len(w) == 3, w
    for (a, b), (pa, pb) in zip(w, [(1.5, 4.2), (6.3, 11.0), (12.9, 16.5)], strict=True):
        assert abs(a - pa) < 0.3 and abs(b - pb) < 0.3, w
    m = tuned_runs[seed].metrics()
    # In contact the operator feels the wall: force error small against the wall torque.
    assert m["force_rmse_contact_rel"] < 0.6
    assert m["pos_rmse_free"] < 0.03


def test_direct_force_reflection_fails_where_a1_holds() -> None:
    # The paper's delays, an operator of K_h = 0.5 N·m/rad: direct force reflection holds a
    # soft wall and loses a stiffer one, which A1 keeps (docs/scenarios.md has the sweep).
    for seed in range(3):
        soft = scenarios.paper_tuned(seed).replace(**{"wall.k_e": 0.2})
        assert Teleop(soft.replace(controller="direct")).run().metrics()["stable"]
        for k_e in (1.0, 4.0):
            s = scenarios.paper_tuned(seed).replace(**{"wall.k_e": k_e})
            assert Teleop(s).run().metrics()["stable"], (seed, k_e)
            assert not Teleop(s.replace(controller="direct")).run().metrics()["stable"], (
                seed,
                k_e,
            )


def test_printed_settings_are_reported_as_they_are() -> None:
    # DESIGN §5: the printed Q = 1e-7 on the parameter states, read per tick, lets the
    # estimates wander; on this experiment the master's inertia estimate leaves its true
    # value and the loop is lost. Kept as a test so that the README's claim stays true.
    unstable = 0
    for seed in range(3):
        m = Teleop(scenarios.paper(seed)).run().metrics()
        unstable += not m["stable"]
    assert unstable == 3


def test_rust_presets_are_the_python_scenarios() -> None:
    for name, make in (("paper", scenarios.paper), ("paper_tuned", scenarios.paper_tuned)):
        s = make(5).replace(duration=2.0)
        a, *_ = _core.simulate(s.to_dict())
        b, *_ = _core._simulate_preset(name, 5, 2.0)
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    d = scenarios.paper_tuned(5).replace(duration=2.0, controller="direct")
    a, *_ = _core.simulate(d.to_dict())
    b, *_ = _core._simulate_preset("direct", 5, 2.0)
    np.testing.assert_array_equal(a["t_m"], b["t_m"])


def test_same_seed_same_network_for_every_controller() -> None:
    s = scenarios.paper_tuned(11).replace(duration=3.0)
    a = Teleop(s).run()
    b = Teleop(s).run()
    d = Teleop(s.replace(controller="direct")).run()
    for k in a.names:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    np.testing.assert_array_equal(a.t1_true, d.t1_true)
    np.testing.assert_array_equal(a.t2_true, d.t2_true)
    assert not np.array_equal(a.t_m, d.t_m)


def test_effective_delay_is_the_age_of_the_freshest_packet(tuned_runs: dict[int, Run]) -> None:
    run = tuned_runs[0]
    h = len(run) // 2
    # DESIGN §4: with i.i.d. U[0.04, 0.2] s packets at 1 kHz the effective delay is ~55 ms
    # one way, not the 120 ms mean of the draws.
    assert 0.045 < np.nanmean(run.t1_eff[h:]) < 0.065
    assert 0.045 < np.nanmean(run.t2_eff[h:]) < 0.065
    assert 0.11 < np.nanmean(run.t1_true[h:]) < 0.13
    assert 0.09 < np.nanmean(run.rtt_eff[h:]) < 0.13


def test_save_load_and_plot_a_real_run(tuned_runs: dict[int, Run], tmp_path: Path) -> None:
    run = tuned_runs[1]
    path = tmp_path / "run.npz"
    run.save(path)
    back = load(path)
    assert back.scenario == run.scenario
    for k in run.names:
        np.testing.assert_array_equal(back[k], run[k], err_msg=k)
    assert back.metrics()["pos_rmse"] == run.metrics()["pos_rmse"]
    pytest.importorskip("matplotlib")
    files = run.plot(tmp_path / "fig")
    assert len(files) == 4
    assert all(f.stat().st_size > 10_000 for f in files)


def test_per_tick_controllers_reproduce_the_whole_run() -> None:
    # The Master and Slave a real loop would call, driven from Python with the packets and
    # encoder readings of a simulated run, give the same torques as the run itself.
    s = scenarios.paper_tuned(2).replace(duration=1.5)
    run = Teleop(s).run()
    d = s.to_dict()
    master, slave = _core.Master(d), _core.Slave(d)
    # Rebuild the packets each side received from the logged ages.
    fwd: list[_core.ForwardPacket] = []
    fb: list[_core.FeedbackPacket] = []

    def received(sent: list[Any], age: float, k: int, held: int) -> tuple[Any, int]:
        """The packet of ``sent`` whose age at tick ``k`` is ``age``, if it is fresher than
        the one ``held`` (its index), and the index held after tick ``k``."""
        if np.isfinite(age):
            seq = k - round(age / s.dt)
            if seq > held:
                return sent[seq], seq
        return None, held

    held_m = held_s = -1
    for k in range(len(run)):
        p_in, held_m = received(fb, run.t2_eff[k], k, held_m)
        t_m, pf = master.step(run.q_m_meas[k], p_in)
        fwd.append(pf)
        q_in, held_s = received(fwd, run.t1_eff[k], k, held_s)
        t_s, pb = slave.step(run.q_s_meas[k], q_in)
        fb.append(pb)
        assert t_m == run.t_m[k], k
        assert t_s == run.t_s[k], k


def test_bad_scenarios_are_refused_by_name() -> None:
    from teleop_asp import ConfigError

    d = Scenario().to_dict()
    d["wall"]["k_e"] = "stiff"
    with pytest.raises(ConfigError) as e:
        _core.simulate(d)
    assert e.value.field == "wall.k_e"
    d = Scenario().to_dict()
    d["ieaob_s"]["q"] = [1.0] * 5
    with pytest.raises(ConfigError) as e:
        _core.simulate(d)
    assert e.value.field == "ieaob_s.q"
    d = Scenario().to_dict()
    d["gains"]["k_f"] = -1.0
    with pytest.raises(ConfigError) as e:
        _core.simulate(d)
    assert e.value.field == "gains.k_f"


@pytest.mark.parametrize("controller", ["a2", "a3", "wave", "tdpa"])
def test_comparison_controllers_run_on_the_same_plant_and_network(
    controller: str, tmp_path: Path
) -> None:
    # docs/baselines/: on the paper's experiment, A2, wave variables and TDPA hold;
    # A3 with its printed gains saturates the motor (a relay) and leaves the intended
    # motion (README); every run is finite, and records only the arrays it has.
    a1 = Teleop(scenarios.paper_tuned(1).replace(duration=6.0)).run()
    run = Teleop(scenarios.paper_tuned(1).replace(duration=6.0, controller=controller)).run()
    m = run.metrics()
    assert run.fault is None and m["finite"]
    np.testing.assert_array_equal(run.t1_true, a1.t1_true)
    assert set(run.names) == set(a1.names) - metrics.A1_ONLY and "tau_hat" in metrics.A1_ONLY
    assert len(run.names) == 30 and len(a1.names) == 64
    assert math.isnan(m["tau_bias"]) and math.isnan(m["slave_param_rel_err"]["M"])
    back = load(run.save(tmp_path / "run.npz"))
    assert back.names == run.names and back.metrics()["pos_rmse"] == m["pos_rmse"]
    pytest.importorskip("matplotlib")
    files = run.plot(tmp_path / "fig")
    assert [f.name for f in files] == ["fig4_position_force.png", "delay.png"]
    assert np.isfinite(run.t_m).all() and np.abs(run.t_m).max() <= 0.5
    if controller != "a3":
        assert m["stable"], (m["osc_rms"], m["excursion"])
