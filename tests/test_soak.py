"""The soak test's machinery (``_core.soak``, ``teleop_asp.soak``) on a short soak: 200 000
ticks (200 s, 36 periods of the sine, as many wall contacts) of the default scenario. The
full 10^7-tick soak is ``benches/soak.py``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from teleop_asp import _core, scenarios
from teleop_asp.errors import ConfigError, InputError
from teleop_asp.metrics import NAN_BY_DESIGN
from teleop_asp.soak import (
    SOAK_INTENT,
    SoakBounds,
    SoakResult,
    default_scenario,
    soak,
)

TICKS = 200_000
EVERY = 10_000


@pytest.fixture(scope="module")
def result() -> SoakResult:
    return soak(ticks=TICKS, every=EVERY)


def test_the_default_scenario_is_paper_tuned_with_the_sine() -> None:
    s = default_scenario()
    assert s.operator.intent == SOAK_INTENT
    assert s.operator.intent.kind == "sine"
    assert (s.operator.intent.amplitude, s.operator.intent.period) == (0.45, 5.5)
    tuned = scenarios.paper_tuned()
    assert s.replace(name=tuned.name, operator=tuned.operator) == tuned


def test_a_short_soak_is_healthy(result: SoakResult) -> None:
    failed = [k for k, ok in result.checks.items() if not ok]
    assert result.healthy, failed
    assert result.fault is None
    assert result.ticks == TICKS
    assert result.report["duration"] == pytest.approx(200.0)


def test_every_tick_is_finite(result: SoakResult) -> None:
    r = result.report
    assert r["non_finite_ticks"] == 0
    assert r["first_non_finite_tick"] is None
    assert r["first_non_finite_column"] is None
    # The core exempts the same columns as metrics.all_finite.
    assert frozenset(r["nan_by_design"]) == NAN_BY_DESIGN


@pytest.mark.parametrize("sfx", ["_m", "_s", "_v"])
def test_every_covariance_stays_positive_definite(result: SoakResult, sfx: str) -> None:
    r = result.report
    assert r[f"p_not_pd_ticks{sfx}"] == 0
    assert r[f"p_first_not_pd{sfx}"] is None
    assert r[f"p_min_eig{sfx}"] > 0.0
    assert r[f"p_min_corr_eig{sfx}"] > 0.0
    assert 0.0 < r[f"p_max_eig{sfx}"] < 1.0
    assert r[f"p_max_asymmetry{sfx}"] <= 1e-9
    lo, hi = r[f"p_diag_min{sfx}"], r[f"p_diag_max{sfx}"]
    assert lo.shape == hi.shape == (6,)
    assert np.all(lo > 0.0)
    assert np.all(lo <= hi)
    assert np.all(np.isfinite(hi))
    assert r[f"p_max_diag{sfx}"] == hi.max()
    # The sampled eigenvalues are within the extremes, and positive.
    eig = result.samples[f"p_min_eig{sfx}"]
    assert np.all(eig > 0.0)
    assert eig.min() >= r[f"p_min_eig{sfx}"]
    assert np.all(result.samples[f"p_max_diag{sfx}"] <= hi.max())
    # No recovery reset P behind the soak's back.
    assert result.counters.get(f"ieaob{sfx}_health_faults", 0.0) == 0.0
    assert result.counters[f"ieaob{sfx}_recoveries"] == 0.0


def test_torques_stay_within_the_device_limits(result: SoakResult) -> None:
    r = result.report
    s = result.scenario
    assert r["torque_limit_m"] == s.master_device.torque_limit
    assert r["torque_limit_s"] == s.slave_device.torque_limit
    for sfx in ("_m", "_s"):
        assert 0.0 < r[f"max_abs_t{sfx}"] <= r[f"torque_limit{sfx}"]
    # The master never needs its limit; the slave meets it only on wall impacts.
    assert r["saturated_ticks_m"] == 0
    assert r["saturated_ticks_s"] < 0.001 * TICKS


def test_positions_track_and_the_wall_is_met(result: SoakResult) -> None:
    r = result.report
    assert result.q_limit == pytest.approx(0.65)
    assert max(r["max_abs_q_m"], r["max_abs_q_s"]) <= result.q_limit
    assert r["max_abs_q_err"] < 0.1
    # One contact a period at least (the slave may bounce on touching).
    periods = TICKS * 1e-3 / 5.5
    assert r["contact_entries"] >= math.floor(periods)
    assert 0.1 * TICKS < r["contact_ticks"] < 0.5 * TICKS


def test_parameter_estimates_stay_bounded(result: SoakResult) -> None:
    s = result.scenario
    ranges = result.parameter_ranges()
    assert len(ranges) == 9
    for name, (lo, hi, low, high) in ranges.items():
        assert low <= lo <= hi <= high, name
    # The bounds as documented in SoakBounds.
    m_s = s.slave_device.m
    assert ranges["m_hat_s"][2:] == pytest.approx((0.5 * m_s, 2.0 * m_s))
    v_v = s.slave_device.v_v
    assert ranges["vv_hat_s"][2:] == pytest.approx((v_v - 3 * abs(v_v), v_v + 3 * abs(v_v)))
    r = result.report
    # M is identified well within them: the master's known, the slave's within 10 % at
    # the end, from 20 % low.
    assert r["m_hat_m_min"] == pytest.approx(s.master_device.m, rel=1e-3)
    assert r["m_hat_m_max"] == pytest.approx(s.master_device.m, rel=1e-3)
    assert r["m_hat_s_min"] >= 0.75 * m_s
    assert result.samples["m_hat_s"][-1] == pytest.approx(m_s, rel=0.1)
    assert r["m_hat_v_min"] >= 0.75 * m_s


def test_samples_are_decimated_rows(result: SoakResult) -> None:
    n = TICKS // EVERY
    assert set(result.samples) == {
        "t", "q_m", "q_s", "q_intent", "m_hat_m", "m_hat_s", "m_hat_v", "vv_hat_s",
        "vc_hat_s", "t_h_hat", "t_e_hat", "tau_hat", "p_min_eig_m", "p_min_eig_s",
        "p_min_eig_v", "p_max_diag_m", "p_max_diag_s", "p_max_diag_v",
    }  # fmt: skip
    for name, col in result.samples.items():
        assert col.dtype == np.float64 and col.shape == (n,), name
        assert np.all(np.isfinite(col)), name
    t = result.samples["t"]
    np.testing.assert_allclose(t, np.arange(n) * EVERY * 1e-3)
    np.testing.assert_allclose(
        result.samples["q_intent"], 0.45 * np.sin(2 * np.pi * t / 5.5), atol=1e-12
    )


def test_the_summary_is_json(result: SoakResult) -> None:
    import json

    s = result.summary()
    back = json.loads(json.dumps(s, allow_nan=False))
    assert back["healthy"] is True
    assert back["ticks"] == TICKS
    assert back["counters"]["fault_tick"] == -1
    assert set(back["checks"]) == set(result.checks)
    assert back["parameters"]["m_hat_s"]["low"] == pytest.approx(0.0025)


def test_a_tight_bound_fails_the_verdict(result: SoakResult) -> None:
    tight = SoakResult(
        scenario=result.scenario,
        report=result.report,
        samples=result.samples,
        counters=result.counters,
        fault=None,
        wall_time=result.wall_time,
        bounds=SoakBounds(m_ratio=(0.9, 1.1)),
    )
    assert not tight.healthy
    assert not tight.checks["m_hat_s"]
    assert tight.checks["m_hat_m"]


def test_the_soak_is_the_simulated_run() -> None:
    # The same system as simulate: sampled rows equal the logged ones, counters too.
    s = default_scenario(2).replace(duration=3.0)
    arrays, counters, fault, *_ = _core.simulate(s.to_dict())
    out = _core.soak(s, 3000, 250)
    assert fault is None and out["fault"] is None
    for name in ("q_m", "q_s", "m_hat_s", "t_h_hat", "t_e_hat", "tau_hat"):
        np.testing.assert_array_equal(out["samples"][name], arrays[name][::250], name)
    assert out["counters"] == counters
    assert out["m_hat_s_min"] == arrays["m_hat_s"].min()
    assert out["max_abs_t_s"] == np.abs(arrays["t_s"]).max()
    assert out["max_abs_q_m"] == np.abs(arrays["q_m"]).max()


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"ticks": 0}, "ticks"),
        ({"ticks": -5}, "ticks"),
        ({"ticks": True}, "ticks"),
        ({"ticks": 1.5}, "ticks"),
        ({"ticks": "10"}, "ticks"),
        ({"ticks": 10**11}, "ticks"),
        ({"ticks": 10**30}, "ticks"),
        ({"ticks": 10, "every": 0}, "every"),
        ({"ticks": 10, "every": -1}, "every"),
    ],
)
def test_bad_counts_are_refused(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(InputError) as e:
        _core.soak(default_scenario(), **kwargs)
    assert e.value.field == field
    with pytest.raises(InputError) as e:
        soak(**kwargs)
    assert e.value.field == field


def test_a_comparison_controller_is_refused() -> None:
    with pytest.raises(InputError) as e:
        soak(default_scenario().replace(controller="wave"), ticks=10)
    assert e.value.field == "settings"


def test_a_scenario_must_be_a_scenario() -> None:
    with pytest.raises(InputError) as e:
        soak(default_scenario().to_dict(), ticks=10)  # type: ignore[arg-type]
    assert e.value.field == "scenario"


def test_a_bad_scenario_is_a_config_error() -> None:
    d = default_scenario().to_dict()
    d["dt"] = -1.0
    with pytest.raises(ConfigError):
        _core.soak(d, 10)


def test_every_defaults_and_one_tick_runs() -> None:
    out = _core.soak(default_scenario(), 1)
    assert out["every"] == 10_000
    assert out["ticks"] == 1
    assert out["samples"]["t"].shape == (1,)
    assert out["non_finite_ticks"] == 0
