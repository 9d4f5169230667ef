"""``benches/faults.py`` (which measures the table of ``docs/faults.md``), loaded as a
module for the tests that run its faults: ``both()``, ``sensor()``, ``GE`` and ``SPIKE``
(the Gilbert–Elliott bursts and the delay spike). ``benches`` is no package, so it is
loaded from its path, once."""

from __future__ import annotations

import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location(
    "faults_bench", Path(__file__).resolve().parents[1] / "benches" / "faults.py"
)
assert _spec is not None and _spec.loader is not None
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)
both, sensor = bench.both, bench.sensor
