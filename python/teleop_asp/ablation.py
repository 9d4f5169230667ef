"""Which of A1's parts does the work: :func:`ablate` (docs/controllers.md, "Ablation").

Each variant switches off or freezes one part of A1 on the same plant, network and seeds,
by settings of the scenario (:class:`~teleop_asp.scenario.Predictor`, ``smc.enabled``,
``vim.environment``, the observers' learning gate), and :func:`ablation_table` compares
every variant with the full scheme seed by seed (paired).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ._stats import mean_interval
from .batch import runs, score_runs
from .errors import InputError
from .metrics import scalar_scores
from .scenario import Delay, Scenario

__all__ = [
    "CONDITIONS",
    "VARIANTS",
    "ablate",
    "ablation_table",
    "conditions",
    "nominal_round_trip",
    "variant",
]

#: The variants, with what each changes.
VARIANTS: dict[str, str] = {
    "full": "A1 as it is",
    "tau_frozen_mean": "τ̂ held at the mean effective round trip of the full run (a fixed "
    "Smith predictor)",
    "tau_frozen_low": "τ̂ held at the channel's nominal smallest round trip",
    "tau_frozen_high": "τ̂ held at the channel's nominal largest round trip",
    "tau_timestamp": "τ̂ replaced by the echo's age from its send time",
    "no_smc": "no sliding term",
    "no_smc_tau_frozen_mean": "no sliding term, τ̂ held at the mean effective round trip",
    "no_smc_tau_frozen_low": "no sliding term, τ̂ held at the nominal smallest round trip",
    "no_smc_tau_frozen_high": "no sliding term, τ̂ held at the nominal largest round trip",
    "no_vim_env": "no environment model in the VIM (T̂_ve = 0)",
    "no_param_learning": "the three observers hold their initial parameters",
    "no_predictor": "no Smith correction (T_fb = the received T̂_e)",
}

#: The conditions of ``teleop-asp ablate``: the paper's wall, one 4× stiffer, and a delay
#: that steps from 0.03 to 0.15 s each way half-way through the run.
CONDITIONS: tuple[str, ...] = ("paper wall", "4x stiffer wall", "delay step 0.03 -> 0.15 s")


def conditions(scenario: Scenario) -> dict[str, Scenario]:
    """The scenarios of :data:`CONDITIONS`, from ``scenario``.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    dict of str to Scenario
    """
    step = Delay(kind="piecewise", times=[0.0, scenario.duration / 2], delays=[0.03, 0.15])
    return {
        CONDITIONS[0]: scenario,
        CONDITIONS[1]: scenario.replace(**{"wall.k_e": 4.0 * scenario.wall.k_e}),
        CONDITIONS[2]: scenario.replace(**{"forward.delay": step, "feedback.delay": step}),
    }


def _delay_range(d: Delay) -> tuple[float, float]:
    if d.kind == "constant":
        return d.value, d.value
    if d.kind == "piecewise":
        return min(d.delays), max(d.delays)
    if d.kind == "trace":
        return min(d.trace), max(d.trace)
    return d.low, d.high  # uniform, random walk


def nominal_round_trip(scenario: Scenario) -> tuple[float, float]:
    """The smallest and largest round trip the channels' specification allows: the sums of
    the two directions' smallest and largest delays (what a designer reading the network's
    specification would fix the predictor to).

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    tuple of float
        ``(low, high)``, s.
    """
    f, b = _delay_range(scenario.forward.delay), _delay_range(scenario.feedback.delay)
    return f[0] + b[0], f[1] + b[1]


def _clamped(s: Scenario, tau: float) -> float:
    d = s.delay_observer
    return min(max(tau, d.tau_min), d.tau_max)


def variant(scenario: Scenario, name: str, mean_round_trip: float) -> Scenario:
    """``scenario`` (A1) with the part of :data:`VARIANTS` ``[name]`` switched off or frozen.

    Parameters
    ----------
    scenario : Scenario
        A1 on its plant (its controller is set to ``"a1"``).
    name : str
        A key of :data:`VARIANTS`.
    mean_round_trip : float
        The mean effective round trip of the full run (s), for ``*_tau_frozen_mean``.

    Returns
    -------
    Scenario
        A held round trip is clamped into the delay observer's ``[tau_min, tau_max]``.

    Raises
    ------
    InputError
        For an unknown variant.
    """
    if name not in VARIANTS:
        raise InputError(f"unknown variant {name!r}; known: {', '.join(VARIANTS)}", field=name)
    s = scenario.replace(controller="a1")
    changes: dict[str, Any] = {}
    rest = name
    if rest.startswith("no_smc"):
        changes["smc.enabled"] = False
        rest = rest.removeprefix("no_smc").removeprefix("_")
    low, high = nominal_round_trip(s)
    held = {"tau_frozen_mean": mean_round_trip, "tau_frozen_low": low, "tau_frozen_high": high}
    if rest in held:
        changes["predictor.delay"] = "fixed"
        changes["predictor.fixed_delay"] = _clamped(s, held[rest])
    elif rest == "tau_timestamp":
        changes["predictor.delay"] = "timestamp"
    elif rest == "no_vim_env":
        changes["vim.environment"] = False
    elif rest == "no_param_learning":
        for obs in ("ieaob_m", "ieaob_s", "ieaob_v"):
            changes[f"{obs}.learn_gate"] = 0.0
    elif rest == "no_predictor":
        changes["predictor.enabled"] = False
    return s.replace(**changes)


def ablate(
    scenario: Scenario,
    seeds: Iterable[int] = tuple(range(100, 120)),
    variants: Sequence[str] = tuple(VARIANTS),
    *,
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """Run A1 and each variant of it on ``scenario`` over ``seeds``.

    The full scheme runs first on every seed; its mean effective round trip (``rtt_eff``
    over the ticks it is defined) is the value ``*_tau_frozen_mean`` holds on that seed.

    Parameters
    ----------
    scenario : Scenario
        The plant, world and network (run with A1).
    seeds : iterable of int, optional
        Default 100–119, the benchmark's held-out seeds (tuning trains on 0–4).
    variants : sequence of str, optional
        Keys of :data:`VARIANTS` (``"full"`` is always run).
    threads : int or None, optional
        Worker threads of the core.

    Returns
    -------
    list of dict
        One per variant and seed: ``variant``, ``seed``, ``tau_held`` (the round trip a
        frozen variant held, NaN otherwise) and the scalar scores of
        :meth:`teleop_asp.Run.metrics` (bools as 0 or 1).
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise InputError("ablate needs at least one seed", field="seeds")
    for v in variants:
        if v not in VARIANTS:
            raise InputError(f"unknown variant {v!r}; known: {', '.join(VARIANTS)}", field=v)
    base = scenario.replace(controller="a1")
    full = runs([base.replace(seed=s) for s in seeds], threads)
    mean_rtt = {s: float(np.nanmean(r.rtt_eff)) for s, r in zip(seeds, full, strict=True)}
    others = [v for v in variants if v != "full"]
    batch = [variant(base.replace(seed=s), v, mean_rtt[s]) for v in others for s in seeds]

    def held(s: Scenario) -> float:
        p = s.predictor
        return p.fixed_delay if p.delay == "fixed" else math.nan

    scored = [{"tau_held": held(r.scenario), **scalar_scores(r.metrics())} for r in full] + [
        {"tau_held": held(s), **scalar_scores(m)}
        for s, m in zip(batch, score_runs(batch, threads), strict=True)
    ]
    keys = [("full", s) for s in seeds] + [(v, s) for v in others for s in seeds]
    return [{"variant": v, "seed": s, **m} for (v, s), m in zip(keys, scored, strict=True)]


def ablation_table(rows: Sequence[dict[str, Any]]) -> str:
    """A Markdown table of :func:`ablate`'s rows: per variant, the seeds admissible, the
    mean of each score, and its paired difference from ``full`` on the same seeds (mean
    [95 % interval, Student's t]; a benchmark score of ``inf``, an inadmissible run, is
    left out of the differences and makes the mean ``inf``).

    Parameters
    ----------
    rows : sequence of dict

    Returns
    -------
    str
    """
    by: dict[str, dict[int, dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(r["variant"], {})[int(r["seed"])] = r
    full = by.get("full", {})
    scores = (
        ("pos_rmse_free", 1e3),
        ("force_rmse_contact", 1e3),
        ("drag_free", 1e3),
        ("benchmark_score", 1.0),
    )
    lines = [
        "| variant | admissible | stable | free position (mrad), Δ vs full "
        "| contact force (mN·m), Δ vs full | drag (mN·m), Δ vs full "
        "| benchmark score, Δ vs full |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for v, mine in by.items():
        n = len(mine)
        cells = [
            v,
            f"{sum(int(r['admissible']) for r in mine.values())}/{n}",
            f"{sum(int(r['stable']) for r in mine.values())}/{n}",
        ]
        for k, scale in scores:
            mean = float(np.nanmean([r[k] for r in mine.values()])) * scale
            if v == "full":
                cells.append(f"{mean:.3g}")
                continue
            diffs = [(mine[s][k] - full[s][k]) * scale for s in mine if s in full]
            finite = [x for x in diffs if math.isfinite(x)]
            d = mean_interval(finite)
            delta = "n/a" if math.isnan(d[0]) else f"{d[0]:+.3g} [{d[1]:+.3g}, {d[2]:+.3g}]"
            if finite and len(finite) < len(diffs):  # some pairs had an inadmissible run
                delta += f" ({len(finite)} pairs)"
            cells.append(f"{mean:.3g}, {delta}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)

