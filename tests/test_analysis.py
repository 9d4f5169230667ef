"""The analyses (teleop_asp.analysis) on cases with known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from teleop_asp import InputError, Teleop, scenarios
from teleop_asp.analysis import PASSIVITY_TOLERANCE, energy

T = np.linspace(0.0, 6.0, 6001)


def _run(t_h: np.ndarray, q_m: np.ndarray, t_e: np.ndarray | None = None,
         q_s: np.ndarray | None = None) -> dict[str, np.ndarray]:  # fmt: skip
    zero = np.zeros_like(T)
    return {"t_h": t_h, "q_m": q_m, "t_e": zero if t_e is None else t_e,
            "q_s": zero if q_s is None else q_s}  # fmt: skip


def test_a_spring_stores_exactly_what_it_received() -> None:
    k, q = 2.0, 0.3 * np.sin(2.0 * np.pi * 0.7 * T)
    e = energy(_run(k * q, q))  # the operator pushes on a spring: ½ k q², never below 0
    np.testing.assert_allclose(e["delivered"], 0.5 * k * q**2, rtol=0, atol=1e-15)
    assert e["min"] == pytest.approx(0.0, abs=1e-15) and e["passive"]
    # a wall is a spring the slave presses: T_e = k·q_s, the wall's power is −T_e q̇_s
    e = energy(_run(np.zeros_like(T), np.zeros_like(T), k * q, q))
    np.testing.assert_allclose(e["environment"], -0.5 * k * q**2, rtol=0, atol=1e-15)
    assert not e["passive"]  # the slave did work on the wall: energy left the teleoperator


def test_a_damper_only_absorbs_and_an_active_one_gives_back() -> None:
    b, w = 0.05, 2.0 * np.pi * 1.3
    q, qd = 0.2 * np.sin(w * T), 0.2 * w * np.cos(w * T)
    exact = b * 0.04 * w**2 * (T / 2 + np.sin(2 * w * T) / (4 * w))  # ∫ b q̇² dt
    e = energy(_run(b * qd, q))
    np.testing.assert_allclose(e["delivered"], exact, rtol=2e-5, atol=1e-12)
    assert np.all(np.diff(e["delivered"]) >= 0) and e["passive"]
    e = energy(_run(-b * qd, q))  # negative damping, the paper's v_v < 0: active
    assert e["min"] == pytest.approx(-exact[-1], rel=2e-5) and not e["passive"]
    assert e["min"] < -PASSIVITY_TOLERANCE


def test_the_audit_of_a_run_and_its_bad_input() -> None:
    r = Teleop(scenarios.paper_tuned().replace(duration=2.0)).run()
    e = energy(r)
    n = len(r["t"])
    assert e["delivered"].shape == (n,) and e["delivered"][0] == 0.0
    assert np.all(np.isfinite(e["delivered"]))
    np.testing.assert_allclose(e["delivered"], e["operator"] + e["environment"], rtol=0,
                               atol=1e-15)  # fmt: skip
    assert e["min"] == e["delivered"].min()
    with pytest.raises(InputError) as err:
        energy({"t_h": T, "q_m": T, "t_e": T})
    assert err.value.field == "q_s"
    with pytest.raises(InputError):
        energy({"t_h": T, "q_m": T[:-1], "t_e": T, "q_s": T})
    bad = T.copy()
    bad[3] = np.nan
    with pytest.raises(InputError) as err:
        energy({"t_h": bad, "q_m": T, "t_e": T, "q_s": T})
    assert err.value.field == "t_h"


def test_the_audit_runs_each_setting_on_both_plants() -> None:
    from teleop_asp.analysis import DAMPED_PLANT, energy_audit, energy_table

    base = scenarios.paper_tuned().replace(duration=1.0)
    rows = energy_audit(["wave"], seeds=[0, 1], base=base)
    assert [(r["settings"], r["plant"], r["seed"]) for r in rows] == [
        (w, p, s) for w in ("printed", "tuned") for p in ("printed", "damped") for s in (0, 1)]
    assert DAMPED_PLANT["slave_device.v_v"] > 0 > base.slave_device.v_v
    for r in rows:
        assert r["min"] <= 0.0 <= r["passive"] <= 1.0 and np.isfinite(r["final"])
        assert r["passive"] == float(r["min"] >= -PASSIVITY_TOLERANCE)
    text = energy_table(rows)
    assert text.count("\n") == 1 + 4 and "| wave | tuned | damped |" in text
    with pytest.raises(InputError):
        energy_audit(["wave"], seeds=[0], base=base, plants=["rubber"])


def test_the_analyse_command_writes_the_audit(tmp_path: Path) -> None:
    from teleop_asp.benchmark import read_csv
    from teleop_asp.cli import main

    short = scenarios.paper_tuned().replace(duration=0.5).save(tmp_path / "short.toml")
    out = tmp_path / "o"
    assert main(["analyse", str(short), "--seeds", "1", "--transparency-seeds", "1",
                 "--out", str(out)]) == 0  # fmt: skip
    rows = read_csv(out / "energy.csv")
    assert len(rows) == 14 * 2  # 14 settings (as the Pareto search's), two plants, one seed
    assert (out / "energy.md").read_text().count("\n") == 2 + 2 + 28
    z = read_csv(out / "transparency.csv")
    keys = {(r["controller"], r["settings"], r["condition"]) for r in z}
    assert len(keys) == 14 * 2 and all(np.isfinite(r["ratio_db"]) for r in z)
    assert (out / "transparency.md").read_text().count("\n") == 2 + 2 + 28
    assert (out / "transparency.png").stat().st_size > 10_000
    c = read_csv(out / "conditions.csv")
    assert len(c) == 14 * 5  # 14 settings, five conditions, one seed
    assert (out / "conditions.md").read_text().count("\n| a1 |") == 3


def test_the_multisine_lines_sit_on_the_grid_with_a_low_crest_factor() -> None:
    from teleop_asp.analysis import multisine

    freq, x = multisine(60.0, 1e-3, (0.1, 10.0), lines=24, peak=0.04, resolution=0.05)
    assert np.allclose(freq / 0.05, np.round(freq / 0.05)) and freq[0] == pytest.approx(0.1)
    assert freq[-1] == pytest.approx(10.0) and len(freq) == len(set(freq)) >= 20
    assert np.abs(x).max() == pytest.approx(0.04, rel=1e-12)
    crest = np.abs(x).max() / np.sqrt(np.mean(x**2))
    assert crest < 2.5  # 2.37; Schroeder's phases alone give 3.8 on log-spaced lines
    with pytest.raises(InputError):
        multisine(10.0, 1e-3, (10.0, 1.0))


def _derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """The exact derivative of a periodic record (whole periods), spectrally."""
    w = 2 * np.pi * np.fft.rfftfreq(x.size, dt)
    return np.fft.irfft(1j * w * np.fft.rfft(x), x.size)


@pytest.mark.parametrize("what", ["spring", "mass", "spring-damper"])
def test_the_impedance_of_a_spring_and_of_a_mass(what: str) -> None:
    from teleop_asp.analysis import impedance, multisine

    dt = 1e-3
    freq, q = multisine(60.0, dt, (0.1, 10.0), lines=16)  # three whole periods
    v = _derivative(q, dt)
    k, m, b = 2.0, 5e-3, 0.05
    w = 2 * np.pi * freq
    if what == "spring":
        force, want = k * q, k / (1j * w)
    elif what == "mass":
        force, want = m * _derivative(v, dt), 1j * w * m
    else:
        force, want = k * q + b * v, b + k / (1j * w)
    if what != "mass":  # a mass's force at 0.1 Hz is 1e-4 of its force at 10 Hz: no noise
        rng = np.random.default_rng(0)
        force = force + 1e-3 * force.std() * rng.normal(size=force.size)
    z, coh = impedance(v, force, dt, freq)
    np.testing.assert_allclose(z, want, rtol=2e-3)
    assert coh.min() > 0.99
    with pytest.raises(InputError):
        impedance(v[:1000], force[:1000], dt, freq)  # shorter than a segment


def test_transparency_of_a_run_against_the_wall() -> None:
    from teleop_asp.analysis import SEGMENT, SETTLE, transparency

    s = scenarios.paper_tuned()
    r = transparency(s, seeds=[0], duration=SETTLE + SEGMENT)
    k = len(r["freq"])
    assert r["z_t"].shape == r["z_e"].shape == r["coherence"].shape == (k,)
    assert np.all(np.isfinite(r["z_t"])) and r["stable"] == 1
    assert r["z_e"][0] == pytest.approx(s.wall.b_e + s.wall.k_e / (2j * np.pi * r["freq"][0]))
    # at 10 Hz the operator feels about the master's own inertia, jωM
    assert abs(r["z_t"][-1]) / (2 * np.pi * r["freq"][-1]) == pytest.approx(5e-3, rel=0.3)
    band = r["band_3db"]
    assert band is None or r["freq"][0] <= band[0] <= band[1] <= r["freq"][-1]


def test_the_zwidth_locates_a_known_boundary_to_half_a_step() -> None:
    from teleop_asp.analysis import zwidth

    # a known region: stable (on all 20 seeds) while K_e < 10 (1 + 20 b_e), else on none
    def evaluate(k: float, b: float) -> int:
        return 20 if k < 10.0 * (1.0 + 20.0 * b) else 0

    rows = zwidth(scenarios.paper_tuned(), k_e=(1.0, 4.0, 16.0, 64.0), b_e=(0.0, 0.05, 0.5),
                  seeds=range(20), evaluate=evaluate)  # fmt: skip
    grid = rows[:12]
    assert [(r["k_e"], r["b_e"]) for r in grid] == [(k, b) for k in (1.0, 4.0, 16.0, 64.0)
                                                   for b in (0.0, 0.05, 0.5)]  # fmt: skip
    extra = rows[12:]
    # b_e = 0: the boundary (10) lies between 4 and 16: the midpoint 8 runs, and holds
    assert {"k_e": 8.0, "b_e": 0.0} in [{"k_e": r["k_e"], "b_e": r["b_e"]} for r in extra]
    for r in rows:
        assert r["stable_fraction"] == (1.0 if r["k_e"] < 10 * (1 + 20 * r["b_e"]) else 0.0)
        assert r["lo"] <= r["stable_fraction"] <= r["hi"]
    # every refined point sits between two grid neighbours whose verdicts differ
    assert len(extra) == 4  # b=0: 4|16; b=0.05: 16|64; at K_e=16: b 0|0.05; at 64: 0.05|0.5
    with pytest.raises(InputError):
        zwidth(scenarios.paper_tuned(), k_e=(4.0, 1.0), evaluate=evaluate)


def test_the_zwidth_of_a_short_run() -> None:
    from teleop_asp.analysis import zwidth

    rows = zwidth(scenarios.paper_tuned().replace(duration=1.0), k_e=(1.0, 4.0), b_e=(0.005,),
                  seeds=[0, 1])  # fmt: skip
    assert all(r["seeds"] == 2 and 0 <= r["stable"] <= 2 for r in rows)
    assert rows[0]["stable"] == 2  # A1 holds the paper's wall


def test_a_varied_operator_is_drawn_per_seed_within_its_ranges() -> None:
    from teleop_asp.analysis import OPERATOR_RANGES, varied_operator

    base = scenarios.paper_tuned()
    draws = [varied_operator(base, seed) for seed in range(40)]
    assert varied_operator(base, 3) == draws[3] and draws[3].seed == 3  # reproducible
    op0 = base.operator
    grasp = [d.operator.k_h / op0.k_h for d in draws]
    amp = [max(d.operator.intent.positions) / max(op0.intent.positions) for d in draws]
    timing = [d.operator.intent.times[-1] / op0.intent.times[-1] for d in draws]
    for name, xs in (("grasp", grasp), ("amplitude", amp), ("timing", timing)):
        lo, hi = OPERATOR_RANGES[name]
        assert lo <= min(xs) < max(xs) <= hi, name
        assert max(xs) - min(xs) > 0.5 * (hi - lo), name  # the range is used, not a corner
    for d, g in zip(draws, grasp, strict=True):  # one factor for the hand's k_h and b_h
        assert d.operator.b_h / op0.b_h == pytest.approx(g, rel=1e-12)
    with pytest.raises(InputError):
        varied_operator(base.replace(**{"operator.intent.kind": "sine"}), 0)


def test_the_zwidth_table_reads_the_boundary_as_the_pareto_search_does() -> None:
    from teleop_asp.analysis import zwidth_table

    def row(k: float, b: float, stable: int) -> dict[str, object]:
        return {"controller": "a1", "settings": "tuned", "grasp": "firm", "k_e": k, "b_e": b,
                "stable": stable, "seeds": 20}  # fmt: skip

    rows = [row(1, 0.0, 20), row(4, 0.0, 20), row(16, 0.0, 3), row(64, 0.0, 20),  # not monotone
            row(8, 0.0, 20), row(1, 0.05, 20), row(4, 0.05, 20), row(16, 0.05, 20),
            row(64, 0.05, 20)]  # fmt: skip
    text = zwidth_table(rows)
    assert "| a1 | tuned | firm | 8 (fails at 16) | ≥ 64 |" in text  # 64 held, but past a failure
    rows = [row(1, 0.0, 19), row(1, 0.05, 20)]
    assert "| none (fails at 1) | ≥ 1 |" in zwidth_table(rows)


def test_the_zwidth_audit_of_a_short_run() -> None:
    from teleop_asp.analysis import zwidth_audit

    base = scenarios.paper_tuned().replace(duration=1.0)
    rows = zwidth_audit(["wave"], seeds=[0], base=base, settings=("tuned",), grasps=("light",))
    assert {(r["controller"], r["settings"], r["grasp"]) for r in rows} == {
        ("wave", "tuned", "light")}  # fmt: skip
    assert len(rows) >= 10 and all(r["seeds"] == 1 for r in rows)
    from teleop_asp import ConfigError

    with pytest.raises(ConfigError) as e:
        zwidth_audit(["wave"], seeds=[0], base=base, grasps=("iron",))
    assert e.value.field == "grasps"


def test_hands_off_the_operator_lets_go_and_the_setting_round_trips() -> None:
    from teleop_asp import ConfigError, Scenario

    s = scenarios.paper_tuned().replace(duration=3.0, **{"operator.release_at": 2.0})
    r = Teleop(s).run()
    t, t_h = np.asarray(r["t"]), np.asarray(r["t_h"])
    assert np.all(t_h[t >= 2.0] == 0.0) and np.abs(t_h[(t > 1.5) & (t < 2.0)]).max() > 1e-3
    assert Scenario.from_toml(s.to_toml()).operator.release_at == 2.0
    assert "release_at" not in scenarios.paper_tuned().to_toml()  # the default is left out
    with pytest.raises(ConfigError) as e:
        scenarios.paper_tuned().replace(**{"operator.release_at": -1.0})
    assert e.value.field == "operator.release_at"


def _held_age_mean(survive: np.ndarray) -> float:
    """Mean age (ticks) of the freshest packet held, one packet per tick with i.i.d.
    delays: the held packet is older than ``a`` ticks only while every packet of the last
    ``a + 1`` ticks is still in flight, so ``E[age] = Σ_a Π_{j ≤ a} P(d > j·dt)``, with
    ``survive[j] = P(d > j·dt)``."""
    return float(np.sum(np.cumprod(survive)))


@pytest.mark.parametrize("law", ["uniform", "pareto"])
def test_the_age_of_the_packet_held_under_an_iid_law_has_its_closed_form(law: str) -> None:
    # Known answer: the held packet's mean age from the law's survival function alone (the
    # paper's uniform law gives 55.5 ms, far below its 120 ms mean delay; the heavy tail
    # barely matters, since a later packet overtakes a slow one).
    from teleop_asp.analysis import DELAY_LAWS, with_delay

    d = DELAY_LAWS[law]
    j = np.arange(0, 1001) * 1e-3
    if law == "uniform":
        survive = np.clip((d["high"] - j) / (d["high"] - d["low"]), 0.0, 1.0)
    else:
        lo, hi, a = d["low"], d["high"], d["alpha"]
        x = np.clip(j, lo, hi)
        survive = ((lo / x) ** a - (lo / hi) ** a) / (1.0 - (lo / hi) ** a)
    want = _held_age_mean(survive) * 1e-3
    ages = []
    for seed in range(3):
        s = with_delay(scenarios.paper_tuned(), law).replace(seed=seed, duration=6.0)
        r = Teleop(s).run()
        assert r.scenario.forward.delay.kind == law == r.scenario.feedback.delay.kind
        ages.append(np.nanmean(r["t1_eff"][1000:]))
    assert np.mean(ages) == pytest.approx(want, rel=0.01), (np.mean(ages), want)
    assert want < 0.06  # both well below the 0.12 s mean packet delay


def test_the_conditions_audit_and_its_delays() -> None:
    from teleop_asp import ConfigError
    from teleop_asp.analysis import (
        CONDITIONS,
        conditions_audit,
        conditions_paired,
        conditions_table,
    )

    base = scenarios.paper_tuned().replace(duration=4.0)
    rows = conditions_audit(["a1", "wave"], seeds=[0, 1], base=base)
    assert len(rows) == (3 + 2) * len(CONDITIONS) * 2  # a1: printed, paper_tuned, tuned
    by = {c: [r for r in rows if r["condition"] == c and r["admissible"]] for c in CONDITIONS}
    # The channel is the seed's whatever the controller: one delay per condition and seed
    # (on the runs that were not stopped by a fault).
    for c, mine in by.items():
        assert len({(r["seed"], r["delay_held"]) for r in mine}) == 2, c
    held = {c: np.mean([r["delay_held"] for r in mine]) for c, mine in by.items()}
    packet = {c: np.mean([r["delay_packet"] for r in mine]) for c, mine in by.items()}
    # A transport delay keeps the order: what is held is as old as the delay itself (to a
    # tick of rounding); under i.i.d. laws it is far younger.
    assert held["transport"] == pytest.approx(packet["transport"], abs=1.5e-3)
    assert held["uniform"] < 0.6 * packet["uniform"]
    assert held["varied_operator"] == held["uniform"]  # the paper's delays, another hand
    rtt = np.mean([r["rtt_eff"] for r in by["transport"]])
    assert rtt == pytest.approx(2 * held["transport"], rel=0.05)
    text = conditions_table(rows)
    assert text.count("\n| a1 |") == 3 and "| transport |" in text
    assert conditions_paired(rows).count("| wave |") == len(CONDITIONS)
    with pytest.raises(ConfigError) as e:
        conditions_audit(["a1"], seeds=[0], base=base, conditions=("netem",))
    assert e.value.field == "conditions"


def test_a_passive_controller_on_a_passive_plant_renders_every_wall() -> None:
    # Known answer (Niemeyer & Slotine's wave variables): with passive devices a wave
    # teleoperator is passive at any delay, so every passive wall is stable and the Z-width
    # is unbounded; on the paper's active devices (v_v < 0) that guarantee is void, and the
    # same controller loses walls from the softest on (docs/results/zwidth.csv, light grasp:
    # 19 of 20 seeds stable at K_e = 1, 2 at 4, none at 16).
    from teleop_asp.analysis import DAMPED_PLANT, zwidth
    from teleop_asp.pareto import settings_of

    [(_, which, wave), _] = settings_of(scenarios.paper_tuned(), ["wave"])
    assert which == "printed"
    rows = zwidth(wave.replace(**DAMPED_PLANT), k_e=(1.0, 64.0, 4096.0), b_e=(0.0, 0.5),
                  seeds=[0, 1], refine=False)  # fmt: skip
    assert len(rows) == 6 and all(r["stable"] == 2 for r in rows), rows
    op = wave.operator  # the audit's light grasp: half the paper's hand
    light = {"operator.k_h": 0.5 * op.k_h, "operator.b_h": 0.5 * op.b_h}
    active = zwidth(wave.replace(**light), k_e=(16.0,), b_e=(0.0,), seeds=range(100, 104),
                    refine=False)  # fmt: skip
    assert active[0]["stable"] == 0
