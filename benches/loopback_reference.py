"""The simulated reference of the README's loopback run: the 5 %, 50 % and 95 % quantiles
of ``paper_tuned``'s position RMSE and contact force RMSE over 20 seeds (0-19) of the
same 18 s, written to ``docs/results/realtime/sim_seeds.json``.

Run from the repository's root: ``python benches/loopback_reference.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from teleop_asp import batch, scenarios

OUT = Path("docs/results/realtime/sim_seeds.json")
KEYS = ("pos_rmse", "force_rmse_contact")


def main() -> None:
    s = scenarios.paper_tuned().replace(duration=18.0)
    rows = batch.monte_carlo(s, range(20))
    out: dict[str, object] = {"scenario": "paper_tuned", "duration": 18.0, "seeds": 20}
    for k in KEYS:
        v = np.array([float(r[k]) for r in rows])
        out[k] = {
            "q05": float(np.quantile(v, 0.05)),
            "q50": float(np.quantile(v, 0.5)),
            "q95": float(np.quantile(v, 0.95)),
            "values": [float(x) for x in v],
        }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: out[k] for k in KEYS}, indent=1)[:600])


if __name__ == "__main__":
    main()
