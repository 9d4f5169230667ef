"""What must not change by accident (issue 12: the scenario moves into the core).

- The recorded columns of ``paper_tuned`` and of every comparison controller on seeds 0–4
  are those pinned in ``fixtures/pinned_runs.json`` (SHA-256, ``fixtures/make_fixtures.py``);
  work that changes the numerics on purpose re-pins there and says so.
- A scenario file and a saved run written by the package on 2026-12-16 still load, and
  give what they gave.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import teleop_asp as ta
from teleop_asp import scenarios

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))
from make_fixtures import CONTROLLERS, SEEDS, digest  # noqa: E402

PINNED: dict[str, str] = json.loads((FIXTURES / "pinned_runs.json").read_text())


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_recorded_columns_are_pinned(controller: str) -> None:
    runs = ta.runs([scenarios.paper_tuned(seed=s).replace(controller=controller) for s in SEEDS])
    for seed, run in zip(SEEDS, runs, strict=True):
        assert digest(run) == PINNED[f"{controller}/{seed}"], (controller, seed)


def test_a_scenario_file_of_2026_12_16_loads() -> None:
    s = ta.Scenario.load(FIXTURES / "scenario-2026-12-16.toml")
    assert s == scenarios.paper_tuned()


def test_a_run_saved_on_2026_12_16_loads() -> None:
    old = ta.load(FIXTURES / "run-2026-12-16.npz")
    assert old.scenario == scenarios.paper_tuned().replace(duration=0.5)
    new = ta.Teleop(old.scenario).run()
    assert old.names == new.names
    for name in old.names:
        a, b = np.asarray(getattr(old, name)), np.asarray(getattr(new, name))
        assert a.tobytes() == b.tobytes(), name
    assert old.counters == new.counters and old.events == new.events
