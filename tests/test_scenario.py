"""Scenario: defaults, the named scenarios, validation, dict/TOML round trips, replace."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

import teleop_asp
from teleop_asp import (
    ConfigError,
    DelayObserverCfg,
    Device,
    Observer,
    Scenario,
    Smc,
    Wall,
    scenarios,
)
from teleop_asp.scenario import (
    FIG4_POSITIONS,
    FIG4_TIMES,
    NAME_PATTERN,
    _parse_toml,
    _toml_string,
)

INF, NAN = math.inf, math.nan


# --- defaults and the named scenarios ---------------------------------------------------


def test_defaults_validate_and_hold_the_stated_values() -> None:
    s = Scenario()
    s.validate()
    assert (s.name, s.controller, s.duration, s.dt, s.seed) == ("custom", "a1", 18.0, 1e-3, 0)
    assert s.n_ticks == 18_000
    assert s.slave_device == Device(m=5e-3, v_v=-1.5e-3, v_c=1e-3)
    assert s.operator.intent.times == list(FIG4_TIMES)
    assert s.operator.intent.positions == list(FIG4_POSITIONS)
    assert len(FIG4_TIMES) == len(FIG4_POSITIONS) == 14
    # the defaults are paper_tuned's, field by field, but for the name
    assert dataclasses.replace(s, name="paper_tuned") == scenarios.paper_tuned()
    for name in ("ieaob_m", "ieaob_s", "ieaob_v", "delay_observer", "smc"):
        assert getattr(s, name) == getattr(scenarios.paper_tuned(), name), name
    assert s.ieaob_s.x0 is None and s.ieaob_s.learn_gate == scenarios.TUNED_LEARN_GATE
    assert s.delay_observer == dataclasses.replace(
        DelayObserverCfg.tuned(), r=scenarios.TUNED_DELAY_R
    )
    assert s.smc.phi == scenarios.TUNED_PHI
    # defaults are not shared between instances
    a, b = Scenario(), Scenario()
    a.operator.intent.times.append(19.0)
    a.ieaob_m.q[0] = 1.0
    assert b.operator.intent.times == list(FIG4_TIMES)
    assert b.ieaob_m.q[0] == 1e-14


def _keys(d: Any, at: str = "") -> set[str]:
    return {f"{at}{k}" for k in d} | {
        key for k, v in d.items() if isinstance(v, dict) for key in _keys(v, f"{at}{k}.")
    }


def test_the_defaults_and_presets_are_the_cores() -> None:
    # The core states the defaults and the presets (teleop_core::scenario); the dataclasses
    # restate them for their readers, and must agree field by field.
    from teleop_asp import _core

    core = _parse_toml(_core.scenario_toml())
    assert _keys(core) == _keys(Scenario().to_dict())
    assert Scenario.from_toml(_core.scenario_toml()) == Scenario()
    for name, make in (("paper", scenarios.paper), ("paper_tuned", scenarios.paper_tuned)):
        assert Scenario.from_toml(_core.scenario_toml(name, 5)) == make(seed=5), name
    with pytest.raises(ConfigError) as e:
        _core.scenario_toml("papr")
    assert e.value.field == "name"


def test_a_partial_file_is_a_change_of_paper_tuned() -> None:
    # Issue 11: a partial file used a third set of observer settings, neither paper's nor
    # paper_tuned's, which ran away against a stiffer wall. Every gap, at any depth, is
    # filled from paper_tuned.
    s = Scenario.from_toml('name = "partial"\n[wall]\nk_e = 4.0\n')
    assert s == scenarios.paper_tuned().replace(name="partial", **{"wall.k_e": 4.0})
    s = Scenario.from_toml("[ieaob_s]\nr = 1e-8\n[smc]\nk_l = 2.0\n")
    tuned = scenarios.paper_tuned()
    assert s.ieaob_s == dataclasses.replace(tuned.ieaob_s, r=1e-8)
    assert s.ieaob_v == tuned.ieaob_v and s.smc == dataclasses.replace(tuned.smc, k_l=2.0)
    assert Scenario.from_dict({"delay_observer": {"order": 2}}).delay_observer == (
        tuned.delay_observer
    )
    # A part replaced by a dict fills its gaps from the defaults at that path too.
    r = scenarios.paper().replace(ieaob_s={"r": 1e-8})
    assert r.ieaob_s == dataclasses.replace(tuned.ieaob_s, r=1e-8)
    assert r.ieaob_m == scenarios.paper().ieaob_m


def test_printed_observer_settings() -> None:
    o = Observer.paper()
    assert o.q == [1e-7] * 5 + [1e-6]
    assert o.p0 == [1e-6] * 5 + [1e-4]
    assert (o.r, o.detect, o.x0) == (1e-4, False, None)
    assert dataclasses.replace(o, q=Observer().q, r=1e-8, p0=Observer().p0, detect=True) == (
        Observer()
    )
    d = DelayObserverCfg.paper()
    assert (d.order, d.tau0, d.tau_min, d.r, d.reacquire) == (2, 0.01, 0.01, 1e-4, False)
    assert d.q == [1e-7, 1e-7, 1e-6] and d.p0 == [1e-6, 1e-6, 1e-4]


@pytest.mark.parametrize("make", [scenarios.paper, scenarios.paper_tuned])
def test_named_scenarios_validate(make: Any) -> None:
    s = make(seed=7)
    s.validate()
    assert s.seed == 7
    assert s.forward.delay.kind == s.feedback.delay.kind == "uniform"
    assert (s.forward.delay.low, s.forward.delay.high) == (0.04, 0.2)
    assert s.forward == s.feedback
    assert (s.wall.position, s.duration, s.dt, s.controller) == (0.25, 18.0, 1e-3, "a1")
    assert (s.gains.k_p, s.gains.k_v, s.gains.k_f) == (0.5, 5.0, 0.8)
    assert (s.smc.k_l, s.smc.k_s, s.smc.enabled) == (1.2, 1.2, True)


def test_paper_and_tuned_differ_only_where_stated() -> None:
    p, t = scenarios.paper(), scenarios.paper_tuned()
    assert (p.name, t.name) == ("paper", "paper_tuned")
    for obs in ("ieaob_m", "ieaob_s", "ieaob_v"):
        assert getattr(p, obs) == Observer.paper()
    base = dataclasses.replace(Observer.tuned(), r=scenarios.TUNED_R)
    assert scenarios.TUNED_R == 4.2e-4**2 / 12
    assert t.ieaob_m == dataclasses.replace(
        base, p0=[1e-8, 1e-6, scenarios.TUNED_MASTER_P0_PARAMS, 1e-14, 1e-14, 1e-4]
    )
    for obs in (t.ieaob_s, t.ieaob_v):
        assert obs.q == [*base.q[:5], scenarios.TUNED_Q_T]
        assert obs.learn_gate == scenarios.TUNED_LEARN_GATE
        assert dataclasses.replace(obs, q=base.q, learn_gate=None) == base
    assert p.delay_observer == DelayObserverCfg.paper()
    assert t.delay_observer == dataclasses.replace(
        DelayObserverCfg.tuned(), r=scenarios.TUNED_DELAY_R
    )
    assert p.smc == Smc(phi=0.0) and t.smc == Smc(phi=0.01)
    same = {f.name for f in dataclasses.fields(Scenario)} - {
        "name", "ieaob_m", "ieaob_s", "ieaob_v", "delay_observer", "smc",
    }  # fmt: skip
    for name in same:
        assert getattr(p, name) == getattr(t, name), name


def test_registry() -> None:
    assert scenarios.available() == ["paper", "paper_tuned"]
    assert scenarios.get("paper", seed=3) == scenarios.paper(seed=3)
    assert scenarios.get("paper_tuned") == scenarios.paper_tuned()
    with pytest.raises(ConfigError, match="paper_tuned") as e:
        scenarios.get("papr")
    assert (e.value.field, e.value.value) == ("name", "papr")
    with pytest.raises(ConfigError) as e:
        scenarios.paper(seed=-1)
    assert e.value.field == "seed"


def test_top_level_exports() -> None:
    for name in ("Scenario", "Teleop", "Run", "load", "scenarios", "Vim", "Loss", "Intent"):
        assert name in teleop_asp.__all__
        assert hasattr(teleop_asp, name)
    assert len(set(teleop_asp.__all__)) == len(teleop_asp.__all__)
    assert teleop_asp.scenarios is scenarios


# --- validation: each bad value names its field -----------------------------------------

BAD: list[tuple[dict[str, Any], str]] = [
    ({"dt": 0.0}, "dt"),
    ({"dt": -1e-3}, "dt"),
    ({"dt": NAN}, "dt"),
    ({"duration": 0.0}, "duration"),
    ({"duration": INF}, "duration"),
    ({"duration": 4e-4}, "duration"),  # shorter than half a tick: no tick
    ({"seed": -1}, "seed"),
    ({"seed": 2**63}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"seed": True}, "seed"),
    ({"controller": "pid"}, "controller"),
    ({"name": 3}, "name"),
    ({"master_device.m": 0.0}, "master_device.m"),
    ({"slave_device.m": -5e-3}, "slave_device.m"),
    ({"slave_device.v_v": NAN}, "slave_device.v_v"),
    ({"slave_device.v_c": -1e-3}, "slave_device.v_c"),
    ({"slave_device.substeps": 0}, "slave_device.substeps"),
    ({"master_device.torque_limit": NAN}, "master_device.torque_limit"),
    ({"master_device.torque_limit": 0.0}, "master_device.torque_limit"),
    ({"slave_device.stiction_velocity": 0.0}, "slave_device.stiction_velocity"),
    ({"slave_device.substeps": 1001}, "slave_device.substeps"),
    ({"master_device.noise_sigma": -1e-4}, "master_device.noise_sigma"),
    ({"master_device.encoder_resolution": -1.0}, "master_device.encoder_resolution"),
    ({"master_device.q0": INF}, "master_device.q0"),
    ({"operator.k_h": -0.5}, "operator.k_h"),
    ({"operator.b_h": NAN}, "operator.b_h"),
    ({"operator.intent.kind": "square"}, "operator.intent.kind"),
    ({"operator.intent.times[3]": 1.0}, "operator.intent.times[3]"),  # not increasing
    ({"operator.intent.times[0]": NAN}, "operator.intent.times[0]"),
    ({"operator.intent.positions": [0.0, 0.1]}, "operator.intent.positions"),
    ({"operator.intent.positions[2]": NAN}, "operator.intent.positions[2]"),
    ({"operator.intent.period": 0.0}, "operator.intent.period"),
    ({"operator.intent.kind": "trace", "operator.intent.positions": []},
     "operator.intent.positions"),
    ({"operator.intent.trace_dt": -1e-3}, "operator.intent.trace_dt"),
    ({"wall.k_e": -1.0}, "wall.k_e"),
    ({"wall.b_e": -0.005}, "wall.b_e"),
    ({"wall.position": NAN}, "wall.position"),
    ({"wall.k_e": "stiff"}, "wall.k_e"),
    ({"forward.delay.low": 0.3}, "forward.delay.low"),  # above high
    ({"feedback.delay.high": -0.1}, "feedback.delay.high"),
    ({"forward.delay.kind": "gamma"}, "forward.delay.kind"),
    ({"forward.delay.value": -0.1}, "forward.delay.value"),
    ({"forward.delay.kind": "piecewise", "forward.delay.times": [0.0, 1.0]},
     "forward.delay.delays"),
    ({"forward.delay.kind": "piecewise", "forward.delay.times": [0.0, 1.0, 1.0],
      "forward.delay.delays": [0.1, 0.1, 0.1]}, "forward.delay.times[2]"),
    ({"forward.delay.kind": "piecewise", "forward.delay.times": [0.5]},
     "forward.delay.times[0]"),  # the first switch is at 0
    ({"forward.delay.delays[0]": -0.1}, "forward.delay.delays[0]"),
    ({"forward.delay.kind": "random_walk", "forward.delay.value": 0.3}, "forward.delay.value"),
    ({"forward.delay.sigma": -0.01}, "forward.delay.sigma"),
    ({"forward.delay.kind": "trace"}, "forward.delay.trace"),  # empty
    ({"forward.delay.trace": [0.1, -0.1]}, "forward.delay.trace[1]"),
    ({"forward.delay.alpha": 0.0}, "forward.delay.alpha"),
    ({"forward.delay.kind": "pareto", "forward.delay.low": 0.0}, "forward.delay.low"),
    ({"forward.delay.smoothing": -1.0}, "forward.delay.smoothing"),
    ({"forward.delay.kind": "transport", "forward.delay.value": 0.01}, "forward.delay.value"),
    ({"forward.delay.kind": "transport", "forward.delay.smoothing": 0.1},
     "forward.delay.smoothing"),  # below high − low: packets could overtake
    ({"forward.loss.p": 1.5}, "forward.loss.p"),
    ({"forward.loss.p_bad_to_good": -0.1}, "forward.loss.p_bad_to_good"),
    ({"feedback.loss.loss_bad": NAN}, "feedback.loss.loss_bad"),
    ({"feedback.loss.kind": "burst"}, "feedback.loss.kind"),
    ({"feedback.duplicate": -0.1}, "feedback.duplicate"),
    ({"gains.k_f": 0.0}, "gains.k_f"),
    ({"gains.k_p": -1.0}, "gains.k_p"),
    ({"gains.k_v": INF}, "gains.k_v"),
    ({"smc.phi": -0.01}, "smc.phi"),
    ({"smc.k_s": -1.2}, "smc.k_s"),
    ({"smc.enabled": 1}, "smc.enabled"),
    ({"ieaob_s.q[5]": -1e-10}, "ieaob_s.q[5]"),
    ({"ieaob_m.q": [1e-7] * 5}, "ieaob_m.q"),
    ({"ieaob_v.r": 0.0}, "ieaob_v.r"),
    ({"ieaob_m.p0[0]": 0.0}, "ieaob_m.p0[0]"),
    ({"ieaob_s.x0": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}, "ieaob_s.x0[2]"),  # M̂ below m_min
    ({"ieaob_s.x0": [0.0, 0.0, 5e-3]}, "ieaob_s.x0"),
    ({"ieaob_v.x0": [0.0, NAN, 4e-3, -1.2e-3, 0.8e-3, 0.0]}, "ieaob_v.x0[1]"),
    ({"ieaob_m.eps": 0.0}, "ieaob_m.eps"),
    ({"ieaob_m.cusum_threshold": 0.0}, "ieaob_m.cusum_threshold"),
    ({"ieaob_s.jump_var_t": -1.0}, "ieaob_s.jump_var_t"),
    ({"ieaob_m.refractory": -1}, "ieaob_m.refractory"),
    ({"ieaob_m.refractory": 2.0}, "ieaob_m.refractory"),
    ({"delay_observer.order": 0}, "delay_observer.order"),
    ({"delay_observer.order": 11}, "delay_observer.order"),
    ({"delay_observer.order": 3}, "delay_observer.q"),  # q still has 3 = order values
    ({"delay_observer.p0": [1e-2, 1e-2]}, "delay_observer.p0"),
    ({"delay_observer.p0[1]": 0.0}, "delay_observer.p0[1]"),
    ({"delay_observer.q[0]": -1e-10}, "delay_observer.q[0]"),
    ({"delay_observer.tau0": 0.0}, "delay_observer.tau0"),
    ({"delay_observer.tau0": 0.6}, "delay_observer.tau0"),
    ({"delay_observer.tau_min": 0.6}, "delay_observer.tau_min"),  # not < tau_max
    ({"delay_observer.tau_min": 0.0}, "delay_observer.tau_min"),
    ({"delay_observer.r": -1e-6}, "delay_observer.r"),
    ({"delay_observer.bank_size": 2}, "delay_observer.bank_size"),
    ({"delay_observer.bank_window": 1e-4}, "delay_observer.bank_window"),  # < dt
    ({"delay_observer.detect_window": 0.0}, "delay_observer.detect_window"),
    ({"delay_observer.holdoff": -0.03}, "delay_observer.holdoff"),
    ({"vim.forgetting": 0.0}, "vim.forgetting"),
    ({"vim.forgetting": 1.01}, "vim.forgetting"),
    ({"vim.p0": 0.0}, "vim.p0"),
    ({"vim.k_max": -1.0}, "vim.k_max"),
    ({"vim.max_catchup": 0}, "vim.max_catchup"),
    ({"vim.substeps": 0}, "vim.substeps"),
    ({"vim.substeps": 1001}, "vim.substeps"),
    ({"vim.max_catchup": 2**32}, "vim.max_catchup"),
    ({"ieaob_s.refractory": 2**32}, "ieaob_s.refractory"),
    ({"vim.contact_threshold": NAN}, "vim.contact_threshold"),
    # the soft limits and where the devices start (docs/faults.md)
    ({"safety.q_limit": 0.0}, "safety.q_limit"),
    ({"safety.q_limit": 4.0}, "safety.q_limit"),  # beyond q_range = π
    ({"safety.q_limit": NAN}, "safety.q_limit"),
    ({"slave_device.q0": 1.5}, "slave_device.q0"),
    ({"master_device.q0": -1.01}, "master_device.q0"),
    ({"master_device.qd0": 15.0}, "master_device.qd0"),  # 15²·5e-3/(2·0.5) = 1.125
    ({"master_device.q0": 0.5, "master_device.qd0": 11.0}, "master_device.qd0"),
    ({"slave_device.q0": 0.9, "wall.position": 0.2}, "slave_device.q0"),  # pressed in
    ({"safety.damping": 1.5e-3}, "safety.damping"),  # not > -v_v = 1.5e-3
    ({"slave_device.v_v": -0.02}, "safety.damping"),
    ({"wall.k_e": 6e5}, "wall.k_e"),  # k h²/m = 6e5·1e-8/5e-3 = 1.2
    ({"wall.b_e": 60.0}, "wall.b_e"),
    ({"operator.k_h": 6e5}, "operator.k_h"),
    ({"operator.b_h": 60.0}, "operator.b_h"),
]  # fmt: skip


@pytest.mark.parametrize(("changes", "field"), BAD, ids=[f for _, f in BAD])
def test_bad_setting_names_its_field(changes: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError) as e:
        Scenario().replace(**changes)
    assert e.value.field == field
    assert isinstance(e.value, ValueError)
    assert field in str(e.value)


@pytest.mark.parametrize(("changes", "field"), BAD, ids=[f for _, f in BAD])
def test_validate_catches_what_was_set_directly(changes: dict[str, Any], field: str) -> None:
    # the same refusals from validate() on a scenario changed by attribute, and from_dict
    s = Scenario()
    d = s.to_dict()
    for key, value in changes.items():
        *path, last = key.split(".")
        obj: Any = s
        sub: Any = d
        for p in path:
            obj, sub = getattr(obj, p), sub[p]
        name, _, index = last.partition("[")
        if index:
            getattr(obj, name)[int(index[:-1])] = value
            sub[name][int(index[:-1])] = value
        else:
            setattr(obj, name, value)
            sub[name] = value
    with pytest.raises(ConfigError) as e:
        s.validate()
    assert e.value.field == field
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict(d)
    assert e.value.field == field


def test_validate_wants_part_instances() -> None:
    s = Scenario()
    s.wall = {"k_e": 1.0}  # type: ignore[assignment]
    with pytest.raises(ConfigError) as e:
        s.validate()
    assert e.value.field == "wall"


def test_value_text_of_the_error() -> None:
    with pytest.raises(ConfigError) as e:
        Scenario().replace(**{"wall.k_e": -1.5})
    assert e.value.value == "-1.5"
    assert str(e.value) == "invalid setting wall.k_e = -1.5: must be finite and >= 0"


def test_settings_that_are_valid_at_the_edges() -> None:
    Scenario().replace(
        **{
            "slave_device.v_v": 1.5e-3,  # a physical (positive) viscous coefficient
            "wall.k_e": 0.0,
            "forward.delay.low": 0.2,  # low == high
            "forward.loss.p": 1.0,
            "delay_observer.tau0": 0.01,  # == tau_min, as the paper's
            "delay_observer.order": 1,
            "delay_observer.q": [0.0, 0.0],
            "delay_observer.p0": [1.0, 1.0],
            "vim.forgetting": 1.0,
            "smc.enabled": False,
            "controller": "direct",
            "seed": 2**63 - 1,
            "duration": 1e-3,
            "feedback.delay.kind": "trace",
            "feedback.delay.trace": [0.05],  # the last value holds past the end
            "forward.delay.kind": "piecewise",
            "forward.delay.times": [0.0, 0.5],
            "forward.delay.delays": [0.1, 0.0],
            "operator.intent.times[0]": -1.0,  # the intent may start before the run
            "master_device.torque_limit": INF,  # no limit
        }
    )


# --- dicts and TOML ---------------------------------------------------------------------


def _field_tree(cls: Any) -> dict[str, Any]:
    hints = {f.name: f for f in dataclasses.fields(cls)}
    out: dict[str, Any] = {}
    for name in hints:
        default = getattr(cls(), name)
        out[name] = _field_tree(type(default)) if dataclasses.is_dataclass(default) else None
    return out


def _key_tree(d: dict[str, Any]) -> dict[str, Any]:
    return {k: _key_tree(v) if isinstance(v, dict) else None for k, v in d.items()}


def test_to_dict_is_plain_builtins_with_the_field_names() -> None:
    s = scenarios.paper()
    d = s.to_dict()
    assert _key_tree(d) == _field_tree(Scenario)
    assert d["wall"] == {"position": 0.25, "k_e": 1.0, "b_e": 0.005}
    assert d["ieaob_s"]["x0"] is None
    assert json.loads(json.dumps(d)) == d  # builtins only
    s2 = Scenario(wall=Wall(k_e=1))  # an int where a float belongs
    assert type(s2.to_dict()["wall"]["k_e"]) is float
    assert type(s2.to_dict()["seed"]) is int
    assert Scenario.from_dict(d) == s
    # a copy: changing the dict leaves the scenario alone
    d["operator"]["intent"]["times"][0] = 99.0
    assert s.operator.intent.times[0] == 0.0


def test_from_dict_defaults_and_unknown_keys() -> None:
    assert Scenario.from_dict({}) == Scenario()
    assert Scenario.from_dict({"wall": {"k_e": 2.0}, "seed": 5}) == Scenario(
        seed=5, wall=Wall(k_e=2.0)
    )
    with pytest.raises(ConfigError, match="stiffness") as e:
        Scenario.from_dict({"wall": {"k_e": 1.0, "stiffness": 2.0}})
    assert e.value.field == "wall.stiffness"
    with pytest.raises(ConfigError, match="colour, flavour") as e:
        Scenario.from_dict({"colour": 1, "flavour": 2})
    assert e.value.field == "colour"
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict({"forward": {"delay": {"kind": "uniform", "mean": 0.1}}})
    assert e.value.field == "forward.delay.mean"
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict({"wall": 1.0})
    assert e.value.field == "wall"


@pytest.mark.parametrize("s", [Scenario(), scenarios.paper(), scenarios.paper_tuned()])
def test_toml_round_trip_exact(s: Scenario) -> None:
    text = s.to_toml()
    assert Scenario.from_toml(text) == s
    assert Scenario.from_toml(text).to_toml() == text
    assert "x0" not in text


def test_toml_round_trip_of_awkward_values(tmp_path: Path) -> None:
    s = Scenario().replace(
        **{
            "name": "a-Name_with.dots",
            "wall.k_e": 0.1 + 0.2,
            "wall.position": -0.0,
            "master_device.v_v": -1e-300,
            "slave_device.noise_sigma": 5e-324,  # subnormal
            "slave_device.m": 1e16,
            "slave_device.torque_limit": INF,
            "ieaob_s.x0": [0.0, 0.0, 4e-3, -1.2e-3, 0.8e-3, 0.0],
            "forward.delay.kind": "trace",
            "forward.delay.trace": [0.04 + 1e-3 * (k % 160) for k in range(18_000)],
            "operator.intent.kind": "sine",
        }
    )
    text = s.to_toml()
    back = Scenario.from_toml(text)
    assert back == s
    assert math.copysign(1.0, back.wall.position) == -1.0
    assert back.wall.k_e == 0.30000000000000004
    path = s.save(tmp_path / "s.toml")
    assert Scenario.load(path) == s


def test_toml_strings_escape_awkward_text() -> None:
    # The name, the one free-text setting, is a slug now; the writer still escapes any text.
    awkward = 'a "quoted"\\ name\twith\nnewlines, é, \x7f and \x01'
    assert _parse_toml(f"x = {_toml_string(awkward)}\n") == {"x": awkward}


def test_from_toml_refuses_bad_text() -> None:
    with pytest.raises(ConfigError, match="TOML"):
        Scenario.from_toml("wall = [1, 2")
    with pytest.raises(ConfigError) as e:
        Scenario.from_toml("[wall]\nk_e = -1.0\n")
    assert e.value.field == "wall.k_e"
    # integers are accepted where floats belong, as in hand-written files
    assert Scenario.from_toml("duration = 4\n[wall]\nk_e = 2\n").wall.k_e == 2.0


finite = st.floats(allow_nan=False, allow_infinity=False)


@given(
    # within what the validation accepts: a wall the integrator resolves at every dt drawn,
    # the slave (at 0) never starting pressed into it harder than its motor pushes, a
    # viscous term the safe states' damping (0.01) outweighs
    k_e=st.floats(min_value=0.0, max_value=1e3),
    position=st.floats(min_value=-5e-4, allow_nan=False, allow_infinity=False),
    v_v=st.floats(min_value=-5e-3, allow_nan=False, allow_infinity=False),
    dt=st.floats(min_value=1e-6, max_value=1e-2),
    seed=st.integers(min_value=0, max_value=2**63 - 1),
    positions=st.lists(finite, min_size=14, max_size=14),
    name=st.from_regex(NAME_PATTERN, fullmatch=True).filter(lambda n: ".." not in n),
)
def test_toml_round_trip_property(
    k_e: float, position: float, v_v: float, dt: float, seed: int, positions: list[float],
    name: str,
) -> None:  # fmt: skip
    s = Scenario().replace(
        **{
            "name": name,
            "wall.k_e": k_e,
            "wall.position": position,
            "slave_device.v_v": v_v,
            "dt": dt,
            "seed": seed,
            "operator.intent.positions": positions,
        }
    )
    assert Scenario.from_toml(s.to_toml()) == s


# --- replace ----------------------------------------------------------------------------


def test_replace_dotted_and_indexed() -> None:
    s = Scenario()
    r = s.replace(**{"wall.k_e": 3.0, "seed": 4, "ieaob_s.q[5]": 1e-10, "forward.delay.low": 0.05})
    assert (r.wall.k_e, r.seed, r.ieaob_s.q[5], r.forward.delay.low) == (3.0, 4, 1e-10, 0.05)
    assert s == Scenario()  # the original is untouched
    assert r.ieaob_m.q[5] == 1e-12  # the other observers are separate objects
    assert r.feedback.delay.low == 0.04
    # a whole part, by instance or by dict
    w = Wall(k_e=2.0)
    r2 = s.replace(wall=w)
    assert r2.wall == w and r2.wall is not w
    assert s.replace(wall={"b_e": 0.01}).wall == Wall(b_e=0.01)
    assert type(s.replace(**{"wall.k_e": 2}).wall.k_e) is float


@pytest.mark.parametrize(
    "key", ["wal.k_e", "wall.stiffness", "wall.k_e.x", "seed.x", "ieaob_s.q[6]", "wall.k_e[0]",
            "ieaob_s.r[0]", "wall[0].k_e", ""],
)  # fmt: skip
def test_replace_refuses_unknown_paths(key: str) -> None:
    with pytest.raises(ConfigError) as e:
        Scenario().replace(**{key: 1.0})
    assert e.value.field == key


# --- the comparison controllers' settings ------------------------------------------------


def test_toml_round_trip_of_baseline_settings(tmp_path: Path) -> None:
    s = Scenario(controller="a3").replace(
        **{
            "a2.g_d": 40.0,
            "a2.j_f": 0.0123,
            "a2.gain_dimension": "torque",
            "a2.cdob": False,
            "a3.k_v": 20.0,
            "a3.lambda_": 7.5,
            "a3.centres": [[0.1 * (i - j) + 1e-17 * i for j in range(7)] for i in range(5)],
            "a3.centres[2]": [-0.15000000000000002, 1 / 3, -0.0, 0.0, 5e-324, 1e300, 2],
            "wave.b": 0.2,
            "wave.rate_window": 0,
            "wave.energy_limit": False,
            "wave.observer.bandwidth": 61.7,
            "tdpa.passivity_control": False,
            "tdpa.drift_gain": 0.0,
            "tdpa.observer.eps": 3e-4,
        }
    )
    assert s.a3.centres[2][6] == 2.0 and type(s.a3.centres[2][6]) is float
    text = s.to_toml()
    assert "[wave.observer]" in text and "[tdpa.observer]" in text
    back = Scenario.from_toml(text)
    assert back == s
    assert [[math.copysign(1.0, c) for c in row] for row in back.a3.centres] == [
        [math.copysign(1.0, c) for c in row] for row in s.a3.centres
    ]  # -0.0 keeps its sign
    assert back.to_dict() == s.to_dict()
    assert Scenario.load(s.save(tmp_path / "b.toml")) == s
    # j_f = None is omitted and reads back as None
    s2 = s.replace(**{"a2.j_f": None})
    assert "j_f" not in s2.to_toml() and Scenario.from_toml(s2.to_toml()) == s2


def test_baseline_parts_in_dict_and_defaults() -> None:
    d = Scenario().to_dict()
    assert d["a2"]["j_f"] is None and d["a2"]["gain_dimension"] == "acceleration"
    assert len(d["a3"]["centres"]) == 5 and all(len(r) == 7 for r in d["a3"]["centres"])
    assert d["wave"]["observer"] == {"bandwidth": 80.0, "eps": 1e-3}
    assert d["tdpa"] == {
        "passivity_control": True,
        "drift_gain": 1.0,
        "observer": {"bandwidth": 80.0, "eps": 1e-3},
    }
    assert Scenario.from_dict({"a3": {"centres": d["a3"]["centres"]}}) == Scenario()
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict({"a3": {"centres": [[0.0] * 7] * 5 + [[1.0, "x"]]}})
    assert e.value.field == "a3.centres[5][1]"
    # the drift gain is checked against the tick
    with pytest.raises(ConfigError) as e:
        Scenario(dt=0.01).replace(**{"tdpa.drift_gain": 200.0})
    assert e.value.field == "tdpa.drift_gain"
