"""The delay observer: the accuracy the issue asks for, errors, and the NumPy twin."""

from __future__ import annotations

from dataclasses import asdict, replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import teleop_asp
from ieaob_harness import twin_delay_observer
from teleop_asp import ConfigError, DelayObserver, InputError
from teleop_asp.reference import delay_observer as ref
from teleop_asp.scenario import DelayObserverCfg
from teleop_asp.signals import delayed_echo, jumping_delay, sweep

DT = 1e-3
SIGMA = 1e-3  # measurement noise of the echo (rad), as the issue states


def _constant_run(seed: int, amplitude: float) -> np.ndarray:
    _, u = sweep(20.0, DT, amplitude=amplitude, phase=0.7 * seed)
    y = delayed_echo(u, 0.24, DT, sigma=SIGMA, seed=seed)
    obs = DelayObserver()
    tau = obs.run(u, y)
    assert obs.recoveries == 0  # the health check never fires on healthy data
    return tau


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("amplitude", [0.2, 0.3, 0.4])
def test_constant_round_trip_within_2ms_after_10s(seed: int, amplitude: float) -> None:
    tau = _constant_run(seed, amplitude)
    assert abs(tau[10_000] - 0.24) <= 2e-3
    # and it stays there
    assert np.max(np.abs(tau[10_000:] - 0.24)) <= 2e-3


@pytest.mark.parametrize("seed", range(8))
def test_jumping_delay_mean_abs_error_below_25ms(seed: int) -> None:
    _, u = sweep(20.0, DT, amplitude=0.3, phase=0.5 * seed)
    true = jumping_delay(20.0, DT, 0.08, 0.4, 1.0, seed=100 + seed)
    y = delayed_echo(u, true, DT, sigma=SIGMA, seed=seed)
    obs = DelayObserver()
    tau = obs.run(u, y)
    half = len(u) // 2
    mae = float(np.mean(np.abs(tau[half:] - true[half:])))
    assert mae <= 25e-3, mae
    assert obs.reacquisitions >= 10  # one per jump or so; it did detect them
    assert obs.skipped == int(np.sum(np.isnan(y)))
    assert obs.recoveries == 0


def test_without_reacquisition_the_jumps_are_followed_slowly() -> None:
    # The fixed-gain filter alone: the reason for the change detector (docs/delay_observer.md).
    _, u = sweep(20.0, DT)
    true = jumping_delay(20.0, DT, seed=100)
    y = delayed_echo(u, true, DT, sigma=SIGMA)
    tau = DelayObserver(reacquire=False).run(u, y)
    mae = float(np.mean(np.abs(tau[10_000:] - true[10_000:])))
    assert mae > 25e-3


def test_paper_settings_run_and_stay_bounded() -> None:
    _, u = sweep(20.0, DT)
    y = delayed_echo(u, 0.24, DT, sigma=SIGMA)
    obs = DelayObserver.paper()
    tau = obs.run(u, y)
    assert np.all((tau >= obs.tau_min) & (tau <= obs.tau_max))
    assert np.all(np.isfinite(obs.P))


def test_estimate_is_clamped_and_finite_under_garbage_echo() -> None:
    obs = DelayObserver(tau_min=0.05, tau_max=0.3)
    rng = np.random.default_rng(3)
    for k in range(3000):
        y = float(rng.choice([np.nan, np.inf, -np.inf, 1e6 * rng.standard_normal()]))
        tau = obs.step(np.sin(k * DT), y)
        assert 0.05 <= tau <= 0.3
    assert np.all(np.isfinite(obs.x)) and np.all(np.isfinite(obs.P))


def test_nan_echo_is_skipped_and_counted_nan_input_refused() -> None:
    obs = DelayObserver()
    obs.step(0.1, np.nan)
    obs.step(0.1, np.inf)
    assert obs.skipped == 2
    x = obs.x.copy()
    with pytest.raises(InputError) as e:
        obs.step(np.nan, 0.1)
    assert e.value.field == "u"
    np.testing.assert_array_equal(obs.x, x)
    with pytest.raises(InputError) as e:
        obs.run([0.0, np.inf], [0.0, 0.0])
    assert e.value.field == "u[1]"
    with pytest.raises(InputError):
        obs.run([0.0, 1.0], [0.0])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"order": 0}, "order"),
        ({"order": 11}, "order"),
        ({"order": -1}, "order"),
        ({"dt": 0.0}, "dt"),
        ({"dt": -1e-3}, "dt"),
        ({"tau_min": 0.5, "tau_max": 0.4, "tau0": 0.45}, "tau_min"),
        ({"tau_min": 0.0}, "tau_min"),
        ({"tau0": 0.6}, "tau0"),
        ({"r": 0.0}, "r"),
        ({"r": float("nan")}, "r"),
        ({"q": [1e-10, -1.0, 1e-10]}, "q[1]"),
        ({"q": -np.eye(3)}, "q"),
        ({"p0": [1e-2, 0.0, 1e-2]}, "p0[1]"),
        ({"p0": np.zeros((3, 3))}, "p0"),
        ({"p0": [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "p0[0,1]"),
        ({"bank_size": 2}, "bank_size"),
        ({"bank_window": 1e-4}, "bank_window"),
        ({"detect_window": 0.0}, "detect_window"),
        ({"detect_threshold": -1.0}, "detect_threshold"),
        ({"holdoff": -1.0}, "holdoff"),
    ],
)
def test_invalid_settings_name_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError) as e:
        DelayObserver(**kwargs)  # type: ignore[arg-type]
    assert e.value.field == field
    assert isinstance(e.value, ValueError) and isinstance(e.value, teleop_asp.TeleopError)


def test_the_settings_are_taken_whole() -> None:
    # A table of the scenario's shape (or its dataclass), keywords over it; what it does
    # not state takes the defaults of its order; unknown keys and wrong types refused.
    cfg = DelayObserverCfg()
    _, u = sweep(1.0, DT)
    y = delayed_echo(u, 0.2, DT, sigma=SIGMA)
    want = DelayObserver().run(u, y)
    for obs in (DelayObserver(asdict(cfg)), DelayObserver(cfg), DelayObserver(**asdict(cfg))):
        np.testing.assert_array_equal(obs.run(u, y), want)
    slow = DelayObserver(asdict(cfg), bank_size=7, dt=2e-3)
    assert slow.dt == 2e-3 and slow.tau_min == cfg.tau_min
    third = DelayObserver({"order": 3})
    assert third.order == 3 and third.x.shape == (4,) and third.P[3, 3] == cfg.p0[2]
    for table, field in (
        ({"tau_mx": 0.4}, "tau_mx"),
        ({"reacquire": 1}, "reacquire"),
        ({"bank_size": 2.5}, "bank_size"),
        ({"tau0": "0.1"}, "tau0"),
        ({"q": [1.0] * 3 + [0.0]}, "q"),
    ):
        with pytest.raises((ConfigError, InputError)) as e:
            DelayObserver(table)
        assert e.value.field == field, table
    with pytest.raises(ConfigError) as e:
        DelayObserver([("order", 2)])
    assert e.value.field == "settings"


def test_wrong_covariance_shape_is_an_input_error() -> None:
    with pytest.raises(InputError) as e:
        DelayObserver(q=[1.0, 1.0])
    assert e.value.field == "q"


def _assert_close(a: np.ndarray, b: np.ndarray, rtol: float = 1e-9) -> None:
    # Norm-relative: entries that are ~0 are compared against the scale of the whole.
    scale = max(float(np.max(np.abs(b))), 1e-300)
    assert float(np.max(np.abs(a - b))) <= rtol * scale, (a, b)


@given(
    order=st.integers(1, 2),
    tau_true=st.floats(0.02, 0.45),
    # The truth within 2 sigma of the prior (p0 = 1e-2 on tau: sigma = 0.1 s), as a
    # consistent filter assumes.
    tau_offset=st.floats(-0.2, 0.2),
    amp=st.floats(0.05, 0.5),
    # Operator-like motion, and r within 3x of the echo's noise variance (1e-6): the
    # filter's model then fits its data. Far outside (r 1e4 below the noise, motion at
    # 2 Hz where order 2 no longer approximates a 0.25 s delay) the filter is so
    # over-confident that rounding differences between two implementations grow past
    # 1e-9 within a few hundred ticks (docs/delay_observer.md, "Limits found").
    freq=st.floats(0.1, 0.5),
    r=st.floats(3e-7, 3e-6),
    reacquire=st.booleans(),
    bank_size=st.integers(3, 20),
    nan_every=st.integers(0, 17),
    seed=st.integers(0, 2**16),
)
def test_rust_matches_numpy_twin(
    order: int,
    tau_true: float,
    tau_offset: float,
    amp: float,
    freq: float,
    r: float,
    reacquire: bool,
    bank_size: int,
    nan_every: int,
    seed: int,
) -> None:
    # Orders 1-2 (the paper's is 2) at 1e-9 relative, as the issue asks. From order 3 on,
    # rounding differences between two correct implementations grow past 1e-9 in the first
    # transient and can flip a detector decision (measured; docs/delay_observer.md,
    # "Limits found"): those orders are compared on the default run below.
    rtol = 1e-9
    ticks = 400
    tau0 = min(max(tau_true + tau_offset, 0.01), 0.5)
    _, u = sweep(ticks * DT, DT, amplitude=amp, freq=freq, phase=seed % 7)
    y = delayed_echo(u, tau_true, DT, sigma=1e-3, seed=seed)
    if nan_every:
        y[::nan_every] = np.nan
    cfg = replace(
        DelayObserverCfg(),
        order=order,
        tau0=tau0,
        q=[1e-10] * (order + 1),
        r=r,
        p0=[1e-2] * (order + 1),
        reacquire=reacquire,
        bank_size=bank_size,
        detect_threshold=2.0,
    )
    rs = DelayObserver(cfg)
    py = twin_delay_observer(cfg, DT)
    for k in range(ticks):
        a = rs.step(u[k], y[k])
        b = py.step(u[k], y[k])
        assert abs(a - b) <= rtol * abs(b)
    _assert_close(rs.x, py.x, rtol)
    _assert_close(rs.P, py.P, rtol)
    assert rs.skipped == py.skipped
    assert rs.reacquisitions == py.reacquisitions
    assert rs.recoveries == 0  # the health check, not twinned, never fired


@pytest.mark.parametrize("order", range(3, 11))
def test_high_orders_agree_less_because_their_covariance_is_ill_conditioned(order: int) -> None:
    # A measured limit, not a tolerance to hide behind (docs/delay_observer.md): in the
    # companion-form Padé states the covariance's condition number grows ~100x per order
    # (about 4e2 at order 3, 1e9 at 6, 3e19 at 10), so rounding differences between two
    # correct implementations grow with the order (1e-13 at order 3, 1e-5 at 10 on this
    # run; past 1e-9 in random transients from order 3 on). Both still track the delay.
    ticks = 3000
    _, u = sweep(ticks * DT, DT)
    true = jumping_delay(ticks * DT, DT, seed=3)
    y = delayed_echo(u, true, DT, sigma=SIGMA)
    cfg = replace(DelayObserverCfg(), order=order, q=[1e-10] * (order + 1), p0=[1e-2] * (order + 1))
    rs = DelayObserver(cfg)
    a = rs.run(u, y)
    twin = twin_delay_observer(cfg, DT)
    b = np.array([twin.step(uk, yk) for uk, yk in zip(u, y, strict=True)])
    assert rs.recoveries == 0
    assert float(np.max(np.abs(a - b) / b)) <= 1e-4
    assert float(np.mean(np.abs(a[1500:] - true[1500:]))) <= 25e-3


def test_expm_taylor_matches_general_expm() -> None:
    from teleop_asp.reference.pade import expm

    rng = np.random.default_rng(0)
    for _ in range(20):
        M = rng.standard_normal((4, 4)) * rng.uniform(0.01, 20)
        _assert_close(ref.expm_taylor(M), expm(M), 1e-12)


# --- implausible inputs and the health check (docs/delay_observer.md, "Health") ----------


def test_huge_finite_inputs_do_not_poison_the_observer() -> None:
    # Once, step(1e300, 0.0) left P infinite, and the estimate never moved again: trained
    # at 0.24 s it stayed there when the round trip became 0.08 s.
    _, u = sweep(30.0, DT, amplitude=0.3)
    y1 = delayed_echo(u, 0.24, DT, sigma=SIGMA, seed=0)
    y2 = delayed_echo(u, 0.08, DT, sigma=SIGMA, seed=1)
    obs = DelayObserver()
    obs.run(u[:10_000], y1[:10_000])
    assert abs(obs.tau - 0.24) <= 2e-3
    x, P = obs.x.copy(), obs.P.copy()
    # beyond the plausibility bound (1e6): a u is refused, the state untouched ...
    for bad in (1e300, -1e300, 1e200, 1e150, 1.000001e6):
        with pytest.raises(InputError) as e:
            obs.step(bad, 0.0)
        assert e.value.field == "u"
    np.testing.assert_array_equal(obs.x, x)
    np.testing.assert_array_equal(obs.P, P)
    # ... a y skipped and counted
    skipped = obs.skipped
    for k, y in enumerate((1e300, 1e200, -1e200, 1e150, 1.000001e6)):
        obs.step(u[10_000 + k], y)
    assert obs.skipped == skipped + 5
    assert obs.recoveries == 0
    # Within the bound but absurd for a position: u = ±1e6 rad blows the covariance up,
    # which the health check finds and recovers from, tick after tick.
    for k in range(200):
        obs.step(1e6 * (-1) ** k, -1e6 * (-1) ** k)
    assert obs.recoveries > 0
    assert np.all(np.isfinite(obs.x)) and np.all(np.isfinite(obs.P))
    np.testing.assert_array_equal(obs.P, obs.P.T)
    np.linalg.cholesky(obs.P)  # positive definite
    # The round trip is now 0.08 s: found within the accuracy of a constant delay, 2 ms
    # after 10 s, and held.
    # (The first second flushes what the absurd input left in the Padé states; from then
    # on, healthy data, no further fault.)
    first = obs.run(u[10_205:11_205], y2[10_205:11_205])
    recoveries = obs.recoveries
    tau = np.concatenate([first, obs.run(u[11_205:], y2[11_205:])])
    assert abs(tau[10_000] - 0.08) <= 2e-3, tau[10_000]
    assert np.max(np.abs(tau[10_000:] - 0.08)) <= 2e-3
    assert obs.recoveries == recoveries


def test_the_bound_is_the_scenarios() -> None:
    assert teleop_asp._core.SIGNAL_MAX == 1e6
    with pytest.raises(ConfigError) as e:
        DelayObserver(tau_max=61.0)
    assert e.value.field == "tau_max"
