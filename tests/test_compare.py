"""Controllers side by side on the same scenario and seeds; the stiffness sweep; the CLI;
the Student's t intervals."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from teleop_asp import (
    ConfigError,
    InputError,
    Scenario,
    Teleop,
    compare,
    scenarios,
    stiffness_sweep,
)
from teleop_asp._stats import t_cdf, t_ppf
from teleop_asp.cli import main
from teleop_asp.compare import SUMMARY_METRICS, Comparison
from teleop_asp.experiment import _delay_range


def _short() -> Scenario:
    return scenarios.paper_tuned().replace(duration=2.0)


def test_compare_rows_are_the_runs_and_the_summary_their_mean() -> None:
    c = compare(_short(), ["a1", "direct"], [0, 1, 2], threads=2)
    assert c.controllers() == ["a1", "direct"]
    assert [(r["controller"], r["seed"]) for r in c.rows] == [
        (k, s) for k in ("a1", "direct") for s in (0, 1, 2)
    ]
    one = Teleop(_short().replace(controller="direct", seed=1)).run().metrics()
    assert c.rows[4]["pos_rmse"] == one["pos_rmse"]
    mean, lo, hi = c.summary()["a1"]["pos_rmse"]
    vals = [r["pos_rmse"] for r in c.rows[:3]]
    assert mean == pytest.approx(sum(vals) / 3)
    assert lo <= mean <= hi
    assert "| position RMSE (rad) |" in c.to_markdown()
    # the stable fraction comes with its exact binomial interval, not a t interval
    from teleop_asp._stats import clopper_pearson

    k = sum(int(r["stable"]) for r in c.rows[:3])
    assert c.summary()["a1"]["stable"] == clopper_pearson(k, 3)


def test_compare_refuses_unknown_controllers() -> None:
    with pytest.raises(InputError) as e:
        compare(_short(), ["a9"], [0])
    assert e.value.field == "controllers"


def test_stiffness_sweep_orders_direct_reflection_below_a1() -> None:
    # The paper's delays: direct force reflection loses a wall A1 keeps (docs/scenarios.md).
    sw = stiffness_sweep(
        scenarios.paper_tuned().replace(duration=8.0), [0.2, 1.0], ["a1", "direct"], [0, 1]
    )
    assert sw["stable"] == {"a1": [2, 2], "direct": [2, 0]}
    assert sw["stiffest"] == {"a1": 1.0, "direct": 0.2}
    with pytest.raises(InputError):
        stiffness_sweep(_short(), [1.0, 0.5], ["a1"], [0])


def test_cli_compare_and_sweep_write_their_tables(tmp_path: Path) -> None:
    toml = tmp_path / "short.toml"
    _short().save(toml)
    out = tmp_path / "out"
    assert main(["compare", str(toml), "--controllers", "a1", "wave", "--seeds", "2",
                 "--out", str(out)]) == 0  # fmt: skip
    assert "| a1 | wave |" in (out / "compare.md").read_text()
    assert len((out / "compare.csv").read_text().splitlines()) == 5
    assert main(["sweep", str(toml), "--controllers", "a1", "--stiffness", "0.5", "1",
                 "--seeds", "1", "--out", str(out)]) == 0  # fmt: skip
    sw = json.loads((out / "sweep.json").read_text())
    assert sw["stiffnesses"] == [0.5, 1.0] and sw["seeds"] == 1
    assert not math.isnan(sw["stable"]["a1"][0])
    args = ["sweep", str(toml), "--controllers", "direct", "--stiffness", "1", "--seeds", "1"]
    assert main([*args, "--delays", "0:0.001", "0.04:0.2", "--out", str(out)]) == 0
    sws = json.loads((out / "sweep.json").read_text())
    assert [s["delay"] for s in sws] == [[0.0, 0.001], [0.04, 0.2]]
    assert main(["sweep", "--delays", "0.2:0.1", "--out", str(out)]) == 2  # one line
    with pytest.raises(ConfigError) as e:
        _delay_range("0.2:0.1")
    assert e.value.field == "delays"


def test_plot_sweep_writes_the_figure(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from teleop_asp.plots import plot_sweep

    sw = {"stiffnesses": [0.5, 1.0], "seeds": 2, "stable": {"a1": [2, 2], "direct": [2, 0]}}
    p = plot_sweep(sw, tmp_path / "sweep.png")
    assert p.exists() and p.stat().st_size > 5_000


def test_t_quantile_matches_scipy() -> None:
    stats = pytest.importorskip("scipy.stats")
    for df in range(1, 201):
        for p in (0.6, 0.9, 0.95, 0.975, 0.99, 0.995, 0.9995, 0.025, 0.1):
            assert t_ppf(p, df) == pytest.approx(stats.t.ppf(p, df), rel=1e-6), (p, df)
        assert t_cdf(1.7, df) == pytest.approx(stats.t.cdf(1.7, df), rel=1e-9)
    for df in (500, 1000, 1001, 5000, 10**6):  # the expansion beyond df = 1000
        assert t_ppf(0.975, df) == pytest.approx(stats.t.ppf(0.975, df), rel=1e-9)
    assert t_ppf(0.975, 19) == pytest.approx(2.093024, abs=1e-6)
    assert t_ppf(0.5, 7) == 0.0
    with pytest.raises(ValueError):
        t_ppf(1.0, 3)
    with pytest.raises(ValueError):
        t_ppf(0.9, 0)


@pytest.mark.parametrize("n", [2, 3, 5, 20])
def test_intervals_are_students_t(n: int) -> None:
    """20 seeds: the mean ± 2.093 standard errors (1.96 is the normal approximation)."""
    rng = np.random.default_rng(n)
    vals = rng.normal(1.0, 0.3, n)
    c = Comparison(_short(), [{"controller": "a1", "seed": k, **{m: float(v) for m, _ in
                                SUMMARY_METRICS}} for k, v in enumerate(vals)])  # fmt: skip
    mean, lo, hi = c.summary()["a1"]["pos_rmse"]
    se = float(np.std(vals, ddof=1)) / math.sqrt(n)
    assert mean == pytest.approx(float(np.mean(vals)))
    assert (hi - mean) / se == pytest.approx(t_ppf(0.975, n - 1), rel=1e-12)
    assert (mean - lo) / se == pytest.approx(t_ppf(0.975, n - 1), rel=1e-12)
    if n == 20:
        assert (hi - lo) / (2 * se) == pytest.approx(2.093, abs=5e-4)


def test_paired_comparisons_match_scipy_and_holm() -> None:
    stats = pytest.importorskip("scipy.stats")
    from teleop_asp._stats import holm

    rng = np.random.default_rng(4)
    base = rng.normal(10.0, 1.0, 20)
    shifts = {"a2": 1.0, "wave": 0.05, "tdpa": -0.6}
    rows = [{"controller": "a1", "seed": s, "score": float(v), "stable": 1.0}
            for s, v in enumerate(base)]  # fmt: skip
    for c, d in shifts.items():
        rows += [{"controller": c, "seed": s, "score": float(v + d + rng.normal(0, 0.5)),
                  "stable": float(s % 4 != 0)} for s, v in enumerate(base)]  # fmt: skip
    cmp = Comparison(scenarios.paper_tuned(), rows)
    got = cmp.paired("score")
    assert [r["controller"] for r in got] == list(shifts)
    for r in got:
        x = np.array([q["score"] for q in rows if q["controller"] == r["controller"]])
        ref = stats.wilcoxon(x, base, alternative="two-sided", method="exact")
        assert r["p"] == pytest.approx(ref.pvalue, rel=1e-12) and r["pairs"] == 20
        assert r["statistic"] == stats.wilcoxon(x, base, alternative="greater").statistic
        diff = x - base
        half = stats.t.ppf(0.975, 19) * diff.std(ddof=1) / np.sqrt(20)
        assert r["effect"] == pytest.approx(diff.mean(), rel=1e-12)
        assert r["ci"] == pytest.approx((diff.mean() - half, diff.mean() + half), rel=1e-9)
    assert [r["p_holm"] for r in got] == holm([r["p"] for r in got])
    assert got[0]["p_holm"] < 0.05 and got[1]["p_holm"] > 0.05  # a2 differs; wave does not


def test_paired_comparisons_refuse_what_was_not_compared() -> None:
    rows = [{"controller": c, "seed": 0, "score": 1.0} for c in ("a1", "a2")]
    cmp = Comparison(scenarios.paper_tuned(), rows)
    with pytest.raises(InputError):
        cmp.paired("score", baseline="wave")
    with pytest.raises(InputError):
        cmp.paired("nope")
    # one tie: nothing to test, p = 1; an inf score leaves the effect undefined
    assert cmp.paired("score")[0]["p"] == 1.0
    rows[1]["score"] = math.inf
    r = Comparison(scenarios.paper_tuned(), rows).paired("score")[0]
    assert math.isnan(r["effect"]) and r["statistic"] == 1.0


def test_a_comparison_as_a_parquet_table_with_its_provenance(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    import hashlib

    import teleop_asp

    c = compare(_short(), ["a1", "wave"], [3, 4], threads=2)
    table = pq.read_table(c.to_parquet(tmp_path / "c.parquet")).to_pylist()
    assert [(r["controller"], r["seed"]) for r in table] == [
        (k, s) for k in ("a1", "wave") for s in (3, 4)]  # fmt: skip
    assert {r["teleop_asp_version"] for r in table} == {teleop_asp.__version__}
    want = hashlib.sha256(_short().replace(controller="wave", seed=0).to_toml().encode())
    assert {r["scenario_sha256"] for r in table if r["controller"] == "wave"} == {
        want.hexdigest()}  # fmt: skip
    for r, row in zip(table, c.rows, strict=True):  # every score as computed
        for k, v in row.items():
            assert r[k] == v or (isinstance(v, float) and math.isnan(v) and math.isnan(r[k]))


def test_a_sweep_as_a_parquet_table_with_its_provenance(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    import hashlib

    import teleop_asp
    from teleop_asp.compare import delay_sweep, sweep_to_parquet

    sw = stiffness_sweep(_short(), [1.0, 4.0], ["a1", "wave"], [3, 4], threads=2)
    table = pq.read_table(sweep_to_parquet(sw, tmp_path / "s.parquet")).to_pylist()
    assert [(r["controller"], r["k_e"], r["seed"]) for r in table] == [
        (c, k, s) for c in ("a1", "wave") for k in (1.0, 4.0) for s in (3, 4)]  # fmt: skip
    assert {r["teleop_asp_version"] for r in table} == {teleop_asp.__version__}
    want = hashlib.sha256(_short().replace(controller="wave", seed=0, **{"wall.k_e": 4.0})
                          .to_toml().encode()).hexdigest()  # fmt: skip
    assert {r["scenario_sha256"] for r in table
            if r["controller"] == "wave" and r["k_e"] == 4.0} == {want}  # fmt: skip
    # the counts of the sweep are the rows' stable flags
    for c in ("a1", "wave"):
        for i, k in enumerate((1.0, 4.0)):
            mine = [r for r in table if r["controller"] == c and r["k_e"] == k]
            assert sum(r["stable"] for r in mine) == sw["stable"][c][i]
    ds = delay_sweep(_short(), [(0.01, 0.02), (0.04, 0.2)], [1.0], ["a1"], [3], threads=2)
    table = pq.read_table(sweep_to_parquet(ds, tmp_path / "d.parquet")).to_pylist()
    assert [(r["delay_low"], r["delay_high"]) for r in table] == [(0.01, 0.02), (0.04, 0.2)]
    # and the command writes it beside the counts
    path = _short().save(tmp_path / "short.toml")
    assert main(["sweep", str(path), "--controllers", "a1", "--stiffness", "1", "--seeds", "2",
                 "--out", str(tmp_path / "o")]) == 0  # fmt: skip
    assert len(pq.read_table(tmp_path / "o" / "sweep.parquet")) == 2  # seeds 0 and 1
    assert "rows" not in json.loads((tmp_path / "o" / "sweep.json").read_text())
