"""The README cannot drift from the runs: its benchmark and ablation tables are those of the
committed results (docs/results/), and a few of those results are recomputed here, exactly.

The full regeneration is its own command, outside CI: ``teleop-asp benchmark --out
docs/results`` and ``teleop-asp ablate --out docs/results`` (tuning never runs in CI:
``teleop-asp tune all``, docs/tuning.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from teleop_asp import Scenario, ablation, benchmark, scenarios

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results"
README = (ROOT / "README.md").read_text()
RECOMPUTED = (100, 101)


def _same(a: dict[str, object], b: dict[str, object]) -> bool:
    for k, v in a.items():
        w = b[k]
        if isinstance(v, float) and isinstance(w, float) and math.isnan(v) and math.isnan(w):
            continue
        if v != w:
            return False
    return set(a) == set(b)


def test_the_readme_shows_the_committed_benchmark() -> None:
    rows = benchmark.read_csv(RESULTS / "benchmark.csv")
    assert sorted({r["seed"] for r in rows}) == list(benchmark.HELD_OUT)
    assert benchmark.summary_table(rows, ("printed", "tuned")) in README
    for line in benchmark.wilcoxon_lines(benchmark.worse_than_start(rows)):
        assert line in README, line


def test_the_committed_benchmark_is_what_the_code_computes() -> None:
    committed = [r for r in benchmark.read_csv(RESULTS / "benchmark.csv")
                 if r["seed"] in RECOMPUTED]  # fmt: skip
    fresh = benchmark.benchmark(seeds=RECOMPUTED)
    key = lambda r: (r["controller"], r["settings"], r["seed"])  # noqa: E731
    assert sorted(map(key, fresh)) == sorted(map(key, committed))
    by = {key(r): r for r in committed}
    for r in fresh:
        assert _same(r, by[key(r)]), key(r)


def _ablation_rows(name: str = "ablation.csv") -> list[dict[str, object]]:
    return benchmark.read_csv(RESULTS / name)


def _assert_recomputed(rows: list[dict[str, object]], cond: str, s: Scenario) -> None:
    """The committed ablation ``rows`` of condition ``cond`` on the seeds RECOMPUTED are
    what :func:`teleop_asp.ablation.ablate` computes of ``s``."""
    committed = {(r["variant"], r["seed"]): r for r in rows
                 if r["condition"] == cond and r["seed"] in RECOMPUTED}  # fmt: skip
    fresh = ablation.ablate(s, seeds=RECOMPUTED)
    assert len(fresh) == len(committed)
    for r in fresh:
        c = dict(committed[(r["variant"], r["seed"])])
        del c["condition"]
        assert _same(r, c), (r["variant"], r["seed"])


def test_the_readme_shows_the_committed_ablation() -> None:
    rows = _ablation_rows()
    for cond in ablation.CONDITIONS:
        mine = [r for r in rows if r["condition"] == cond]
        assert len(mine) == len(ablation.VARIANTS) * 20, cond
        assert ablation.ablation_table(mine) in README, cond


@pytest.mark.parametrize("cond", ablation.CONDITIONS[:1])
def test_the_committed_ablation_is_what_the_code_computes(cond: str) -> None:
    s = ablation.conditions(scenarios.paper_tuned())[cond]
    _assert_recomputed(_ablation_rows(), cond, s)


def test_the_readme_shows_the_ablation_of_the_tuned_a1() -> None:
    rows = _ablation_rows("ablation_tuned_a1/ablation.csv")
    for cond in ablation.CONDITIONS[:2]:
        mine = [r for r in rows if r["condition"] == cond]
        assert ablation.ablation_table(mine) in README, cond
    # and the committed rows are what the code computes, on two seeds at the paper's wall
    _assert_recomputed(rows, ablation.CONDITIONS[0], scenarios.tuned("a1"))


def test_the_readme_shows_the_committed_pareto_search() -> None:
    from teleop_asp import pareto

    summary = benchmark.read_csv(RESULTS / "pareto.csv")
    assert pareto.pareto_table(summary) in README
    # and one setting's walls are what the code computes: the tuned wave's first wall and
    # the stiffest one it held, over the 20 held-out seeds
    walls = [w for w in benchmark.read_csv(RESULTS / "pareto_walls.csv")
             if (w["controller"], w["settings"]) == ("wave", "tuned")]  # fmt: skip
    row = next(r for r in summary if (r["controller"], r["settings"]) == ("wave", "tuned"))
    s = scenarios.tuned("wave")
    from teleop_asp import runs as simulate

    for k_e in sorted({1.0, row["stable_k_e"]} - {0.0}):
        w = next(w for w in walls if w["k_e"] == k_e)
        batch = [s.replace(seed=seed, **{"wall.k_e": k_e}) for seed in benchmark.HELD_OUT]
        assert sum(bool(r.metrics()["stable"]) for r in simulate(batch)) == w["stable"], k_e
    if row["stable_k_e"] > 0:  # the wall the table names held on every seed
        w = next(w for w in walls if w["k_e"] == row["stable_k_e"])
        assert w["stable"] == len(benchmark.HELD_OUT)


def test_the_readme_shows_the_committed_analyses() -> None:
    from teleop_asp.analysis import energy_table, transparency_table

    energy = benchmark.read_csv(RESULTS / "energy.csv")
    assert energy_table(energy) in (RESULTS / "energy.md").read_text()
    z = benchmark.read_csv(RESULTS / "transparency.csv")
    assert transparency_table(z) in README
    from teleop_asp.analysis import zwidth_table

    w = benchmark.read_csv(RESULTS / "zwidth.csv")
    assert zwidth_table(w) in README


def test_the_readme_shows_the_committed_conditions() -> None:
    from teleop_asp.analysis import conditions_paired, conditions_table

    rows = benchmark.read_csv(RESULTS / "conditions.csv")
    scores, delays = conditions_table(rows).split("\n\n")
    assert scores in README and delays in README
    text = (RESULTS / "conditions.md").read_text()
    assert conditions_table(rows) in text and conditions_paired(rows) in text
    # the rows the README quotes from the paired table
    for line in conditions_paired(rows).splitlines():
        if line.startswith("| transport |"):
            assert line in README


REALTIME = RESULTS / "realtime"


def test_the_readme_quotes_the_committed_loopback() -> None:
    import json

    rt = {side: json.loads((REALTIME / side / "realtime.json").read_text())
          for side in ("master", "slave")}  # fmt: skip
    m = json.loads((REALTIME / "metrics.json").read_text())
    sim = json.loads((REALTIME / "sim_seeds.json").read_text())
    assert (REALTIME / "period_histogram.png").stat().st_size > 10_000
    sides = ("master", "slave")

    def row(label: str, keys: tuple[str, ...], sep: str = " / ") -> str:
        cells = [sep.join(f"{rt[s][k]:.0f}" for k in keys) for s in sides]
        return f"| {label} | " + " | ".join(cells) + " |"

    for line in (
        row("ticks (18 000 and the 100-tick ramp)", ("ticks",)),
        row("deadline misses", ("deadline_misses",)),
        row("period p50 / p99 / p99.9 / max (µs)",
            ("period_p50_us", "period_p99_us", "period_p999_us", "period_max_us")),
        row("longest step (µs)", ("step_max_us",)),
        row("datagrams received / accepted", ("packets_rx", "packets_accepted")),
    ):  # fmt: skip
        assert line in README, line
    assert m["stable"] is True
    assert all(rt[s]["ticks"] == 18100 and rt[s]["dt"] == 1e-3 for s in sides)
    pos, force = m["pos_rmse"] * 1e3, m["force_rmse_contact"] * 1e3
    assert (f"position RMSE {pos:.1f} mrad, contact force RMSE {force:.1f} mN·m"
            in README)  # fmt: skip
    p, f = sim["pos_rmse"], sim["force_rmse_contact"]
    assert sim["seeds"] == 20 and sim["duration"] == 18.0
    assert (f"(position [{p['q05'] * 1e3:.1f}, {p['q95'] * 1e3:.1f}] mrad,\n"
            f"force [{f['q05'] * 1e3:.1f}, {f['q95'] * 1e3:.1f}] mN·m)") in README  # fmt: skip
    # "The force is inside the 5–95 % range ..., the position just above it" (within 10 %
    # of the range's top: a loopback that ran away would be far outside).
    assert f["q05"] <= m["force_rmse_contact"] <= f["q95"]
    assert p["q95"] < m["pos_rmse"] <= 1.1 * p["q95"]
