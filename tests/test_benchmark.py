"""The fair benchmark's statistics and tables (teleop_asp.benchmark, teleop_asp._stats)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from teleop_asp import benchmark as bm
from teleop_asp._stats import wilcoxon_greater


@pytest.mark.parametrize("n", [3, 8, 20])
def test_the_exact_wilcoxon_matches_scipy(n: int) -> None:
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(n)
    for shift in (0.0, 0.5, -0.5):
        x, y = rng.normal(shift, 1, n), rng.normal(0, 1, n)
        want = stats.wilcoxon(x, y, alternative="greater", method="exact").pvalue
        assert wilcoxon_greater(list(x), list(y)) == pytest.approx(want, rel=1e-12)


def test_the_wilcoxon_with_ties_and_inf() -> None:
    stats = pytest.importorskip("scipy.stats")
    x = [0.1, 0.2, 0.2, -0.1, 0.3, 0.3, 0.3, 0.0, 0.5, -0.2, 0.4, 0.1]
    want = stats.wilcoxon(x, [0.0] * 12, alternative="greater", method="approx",
                          correction=True, zero_method="wilcox").pvalue  # fmt: skip
    assert wilcoxon_greater(x, [0.0] * 12) == pytest.approx(want, rel=1e-12)
    # an inadmissible run (inf) ranks above every finite difference; inf against inf ties
    assert wilcoxon_greater([math.inf, 1.0, 2.0], [0.0, 0.0, 4.0]) == 3 / 8  # W+ = 3 + 1
    assert wilcoxon_greater([math.inf, 1.0], [math.inf, 1.0]) == 1.0
    # all five worse: the smallest p of five pairs, 1/32
    assert wilcoxon_greater([1.0, 2, 3, 4, 5], [0.0] * 5) == 1 / 32
    with pytest.raises(ValueError):
        wilcoxon_greater([1.0], [math.nan])


def _rows() -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    for c, base in (("a1", 0.01), ("a2", 0.02)):
        for which, f in (("printed", 1.5), ("paper_tuned", 1.0), ("tuned", 0.8)):
            for s in range(4):
                x = base * f * (1 + 0.1 * s)
                rows.append({
                    "controller": c, "settings": which, "seed": 100 + s,
                    "pos_rmse_free": x, "pos_rmse_contact": 2 * x, "force_rmse_contact": x,
                    "force_rmse_contact_rel": 0.3, "drag_free": 0.005, "saturation": 0.0,
                    "admissible": int(not (c == "a2" and which == "printed" and s == 0)),
                    "benchmark_score": 3 * x / 0.01,
                })  # fmt: skip
    rows[12]["benchmark_score"] = math.inf  # a2 printed, seed 100: inadmissible
    return rows


def test_the_tables_and_the_tests(tmp_path: Path) -> None:
    rows = _rows()
    text = bm.summary_table(rows)
    head = text.splitlines()[0]
    assert head == "| score (4 seeds) | a1 printed | a2 printed | a1 tuned | a2 tuned |"
    assert "| admissible | 4/4 | 3/4 | 4/4 | 4/4 |" in text
    # the mean of 1.5 mrad · (1, 1.1, 1.2, 1.3) x 10, with its Student's t interval
    assert "| free-motion position RMSE (mrad) | 17.2 [" in text
    # the inf run is left out of the benchmark score's mean: the 3 admissible runs of a2
    # printed, 9 · (1.1, 1.2, 1.3), mean 10.8
    score_row = next(x for x in text.splitlines() if x.startswith("| benchmark score"))
    assert score_row.split(" | ")[2].startswith("10.8 [")
    tests = {(t["controller"], t["start"]): t for t in bm.worse_than_start(rows)}
    assert set(tests) == {(c, w) for c in ("a1", "a2") for w in ("printed", "paper_tuned")}
    assert all(not t["worse"] for t in tests.values())  # tuned is better on every seed
    assert tests[("a1", "printed")]["p"] == 1.0  # no pair where tuned is worse
    assert tests[("a1", "printed")]["pairs"] == 4
    back = bm.read_csv(bm.write_csv(rows, tmp_path / "b.csv"))
    assert back == rows  # floats by repr: exact, inf included
    assert "worse at 5 %" in bm.report(rows)


def test_a_worse_tuned_setting_is_found_and_ties_say_nothing() -> None:
    rows = []
    for which, f in (("printed", 1.0), ("paper_tuned", 1.0), ("hand", 2.0), ("tuned", 1.5)):
        for s in range(8):
            rows.append({"controller": "a2", "settings": which, "seed": s,
                         "benchmark_score": f * (1 + 0.01 * s)})  # fmt: skip
    rows += [{"controller": "a3", "settings": w, "seed": s, "benchmark_score": math.inf}
             for w in ("printed", "tuned") for s in range(8)]  # fmt: skip
    tests = bm.worse_than_start(rows)
    by = {(t["controller"], t["start"]): t for t in tests}
    # tuned (1.5) is worse than printed (1.0) on all 8 seeds: p = 1/256
    assert by[("a2", "printed")]["worse"] and by[("a2", "printed")]["p"] == 1 / 256
    assert ("a2", "paper_tuned") not in by  # the same setting as printed: tested once
    assert not by[("a2", "hand")]["worse"] and by[("a2", "hand")]["p"] == 1.0
    a3 = by[("a3", "printed")]
    assert a3["pairs"] == 0 and math.isnan(a3["p"]) and not a3["worse"]
    lines = bm.wilcoxon_lines(tests)
    assert "| a2 | printed | 8 | 0.00391 | **yes** |" in lines
    assert any(x.startswith("| a3 | printed | 0 | n/a | n/a: every seed ties") for x in lines)
