"""The analyses a reviewer of a teleoperation benchmark asks for beyond two RMSEs
(docs/analysis.md): so far the energy audit of a run.

The energy audit (:func:`energy`) integrates the power the operator and the environment put
into the teleoperator, ``T_h q̇_m − T_e q̇_s`` (DESIGN §2: ``T_e ≥ 0`` when the wall pushes
back on the slave, so ``−T_e q̇_s`` is the power the wall delivers). Started at rest, a
passive teleoperator never gives back more than it received: the running integral never
falls below zero. The paper's devices have a negative viscous friction
(``v_v = −1.5·10⁻³``, an active joint), so a run on them may fail that test whatever the
controller does; the audit says how much.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

__all__ = ["PASSIVITY_TOLERANCE", "energy"]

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

