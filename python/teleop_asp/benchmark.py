"""The fair benchmark: every controller as printed and as tuned by the one protocol, on
held-out seeds (docs/tuning.md, README "The comparison controllers").

:func:`benchmark` runs each controller's enqueued start points (the printed settings,
``paper_tuned``'s, the documented hand points of :data:`teleop_asp.tuning.START_POINTS`)
and its tuned settings (:func:`teleop_asp.scenarios.tuned`) on the same held-out seeds;
:func:`summary_table` gives the mean and 95 % interval of each score, and
:func:`worse_than_start` the paired Wilcoxon test that the tuned settings are no worse
than any start point.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ._stats import mean_interval, wilcoxon_greater
from .batch import score_runs
from .errors import InputError
from .metrics import scalar_scores
from .scenario import Scenario

__all__ = [
    "HELD_OUT",
    "SCORES",
    "TEXT_COLUMNS",
    "benchmark",
    "paired_cells",
    "paired_table",
    "read_csv",
    "report",
    "summary_table",
    "wilcoxon_lines",
    "worse_than_start",
    "write_csv",
]

#: The held-out seeds: never used in tuning (which trains on 0–4).
HELD_OUT: tuple[int, ...] = tuple(range(100, 120))

#: The scores of the main table: (key, label, scale to the unit shown).
SCORES: tuple[tuple[str, str, float], ...] = (
    ("pos_rmse_free", "free-motion position RMSE (mrad)", 1e3),
    ("pos_rmse_contact", "contact position RMSE (mrad)", 1e3),
    ("force_rmse_contact", "contact force RMSE (mN·m)", 1e3),
    ("force_rmse_contact_rel", "contact force RMSE / RMS T_e", 1.0),
    ("drag_free", "free-motion drag, RMS T_h (mN·m)", 1e3),
    ("saturation", "ticks with a motor at its limit (%)", 100.0),
    ("benchmark_score", "benchmark score (admissible runs)", 1.0),
)


def benchmark(
    controllers: Sequence[str] | None = None,
    seeds: Iterable[int] = HELD_OUT,
    *,
    base: Scenario | None = None,
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """Run every controller's start points and its tuned settings on ``seeds``.

    Parameters
    ----------
    controllers : sequence of str or None, optional
        Default: those of :data:`teleop_asp.tuning.SPACES`.
    seeds : iterable of int, optional
        Default :data:`HELD_OUT`.
    base : Scenario or None, optional
        The plant (default ``scenarios.paper_tuned()``).
    threads : int or None, optional
        Worker threads of the core (default: the machine's cores).

    Returns
    -------
    list of dict
        One per controller, settings (``"printed"``, ``"paper_tuned"``, a hand point's
        name, ``"tuned"``) and seed: ``controller``, ``settings``, ``seed`` and the scalar
        scores of :meth:`teleop_asp.Run.metrics` (bools as 0 or 1).
    """
    from . import scenarios, tuning

    base = base or scenarios.paper_tuned()
    cs = list(controllers or tuning.SPACES)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise InputError("the benchmark needs at least one seed", field="seeds")
    plan: list[tuple[str, str, Scenario]] = []
    for c in cs:
        for which, point in tuning._start_points(base, c, scenarios.paper()).items():
            plan.append((c, which, tuning.apply(base, c, point)))
        plan.append((c, "tuned", tuning.tuned_on(base, c)))
    batch = [s.replace(seed=seed) for _, _, s in plan for seed in seeds]
    done = [scalar_scores(m) for m in score_runs(batch, threads)]
    keys = [(c, which, seed) for c, which, _ in plan for seed in seeds]
    # Scored by the NumPy twin: the committed results (docs/results/benchmark.csv) are its,
    # and the core's scores differ from them in the last bits (relative 1e-13 at most).
    return [
        {"controller": c, "settings": which, "seed": seed, **m}
        for (c, which, seed), m in zip(keys, done, strict=True)
    ]


def write_csv(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Write the rows (floats by ``repr``: exact).

    Parameters
    ----------
    rows : sequence of dict
    path : str or Path

    Returns
    -------
    Path
    """
    p = Path(path)
    keys = list(rows[0])
    with p.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in r.items()})
    return p


#: Columns of a results file that hold text, not numbers (:func:`read_csv`).
TEXT_COLUMNS = ("controller", "settings", "condition", "variant", "plant", "grasp")


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read what :func:`write_csv` wrote (the benchmark's rows, or the ablation's): the
    columns of :data:`TEXT_COLUMNS` as text, ``seed`` as an integer, the rest as floats.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of dict
    """
    out: list[dict[str, Any]] = []
    with Path(path).open(newline="") as f:
        for r in csv.DictReader(f):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if k in TEXT_COLUMNS:
                    row[k] = v
                elif k == "seed":
                    row[k] = int(v)
                else:
                    row[k] = float(v)
            out.append(row)
    return out


def _fmt(m: float, lo: float, hi: float) -> str:
    if math.isnan(m):
        return "n/a"
    return f"{m:.3g} [{lo:.3g}, {hi:.3g}]"


def summary_table(
    rows: Sequence[dict[str, Any]], settings: Sequence[str] = ("printed", "tuned")
) -> str:
    """The main table: one column per controller and settings, one row per score of
    :data:`SCORES` (mean [95 % interval, Student's t] over the seeds), with the count of
    admissible runs; a benchmark score is averaged over the admissible runs only (it is
    ``inf`` for the others), and says how many.

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`benchmark`.
    settings : sequence of str, optional
        Which settings to show.

    Returns
    -------
    str
    """
    cols: list[tuple[str, str]] = []
    for r in rows:
        key = (r["controller"], r["settings"])
        if r["settings"] in settings and key not in cols:
            cols.append(key)
    cols.sort(key=lambda k: settings.index(k[1]))
    by = {k: [r for r in rows if (r["controller"], r["settings"]) == k] for k in cols}
    n = len(next(iter(by.values()))) if by else 0
    lines = [
        f"| score ({n} seeds) | " + " | ".join(f"{c} {w}" for c, w in cols) + " |",
        "|---|" + "---:|" * len(cols),
        "| admissible | " + " | ".join(
            f"{sum(int(r['admissible']) for r in by[k])}/{len(by[k])}" for k in cols
        ) + " |",
    ]  # fmt: skip
    for score, label, scale in SCORES:
        cells = []
        for col in cols:
            vals = [float(r[score]) * scale for r in by[col]]
            if score == "benchmark_score":  # inf marks an inadmissible run: left out
                vals = [v for v in vals if math.isfinite(v)]
            cells.append(_fmt(*mean_interval(vals)))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def worse_than_start(rows: Sequence[dict[str, Any]], alpha: float = 0.05) -> list[dict[str, Any]]:
    """For each controller and start point, the paired one-sided Wilcoxon test that the
    tuned settings score worse (a higher ``benchmark_score``, ``inf`` for an inadmissible
    run) than the start point on the same seeds.

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`benchmark`.
    alpha : float, optional
        The level.

    Returns
    -------
    list of dict
        ``controller``, ``start``, ``pairs`` (the seeds whose two scores differ: the test
        has nothing to say when there are none, ``p`` is then NaN), ``p`` and ``worse``
        (``p < alpha``). A start point that is the same setting as an earlier one of the
        same controller (a baseline's printed and ``paper_tuned`` points) is tested once.
    """
    out: list[dict[str, Any]] = []
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c]
        tuned = {r["seed"]: r["benchmark_score"] for r in mine if r["settings"] == "tuned"}
        seen: list[dict[int, float]] = []
        for start in dict.fromkeys(r["settings"] for r in mine if r["settings"] != "tuned"):
            other = {r["seed"]: r["benchmark_score"] for r in mine if r["settings"] == start}
            if other in seen:
                continue
            seen.append(other)
            seeds = sorted(set(tuned) & set(other))
            x, y = [tuned[s] for s in seeds], [other[s] for s in seeds]
            pairs = sum(a != b for a, b in zip(x, y, strict=True))
            p = wilcoxon_greater(x, y) if pairs else math.nan
            out.append({"controller": c, "start": start, "pairs": pairs, "p": p,
                        "worse": bool(p < alpha)})  # fmt: skip
    return out


def wilcoxon_lines(tests: Sequence[dict[str, Any]]) -> list[str]:
    """The rows of the Wilcoxon table (:func:`worse_than_start`), one per test.

    Parameters
    ----------
    tests : sequence of dict

    Returns
    -------
    list of str
    """
    out = []
    for t in tests:
        if t["pairs"] == 0:
            verdict, p = "n/a: every seed ties (the same setting, or both inadmissible)", "n/a"
        else:
            verdict, p = ("**yes**" if t["worse"] else "no"), f"{t['p']:.3g}"
        out.append(f"| {t['controller']} | {t['start']} | {t['pairs']} | {p} | {verdict} |")
    return out


#: The scores :func:`paired_table` tests: (key, label, scale to the unit shown).
PAIRED_SCORES: tuple[tuple[str, str, float], ...] = (
    ("benchmark_score", "benchmark score", 1.0),
    ("pos_rmse_free", "free-motion position RMSE (mrad)", 1e3),
    ("force_rmse_contact", "contact force RMSE (mN·m)", 1e3),
    ("drag_free", "free-motion drag (mN·m)", 1e3),
    ("saturation", "ticks at a limit (%)", 100.0),
)


def paired_table(
    rows: Sequence[dict[str, Any]], baseline: str = "a1", settings: str = "tuned"
) -> str:
    """Every other controller against ``baseline``, both at ``settings``, seed by seed: for
    each score of :data:`PAIRED_SCORES`, the seeds on which the baseline scores lower, the
    mean paired difference (other − baseline) with its 95 % interval, and the two-sided
    Wilcoxon signed-rank p-value with Holm's adjustment over the controllers compared on
    that score (:meth:`teleop_asp.Comparison.paired`).

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`benchmark`.
    baseline : str, optional
    settings : str, optional

    Returns
    -------
    str
        A Markdown table, one row per score and controller.
    """
    from . import scenarios
    from .compare import Comparison

    mine = [r for r in rows if r["settings"] == settings]
    cmp = Comparison(scenarios.paper_tuned(), [dict(r) for r in mine])
    by = {(r["controller"], r["seed"]): r for r in mine}
    lines = [
        f"| score | {baseline} against | seeds where {baseline} is lower | difference, "
        f"other − {baseline} [95 % interval] | p (Holm) |",
        "|---|---|---:|---:|---:|",
    ]
    for key, label, scale in PAIRED_SCORES:
        score = {k: r[key] for k, r in by.items()}
        for t in cmp.paired(key, baseline):
            lines.append(f"| {label} " + paired_cells(t, score, baseline, scale))
    return "\n".join(lines)


def paired_cells(
    test: dict[str, Any], score: dict[tuple[str, int], float], baseline: str, scale: float = 1.0
) -> str:
    """The cells of one row of a paired table: the controller, the seeds on which
    ``baseline`` scores lower, the mean paired difference (other − baseline, times
    ``scale``) with its 95 % interval, and the Holm-adjusted p-value.

    Parameters
    ----------
    test : dict
        One row of :meth:`teleop_asp.Comparison.paired`.
    score : dict
        ``(controller, seed)`` → the score.
    baseline : str
    scale : float, optional
        To the unit shown.

    Returns
    -------
    str
        ``"| controller | lower/pairs | difference | p |"``.
    """
    c = test["controller"]
    seeds = [s for (k, s) in score if k == c and (baseline, s) in score]
    lower = sum(score[(baseline, s)] < score[(c, s)] for s in seeds)
    if math.isnan(test["effect"]):
        diff = "n/a (an inadmissible run)"
    else:
        lo, hi = test["ci"]
        diff = f"{scale * test['effect']:+.3g} [{scale * lo:+.3g}, {scale * hi:+.3g}]"
    p = "n/a" if math.isnan(test["p"]) else f"{test['p_holm']:.2g}"
    return f"| {c} | {lower}/{test['pairs']} | {diff} | {p} |"


def report(rows: Sequence[dict[str, Any]]) -> str:
    """The benchmark's Markdown: the main table (printed and tuned), the start points, and
    the Wilcoxon tests.

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`benchmark`.

    Returns
    -------
    str
    """
    seeds = sorted({int(r["seed"]) for r in rows})
    starts = [w for w in dict.fromkeys(r["settings"] for r in rows) if w != "tuned"]
    tests = worse_than_start(rows)
    lines = [
        f"# The benchmark: seeds {seeds[0]}–{seeds[-1]} (held out), the paper's plant",
        "",
        "## Printed and tuned",
        "",
        summary_table(rows, ("printed", "tuned")),
        "",
        "## Every enqueued start point",
        "",
        summary_table(rows, tuple(starts)),
        "",
        "## Is the tuned setting worse than a start point? (paired one-sided Wilcoxon on "
        "the benchmark score, inf for an inadmissible run)",
        "",
        "| controller | start point | seeds that differ | p | worse at 5 % |",
        "|---|---|---:|---:|---|",
    ]
    lines += wilcoxon_lines(tests)
    lines += [
        "",
        "## Tuned A1 against each tuned controller (paired by seed; two-sided Wilcoxon, Holm "
        "over the controllers on each score)",
        "",
        paired_table(rows),
    ]
    return "\n".join(lines) + "\n"

