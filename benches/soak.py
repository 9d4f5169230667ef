"""The soak test: 10^7 ticks (2.8 h at 1 kHz) of ``paper_tuned`` with a repeating motion.

    python benches/soak.py [--ticks N] [--every N] [--seed N] [--out soak.json]

runs :func:`teleop_asp.soak.soak` on :func:`teleop_asp.soak.default_scenario` (the operator
repeating ``0.45 sin(2π t / 5.5)`` rad, which crosses the 0.25 rad wall once a period) in
the Rust core, which keeps no per-tick log: it checks every tick (values finite, the three
observers' covariances positive definite and symmetric) and keeps the extremes of the
estimates, covariance diagonals, torques and positions, and a sample row every ``--every``
ticks. Prints a short table: the verdict and each check, the covariances' smallest
eigenvalues and largest diagonals, the parameter ranges against their bounds
(:class:`teleop_asp.soak.SoakBounds`), the torque and position maxima, and the counters
(recoveries, gated readings, safe-state entries, ...). ``--out`` writes
:meth:`teleop_asp.soak.SoakResult.summary` as JSON. Exits with status 1 if the soak is not
healthy.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from teleop_asp.soak import DEFAULT_EVERY, DEFAULT_TICKS, default_scenario, soak

#: The counters the table shows (all are in the JSON).
COUNTERS = (
    "ieaob_m_recoveries",
    "ieaob_s_recoveries",
    "ieaob_v_recoveries",
    "ieaob_m_health_faults",
    "ieaob_s_health_faults",
    "ieaob_m_detections",
    "ieaob_s_detections",
    "delay_reacquisitions",
    "master_gated",
    "slave_gated",
    "master_reacquired",
    "slave_reacquired",
    "master_safe_entries",
    "slave_safe_entries",
    "master_packets_rejected",
    "slave_packets_rejected",
    "forward_lost",
    "feedback_lost",
    "fault_tick",
)


def _table(r: dict[str, Any]) -> str:
    lines = [
        f"soak: {r['ticks']:,} ticks = {r['duration_s']:.0f} s "
        f"({r['duration_s'] / 3600:.2f} h) in {r['wall_time_s']:.1f} s wall "
        f"({r['ns_per_tick']:.0f} ns/tick)",
        f"healthy: {r['healthy']}   fault: {r['fault']}   non-finite ticks: "
        f"{r['non_finite_ticks']}",
    ]
    checks = r["checks"]
    failed = [k for k, ok in checks.items() if not ok]
    verdict = f"; FAILED: {', '.join(failed)}" if failed else ""
    lines.append(f"checks: {len(checks) - len(failed)}/{len(checks)} pass{verdict}")
    lines.append("")
    lines.append(f"{'P':<8}{'min eig':>12}{'max eig':>12}{'max diag':>12}{'not PD':>8}")
    for sfx, name in (("_m", "IEAOB_m"), ("_s", "IEAOB_s"), ("_v", "IEAOB_v")):
        lines.append(
            f"{name:<8}{r['p_min_eig' + sfx]:>12.3e}{r['p_max_eig' + sfx]:>12.3e}"
            f"{r['p_max_diag' + sfx]:>12.3e}{r['p_not_pd_ticks' + sfx]:>8}"
        )
    lines.append("")
    lines.append(f"{'estimate':<10}{'min':>12}{'max':>12}{'low':>12}{'high':>12}{'final':>12}")
    params = r["parameters"]
    final = r["final"]
    for name, p in params.items():
        last = final.get(name)
        last_s = f"{last:>12.4e}" if last is not None else f"{'':>12}"
        lines.append(
            f"{name:<10}{p['min']:>12.4e}{p['max']:>12.4e}{p['low']:>12.4e}{p['high']:>12.4e}"
            + last_s
        )
    lines.append("")
    for side in ("m", "s"):
        lines.append(
            f"|t_{side}| max {r['max_abs_t_' + side]:.4f} N·m (limit "
            f"{r['torque_limit_' + side]}, {r['saturated_ticks_' + side]} ticks at it); "
            f"|q_{side}| max {r['max_abs_q_' + side]:.4f} rad (bound {r['q_limit']:.2f})"
        )
    lines.append(
        f"|q_m - q_s| max {r['max_abs_q_err']:.4f} rad; wall contacts "
        f"{r['contact_entries']}, {r['contact_ticks']} ticks in contact"
    )
    lines.append("")
    counters = r["counters"]
    lines.extend(f"{k:<26}{counters.get(k, float('nan')):>14.0f}" for k in COUNTERS)
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=DEFAULT_TICKS)
    ap.add_argument("--every", type=int, default=DEFAULT_EVERY)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="write the JSON summary here")
    a = ap.parse_args()

    result = soak(default_scenario(a.seed), ticks=a.ticks, every=a.every)
    summary = result.summary()
    summary["seed"] = a.seed
    if a.out is not None:
        a.out.write_text(json.dumps(summary, indent=1) + "\n")
    print(_table(summary))
    if not result.healthy:
        sys.exit(1)


if __name__ == "__main__":
    main()
