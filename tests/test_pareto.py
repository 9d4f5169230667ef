"""Accuracy against the stiffest wall (teleop_asp.pareto): the search on known answers, and
a short end-to-end run."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from teleop_asp import InputError, scenarios
from teleop_asp import pareto as pa


def _threshold(stable_below: float, admissible_below: float) -> tuple[list[float], object]:
    asked: list[float] = []

    def evaluate(f: float) -> dict[str, bool]:
        asked.append(f)
        return {"stable": f < stable_below, "admissible": f < admissible_below}

    return asked, evaluate


def test_the_search_finds_a_known_boundary_to_its_resolution() -> None:
    asked, evaluate = _threshold(10.0, 3.0)
    got = pa.stiffest_wall(evaluate, (1.0, 2.0, 4.0, 8.0, 16.0), refine=2)  # type: ignore[arg-type]
    # stable: 8 held, 16 failed; bisection at 8·√2 = 11.3 (fails), then 8·2^(1/4) = 9.51
    assert got["stable"] == pytest.approx(8.0 * 2**0.25, rel=1e-12)
    assert got["stable_failed"] == pytest.approx(8.0 * 2**0.5, rel=1e-12)
    # admissible: 2 held, 4 failed; 2√2 = 2.83 holds, 2·2^(3/4) = 3.36 fails
    assert got["admissible"] == pytest.approx(2.0 * 2**0.5, rel=1e-12)
    assert got["admissible_failed"] == pytest.approx(2.0 * 2**0.75, rel=1e-12)
    assert len(asked) == len(set(asked))  # no wall is run twice
    assert all(got[c] < b <= got[f"{c}_failed"] for c, b in (("stable", 10.0), ("admissible", 3.0)))


def test_a_setting_that_never_holds_or_never_fails() -> None:
    _, never = _threshold(0.0, 0.0)
    got = pa.stiffest_wall(never, (1.0, 2.0))  # type: ignore[arg-type]
    assert got["stable"] == 0.0 and got["stable_failed"] == 1.0
    asked, always = _threshold(math.inf, math.inf)
    got = pa.stiffest_wall(always, (1.0, 2.0, 4.0))  # type: ignore[arg-type]
    assert got["stable"] == 4.0 and got["stable_failed"] == math.inf and asked == [1, 2, 4]
    with pytest.raises(InputError):
        pa.stiffest_wall(always, (2.0, 1.0))  # type: ignore[arg-type]
    with pytest.raises(InputError):
        pa.stiffest_wall(always, ())  # type: ignore[arg-type]


def test_the_settings_shown_are_printed_and_tuned() -> None:
    got = [(c, w) for c, w, _ in pa.settings_of(scenarios.paper_tuned(), ["a1", "wave"])]
    # a baseline's printed and paper_tuned settings are one, shown once
    assert got == [("a1", "printed"), ("a1", "paper_tuned"), ("a1", "tuned"),
                   ("wave", "printed"), ("wave", "tuned")]  # fmt: skip


def test_a_short_search_end_to_end(tmp_path: Path) -> None:
    base = scenarios.paper_tuned().replace(duration=2.0)
    summary, walls = pa.pareto(["wave"], seeds=[0, 1], base=base, factors=(1.0, 4.0), refine=1)
    assert [(r["controller"], r["settings"]) for r in summary] == [("wave", "printed"),
                                                                  ("wave", "tuned")]  # fmt: skip
    for r in summary:
        assert r["seeds"] == 2 and r["pos_rmse_free_lo"] <= r["pos_rmse_free"]
        assert r["stable_k_e"] in (0.0, 1.0, 2.0, 4.0)
        mine = [w for w in walls if w["settings"] == r["settings"]]
        held = [w["k_e"] for w in mine if w["stable"] == 2]
        assert r["stable_k_e"] == (max(held) if held and min(w["k_e"] for w in mine) in held
                                   else 0.0)  # fmt: skip
    text = pa.pareto_table(summary)
    assert text.count("\n") == 3 and "wave | tuned" in text
    pytest.importorskip("matplotlib")
    from teleop_asp.plots import plot_pareto

    assert plot_pareto(summary, tmp_path / "p.png").stat().st_size > 10_000


def test_the_command_writes_its_table_files_and_figure(tmp_path: Path) -> None:
    from teleop_asp.benchmark import read_csv
    from teleop_asp.cli import main

    short = scenarios.paper_tuned().replace(duration=0.5).save(tmp_path / "short.toml")
    out = tmp_path / "out"
    pytest.importorskip("matplotlib")
    assert main(["pareto", str(short), "--seeds", "1", "--out", str(out)]) == 0
    summary = read_csv(out / "pareto.csv")
    assert len(summary) == 14  # six controllers printed and tuned, A1's and direct's paper_tuned
    assert (out / "pareto.md").read_text().count("\n") == 2 + 2 + 14
    walls = read_csv(out / "pareto_walls.csv")
    assert {w["k_e"] for w in walls} >= {1.0}  # the scenario's own wall is always run
    assert (out / "pareto.png").stat().st_size > 10_000
