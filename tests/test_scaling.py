"""A Monte-Carlo sent to an executor (teleop_asp.monte_carlo(..., executor=...),
docs/scaling.md): the results of a local run, in seed order, from processes and from a
Dask cluster."""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from typing import Any

import numpy as np
import pytest

from teleop_asp import InputError, monte_carlo, scenarios

SHORT = scenarios.paper_tuned().replace(duration=0.5)
SEEDS = [5, 1, 9, 3, 7]  # not sorted: the order given is the order returned


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, Mapping):
        return isinstance(b, Mapping) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b, equal_nan=True)
    return bool(a == b)


@pytest.fixture(scope="module")
def local() -> list[dict[str, Any]]:
    return monte_carlo(SHORT, SEEDS, threads=1)


def test_processes_give_the_local_results_in_seed_order(local: list[dict[str, Any]]) -> None:
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx) as ex:
        got = monte_carlo(SHORT, SEEDS, executor=ex, chunk=2)
    assert [m["seed"] for m in got] == SEEDS
    assert all(_same(a, b) for a, b in zip(got, local, strict=True))


def test_threads_numpy_seeds_and_bad_executors(local: list[dict[str, Any]]) -> None:
    with ThreadPoolExecutor(2) as ex:
        got = monte_carlo(SHORT, np.array(SEEDS), executor=ex, chunk=3, threads=1)
    assert [m["seed"] for m in got] == SEEDS and all(isinstance(m["seed"], int) for m in got)
    assert all(_same(a, b) for a, b in zip(got, local, strict=True))
    with pytest.raises(InputError) as e:
        monte_carlo(SHORT, SEEDS, executor=object())
    assert e.value.field == "executor"
    with ThreadPoolExecutor(1) as ex:
        for bad in ([1.5], [True], [-1]):
            with pytest.raises(InputError) as e:
                monte_carlo(SHORT, bad, executor=ex)
            assert e.value.field == "seeds"
        with pytest.raises(InputError):
            monte_carlo(SHORT, SEEDS, executor=ex, chunk=0)


def test_a_dask_cluster_gives_the_local_results(local: list[dict[str, Any]]) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:  # fmt: skip
        got = monte_carlo(SHORT, SEEDS, executor=client, chunk=2)
    assert [m["seed"] for m in got] == SEEDS
    assert all(_same(a, b) for a, b in zip(got, local, strict=True))


def test_compare_and_the_sweep_on_an_executor_are_the_local_ones() -> None:
    from teleop_asp import compare, stiffness_sweep

    here = compare(SHORT, ["a1", "wave"], [2, 0], threads=1)
    with ThreadPoolExecutor(2) as ex:
        there = compare(SHORT, ["a1", "wave"], [2, 0], executor=ex)
        sweep = stiffness_sweep(SHORT, [1.0, 8.0], ["wave"], [0, 1], executor=ex)
    assert all(_same(a, b) for a, b in zip(there.rows, here.rows, strict=True))
    local = stiffness_sweep(SHORT, [1.0, 8.0], ["wave"], [0, 1], threads=1)
    rows, local_rows = sweep.pop("rows"), local.pop("rows")
    assert sweep == local  # the counts
    assert all(_same(a, b) for a, b in zip(rows, local_rows, strict=True))  # every run's scores


def test_a_failed_task_cancels_the_others() -> None:
    from concurrent.futures import Future

    class Failing:
        """An executor whose first task fails and whose others never start."""

        def __init__(self) -> None:
            self.futures: list[Future[object]] = []

        def submit(self, fn: object, *args: object) -> Future[object]:
            f: Future[object] = Future()
            if not self.futures:
                f.set_exception(RuntimeError("worker lost"))
            self.futures.append(f)
            return f

    ex = Failing()
    with pytest.raises(RuntimeError, match="worker lost"):
        monte_carlo(SHORT, range(6), executor=ex, chunk=2)
    assert len(ex.futures) == 3 and all(f.cancelled() for f in ex.futures[1:])
