"""The analyses a reviewer of a teleoperation benchmark asks for beyond two RMSEs
(docs/analysis.md): so far the energy audit of a run and of every controller on the
paper's active plant and on a damped one.

The energy audit (:func:`energy`) integrates the power the operator and the environment put
into the teleoperator, ``T_h q̇_m − T_e q̇_s`` (DESIGN §2: ``T_e ≥ 0`` when the wall pushes
back on the slave, so ``−T_e q̇_s`` is the power the wall delivers). Started at rest, a
passive teleoperator never gives back more than it received: the running integral never
falls below zero. The paper's devices have a negative viscous friction
(``v_v = −1.5·10⁻³``, an active joint), so a run on them may fail that test whatever the
controller does; the audit says how much.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._stats import clopper_pearson
from .errors import InputError
from .scenario import Scenario

__all__ = ["DAMPED_PLANT", "PASSIVITY_TOLERANCE", "PLANTS", "energy", "energy_audit",
           "energy_table"]  # fmt: skip

#: An energy this far below zero (J) still counts as passive: the integral's rounding and
#: the trapezoidal rule's error on a damped motion are far below it, the energies of the
#: paper's experiment (0.1 N·m over 0.4 rad: 40 mJ) far above.
PASSIVITY_TOLERANCE = 1e-6

_COLUMNS = ("t_h", "q_m", "t_e", "q_s")


def _column(run: Any, name: str) -> NDArray[np.float64]:
    try:
        a = np.asarray(run[name], dtype=np.float64)
    except (KeyError, IndexError, TypeError) as exc:
        raise InputError(f"the energy audit needs the column {name!r}", field=name) from exc
    if a.ndim != 1:
        raise InputError(f"column {name!r} must be one-dimensional, got shape {a.shape}",
                         field=name)  # fmt: skip
    return a


def energy(run: Any) -> dict[str, Any]:
    """The energy the operator and the environment deliver to the teleoperator.

    Each tick's work is the trapezoidal rule on the positions the run recorded,
    ``½(T_k + T_{k+1})(q_{k+1} − q_k)``: exact for a spring (a wall's or a grasp's), so a
    stored energy shows as stored, not as a rounding artefact.

    Parameters
    ----------
    run : Run or mapping of str to array
        A :class:`teleop_asp.Run`, or any mapping with the columns ``t_h``, ``q_m``,
        ``t_e``, ``q_s`` (N·m, rad), each of shape ``(n,)``.

    Returns
    -------
    dict
        ``delivered``: ``(n,)`` the energy delivered from the start to each tick, J
        (``delivered[0] = 0``); ``operator`` and ``environment``: ``(n,)`` its two parts,
        ``∫ T_h dq_m`` and ``−∫ T_e dq_s``; ``min``: the smallest of ``delivered``, J
        (the most the teleoperator gave back beyond what it received); ``passive``:
        whether ``min >= -PASSIVITY_TOLERANCE``.

    Raises
    ------
    InputError
        For a missing column, columns of different lengths, or a value that is not finite.
    """
    cols = {name: _column(run, name) for name in _COLUMNS}
    n = {a.size for a in cols.values()}
    if len(n) != 1:
        sizes = ", ".join(str(a.size) for a in cols.values())
        raise InputError(f"the columns {', '.join(_COLUMNS)} differ in length: {sizes}",
                         field="run")  # fmt: skip
    for name, a in cols.items():
        if not np.all(np.isfinite(a)):
            raise InputError(f"column {name!r} holds a value that is not finite", field=name)
    operator = _work(cols["t_h"], cols["q_m"])
    environment = -_work(cols["t_e"], cols["q_s"])
    delivered = operator + environment
    low = float(delivered.min()) if delivered.size else 0.0
    return {
        "delivered": delivered,
        "operator": operator,
        "environment": environment,
        "min": low,
        "passive": bool(low >= -PASSIVITY_TOLERANCE),
    }


def _work(torque: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """``∫ torque dq`` at each tick, by the trapezoidal rule, starting at 0."""
    out = np.zeros_like(q)
    if q.size > 1:
        out[1:] = np.cumsum(0.5 * (torque[1:] + torque[:-1]) * np.diff(q))
    return out



#: The damped plant of the audit: both joints with the printed viscous friction's size and
#: a passive sign, and the observers' initial models with it (the master's exact, the
#: slave's and the VIM's 20 % low, as section IV.A sets them on the printed plant).
DAMPED_PLANT: dict[str, Any] = {
    "master_device.v_v": 1.5e-3,
    "slave_device.v_v": 1.5e-3,
    "ieaob_m.x0": [0.0, 0.0, 5.0e-3, 1.5e-3, 1.0e-3, 0.0],
    "ieaob_s.x0": [0.0, 0.0, 4.0e-3, 1.2e-3, 0.8e-3, 0.0],
    "ieaob_v.x0": [0.0, 0.0, 4.0e-3, 1.2e-3, 0.8e-3, 0.0],
}
#: The plants the audit runs on: the paper's (``v_v = −1.5·10⁻³``, active) and the damped.
PLANTS: dict[str, dict[str, Any]] = {"printed": {}, "damped": DAMPED_PLANT}


def energy_audit(
    controllers: Sequence[str] | None = None,
    seeds: Iterable[int] | None = None,
    *,
    base: Scenario | None = None,
    plants: Sequence[str] = tuple(PLANTS),
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """The energy audit of every controller, printed and tuned, on each plant.

    Parameters
    ----------
    controllers : sequence of str or None, optional
        Default: those of :data:`teleop_asp.tuning.SPACES`.
    seeds : iterable of int or None, optional
        Default: the held-out seeds (:data:`teleop_asp.benchmark.HELD_OUT`).
    base : Scenario or None, optional
        The plant, world and network (default ``scenarios.paper_tuned()``).
    plants : sequence of str, optional
        Keys of :data:`PLANTS`.
    threads : int or None, optional
        Worker threads of the core.

    Returns
    -------
    list of dict
        One per controller, settings (as :func:`teleop_asp.pareto.settings_of`), plant and
        seed: ``controller``, ``settings``, ``plant``, ``seed``, ``min`` and ``final`` (J),
        ``passive``, ``stable`` and ``admissible`` (0 or 1).
    """
    from . import scenarios, tuning
    from .batch import runs
    from .benchmark import HELD_OUT
    from .pareto import settings_of

    base = base or scenarios.paper_tuned()
    seeds = [int(s) for s in (HELD_OUT if seeds is None else seeds)]
    if not seeds:
        raise InputError("the energy audit needs at least one seed", field="seeds")
    for plant in plants:
        if plant not in PLANTS:
            raise InputError(f"unknown plant {plant!r}; known: {', '.join(PLANTS)}",
                             field="plants")  # fmt: skip
    plan = [(c, which, plant, s.replace(**PLANTS[plant]))
            for c, which, s in settings_of(base, list(controllers or tuning.SPACES))
            for plant in plants]  # fmt: skip
    batch = [s.replace(seed=seed) for *_, s in plan for seed in seeds]
    keys = [(c, which, plant, seed) for c, which, plant, _ in plan for seed in seeds]
    out: list[dict[str, Any]] = []
    for (c, which, plant, seed), r in zip(keys, runs(batch, threads), strict=True):
        e, m = energy(r), r.metrics()
        out.append({"controller": c, "settings": which, "plant": plant, "seed": seed,
                    "min": e["min"], "final": float(e["delivered"][-1]),
                    "passive": float(e["passive"]), "stable": float(m["stable"]),
                    "admissible": float(m["admissible"])})  # fmt: skip
    return out


def energy_table(rows: Sequence[dict[str, Any]]) -> str:
    """The audit's Markdown table: per controller, settings and plant, the seeds on which
    the teleoperator stayed passive (with the Clopper–Pearson 95 % interval of that
    fraction), the median and worst of the energy it gave back beyond what it received
    (``−min``, mJ), and the seeds stable.

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`energy_audit`.

    Returns
    -------
    str
    """
    keys = list(dict.fromkeys((r["controller"], r["settings"], r["plant"]) for r in rows))
    lines = [
        "| controller | settings | plant | passive [95 % interval] | energy given back, "
        "median (worst) (mJ) | stable |",
        "|---|---|---|---:|---:|---:|",
    ]
    for key in keys:
        mine = [r for r in rows if (r["controller"], r["settings"], r["plant"]) == key]
        k, n = sum(int(r["passive"]) for r in mine), len(mine)
        _, lo, hi = clopper_pearson(k, n)
        back = np.maximum(-np.array([float(r["min"]) for r in mine]), 0.0) * 1e3
        stable = sum(int(r["stable"]) for r in mine)
        lines.append(f"| {' | '.join(key)} | {k}/{n} [{lo:.2f}, {hi:.2f}] | "
                     f"{np.median(back):.3g} ({back.max():.3g}) | {stable}/{n} |")  # fmt: skip
    return "\n".join(lines)
