"""Smoke test of an installed teleop-asp, run by ``.ci/run`` in a fresh virtual environment
of each CPython the package claims (3.10 and the newest CI has) with the one abi3 wheel:

    python tests/smoke.py

It imports the package, runs a short scenario in the core, round-trips a scenario through
TOML and a run through ``.npz``, runs the console script, and prints one line. Not a
pytest module: it needs nothing but the wheel and its dependencies.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

import teleop_asp as ta
from teleop_asp import _core, scenarios


def main() -> int:
    """Run the checks; raise on the first that fails.

    Returns
    -------
    int
        Exit status 0.
    """
    core = Path(_core.__file__ or "")
    assert ".abi3." in core.name, f"not the abi3 extension: {core.name}"
    s = scenarios.paper_tuned(seed=3).replace(duration=0.5)
    run = ta.Teleop(s).run()
    assert len(run) == 500 and np.all(np.isfinite(run.q_s))
    m = run.metrics()
    assert isinstance(m["stable"], bool)
    with tempfile.TemporaryDirectory() as d:
        toml = s.save(Path(d) / "s.toml")
        assert ta.Scenario.load(toml) == s  # tomllib, or tomli on 3.10
        back = ta.load(run.save(Path(d) / "run.npz"))
        assert back.scenario == s and back.q_s.tobytes() == run.q_s.tobytes()
        cli = subprocess.run(
            [sys.executable, "-m", "teleop_asp.cli", "run", str(toml), "--no-plots",
             "--out", str(Path(d) / "out")],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        assert cli.returncode == 0, cli.stderr
        assert (Path(d) / "out" / s.name / "run.npz").is_file()
        bad = subprocess.run(
            [sys.executable, "-m", "teleop_asp.cli", "run", "paper_tunned"],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        assert bad.returncode == 2 and bad.stderr.count("\n") == 1, bad.stderr
    v = sys.version_info
    print(
        f"smoke: CPython {v.major}.{v.minor}.{v.micro}, teleop-asp {ta.__version__}, "
        f"{core.name}: run, metrics, TOML and .npz round trips, CLI ok"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
