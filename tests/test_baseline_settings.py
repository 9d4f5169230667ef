"""The settings of the comparison controllers from a scenario (the tables ``a2``, ``a3``,
``wave``, ``tdpa``): the defaults are the core's ``paper()`` values, every setting reaches
the run, and bad values are refused by both the Python ``Scenario`` and the Rust core."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from teleop_asp import ConfigError, _core
from teleop_asp.scenario import (
    CdobCfg,
    RbfnnCfg,
    Scenario,
    TdpaCfg,
    WaveCfg,
    WaveObserverCfg,
)

BASELINES = ("a2", "a3", "wave", "tdpa")
# Long enough to reach the wall (contact near 1.5 s) and so to exercise the force channel.
DURATION = 2.0


def _run(d: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, float], str | None]:
    arrays, counters, fault, _events = _core.simulate(d)
    return arrays, counters, fault


def _same_bits(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(a[k].tobytes() == b[k].tobytes() for k in a)


@pytest.mark.parametrize("controller", BASELINES)
def test_default_settings_are_the_cores_paper_values(controller: str) -> None:
    d = Scenario(controller=controller, duration=DURATION).to_dict()
    arrays, counters, fault = _run(d)
    del d[controller]  # absent table: the core's paper() settings
    arrays0, counters0, fault0 = _run(d)
    assert fault is None and fault0 is None
    assert _same_bits(arrays, arrays0)
    assert counters == counters0


@pytest.mark.parametrize("controller", BASELINES)
def test_an_empty_table_is_the_paper_values(controller: str) -> None:
    d = Scenario(controller=controller, duration=0.3).to_dict()
    arrays, _, _ = _run(d)
    d[controller] = {}
    assert _same_bits(arrays, _run(d)[0])


@pytest.mark.parametrize(
    ("controller", "key", "value"),
    [
        ("a2", "g_d", 40.0),
        ("a2", "cdob", False),
        ("a2", "j_f", 0.01),
        ("a3", "k_v", 20.0),
        ("a3", "width", 0.3),
        ("wave", "b", 0.2),
        ("wave", "observer.bandwidth", 60.0),
        ("tdpa", "passivity_control", False),
        ("tdpa", "observer.bandwidth", 60.0),
    ],
)
def test_changing_one_setting_changes_the_run(controller: str, key: str, value: Any) -> None:
    s = Scenario(controller=controller, duration=DURATION)
    base, _, _ = _run(s.to_dict())
    changed = s.replace(**{f"{controller}.{key}": value})
    arrays, _, fault = _run(changed.to_dict())
    assert fault is None
    assert not _same_bits(base, arrays)
    # the other controllers' tables do not matter
    other = s.replace(**{f"{c}.{k}": v for c, k, v in _OTHER if c != controller})
    assert _same_bits(base, _run(other.to_dict())[0])


_OTHER = [("a2", "g_d", 40.0), ("a3", "k_v", 20.0), ("wave", "b", 0.2), ("tdpa", "drift_gain", 2.0)]


def test_centres_reach_the_run() -> None:
    s = Scenario(controller="a3", duration=DURATION)
    base, _, _ = _run(s.to_dict())
    centres = [[2.0 * c for c in row] for row in s.a3.centres]
    arrays, _, _ = _run(s.replace(**{"a3.centres": centres}).to_dict())
    assert not _same_bits(base, arrays)


def test_defaults_hold_the_documented_values() -> None:
    assert CdobCfg() == CdobCfg(25.0, 50.0, 25.0, 200.0, 1e-3, None, "acceleration", True)
    r = RbfnnCfg()
    printed = (r.lambda_, r.k_v, r.gamma_n, r.gamma, r.kappa, r.width)
    assert printed == (5.0, 50.0, 0.3, 2.5, 0.01, 0.2)
    assert r.centres == [[0.1 * v for v in (-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5)]] * 5
    assert (r.d_d, r.c_d, r.g_d) == (1.8, 0.0, 19.6)
    assert WaveCfg() == WaveCfg(0.1, 1, 30.0, 5.0, True, WaveObserverCfg(80.0, 1e-3))
    assert TdpaCfg() == TdpaCfg(True, 1.0, WaveObserverCfg(80.0, 1e-3))
    # separate objects per scenario
    a, b = Scenario(), Scenario()
    a.a3.centres[0][0] = 1.0
    assert b.a3.centres[0][0] != 1.0


BAD = [
    ("a2", "g_d", -1.0, "a2.g_d"),
    ("a2", "g_v", 0.0, "a2.g_v"),
    ("a2", "j_f", 0.0, "a2.j_f"),
    ("a2", "friction_eps", math.nan, "a2.friction_eps"),
    ("a2", "gain_dimension", "speed", "a2.gain_dimension"),
    ("a3", "lambda_", 0.0, "a3.lambda_"),
    ("a3", "k_v", -1.0, "a3.k_v"),
    ("a3", "width", math.inf, "a3.width"),
    ("a3", "g_d", math.nan, "a3.g_d"),
    ("a3", "admittance_damping", -0.1, "a3.admittance_damping"),
    ("wave", "b", 0.0, "wave.b"),
    ("wave", "rate_window", 100_001, "wave.rate_window"),
    ("wave", "filter_cutoff", -1.0, "wave.filter_cutoff"),
    ("wave", "drift_gain", 2000.0, "wave.drift_gain"),  # λ dt > 1
    ("wave", "observer.eps", 0.0, "wave.observer.eps"),
    ("tdpa", "drift_gain", -1.0, "tdpa.drift_gain"),
    ("tdpa", "drift_gain", 1001.0, "tdpa.drift_gain"),
    ("tdpa", "observer.bandwidth", -80.0, "tdpa.observer.bandwidth"),
]


def _set(d: dict[str, Any], key: str, value: Any) -> None:
    *parents, last = key.split(".")
    for p in parents:
        d = d[p]
    d[last] = value


@pytest.mark.parametrize(("controller", "key", "value", "field"), BAD)
def test_bad_values_are_refused_by_the_scenario(
    controller: str, key: str, value: Any, field: str
) -> None:
    s = Scenario(controller=controller, duration=0.1)
    with pytest.raises(ConfigError) as e:
        s.replace(**{f"{controller}.{key}": value})
    assert e.value.field == field
    # whichever controller is chosen: every table is validated in Python
    with pytest.raises(ConfigError) as e:
        Scenario(duration=0.1).replace(**{f"{controller}.{key}": value})
    assert e.value.field == field


# Unknown keys and values of the wrong type, which the core refuses too.
UNKNOWN_OR_WRONG_TYPE = [
    ("a2", "g_q", 1.0, "a2.g_q"),
    ("a3", "lambda", 5.0, "a3.lambda"),
    ("wave", "observer.width", 1.0, "wave.observer.width"),
    ("tdpa", "b", 0.1, "tdpa.b"),
    ("a2", "cdob", 1, "a2.cdob"),  # not a bool
    ("a2", "g_d", True, "a2.g_d"),  # not a number
    ("a2", "gain_dimension", 1.0, "a2.gain_dimension"),
    ("wave", "rate_window", 1.5, "wave.rate_window"),
    ("wave", "observer", 3.0, "wave.observer"),
    ("a3", "centres", [[0.0] * 7] * 4, "a3.centres"),
    # (the core names the first row that does not fit)
    ("a3", "centres", [[0.0] * 6] * 5, "a3.centres[0]"),
    ("a3", "centres", [0.0] * 35, "a3.centres[0]"),
]


@pytest.mark.parametrize(("controller", "key", "value", "field"), BAD + UNKNOWN_OR_WRONG_TYPE)
def test_bad_values_unknown_keys_and_wrong_types_are_refused_by_the_core(
    controller: str, key: str, value: Any, field: str
) -> None:
    d = Scenario(controller=controller, duration=0.1).to_dict()
    _set(d[controller], key, value)
    with pytest.raises(ConfigError) as e:
        _run(d)
    assert e.value.field == field


def test_non_finite_centre_is_refused_with_its_index() -> None:
    s = Scenario(controller="a3", duration=0.1)
    with pytest.raises(ConfigError) as e:
        s.replace(**{"a3.centres[1]": [0.0, 0.0, math.nan, 0.0, 0.0, 0.0, 0.0]})
    assert e.value.field == "a3.centres[1][2]"
    d = s.to_dict()
    d["a3"]["centres"][1][2] = math.nan
    with pytest.raises(ConfigError) as e:
        _run(d)
    assert e.value.field == "a3.centres[1][2]"
    with pytest.raises(ConfigError) as e:
        s.replace(**{"a3.centres[5]": [0.0] * 7})
    assert e.value.field == "a3.centres[5]"
    with pytest.raises(ConfigError) as e:
        s.replace(**{"a3.centres[0]": [0.0] * 6})
    assert e.value.field == "a3.centres[0]"


def test_from_dict_refuses_unknown_baseline_keys() -> None:
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict({"a2": {"g_q": 1.0}})
    assert e.value.field == "a2.g_q"
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict({"tdpa": {"observer": {"bw": 1.0}}})
    assert e.value.field == "tdpa.observer.bw"
    s = Scenario.from_dict({"wave": {"b": 0.3}, "a2": {"j_f": None}})
    assert s.wave == WaveCfg(b=0.3) and s.a2 == CdobCfg()
