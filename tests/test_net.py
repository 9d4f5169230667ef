"""Master and slave as real-time processes over UDP on 127.0.0.1 (teleop_asp.net): a
loopback run, a killed slave, a SIGTERM, different keys and a garbage flood. Each run is
a few seconds; nothing is sent off the machine."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teleop_asp import ConfigError, InputError, load, net, scenarios
from teleop_asp.scenario import Scenario

DT = 1e-3


def _realtime(d: Path) -> dict[str, Any]:
    rt: dict[str, Any] = json.loads((d / "realtime.json").read_text())
    return rt


def _check_fields(rt: dict[str, Any]) -> None:
    for f in net.REALTIME_FIELDS:
        assert f in rt, f
    assert rt["packets_rx"] == rt["packets_accepted"] + sum(rt["packets_rejected"].values())
    for e in rt["events"]:
        assert {"t", "what", "tick", "side"} <= set(e)


class Pair:
    """Both sides started as processes of the CLI, from a common epoch."""

    def __init__(self, tmp: Path, s: Scenario, keys: tuple[Path | None, Path | None]) -> None:
        path = tmp / "scenario.toml"
        s.save(path)
        pm, ps = net.free_ports(2)
        self.scenario = s
        self.addr = {"master": ("127.0.0.1", pm), "slave": ("127.0.0.1", ps)}
        text = {k: f"{h}:{p}" for k, (h, p) in self.addr.items()}
        self.dir = {side: tmp / side for side in ("master", "slave")}
        roles = (("master", "slave", keys[0]), ("slave", "master", keys[1]))
        self.procs = {
            side: net.spawn_side(side, path, text[side], text[other], self.dir[side],
                                 key_file=key)
            for side, other, key in roles
        }  # fmt: skip
        self.epoch = net.release(self.procs.values())

    def wait(self, timeout: float = 30.0) -> dict[str, int]:
        return {side: p.wait(timeout) for side, p in self.procs.items()}

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
            p.wait()
            for f in (p.stdin, p.stdout):
                if f is not None:
                    f.close()


@pytest.fixture
def start_pair(tmp_path: Path) -> Iterator[Callable[..., Pair]]:
    """``start_pair(duration, keys=(None, None))``: a :class:`Pair` of ``paper_tuned(0)``
    lasting ``duration`` s, started in ``tmp_path`` and closed when the test ends."""
    made: list[Pair] = []

    def start(duration: float, keys: tuple[Path | None, Path | None] = (None, None)) -> Pair:
        pair = Pair(tmp_path, scenarios.paper_tuned(0).replace(duration=duration), keys)
        made.append(pair)
        return pair

    yield start
    for p in made:
        p.close()


def test_a_loopback_run_is_stable_and_reports_its_timing(tmp_path: Path) -> None:
    run = net.loopback(scenarios.paper_tuned(0), duration=5.0, out=tmp_path)
    assert len(run) == 5000
    m = run.metrics()
    assert m["stable"], m
    assert json.loads((tmp_path / "metrics.json").read_text())["stable"] is True
    assert len(load(tmp_path / "run.npz")) == 5000
    for side in ("master", "slave"):
        rt = _realtime(tmp_path / side)
        _check_fields(rt)
        assert rt["side"] == side
        assert rt["ticks"] >= 5000
        assert rt["packets_accepted"] > 200
        assert rt["packets_rejected"]["size"] == 0
        assert rt["period_p50_us"] == pytest.approx(1000.0, abs=100.0)
        assert rt["period_max_us"] >= rt["period_p999_us"] >= rt["period_p99_us"]
        assert rt["realtime"]["requested"] is False
        assert not [e for e in rt["events"] if e["what"] != "resume"], rt["events"]
    # One-way ages on the shared clock: U[0.04, 0.2] s per packet, held freshest: ~55 ms.
    for c in ("t1_eff", "t2_eff"):
        assert 0.045 < np.nanmean(run[c]) < 0.075, c
    assert np.all(np.isfinite(run.q_m)) and np.all(np.isfinite(run.q_s))


def test_a_killed_slave_puts_the_master_in_its_safe_state_and_sigterm_stops_it(
    start_pair: Callable[..., Pair],
) -> None:
    pair = start_pair(4.0)
    s = pair.scenario
    time.sleep(max(0.0, pair.epoch + 1.5 - time.monotonic()))
    pair.procs["slave"].kill()
    t_kill = time.monotonic() - pair.epoch
    time.sleep(max(0.0, pair.epoch + 2.5 - time.monotonic()))
    pair.procs["master"].send_signal(signal.SIGTERM)
    assert pair.procs["master"].wait(20) == 0
    rt = _realtime(pair.dir["master"])
    _check_fields(rt)
    safe = [e for e in rt["events"] if e["what"].startswith("safe:")]
    assert safe, rt["events"]
    bound = s.safety.t_max + s.feedback.delay.high + 2 * DT
    assert t_kill < safe[0]["t"] <= t_kill + bound, (t_kill, safe[0])
    # SIGTERM: a clean stop, logged, the log written up to it.
    assert rt["interrupted"] is True
    stop = [e for e in rt["events"] if e["what"] == "stop"]
    assert len(stop) == 1 and 2.4 < stop[0]["t"] < 2.7, stop
    run = load(pair.dir["master"] / "run.npz")
    assert stop[0]["tick"] < len(run) < 4000
    k = int(safe[0]["tick"])
    assert np.all(run.safe_m[k : stop[0]["tick"]] > 0)
    assert np.all(np.isfinite(run.t_m))


def test_different_keys_exchange_nothing_and_both_go_safe(
    tmp_path: Path, start_pair: Callable[..., Pair]
) -> None:
    keys = []
    for name in ("a.key", "b.key"):
        k = tmp_path / name
        k.write_bytes(os.urandom(32))
        k.chmod(0o600)  # a key others may read is refused
        keys.append(k)
    pair = start_pair(1.0, (keys[0], keys[1]))
    s = pair.scenario
    assert pair.wait() == {"master": 0, "slave": 0}
    for side in ("master", "slave"):
        rt = _realtime(pair.dir[side])
        _check_fields(rt)
        assert rt["keyed"] is True
        assert rt["packets_accepted"] == 0
        assert rt["packets_rx"] > 0
        assert rt["packets_rejected"]["mac"] == rt["packets_rx"]
        safe = [e for e in rt["events"] if e["what"] == "safe:silence"]
        assert safe and safe[0]["t"] == pytest.approx(s.safety.t_max, abs=3 * DT), rt["events"]
        # The key never appears in what is written.
        text = (pair.dir[side] / "realtime.json").read_text()
        assert keys[0].read_bytes().hex() not in text


def test_a_garbage_flood_is_rejected_and_counted_and_the_run_stays_stable(
    start_pair: Callable[..., Pair],
) -> None:
    pair = start_pair(3.0)
    s = pair.scenario
    rng = np.random.default_rng(7)
    sent = {"master": 0, "slave": 0}
    time.sleep(max(0.0, pair.epoch + 0.5 - time.monotonic()))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        # 1000 datagrams in about a second (500 at each port): random lengths, and the
        # lengths of the format with random bytes.
        for i in range(1000):
            side = ("master", "slave")[i % 2]
            n = int(rng.choice([108, 156, int(rng.integers(1, 200))]))
            sock.sendto(rng.bytes(n), pair.addr[side])
            sent[side] += 1
            time.sleep(1e-3)
    assert pair.wait() == {"master": 0, "slave": 0}
    for side in ("master", "slave"):
        rt = _realtime(pair.dir[side])
        _check_fields(rt)
        # the handshake's (the first genuine datagrams, sent before their sender had
        # heard this side) are refused as "session"; the garbage never gets that far
        handshake = rt["packets_rejected"]["session"]
        rejected = sum(rt["packets_rejected"].values()) - handshake
        assert sent[side] * 0.95 <= rejected <= sent[side], (side, rt["packets_rejected"])
        assert handshake <= 3, rt["packets_rejected"]
        assert rt["packets_accepted"] > 100
    run = net.merge(load(pair.dir["master"] / "run.npz"), load(pair.dir["slave"] / "run.npz"), s)
    assert run.metrics()["stable"]
    assert not [e for e in run.events if e["what"].startswith("safe:")], run.events


def test_run_master_and_run_slave_in_one_process(tmp_path: Path) -> None:
    s = scenarios.paper_tuned(1).replace(duration=0.6)
    pm, ps = net.free_ports(2)
    epoch = time.monotonic() + 0.2
    out: dict[str, net.SideRun] = {}

    def side(name: str) -> None:
        fn = net.run_master if name == "master" else net.run_slave
        bind, peer = (pm, ps) if name == "master" else (ps, pm)
        out[name] = fn(s, f"127.0.0.1:{bind}", f"127.0.0.1:{peer}", start_at=epoch)

    threads = [threading.Thread(target=side, args=(n,)) for n in ("master", "slave")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    m, sl = out["master"], out["slave"]
    assert isinstance(m, net.SideRun) and m.side == "master" and sl.side == "slave"
    assert len(m) == len(sl) == 600
    assert "q_m" in m and "q_s" not in m and "q_s" in sl
    assert m.counters["packets_accepted"] > 0 and m.counters["packets_rejected_mac"] == 0
    run = net.merge(m, sl, s)
    assert run.names[0] == "t" and "q_s" in run and "tau_hat" in run
    m.save(tmp_path / "m.npz")
    assert load(tmp_path / "m.npz").counters == m.counters


def test_bad_addresses_and_keys_are_config_errors(tmp_path: Path) -> None:
    s = scenarios.paper_tuned(0).replace(duration=0.1)
    with pytest.raises(ConfigError) as e:
        net.run_master(s, "nowhere", "127.0.0.1:9")
    assert e.value.field == "bind"
    with pytest.raises(ConfigError) as e:
        net.run_slave(s, "127.0.0.1:0", "127.0.0.1:9", key_file=tmp_path / "none.key")
    assert e.value.field == "key_file"
    # A key the group or others may read: refused before it is read, the fix named.
    shared = tmp_path / "shared.key"
    shared.write_bytes(os.urandom(32))
    shared.chmod(0o644)
    with pytest.raises(ConfigError) as e:
        net.run_slave(s, "127.0.0.1:0", "127.0.0.1:9", key_file=shared)
    assert e.value.field == "key_file"
    assert "mode 644" in str(e.value) and "chmod 600" in str(e.value)
    # Without a key, off loopback: refused unless insecure.
    with pytest.raises(ConfigError) as e:
        net.run_master(s, "0.0.0.0:0", "127.0.0.1:9")
    assert e.value.field == "key_file"
    with pytest.raises(ConfigError) as e:
        net.run_master(s, "127.0.0.1:0", "127.0.0.1:9", spin=1.0)
    assert e.value.field == "spin"


def test_the_cli_refuses_bad_arguments_in_one_line(tmp_path: Path) -> None:
    p = subprocess.run(
        ["teleop-asp", "master", "paper_tuned", "--bind", "127.0.0.1:0", "--peer", "x",
         "--duration", "0.1"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert p.returncode == 2
    assert p.stderr.strip().splitlines()[-1].startswith("teleop-asp: error:")
    assert "peer" in p.stderr


def test_a_restarted_slave_is_taken_at_once(tmp_path: Path) -> None:
    # The slave's first run ends at 0.8 s; a new one (a new session, numbering from 0)
    # starts on the same port at 1.4 s, after more than t_max of silence: the master
    # takes it on its first packet and leaves its safe state at once.
    s = scenarios.paper_tuned(0).replace(duration=3.0)
    pm, ps = net.free_ports(2)
    epoch = time.monotonic() + 0.2
    out: dict[str, net.SideRun] = {}

    def master() -> None:
        out["master"] = net.run_master(s, f"127.0.0.1:{pm}", f"127.0.0.1:{ps}", start_at=epoch)

    def slave(name: str, duration: float, start_at: float | None) -> None:
        out[name] = net.run_slave(s, f"127.0.0.1:{ps}", f"127.0.0.1:{pm}",
                                  duration=duration, start_at=start_at)  # fmt: skip

    tm = threading.Thread(target=master)
    tm.start()
    slave("first", 0.8, epoch)
    time.sleep(max(0.0, epoch + 1.4 - time.monotonic()))
    slave("second", 1.4, None)
    tm.join(30)
    events = out["master"].events
    whats = [e["what"] for e in events]
    assert "safe:silence" in whats and "peer_session" in whats, events
    k = whats.index("peer_session")
    assert whats[k + 1] == "resume", events
    assert events[k + 1]["tick"] - events[k]["tick"] <= 2, events
    # after the restart, within its packets' delay (and a margin for starting a thread on
    # a loaded 2-core machine)
    assert 1.4 < events[k]["t"] < 1.4 + s.feedback.delay.high + 0.6, events
    # refused: only the handshakes' datagrams, sent by each slave before it had heard
    # the master
    c = out["master"].counters
    assert c["packets_rejected_total"] == c["packets_rejected_session"] <= 6, c


def test_a_bad_path_argument_is_an_input_error_naming_it() -> None:
    s = scenarios.paper_tuned(0).replace(duration=0.1)
    for field, kw in (("key_file", {"key_file": 123}), ("hd_library", {"hd_library": 4.5})):
        with pytest.raises(InputError) as e:
            net.run_master(s, "127.0.0.1:0", "127.0.0.1:9", device="openhaptics", **kw)
        assert e.value.field == field
    with pytest.raises(ConfigError) as e2:
        net.run_master(s, "127.0.0.1:0", "127.0.0.1:9", device="openhaptics",
                       hd_library="/nonexistent/libHD.so")  # fmt: skip
    assert e2.value.field == "hd_library"
    with pytest.raises(ConfigError) as e2:
        net.run_master(s, "127.0.0.1:0", "127.0.0.1:9", device="phantom")
    assert e2.value.field == "device"
    # a sensor fault is the simulated joint's: a real device refuses it (before the
    # library is opened), not drops it
    fault = dataclasses.replace(s.master_device, fault="nan", fault_start=0.01, fault_end=0.02)
    faulty = s.replace(master_device=fault)
    with pytest.raises(ConfigError) as e2:
        net.run_master(faulty, "127.0.0.1:0", "127.0.0.1:9", device="openhaptics",
                       hd_library="/nonexistent/libHD.so")  # fmt: skip
    assert e2.value.field == "master_device.fault"


FAKE_HD = Path(__file__).parent.parent / "crates/teleop-core/tests/fake_hd.c"


def test_the_cli_runs_a_side_on_openhaptics_against_a_fake_libhd(tmp_path: Path) -> None:
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        pytest.skip("no C compiler")
    lib, log = tmp_path / "libHD.so", tmp_path / "fake_hd.log"
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(lib), str(FAKE_HD),
                    f'-DLOG_PATH="{log}"', "-lpthread", "-lm"], check=True)  # fmt: skip
    pm, ps = net.free_ports(2)
    p = subprocess.run(
        ["teleop-asp", "master", "paper_tuned", "--device", "openhaptics", "--hd-library",
         str(lib), "--bind", f"127.0.0.1:{pm}", "--peer", f"127.0.0.1:{ps}",
         "--duration", "0.5", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    rt = _realtime(tmp_path / "out")
    assert rt["backend"] == "openhaptics" and rt["ticks"] == 600 and rt["fault"] is None
    rows = [line.split() for line in log.read_text().splitlines()]
    assert rows[-1][0] == "end" and "disabled=1" in rows[-1] and len(rows) == 601
    run = load(tmp_path / "out" / "run.npz")
    assert np.array_equal(run["q_m_meas"], [float(r[0]) for r in rows[:500]])
    assert np.array_equal(run["t_m"] * 1e3, [float(r[1]) for r in rows[:500]])
