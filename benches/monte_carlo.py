"""Monte-Carlo of ``paper_tuned``: threads, the cost of scoring, a 10 000-run projection.

    python benches/monte_carlo.py [--seeds 100] [--tries 5]

prints one JSON line, every figure the median of ``--tries`` tries (seconds for all seeds):

- ``sim_1_s``, ``sim_2_s``, ``sim_speedup``: the bare simulation on 1 and 2 threads of the
  core (``_core.simulate_many(..., columns=[])``: nothing recorded, nothing scored);
- ``scored_1_s``, ``scored_2_s``: the same runs scored by the core as they go, nothing
  recorded (``_core.score_many(..., record=False)``), and ``scoring_cost``, scored over
  bare on 2 threads (the issue's target: at most 1.2);
- ``mc_1_s``, ``mc_2_s``, ``mc_speedup``: end to end, ``teleop_asp.monte_carlo`` (scenario
  building, the scored batch, the results as dicts) on 1 and 2 threads (target: at least
  1.8);
- ``mc_chunk8_2_s``: the same on 2 threads in chunks of 8 runs (``chunk=8``, the default
  before chunks of ``MC_RUNS_PER_THREAD × threads``);
- ``per_run_ms``: ``mc_2_s`` per run, and ``projected_10000_s``: 10 000 runs at that rate
  (target: at most 120 s on the 2-core development machine);
- ``threads_available``: the cores the process may use.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from functools import partial

from teleop_asp import _core, monte_carlo, scenarios


def median_time(f: Callable[[], object], tries: int) -> float:
    """The median wall time of ``tries`` calls of ``f``, s."""
    times = []
    for _ in range(tries):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--tries", type=int, default=5)
    a = ap.parse_args()
    base = scenarios.paper_tuned()
    seeds = range(a.seeds)
    configs = [base.replace(seed=s).to_dict() for s in seeds]
    out: dict[str, float] = {}
    for th in (1, 2):
        out[f"sim_{th}_s"] = median_time(
            partial(_core.simulate_many, configs, th, columns=[]), a.tries
        )
        out[f"scored_{th}_s"] = median_time(
            partial(_core.score_many, configs, th, record=False), a.tries
        )
        out[f"mc_{th}_s"] = median_time(partial(monte_carlo, base, seeds, threads=th), a.tries)
    out["mc_chunk8_2_s"] = median_time(
        partial(monte_carlo, base, seeds, threads=2, chunk=8), a.tries
    )
    out["sim_speedup"] = out["sim_1_s"] / out["sim_2_s"]
    out["scoring_cost"] = out["scored_2_s"] / out["sim_2_s"]
    out["mc_speedup"] = out["mc_1_s"] / out["mc_2_s"]
    out["per_run_ms"] = 1e3 * out["mc_2_s"] / a.seeds
    out["projected_10000_s"] = 1e4 * out["mc_2_s"] / a.seeds
    out = {k: round(v, 3) for k, v in out.items()}
    out["threads_available"] = len(os.sched_getaffinity(0))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
