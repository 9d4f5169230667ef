"""One tuning protocol for every controller (docs/tuning.md).

Each controller declares its tunable settings once (:data:`SPACES`: dotted paths, ranges,
log or linear). :func:`tune` searches that space with Optuna's seeded TPE sampler, the same
objective, budget and training seeds for every controller: the mean
``benchmark_score`` (docs/metrics.md) over the training seeds at the scenario's wall and at
a wall four times stiffer, ``inf`` when any of those runs is not ``admissible``. The
printed settings, ``paper_tuned``'s and any documented hand point (:data:`START_POINTS`)
are enqueued as the first trials, so a study can only improve on them. Measurement
variances are not tunable (they stay at the encoder's ``Δ²/12``), nor are structural
switches (``a2.cdob``, ``smc.enabled``: turning a part off is an ablation,
:func:`teleop_asp.ablate`, not a tuning).

Optuna is an optional dependency: ``pip install "teleop-asp[tune]"``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .batch import _threads, score_runs
from .errors import ConfigError, InputError, known
from .scenario import Scenario

__all__ = [
    "LATE_FRACTION",
    "SPACES",
    "START_POINTS",
    "STIFF_WALL_FACTOR",
    "Tunable",
    "TuneResult",
    "apply",
    "improved_late",
    "objective",
    "read_result",
    "studies_table",
    "tune",
    "tune_all",
    "tuned_on",
    "write_result",
]

#: The second wall of the objective is this many times stiffer than the scenario's.
STIFF_WALL_FACTOR = 4.0
#: A study whose best-so-far still improves in this last fraction of its trials has not
#: converged (:attr:`TuneResult.improved_late`).
LATE_FRACTION = 0.25


@dataclass(frozen=True)
class Tunable:
    """One tunable setting.

    Parameters
    ----------
    path : str
        Dotted path as :meth:`Scenario.replace` takes it (``"gains.k_p"``,
        ``"ieaob_s.q[5]"``).
    low, high : float
        The range searched (``low < high``; ``low > 0`` on a log scale).
    log : bool
        Search on a log scale (gains, cut-offs, variances) or a linear one.
    """

    path: str
    low: float
    high: float
    log: bool = True


#: The gains every controller that reads them searches, over the same ranges: a range
#: wide enough for A1's torque gains (printed ``K_p = 0.5``), the baselines' acceleration
#: gains (``K_p = 100`` for A2's own position loop) and a force gain up to four times the
#: transparent one.
_GAINS = (
    Tunable("gains.k_p", 0.05, 1000.0),
    Tunable("gains.k_v", 0.05, 200.0),
    Tunable("gains.k_f", 0.1, 4.0, log=False),
)


def _observers(names: Iterable[str]) -> tuple[Tunable, ...]:
    # The process variances per tick of q, q̇ and T_ext; the parameters' random walks and
    # the measurement variance R are not tuned (R is the encoder's Δ²/12).
    out: list[Tunable] = []
    for obs in names:
        out += [
            Tunable(f"{obs}.q[0]", 1e-16, 1e-6),
            Tunable(f"{obs}.q[1]", 1e-12, 1e-6),
            Tunable(f"{obs}.q[5]", 1e-14, 1e-5),
        ]
    return tuple(out)


#: Each controller's tunable settings. A1: its gains, sliding term and its three
#: observers' process variances; direct force reflection (no predictor, no sliding term,
#: no VIM): its gains and two observers; each baseline: the gains it reads and its own
#: cut-offs and gains (docs/tuning.md says which setting does what).
SPACES: dict[str, tuple[Tunable, ...]] = {
    "a1": (
        *_GAINS,
        Tunable("smc.k_l", 0.01, 20.0),
        Tunable("smc.k_s", 0.01, 20.0),
        Tunable("smc.phi", 0.0, 0.1, log=False),
        *_observers(("ieaob_m", "ieaob_s", "ieaob_v")),
    ),
    "direct": _GAINS + _observers(("ieaob_m", "ieaob_s")),
    "a2": (
        *_GAINS,
        Tunable("a2.g_d", 2.0, 500.0),
        Tunable("a2.g_reac", 2.0, 500.0),
        Tunable("a2.g_c", 2.0, 500.0),
        Tunable("a2.g_v", 20.0, 2000.0),
    ),
    "a3": (
        Tunable("a3.lambda_", 0.5, 50.0),
        Tunable("a3.k_v", 1.0, 500.0),
        Tunable("a3.gamma_n", 0.01, 10.0),
        Tunable("a3.gamma", 0.1, 20.0),
        Tunable("a3.kappa", 1e-4, 1.0),
        Tunable("a3.width", 0.02, 2.0),
        Tunable("a3.d_d", 0.1, 20.0),
        _GAINS[2],  # the force gain of its master
    ),
    "wave": (
        *_GAINS[:2],  # the slave's servo; the wave transform has no force gain
        Tunable("wave.b", 0.005, 2.0),
        Tunable("wave.filter_cutoff", 1.0, 300.0),
        Tunable("wave.drift_gain", 0.0, 50.0, log=False),
        Tunable("wave.observer.bandwidth", 10.0, 400.0),
    ),
    "tdpa": (
        *_GAINS,
        Tunable("tdpa.drift_gain", 0.0, 50.0, log=False),
        Tunable("tdpa.observer.bandwidth", 10.0, 400.0),
    ),
}

#: Documented points enqueued after the printed settings and ``paper_tuned``'s: A2 with
#: gains from its own (acceleration) space, the point that beat A1 on contact position
#: when the comparison was first questioned (issue 13).
START_POINTS: dict[str, dict[str, dict[str, float]]] = {
    "a2": {"hand: acceleration gains": {"gains.k_p": 100.0, "gains.k_v": 20.0}},
}


def apply(base: Scenario, controller: str, values: Mapping[str, float]) -> Scenario:
    """``base`` running ``controller`` with the tunable settings ``values``.

    Parameters
    ----------
    base : Scenario
        The plant, world and network; its settings outside ``values`` are kept.
    controller : str
        One of :data:`teleop_asp.scenario.CONTROLLERS`.
    values : mapping of str to float
        Dotted paths of :data:`SPACES` ``[controller]`` and their values.

    Returns
    -------
    Scenario
        Validated.

    Raises
    ------
    ConfigError
        For an unknown controller, a path outside its space, or an invalid value.
    """
    space = _space(controller)
    names = {t.path for t in space}
    for k in values:
        if k not in names:
            raise ConfigError(
                f"{k!r} is not a tunable setting of {controller!r}; tunable: "
                f"{', '.join(sorted(names))}",
                field=k,
            )
    return base.replace(controller=controller, **{k: float(v) for k, v in values.items()})


def tuned_on(base: Scenario, controller: str) -> Scenario:
    """``base`` running ``controller`` with its shipped tuned settings
    (:func:`teleop_asp.scenarios.tuned`): the tunable ones only, so that the plant, world,
    network and duration are ``base``'s (on ``paper_tuned`` it is the shipped scenario,
    tested).

    Parameters
    ----------
    base : Scenario
    controller : str
        One of :data:`SPACES`.

    Returns
    -------
    Scenario
        Named ``"tuned_<controller>"``.
    """
    from . import scenarios

    shipped = scenarios.tuned(controller)
    point = {t.path: _get(shipped, t.path) for t in _space(controller)}
    return apply(base, controller, point).replace(name=shipped.name)


def _space(controller: str) -> tuple[Tunable, ...]:
    return known(SPACES, controller, "controller", "controller")


def _walls(base: Scenario) -> tuple[float, float]:
    return base.wall.k_e, STIFF_WALL_FACTOR * base.wall.k_e


def objective(
    scenario: Scenario,
    seeds: Iterable[int],
    *,
    threads: int | None = None,
    stop_early: bool = False,
) -> tuple[float, list[float]]:
    """The tuning objective of one setting of a controller.

    Parameters
    ----------
    scenario : Scenario
        The controller and its settings on the plant (its wall is the first).
    seeds : iterable of int
        The seeds, each run at the scenario's wall and at one :data:`STIFF_WALL_FACTOR`
        times stiffer.
    threads : int or None, optional
        Worker threads of the core (default: the machine's cores).
    stop_early : bool, optional
        Run ``threads`` runs at a time and stop at the first inadmissible one: the value
        is ``inf`` whatever the others score (:func:`tune` does; the value is the same).

    Returns
    -------
    value : float
        The mean ``benchmark_score`` of the runs; ``inf`` if any is not admissible.
    scores : list of float
        Each run's ``benchmark_score``, walls outer, seeds inner (with ``stop_early``,
        those run).

    Raises
    ------
    InputError
        With no seed.
    """
    seeds = list(seeds)
    if not seeds:
        raise InputError("the objective needs at least one seed", field="seeds")
    batch = [scenario.replace(seed=s, **{"wall.k_e": k}) for k in _walls(scenario) for s in seeds]
    step = _threads(threads) if stop_early else len(batch)
    scores: list[float] = []
    for i in range(0, len(batch), step):
        scores += [float(m["benchmark_score"]) for m in score_runs(batch[i : i + step], threads)]
        if not all(math.isfinite(x) for x in scores):
            return math.inf, scores
    return sum(scores) / len(scores), scores


@dataclass
class TuneResult:
    """What :func:`tune` found.

    Attributes
    ----------
    controller : str
    best_value : float
        The objective of the best trial (``inf`` if no trial was admissible).
    best_values : dict of str to float
        Its tunable settings.
    scenario : Scenario
        The base scenario with them (``apply``), seed 0.
    values : list of float
        The objective of every trial, in order (``inf`` for an inadmissible or invalid
        setting).
    start_points : dict of str to float
        The objective of each enqueued point, by name (``"printed"``, ``"paper_tuned"``,
        the documented hand points).
    trials : int
    seeds : list of int
    improved_late : bool
        Whether the best-so-far improved in the last :data:`LATE_FRACTION` of the trials
        (the study has not converged: rerun it with twice the budget).
    params : list of dict of str to float
        The tunable settings of every trial, in order.
    """

    controller: str
    best_value: float
    best_values: dict[str, float]
    scenario: Scenario
    values: list[float] = field(default_factory=list)
    start_points: dict[str, float] = field(default_factory=dict)
    trials: int = 0
    seeds: list[int] = field(default_factory=list)
    improved_late: bool = False
    params: list[dict[str, float]] = field(default_factory=list)

    def prefix(self, trials: int) -> TuneResult:
        """The study as it stood after its first ``trials`` trials (the ``trials``-trial
        study, the sampler not knowing the budget).

        Parameters
        ----------
        trials : int
            At least the number of start points, at most :attr:`trials`.

        Returns
        -------
        TuneResult
        """
        if not len(self.start_points) <= trials <= len(self.values) == len(self.params):
            raise InputError(f"a prefix of {trials} trials of a {len(self.values)}-trial "
                             "study with its parameters", field="trials")  # fmt: skip
        values, params = self.values[:trials], self.params[:trials]
        best = min(range(trials), key=lambda i: values[i])
        return TuneResult(
            controller=self.controller,
            best_value=values[best],
            best_values=dict(params[best]),
            scenario=self.scenario.replace(**{k: float(v) for k, v in params[best].items()}),
            values=values,
            start_points=self.start_points,
            trials=trials,
            seeds=self.seeds,
            improved_late=improved_late(values),
            params=params,
        )

    def best_so_far(self) -> list[float]:
        """The best objective after each trial.

        Returns
        -------
        list of float, length ``trials``
        """
        out: list[float] = []
        best = math.inf
        for v in self.values:
            best = min(best, v)
            out.append(best)
        return out


def _get(s: Scenario, path: str) -> float:
    """The value at a dotted path of :data:`SPACES` (``"ieaob_s.q[5]"``)."""
    obj: Any = s
    for part in path.split("."):
        name, _, index = part.partition("[")
        obj = getattr(obj, name)
        if index:
            obj = obj[int(index.rstrip("]"))]
    return float(obj)


def _start_points(
    base: Scenario, controller: str, printed: Scenario
) -> dict[str, dict[str, float]]:
    """The enqueued points: the printed settings, ``base``'s, and the documented ones."""
    space = _space(controller)
    points: dict[str, dict[str, float]] = {}
    for name, s in (("printed", printed), ("paper_tuned", base)):
        points[name] = {t.path: _get(s, t.path) for t in space}
    for name, changes in START_POINTS.get(controller, {}).items():
        points[name] = {**points["paper_tuned"], **changes}
    for name, p in points.items():  # a space must hold its own start points
        for t in space:
            if not t.low <= p[t.path] <= t.high:
                raise AssertionError(f"{controller}: {name}'s {t.path} = {p[t.path]} is outside "
                                     f"[{t.low}, {t.high}]")  # fmt: skip
    return points


def improved_late(values: Sequence[float]) -> bool:
    """Whether the best objective of the last :data:`LATE_FRACTION` of the trials is below
    the best before them (a study that has not converged).

    Parameters
    ----------
    values : sequence of float
        The objectives, in trial order.

    Returns
    -------
    bool
    """
    late = math.ceil(len(values) * (1.0 - LATE_FRACTION))
    return min(values[late:], default=math.inf) < min(values[:late], default=math.inf)


class _Study:
    """One seeded study that can be run on: Optuna's TPE does not know the budget, so the
    first ``n`` trials of a longer study are the ``n``-trial study, and doubling a budget
    costs only the new trials."""

    def __init__(
        self,
        scenario: Scenario,
        controller: str,
        seeds: Sequence[int],
        sampler_seed: int,
        printed: Scenario | None,
        threads: int | None,
    ) -> None:
        import optuna

        from . import scenarios

        self.space = _space(controller)
        self.scenario, self.controller, self.threads = scenario, controller, threads
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise InputError("tuning needs at least one training seed", field="seeds")
        self.starts = _start_points(scenario, controller, printed or scenarios.paper())
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.study = optuna.create_study(
            direction="minimize", sampler=optuna.samplers.TPESampler(seed=sampler_seed)
        )
        for p in self.starts.values():
            self.study.enqueue_trial(p, skip_if_exists=False)
        self.values: list[float] = []
        self.params: list[dict[str, float]] = []

    def check_budget(self, trials: object) -> int:
        if isinstance(trials, bool) or not isinstance(trials, int) or trials < len(self.starts):
            raise InputError(
                f"trials must be an integer >= {len(self.starts)} (the start points), "
                f"got {trials!r}",
                field="trials",
            )
        return trials

    def run_to(self, trials: int, progress: bool) -> None:
        from ._progress import Progress

        todo = trials - len(self.values)
        with Progress(max(todo, 0), f"tune {self.controller}", enabled=progress) as bar:
            for _ in range(todo):
                trial = self.study.ask()
                point = {t.path: trial.suggest_float(t.path, t.low, t.high, log=t.log)
                         for t in self.space}  # fmt: skip
                try:
                    setting = apply(self.scenario, self.controller, point)
                    value, _ = objective(setting, self.seeds, threads=self.threads,
                                         stop_early=True)  # fmt: skip
                except ConfigError:  # a setting the core refuses (an unstable integrator)
                    value = math.inf
                self.study.tell(trial, value)
                self.values.append(value)
                self.params.append(point)
                bar.update(1)

    def result(self, trials: int) -> TuneResult:
        return _study(self.scenario, self.controller, self.values, self.params, self.starts,
                      self.seeds).prefix(trials)  # fmt: skip


def _study(
    base: Scenario,
    controller: str,
    values: list[float],
    params: list[dict[str, float]],
    starts: Mapping[str, object],
    seeds: Sequence[int] = (),
) -> TuneResult:
    """A whole study as a :class:`TuneResult` (its best still to read: :meth:`prefix`)."""
    return TuneResult(
        controller=controller,
        best_value=math.inf,
        best_values={},
        scenario=base.replace(controller=controller, seed=0),
        values=values,
        params=params,
        start_points=dict(zip(starts, values[: len(starts)], strict=True)),
        trials=len(values),
        seeds=list(seeds),
    )


def _optuna() -> None:
    try:
        import optuna  # noqa: F401
    except ImportError as exc:
        raise ImportError('tuning needs Optuna: pip install "teleop-asp[tune]"') from exc


def tune(
    scenario: Scenario,
    controller: str,
    trials: int = 200,
    seeds: Sequence[int] = range(5),
    sampler_seed: int = 0,
    *,
    printed: Scenario | None = None,
    threads: int | None = None,
    progress: bool = False,
) -> TuneResult:
    """Tune ``controller`` on ``scenario`` by the one protocol (docs/tuning.md).

    Parameters
    ----------
    scenario : Scenario
        The plant, world and network, and the settings the study starts from (normally
        ``scenarios.paper_tuned()``).
    controller : str
        One of :data:`SPACES`.
    trials : int, optional
        The budget, the enqueued start points included (at least their number).
    seeds : sequence of int, optional
        The training seeds (evaluate on others).
    sampler_seed : int, optional
        Seed of the TPE sampler: a study is reproducible, and its first ``n`` trials are
        the ``n``-trial study.
    printed : Scenario or None, optional
        Where the printed settings are read (default ``scenarios.paper()``).
    threads : int or None, optional
        Worker threads of the core.
    progress : bool, optional
        Show a progress bar.

    Returns
    -------
    TuneResult

    Raises
    ------
    ImportError
        If Optuna is not installed (``pip install "teleop-asp[tune]"``).
    ConfigError
        For an unknown controller.
    InputError
        For a budget smaller than the start points, or no seed.
    """
    _optuna()
    study = _Study(scenario, controller, seeds, sampler_seed, printed, threads)
    study.run_to(study.check_budget(trials), progress)
    return study.result(trials)


def tune_all(
    scenario: Scenario,
    controllers: Sequence[str] = tuple(SPACES),
    trials: int = 200,
    seeds: Sequence[int] = range(5),
    sampler_seed: int = 0,
    *,
    max_trials: int | None = None,
    threads: int | None = None,
    progress: bool = False,
) -> dict[str, TuneResult]:
    """:func:`tune` every controller with the same budget, seeds and sampler seed; while
    any study still improved in its last quarter, every study runs on to twice the budget,
    up to ``max_trials``.

    A doubled study is the same study run on (its first trials are the shorter study), so
    the doubling costs only the new trials.

    Parameters
    ----------
    scenario : Scenario
    controllers : sequence of str, optional
    trials : int, optional
        The first budget.
    seeds : sequence of int, optional
        The training seeds.
    sampler_seed : int, optional
    max_trials : int or None, optional
        The largest budget (default ``2 * trials``: double once).
    threads : int or None, optional
    progress : bool, optional

    Returns
    -------
    dict of str to TuneResult
        By controller, at the budget all of them ended with.

    Raises
    ------
    InputError
        For a budget smaller than a controller's start points, or ``max_trials < trials``.
    """
    _optuna()
    studies = {c: _Study(scenario, c, seeds, sampler_seed, None, threads) for c in controllers}
    for st in studies.values():
        st.check_budget(trials)
    top = 2 * trials if max_trials is None else max_trials
    if isinstance(top, bool) or not isinstance(top, int) or top < trials:
        raise InputError(f"max_trials must be an integer >= trials ({trials}), got {top!r}",
                         field="max_trials")  # fmt: skip
    budget = trials
    while True:
        for st in studies.values():
            st.run_to(budget, progress)
        out = {c: st.result(budget) for c, st in studies.items()}
        if 2 * budget > top or not any(r.improved_late for r in out.values()):
            return out
        budget *= 2


def write_result(result: TuneResult, out: Path, *, plot: bool = True) -> list[Path]:
    """Write a study: the tuned scenario, its trials, its convergence figure.

    Parameters
    ----------
    result : TuneResult
    out : Path
        Directory (created).
    plot : bool, optional
        Also draw ``<controller>_convergence.png`` (needs matplotlib).

    Returns
    -------
    list of Path
        The files written.
    """
    import csv

    out.mkdir(parents=True, exist_ok=True)
    c = result.controller
    files = [result.scenario.replace(name=f"tuned_{c}").save(out / f"{c}.toml")]
    with (out / f"{c}_trials.csv").open("w", newline="") as f:
        w = csv.writer(f)
        names = [t.path for t in _space(c)]
        w.writerow(["trial", "objective", "best_so_far", *names])
        params = result.params or [{} for _ in result.values]
        for i, (v, b, p) in enumerate(zip(result.values, result.best_so_far(), params,
                                          strict=True)):  # fmt: skip
            w.writerow([i, repr(v), repr(b), *(repr(p[n]) if n in p else "" for n in names)])
    files.append(out / f"{c}_trials.csv")
    if plot:
        from .plots import plot_convergence

        files.append(plot_convergence(result, out / f"{c}_convergence.png"))
    return files


def read_result(
    directory: str | Path, controller: str, base: Scenario | None = None
) -> TuneResult:
    """A study back from the trials file :func:`write_result` wrote.

    Parameters
    ----------
    directory : str or Path
        Where ``<controller>_trials.csv`` is.
    controller : str
    base : Scenario or None, optional
        The scenario the study ran on (default ``scenarios.paper_tuned()``): the start
        points are read from it, the best trial's scenario is built on it.

    Returns
    -------
    TuneResult
        With every trial's objective and settings; ``seeds`` is empty (the file does not
        name them).

    Raises
    ------
    InputError
        If the file lacks a tunable setting's column or holds no trial.
    """
    import csv

    from . import scenarios

    base = base or scenarios.paper_tuned()
    space = _space(controller)
    path = Path(directory) / f"{controller}_trials.csv"
    rows = list(csv.DictReader(path.read_text().splitlines()))
    if not rows or any(t.path not in rows[0] for t in space):
        raise InputError(f"{path} holds no trials with the settings of {controller!r}",
                         field="directory")  # fmt: skip
    values = [float(r["objective"]) for r in rows]
    params = [{t.path: float(r[t.path]) for t in space} for r in rows]
    starts = _start_points(base, controller, scenarios.paper())
    return _study(base, controller, values, params, starts).prefix(len(values))


def _late_gain(values: Sequence[float]) -> str:
    late = math.ceil(len(values) * (1.0 - LATE_FRACTION))
    before, after = min(values[:late], default=math.inf), min(values, default=math.inf)
    if not after < before:
        return "no"
    if math.isinf(before):
        return "yes (first admissible trial)"
    return f"yes (−{100.0 * (before - after) / before:.2g} % after trial {late - 1})"


def studies_table(results: Mapping[str, TuneResult], budgets: Sequence[int] = ()) -> str:
    """The table of docs/tuning.md: per controller, the size of its space, the objective
    of each start point, the best after each budget of ``budgets`` (a prefix of the
    study), the best trial, the admissible trials and whether the last quarter still
    improved.

    Parameters
    ----------
    results : mapping of str to TuneResult
        By controller, every study at the same budget.
    budgets : sequence of int, optional
        Shorter budgets to show (default: the halvings down to 200).

    Returns
    -------
    str
    """
    n = max(r.trials for r in results.values())
    shown = list(budgets) or [b for b in (200, 400, 800, 1600) if b < n]
    names = list(dict.fromkeys(k for r in results.values() for k in r.start_points))
    head = (["controller", "settings searched", *names]
            + [f"best of {b}" for b in shown]
            + [f"best of {n} (trial)", "admissible trials",
               f"still improving in the last quarter of {n}"])  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 2) + "---|"]
    for c, r in results.items():
        best = min(range(len(r.values)), key=lambda i: r.values[i])
        cells = [c, str(len(_space(c)))]
        cells += [f"{r.start_points[k]:.3g}" if k in r.start_points else "" for k in names]
        cells += [f"{min(r.values[:b]):.3g}" for b in shown]
        cells += [f"{r.values[best]:.3g} ({best})" if math.isfinite(r.values[best]) else "inf",
                  str(sum(math.isfinite(v) for v in r.values)), _late_gain(r.values)]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
