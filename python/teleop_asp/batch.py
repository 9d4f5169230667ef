"""Many runs at once: Monte-Carlo over seeds, split across cores in the Rust core.

:func:`runs` simulates a list of scenarios with ``_core.simulate_many`` (the GIL released,
one run at a time handed to each of ``threads`` worker threads) and returns them as
:class:`~teleop_asp.Run`; :func:`monte_carlo` does so for one scenario over many seeds in
chunks, each run scored in the core as it runs and keeping no column (``record=False``:
its memory does not grow with its length), so that memory stays bounded however many seeds;
given an ``executor`` (any ``concurrent.futures``-style object with ``submit``, a
``dask.distributed.Client`` included) it sends the seeds out in chunks, the scenario as TOML
text, and gathers the results in seed order (docs/scaling.md).
"""

from __future__ import annotations

import operator
import os
from collections.abc import Callable, Iterable, Sequence
from typing import Any, TypeVar

from ._core import score_many, simulate_many
from ._progress import Progress
from .errors import InputError
from .metrics import check_options
from .run import Run
from .scenario import SEED_MAX, Scenario

__all__ = ["MC_RUNS_PER_THREAD", "TASK_SEEDS", "map_runs", "monte_carlo", "runs", "score_runs"]


def _threads(threads: int | None) -> int:
    if threads is None:
        return os.cpu_count() or 1
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InputError(f"threads must be an integer >= 1, got {threads!r}", field="threads")
    # the core never starts more threads than runs; beyond its usize a count would overflow
    return min(threads, _MAX_THREADS)


_MAX_THREADS = 2**32


def _scenario(s: object, field: str) -> Scenario:
    if not isinstance(s, Scenario):
        raise InputError(f"{field} must be a Scenario, not {type(s).__name__}", field=field)
    return s


def runs(scenarios: Sequence[Scenario], threads: int | None = None) -> list[Run]:
    """Simulate scenarios on ``threads`` threads of the core.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Each is validated first.
    threads : int or None, optional
        Worker threads (default: the machine's cores).

    Returns
    -------
    list of Run
        In the order of ``scenarios``.
    """
    configs = [_scenario(s, "scenarios")._validated_dict() for s in scenarios]
    out = simulate_many(configs, _threads(threads))
    return [Run._simulated(s, r) for s, r in zip(scenarios, out, strict=True)]


T = TypeVar("T")


def map_runs(
    fn: Callable[[Run], T], scenarios: Sequence[Scenario], threads: int | None = None
) -> list[T]:
    """``fn`` of the run of each scenario, in their order, simulated in chunks of
    ``4 × threads`` so that only one chunk of recorded runs is held at a time (an audit of
    a thousand 18 s runs would otherwise hold about 6 GB).

    Parameters
    ----------
    fn : callable
        Of a :class:`teleop_asp.Run`; what it returns is kept, the run is not.
    scenarios : sequence of Scenario
    threads : int or None, optional
        Worker threads (default: the machine's cores).

    Returns
    -------
    list
        ``fn``'s results, in the order of ``scenarios``.
    """
    n_threads, size = _plan(threads, None, per_thread=4)
    out: list[T] = []
    for start in range(0, len(scenarios), size):
        out.extend(fn(r) for r in runs(scenarios[start : start + size], n_threads))
    return out


def monte_carlo(
    scenario: Scenario,
    seeds: Iterable[int],
    *,
    threads: int | None = None,
    chunk: int | None = None,
    progress: bool = False,
    executor: Any = None,
    **metrics_options: Any,
) -> list[dict[str, Any]]:
    """The metrics of ``scenario`` over many seeds (the channel and noise change, nothing else).

    Parameters
    ----------
    scenario : Scenario
        The scenario; its ``seed`` is replaced by each of ``seeds``.
    seeds : iterable of int
        The seeds.
    threads : int or None, optional
        Worker threads of the core (default: the machine's cores).
    chunk : int or None, optional
        Runs simulated at once (default :data:`MC_RUNS_PER_THREAD` × ``threads``; with an
        executor, the seeds of one task, default :data:`TASK_SEEDS`); none keeps its
        arrays, each is scored by the core as it runs.
    progress : bool, optional
        Show ``done/total`` on standard error as chunks finish (a bar on a terminal, whole
        lines elsewhere).
    executor : object or None, optional
        Where the chunks run: anything with ``submit(fn, *args)`` returning a future with
        ``result()``, e.g. ``concurrent.futures.ProcessPoolExecutor`` or a
        ``dask.distributed.Client``. Each task rebuilds the scenario from its TOML text and
        runs its chunk on ``threads`` threads of the core (default 1 with an executor: one
        task per worker process). The results are those of a local run, in seed order.
    **metrics_options
        The scoring options of :meth:`teleop_asp.Run.metrics` (checked before any run).

    Returns
    -------
    list of dict
        One :meth:`~teleop_asp.Run.metrics` per seed, in order, each with its ``"seed"``.
    """
    _scenario(scenario, "scenario")
    all_seeds = list(seeds)
    if executor is not None:
        return _distributed(scenario, all_seeds, executor, threads, chunk, progress,
                            metrics_options)  # fmt: skip
    plan = _plan(threads, chunk)
    with Progress(len(all_seeds), "runs", enabled=progress) as bar:
        return _monte_carlo(scenario, all_seeds, plan, bar.update, metrics_options)


#: Seeds per task when a Monte-Carlo goes to an executor: enough that a task's minute of
#: work dwarfs its scheduling and the scenario's trip (hundreds of runs per task).
TASK_SEEDS = 200


def _seed(s: object) -> int:
    """A seed as a plain ``int`` for the trip to a worker (NumPy integers too)."""
    try:
        if isinstance(s, bool):
            raise TypeError
        n = operator.index(s)  # type: ignore[arg-type]
    except TypeError:
        raise InputError(f"a seed must be an integer, got {s!r}", field="seeds") from None
    if not 0 <= n <= SEED_MAX:
        raise InputError(f"a seed must be in [0, {SEED_MAX}], got {n}", field="seeds")
    return n


def _task(
    text: str, seeds: list[int], threads: int, options: dict[str, Any]
) -> list[dict[str, Any]]:
    """One chunk of a distributed Monte-Carlo, as a worker runs it (module-level, so that
    it pickles by reference)."""
    scenario = Scenario.from_toml(text)
    return _monte_carlo(scenario, seeds, _plan(threads, None), lambda n: None, options)


def _scores(
    scenario: Scenario,
    seeds: list[int],
    plan: tuple[int, int],
    done: Callable[[int], None],
    options: dict[str, Any],
    executor: Any = None,
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """The metrics of ``scenario`` over ``seeds``: here by :func:`_monte_carlo`'s ``plan``,
    or on ``executor`` (each task on ``threads`` threads, default 1), calling
    ``done(n)`` as runs are scored."""
    if executor is None:
        return _monte_carlo(scenario, seeds, plan, done, options)
    out = _distributed(scenario, seeds, executor, threads, None, False, options)
    done(len(seeds))
    return out


def _distributed(
    scenario: Scenario,
    seeds: list[int],
    executor: Any,
    threads: int | None,
    chunk: int | None,
    progress: bool,
    options: dict[str, Any],
) -> list[dict[str, Any]]:
    if not callable(getattr(executor, "submit", None)):
        kind = type(executor).__name__
        raise InputError(f"the executor must have a submit method, got {kind}", field="executor")
    n_threads, size = _plan(1 if threads is None else threads,
                            TASK_SEEDS if chunk is None else chunk)  # fmt: skip
    seeds = [_seed(s) for s in seeds]  # refused here, not on a worker
    text = scenario.to_toml()
    parts = [seeds[i : i + size] for i in range(0, len(seeds), size)]
    futures = [executor.submit(_task, text, part, n_threads, options) for part in parts]
    out: list[dict[str, Any]] = []
    try:
        with Progress(len(seeds), "runs", enabled=progress) as bar:
            for part, fut in zip(parts, futures, strict=True):
                out += fut.result()
                bar.update(len(part))
    except BaseException:  # Ctrl-C or a failed task: do not leave the others queued
        for fut in futures:
            fut.cancel()
        raise
    return out


#: Runs per thread in a chunk of a :func:`monte_carlo` (``chunk=None``). Its runs keep no
#: column, so a chunk holds a few kB of scores a run, and a large chunk wastes less at its
#: end, where the threads that have run out of runs wait for the last.
MC_RUNS_PER_THREAD = 32


def _plan(
    threads: int | None, chunk: int | None, per_thread: int = MC_RUNS_PER_THREAD
) -> tuple[int, int]:
    """Threads and runs per chunk, checked: ``chunk`` runs, default ``per_thread × threads``."""
    n_threads = _threads(threads)
    size = per_thread * n_threads if chunk is None else chunk
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise InputError(f"chunk must be an integer >= 1, got {chunk!r}", field="chunk")
    return n_threads, size


def _monte_carlo(
    scenario: Scenario,
    seeds: list[int],
    plan: tuple[int, int],
    done: Callable[[int], None],
    metrics_options: dict[str, Any],
) -> list[dict[str, Any]]:
    """:func:`monte_carlo` with a :func:`_plan`, calling ``done(n)`` as each chunk of ``n``
    runs is scored."""
    n_threads, size = plan
    # Checked before any run: what Run.metrics would refuse (an unknown option: TypeError).
    settings = check_options(**metrics_options)
    # Validated once: the runs differ only in their seed, so each run's settings are the
    # scenario's with that seed (what `replace(seed=s).to_dict()` gives, without the 2 ms
    # a run of copying and validating the whole scenario again).
    base = scenario._validated_dict()
    checked = [_seed(s) for s in seeds]
    out: list[dict[str, Any]] = []
    for start in range(0, len(checked), size):
        batch = checked[start : start + size]
        configs = [dict(base, seed=s) for s in batch]
        for s, m in zip(batch, _score_configs(configs, n_threads, settings), strict=True):
            m["seed"] = s
            out.append(m)
        done(len(batch))
    return out


def score_runs(
    scenarios: Sequence[Scenario], threads: int | None = None, **options: float
) -> list[dict[str, Any]]:
    """The metrics of each scenario's run, scored in the core as it runs with no column
    kept (memory per run O(1)): what :meth:`teleop_asp.Run.metrics` of the recorded run
    returns, bit for bit.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Each is validated first.
    threads : int or None, optional
        Worker threads (default: the machine's cores).
    **options : float
        As :meth:`teleop_asp.Run.metrics`'s.

    Returns
    -------
    list of dict
        In the order of ``scenarios``, each with ``counters`` and ``fault``.
    """
    settings = check_options(**options)
    configs = [_scenario(s, "scenarios")._validated_dict() for s in scenarios]
    return _score_configs(configs, _threads(threads), settings)


def _score_configs(
    configs: list[dict[str, Any]], threads: int, settings: dict[str, Any]
) -> list[dict[str, Any]]:
    """:func:`score_runs` of validated scenarios' dicts, with checked scoring settings."""
    scored = score_many(configs, threads, record=False, **settings)
    out = []
    for scores, _arrays, counters, fault, _events in scored:
        m = dict(scores)
        m["counters"] = dict(counters)
        m["fault"] = fault
        out.append(m)
    return out
