"""Controllers side by side: the same scenario, plant, network and seeds for each.

:func:`compare` runs every controller over every seed (on the core's threads) and returns a
:class:`Comparison`: one row of :meth:`teleop_asp.Run.metrics` per controller and seed,
and a summary of mean and 95 % interval (Student's t) per controller. :func:`stiffness_sweep`
finds, per controller, the stiffest wall it keeps stable on every seed.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._progress import Progress
from ._stats import clopper_pearson, holm, mean_interval, wilcoxon_two_sided
from .batch import _plan, _scenario, _scores
from .errors import InputError
from .metrics import scalar_scores
from .scenario import CONTROLLERS, Scenario

__all__ = [
    "SUMMARY_METRICS",
    "Comparison",
    "compare",
    "delay_sweep",
    "held_through",
    "stiffness_sweep",
    "sweep_to_parquet",
]

#: The scores a comparison summarises: (key, label).
SUMMARY_METRICS: tuple[tuple[str, str], ...] = (
    ("stable", "stable (fraction)"),
    ("pos_rmse", "position RMSE (rad)"),
    ("pos_rmse_free", "position RMSE, free (rad)"),
    ("force_rmse_contact", "force RMSE in contact (N·m)"),
    ("force_rmse_contact_rel", "force RMSE / RMS T_e"),
    ("chattering", "chattering (N·m/s)"),
    ("effort", "effort (N²m²s)"),
    ("excursion", "excursion (rad)"),
)

#: Every controller the core runs, in the order of the comparison.
ALL_CONTROLLERS: tuple[str, ...] = ("a1", "a2", "a3", "wave", "tdpa", "direct")


@dataclass
class Comparison:
    """The result of :func:`compare`.

    Attributes
    ----------
    scenario : Scenario
        The scenario every controller ran on (its ``controller`` and ``seed`` replaced).
    rows : list of dict
        One per controller and seed: ``controller``, ``seed`` and the scalar scores of
        :meth:`teleop_asp.Run.metrics` (``stable`` as 0 or 1).
    """

    scenario: Scenario
    rows: list[dict[str, Any]] = field(default_factory=list)

    def controllers(self) -> list[str]:
        """The controllers compared, in order."""
        seen: list[str] = []
        for r in self.rows:
            if r["controller"] not in seen:
                seen.append(r["controller"])
        return seen

    def summary(self) -> dict[str, dict[str, tuple[float, float, float]]]:
        """Per controller and score of :data:`SUMMARY_METRICS`: ``(mean, low, high)``, the
        95 % interval of the mean over the seeds (Student's t; NaN scores, e.g. no
        contact, left out); for ``stable``, the fraction of seeds stable and its
        Clopper–Pearson (exact binomial) 95 % interval.

        Returns
        -------
        dict
        """
        out: dict[str, dict[str, tuple[float, float, float]]] = {}
        for c in self.controllers():
            mine = [r for r in self.rows if r["controller"] == c]
            out[c] = {k: mean_interval([float(r[k]) for r in mine]) for k, _ in SUMMARY_METRICS}
            out[c]["stable"] = clopper_pearson(sum(bool(r["stable"]) for r in mine), len(mine))
        return out

    def paired(self, metric: str, baseline: str = "a1") -> list[dict[str, Any]]:
        """Each other controller against ``baseline`` on ``metric``, paired by seed: the
        two-sided Wilcoxon signed-rank test, Holm's adjustment over the family of those
        tests, and the effect, the mean paired difference (controller − baseline) with its
        95 % interval (Student's t).

        Seeds where either score is NaN (no contact, say) are left out of that pair; an
        infinite score (an inadmissible run's ``benchmark_score``) ranks above every finite
        one in the test, and leaves the effect undefined (NaN).

        Parameters
        ----------
        metric : str
            A scalar score of the rows (``"pos_rmse_free"``, ``"benchmark_score"``...).
        baseline : str, optional
            The controller the others are compared with.

        Returns
        -------
        list of dict
            One per other controller, in order: ``controller``, ``pairs`` (the seeds
            compared), ``statistic`` (``W+``, the sum of the ranks of the positive
            differences), ``p``, ``p_holm``, ``effect``, ``ci`` (``(low, high)``). With no
            pair that differs, ``p`` is 1.

        Raises
        ------
        InputError
            For a baseline that was not compared or a metric the rows do not hold.
        """
        cs = self.controllers()
        if baseline not in cs:
            raise InputError(f"{baseline!r} was not compared; compared: {', '.join(cs)}",
                             field="baseline")  # fmt: skip
        if not self.rows or metric not in self.rows[0]:
            raise InputError(f"no score {metric!r} in the comparison's rows", field="metric")
        by = {c: {r["seed"]: float(r[metric]) for r in self.rows if r["controller"] == c}
              for c in cs}  # fmt: skip
        out: list[dict[str, Any]] = []
        for c in cs:
            if c == baseline:
                continue
            seeds = [s for s in by[c] if s in by[baseline]
                     and not (math.isnan(by[c][s]) or math.isnan(by[baseline][s]))]  # fmt: skip
            x, y = [by[c][s] for s in seeds], [by[baseline][s] for s in seeds]
            finite = all(math.isfinite(v) for v in x + y)
            m, lo, hi = (mean_interval([a - b for a, b in zip(x, y, strict=True)]) if finite
                         else (math.nan, math.nan, math.nan))  # fmt: skip
            out.append({"controller": c, "pairs": len(seeds), "statistic": _w_plus(x, y),
                        "p": wilcoxon_two_sided(x, y) if seeds else math.nan,
                        "effect": m, "ci": (lo, hi)})  # fmt: skip
        for row, adj in zip(out, holm([r["p"] for r in out]), strict=True):
            row["p_holm"] = adj
        return out

    def to_markdown(self) -> str:
        """The summary as a Markdown table: ``mean [low, high]`` per controller and score.

        Returns
        -------
        str
        """
        summ = self.summary()
        cs = self.controllers()
        n = len(self.rows) // max(len(cs), 1)
        lines = [
            f"| score (mean [95 % interval], {n} seeds) | " + " | ".join(cs) + " |",
            "|---|" + "---:|" * len(cs),
        ]
        for k, label in SUMMARY_METRICS:
            cells = []
            for c in cs:
                m, lo, hi = summ[c][k]
                cells.append("n/a" if math.isnan(m) else f"{m:.3g} [{lo:.3g}, {hi:.3g}]")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def to_csv(self, path: str | Path) -> Path:
        """Write the rows as CSV (one line per controller and seed).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        p = Path(path)
        keys = list(self.rows[0]) if self.rows else ["controller", "seed"]
        with p.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(self.rows)
        return p

    def provenance(self) -> list[dict[str, Any]]:
        """The rows with where they came from: ``teleop_asp_version`` (the package that
        ran them) and ``scenario_sha256`` (the SHA-256 of the scenario's TOML text with
        the row's controller and seed 0: one value per controller, shared by its seeds).

        Returns
        -------
        list of dict
        """
        from . import __version__

        digest = {c: _sha256(self.scenario.replace(controller=c)) for c in self.controllers()}
        return [{"teleop_asp_version": __version__, "scenario_sha256": digest[r["controller"]],
                 **r} for r in self.rows]  # fmt: skip

    def to_parquet(self, path: str | Path) -> Path:
        """Write the rows with their provenance (:meth:`provenance`) as a Parquet table,
        one row per controller and seed, one column per score.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
            ``path``, written.

        Raises
        ------
        ImportError
            If pyarrow is not installed (``pip install "teleop-asp[parquet]"``).
        """
        digest = {c: _sha256(self.scenario.replace(controller=c)) for c in self.controllers()}
        return _write_parquet([{"scenario_sha256": digest[r["controller"]], **r}
                               for r in self.rows], path)  # fmt: skip


def _w_plus(x: Sequence[float], y: Sequence[float]) -> float:
    """Wilcoxon's ``W+``: the sum of the (mid)ranks of ``|x − y|`` over the pairs with
    ``x > y``, zero differences dropped (an infinite difference ranks last)."""
    d = [math.inf if math.isinf(a - b) and a > b else -math.inf if math.isinf(a - b) else a - b
         for a, b in zip(x, y, strict=True) if a != b]  # fmt: skip
    order = sorted(abs(v) for v in d)
    rank = {v: (order.index(v) + 1 + len(order) - order[::-1].index(v)) / 2 for v in set(order)}
    return float(sum(rank[abs(v)] for v in d if v > 0))


def _scalar_scores(m: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = dict(scalar_scores(m))
    for who in ("slave", "master", "vim"):
        for k, v in m[f"{who}_param_rel_err"].items():
            out[f"{who}_{k}_rel_err"] = v
    return out


def _check_controllers(controllers: Sequence[str]) -> list[str]:
    cs = list(controllers)
    for c in cs:
        if c not in CONTROLLERS:
            raise InputError(
                f"unknown controller {c!r}: give some of {list(CONTROLLERS)}", field="controllers"
            )
    if not cs:
        raise InputError("no controller to compare", field="controllers")
    return cs


def compare(
    scenario: Scenario,
    controllers: Sequence[str] = ALL_CONTROLLERS,
    seeds: Iterable[int] = range(20),
    *,
    threads: int | None = None,
    progress: bool = False,
    executor: Any = None,
) -> Comparison:
    """Run each controller on ``scenario`` over the same seeds.

    Parameters
    ----------
    scenario : Scenario
        Everything but ``controller`` and ``seed`` is kept.
    controllers : sequence of str, optional
        Default: all six (``"a1", "a2", "a3", "wave", "tdpa", "direct"``).
    seeds : iterable of int, optional
        Default ``range(20)``.
    threads : int or None, optional
        Worker threads of the core (default: the machine's cores).
    progress : bool, optional
        Show ``done/total`` runs on standard error (a bar on a terminal, whole lines
        elsewhere).
    executor : object or None, optional
        Run the seeds on it (:func:`teleop_asp.monte_carlo`'s ``executor``: a
        ``concurrent.futures`` executor or a ``dask.distributed.Client``); the results are
        those of a local run.

    Returns
    -------
    Comparison
    """
    _scenario(scenario, "scenario")
    cs = _check_controllers(controllers)
    plan = _plan(threads, None)
    seed_list = list(seeds)
    result = Comparison(scenario)
    with Progress(len(cs) * len(seed_list), "runs", enabled=progress) as bar:
        for c in cs:
            ms = _scores(scenario.replace(controller=c), seed_list, plan, bar.update, {},
                         executor, threads)  # fmt: skip
            for m in ms:
                row = {"controller": c, "seed": m["seed"]}
                row.update(_scalar_scores(m))
                result.rows.append(row)
    return result


def stiffness_sweep(
    scenario: Scenario,
    stiffnesses: Sequence[float],
    controllers: Sequence[str] = ALL_CONTROLLERS,
    seeds: Iterable[int] = range(5),
    *,
    threads: int | None = None,
    progress: bool = False,
    executor: Any = None,
) -> dict[str, Any]:
    """Per controller, how many seeds stay stable at each wall stiffness, and the stiffest
    wall (of ``stiffnesses``) stable on every seed with every softer one stable too.

    Parameters
    ----------
    scenario : Scenario
        The base scenario (its delays, operator, plant); ``wall.k_e`` is replaced.
    stiffnesses : sequence of float
        Wall stiffnesses, N·m/rad, increasing.
    controllers : sequence of str, optional
    seeds : iterable of int, optional
        Default ``range(5)``.
    threads : int or None, optional
    progress : bool, optional
        Show ``done/total`` sweep points on standard error (a bar on a terminal, whole
        lines elsewhere).
    executor : object or None, optional
        As :func:`compare`'s.

    Returns
    -------
    dict
        ``{"stiffnesses": [...], "seeds": n, "stable": {controller: [count per stiffness]},
        "stiffest": {controller: float or None}, "rows": [...]}``; ``rows`` holds one dict
        per controller, stiffness and seed: ``controller``, ``k_e``, ``seed``,
        ``scenario_sha256`` and the scalar scores (:func:`sweep_to_parquet` writes them).
    """
    cs = _check_controllers(controllers)
    _scenario(scenario, "scenario")
    ks = _stiffnesses(stiffnesses)
    plan = _plan(threads, None)
    seed_list = list(seeds)
    with Progress(len(cs) * len(ks), "sweep points", enabled=progress) as bar:
        return _sweep(scenario, ks, cs, seed_list, plan, bar.update, executor, threads)


def _stiffnesses(stiffnesses: Sequence[float]) -> list[float]:
    try:
        ks = [float(k) for k in stiffnesses]
    except (TypeError, ValueError) as exc:
        raise InputError(f"stiffnesses must be numbers: {exc}", field="stiffnesses") from exc
    if any(b <= a for a, b in itertools.pairwise(ks)) or not ks:
        raise InputError("stiffnesses must be non-empty and increasing", field="stiffnesses")
    return ks


def held_through(walls: Iterable[tuple[float, bool]]) -> tuple[float | None, float | None]:
    """The reading of every stiffest-wall search here: over walls softest first, the
    stiffest that held with every softer one, and the first that did not. It stops at that
    one, so ``walls`` may evaluate lazily (the walls above it are never run).

    Parameters
    ----------
    walls : iterable of (float, bool)
        ``(K_e, held)``, ascending in ``K_e``.

    Returns
    -------
    tuple
        ``(stiffest, failed)``; ``None`` for none.
    """
    top: float | None = None
    for k, ok in walls:
        if not ok:
            return top, k
        top = k
    return top, None


def _sweep(
    scenario: Scenario,
    ks: list[float],
    cs: list[str],
    seed_list: list[int],
    plan: tuple[int, int],
    done: Callable[[int], None],
    executor: Any = None,
    threads: int | None = None,
) -> dict[str, Any]:
    """:func:`stiffness_sweep` of checked arguments, calling ``done(1)`` per point."""
    stable: dict[str, list[int]] = {}
    stiffest: dict[str, float | None] = {}
    rows: list[dict[str, Any]] = []
    for c in cs:
        counts = []
        for k in ks:
            s = scenario.replace(controller=c, **{"wall.k_e": k})
            ms = _scores(s, seed_list, plan, lambda _n: None, {}, executor, threads)
            counts.append(sum(bool(m["stable"]) for m in ms))
            digest = _sha256(s)
            rows += [{"controller": c, "k_e": k, "seed": int(m["seed"]),
                      "scenario_sha256": digest, **_scalar_scores(m)} for m in ms]  # fmt: skip
            done(1)
        stable[c] = counts
        walls = zip(ks, (n == len(seed_list) for n in counts), strict=True)
        stiffest[c], _ = held_through(walls)
    return {"stiffnesses": ks, "seeds": len(seed_list), "stable": stable, "stiffest": stiffest,
            "rows": rows}  # fmt: skip


def _sha256(s: Scenario) -> str:
    """The SHA-256 of ``s``'s TOML text with seed 0 (one value for every seed of it)."""
    return hashlib.sha256(s.replace(seed=0).to_toml().encode()).hexdigest()


def _write_parquet(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """``rows`` with the package's version in front, as a Parquet table at ``path``."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ImportError('Parquet needs pyarrow: pip install "teleop-asp[parquet]"') from exc
    from . import __version__

    full = [{"teleop_asp_version": __version__, **r} for r in rows]
    keys = list(full[0]) if full else ["teleop_asp_version", "controller", "seed"]
    p = Path(path)
    pq.write_table(pa.table({k: [r[k] for r in full] for k in keys}), p)
    return p


def sweep_to_parquet(sweeps: dict[str, Any] | Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Write the runs of a :func:`stiffness_sweep` (or of every sweep of a
    :func:`delay_sweep`) as a Parquet table: one row per controller, wall, delay range and
    seed, with the provenance (``teleop_asp_version``, ``scenario_sha256`` of the swept
    scenario with seed 0), ``k_e``, ``delay_low`` and ``delay_high`` (s; those of a delay
    sweep only) and every scalar score.

    Parameters
    ----------
    sweeps : dict or sequence of dict
    path : str or Path

    Returns
    -------
    Path
        ``path``, written.

    Raises
    ------
    ImportError
        If pyarrow is not installed (``pip install "teleop-asp[parquet]"``).
    """
    parts = [sweeps] if isinstance(sweeps, dict) else list(sweeps)
    rows = []
    for sw in parts:
        lo_hi = {"delay_low": sw["delay"][0], "delay_high": sw["delay"][1]} if "delay" in sw else {}
        rows += [{**lo_hi, **r} for r in sw["rows"]]
    return _write_parquet(rows, path)


def delay_sweep(
    scenario: Scenario,
    delays: Sequence[tuple[float, float]],
    stiffnesses: Sequence[float],
    controllers: Sequence[str] = ALL_CONTROLLERS,
    seeds: Iterable[int] = range(5),
    *,
    threads: int | None = None,
    progress: bool = False,
    executor: Any = None,
) -> list[dict[str, Any]]:
    """:func:`stiffness_sweep` for each range of i.i.d. per-packet delays ``U[low, high]``
    (both ways): how the stiffest stable wall of each controller falls as delays grow.

    Parameters
    ----------
    scenario : Scenario
    delays : sequence of (float, float)
        ``(low, high)`` in seconds, each ``0 <= low <= high``.
    stiffnesses, controllers, seeds, threads, progress, executor
        As :func:`stiffness_sweep`.

    Returns
    -------
    list of dict
        One sweep per range, each with its ``"delay"``.
    """
    _scenario(scenario, "scenario")
    seed_list = list(seeds)
    ranges = []
    for d in delays:
        try:
            lo, hi = d
        except (TypeError, ValueError) as exc:
            raise InputError(
                f"each delay range must be (low, high), got {d!r}", field="delays"
            ) from exc
        ranges.append((lo, hi))
    cs = _check_controllers(controllers)
    ks = _stiffnesses(stiffnesses)
    plan = _plan(threads, None)
    out = []
    with Progress(len(ranges) * len(cs) * len(ks), "sweep points", enabled=progress) as bar:
        for lo, hi in ranges:
            s = scenario.replace(
                **{
                    "forward.delay.kind": "uniform", "forward.delay.low": lo,
                    "forward.delay.high": hi, "feedback.delay.kind": "uniform",
                    "feedback.delay.low": lo, "feedback.delay.high": hi,
                }
            )  # fmt: skip
            sw = _sweep(s, ks, cs, seed_list, plan, bar.update, executor, threads)
            sw["delay"] = [lo, hi]
            out.append(sw)
    return out
