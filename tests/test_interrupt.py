"""Ctrl-C stops every long call into the core.

Each long call (a run, a batch, a soak, an estimator over a whole series) releases the GIL;
it runs Python's signal handlers every 50 ms of wall time (``crates/teleop-py/src/
interrupt.rs``), so SIGINT raises ``KeyboardInterrupt`` within about that, not when the call
ends, and never as a ``PanicException`` (which a fresh process once got, from the NumPy API
loaded after the call). Each case runs in a child process started fresh, which starts a
call that would take many seconds, is sent SIGINT a second later, and must catch a
``KeyboardInterrupt`` (and stay usable) within a few seconds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

_CHILD = """
import signal, sys, time
# A shell that starts a job in the background without job control hands it SIGINT
# ignored, and Python then installs no handler of its own: restore Ctrl-C's.
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
import teleop_asp as ta
from teleop_asp import _core, scenarios
{setup}
print("ready", flush=True)
try:
    {call}
except KeyboardInterrupt:
    print("interrupted", time.monotonic(), flush=True)
    # still usable afterwards
    ta.DelayObserver().step(0.0, 0.0)
    _core.simulate(scenarios.paper_tuned().replace(duration=0.01))
    print("usable", flush=True)
    sys.exit(42)
print("finished", flush=True)
"""

# Each takes far longer than the second before SIGINT (seconds to minutes).
CASES = {
    "simulate": ("s = scenarios.paper_tuned().replace(duration=3600.0)",
                 "ta.Teleop(s).run()"),
    "simulate_many": ("d = scenarios.paper_tuned().replace(duration=1200.0).to_dict()",
                      "_core.simulate_many([d] * 4, 2)"),
    "soak": ("s = scenarios.paper_tuned()", "_core.soak(s, 10**8, 10**6)"),
    "ieaob_run": ("t = np.arange(10**7) * 1e-3; y = 0.1 * np.sin(t); u = 0.01 * np.cos(t)",
                  "ta.Ieaob('slave').run(y, u)"),
    "delay_observer_run": ("u = 0.3 * np.sin(np.arange(10**6) * 2e-3); y = np.roll(u, 100)",
                           "ta.DelayObserver(bank_size=5000).run(u, y)"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(CASES))
def test_ctrl_c_stops_a_long_call(case: str) -> None:
    setup, call = CASES[case]
    proc = subprocess.Popen(
        [sys.executable, "-c", _CHILD.format(setup=setup, call=call)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "RUST_BACKTRACE": "0"},
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(1.0)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
        proc.communicate()  # reap it and close its pipes, whatever happened above
    exited = time.monotonic() - sent
    lines = out.split()
    assert proc.returncode == 42, (out, err[-800:])
    latency = float(lines[lines.index("interrupted") + 1]) - sent
    assert "usable" in lines
    # Measured about 0.05 s (the check interval) on an idle machine; bounded loosely here
    # so that a loaded one does not fail the test.
    assert latency < 2.0, latency
    assert exited < 5.0, exited
