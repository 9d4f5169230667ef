"""The core's scores (``_core.score``, ``score_many``, ``score_arrays``; Rust,
``sim/score.rs``) against their reference twin :func:`teleop_asp.metrics.compute`.

Every score of every run below is held equal to relative 1e-9; the smallest Gram
eigenvalues (``pe_min_eig``), which are zero to rounding on most runs, to an absolute
floor of 1e-13 times the largest entry of the observer's windowed Gram (a 0 that NumPy's
LAPACK reports as −8e-13, clipped to 0, and the core's eigensolver as +1e-12, of Grams of
entries near 1e6). Booleans and NaN/inf must agree exactly. The runs: every controller on
two seeds, other walls (one out of reach: no contact), network faults, sensor faults, the
estimator trip of ``paper`` and the soft-limit stop of direct force reflection (both hold
the devices for the rest of the run), runs too short for a window, and other options.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import pytest

from faults_bench import bench, both, sensor
from teleop_asp import Run, Scenario, Teleop, _core, batch, metrics, scenarios

REL = 1e-9
PE_FLOOR = 1e-13

CONTROLLERS = ("a1", "a2", "a3", "wave", "tdpa", "direct")

CASES: dict[str, tuple[Scenario, dict[str, float]]] = {}
for _c in CONTROLLERS:
    for _seed in (0, 1):
        CASES[f"{_c}/{_seed}"] = (scenarios.paper_tuned(seed=_seed).replace(controller=_c), {})
CASES.update(
    {
        "paper (estimator trip)": (scenarios.paper(seed=0), {}),
        "stiff wall": (scenarios.paper_tuned(seed=2).replace(**{"wall.k_e": 3.0}), {}),
        "wall out of reach": (
            scenarios.paper_tuned(seed=3).replace(**{"wall.position": 0.9}),
            {},
        ),
        "wave, stiff wall": (
            scenarios.paper_tuned(seed=4).replace(controller="wave", **{"wall.k_e": 3.0}),
            {},
        ),
        "outage both ways": (
            scenarios.paper_tuned(seed=0).replace(**both(outages=[[7.0, 9.0]])),
            {},
        ),
        "outage forward, tdpa": (
            scenarios.paper_tuned(seed=1).replace(
                controller="tdpa", **{"forward.outages": [[3.0, 5.5]]}
            ),
            {},
        ),
        "corrupt 5 %": (scenarios.paper_tuned(seed=2).replace(**both(corrupt=0.05)), {}),
        "corrupt 5 %, a2": (
            scenarios.paper_tuned(seed=2).replace(controller="a2", **both(corrupt=0.05)),
            {},
        ),
        "loss 50 %": (
            scenarios.paper_tuned(seed=3).replace(
                **both(**{"loss.kind": "bernoulli", "loss.p": 0.5})
            ),
            {},
        ),
        "bursts": (scenarios.paper_tuned(seed=4).replace(**both(**bench.GE)), {}),
        "delay spike": (scenarios.paper_tuned(seed=5).replace(**both(**bench.SPIKE)), {}),
        "slave NaN readings": (
            scenarios.paper_tuned(seed=0).replace(**sensor("slave", "nan", 7.0, 7.5)),
            {},
        ),
        "slave +inf readings": (
            scenarios.paper_tuned(seed=1).replace(**sensor("slave", "inf", 2.0, 2.05)),
            {},
        ),
        "master out of range": (
            scenarios.paper_tuned(seed=2).replace(**sensor("master", "offset", 4.0, 4.02, 10.0)),
            {},
        ),
        "short: no PE window": (scenarios.paper_tuned(seed=6).replace(duration=0.6), {}),
        "shorter: no oscillation tick": (scenarios.paper_tuned(seed=6).replace(duration=0.15), {}),
        "other options": (
            scenarios.paper_tuned(seed=7).replace(duration=6.0),
            {"osc_threshold": 0.001, "pe_window": 0.35, "pe_hop": 0.07, "pe_tol": 1e-2},
        ),
        "hop longer than window": (
            scenarios.paper_tuned(seed=8).replace(duration=4.0),
            {"pe_window": 0.25, "pe_hop": 0.6},
        ),
    }
)


def _flat(m: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    for k, v in m.items():
        if k in ("counters", "fault", "seed"):
            continue
        if isinstance(v, dict):
            yield from _flat(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _gram_scales(
    arrays: Mapping[str, Any], s: Scenario, window: float, hop: float
) -> dict[str, float]:
    """Largest entry of each observer's windowed Gram (0 without a finite window)."""
    out = {}
    for obs, (m, a, v, settings, sign) in metrics._PE_OBSERVERS.items():
        if m not in arrays:
            out[obs] = 0.0
            continue
        rows = metrics.regressor_rows(
            arrays[m], arrays[a], arrays[v], getattr(s, settings).eps, sign
        )
        with np.errstate(invalid="ignore", over="ignore"):
            g = np.abs(metrics.windowed_gram(rows, s.dt, window, hop))
        out[obs] = float(np.max(g[np.isfinite(g)], initial=0.0))
    return out


def _worst(core: Mapping[str, Any], ref: Mapping[str, Any], floors: Mapping[str, float]) -> float:
    """The largest relative difference; asserts the rest (keys, bools, NaN, inf, floors)."""
    a, b = dict(_flat(core)), dict(_flat(ref))
    assert list(a) == list(b)
    worst = 0.0
    for k, y in b.items():
        x = a[k]
        if isinstance(y, bool) or isinstance(x, bool):
            assert x is y, (k, x, y)
            continue
        assert isinstance(x, float), (k, x)
        if math.isnan(y) or math.isnan(x) or math.isinf(y) or math.isinf(x):
            assert (math.isnan(x) and math.isnan(y)) or x == y, (k, x, y)
            continue
        diff = abs(x - y)
        if diff == 0.0 or (k in floors and diff <= floors[k]):
            continue
        rel = diff / abs(y) if y != 0.0 else math.inf
        assert rel <= REL, (k, x, y, rel)
        worst = max(worst, rel)
    return worst


@pytest.mark.parametrize("name", list(CASES))
def test_the_core_scores_as_metrics_compute(name: str) -> None:
    s, options = CASES[name]
    scores, arrays, counters, fault, _ = _core.score(s.to_dict(), record=True, **options)
    ref = metrics.compute(arrays, s, counters, **options)
    o = metrics.check_options(**options)
    scale = _gram_scales(arrays, s, o["pe_window"], o["pe_hop"])
    floors = {f"pe_min_eig_by_observer.{k}": PE_FLOOR * v for k, v in scale.items()}
    floors["pe_min_eig"] = PE_FLOOR * max(scale.values())
    _worst(scores, ref, floors)
    # The same scores from the recorded arrays (Run.metrics' path), bit for bit.
    again = _core.score_arrays(s.to_dict(), arrays, int(counters["fault_tick"]), **options)
    assert repr(again) == repr(scores)
    run = Run(s, arrays, counters, fault=fault)
    assert repr(
        {k: v for k, v in run.metrics(**options).items() if k not in ("counters", "fault")}
    ) == repr(scores)


def test_the_cases_cover_what_they_name() -> None:
    seen = {}
    for name in ("paper (estimator trip)", "direct/0", "wall out of reach", "short: no PE window"):
        s, options = CASES[name]
        scores, _, counters, fault, _ = _core.score(s.to_dict(), record=False, **options)
        seen[name] = (scores, counters, fault)
    assert seen["paper (estimator trip)"][2] is not None
    assert seen["paper (estimator trip)"][1]["fault_tick"] > 0
    assert seen["direct/0"][2] is not None
    assert math.isnan(seen["wall out of reach"][0]["force_rmse_contact"])
    assert seen["wall out of reach"][0]["benchmark_score"] == math.inf
    assert math.isnan(seen["short: no PE window"][0]["pe_min_eig"])


def test_without_the_log_the_scores_are_those_with_it() -> None:
    cases = [CASES[n][0] for n in ("a1/0", "wave/1", "paper (estimator trip)", "corrupt 5 %")]
    lean = _core.score_many([s.to_dict() for s in cases], 2)
    for s, (scores, arrays, counters, fault, events) in zip(cases, lean, strict=True):
        assert arrays == {}
        full = _core.score(s.to_dict())
        assert repr(full[0]) == repr(scores)
        assert full[2] == counters and full[3] == fault and full[4] == events


def test_monte_carlo_returns_what_run_metrics_returns() -> None:
    s = scenarios.paper_tuned().replace(duration=2.0)
    out = batch.monte_carlo(s, [3, 1], threads=2, pe_window=0.5)
    for m in out:
        one = Teleop(s.replace(seed=m["seed"])).run().metrics(pe_window=0.5)
        assert repr(m) == repr({**one, "seed": m["seed"]})


def test_a_run_built_by_hand_is_scored_by_the_twin() -> None:
    s = scenarios.paper_tuned().replace(duration=0.5)
    r = Teleop(s).run()
    arrays = r.arrays
    arrays["extra"] = np.zeros(len(r))
    by_hand = Run(s, arrays, r.counters)
    m = by_hand.metrics()
    ref = metrics.compute(arrays, s, r.counters)
    assert repr({k: v for k, v in m.items() if k != "fault"}) == repr(ref)


def test_bad_options_are_refused_as_by_compute() -> None:
    s = scenarios.paper_tuned().replace(duration=0.2)
    r = Teleop(s).run()
    with pytest.raises(metrics.InputError) as e:
        r.metrics(pe_hop=0.0)
    assert e.value.field == "pe_hop"
    with pytest.raises(TypeError):
        r.metrics(nope=1.0)
    with pytest.raises(metrics.InputError) as e:
        batch.monte_carlo(s, [0], osc_threshold=-1.0)
    assert e.value.field == "osc_threshold"
    with pytest.raises(_core_config_error()) as ce:
        _core.score(s.to_dict(), record=False, pe_window=math.inf)
    assert ce.value.field == "pe_window"  # type: ignore[attr-defined]
    with pytest.raises(metrics.InputError) as e:
        _core.score_arrays(s.to_dict(), {"t": r.t}, -1)
    assert e.value.field != "t"


def _core_config_error() -> type[Exception]:
    from teleop_asp import ConfigError

    return ConfigError


def test_packet_ages_of_any_order_are_scored_as_by_compute() -> None:
    # A run built by hand with every recorded array, its packet ages drawn at random
    # (jumping back and forth, NaN, negative, beyond the run): Run.metrics() scores it in
    # the core, looking back over the whole run.
    s = scenarios.paper_tuned(seed=2).replace(duration=3.0)
    r = Teleop(s).run()
    arrays = r.arrays
    rng = np.random.default_rng(5)
    age = rng.uniform(0.0, 1.5, len(r))
    age[rng.random(len(r)) < 0.05] = np.nan
    age[rng.random(len(r)) < 0.01] = -0.1
    age[rng.random(len(r)) < 0.01] = 10.0
    arrays["t1_eff"] = age
    counters = {**r.counters, "fault_tick": 2000}
    m = Run(s, arrays, counters).metrics()
    ref = metrics.compute(arrays, s, counters)
    for k in ("pos_rmse", "pos_rmse_free", "pos_rmse_contact", "force_rmse_contact", "drag_free"):
        assert m[k] == pytest.approx(ref[k], rel=REL, abs=0.0), k
