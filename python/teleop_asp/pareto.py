"""Accuracy against the stiffest wall: the trade-off a controller's settings buy (README
"The comparison controllers", docs/tuning.md).

For each controller as printed and as tuned (and A1's and direct force reflection's
``paper_tuned``), :func:`pareto`
finds the stiffest wall it keeps stable on every held-out seed, and the stiffest it keeps
admissible (stable, with no motor at its limit on more than 20 % of ticks), and puts them
beside its free-motion position error and absolute contact-force error at the paper's wall
(over the same seeds). A setting that tracks well only at a soft wall, or renders a stiff
wall only by tracking poorly, shows as such.

The walls searched are the paper's ``K_e`` times :data:`WALL_FACTORS`, softest first; the
search stops at the first wall where a seed fails, and bisects (on a log scale,
:data:`REFINE` times) between it and the last wall that held. Stability need not be
monotone in ``K_e``; the reading taken is "the stiffest wall such that it and every softer
wall of the grid held", and the walls above it are not searched.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from ._stats import mean_interval
from .batch import score_runs
from .compare import held_through
from .errors import InputError
from .metrics import scalar_scores
from .scenario import Scenario

__all__ = ["REFINE", "WALL_FACTORS", "pareto", "pareto_table", "settings_of", "stiffest_wall"]

#: The walls searched, as multiples of the scenario's ``K_e`` (1 N·m/rad in the paper).
WALL_FACTORS: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0)
#: Bisection steps between the last wall that held and the first that failed (each halves
#: the log-ratio: 2 steps give a factor of 2^(1/4) ≈ 1.19).
REFINE = 2

_CRITERIA = ("stable", "admissible")


def _walls_of(rows: Sequence[dict[str, Any]]) -> dict[str, bool]:
    return {c: all(bool(r[c]) for r in rows) for c in _CRITERIA}


def stiffest_wall(
    evaluate: Callable[[float], dict[str, bool]],
    factors: Sequence[float] = WALL_FACTORS,
    refine: int = REFINE,
) -> dict[str, float]:
    """The stiffest wall factor that holds, for each criterion, by the search of this
    module's docstring.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(factor)`` gives ``{"stable": bool, "admissible": bool}``: whether every
        seed held at that wall.
    factors : sequence of float, optional
        The grid, ascending, positive.
    refine : int, optional
        Bisection steps.

    Returns
    -------
    dict of str to float
        ``stable``, ``admissible``: the stiffest factor that held (0 when the softest
        failed); ``stable_failed``, ``admissible_failed``: the softest factor searched
        that failed (``inf`` when none did).
    """
    if not factors or any(not f > 0 for f in factors) or list(factors) != sorted(factors):
        raise InputError("the wall factors must be positive and ascending", field="factors")
    cache: dict[float, dict[str, bool]] = {}

    def held(f: float, c: str) -> bool:
        if f not in cache:
            cache[f] = evaluate(f)
        return cache[f][c]

    out: dict[str, float] = {}
    for c in _CRITERIA:
        top, failed = held_through((f, held(f, c)) for f in factors)
        ok = 0.0 if top is None else top
        bad = math.inf if failed is None else failed
        if ok > 0 and math.isfinite(bad):
            for _ in range(refine):
                mid = math.sqrt(ok * bad)
                if held(mid, c):
                    ok = mid
                else:
                    bad = mid
        out[c], out[f"{c}_failed"] = ok, bad
    return out


def settings_of(base: Scenario, controllers: Sequence[str]) -> list[tuple[str, str, Scenario]]:
    """The settings the figure shows: each controller as printed and as tuned, and as
    ``paper_tuned`` where that differs from printed (A1, and direct force reflection's
    observers; a baseline's printed and ``paper_tuned`` settings are one), each on
    ``base``'s plant, world, network and duration.

    Parameters
    ----------
    base : Scenario
        The plant (``scenarios.paper_tuned()``).
    controllers : sequence of str

    Returns
    -------
    list of (controller, settings, Scenario)
    """
    from . import scenarios, tuning

    out: list[tuple[str, str, Scenario]] = []
    for c in controllers:
        points = tuning._start_points(base, c, scenarios.paper())
        for which in ("printed", "paper_tuned"):
            if which == "paper_tuned" and points[which] == points["printed"]:
                continue
            out.append((c, which, tuning.apply(base, c, points[which])))
        out.append((c, "tuned", tuning.tuned_on(base, c)))
    return out


def pareto(
    controllers: Sequence[str] | None = None,
    seeds: Iterable[int] | None = None,
    *,
    base: Scenario | None = None,
    factors: Sequence[float] = WALL_FACTORS,
    refine: int = REFINE,
    threads: int | None = None,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The stiffest wall each setting holds, beside its errors at the scenario's wall.

    Parameters
    ----------
    controllers : sequence of str or None, optional
        Default: those of :data:`teleop_asp.tuning.SPACES`.
    seeds : iterable of int or None, optional
        Default: the held-out seeds :data:`teleop_asp.benchmark.HELD_OUT` (20).
    base : Scenario or None, optional
        The plant (default ``scenarios.paper_tuned()``); its ``wall.k_e`` is factor 1.
    factors : sequence of float, optional
        The walls searched, as multiples of ``base.wall.k_e``; the first is where the
        errors are scored (normally 1).
    refine : int, optional
        Bisection steps past the grid.
    threads : int or None, optional
        Worker threads of the core.

    Returns
    -------
    summary : list of dict
        One per setting: ``controller``, ``settings``, ``seeds``; ``pos_rmse_free``,
        ``force_rmse_contact`` (mean over the seeds at the first wall, rad and N·m) with
        ``_lo``/``_hi`` (95 % interval, Student's t); ``stable_k_e``,
        ``admissible_k_e`` (the stiffest wall, N·m/rad, that held on every seed; 0 if
        none did) and ``stable_failed_k_e``, ``admissible_failed_k_e`` (the softest that
        failed; ``inf`` if none of those searched did).
    walls : list of dict
        Every wall searched: ``controller``, ``settings``, ``k_e``, ``stable`` and
        ``admissible`` (the number of seeds, of ``seeds``, that held).
    """
    from . import scenarios, tuning
    from .benchmark import HELD_OUT

    base = base or scenarios.paper_tuned()
    seeds = [int(s) for s in (HELD_OUT if seeds is None else seeds)]
    if not seeds:
        raise InputError("the Pareto search needs at least one seed", field="seeds")
    k0 = base.wall.k_e
    summary: list[dict[str, Any]] = []
    walls: list[dict[str, Any]] = []
    for c, which, s in settings_of(base, list(controllers or tuning.SPACES)):
        at: dict[float, list[dict[str, Any]]] = {}

        def evaluate(f: float, s: Scenario = s, at: dict[float, Any] = at) -> dict[str, bool]:
            batch = [s.replace(seed=seed, **{"wall.k_e": f * k0}) for seed in seeds]
            at[f] = [scalar_scores(m) for m in score_runs(batch, threads)]
            return _walls_of(at[f])

        found = stiffest_wall(evaluate, factors, refine)
        first = at[factors[0]]
        row: dict[str, Any] = {"controller": c, "settings": which, "seeds": len(seeds)}
        for key in ("pos_rmse_free", "force_rmse_contact"):
            m, lo, hi = mean_interval([float(r[key]) for r in first])
            row |= {key: m, f"{key}_lo": lo, f"{key}_hi": hi}
        for crit in _CRITERIA:
            row[f"{crit}_k_e"] = found[crit] * k0
            row[f"{crit}_failed_k_e"] = found[f"{crit}_failed"] * k0
        summary.append(row)
        for f in sorted(at):
            held = {crit: sum(bool(r[crit]) for r in at[f]) for crit in _CRITERIA}
            walls.append({"controller": c, "settings": which, "k_e": f * k0, **held})
    return summary, walls


def _wall(k: float, failed: float) -> str:
    if k == 0:
        return f"none (fails at {failed:.3g})"
    return f"≥ {k:.3g} (none failed)" if math.isinf(failed) else f"{k:.3g} (fails at {failed:.3g})"


def pareto_table(summary: Sequence[dict[str, Any]]) -> str:
    """The Markdown table of :func:`pareto`'s summary.

    Parameters
    ----------
    summary : sequence of dict

    Returns
    -------
    str
    """
    n = summary[0]["seeds"] if summary else 0
    lines = [
        f"| controller | settings | free-motion position RMSE (mrad) | contact force RMSE "
        f"(mN·m) | stiffest wall stable on {n} seeds (N·m/rad) | stiffest wall admissible "
        f"on {n} seeds (N·m/rad) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in summary:
        cells = []
        for key in ("pos_rmse_free", "force_rmse_contact"):
            m, lo, hi = (1e3 * float(r[k]) for k in (key, f"{key}_lo", f"{key}_hi"))
            cells.append("n/a" if math.isnan(m) else f"{m:.3g} [{lo:.3g}, {hi:.3g}]")
        cells += [_wall(r[f"{c}_k_e"], r[f"{c}_failed_k_e"]) for c in _CRITERIA]
        lines.append(f"| {r['controller']} | {r['settings']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
