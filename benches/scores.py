"""The scores in the core against their NumPy twin: time per run, in one script run.

``python benches/scores.py [runs]`` (default 100) simulates ``runs`` seeds of
``scenarios.paper_tuned()`` on one thread and prints, per run (median and mean):

- ``metrics.compute`` (NumPy) on the recorded arrays: what ``Run.metrics()`` cost before;
- ``_core.score_arrays`` on the same arrays: what ``Run.metrics()`` costs now;
- the bare simulation with its log (``_core.simulate_many``), and the simulation scored as it
  runs without one (``_core.score_many(record=False)``, what ``monte_carlo`` does now): the
  streaming scorer's cost is their difference;
- end to end, the old Monte-Carlo path (simulate with the log, then ``metrics.compute``)
  against the new one, and the ratio; and the largest relative difference of any score
  between the twins (the pe_min_eig scores, zero to rounding, left out).
"""

from __future__ import annotations

import math
import statistics
import sys
import time

from teleop_asp import _core, metrics, scenarios


def _flat(m: dict, prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for k, v in m.items():
        if k == "counters":
            continue
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        elif not isinstance(v, bool):
            out[f"{prefix}{k}"] = float(v)
    return out


def main(n: int) -> None:
    base = scenarios.paper_tuned()
    batch = [base.replace(seed=s) for s in range(n)]
    dicts = [s.to_dict() for s in batch]

    t0 = time.perf_counter()
    logs = [_core.simulate_many([d], 1) for d in dicts]
    t_sim = (time.perf_counter() - t0) / n

    t_py, t_core, worst = [], [], 0.0
    for s, [(arrays, counters, _f, _e)] in zip(batch, logs, strict=True):
        t = time.perf_counter()
        ref = metrics.compute(arrays, s, counters)
        t_py.append(time.perf_counter() - t)
        t = time.perf_counter()
        core = _core.score_arrays(s.to_dict(), arrays, int(counters["fault_tick"]))
        t_core.append(time.perf_counter() - t)
        a, b = _flat(core), _flat(ref)
        for k, y in b.items():
            x = a[k]
            if k.startswith("pe_min_eig") or x == y or (math.isnan(x) and math.isnan(y)):
                continue
            worst = max(worst, abs(x - y) / abs(y))
    del logs

    t0 = time.perf_counter()
    for d in dicts:
        _core.score_many([d], 1, record=False)
    t_stream = (time.perf_counter() - t0) / n

    ms = 1e3
    print(f"{n} runs of paper_tuned (18 s, 18 000 ticks), one thread")
    print(f"  metrics.compute (NumPy)      median {statistics.median(t_py) * ms:6.2f} ms"
          f"  mean {statistics.fmean(t_py) * ms:6.2f} ms")  # fmt: skip
    print(f"  _core.score_arrays           median {statistics.median(t_core) * ms:6.2f} ms"
          f"  mean {statistics.fmean(t_core) * ms:6.2f} ms")  # fmt: skip
    print(f"  simulation with its log      mean {t_sim * ms:6.2f} ms")
    print(f"  simulation scored, no log    mean {t_stream * ms:6.2f} ms"
          f"  (scoring streaming: {(t_stream - t_sim) * ms:+.2f} ms a run)")  # fmt: skip
    old = t_sim + statistics.fmean(t_py)
    print(f"  Monte-Carlo per run: before {old * ms:6.2f} ms, after {t_stream * ms:6.2f} ms,"
          f" {old / t_stream:.2f}x")  # fmt: skip
    print(f"  metrics time: {statistics.fmean(t_py) / statistics.fmean(t_core):.1f}x less "
          "(Run.metrics), and the scores of a Monte-Carlo run cost "
          f"{(t_stream - t_sim) / statistics.fmean(t_py) * 100:.1f} % of NumPy's")
    print(f"  largest relative difference core vs NumPy (pe_min_eig aside): {worst:.3g}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)
