"""The IEAOB (eqs. 3, 13, 21-23) on the test run of docs/ieaob.md, and its errors."""

from __future__ import annotations

import numpy as np
import pytest

import teleop_asp
from ieaob_harness import TRUTH, Run, param_errors, simulate, step_errors
from teleop_asp import ConfigError, InputError, NumericalError
from teleop_asp.scenario import Observer

SEEDS = (0, 1, 2)
STEP_TIME = 10.0
STEP = 0.02


@pytest.fixture(scope="module")
def free_runs() -> dict[int, Run]:
    return {s: simulate(s) for s in SEEDS}


@pytest.fixture(scope="module")
def step_runs() -> dict[int, Run]:
    return {s: simulate(s, step_time=STEP_TIME, step=STEP) for s in SEEDS}


# --- the two targets, with the same (default) settings --------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_slave_parameters_within_5pct_after_18s(seed: int, free_runs: dict[int, Run]) -> None:
    run = free_runs[seed]
    X = teleop_asp.Ieaob("slave").run(run.y, run.u)
    err = param_errors(X)
    assert np.all(np.abs(err) < 0.05), err
    # Measured: well inside, |error| < 0.5 % for every seed (docs/ieaob.md).
    assert np.all(np.abs(err) < 0.005), err


@pytest.mark.parametrize("seed", SEEDS)
def test_slave_force_step_within_5pct_after_half_a_second(
    seed: int, step_runs: dict[int, Run]
) -> None:
    run = step_runs[seed]
    obs = teleop_asp.Ieaob("slave")
    X = obs.run(run.y, run.u)
    err, worst = step_errors(X, STEP_TIME, STEP)
    assert abs(err) <= 0.05 * STEP, err
    assert worst <= 0.05 * STEP, worst
    # The step is taken by T_ext, not by the parameters.
    assert np.all(np.abs(param_errors(X)) < 0.05)
    assert obs.detections >= 1
    # Before the step, no bias in T̂_e (the estimate for tick k is row k-1).
    k = int(STEP_TIME / 1e-3)
    assert abs(X[k - 2, 5]) < 0.05 * STEP


def test_master_side_estimates_the_operator_torque(free_runs: dict[int, Run]) -> None:
    run = simulate(0, side="master", step_time=STEP_TIME, step=STEP)
    X = teleop_asp.Ieaob("master").run(run.y, run.u)
    err, _ = step_errors(X, STEP_TIME, STEP)
    assert abs(err) <= 0.05 * STEP
    assert np.all(np.abs(param_errors(X)) < 0.05)


def test_without_the_detector_the_step_corrupts_the_parameters(
    step_runs: dict[int, Run],
) -> None:
    # Why the detector (docs/ieaob.md): with the small fixed random walk on T_ext alone,
    # the step is still tracked in time, but the innovation it causes also drives the
    # friction estimates away (v_c 78 % off at 18 s on seed 0).
    X = teleop_asp.Ieaob("slave", detect=False).run(step_runs[0].y, step_runs[0].u)
    assert np.max(np.abs(param_errors(X))) > 0.3


def test_paper_settings_miss_the_step_target(
    free_runs: dict[int, Run], step_runs: dict[int, Run]
) -> None:
    # Measured, not hidden (DESIGN §5): on this run the printed settings identify the
    # parameters within 3 %, but T̂_e is 0.36 of the step off at +0.5 s on seed 0.
    X = teleop_asp.Ieaob.paper("slave").run(free_runs[0].y, free_runs[0].u)
    assert np.all(np.abs(param_errors(X)) < 0.05)
    X = teleop_asp.Ieaob.paper("slave").run(step_runs[0].y, step_runs[0].u)
    err, _ = step_errors(X, STEP_TIME, STEP)
    assert abs(err) > 0.05 * STEP


def test_paper_settings_are_the_printed_ones() -> None:
    # Section IV.A: the master's model is exact, the slave's 20 % low.
    printed = {
        "master": [0.0, 0.0, 5.0e-3, -1.5e-3, 1.0e-3, 0.0],
        "slave": [0.0, 0.0, 4.0e-3, -1.2e-3, 0.8e-3, 0.0],
    }
    for side, x0 in printed.items():
        obs = teleop_asp.Ieaob.paper(side)
        np.testing.assert_array_equal(obs.x, x0)
        np.testing.assert_array_equal(np.diag(obs.P), [1e-6] * 5 + [1e-4])
        assert not obs.detect
        assert obs.side == side


# --- API -------------------------------------------------------------------------------


def test_attributes_and_defaults() -> None:
    obs = teleop_asp.Ieaob("slave")
    assert obs.side == "slave"
    assert obs.dt == 1e-3
    assert obs.n_states == 6
    assert obs.detect
    assert obs.eps == 1e-3
    assert obs.m_min == 1e-5
    assert obs.skipped == 0
    assert obs.detections == 0
    assert obs.nis == 0.0
    np.testing.assert_array_equal(obs.cusum, [0.0, 0.0])
    np.testing.assert_array_equal(obs.x, [0.0, 0.0, 4e-3, -1.2e-3, 0.8e-3, 0.0])
    np.testing.assert_array_equal(teleop_asp.Ieaob("master").x[2:5], TRUTH)
    assert "slave" in repr(obs)


def test_step_accepts_floats_and_length_one_arrays() -> None:
    a = teleop_asp.Ieaob("slave")
    b = teleop_asp.Ieaob("slave")
    xa = a.step(1e-4, 0.01)
    xb = b.step(np.array([1e-4]), [0.01])
    np.testing.assert_array_equal(xa, xb)
    assert xa.shape == (6,)
    np.testing.assert_array_equal(a.x, xa)
    assert a.P.shape == (6, 6)
    np.testing.assert_array_equal(a.P, a.P.T)


def test_run_equals_repeated_steps(free_runs: dict[int, Run]) -> None:
    y, u = free_runs[1].y[:500], free_runs[1].u[:500]
    a = teleop_asp.Ieaob("slave")
    X = a.run(y, u)
    b = teleop_asp.Ieaob("slave")
    Xs = np.array([b.step(yk, uk) for yk, uk in zip(y, u, strict=True)])
    np.testing.assert_array_equal(X, Xs)
    np.testing.assert_array_equal(a.P, b.P)
    c = teleop_asp.Ieaob("slave")
    np.testing.assert_array_equal(c.run(y[:, None], u[:, None]), X)
    assert c.run(np.empty(0), np.empty(0)).shape == (0, 6)


def test_full_matrix_settings_equal_their_diagonals() -> None:
    q = np.array(Observer().q)
    p0 = np.array(Observer().p0)
    a = teleop_asp.Ieaob("slave", q=q, p0=p0, r=1e-8)
    b = teleop_asp.Ieaob("slave", q=np.diag(q), p0=np.diag(p0), r=[[1e-8]])
    for k in range(50):
        np.testing.assert_array_equal(a.step(1e-5 * k, 0.01), b.step(1e-5 * k, 0.01))


# --- non-finite inputs -------------------------------------------------------------------


def test_nan_measurements_are_skipped_and_counted(free_runs: dict[int, Run]) -> None:
    y = free_runs[0].y[:3000].copy()
    u = free_runs[0].u[:3000]
    y[::7] = np.nan
    y[5] = np.inf
    obs = teleop_asp.Ieaob("slave")
    X = obs.run(y, u)
    assert obs.skipped == int(np.sum(~np.isfinite(y)))
    assert np.all(np.isfinite(X))
    assert np.all(np.isfinite(obs.P))
    obs.step(np.nan, 0.0)
    assert obs.skipped == int(np.sum(~np.isfinite(y))) + 1


def test_implausible_inputs_are_skipped_or_refused_and_health_checked(
    free_runs: dict[int, Run],
) -> None:
    # Used alone, the observer screens its inputs as a controller would: a reading beyond
    # SIGNAL_MAX (1e6) is skipped as a NaN one (it was fused, and threw the estimate out),
    # a torque beyond it refused, and every tick ends with the health check (recoveries).
    y = free_runs[0].y[:3000].copy()
    u = free_runs[0].u[:3000]
    clean = teleop_asp.Ieaob("slave")
    X_clean = clean.run(y, u)
    y[1000:1010] = 1e200
    y[2000] = -1.5e6
    obs = teleop_asp.Ieaob("slave")
    X = obs.run(y, u)
    assert obs.skipped == 11
    assert obs.recoveries == clean.recoveries == 0
    assert np.all(np.isfinite(X)) and np.all(np.isfinite(obs.P))
    # The parameters are learnt as without the bad readings (within 1 %).
    np.testing.assert_allclose(X[-1, 2:5], X_clean[-1, 2:5], rtol=1e-2)
    x = obs.x.copy()
    for bad in (1e300, -2e6):
        with pytest.raises(InputError) as e:
            obs.step(0.0, bad)
        assert e.value.field == "u"
    np.testing.assert_array_equal(obs.x, x)
    with pytest.raises(InputError) as e:
        obs.run([0.0, 0.0], [0.0, 1e7])
    assert e.value.field == "u"


def test_non_finite_torque_is_refused_and_leaves_the_state() -> None:
    obs = teleop_asp.Ieaob("slave")
    obs.step(0.0, 0.01)
    x, P = obs.x, obs.P
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(InputError) as e:
            obs.step(0.0, bad)
        assert e.value.field == "u"
    with pytest.raises(InputError) as e:
        obs.run(np.zeros(3), np.array([0.0, np.nan, 0.0]))
    assert e.value.field == "u"
    np.testing.assert_array_equal(obs.x, x)
    np.testing.assert_array_equal(obs.P, P)
    assert obs.skipped == 0


def test_wild_inputs_never_give_nan_nor_panic() -> None:
    obs = teleop_asp.Ieaob("slave")
    for y, u in ((1e6, 0.0), (0.0, 1e12), (-1e300, 1e300), (1e-300, -1e-300), (3.0, -50.0)):
        try:
            x = obs.step(y, u)
        except InputError as e:  # a torque beyond the plausibility bound, 1e6 N m
            assert abs(u) > teleop_asp._core.SIGNAL_MAX and e.field == "u"
            x = obs.x
        except NumericalError:
            x = obs.x
        assert np.all(np.isfinite(x))
        assert np.all(np.isfinite(obs.P))
        assert obs.x[2] >= obs.m_min


# --- invalid settings ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"side": "left"}, "side"),
        ({"dt": 0.0}, "dt"),
        ({"dt": np.nan}, "dt"),
        ({"x0": [0, 0, -4e-3, 0, 0, 0]}, "x0[2]"),
        ({"x0": [0, 0, 0.0, 0, 0, 0]}, "x0[2]"),
        ({"x0": [0, 0, 4e-3, 0, np.nan, 0]}, "x0[4]"),
        ({"q": [0, 0, 0, 0, 0, -1e-9]}, "q[5]"),
        ({"q": -np.eye(6)}, "q[0]"),
        ({"q": np.eye(6) + 2.0 * np.eye(6, k=1) + 2.0 * np.eye(6, k=-1)}, "q"),
        ({"r": 0.0}, "r"),
        ({"r": -1e-8}, "r"),
        ({"p0": [1e-6, 0.0, 1e-6, 1e-6, 1e-6, 1e-4]}, "p0[1]"),
        ({"p0": np.ones((6, 6))}, "p0"),
        ({"eps": 0.0}, "eps"),
        ({"m_min": -1.0}, "m_min"),
        ({"cusum_threshold": 0.0}, "cusum_threshold"),
        ({"cusum_drift": -0.1}, "cusum_drift"),
        ({"jump_var_t": -1.0}, "jump_var_t"),
        ({"jump_var_qd": np.inf}, "jump_var_qd"),
        ({"refractory": -1}, "refractory"),
    ],
)
def test_invalid_settings_name_the_field(kwargs: dict[str, object], field: str) -> None:
    args = {"side": "slave", **kwargs}
    with pytest.raises(ConfigError) as e:
        teleop_asp.Ieaob(**args)  # type: ignore[arg-type]
    assert e.value.field == field
    assert isinstance(e.value, ValueError)
    assert e.value.value is not None


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"x0": [0.0] * 5}, "x0"),
        ({"q": np.ones(5)}, "q"),
        ({"q": np.ones((6, 5))}, "q"),
        ({"p0": np.ones(7)}, "p0"),
        ({"r": [1e-8, 1e-8]}, "r"),
    ],
)
def test_wrong_shapes_name_the_argument(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(InputError) as e:
        teleop_asp.Ieaob("slave", **kwargs)  # type: ignore[arg-type]
    assert e.value.field == field


def test_wrong_step_shapes() -> None:
    obs = teleop_asp.Ieaob("slave")
    with pytest.raises(InputError) as e:
        obs.step(np.zeros(2), 0.0)
    assert e.value.field == "y"
    with pytest.raises(InputError) as e:
        obs.step(0.0, "a")
    assert e.value.field == "u"
    with pytest.raises(InputError) as e:
        obs.run(np.zeros(3), np.zeros(4))
    assert e.value.field == "u"
    with pytest.raises(InputError) as e:
        obs.run(np.zeros((3, 2)), np.zeros(3))
    assert e.value.field == "y"


def test_paper_refuses_an_unknown_side() -> None:
    with pytest.raises(ConfigError) as e:
        teleop_asp.Ieaob.paper("both")
    assert e.value.field == "side"


def test_learning_gate_holds_the_parameters_while_a_torque_is_estimated() -> None:
    Ieaob = teleop_asp.Ieaob
    x0 = [0.0, 0.0, 4e-3, -1.2e-3, 0.8e-3, 0.01]
    gated = Ieaob("slave", x0=x0, learn_gate=1e-3)
    free = Ieaob("slave", x0=x0)
    for k in range(50):
        y, u = 1e-4 * k, 0.02
        gated.step(y, u)
        free.step(y, u)
    assert gated.held == 50 and free.held == 0
    np.testing.assert_array_equal(gated.x[2:5], x0[2:5])
    assert np.any(free.x[2:5] != x0[2:5])
    with pytest.raises(ConfigError) as e:
        Ieaob("slave", learn_gate=-1.0)
    assert e.value.field == "learn_gate"
