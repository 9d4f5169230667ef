"""The faults of ``docs/faults.md``, measured: ``python benches/faults.py``.

Each fault is added to ``paper_tuned`` and run on seeds 0–4; the script prints, per
fault, how many runs were stable, the mean free-motion position RMSE, the largest torque
commanded, what the controllers counted and the safe states they entered (mean entries and
ticks per run). The table in ``docs/faults.md`` is this output.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from teleop_asp import batch, scenarios


def both(**settings: Any) -> dict[str, Any]:
    """The same channel settings for both directions, as dotted keys."""
    out: dict[str, Any] = {}
    for k, v in settings.items():
        out[f"forward.{k}"] = v
        out[f"feedback.{k}"] = v
    return out


def sensor(side: str, kind: str, start: float, end: float, offset: float = 0.0) -> dict[str, Any]:
    """A sensor fault of ``side``'s encoder, as dotted keys."""
    d = f"{side}_device"
    return {f"{d}.fault": kind, f"{d}.fault_start": start, f"{d}.fault_end": end,
            f"{d}.fault_offset": offset}  # fmt: skip


GE = {
    "loss.kind": "gilbert_elliott",
    "loss.p_good_to_bad": 0.01,
    "loss.p_bad_to_good": 0.05,
    "loss.loss_good": 0.0,
    "loss.loss_bad": 1.0,
}
SPIKE = {"delay.kind": "piecewise", "delay.times": [0.0, 5.0, 5.5], "delay.delays": [0.1, 0.6, 0.1]}

#: name → dotted settings added to paper_tuned.
CASES: dict[str, dict[str, Any]] = {
    "none": {},
    "Bernoulli loss 30 %": both(**{"loss.kind": "bernoulli", "loss.p": 0.3}),
    "Bernoulli loss 50 %": both(**{"loss.kind": "bernoulli", "loss.p": 0.5}),
    "Gilbert–Elliott bursts": both(**GE),
    "duplication 20 %": both(duplicate=0.2),
    "delay spike 0.6 s for 0.5 s": both(**SPIKE),
    "outage 2 s, both ways": both(outages=[[7.0, 9.0]]),
    "outage 2 s, master → slave": {"forward.outages": [[7.0, 9.0]]},
    "corrupted packets 5 %": both(corrupt=0.05),
    "master NaN readings 0.1 s": sensor("master", "nan", 3.0, 3.1),
    "slave NaN readings 0.5 s": sensor("slave", "nan", 7.0, 7.5),
    "slave +inf readings 50 ms": sensor("slave", "inf", 2.0, 2.05),
    "master glitch 0.2 rad, 5 ms": sensor("master", "offset", 3.0, 3.005, 0.2),
    "slave offset 0.1 rad, 1 s": sensor("slave", "offset", 12.0, 13.0, 0.1),
    "master out of range, 20 ms": sensor("master", "offset", 4.0, 4.02, 10.0),
    "slave frozen 0.2 s (noisy encoders)": {
        "master_device.noise_sigma": 1e-4,
        "slave_device.noise_sigma": 1e-4,
        "safety.frozen_ticks": 20,
        **sensor("slave", "frozen", 5.0, 5.2),
    },
}

COUNTED = ("packets_rejected", "non_finite", "out_of_range", "frozen", "gated", "reacquired")


def measure(seeds: range) -> list[dict[str, Any]]:
    """One row per case: the measured figures."""
    rows = []
    for name, changes in CASES.items():
        rs = batch.runs([scenarios.paper_tuned(seed=s).replace(**changes) for s in seeds])
        ms = [r.metrics() for r in rs]
        counted: dict[str, float] = {}
        for side in ("master", "slave"):
            for what in COUNTED:
                v = float(np.mean([r.counters[f"{side}_{what}"] for r in rs]))
                if v:
                    counted[f"{side} {what}"] = v
        rows.append(
            {
                "fault": name,
                "stable": sum(bool(m["stable"]) for m in ms),
                "runs": len(rs),
                "rmse_free_mrad": 1e3 * float(np.mean([m["pos_rmse_free"] for m in ms])),
                # commanded, before the device's saturation
                "max_torque": max(
                    float(np.max(np.abs(np.concatenate([r.t_m_cmd, r.t_s_cmd])))) for r in rs
                ),
                "counted": counted,
                "safe": {
                    side: (
                        float(np.mean([r.counters[f"{side}_safe_entries"] for r in rs])),
                        float(np.mean([r.counters[f"{side}_safe_ticks"] for r in rs])),
                    )
                    for side in ("master", "slave")
                },
            }
        )
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    """The rows as the markdown table of docs/faults.md."""
    out = [
        "| fault | stable | pos RMSE free (mrad) | max \\|T\\| (N·m) | counted (per run) "
        "| safe state m / s (entries, ticks per run) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        counted = ", ".join(f"{k} {v:g}" for k, v in r["counted"].items()) or "—"
        (em, tm), (es, ts) = r["safe"]["master"], r["safe"]["slave"]
        safe = "—" if em == es == 0 else f"{em:g}, {tm:g} / {es:g}, {ts:g}"
        out.append(
            f"| {r['fault']} | {r['stable']}/{r['runs']} | {r['rmse_free_mrad']:.1f} "
            f"| {r['max_torque']:.3f} | {counted} | {safe} |"
        )
    return "\n".join(out)


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 (default 5)")
    args = ap.parse_args()
    print(markdown(measure(range(args.seeds))))


if __name__ == "__main__":
    main()
