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
    assert head == "| score (4 held-out seeds) | a1 printed | a2 printed | a1 tuned | a2 tuned |"
    assert "| admissible | 4/4 | 3/4 | 4/4 | 4/4 |" in text
    # the mean of 1.5 mrad · (1, 1.1, 1.2, 1.3) x 10, with its Student's t interval
    assert "| free-motion position RMSE (mrad) | 17.2 [" in text
    # the inf run is left out of the benchmark score's mean: 3 runs of a2 printed
    assert "| benchmark score (admissible runs) |" in text
    tests = {(t["controller"], t["start"]): t for t in bm.worse_than_start(rows)}
    assert set(tests) == {(c, w) for c in ("a1", "a2") for w in ("printed", "paper_tuned")}
    assert all(not t["worse"] for t in tests.values())  # tuned is better on every seed
    assert tests[("a1", "printed")]["p"] == 1.0  # no pair where tuned is worse
    back = bm.read_csv(bm.write_csv(rows, tmp_path / "b.csv"))
    assert back == rows  # floats by repr: exact, inf included
    assert "worse at 5 %" in bm.report(rows)
