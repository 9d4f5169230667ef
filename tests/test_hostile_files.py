"""Hostile or careless files: scenario names that leave the output directory, files that
are no files or far too large, archives that inflate to gigabytes, JSON nested thousands
deep, numbers out of range (docs/faults.md, "Hostile or careless files")."""

from __future__ import annotations

import functools
import io
import json
import os
import struct
import subprocess
import sys
import textwrap
import tracemalloc
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import teleop_asp as ta
from teleop_asp import ConfigError, InputError, Scenario, scenarios
from teleop_asp.cli import main
from teleop_asp.scenario import MAX_FILE_BYTES

SHORT = Scenario(name="short", duration=0.02)  # 20 ticks


# --- the scenario's name ----------------------------------------------------------------

BAD_NAMES = ["../x", "../../etc", "/etc/passwd", "a/b", "a\\b", "", ".", "..", "a..b",
             ".hidden", "-rf", "_x", "x" * 65, "a b", "a\nb", "é", "a:b", "C:x"]  # fmt: skip
GOOD_NAMES = ["paper", "paper_tuned", "a", "A.b-c_1", "x" * 64, "2024-01-01.run"]


@pytest.mark.parametrize("name", BAD_NAMES)
def test_unsafe_names_are_refused(name: str) -> None:
    with pytest.raises(ConfigError) as e:
        Scenario().replace(name=name)
    assert (e.value.field, e.value.value) == ("name", name)
    with pytest.raises(ConfigError) as e:
        Scenario.from_toml(f"name = {json.dumps(name)}\n")
    assert e.value.field == "name"


@pytest.mark.parametrize("name", GOOD_NAMES)
def test_slug_names_are_kept(name: str) -> None:
    assert Scenario.from_toml(Scenario().replace(name=name).to_toml()).name == name


def test_run_writes_nothing_outside_out_for_a_hostile_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    toml = tmp_path / "evil.toml"
    toml.write_text(SHORT.to_toml().replace('name = "short"', 'name = "../escaped"'))
    out = tmp_path / "out"
    assert main(["run", str(toml), "--out", str(out), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "name" in err
    assert not (tmp_path / "escaped").exists()


def test_run_refuses_a_link_out_of_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The second line of defence: a valid name whose directory is a link elsewhere."""
    toml = tmp_path / "short.toml"
    SHORT.save(toml)
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "short").symlink_to(elsewhere)
    assert main(["run", str(toml), "--out", str(out), "--no-plots"]) == 2
    assert "not inside --out" in capsys.readouterr().err
    assert list(elsewhere.iterdir()) == []


# --- Scenario.load: only regular files, at most 1 MiB -----------------------------------

# Each case runs in a child with a time and memory limit: before the fix /dev/zero read
# until memory ran out and a FIFO blocked for ever.
_CHILD = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))
import teleop_asp as ta
try:
    {call}
except ta.TeleopError as exc:
    print(type(exc).__name__, getattr(exc, "field", None))
    sys.exit(0)
except BaseException as exc:
    print("escaped", type(exc).__name__, exc)
    sys.exit(1)
print("returned")
sys.exit(1)
"""


def _in_child(call: str) -> str:
    code = textwrap.dedent(_CHILD).format(call=call)
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{call} hung")
    assert proc.returncode == 0, proc.stdout + proc.stderr[-500:]
    return proc.stdout.strip()


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_scenario_load_refuses_a_device() -> None:
    assert _in_child("ta.Scenario.load('/dev/zero')") == "ConfigError path"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
def test_loads_refuse_a_fifo(tmp_path: Path) -> None:
    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)
    assert _in_child(f"ta.Scenario.load({str(fifo)!r})") == "ConfigError path"
    assert _in_child(f"ta.load({str(fifo)!r})") == "InputError path"


def test_scenario_load_refuses_a_directory(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as e:
        Scenario.load(tmp_path)
    assert e.value.field == "path" and "directory" in str(e.value)


def test_scenario_load_refuses_a_file_over_the_limit(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    big.write_text(SHORT.to_toml() + "#" * MAX_FILE_BYTES)  # a valid TOML file
    with pytest.raises(ConfigError) as e:
        Scenario.load(big)
    assert e.value.field == "path" and str(MAX_FILE_BYTES) in str(e.value)
    assert Scenario.load(big, max_bytes=2 * MAX_FILE_BYTES) == SHORT
    exact = tmp_path / "exact.toml"
    exact.write_bytes(SHORT.to_toml().encode())
    n = exact.stat().st_size
    assert Scenario.load(exact, max_bytes=n) == SHORT
    with pytest.raises(ConfigError):
        Scenario.load(exact, max_bytes=n - 1)


def test_scenario_load_refuses_a_file_that_grows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The size is checked first, and no more than the limit + 1 bytes are read."""
    from teleop_asp import _files

    p = tmp_path / "s.toml"
    p.write_text(SHORT.to_toml() + "#" * 5000)
    real = os.fstat

    def fstat_small(fd: int) -> os.stat_result:  # as if the file grew after the check
        st = list(real(fd))
        st[6] = 10  # st_size
        return os.stat_result(st)

    monkeypatch.setattr(_files.os, "fstat", fstat_small)
    with pytest.raises(ConfigError) as e:
        Scenario.load(p, max_bytes=1000)
    assert e.value.field == "path" and "grew" in str(e.value)


@pytest.mark.parametrize("text", ["a = " + "[" * 100_000, "a = " + "{b = " * 100_000])
def test_deeply_nested_toml_is_a_config_error(text: str) -> None:
    with pytest.raises(ConfigError):
        Scenario.from_toml(text)


def test_scenario_load_of_deep_toml(tmp_path: Path) -> None:
    p = tmp_path / "deep.toml"
    p.write_text("a = " + "[" * 100_000)
    with pytest.raises(ConfigError, match="deep"):
        Scenario.load(p)


# --- ta.load: a saved run ---------------------------------------------------------------


def _npy(a: Any) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asanyarray(a), allow_pickle=False)
    return buf.getvalue()


def _meta(scenario: Scenario = SHORT, **over: str) -> dict[str, bytes]:
    entries = {
        "__scenario__": scenario.to_toml(),
        "__counters__": "{}",
        "__version__": "0",
        "__events__": "[]",
        "__fault__": "null",
    }
    entries.update(over)
    return {f"{k}.npy": _npy(np.array(v)) for k, v in entries.items()}


def _zip(path: Path, members: list[tuple[str, bytes, int, int]]) -> None:
    """A zip of (name, deflated data, crc, uncompressed size) members, by hand: so that a
    member can declare gigabytes it inflates to without the test writing them."""
    local, central = io.BytesIO(), io.BytesIO()
    for name, data, crc, size in members:
        offset = local.tell()
        n = name.encode()
        local.write(struct.pack("<4s5H3L2H", b"PK\x03\x04", 20, 0, 8, 0, 0x21, crc,
                                len(data), size, len(n), 0) + n + data)  # fmt: skip
        central.write(struct.pack("<4s6H3L5H2L", b"PK\x01\x02", 20, 20, 0, 8, 0, 0x21, crc,
                                  len(data), size, len(n), 0, 0, 0, 0, 0, offset) + n)  # fmt: skip
    cd = central.getvalue()
    end = struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, len(members), len(members), len(cd),
                      local.tell(), 0)  # fmt: skip
    path.write_bytes(local.getvalue() + cd + end)


def _deflated(name: str, data: bytes) -> tuple[str, bytes, int, int]:
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    return name, c.compress(data) + c.flush(), zlib.crc32(data), len(data)


def _header(n: int) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": "<f8", "fortran_order": False, "shape": (n,)}
    )
    return buf.getvalue()


@functools.cache
def _bomb(name: str, gib: int) -> tuple[str, bytes, int, int]:
    """A valid .npy member of ``gib`` GiB of float64 zeros, deflated to ~1 MB/GiB."""
    n = gib * 2**30 // 8
    header = _header(n)
    chunk = bytes(2**24)
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    head = c.compress(header) + c.flush(zlib.Z_FULL_FLUSH)
    # after a full flush the compressor starts afresh: every chunk deflates alike
    block = c.compress(chunk) + c.flush(zlib.Z_FULL_FLUSH)
    count = n * 8 // len(chunk)
    crc = zlib.crc32(header)
    for _ in range(count):
        crc = zlib.crc32(chunk, crc)
    return name, head + block * count + c.flush(), crc, len(header) + n * 8


@pytest.fixture(scope="module")
def bomb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("bomb") / "run.npz"
    members = [_deflated(k, v) for k, v in _meta().items()]
    _zip(p, [*members, _bomb("t.npy", 2)])
    return p


def test_the_hand_made_zip_is_a_zip(tmp_path: Path) -> None:
    """The test's own zip writer: a small archive of it loads as the run it holds."""
    p = tmp_path / "run.npz"
    t = np.arange(SHORT.n_ticks) * SHORT.dt
    _zip(p, [_deflated(k, v) for k, v in {**_meta(), "t.npy": _npy(t)}.items()])
    run = ta.load(p)
    assert run.t.tobytes() == t.tobytes() and run.scenario == SHORT


def test_zip_bomb_is_refused_before_it_is_inflated(bomb: Path) -> None:
    assert bomb.stat().st_size < 4 * 2**20  # 2 GiB declared
    tracemalloc.start()
    try:
        with pytest.raises(InputError) as e:
            ta.load(bomb)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert e.value.field == "path" and "uncompressed" in str(e.value)
    assert peak < 32 * 2**20, peak


def test_zip_bomb_of_a_long_scenario_is_refused_by_the_total(tmp_path: Path) -> None:
    """A scenario of 10¹⁰ ticks could hold 80 GB an array: the total bound (1 GiB by
    default) refuses it."""
    long = SHORT.replace(duration=1e7)
    p = tmp_path / "run.npz"
    _zip(p, [*(_deflated(k, v) for k, v in _meta(long).items()), _bomb("t.npy", 2)])
    with pytest.raises(InputError, match="limit"):
        ta.load(p)
    with pytest.raises(InputError, match="limit"):
        ta.load(p, max_bytes=2**20)


def test_a_member_whose_header_lies_is_refused(tmp_path: Path) -> None:
    """An .npy header that claims 10¹⁰ items over 80 bytes: refused, nothing allocated."""
    a = _header(10**10) + bytes(80)
    p = tmp_path / "run.npz"
    _zip(p, [_deflated(k, v) for k, v in {**_meta(), "t.npy": a}.items()])
    with pytest.raises(InputError) as e:
        ta.load(p)
    assert e.value.field == "path"


@pytest.mark.parametrize(
    ("entry", "text", "why"),
    [
        ("__counters__", "[" * 100_000, "nested"),
        ("__counters__", '{"a": ' * 50 + "1" + "}" * 50, "nested"),
        ("__events__", "[" * 100_000 + "]" * 100_000, "nested"),
        ("__events__", "[[1e400, \"master\", \"resume\"]]", "tick"),
        ("__events__", "[[-1, \"master\", \"resume\"]]", "tick"),
        ("__events__", "[[21, \"master\", \"resume\"]]", "tick"),
        ("__events__", "[[true, \"master\", \"resume\"]]", "tick"),
        ("__events__", "[[1, 2, 3]]", "text"),
        ("__events__", "[[1, \"master\"]]", "event"),
        ("__events__", "[1]", "event"),
        ("__counters__", '{"ticks": "many"}', "number"),
        ("__counters__", '{"ticks": [1]}', "number"),
        ("__counters__", '{"ticks": true}', "number"),
        ("__counters__", '{"ticks": ' + "9" * 30 + "}", "range"),
        ("__counters__", '{"ticks": ' + "9" * 5000 + "}", "JSON"),
        ("__fault__", "[\"x\"]", "fault"),
    ],
)
def test_bad_json_entries_are_input_errors(
    tmp_path: Path, entry: str, text: str, why: str
) -> None:
    p = tmp_path / "run.npz"
    members = {**_meta(**{entry: text}), "t.npy": _npy(np.arange(20) * 1e-3)}
    _zip(p, [_deflated(k, v) for k, v in members.items()])
    with pytest.raises(InputError) as e:
        ta.load(p)
    assert e.value.field == "path"
    assert why in str(e.value)


def test_an_object_array_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "run.npz"
    obj = io.BytesIO()
    np.save(obj, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    _zip(p, [_deflated(k, v) for k, v in {**_meta(), "t.npy": obj.getvalue()}.items()])
    with pytest.raises(InputError, match="object"):
        ta.load(p)


def test_an_array_longer_than_its_scenario_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "run.npz"
    members = {**_meta(), "t.npy": _npy(np.zeros(SHORT.n_ticks + 2000))}
    _zip(p, [_deflated(k, v) for k, v in members.items()])
    with pytest.raises(InputError, match="can hold"):
        ta.load(p)
    run = ta.Run(SHORT, {"t": np.zeros(SHORT.n_ticks + 1)})
    with pytest.raises(InputError) as e:
        run.save(tmp_path / "long.npz")
    assert e.value.field == "t"
    late = ta.Run(SHORT, {"t": np.zeros(SHORT.n_ticks)}, events=[(10**6, "master", "resume")])
    with pytest.raises(InputError) as e:
        late.save(tmp_path / "late.npz")
    assert e.value.field == "events"


def test_a_saved_run_still_loads_bit_for_bit(tmp_path: Path) -> None:
    run = ta.Teleop(scenarios.paper_tuned(2).replace(duration=0.5)).run()
    back = ta.load(run.save(tmp_path / "run.npz"))
    assert back.names == run.names and back.scenario == run.scenario
    for k in run.names:
        assert back[k].tobytes() == run[k].tobytes(), k
        assert back[k].flags.writeable
    assert back.counters == run.counters and back.events == run.events
