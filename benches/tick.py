"""The master + slave tick in Rust and in the NumPy reference, on the same inputs, in one
process; and the 18 s paper scenario end to end from Python.

    python benches/tick.py [--rust-ticks N] [--numpy-ticks N]

prints one JSON line:

- ``rust_tick_ns``: median over repeats of the mean time of one master tick plus one slave
  tick of ``teleop_asp.Master``/``Slave`` called from Python (the binding's call overhead
  included: what a Python loop pays);
- ``rust_core_tick_ns``: the same work inside the core, from a whole simulated run
  (``simulate`` time / ticks, which also steps both plants, the channel and the log);
- ``numpy_tick_ns``: the same ticks of the NumPy twins composed as the core's master and
  slave (``TwinMaster``, ``TwinSlave`` of ``tests/test_controllers_twin.py``);
- ``ratio``: ``numpy_tick_ns / rust_tick_ns``; ``ratio_core``: against the core's;
- ``scenario_s``: wall time of ``Teleop(scenarios.paper()).run()`` (18 s at 1 kHz), median of
  5, and ``scenario_tuned_s`` for ``paper_tuned``.

The inputs are those of a simulated ``paper_tuned`` run: each side's encoder readings and
the packets it received, rebuilt from the run's logged packet ages.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from teleop_asp import Master, Slave, Teleop, _core, scenarios

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from test_controllers_twin import TwinMaster, TwinSlave


def _inputs(n: int) -> tuple[Any, list[Any]]:
    """A paper_tuned run of n ticks and, per tick, (y_m, y_s, seq to the master, seq to the
    slave) with -1 for no packet."""
    s = scenarios.paper_tuned(0).replace(duration=n / 1000.0)
    run = Teleop(s).run()
    ticks = []
    held_m = held_s = -1
    for k in range(len(run)):
        pm = ps = -1
        if np.isfinite(run.t2_eff[k]):
            seq = k - round(run.t2_eff[k] / s.dt)
            if seq > held_m:
                pm = held_m = seq
        if np.isfinite(run.t1_eff[k]):
            seq = k - round(run.t1_eff[k] / s.dt)
            if seq > held_s:
                ps = held_s = seq
        ticks.append((float(run.q_m_meas[k]), float(run.q_s_meas[k]), pm, ps))
    return s, ticks


def _drive(master: Any, slave: Any, ticks: list[Any]) -> float:
    fwd: list[Any] = []
    fb: list[Any] = []
    t0 = time.perf_counter()
    for y_m, y_s, pm, ps in ticks:
        _, f = master.step(y_m, fb[pm] if pm >= 0 else None)
        fwd.append(f)
        _, b = slave.step(y_s, fwd[ps] if ps >= 0 else None)
        fb.append(b)
    return (time.perf_counter() - t0) / len(ticks)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rust-ticks", type=int, default=18_000)
    ap.add_argument("--numpy-ticks", type=int, default=1_500)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()

    s, ticks = _inputs(a.rust_ticks)
    d = s.to_dict()
    rust = statistics.median(
        _drive(Master(d), Slave(d), ticks) for _ in range(a.repeats)
    )
    numpy = statistics.median(
        _drive(TwinMaster(s), TwinSlave(s), ticks[: a.numpy_ticks])
        for _ in range(max(1, a.repeats // 2))
    )

    def wall(make: Any) -> float:
        out = []
        for _ in range(5):
            sc = make(0)
            t0 = time.perf_counter()
            Teleop(sc).run()
            out.append(time.perf_counter() - t0)
        return statistics.median(out)

    core = []
    for _ in range(5):
        t0 = time.perf_counter()
        _core.simulate(d)
        core.append((time.perf_counter() - t0) / len(ticks))
    rust_core = statistics.median(core)
    print(
        json.dumps(
            {
                "rust_tick_ns": round(rust * 1e9),
                "rust_core_tick_ns": round(rust_core * 1e9),
                "numpy_tick_ns": round(numpy * 1e9),
                "ratio": round(numpy / rust, 1),
                "ratio_core": round(numpy / rust_core, 1),
                "scenario_s": round(wall(scenarios.paper), 4),
                "scenario_tuned_s": round(wall(scenarios.paper_tuned), 4),
            }
        )
    )


if __name__ == "__main__":
    main()
