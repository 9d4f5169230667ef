"""The IEAOB test run of ``docs/ieaob.md``: a true 1-DOF Phantom joint under PD tracking.

``M q̈ + v_c sgn(q̇) + v_v q̇ = u ± T_ext`` (37) with the paper's true values, integrated by
RK4 with ``SUBSTEPS`` substeps per tick under zero-order-hold torque, plain ``sgn`` (the
reference keeps the joint moving, so no stick band is needed). A PD controller on the true
state tracks a sum of five sines (0.23–2 Hz, 0.03–0.15 rad, phases drawn from the seed);
``v_v < 0`` makes the open loop unstable. The measurement is ``q + η``, ``η ~ N(0, σ²)``
with ``σ = 1e-4 rad`` (about the quantisation noise of the Phantom's encoder, see the doc).

Also: the NumPy twins of the observers built from a scenario's settings
(:func:`twin_ieaob`, :func:`twin_delay_observer`), as the core builds its own.

Run as a script to print the figures quoted in ``docs/ieaob.md``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from teleop_asp import _core
from teleop_asp.reference import delay_observer, ieaob
from teleop_asp.scenario import DelayObserverCfg, Observer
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
    "twin_delay_observer",
    "twin_ieaob",
]


def twin_ieaob(o: Observer, side: str, dt: float) -> ieaob.Ieaob:
    """The twin of the IEAOB a controller builds from ``o``: ``x0`` None is the side's
    printed default and the inertia floor the joint model's, both read off the core's
    ``Ieaob``; the diagonals ``q``, ``p0`` as matrices."""
    core = _core.Ieaob(side)
    jump = (
        ieaob.Jump(
            o.cusum_drift, o.cusum_threshold, o.jump_var_q, o.jump_var_qd, o.jump_var_t,
            o.refractory,
        )
        if o.detect
        else None
    )  # fmt: skip
    return ieaob.Ieaob(
        1.0 if side == "master" else -1.0,
        dt,
        core.x if o.x0 is None else o.x0,
        np.diag(o.p0),
        np.diag(o.q),
        o.r,
        o.eps,
        core.m_min,
        jump,
        o.learn_gate,
        o.contact_q_t,
    )


def twin_delay_observer(c: DelayObserverCfg, dt: float) -> delay_observer.DelayObserver:
    """The twin of the delay observer of the settings ``c`` ticking at ``dt``: the bank on
    ``bank_size`` delays evenly spaced over ``[tau_min, tau_max]`` if ``reacquire``."""
    bank = (
        delay_observer.ModelBank(
            c.order, dt, np.linspace(c.tau_min, c.tau_max, c.bank_size), c.bank_window
        )
        if c.reacquire
        else None
    )
    return delay_observer.DelayObserver(
        c.order,
        dt,
        c.tau0,
        c.tau_min,
        c.tau_max,
        np.diag(c.q),
        c.r,
        np.diag(c.p0),
        bank,
        c.detect_window,
        c.detect_threshold,
        c.holdoff,
    )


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
