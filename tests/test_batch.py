"""Many runs at once: the threads of the core give the runs one by one, in order."""

from __future__ import annotations

import numpy as np
import pytest

import teleop_asp as ta
from teleop_asp import InputError, Teleop, _core, scenarios


def test_runs_on_threads_equal_runs_one_by_one() -> None:
    batch = [scenarios.paper_tuned(s).replace(duration=0.8) for s in (3, 1, 2)]
    together = ta.runs(batch, threads=2)
    for s, r in zip(batch, together, strict=True):
        alone = Teleop(s).run()
        assert r.scenario == s
        for k in alone.names:
            np.testing.assert_array_equal(r[k], alone[k], err_msg=k)


def test_monte_carlo_scores_every_seed_in_order() -> None:
    s = scenarios.paper_tuned().replace(duration=1.0)
    out = ta.monte_carlo(s, [5, 0, 7], threads=2, chunk=2)
    assert [m["seed"] for m in out] == [5, 0, 7]
    one = Teleop(s.replace(seed=7)).run().metrics()
    assert out[2]["pos_rmse"] == one["pos_rmse"]


def test_columns_bound_what_comes_back() -> None:
    d = scenarios.paper_tuned().replace(duration=0.2).to_dict()
    [(arrays, counters, fault, _events)] = _core.simulate_many([d], 1, columns=["t", "q_s"])
    assert sorted(arrays) == ["q_s", "t"]
    assert fault is None and counters["ticks"] == 200
    with pytest.raises(InputError) as e:
        _core.simulate_many([d], 1, columns=["nope"])
    assert e.value.field == "columns"


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_bad_thread_counts_are_refused(bad: object) -> None:
    with pytest.raises(InputError) as e:
        ta.runs([scenarios.paper_tuned().replace(duration=0.1)], threads=bad)  # type: ignore[arg-type]
    assert e.value.field == "threads"


def test_map_runs_scores_chunk_by_chunk_in_order() -> None:
    from teleop_asp.batch import map_runs, runs

    short = scenarios.paper_tuned().replace(duration=0.3)
    batch = [short.replace(seed=s) for s in range(6)]  # two chunks of 4 × 1 thread
    held: list[int] = []

    def fn(r: ta.Run) -> tuple[int, float]:
        held.append(r.scenario.seed)
        return r.scenario.seed, float(r.metrics()["pos_rmse"])

    got = map_runs(fn, batch, threads=1)
    assert [s for s, _ in got] == list(range(6)) == held
    assert got == [(r.scenario.seed, float(r.metrics()["pos_rmse"])) for r in runs(batch, 1)]
    assert map_runs(fn, [], threads=1) == []
