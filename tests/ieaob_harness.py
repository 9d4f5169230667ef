"""The IEAOB test run of ``docs/ieaob.md``: a true 1-DOF Phantom joint under PD tracking.

``M q̈ + v_c sgn(q̇) + v_v q̇ = u ± T_ext`` (37) with the paper's true values, integrated by
RK4 with ``SUBSTEPS`` substeps per tick under zero-order-hold torque, plain ``sgn`` (the
reference keeps the joint moving, so no stick band is needed). A PD controller on the true
state tracks a sum of five sines (0.23–2 Hz, 0.03–0.15 rad, phases drawn from the seed);
``v_v < 0`` makes the open loop unstable. The measurement is ``q + η``, ``η ~ N(0, σ²)``
with ``σ = 1e-4 rad`` (about the quantisation noise of the Phantom's encoder, see the doc).

Run as a script to print the figures quoted in ``docs/ieaob.md``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from teleop_asp.signals import (
    DT,
    M_TRUE,
    SIGMA,
    SINES,
    SUBSTEPS,
    TRUTH,
    VC_TRUE,
    VV_TRUE,
    JointRun,
)
from teleop_asp.signals import joint_run as simulate

FloatArray = npt.NDArray[np.float64]

Run = JointRun
__all__ = [
    "DT",
    "M_TRUE",
    "SIGMA",
    "SINES",
    "SUBSTEPS",
    "TRUTH",
    "VC_TRUE",
    "VV_TRUE",
    "Run",
    "simulate",
]


def param_errors(X: FloatArray) -> FloatArray:
    """Relative errors of ``M̂, v̂_v, v̂_c`` in the last row of a ``run`` output."""
    return np.asarray((X[-1, 2:5] - TRUTH) / np.abs(TRUTH))


def step_errors(X: FloatArray, step_time: float, step: float = 0.02) -> tuple[float, float]:
    """``T̂_ext − step`` at ``step_time + 0.5 s``, and its max over the second after."""
    k = round((step_time + 0.5) / DT)
    # Row k-1 of `run` is the estimate for tick k (after fusing y_{k-1}, propagated).
    err = float(X[k - 1, 5] - step)
    worst = float(np.max(np.abs(X[k - 1 : k + 999, 5] - step)))
    return err, worst


def _main() -> None:  # pragma: no cover - a report, not a test
    import teleop_asp

    st = 10.0
    for name, make in (
        ("default", lambda: teleop_asp.Ieaob("slave")),
        ("no detector", lambda: teleop_asp.Ieaob("slave", detect=False)),
        ("paper", lambda: teleop_asp.Ieaob.paper("slave")),
    ):
        print(f"== {name}")
        for seed in range(6):
            free = simulate(seed)
            stepped = simulate(seed, step_time=st)
            obs = make()
            X = obs.run(free.y, free.u)
            pe = param_errors(X) * 100
            obs2 = make()
            X2 = obs2.run(stepped.y, stepped.u)
            e, w = step_errors(X2, st)
            pe2 = param_errors(X2) * 100
            print(
                f"seed {seed}: free M {pe[0]:+.2f}% vv {pe[1]:+.2f}% vc {pe[2]:+.2f}% "
                f"(detections {obs.detections}) | step err@+0.5s {e:+.2e} "
                f"max(+0.5..1.5s) {w:.2e} params after step {np.round(pe2, 2)}% "
                f"(detections {obs2.detections})"
            )


if __name__ == "__main__":  # pragma: no cover
    _main()
