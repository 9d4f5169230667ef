"""Fuzzing of every public entry point with arbitrary values.

What may come out of any call: a valid result, or a :class:`teleop_asp.TeleopError`
(``ConfigError``, ``InputError``, ``NumericalError``). Never a Rust panic
(``pyo3_runtime.PanicException``, a ``BaseException``), never an abort of the process,
never a bare ``TypeError``, ``ValueError``, ``OverflowError``, ``KeyError``,
``AttributeError``...: an argument of the wrong Python type (a list, an array of shape
``(1,)``, ``None``, a bool, a str where a number is declared) is an ``InputError`` naming
it, a setting of the wrong type a ``ConfigError`` naming it.

Returned torques, estimates and packets hold no NaN; the run-log columns that carry NaN
as "not defined" (:data:`teleop_asp.metrics.NAN_BY_DESIGN`, and for the comparison
controllers :data:`teleop_asp.metrics.A1_ONLY`) may.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import math
import os
import struct
import subprocess
import sys
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Sequence
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, reject, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import teleop_asp as ta
from teleop_asp import _core, metrics
from teleop_asp._stats import t_cdf, t_ppf
from teleop_asp.cli import main
from teleop_asp.errors import TeleopError
from teleop_asp.experiment import seed_range
from teleop_asp.run import ARRAYS as RUN_ARRAYS
from teleop_asp.scenario import SEED_MAX, Scenario

# Each test keeps to a few dozen examples: the whole file runs in well under a minute.
FAST = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
FEW = settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --- the harness ------------------------------------------------------------------------


class Refused:
    """The TeleopError a call raised."""

    def __init__(self, exc: BaseException) -> None:
        self.exc = exc


def call(f: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``f(*args, **kwargs)``, or :class:`Refused` for a TeleopError.

    Parameters
    ----------
    f : callable
    *args, **kwargs
        Its arguments.

    Returns
    -------
    object
        The result, or a :class:`Refused`.

    Raises
    ------
    AssertionError
        For any other exception, a Rust panic and a bare TypeError included.
    """
    try:
        return f(*args, **kwargs)
    except TeleopError as exc:
        assert str(exc), "a TeleopError says why"
        return Refused(exc)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # PanicException derives from BaseException
        kind = f"{type(exc).__module__}.{type(exc).__name__}"
        raise AssertionError(f"{kind} escaped (not a TeleopError): {exc}") from exc


def refused(x: Any) -> bool:
    return isinstance(x, Refused)


def no_nan(what: str, *xs: Any) -> None:
    for x in xs:
        a = np.asarray(x, dtype=np.float64)
        assert not np.any(np.isnan(a)), f"NaN in {what}: {x!r}"


def packet_values(p: Any) -> list[float]:
    """Every number a packet carries."""
    vals = [float(p.seq), p.sent, p.q, p.qd, *p.aux]
    for name in ("t_e", "torque", "impulse", "echo_sent", "echo_q"):
        v = getattr(p, name, None)
        if v is not None:
            vals.append(v)
    return vals


# --- strategies -------------------------------------------------------------------------

EDGES = [0.0, -0.0, 1.0, -1.0, 1e-320, 5e-324, 1e-300, 1e300, 1e308, -1e308, math.inf,
         -math.inf, math.nan, 0.5, 2.0, 1e-3]  # fmt: skip
floats = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(EDGES)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
ints = st.integers(-(2**70), 2**70) | st.sampled_from(
    [0, 1, -1, 3, 2**32, 2**63, 2**64, 10**400, -(10**400)]
)
arrays: st.SearchStrategy[Any] = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.float32, np.int64, np.int8, np.bool_, np.uint64]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=7),
    elements=None,
)
str_arrays = hnp.arrays(dtype=np.dtype("U3"), shape=st.integers(0, 7))
wild = st.one_of(
    floats,
    ints,
    st.none(),
    st.booleans(),
    st.text(max_size=6),
    st.lists(floats, max_size=8),
    st.lists(st.lists(floats, max_size=8), max_size=6),
    st.lists(st.text(max_size=2), max_size=3),
    st.dictionaries(st.text(max_size=4), floats, max_size=3),
    arrays,
    str_arrays,
    st.builds(np.float64, finite),
    st.just(np.array(1.0)),
)

def _get(root: Any, path: str) -> Any:
    for p in path.split("."):
        root = getattr(root, p)
    return root


# Every part (Device, Intent, Operator, Wall, Delay, Loss, Channel, Gains, Smc, Observer,
# DelayObserverCfg, Vim, CdobCfg, RbfnnCfg, WaveCfg, WaveObserverCfg, TdpaCfg, Safety) by
# where it sits in a Scenario, with its class: the type of the default held there.
PART_PATHS = (
    "master_device", "slave_device", "operator.intent", "operator", "wall", "forward.delay",
    "feedback.loss", "forward", "gains", "smc", "ieaob_s", "ieaob_v", "delay_observer", "vim",
    "a2", "a3", "wave", "wave.observer", "tdpa", "safety",
)  # fmt: skip
PARTS: list[tuple[type, str]] = [(type(_get(Scenario(), p)), p) for p in PART_PATHS]
SCENARIO_FIELDS = [f.name for f in dataclasses.fields(Scenario)]


def _all_paths(cls: type, at: str = "") -> list[str]:
    out = []
    for f in dataclasses.fields(cls):
        path = f"{at}.{f.name}" if at else f.name
        tp = type(getattr(cls(), f.name))
        if dataclasses.is_dataclass(tp):
            out.extend(_all_paths(tp, path))
        else:
            out.append(path)
    return out


SETTING_PATHS = _all_paths(Scenario)
SHORT = Scenario(duration=0.02)


def _dict_set(d: dict[str, Any], path: str, value: Any) -> None:
    parts = path.split(".")
    for p in parts[:-1]:
        d = d[p]
    d[parts[-1]] = value


def _check_scenario(s: Scenario) -> None:
    """A valid scenario: plain builtins in its dict, an exact TOML round trip."""
    d = s.to_dict()
    assert isinstance(d, dict)
    # compared as dicts: a part given as an instance keeps what it holds (an array, say)
    assert Scenario.from_toml(s.to_toml()).to_dict() == d
    assert Scenario.from_dict(d).to_dict() == d


# --- Scenario and its parts -------------------------------------------------------------


@FAST
@given(part=st.sampled_from(PARTS), data=st.data())
def test_parts_with_arbitrary_field_values(part: tuple[type, str], data: st.DataObject) -> None:
    """Any value in any field of any part: refused with a ConfigError, or a valid scenario.

    Parameters
    ----------
    part : (type, str)
        The part class and its place in the scenario.
    data : hypothesis data
    """
    cls, at = part
    names = [f.name for f in dataclasses.fields(cls)]
    changes = data.draw(st.dictionaries(st.sampled_from(names), wild, min_size=1, max_size=3))
    obj = call(cls, **changes)  # a dataclass: no checks at construction
    assert not refused(obj)
    # through replace (an instance, and a dict of its fields) ...
    for value in (obj, changes):
        s = call(SHORT.replace, **{at: value})
        if refused(s):
            assert isinstance(s.exc, ta.ConfigError)
            assert s.exc.field, "a ConfigError names the field"
        else:
            _check_scenario(s)
    # ... and set directly, then validated
    s = Scenario(duration=0.02)
    parent, _, name = at.rpartition(".")
    setattr(_get(s, parent) if parent else s, name, obj)
    r = call(s.validate)
    if not refused(r):
        assert isinstance(call(s.to_dict), dict)


@FAST
@given(changes=st.dictionaries(st.sampled_from(SCENARIO_FIELDS), wild, min_size=1, max_size=3))
def test_scenario_with_arbitrary_top_level_values(changes: dict[str, Any]) -> None:
    """``Scenario(**fields)`` then ``validate``, ``to_dict``, ``to_toml``, ``Teleop``."""
    s = call(Scenario, **changes)
    assert not refused(s)
    for method in (s.validate, s.to_dict, s.to_toml, lambda: ta.Teleop(s)):
        r = call(method)
        assert not refused(r) or isinstance(r.exc, ta.ConfigError)


@FAST
@given(duration=floats, dt=floats)
def test_duration_and_dt(duration: float, dt: float) -> None:
    """Every pair of floats: ``duration / dt`` may overflow, and must still be refused."""
    s = call(Scenario(duration=duration, dt=dt).validate)
    assert not refused(s) or isinstance(s.exc, ta.ConfigError)


@FAST
@given(
    key=st.one_of(
        st.sampled_from(SETTING_PATHS),
        st.sampled_from(SETTING_PATHS).map(lambda k: k + "[0]"),
        st.tuples(st.sampled_from(SETTING_PATHS), st.integers(0, 2**70)).map(
            lambda t: f"{t[0]}[{t[1]}]"
        ),
        st.sampled_from([*SCENARIO_FIELDS, *SETTING_PATHS]).map(lambda k: k + ".x"),
        st.text(max_size=12),
        st.lists(st.sampled_from(["wall", "k_e", "a3", "centres[0]", "[1]", "", ".", "q[5]"]),
                 min_size=1, max_size=4).map(".".join),
    ),
    value=wild | st.builds(iter, st.lists(floats, max_size=2)),
)
def test_replace_with_arbitrary_keys(key: str, value: Any) -> None:
    """``Scenario.replace(**{key: value})``: any key, any value (even an iterator)."""
    s = call(SHORT.replace, **{key: value})
    if refused(s):
        assert isinstance(s.exc, ta.ConfigError)
    else:
        _check_scenario(s)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


toml_values = st.recursive(
    st.booleans() | st.integers(-(2**64), 2**64) | floats | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=7),
    max_leaves=12,
)


@FAST
@given(text=st.text(max_size=200))
def test_from_toml_with_arbitrary_text(text: str) -> None:
    """Any text: a ConfigError or a valid scenario."""
    s = call(Scenario.from_toml, text)
    if refused(s):
        assert isinstance(s.exc, ta.ConfigError)


@FAST
@given(
    settings_=st.lists(st.tuples(st.sampled_from(SETTING_PATHS), toml_values), max_size=4),
    extra=st.sampled_from(["", "[unknown]\nx = 1\n", "duration = 0.02\n", "[[wall]]\n",
                           "wall = 3\n", "seed = 1979-05-27\n", "x0 = {a = 1}\n"]),
)
def test_from_toml_with_arbitrary_values(settings_: list[tuple[str, Any]], extra: str) -> None:
    """Known keys of every table with arbitrary TOML values (and some broken tables)."""
    tables: dict[str, list[str]] = {}
    for path, v in settings_:
        table, _, key = path.rpartition(".")
        tables.setdefault(table, []).append(f"{key} = {_toml_value(v)}")
    lines = [extra, *tables.pop("", [])]
    for table, rows in tables.items():
        lines.append(f"[{table}]")
        lines.extend(rows)
    s = call(Scenario.from_toml, "\n".join(lines))
    if refused(s):
        assert isinstance(s.exc, ta.ConfigError)
    else:
        _check_scenario(s)


def test_ints_of_over_4300_digits() -> None:
    """``str()`` refuses such ints: the error messages must not need it."""
    huge = 10**5000
    for r in (
        call(SHORT.replace, **{"wall.k_e": huge}),
        call(SHORT.replace, seed=huge),
        call(Scenario.from_toml, "duration = 1" + "0" * 5000),
    ):
        assert refused(r) and isinstance(r.exc, ta.ConfigError)
    run = ta.Teleop(SHORT).run()
    r = call(run.metrics, pe_window=huge)
    assert refused(r) and isinstance(r.exc, ta.InputError)


@FEW
@given(arg=wild.filter(lambda v: not isinstance(v, str)))
def test_from_toml_with_wrong_argument_types(arg: Any) -> None:
    """Not text at all: a ConfigError."""
    r = call(Scenario.from_toml, arg)
    assert isinstance(r, Refused) and isinstance(r.exc, ta.ConfigError)


@FEW
@given(data=st.binary(max_size=200))
def test_scenario_load_of_garbage_files(data: bytes) -> None:
    """``Scenario.load`` of arbitrary bytes (not UTF-8, say): a ConfigError."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "s.toml"
        p.write_bytes(data)
        s = call(Scenario.load, p)
        assert not refused(s) or isinstance(s.exc, ta.ConfigError)


@FEW
@given(d=st.dictionaries(st.sampled_from([*SCENARIO_FIELDS, "x", "lambda"]), wild, max_size=3))
def test_from_dict_with_arbitrary_values(d: dict[str, Any]) -> None:
    """``Scenario.from_dict`` of a mapping of anything."""
    s = call(Scenario.from_dict, d)
    assert not refused(s) or isinstance(s.exc, ta.ConfigError)


# --- runs of fuzzed-but-valid scenarios -------------------------------------------------

VALID_CHANGES: dict[str, st.SearchStrategy[Any]] = {
    "controller": st.sampled_from(["a1", "direct", "a2", "a3", "wave", "tdpa"]),
    "duration": st.floats(0.02, 0.2),
    "seed": st.integers(0, 2**63 - 1),
    "wall.k_e": st.floats(0.0, 1e4) | st.just(1e300),
    "wall.b_e": st.floats(0.0, 10.0),
    "wall.position": st.floats(-1.0, 1.0),
    "operator.k_h": st.floats(0.0, 100.0),
    "operator.intent.kind": st.sampled_from(["waypoints", "sine"]),
    "operator.intent.amplitude": st.floats(-10.0, 10.0),
    "master_device.m": st.floats(1e-5, 10.0),
    "slave_device.torque_limit": st.floats(1e-6, 1e3) | st.just(math.inf),
    "slave_device.noise_sigma": st.floats(0.0, 1.0),
    "slave_device.q0": st.floats(-1.0, 1.0),  # beyond: test_slave_far_beyond_the_wall
    "master_device.qd0": st.floats(-20.0, 20.0),
    "safety.q_limit": st.floats(0.05, 3.0),
    "safety.damping": st.floats(0.0, 1.0),
    "gains.k_p": st.floats(0.0, 1e3),
    "gains.k_v": st.floats(0.0, 1e3),
    "smc.k_s": st.floats(0.0, 100.0),
    "smc.phi": st.floats(0.0, 1.0),
    "forward.delay.kind": st.sampled_from(["uniform", "constant"]),
    "forward.delay.value": st.floats(0.0, 0.3),
    "feedback.loss.kind": st.sampled_from(["none", "bernoulli"]),
    "feedback.loss.p": st.floats(0.0, 1.0),
    "forward.duplicate": st.floats(0.0, 1.0),
    "ieaob_s.r": st.floats(1e-12, 1.0),
    "ieaob_m.x0": st.lists(st.floats(-1e3, 1e3), min_size=6, max_size=6),
    "delay_observer.order": st.integers(1, 10),
    "vim.forgetting": st.floats(0.5, 1.0),
    "a3.gamma": st.floats(0.0, 1e3),
    "wave.b": st.floats(1e-6, 1e3),
    "tdpa.drift_gain": st.floats(0.0, 1e3),
}


def _valid(changes: dict[str, Any]) -> Scenario:
    if "ieaob_m.x0" in changes:
        changes["ieaob_m.x0"][2] = abs(changes["ieaob_m.x0"][2]) + 1e-5
    if "delay_observer.order" in changes:
        n = changes["delay_observer.order"] + 1
        changes["delay_observer.q"] = [1e-10] * n
        changes["delay_observer.p0"] = [1e-2] * n
    s = call(SHORT.replace, **changes)
    if refused(s):
        reject()
    assert isinstance(s, Scenario)
    return s


valid_scenarios = st.dictionaries(
    st.sampled_from(sorted(VALID_CHANGES)), st.none(), max_size=8
).flatmap(lambda ks: st.fixed_dictionaries({k: VALID_CHANGES[k] for k in ks})).map(_valid)


# Columns whose documentation says where they hold NaN.
# (safe_s is "coded as safe_m", whose text says NaN for a controller without a watchdog.)
DOCUMENTED_NAN = frozenset(n for n, doc in RUN_ARRAYS.items() if "NaN" in doc) | {"safe_s"}


def _check_run(run: ta.Run) -> None:
    """No NaN but where the log documents one, or after a fault."""
    s = run.scenario
    assert len(run) == s.n_ticks
    may_be_nan = metrics.NAN_BY_DESIGN
    if s.controller not in metrics.A1_CONTROLLERS:
        may_be_nan = may_be_nan | metrics.A1_ONLY
    end = len(run)
    if run.fault is not None:
        assert isinstance(run.fault, str) and run.fault
        end = int(run.counters.get("fault_tick", 0))
    for name in run.names:
        # the documented columns only: a new one's NaN policy is not known here
        if name in RUN_ARRAYS and name not in may_be_nan | DOCUMENTED_NAN:
            no_nan(f"run.{name} (controller {s.controller})", run[name][:end])


@FAST
@given(s=valid_scenarios)
def test_teleop_run_of_fuzzed_valid_scenarios(s: Scenario) -> None:
    """A short run of a valid scenario: a Run (maybe with a fault), its metrics."""
    run = call(ta.Teleop(s).run)
    if refused(run):  # the core may refuse what Python let through, with a TeleopError
        return
    _check_run(run)
    m = call(run.metrics)
    assert not refused(m)
    assert isinstance(m["stable"], bool)


# --- the core's simulate with dicts -----------------------------------------------------

# The sizes of a run are fuzzed only within what runs quickly: a valid long run takes its
# time and its memory (test_a_run_too_long_for_memory_is_refused_not_an_abort, below).
SIZE_PATHS = {"delay_observer.bank_size", "duration", "dt"}


@FAST
@given(
    changes=st.lists(
        st.tuples(st.sampled_from([p for p in SETTING_PATHS if p not in SIZE_PATHS]), wild),
        max_size=3,
    ),
    drop=st.lists(st.sampled_from(SETTING_PATHS + SCENARIO_FIELDS), max_size=2),
    extra=st.dictionaries(st.text(max_size=3), wild, max_size=2),
    bank=st.sampled_from([None, -1, 0, 2, 3, 10_000, 2**64, 2**70, "50", 50.0]),
    dt=st.sampled_from([None, 0.0, -1e-3, math.nan, math.inf, "x", 1e-2]),
)
def test_simulate_with_dicts(
    changes: list[tuple[str, Any]],
    drop: list[str],
    extra: dict[str, Any],
    bank: Any,
    dt: Any,
) -> None:
    """``_core.simulate`` of a dict with arbitrary values, missing and unknown keys."""
    d = SHORT.to_dict()
    for path, v in changes:
        _dict_set(d, path, v)
    for path in drop:
        parent, _, name = path.rpartition(".")
        holder: Any = d
        for p in parent.split(".") if parent else []:
            holder = holder.get(p, {}) if isinstance(holder, dict) else {}
        if isinstance(holder, dict):
            holder.pop(name, None)
    d.update({k: v for k, v in extra.items() if k not in SCENARIO_FIELDS})
    if bank is not None and isinstance(d.get("delay_observer"), dict):
        d["delay_observer"]["bank_size"] = bank
    if dt is not None:
        d["dt"] = dt
    out = call(_core.simulate, d)
    if refused(out):
        return
    arrays, counters, fault = out[:3]
    assert isinstance(counters, dict) and (fault is None or isinstance(fault, str))
    end = int(counters.get("fault_tick", len(arrays["t"]))) if fault else len(arrays["t"])
    for name in ("t_m", "t_s"):
        no_nan(name, arrays[name][:end])


@FEW
@given(configs=st.lists(st.sampled_from([SHORT, SHORT.replace(controller="wave"), None,
                                         "x", 3, {}]), max_size=3),
       threads=st.sampled_from([None, 1, 2, 0, 10**6, 1.5, "2"]),
       columns=st.sampled_from([None, ["t", "t_m"], ["zz"], [], "t", [3]]))
def test_simulate_many(configs: list[Any], threads: Any, columns: Any) -> None:
    """``_core.simulate_many`` of anything: a wrong type of any argument is an InputError
    (a scenario that is not one, a ConfigError)."""
    out = call(_core.simulate_many, configs, threads, columns)
    if not refused(out):
        assert len(out) == len(configs)


@FEW
@given(threads=st.integers(-(2**70), -1) | st.integers(2**64, 2**70))
def test_simulate_many_refuses_out_of_range_threads(threads: int) -> None:
    """``_core.simulate_many([], threads)`` with a negative or huge count: an InputError."""
    out = call(_core.simulate_many, [SHORT], threads)
    assert refused(out) and isinstance(out.exc, ta.InputError) and out.exc.field == "threads"


# --- Master and Slave -------------------------------------------------------------------

seqs = st.integers(0, 2**64 - 1)

def _numbers(big: float) -> st.SearchStrategy[float]:
    """Finite floats of magnitude up to ``big``, and the edges within it."""
    edges = [e for e in EDGES if abs(e) <= big]  # finite ones only: NaN fails the test
    return st.floats(-big, big, allow_nan=False, allow_infinity=False) | st.sampled_from(edges)


def _ys(big: float) -> st.SearchStrategy[Any]:
    """Encoder readings: any float (NaN and inf are skipped) up to ``big`` in magnitude."""
    return _numbers(big) | st.sampled_from([math.nan, math.inf, -math.inf, np.float32(1.0)])


def forward_packets(big: float) -> st.SearchStrategy[Any]:
    x = _numbers(big)
    return st.builds(
        _core.ForwardPacket, seqs, x, x, x, st.none() | st.lists(x, min_size=4, max_size=4)
    )


def feedback_packets(big: float) -> st.SearchStrategy[Any]:
    x = _numbers(big)
    echo = st.none() | st.tuples(seqs, x, x)
    return st.builds(
        lambda seq, sent, q, qd, t_e, tq, imp, e, aux: _core.FeedbackPacket(
            seq, sent, q, qd, t_e, tq, imp, e[0] if e else None, e[1] if e else None,
            e[2] if e else None, aux,
        ),
        seqs, x, x, x, x, x, x, echo, st.none() | st.lists(x, min_size=4, max_size=4),
    )  # fmt: skip


CONTROLLERS = ["a1", "direct", "a2", "a3", "wave", "tdpa"]
# Every controller is fuzzed over the whole range of the doubles (the wave and TDPA
# masters once put out inf/NaN for readings beyond PACKET_MAX: the tests below).
BIG = dict.fromkeys(CONTROLLERS, 1e308)


def _check_step(who: str, out: Any, packet_type: type, limit: float = math.inf) -> None:
    """A finite torque within ``limit`` and a packet of finite numbers, or a TeleopError."""
    if refused(out):
        assert isinstance(out.exc, TeleopError)
        return
    torque, packet = out
    assert isinstance(packet, packet_type)
    no_nan(f"{who} torque", torque)
    no_nan(f"{who} packet", packet_values(packet))
    assert math.isfinite(torque), f"{who} torque {torque!r}"
    assert abs(torque) <= limit, f"{who} torque {torque!r} beyond the limit {limit}"
    assert all(math.isfinite(v) for v in packet_values(packet)), f"{who} packet {packet!r}"


@pytest.mark.parametrize("side", ["master", "slave"])
@FAST
@given(controller=st.sampled_from(CONTROLLERS), data=st.data())
def test_a_side_steps_with_arbitrary_inputs(
    side: str, controller: str, data: st.DataObject
) -> None:
    """``Master.step(y, packet)``, ``Slave.step(y, packet)``: a finite torque and a finite
    packet, or a TeleopError."""
    big = BIG[controller]
    master = side == "master"
    packets = feedback_packets(big) if master else forward_packets(big)
    steps = data.draw(st.lists(st.tuples(_ys(big), st.none() | packets), min_size=1, max_size=30))
    d = SHORT.replace(controller=controller).to_dict()
    obj = _core.Master(d) if master else _core.Slave(d)
    limit = (SHORT.master_device if master else SHORT.slave_device).torque_limit
    sent = _core.ForwardPacket if master else _core.FeedbackPacket
    for y, packet in steps:
        _check_step(f"{side} ({controller})", call(obj.step, y, packet), sent, limit)
    assert isinstance(call(obj.outputs), dict)
    assert isinstance(obj.tick, int)
    _check_hold(obj, [y for y, _ in steps], limit)


def _check_hold(side: Any, ys: list[Any], limit: float) -> None:
    """``hold(y)`` after whatever ``step`` did: a finite torque within the limit for every
    number, the side stopped for good (a reason, and every later ``step`` refused)."""
    for y in ys:
        t = call(side.hold, y)
        if refused(t):  # a y of the wrong type
            assert isinstance(t.exc, ta.InputError)
            continue
        assert isinstance(t, float) and math.isfinite(t) and abs(t) <= limit, t
    assert side.stopped in ("soft_limit", "out_of_range", "controller")
    r = call(side.step, 0.0)
    assert refused(r) and isinstance(r.exc, ta.SafetyError)


def test_wave_master_packet_stays_finite_after_a_huge_reading() -> None:
    """``Master(wave).step(0.0); .step(1e200)``: a finite packet or a NumericalError."""
    m = _core.Master(SHORT.replace(controller="wave").to_dict())
    m.step(0.0)
    _check_step("master (wave)", call(m.step, 1e200), _core.ForwardPacket)


@pytest.mark.parametrize(
    "steps",
    [
        # both found on an earlier build, fixed since: kept as regression tests (a reading
        # beyond PACKET_MAX is now missing, as a NaN one)
        pytest.param([(0.0, None), (1.0542672475490862e307, None)], id="huge_reading"),
        pytest.param(
            [(0.0, _core.FeedbackPacket(0, 0.0, 0.0, 0.0, -1.0604331959964313e307, 0.0, 0.0)),
             (-1.0, None)], id="huge_t_e"),
    ],
)  # fmt: skip
def test_tdpa_master_packet_stays_finite(steps: list[tuple[float, Any]]) -> None:
    """The TDPA master on huge inputs: a finite torque and packet, or a NumericalError."""
    m = _core.Master(SHORT.replace(controller="tdpa").to_dict())
    for y, packet in steps:
        _check_step("master (tdpa)", call(m.step, y, packet), _core.ForwardPacket)


@FEW
@given(y=wild, packet=wild)
def test_step_with_wrong_argument_types(y: Any, packet: Any) -> None:
    """Wrong Python types of ``y`` or ``packet``: an InputError naming it."""
    for ctl in (_core.Master(SHORT), _core.Slave(SHORT)):
        r = call(ctl.step, y, packet)
        if refused(r):
            assert isinstance(r.exc, ta.InputError) and r.exc.field in ("y", "packet"), r.exc


@FEW
@given(scenario=wild | st.builds(lambda s: s.to_dict(), valid_scenarios))
def test_master_and_slave_construction(scenario: Any) -> None:
    """``Master(x)``, ``Slave(x)`` of anything (and of valid dicts)."""
    for cls in (_core.Master, _core.Slave, ta.Master, ta.Slave):
        r = call(cls, scenario)
        assert not refused(r) or isinstance(r.exc, ta.ConfigError)


# --- packets ----------------------------------------------------------------------------

bad_seqs = st.integers(-(2**70), -1) | st.integers(2**64, 2**70)


@FAST
@given(seq=seqs, sent=floats, q=floats, qd=floats,
       aux=st.none() | st.lists(floats, max_size=6))  # fmt: skip
def test_forward_packet(seq: int, sent: float, q: float, qd: float, aux: Any) -> None:
    """Any numbers: a packet that holds them exactly (all finite), or an InputError."""
    p = call(_core.ForwardPacket, seq, sent, q, qd, aux)
    if refused(p):
        assert isinstance(p.exc, ta.InputError)
        return
    assert (p.seq, p.sent, p.q, p.qd) == (seq, sent, q, qd)
    assert all(math.isfinite(v) for v in packet_values(p))
    assert p == _core.ForwardPacket(seq, sent, q, qd, aux)


@FAST
@given(
    nums=st.lists(floats, min_size=6, max_size=6),
    seq=seqs,
    echo=st.none() | st.tuples(seqs | st.none(), floats | st.none(), floats | st.none()),
    aux=st.none() | st.lists(floats, max_size=6),
)
def test_feedback_packet(nums: list[float], seq: int, echo: Any, aux: Any) -> None:
    """Any numbers and any partial echo: a packet (all finite), or an InputError."""
    e = echo or (None, None, None)
    p = call(_core.FeedbackPacket, seq, *nums, *e, aux)
    if refused(p):
        assert isinstance(p.exc, ta.InputError)
        return
    assert all(math.isfinite(v) for v in packet_values(p))


@FEW
@given(
    args=st.lists(
        wild,
        min_size=7,  # FeedbackPacket's required arguments: a missing one is Python's TypeError
        max_size=11,
    )
)
def test_packets_with_wrong_argument_types(args: list[Any]) -> None:
    """Anything as the arguments: an InputError naming the first one refused."""
    for r in (call(_core.ForwardPacket, *args[:5]), call(_core.FeedbackPacket, *args)):
        if refused(r):
            assert isinstance(r.exc, ta.InputError) and r.exc.field, r.exc


@FEW
@given(seq=bad_seqs)
def test_packets_refuse_out_of_range_seq(seq: int) -> None:
    """A negative or too-large ``seq``/``echo_seq``: an InputError naming it."""
    for field, make in (
        ("seq", lambda: _core.ForwardPacket(seq, 0.0, 0.0, 0.0)),
        ("seq", lambda: _core.FeedbackPacket(seq, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        ("echo_seq", lambda: _core.FeedbackPacket(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, seq, 0.0, 0.0)),
    ):
        p = call(make)
        assert refused(p) and isinstance(p.exc, ta.InputError)
        assert p.exc.field == field


# --- types at the per-tick API ----------------------------------------------------------

# Not a number here: a float's wrong types, and an integer's (a float is not one either).
NOT_REAL = [[0.1], np.array([0.1]), None, True, np.bool_(True), np.array(True), "0.1",
            1 + 2j, {"x": 1.0}, np.array(["a"])]  # fmt: skip
NOT_INTEGER = [*NOT_REAL, 2.0, np.float64(2.0), np.array(2.0)]
REAL = [np.float64(0.1), np.float32(0.1), np.array(0.1), np.int64(0), 0, np.uint8(1)]
INTEGER = [np.int64(2), np.array(2), np.uint8(2), 2]


def _master_step(x: Any) -> Any:
    return _core.Master(SHORT).step(x)


# (what, a call with the value x in one argument, the argument, the error, integer?)
ARGUMENTS: list[tuple[str, Callable[[Any], Any], str, type[TeleopError], bool]] = [
    ("Master.step", _master_step, "y", ta.InputError, False),
    ("Slave.step", lambda x: _core.Slave(SHORT).step(x), "y", ta.InputError, False),
    ("ForwardPacket", lambda x: _core.ForwardPacket(0, 0.0, x, 0.0), "q", ta.InputError, False),
    ("ForwardPacket", lambda x: _core.ForwardPacket(x, 0.0, 0.0, 0.0), "seq", ta.InputError,
     True),
    ("FeedbackPacket", lambda x: _core.FeedbackPacket(0, 0.0, 0.0, 0.0, x, 0.0, 0.0), "t_e",
     ta.InputError, False),
    ("FeedbackPacket", lambda x: _core.FeedbackPacket(0, 0.0, 0.0, 0.0, 0.0, 0.0, x),
     "impulse", ta.InputError, False),
    ("FeedbackPacket", lambda x: _core.FeedbackPacket(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1, 0.0,
                                                      x), "echo_q", ta.InputError, False),
    ("DelayObserver.step", lambda x: ta.DelayObserver().step(x, 0.0), "u", ta.InputError,
     False),
    ("DelayObserver.step", lambda x: ta.DelayObserver().step(0.0, x), "y", ta.InputError,
     False),
    ("DelayObserver", lambda x: ta.DelayObserver(order=x), "order", ta.ConfigError, True),
    ("DelayObserver", lambda x: ta.DelayObserver(tau_max=x), "tau_max", ta.ConfigError, False),
    ("DelayObserver", lambda x: ta.DelayObserver(bank_size=x), "bank_size", ta.ConfigError,
     True),
    ("DelayObserver.paper", lambda x: ta.DelayObserver.paper(x), "dt", ta.ConfigError, False),
    ("Ieaob", lambda x: ta.Ieaob("slave", eps=x), "eps", ta.ConfigError, False),
    ("Ieaob", lambda x: ta.Ieaob("slave", refractory=x), "refractory", ta.ConfigError, True),
    ("pade_ss", lambda x: ta.pade_ss(x, 2), "tau", ta.ConfigError, False),
    ("pade_ss", lambda x: ta.pade_ss(0.1, x), "order", ta.ConfigError, True),
    ("pade_ss_dtau", lambda x: ta.pade_ss_dtau(0.1, x), "order", ta.ConfigError, True),
    ("pade_ss", lambda x: ta.pade_ss(0.1, 2, x), "dt", ta.ConfigError, False),
]  # fmt: skip
# Where None is a value (the default): no echo, continuous time.
OPTIONAL = {"echo_q", "dt"}


@pytest.mark.parametrize(
    ("what", "make", "field", "error", "integer"),
    ARGUMENTS,
    ids=[f"{a[0]}.{a[2]}" for a in ARGUMENTS],
)
def test_a_value_of_the_wrong_type_is_refused_naming_the_argument(
    what: str, make: Callable[[Any], Any], field: str, error: type[TeleopError], integer: bool
) -> None:
    """A list, an array of shape (1,), None, a bool, a str where a number is required (and
    a float where an integer is): the argument's InputError, or the setting's ConfigError,
    saying what was expected; NumPy numbers are numbers."""
    for bad in NOT_INTEGER if integer else NOT_REAL:
        if bad is None and field in OPTIONAL:
            continue
        r = call(make, bad)
        assert refused(r), f"{what}({bad!r}) accepted"
        assert isinstance(r.exc, error) and r.exc.field == field, (bad, r.exc)
        assert "expected" in str(r.exc), str(r.exc)
    for good in INTEGER if integer else REAL:
        r = call(make, good)
        # accepted, or refused for its value (a dt of 0, say), never for its type
        assert not refused(r) or "expected" not in str(r.exc), (good, r.exc)


@pytest.mark.parametrize("bad", [0.1, "p", {"seq": 1}, _core.ForwardPacket(0, 0.0, 0.0, 0.0)])
def test_a_packet_of_the_wrong_type_is_an_input_error(bad: Any) -> None:
    """``Master.step(y, packet)`` with a packet that is not a FeedbackPacket (nor None)."""
    r = call(_core.Master(SHORT).step, 0.0, bad)
    assert refused(r) and isinstance(r.exc, ta.InputError) and r.exc.field == "packet"
    r = call(_core.Slave(SHORT).step, 0.0, _core.FeedbackPacket(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert refused(r) and isinstance(r.exc, ta.InputError) and r.exc.field == "packet"


@pytest.mark.parametrize(
    "bad", [None, True, "0.1", np.array([True]), [None], ["a"], [[0.1, 0.2]], np.zeros((2,))]
)
def test_ieaob_step_refuses_what_is_not_one_number(bad: Any) -> None:
    """``Ieaob.step(None, 0.0)`` was read as NaN: y and u are numbers or shape (1,)."""
    obs = ta.Ieaob("slave")
    for args, field in (((bad, 0.0), "y"), ((0.0, bad), "u")):
        r = call(obs.step, *args)
        assert refused(r) and isinstance(r.exc, ta.InputError) and r.exc.field == field
    assert obs.skipped == 0
    for ok in (0.1, [0.1], np.array([0.1]), np.array(0.1), np.float32(0.1)):
        assert np.all(np.isfinite(obs.step(ok, ok)))


@pytest.mark.parametrize(
    ("kw", "field"),
    [({"side": 3}, "side"), ({"detect": 1}, "detect"), ({"detect": None}, "detect"),
     ({"r": None}, None), ({"r": True}, "r"), ({"x0": [True] * 6}, "x0"),
     ({"q": ["1"] * 6}, "q"), ({"p0": [None] * 6}, "p0")],
)  # fmt: skip
def test_observer_settings_of_the_wrong_type(kw: dict[str, Any], field: str | None) -> None:
    """Settings of the wrong type: refused naming the setting (``r=None`` is the default)."""
    kw = {"side": "slave", **kw}
    r = call(ta.Ieaob, **kw)
    if field is None:
        assert not refused(r)
    else:
        assert refused(r) and r.exc.field == field, r
    r = call(ta.DelayObserver, reacquire=1)
    assert refused(r) and isinstance(r.exc, ta.ConfigError) and r.exc.field == "reacquire"


# --- the observers and Padé -------------------------------------------------------------

IEAOB_KW = ["dt", "x0", "q", "r", "p0", "eps", "m_min", "detect", "cusum_drift",
            "cusum_threshold", "jump_var_q", "jump_var_qd", "jump_var_t", "refractory",
            "learn_gate", "contact_q_t"]  # fmt: skip
DO_KW = ["order", "dt", "tau0", "tau_min", "tau_max", "q", "r", "p0", "reacquire",
         "bank_window", "detect_window", "detect_threshold", "holdoff"]  # fmt: skip
# any int, out-of-range ones included (test_observers_refuse_out_of_range_integer_settings)
setting_ints = ints | st.sampled_from([2, 10, 11])
settings_values = st.one_of(
    floats, setting_ints, st.none(), st.booleans(), st.lists(floats, max_size=8),
    st.lists(st.lists(floats, max_size=7), max_size=7), arrays, str_arrays,
)  # fmt: skip
step_values = st.one_of(floats, arrays, st.lists(floats, max_size=3), st.none(), str_arrays)


def _calls_without_nan(
    obj: Any, name: str, method: str, calls: Sequence[Sequence[Any]], state: Sequence[str] = ()
) -> list[Any]:
    """``obj.method(*args)`` for each ``args`` of ``calls``: refused, or a result without
    NaN; after each call the attributes ``state`` hold no NaN either.

    Parameters
    ----------
    obj : object
    name : str
        Names ``obj`` in the messages.
    method : str
    calls : sequence of sequence
        The arguments of each call.
    state : sequence of str, optional

    Returns
    -------
    list
        The results of the calls that were not refused.
    """
    out = []
    for args in calls:
        r = call(getattr(obj, method), *args)
        if not refused(r):
            no_nan(f"{name}.{method}", r)
            out.append(r)
        for attr in state:
            no_nan(f"{name}.{attr}", getattr(obj, attr))
    return out


@FAST
@given(
    side=st.sampled_from(["master", "slave", "Slave", "", "vim"]),
    kw=st.dictionaries(st.sampled_from(IEAOB_KW), settings_values, max_size=4),
    steps=st.lists(st.tuples(step_values, step_values), max_size=12),
)
def test_ieaob_with_arbitrary_settings_and_inputs(
    side: str, kw: dict[str, Any], steps: list[tuple[Any, Any]]
) -> None:
    """``Ieaob(side, **settings)`` then ``step``/``run``: estimates without NaN."""
    obs = call(ta.Ieaob, side, **kw)
    if refused(obs):
        return
    _calls_without_nan(obs, "Ieaob", "step", steps, ("x", "P"))
    _calls_without_nan(obs, "Ieaob", "run", steps[:3])
    assert isinstance(obs.recoveries, int)
    for prop in ("skipped", "detections", "held", "learn_gate", "cusum", "nis", "side"):
        getattr(obs, prop)


@FAST
@given(
    kw=st.dictionaries(st.sampled_from(DO_KW), settings_values, max_size=4),
    steps=st.lists(st.tuples(floats, floats), max_size=40),
    arrays_=st.tuples(*[st.lists(floats, max_size=5) | hnp.arrays(
        st.sampled_from([np.float64, np.float32, np.int64, np.bool_]), st.integers(0, 5)
    )] * 2),
)
def test_delay_observer_with_arbitrary_settings_and_inputs(
    kw: dict[str, Any], steps: list[tuple[float, float]], arrays_: tuple[Any, Any]
) -> None:
    """``DelayObserver(**settings)`` then ``step``/``run``: an estimate in its clamp."""
    obs = call(ta.DelayObserver, **kw)
    if refused(obs):
        return
    for tau in _calls_without_nan(obs, "DelayObserver", "step", steps, ("x",)):
        assert obs.tau_min <= tau <= obs.tau_max
    _calls_without_nan(obs, "DelayObserver", "run", [arrays_])
    no_nan("DelayObserver.tau", obs.tau)
    assert isinstance(obs.nis_avg, float)
    assert isinstance(obs.recoveries, int)


_U = 0.3 * np.sin(2 * np.pi * 0.2 * np.arange(16_000) * 1e-3)


def _echo(delay_ticks: int, start: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(start, start + n)
    return _U[k], np.where(k >= delay_ticks, _U[np.maximum(k - delay_ticks, 0)], 0.0)


@FEW
@given(burst=st.lists(st.tuples(_numbers(1e308), _numbers(1e308)), min_size=1, max_size=40))
def test_delay_observer_recovers_from_any_burst_of_finite_inputs(
    burst: list[tuple[float, float]],
) -> None:
    """Trained at a 240 ms round trip, then any burst of finite inputs (beyond the bound:
    refused or skipped; within it, however absurd: the health check), then a round trip of
    80 ms: the estimate gets there. On an earlier build one step(1e300, 0) froze it."""
    obs = ta.DelayObserver()
    obs.run(*_echo(240, 0, 3000))
    for u, y in burst:
        r = call(obs.step, u, y)
        assert not refused(r) or (isinstance(r.exc, ta.InputError) and abs(u) > 1e6)
        assert np.all(np.isfinite(obs.x)) and np.all(np.isfinite(obs.P))
    tau = obs.run(*_echo(80, 3000, 13_000))
    assert abs(tau[-1] - 0.08) < 2e-3, (tau[-1], obs.recoveries)


@FEW
@given(side=wild, dt=wild)
def test_paper_constructors(side: Any, dt: Any) -> None:
    """``Ieaob.paper`` and ``DelayObserver.paper`` with anything."""
    for r in (call(ta.Ieaob.paper, side, dt), call(ta.DelayObserver.paper, dt)):
        if refused(r):  # a dt of 1 s is no type error, but too long for the windows
            assert isinstance(r.exc, ta.ConfigError) and r.exc.field


@FEW
@given(big=st.integers(2**64, 2**70) | st.integers(-(2**70), -(2**64)))
def test_observers_refuse_out_of_range_integer_settings(big: int) -> None:
    """``Ieaob(refractory=2**64)``, ``DelayObserver(order=2**64)``: a ConfigError."""
    for field, make in (
        ("refractory", lambda: ta.Ieaob("slave", refractory=big)),
        ("order", lambda: ta.DelayObserver(order=big)),
        ("bank_size", lambda: ta.DelayObserver(bank_size=big)),
        ("order", lambda: ta.pade_ss(0.1, big)),
    ):
        r = call(make)
        assert refused(r) and isinstance(r.exc, ta.ConfigError)
        assert r.exc.field == field


@FAST
@given(
    tau=floats,
    order=st.integers(-5, 15),
    dt=st.none() | floats,
    realization=st.sampled_from(["paper", "scaled", "x", ""]),
)
def test_pade(tau: float, order: int, dt: float | None, realization: str) -> None:
    """``pade_ss``, ``pade_ss_dtau``: finite matrices or a TeleopError, except at a tiny
    delay (below): ``tau`` >= 1e-20 here."""
    assume(math.isnan(tau) or not 0.0 < tau < 1e-20)
    for r in (call(ta.pade_ss, tau, order, dt, realization),
              call(ta.pade_ss_dtau, tau, order, realization)):  # fmt: skip
        if not refused(r):
            A, B, C, D = r
            assert np.all(np.isfinite(A)) and np.all(np.isfinite(B))
            assert np.all(np.isfinite(C)) and math.isfinite(D)


@pytest.mark.parametrize(
    ("func", "tau", "order"),
    [("pade_ss", 1e-320, 2), ("pade_ss", 1e-50, 10), ("pade_ss_dtau", 1e-200, 1),
     ("pade_ss_dtau", 1e-150, 2)],
)  # fmt: skip
def test_pade_of_a_tiny_delay_is_finite_or_refused(func: str, tau: float, order: int) -> None:
    """``pade_ss(1e-50, 10)``: never inf/NaN; such a tau is refused, naming it."""
    r = call(getattr(ta, func), tau, order)
    assert refused(r) and isinstance(r.exc, ta.ConfigError) and r.exc.field == "tau"


def test_pade_with_a_huge_dt_refuses_dt() -> None:
    """``pade_ss(0.1, 2, dt=1e308)``: A dt overflows; a ConfigError naming ``dt``."""
    r = call(ta.pade_ss, 0.1, 2, 1e308)
    assert refused(r) and isinstance(r.exc, ta.ConfigError) and r.exc.field == "dt"


def test_delay_observer_refuses_a_huge_bank() -> None:
    """``DelayObserver(bank_size=2**62)``: a ConfigError, not a PanicException (and
    ``10**8`` not an abort); the bound is the scenario's, 10000."""
    for n in (2**62, 10**8, 10_001):
        r = call(ta.DelayObserver, bank_size=n)
        assert refused(r) and isinstance(r.exc, ta.ConfigError)
        assert r.exc.field == "bank_size"
    assert not refused(call(ta.DelayObserver, bank_size=10_000))


def test_scenario_refuses_a_huge_bank() -> None:
    """The scenario bounds the bank as the core does (3..=10000)."""
    for n in (10_001, 10**8, 2**62):
        r = call(SHORT.replace, **{"delay_observer.bank_size": n})
        assert refused(r) and r.exc.field == "delay_observer.bank_size"


# Each in a process of its own: on an earlier build every one of these aborted the process
# (SIGABRT, "memory allocation failed") or raised a PanicException; a regression must be a
# failed test, not a dead test run. The child prints the field each call was refused for.
_CHILD = """
import resource, sys
import teleop_asp as ta
from teleop_asp import _core, scenarios
if {limit}:
    resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))
def core_dict(**changes):
    d = scenarios.paper_tuned().replace(duration=0.1).to_dict()
    for path, v in changes.items():
        part, name = path.split(".")
        d[part][name] = v
    return d
for name, call in {calls}:
    try:
        call()
        print(name, "accepted")
    except ta.TeleopError as e:
        print(name, type(e).__name__, e.field)
"""


def _refusals(calls: str, limit: bool = False) -> dict[str, tuple[str, str]]:
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD.format(calls=calls, limit=limit)],
        capture_output=True,
        timeout=120,
        env={**os.environ, "RUST_BACKTRACE": "0"},
    )
    assert proc.returncode == 0, proc.stderr.decode()[-600:]
    out = {}
    for line in proc.stdout.decode().splitlines():
        name, *rest = line.split()
        out[name] = tuple(rest)
    return out


def test_a_run_too_long_for_memory_is_refused_not_an_abort() -> None:
    """A valid run of 1e9 ticks in 2 GiB of address space, and of 1e10 ticks (the most a
    run may hold: 5 TB of log) anywhere: a ConfigError naming ``duration``."""
    got = _refusals(
        '[("preset", lambda: _core._simulate_preset("paper_tuned", 0, 1e6))]', limit=True
    )
    assert got["preset"] == ("ConfigError", "duration")
    got = _refusals(
        '[("teleop", lambda: ta.Teleop(scenarios.paper_tuned().replace(duration=1e7)).run()),'
        ' ("many", lambda: _core.simulate_many([core_dict(), '
        '     scenarios.paper_tuned().replace(duration=1e7)])[0])]'
    )
    assert got["teleop"] == ("ConfigError", "duration")
    assert got["many"] == ("ConfigError", "duration")


@pytest.mark.parametrize("tau_max", [60.5, 1e6, 1e9, 1e15, 1.8e16, 1e100, 1.7e308])
def test_a_round_trip_beyond_a_minute_is_refused_not_an_abort(tau_max: float) -> None:
    """``delay_observer.tau_max`` beyond ``MAX_TAU`` = 60 s, through the Scenario, the
    core's dict (``simulate``, ``Master``) and the standalone observer: a ConfigError."""
    got = _refusals(
        f'[("scenario", lambda: ta.Teleop(scenarios.paper_tuned().replace('
        f'     **{{"delay_observer.tau_max": {tau_max!r}, "duration": 0.1}})).run()),'
        f' ("simulate", lambda: _core.simulate(core_dict(**{{"delay_observer.tau_max": '
        f'     {tau_max!r}}}))),'
        f' ("master", lambda: ta.Master(core_dict(**{{"delay_observer.tau_max": '
        f'     {tau_max!r}}}))),'
        f' ("observer", lambda: ta.DelayObserver(tau_max={tau_max!r}))]'
    )
    for name in ("scenario", "simulate", "master"):
        assert got[name] == ("ConfigError", "delay_observer.tau_max"), (name, got)
    assert got["observer"] == ("ConfigError", "tau_max")


def test_max_tau_is_accepted() -> None:
    """60 s is a valid round trip in the scenario and the core alike."""
    assert _core.MAX_TAU == 60.0
    s = SHORT.replace(**{"delay_observer.tau_max": 60.0})
    assert isinstance(ta.Teleop(s).run(), ta.Run)
    assert ta.DelayObserver(tau_max=60.0).tau_max == 60.0
    r = call(ta.DelayObserver, tau_max=60.5)
    assert refused(r) and r.exc.field == "tau_max"


@pytest.mark.parametrize(
    ("u", "y"),
    [(np.zeros((2, 2)), np.zeros((2, 2))), (np.array(["a"]), np.array(["b"])), (["a"], [0.0])],
    ids=["2d", "str_array", "str_list"],
)
def test_delay_observer_run_refuses_bad_arrays(u: Any, y: Any) -> None:
    """``DelayObserver().run(u, y)`` of a wrong shape or dtype: an InputError."""
    r = call(ta.DelayObserver().run, u, y)
    assert refused(r) and isinstance(r.exc, ta.InputError) and r.exc.field == "u"


@pytest.mark.parametrize(
    ("make", "error", "field"),
    [(lambda: _core.ForwardPacket(0, 10**400, 0.0, 0.0), ta.InputError, "sent"),
     (lambda: ta.Ieaob("slave", dt=10**400), ta.ConfigError, "dt"),
     (lambda: ta.pade_ss(10**400, 2), ta.ConfigError, "tau"),
     (lambda: ta.DelayObserver().step(10**400, 0.0), ta.InputError, "u"),
     (lambda: _core.Master(SHORT).step(10**400), ta.InputError, "y")],
    ids=["ForwardPacket", "Ieaob", "pade_ss", "DelayObserver.step", "Master.step"],
)  # fmt: skip
def test_huge_ints_as_floats_are_refused(
    make: Callable[[], Any], error: type[ta.ConfigError] | type[ta.InputError], field: str
) -> None:
    """``ForwardPacket(0, 10**400, 0, 0)`` and the like: a TeleopError naming the argument."""
    r = call(make)
    assert refused(r) and isinstance(r.exc, error) and r.exc.field == field


def test_slave_far_beyond_the_wall() -> None:
    """The slave's observer 72.5 rad from the joint: no NaN before the fault tick.

    On an earlier build ``m_sd_s`` was NaN one tick before the fault (the slave IEAOB's
    ``P`` lost definiteness first), with the joint itself started at 72.5 rad, which the
    validation now refuses (outside the working range, ``safety.q_limit``); the observer's
    ``x0`` keeps the mismatch. Kept as a regression test.
    """
    with pytest.raises(ta.ConfigError) as e:
        SHORT.replace(**{"slave_device.q0": 72.5})
    assert e.value.field == "slave_device.q0"
    s = SHORT.replace(**{"ieaob_s.x0": [-72.5, 0.0, 4e-3, -1.2e-3, 0.8e-3, 0.0]})
    _check_run(ta.Teleop(s).run())


# --- analysis: metrics, batches, comparisons, files -------------------------------------


@pytest.fixture(scope="module")
def short_run() -> ta.Run:
    run = ta.Teleop(Scenario(duration=0.3)).run()
    assert isinstance(run, ta.Run)
    return run


metric_args = floats | st.none() | st.text(max_size=3) | st.booleans() | arrays | ints


@FAST
@given(
    kw=st.dictionaries(
        st.sampled_from(["osc_threshold", "pe_window", "pe_hop", "pe_tol"]),
        metric_args,
        max_size=3,
    )
)
def test_metrics_with_bad_arguments(short_run: ta.Run, kw: dict[str, Any]) -> None:
    """``Run.metrics(**kw)``: a dict of scores, or an InputError."""
    m = call(short_run.metrics, **kw)
    if refused(m):
        assert isinstance(m.exc, ta.InputError)
    else:
        assert isinstance(m["stable"], bool)


@FEW
@given(
    arrays_=st.dictionaries(st.sampled_from(["t", "q_m", "x", "_y", "file", "3"]),
                            wild, max_size=4),
    counters=st.none() | st.dictionaries(st.text(max_size=3), floats, max_size=2),
    fault=st.none() | st.text(max_size=3),
)  # fmt: skip
def test_run_built_by_hand(
    arrays_: dict[str, Any], counters: dict[str, float] | None, fault: str | None
) -> None:
    """``Run(scenario, arrays)`` of anything, then its metrics."""
    run = call(ta.Run, SHORT, arrays_, counters, fault=fault)
    if refused(run):
        assert isinstance(run.exc, ta.InputError)
        return
    m = call(run.metrics)
    assert not refused(m) or isinstance(m.exc, ta.InputError)


@FEW
@given(
    scenarios_=st.lists(st.sampled_from([SHORT, "x", None, 3]), max_size=2),
    threads=st.sampled_from([None, 1, 2, 2**70, 0, -1, True, 1.5]),
    seeds=st.lists(st.sampled_from([0, 1, -1, 2**63, 2**64, "a", 1.5, None]), max_size=2),
    chunk=st.sampled_from([None, 1, 0, -1, 2**70, 1.5]),
)
def test_batch_with_bad_arguments(
    scenarios_: list[Any], threads: Any, seeds: list[Any], chunk: Any
) -> None:
    """``runs`` and ``monte_carlo`` with tiny, wrong and out-of-range arguments."""
    out = call(ta.runs, scenarios_, threads)
    if not refused(out):
        for run in out:
            _check_run(run)
    base = scenarios_[0] if scenarios_ else SHORT
    call(ta.monte_carlo, base, seeds, threads=threads, chunk=chunk)


@FEW
@given(
    scenario=st.sampled_from([SHORT, "x", None]),
    controllers=st.lists(st.sampled_from(["a1", "wave", "zz", 3, None, ""]), max_size=2),
    seeds=st.lists(st.sampled_from([0, -1, "a"]), max_size=1),
    stiffnesses=st.lists(st.sampled_from([0.5, 1.0, -1.0, math.nan, math.inf, "a", None]),
                         max_size=2),
    delays=st.lists(st.sampled_from([(0.01, 0.02), (0.2, 0.1), (0.1,), 0.1, "ab",
                                     (math.nan, 1.0)]), max_size=2),
)  # fmt: skip
def test_comparisons_with_bad_arguments(
    scenario: Any, controllers: list[Any], seeds: list[Any], stiffnesses: list[Any],
    delays: list[Any],
) -> None:  # fmt: skip
    """``compare``, ``stiffness_sweep``, ``delay_sweep`` with bad arguments."""
    c = call(ta.compare, scenario, controllers, seeds, threads=2)
    if not refused(c):
        assert isinstance(c.to_markdown(), str)
        c.summary()
    call(ta.stiffness_sweep, scenario, stiffnesses, controllers, seeds, threads=2)
    call(ta.delay_sweep, scenario, delays, stiffnesses, controllers, seeds, threads=2)


def _zip_with(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def _npz(entries: dict[str, Any]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **entries)
    return buf.getvalue()


# JSON and TOML that is hostile: nested thousands deep, numbers beyond every range
HOSTILE_TEXT = ["[" * 5000, "{" + '"a": {' * 3000, '[[1e400, "master", "resume"]]',
                '[[-3, "slave", "x"]]', '{"n": ' + "9" * 5000 + "}", '{"n": 1e400}',
                '{"n": "x"}', "a = " + "[" * 5000, 'name = "../x"']  # fmt: skip

npz_entries = st.dictionaries(
    st.sampled_from(
        ["t", "q_m", "__scenario__", "__counters__", "__version__", "__fault__", "__events__"]
    ),
    st.one_of(
        st.text(max_size=20).map(np.array),
        st.sampled_from(['{"a": 1}', "[1]", "null", "3", "{", 'seed = 1\nduration = 0.01',
                         "duration = -1", *HOSTILE_TEXT]).map(np.array),
        hnp.arrays(np.float64, st.integers(0, 4)),
        hnp.arrays(np.float64, (2, 2)),
        hnp.arrays(np.int8, st.integers(0, 4)),
    ),
    max_size=6,
)


@FEW
@given(
    data=st.one_of(
        st.binary(max_size=300),
        st.binary(max_size=100).map(lambda b: b"PK\x03\x04" + b),
        st.binary(max_size=100).map(lambda b: b"\x93NUMPY\x01\x00" + b),
        st.dictionaries(st.sampled_from(["a.npy", "__scenario__.npy", "t.npy", "x.txt"]),
                        st.binary(max_size=60), max_size=3).map(_zip_with),
        npz_entries.map(_npz),
    )
)  # fmt: skip
def test_load_of_garbage_files(data: bytes) -> None:
    """``teleop_asp.load`` of arbitrary bytes, zips and ``.npz`` files: an InputError."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "run.npz"
        p.write_bytes(data)
        r = call(ta.load, p)
        if refused(r):
            assert isinstance(r.exc, ta.InputError) and r.exc.field == "path"
        else:  # the entries happened to make a saved run
            assert isinstance(r, ta.Run)


def test_load_round_trip_still_works(short_run: ta.Run, tmp_path: Path) -> None:
    """The garbage above is refused, a saved run is not."""
    back = ta.load(short_run.save(tmp_path / "run.npz"))
    assert back.names == short_run.names and len(back) == len(short_run)


@FEW
@given(
    ticks=st.integers(-3, 3000) | st.sampled_from([0, -(2**63), 2**64, 10**11, 10**400]),
    every=st.none() | st.integers(-3, 5000) | st.sampled_from([0, 2**64, 10**400]),
    scenario=valid_scenarios,
)
def test_soak_with_arbitrary_arguments(ticks: Any, every: Any, scenario: Scenario) -> None:
    """``_core.soak`` on a valid scenario with arbitrary ``ticks`` and ``every``: a report
    with no non-finite tick unless a fault stopped the controllers, or a TeleopError (an
    InputError for an argument of the wrong Python type)."""
    out = call(_core.soak, scenario.to_dict(), ticks, every)
    if refused(out):
        return
    assert isinstance(out, dict)
    assert out["non_finite_ticks"] == 0 or out["fault"] is not None, out["fault"]


# --- hostile or careless files, and the command line ------------------------------------


@FAST
@given(name=st.text(max_size=70) | st.sampled_from(["../x", "/abs", "a/../b", "..", "a" * 64]))
def test_scenario_names_are_slugs_or_refused(name: str) -> None:
    """Any name: a ConfigError naming ``name``, or a slug that stays inside a directory."""
    s = call(SHORT.replace, name=name)
    if refused(s):
        assert isinstance(s.exc, ta.ConfigError) and s.exc.field == "name"
        return
    root = Path("/nonexistent/out")
    assert (root / s.name).resolve().parent == root and ".." not in s.name


@FEW
@given(depth=st.integers(1, 20_000), opener=st.sampled_from(["[", "{x = "]))
def test_from_toml_of_deep_nesting(depth: int, opener: str) -> None:
    """TOML nested to any depth: a ConfigError, never a RecursionError."""
    r = call(Scenario.from_toml, "a = " + opener * depth)
    assert refused(r) and isinstance(r.exc, ta.ConfigError)


def _hand_zip(members: list[tuple[str, bytes, int]]) -> bytes:
    """A stored (uncompressed) zip whose directory declares the given sizes, true or not."""
    local, central = io.BytesIO(), io.BytesIO()
    for name, data, size in members:
        off, n, crc = local.tell(), name.encode(), zlib.crc32(data)
        local.write(struct.pack("<4s5H3L2H", b"PK\x03\x04", 20, 0, 0, 0, 0x21, crc,
                                len(data), size, len(n), 0) + n + data)  # fmt: skip
        central.write(struct.pack("<4s6H3L5H2L", b"PK\x01\x02", 20, 20, 0, 0, 0, 0x21, crc,
                                  len(data), size, len(n), 0, 0, 0, 0, 0, off) + n)  # fmt: skip
    cd = central.getvalue()
    return local.getvalue() + cd + struct.pack(
        "<4s4H2LH", b"PK\x05\x06", 0, 0, len(members), len(members), len(cd), local.tell(), 0
    )


def _npy_bytes(a: Any) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


@FEW
@given(
    sizes=st.lists(st.integers(0, 2**32 - 1) | st.sampled_from([0, 1, 127, 128, 200]),
                   min_size=5, max_size=5),
    t=hnp.arrays(np.float64, st.integers(0, 30)),
    events=st.sampled_from(["[]", *HOSTILE_TEXT]),
    honest=st.lists(st.booleans(), min_size=5, max_size=5),
)  # fmt: skip
def test_load_of_zips_that_lie_about_sizes(
    sizes: list[int], t: np.ndarray[Any, Any], events: str, honest: list[bool]
) -> None:
    """Members declaring any size (a bomb, a truncation): a run or an InputError, never a
    gigabyte inflated, a MemoryError or an EOFError."""
    entries = [("__scenario__", np.array(SHORT.to_toml())), ("__counters__", np.array("{}")),
               ("__version__", np.array("0")), ("__events__", np.array(events)),
               ("t", t)]  # fmt: skip
    members = []
    for (k, v), size, true in zip(entries, sizes, honest, strict=True):
        data = _npy_bytes(v)
        members.append((f"{k}.npy", data, len(data) if true else size))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "run.npz"
        p.write_bytes(_hand_zip(members))
        r = call(ta.load, p)
        if refused(r):
            assert isinstance(r.exc, ta.InputError) and r.exc.field == "path"
        else:
            assert len(r) == t.size <= SHORT.n_ticks


@FEW
@given(text=st.text(max_size=12) | st.from_regex(r"-?[0-9]{1,25}(:-?[0-9]{1,25})?", fullmatch=True))
def test_seeds_option(text: str) -> None:
    """``--seeds TEXT``: a non-empty range of valid seeds, or an argparse error."""
    try:
        r = seed_range(text)
    except argparse.ArgumentTypeError as exc:
        assert str(exc)
        return
    assert len(r) >= 1 and r[0] >= 0 and r[-1] <= SEED_MAX


# Each fails before any simulation starts, whatever else is on the line.
_BAD_ARGS = [["--seeds", "0"], ["--seeds", "5:5"], ["--seeds", "-3"], ["--seeds", "x"],
             ["--seed", "-1"], ["--out", "/dev/null/x"], ["papr"], ["../x"], ["nope.toml"],
             ["--controllers", "zz"], ["--stiffness", "2", "1"], ["--delays", "1:0"],
             ["--bogus"], ["--seed", "1e400"]]  # fmt: skip
_OTHER_ARGS = [["--no-plots"], ["--out", "o"], ["--controllers", "a1"], ["paper"]]


@FEW
@given(
    command=st.sampled_from(["run", "compare", "sweep", "reproduce"]),
    parts=st.lists(st.sampled_from(_BAD_ARGS + _OTHER_ARGS), max_size=3),
    bad=st.sampled_from(_BAD_ARGS),
    at=st.integers(0, 3),
)
def test_cli_errors_are_one_line(
    command: str, parts: list[list[str]], bad: list[str], at: int
) -> None:
    """Command lines with at least one error: exit status 2 and one line on stderr, never
    a traceback."""
    parts.insert(min(at, len(parts)), bad)
    args = [command, *(a for part in parts for a in part)]
    err, out = io.StringIO(), io.StringIO()
    with redirect_stderr(err), redirect_stdout(out), tempfile.TemporaryDirectory() as d:
        cwd = os.getcwd()
        os.chdir(d)
        try:
            code: Any = main(args)
        except SystemExit as exc:
            code = exc.code
        finally:
            os.chdir(cwd)
    assert code == 2, (args, err.getvalue())
    assert err.getvalue().count("\n") == 1 and "Traceback" not in err.getvalue(), err.getvalue()


@FAST
@given(p=st.floats(1e-12, 1 - 1e-12), df=st.integers(1, 10**6))
def test_t_quantile_inverts_the_cdf(p: float, df: int) -> None:
    """``t_ppf``: finite, odd about 0.5, and ``t_cdf(t_ppf(p)) = p``."""
    t = t_ppf(p, df)
    assert math.isfinite(t) and t_ppf(1 - p, df) == pytest.approx(-t, rel=1e-9, abs=1e-12)
    if df <= 1000:
        assert t_cdf(t, df) == pytest.approx(p, rel=1e-9, abs=1e-15)
