"""The ``teleop-asp demo`` subcommand: the estimator core on simulated signals.

It prints what the delay observer and the slave's IEAOB estimate against the truth, on the
same runs the tests assert (``tests/test_delay_observer.py``, ``tests/test_ieaob.py``).
"""

from __future__ import annotations

import argparse

import numpy as np

from ._core import DelayObserver, Ieaob
from .signals import delayed_echo, joint_run, jumping_delay, sweep

DT = 1e-3


def _delay_observer() -> None:
    print(
        "Delay observer: Padé order 2 + EKF + re-acquisition (eqs. 16-20, docs/delay_observer.md)"
    )
    print("  input: 0.3 sin(2π·0.2 t) rad sent forward, echo with 1 mrad noise, 20 s at 1 kHz")
    _, u = sweep(20.0, DT)
    tau = DelayObserver().run(u, delayed_echo(u, 0.24, DT, sigma=1e-3))
    print(
        f"  constant round trip 0.240 s: estimate at 10 s {tau[10_000]:.4f} s "
        f"(error {abs(tau[10_000] - 0.24) * 1e3:.2f} ms; target 2 ms)"
    )
    true = jumping_delay(20.0, DT, 0.08, 0.4, 1.0, seed=100)
    obs = DelayObserver()
    tau = obs.run(u, delayed_echo(u, true, DT, sigma=1e-3))
    mae = float(np.mean(np.abs(tau[10_000:] - true[10_000:])))
    print(
        f"  round trip jumping every 1 s on [0.08, 0.4] s: mean |error| over 10-20 s "
        f"{mae * 1e3:.1f} ms (target 25 ms), {obs.reacquisitions} re-acquisitions"
    )
    print("     t [s]   true [s]   estimate [s]")
    for t in range(10, 20, 2):
        k = t * 1000 + 500
        print(f"    {k * DT:6.1f}   {true[k]:8.3f}   {tau[k]:10.3f}")


def _ieaob() -> None:
    print("\nIEAOB of the slave (eqs. 13, 21-23, docs/ieaob.md), model 20 % low at start")
    print("  true joint M = 5e-3, v_v = -1.5e-3, v_c = 1e-3, PD-driven, 0.1 mrad noise, 18 s")
    run = joint_run(seed=0, side="slave")
    X = Ieaob("slave").run(run.y, run.u)
    truth = (5e-3, -1.5e-3, 1e-3)
    x0 = (4e-3, -1.2e-3, 0.8e-3)
    print("            truth       initial     at 18 s     error")
    for name, i, tr, start in zip(("M", "v_v", "v_c"), (2, 3, 4), truth, x0, strict=True):
        est = X[-1, i]
        err = 100 * (est - tr) / abs(tr)
        print(f"    {name:4s} {tr:+.4e}  {start:+.4e}  {est:+.4e}  {err:+.2f} %")
    step_time = 10.0
    run = joint_run(seed=0, side="slave", step_time=step_time)
    X = Ieaob("slave").run(run.y, run.u)
    k = round((step_time + 0.5) / DT)
    print(
        f"  environment torque step of 0.0200 N·m at {step_time:.0f} s: estimate 0.5 s later "
        f"{X[k - 1, 5]:.4f} N·m (error {100 * (X[k - 1, 5] - 0.02) / 0.02:+.1f} %; target 5 %)"
    )


def demo(args: argparse.Namespace) -> int:
    """Run the demonstration and print its results.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed command-line arguments (none are used).

    Returns
    -------
    int
        Exit status, 0 on success.
    """
    del args
    _delay_observer()
    _ieaob()
    return 0
