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
    assert main(["analyse", str(short), "--seeds", "1", "--out", str(tmp_path / "o")]) == 0
    rows = read_csv(tmp_path / "o" / "energy.csv")
    assert len(rows) == 14 * 2  # 14 settings (as the Pareto search's), two plants, one seed
    assert (tmp_path / "o" / "energy.md").read_text().count("\n") == 2 + 2 + 28
