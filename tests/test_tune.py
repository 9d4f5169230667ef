"""The one tuning protocol (teleop_asp.tuning, docs/tuning.md): short studies on short runs."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from teleop_asp import ConfigError, InputError, scenarios
from teleop_asp import tuning as tn

optuna = pytest.importorskip("optuna")

# 2 s of the paper's experiment: the first push reaches the wall at about 1.5 s.
SHORT = scenarios.paper_tuned().replace(duration=2.0)


def test_every_space_holds_its_start_points_and_names_real_settings() -> None:
    for c, space in tn.SPACES.items():
        assert len({t.path for t in space}) == len(space), c
        for t in space:
            assert t.low < t.high and (t.low > 0 or not t.log), (c, t)
        points = tn._start_points(scenarios.paper_tuned(), c, scenarios.paper())
        assert {"printed", "paper_tuned"} <= set(points)
        for p in points.values():
            tn.apply(SHORT, c, p).validate()  # each is a valid scenario of that controller
    # the printed point is the paper's: A1's observers as printed, its gains
    a1 = tn._start_points(scenarios.paper_tuned(), "a1", scenarios.paper())
    assert a1["printed"]["ieaob_s.q[5]"] == 1e-6 and a1["paper_tuned"]["ieaob_s.q[5]"] == 1e-10
    assert a1["printed"]["smc.phi"] == 0.0 and a1["paper_tuned"]["smc.phi"] == 0.01
    # no measurement variance and no structural switch is tunable
    every = {t.path for space in tn.SPACES.values() for t in space}
    assert not any(p.endswith(".r") or "cdob" in p or "enabled" in p for p in every)


def test_apply_refuses_what_is_not_tunable() -> None:
    with pytest.raises(ConfigError) as e:
        tn.apply(SHORT, "a2", {"a2.cdob": 0.0})
    assert e.value.field == "a2.cdob"
    with pytest.raises(ConfigError) as e:
        tn.apply(SHORT, "a9", {})
    assert e.value.field == "controller"


def test_the_objective_is_the_mean_score_at_two_walls() -> None:
    value, scores = tn.objective(SHORT.replace(controller="wave"), [0, 1])
    assert len(scores) == 4 and all(math.isfinite(x) for x in scores)
    assert value == pytest.approx(sum(scores) / 4, rel=1e-15)
    # an inadmissible run anywhere makes the objective inf: A3 as printed is a relay
    value, scores = tn.objective(SHORT.replace(controller="a3"), [0])
    assert value == math.inf and math.inf in scores
    # stopping at the first inadmissible run gives the same value from fewer runs
    early, some = tn.objective(SHORT.replace(controller="a3"), [0, 1], threads=1,
                               stop_early=True)  # fmt: skip
    assert early == math.inf and some == [math.inf]
    same = tn.objective(SHORT.replace(controller="wave"), [0, 1], threads=1, stop_early=True)
    assert same == (value_wave := tn.objective(SHORT.replace(controller="wave"), [0, 1]))
    assert len(value_wave[1]) == 4


def test_a_short_study_starts_from_its_enqueued_points(tmp_path: Path) -> None:
    r = tn.tune(SHORT, "a2", trials=4, seeds=[0], sampler_seed=3)
    assert r.trials == 4 and len(r.values) == 4
    assert list(r.start_points) == ["printed", "paper_tuned", "hand: acceleration gains"]
    assert list(r.start_points.values()) == r.values[:3]
    assert r.best_value == min(r.values) <= min(r.start_points.values())
    assert r.best_so_far()[-1] == r.best_value
    assert r.scenario.controller == "a2" and r.scenario.seed == 0
    # the tuned scenario reproduces the objective of the best trial
    assert tn.objective(r.scenario, [0])[0] == r.best_value
    # the same sampler seed gives the same study
    assert tn.tune(SHORT, "a2", trials=4, seeds=[0], sampler_seed=3).values == r.values
    pytest.importorskip("matplotlib")
    files = tn.write_result(r, tmp_path)
    assert [f.name for f in files] == ["a2.toml", "a2_trials.csv", "a2_convergence.png"]
    back = type(SHORT).load(files[0])
    assert back.gains == r.scenario.gains and back.a2 == r.scenario.a2


def test_a_two_trial_study_and_its_bad_budgets() -> None:
    r = tn.tune(SHORT, "wave", trials=2, seeds=[0])
    assert r.values == list(r.start_points.values())  # only the enqueued points ran
    assert r.improved_late is False  # the last quarter (trial 1) did not improve on trial 0
    with pytest.raises(InputError):
        tn.tune(SHORT, "a2", trials=2, seeds=[0])  # fewer than its three start points
    with pytest.raises(InputError):
        tn.tune(SHORT, "wave", trials=2, seeds=[])


def test_a_study_that_still_improves_late_says_so() -> None:
    assert tn.improved_late([5.0, 4.0, 3.0, 1.0])  # the last quarter (trial 3) improved
    assert not tn.improved_late([5.0, 1.0, 3.0, 2.0])
    assert not tn.improved_late([5.0, 4.0, 3.0, 3.0])  # a tie is no improvement
    assert tn.improved_late([math.inf] * 6 + [9.0, 8.0])  # the first admissible point, late
    assert not tn.improved_late([math.inf] * 8)
    r = tn.TuneResult("a1", 1.0, {}, SHORT, values=[5.0, math.inf, 3.0, 4.0], trials=4)
    assert r.best_so_far() == [5.0, 5.0, 3.0, 3.0]


def test_the_shipped_settings_are_the_studies_best() -> None:
    root = Path(__file__).resolve().parent.parent / "docs" / "results" / "tuning"
    for c in tn.SPACES:
        s = scenarios.tuned(c, seed=7)
        assert (s.controller, s.seed, s.name) == (c, 7, f"tuned_{c}")
        study = tn.read_result(root, c)
        assert study.trials == 800, c  # the budget the doubling rule ended at (docs/tuning.md)
        # the shipped settings are the best trial's, to the bit
        assert {t.path: tn._get(s, t.path) for t in tn.SPACES[c]} == study.best_values, c
        # and the tuned settings on paper_tuned's plant are the shipped scenario itself
        assert tn.tuned_on(scenarios.paper_tuned(), c) == scenarios.tuned(c), c
        short = tn.tuned_on(SHORT, c)
        assert short.duration == SHORT.duration and short.controller == c
        assert s.replace(seed=0, name=study.scenario.name) == study.scenario, c
    # and the best trial's objective is what the code computes, for A1 and A2: to 1e-12,
    # since the studies were scored by the NumPy twin and the objective is now scored in
    # the core (the two agree to 4e-14, tests/test_core_scores.py)
    for c in ("a1", "a2"):
        got = tn.objective(scenarios.tuned(c), range(5))[0]
        assert got == pytest.approx(tn.read_result(root, c).best_value, rel=1e-12, abs=0.0), c
    with pytest.raises(ConfigError):
        scenarios.tuned("a9")


def test_the_tuning_doc_shows_the_shipped_studies() -> None:
    root = Path(__file__).resolve().parent.parent
    studies = {c: tn.read_result(root / "docs" / "results" / "tuning", c) for c in tn.SPACES}
    assert tn.studies_table(studies) in (root / "docs" / "tuning.md").read_text()

def test_a_longer_study_begins_with_the_shorter_one_and_tune_all_runs_it_on() -> None:
    long = tn.tune(SHORT, "a2", trials=8, seeds=[0], sampler_seed=3)
    short = tn.tune(SHORT, "a2", trials=4, seeds=[0], sampler_seed=3)
    assert long.values[:4] == short.values and len(long.params) == 8
    head = long.prefix(4)  # the 4-trial study, read off the 8-trial one
    assert (head.values, head.best_values, head.scenario) == (
        short.values, short.best_values, short.scenario)  # fmt: skip
    assert head.improved_late == short.improved_late
    with pytest.raises(InputError):
        long.prefix(9)
    with pytest.raises(InputError):
        long.prefix(2)  # fewer than its three start points
    # the doubling stops at max_trials, and a run-on study is the longer study
    out = tn.tune_all(SHORT, ("a2",), trials=4, seeds=[0], sampler_seed=3, max_trials=8)
    r = out["a2"]
    assert r.trials in (4, 8) and r.values == long.values[: r.trials]
    assert r.trials == 8 or not short.improved_late
    with pytest.raises(InputError):
        tn.tune_all(SHORT, ("a2",), trials=4, seeds=[0], max_trials=3)


def test_the_trials_file_holds_every_trials_settings(tmp_path: Path) -> None:
    import csv

    r = tn.tune(SHORT, "wave", trials=2, seeds=[0])
    tn.write_result(r, tmp_path, plot=False)
    rows = list(csv.DictReader((tmp_path / "wave_trials.csv").read_text().splitlines()))
    assert [float(x["objective"]) for x in rows] == r.values
    for row, p in zip(rows, r.params, strict=True):
        assert {t.path: float(row[t.path]) for t in tn.SPACES["wave"]} == p


def test_a_study_reads_back_from_its_trials_file_and_tabulates(tmp_path: Path) -> None:
    r = tn.tune(SHORT, "a2", trials=5, seeds=[0], sampler_seed=1)
    tn.write_result(r, tmp_path, plot=False)
    back = tn.read_result(tmp_path, "a2", base=SHORT)
    assert (back.values, back.params, back.best_values) == (r.values, r.params, r.best_values)
    assert back.start_points == r.start_points and back.scenario == r.scenario
    text = tn.studies_table({"a2": back}, budgets=[4])
    head, rule, row = text.splitlines()
    assert head.count("|") == row.count("|") == rule.count("|")
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:2] == ["a2", "7"] and cells[5] == f"{min(r.values[:4]):.3g}"
    assert cells[-2] == str(sum(math.isfinite(v) for v in r.values))
    with pytest.raises(FileNotFoundError):
        tn.read_result(tmp_path, "wave")
    (tmp_path / "wave_trials.csv").write_text((tmp_path / "a2_trials.csv").read_text())
    with pytest.raises(InputError):
        tn.read_result(tmp_path, "wave")  # a2's settings are not wave's
