"""Run and the metrics (docs/metrics.md) on synthetic arrays with known answers."""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import teleop_asp
from teleop_asp import ConfigError, Device, InputError, Run, Scenario, Teleop
from teleop_asp import metrics as tm
from teleop_asp.run import ARRAYS

DT = 1e-3
DURATION = 4.0
D = 55  # forward delay of the synthetic run, ticks
F_SLOW = 0.2  # Hz

Arrays = dict[str, np.ndarray]


def scenario(**changes: object) -> Scenario:
    return Scenario(duration=DURATION, dt=DT).replace(**changes)


def delayed(x: np.ndarray, d: int) -> np.ndarray:
    """x[k − d], 0 before the start."""
    y = np.zeros_like(x)
    y[d:] = x[:-d] if d else x
    return y


def synthetic(s: Scenario) -> Arrays:
    """Every array of a run of ``s``: a perfect one.

    The master swings slowly across the wall; the slave is the master exactly ``D`` ticks
    late, with ``t1_eff = D·dt`` from the first packet on; the environment torque is the
    operator torque ``D`` ticks late; every estimate equals the truth; the delay observer
    holds the effective round trip.
    """
    n = s.n_ticks
    t = np.arange(n) * s.dt
    w = 2 * np.pi * F_SLOW
    a: Arrays = {name: np.zeros(n) for name in ARRAYS}
    a["t"] = t
    a["q_m"] = 0.15 + 0.15 * np.sin(w * t)
    a["q_intent"] = a["q_m"].copy()
    a["qd_m"] = 0.15 * w * np.cos(w * t)
    a["q_s"] = delayed(a["q_m"], D)
    a["qd_s"] = delayed(a["qd_m"], D)
    a["t_h"] = 0.1 * np.sin(w * t + 0.3)
    a["contact"] = (a["q_s"] > s.wall.position).astype(np.float64)
    a["t_e"] = delayed(a["t_h"], D) * a["contact"]
    for side in ("m", "s"):
        a[f"q_{side}_meas"] = a[f"q_{side}"]
        a[f"q_{side}_hat"] = a[f"q_{side}"]
        a[f"qd_{side}_hat"] = a[f"qd_{side}"]
    a["qd_hat_v"] = a["qd_s"]
    a["t_h_hat"], a["t_e_hat"] = a["t_h"].copy(), a["t_e"].copy()
    a["t1_true"] = np.full(n, D * s.dt)
    a["t2_true"] = np.full(n, D * s.dt)
    a["t1_eff"] = np.where(np.arange(n) >= D, D * s.dt, np.nan)
    a["t2_eff"] = a["t1_eff"].copy()
    a["rtt_eff"] = np.where(np.arange(n) >= 2 * D, 2 * D * s.dt, np.nan)
    a["tau_hat"] = np.full(n, 2 * D * s.dt)
    for obs, dev in (("m", s.master_device), ("s", s.slave_device), ("v", s.slave_device)):
        a[f"m_hat_{obs}"] = np.full(n, dev.m)
        a[f"vv_hat_{obs}"] = np.full(n, dev.v_v)
        a[f"vc_hat_{obs}"] = np.full(n, dev.v_c)
        a[f"qdd_hat_{obs}"] = np.cos(w * t)
    a["t_m"] = 0.01 * np.sin(w * t)
    a["t_s"] = 0.02 * np.sin(w * t)
    return a


@pytest.fixture
def s() -> Scenario:
    return scenario()


@pytest.fixture
def arrays(s: Scenario) -> Arrays:
    return synthetic(s)


def metrics_of(s: Scenario, a: Arrays, **kw: float) -> dict[str, object]:
    return Run(s, a, {}).metrics(**kw)


# --- alignment and tracking -------------------------------------------------------------


def test_the_synthetic_run_is_perfect(s: Scenario, arrays: Arrays) -> None:
    m = metrics_of(s, arrays)
    for key in ("pos_rmse", "pos_rmse_free", "pos_rmse_contact", "force_rmse_contact",
                "force_rmse_contact_rel", "t_h_est_rmse", "t_e_est_rmse", "tau_bias",
                "tau_abs_err_mean"):  # fmt: skip
        assert m[key] == 0.0, key
    for key in ("master_param_rel_err", "slave_param_rel_err", "vim_param_rel_err"):
        assert m[key] == {"M": 0.0, "v_v": 0.0, "v_c": 0.0}
    assert m["stable"] is True and m["finite"] is True
    assert 0.1 < float(np.mean(arrays["contact"])) < 0.5  # both regimes are scored


def test_delayed_by_age() -> None:
    x = np.arange(10.0)
    age = np.array([np.nan, 0.0, 1e-3, 2e-3, 2e-3, 0.0055, np.nan, 9e-3, -1e-3, 20e-3])
    y, ok = tm.delayed_by_age(x, age, 1e-3)
    assert ok.tolist() == [False, True, True, True, True, False, False, False, False, False]
    # tick 5 is 6 ticks old (round 5.5 to even): 5 − 6 < 0
    np.testing.assert_array_equal(y[ok], [1.0, 1.0, 1.0, 2.0])
    assert np.all(np.isnan(y[~ok]))


@given(d=st.integers(min_value=0, max_value=300), start=st.integers(min_value=0, max_value=400))
def test_alignment_undoes_any_constant_delay(d: int, start: int) -> None:
    rng = np.random.default_rng(d)
    x = rng.standard_normal(1000)
    age = np.where(np.arange(1000) >= start, d * 1e-3, np.nan)
    y, ok = tm.delayed_by_age(x, age, 1e-3)
    k = np.flatnonzero(ok)
    assert k.tolist() == list(range(max(d, start), 1000))
    np.testing.assert_array_equal(y[k], x[k - d])


def test_alignment_follows_a_varying_delay(s: Scenario, arrays: Arrays) -> None:
    # the forward age jumps between 40 and 100 ticks; the slave follows what it holds
    n = s.n_ticks
    ages = np.where((np.arange(n) // 500) % 2 == 0, 40, 100)
    ages[:120] = -1  # nothing held yet
    src = np.arange(n) - ages
    q_s = arrays["q_m"][np.clip(src, 0, None)]
    q_s[:120] = 123.0  # garbage where undefined: must be left out
    arrays["q_s"] = q_s
    arrays["t1_eff"] = np.where(ages >= 0, ages * DT, np.nan)
    assert metrics_of(s, arrays)["pos_rmse"] == 0.0
    # scored against the sampled delay instead of the held one, it is not zero
    arrays["t1_eff"] = np.full(n, D * DT)
    assert metrics_of(s, arrays)["pos_rmse"] > 1e-3


def test_known_position_errors(s: Scenario, arrays: Arrays) -> None:
    c = arrays["contact"] > 0.5
    arrays["q_s"] = arrays["q_s"] + 0.02 * c  # off by 20 mrad in contact only
    m = metrics_of(s, arrays)
    ok = np.arange(s.n_ticks) >= D
    frac = np.count_nonzero(c & ok) / np.count_nonzero(ok)
    assert m["pos_rmse_free"] == 0.0
    assert m["pos_rmse_contact"] == pytest.approx(0.02, rel=1e-12)
    assert m["pos_rmse"] == pytest.approx(0.02 * math.sqrt(frac), rel=1e-12)
    arrays["q_s"] = arrays["q_s"] - 0.02 * c - 0.01
    assert metrics_of(s, arrays)["pos_rmse"] == pytest.approx(0.01, rel=1e-12)


def test_known_force_errors(s: Scenario, arrays: Arrays) -> None:
    c = arrays["contact"] > 0.5
    te = arrays["t_e"].copy()
    arrays["t_e"] = te + 0.003 * c  # the slave feels 3 mN·m more than was sent
    arrays["t_e_hat"] = arrays["t_e"].copy()
    m = metrics_of(s, arrays)
    assert m["force_rmse_contact"] == pytest.approx(0.003, rel=1e-9)
    te_rms = math.sqrt(np.mean(np.square(arrays["t_e"][c])))
    assert m["force_rmse_contact_rel"] == pytest.approx(0.003 / te_rms, rel=1e-9)
    # off contact, the force error is not scored
    arrays["t_e"] = te + 0.5 * ~c
    arrays["t_e_hat"] = arrays["t_e"].copy()
    assert metrics_of(s, arrays)["force_rmse_contact"] == 0.0


def test_no_contact_gives_nan(s: Scenario, arrays: Arrays) -> None:
    arrays["contact"][:] = 0.0
    m = metrics_of(s, arrays)
    assert math.isnan(m["pos_rmse_contact"])
    assert math.isnan(m["force_rmse_contact"]) and math.isnan(m["force_rmse_contact_rel"])
    assert m["pos_rmse_free"] == m["pos_rmse"] == 0.0


def test_estimate_errors(s: Scenario, arrays: Arrays) -> None:
    arrays["t_h_hat"] = arrays["t_h"] + 0.003
    half = np.arange(s.n_ticks) % 2 == 0
    arrays["t_e_hat"] = arrays["t_e"] - 0.002 * half
    m = metrics_of(s, arrays)
    assert m["t_h_est_rmse"] == pytest.approx(0.003, rel=1e-9)
    assert m["t_e_est_rmse"] == pytest.approx(0.002 / math.sqrt(2.0), rel=1e-9)


# --- delay ------------------------------------------------------------------------------


def test_tau_bias(s: Scenario, arrays: Arrays) -> None:
    n = s.n_ticks
    arrays["tau_hat"] = arrays["rtt_eff"] + 0.004
    arrays["tau_hat"][: n // 2] = 0.3  # the first half is not scored
    m = metrics_of(s, arrays)
    assert m["tau_bias"] == pytest.approx(0.004, abs=1e-15)
    assert m["tau_abs_err_mean"] == pytest.approx(0.004, abs=1e-15)
    # errors of both signs: no bias, the same mean absolute error
    arrays["tau_hat"] = arrays["rtt_eff"] + np.where(np.arange(n) % 2 == 0, 0.004, -0.004)
    m = metrics_of(s, arrays)
    assert m["tau_bias"] == pytest.approx(0.0, abs=1e-15)
    assert m["tau_abs_err_mean"] == pytest.approx(0.004, abs=1e-15)


def test_tau_errors_only_where_an_echo_is_held(s: Scenario, arrays: Arrays) -> None:
    n = s.n_ticks
    rtt = np.full(n, 0.1)
    rtt[n // 2 : 3 * n // 4] = np.nan  # a gap: those ticks are left out
    arrays["rtt_eff"] = rtt
    arrays["tau_hat"] = np.where(np.isnan(rtt), 5.0, 0.1 - 0.002)
    m = metrics_of(s, arrays)
    assert m["tau_bias"] == pytest.approx(-0.002, abs=1e-15)
    arrays["rtt_eff"] = np.full(n, np.nan)  # never an echo
    m = metrics_of(s, arrays)
    assert math.isnan(m["tau_bias"]) and math.isnan(m["tau_abs_err_mean"])
    assert m["finite"] is True  # NaN by design there


# --- parameters, effort, chattering -----------------------------------------------------


def test_parameter_errors_against_each_side() -> None:
    # binary-exact values, so the relative errors are exact
    # (the safe states' damping must exceed the slave's negative viscous term)
    s = scenario(slave_device=Device(m=0.25, v_v=-0.5, v_c=0.125), **{"safety.damping": 0.75})
    a = synthetic(s)
    a["m_hat_s"][-1] = 0.3125  # +25 %
    a["vv_hat_s"][-1] = -0.25  # -50 %
    a["vc_hat_s"][:] = 0.0  # -100 %, but only the last tick counts for the others
    a["m_hat_v"][:-1] = 1.0
    m = metrics_of(s, a)
    assert m["slave_param_rel_err"] == {"M": 0.25, "v_v": 0.5, "v_c": 1.0}
    assert m["vim_param_rel_err"] == {"M": 0.0, "v_v": 0.0, "v_c": 0.0}  # against the slave
    assert m["master_param_rel_err"] == {"M": 0.0, "v_v": 0.0, "v_c": 0.0}
    assert math.isnan(tm.param_rel_err([1.0], [1.0], [1.0], Device(v_c=0.0))["v_c"])


def test_effort_and_chattering(s: Scenario, arrays: Arrays) -> None:
    n = s.n_ticks
    arrays["t_m"] = np.full(n, 0.5)
    arrays["t_s"] = np.where(np.arange(n) % 2 == 0, 0.0, 0.1)  # toggles every tick
    m = metrics_of(s, arrays)
    assert m["effort_m"] == pytest.approx(0.25 * DURATION, rel=1e-12)
    assert m["effort_s"] == pytest.approx(0.01 * (n // 2) * DT, rel=1e-12)
    assert m["effort"] == pytest.approx(m["effort_m"] + m["effort_s"], rel=1e-15)
    assert m["chattering_m"] == 0.0
    assert m["chattering_s"] == pytest.approx(0.1 * (n - 1) / DURATION, rel=1e-12)
    arrays["t_m"] = np.linspace(0.0, 1.0, n)  # a ramp: total variation 1 N·m
    m = metrics_of(s, arrays)
    assert m["chattering_m"] == pytest.approx(1.0 / DURATION, rel=1e-12)
    assert m["chattering"] == pytest.approx(m["chattering_m"] + m["chattering_s"], rel=1e-15)


# --- the benchmark's scores (issue 13) ----------------------------------------------------


def test_saturation_counts_either_motor_at_its_limit(s: Scenario, arrays: Arrays) -> None:
    n = s.n_ticks  # 4000 ticks; both torque limits 0.5 N·m
    k = np.arange(n)
    arrays["t_m_cmd"] = np.where(k < 400, 0.5, 0.4999)  # 10 %: exactly at the limit counts
    arrays["t_s_cmd"] = np.where((k >= 200) & (k < 800), -0.7, 0.0)  # 15 %, 5 % overlapping
    m = metrics_of(s, arrays)
    assert m["saturation"] == pytest.approx(800 / n, abs=0)  # ticks 0..799
    assert m["admissible"] is True  # 0.2 <= MAX_SATURATION
    arrays["t_s_cmd"][800] = np.nan  # a command that is not finite is saturated
    m = metrics_of(s, arrays)
    assert m["saturation"] == pytest.approx(801 / n, abs=0)
    assert m["stable"] is False and m["admissible"] is False  # and not finite either
    arrays["t_s_cmd"][800] = 0.0
    arrays["t_m_cmd"][800] = 0.6
    m = metrics_of(s, arrays)
    assert m["saturation"] > tm.MAX_SATURATION and m["stable"] is True
    assert m["admissible"] is False and m["benchmark_score"] == math.inf
    # without a torque limit nothing saturates
    unlimited = s.replace(**{"master_device.torque_limit": math.inf,
                             "slave_device.torque_limit": math.inf})  # fmt: skip
    assert metrics_of(unlimited, arrays)["saturation"] == 0.0


def test_drag_is_the_operator_torque_in_free_motion(s: Scenario, arrays: Arrays) -> None:
    free = (arrays["contact"] < 0.5) & (np.arange(s.n_ticks) >= D)  # pos_rmse_free's ticks
    arrays["t_h"] = np.where(free, 0.004, 0.3)  # 4 mN·m in free motion, much more in contact
    arrays["t_e"] = delayed(arrays["t_h"], D) * arrays["contact"]
    m = metrics_of(s, arrays)
    assert m["drag_free"] == pytest.approx(0.004, rel=1e-12)
    assert m["force_rmse_contact"] == 0.0 and m["pos_rmse_free"] == 0.0
    assert m["benchmark_score"] == pytest.approx(0.4, rel=1e-12)  # 4 mN·m / 10 mN·m


def test_the_benchmark_score_adds_the_three_scaled_terms(s: Scenario, arrays: Arrays) -> None:
    c = arrays["contact"] > 0.5
    arrays["q_s"] = arrays["q_s"] + 0.005 * ~c  # 5 mrad off in free motion
    arrays["t_e"] = arrays["t_e"] + 0.02 * c  # 20 mN·m off in contact
    arrays["t_e_hat"] = arrays["t_e"].copy()
    m = metrics_of(s, arrays)
    assert m["pos_rmse_free"] == pytest.approx(0.005, rel=1e-9)
    assert m["force_rmse_contact"] == pytest.approx(0.02, rel=1e-9)
    want = 0.5 + 2.0 + m["drag_free"] / 0.01
    assert m["benchmark_score"] == pytest.approx(want, rel=1e-12)
    assert tm.benchmark_score(m) == m["benchmark_score"]
    # a term that is NaN (no contact: no force score) gives inf, never a partial sum
    assert tm.benchmark_score({**m, "force_rmse_contact": math.nan}) == math.inf
    assert tm.benchmark_score({**m, "admissible": False}) == math.inf


def test_the_ticks_after_a_fault_are_scored(s: Scenario, arrays: Arrays) -> None:
    n, k_f = s.n_ticks, 2500
    arrays["t1_eff"][k_f:] = np.nan  # the system holds the devices: no packet age logged
    arrays["q_s"][k_f:] = arrays["q_s"][k_f]  # the slave held where it stopped
    ok = np.arange(n) >= D
    e = arrays["q_s"] - delayed(arrays["q_m"], D)  # aligned by the last age, D ticks
    whole = math.sqrt(np.mean(np.square(e[ok])))
    assert whole > 0.01
    faulted = Run(s, arrays, {"fault_tick": float(k_f)}).metrics()
    assert faulted["pos_rmse"] == pytest.approx(whole, rel=1e-12)
    # a run without the fault counter leaves the undefined ticks out, as before
    assert metrics_of(s, arrays)["pos_rmse"] == 0.0
    np.testing.assert_array_equal(
        tm.held_age(arrays["t1_eff"], k_f)[k_f:], np.full(n - k_f, D * DT)
    )
    np.testing.assert_array_equal(tm.held_age(arrays["t1_eff"], -1), arrays["t1_eff"])


def test_a_faulted_run_is_scored_over_its_whole_length() -> None:
    run = Teleop(teleop_asp.scenarios.paper(0)).run()
    k_f = int(run.counters["fault_tick"])
    assert 0 < k_f < len(run) // 4  # the printed settings stop early (docs/scenarios.md)
    m = run.metrics()
    t1 = tm.held_age(run.t1_eff, k_f)
    _, defined = tm.delayed_by_age(run.q_m, t1, run.scenario.dt)
    assert np.count_nonzero(defined) > 0.99 * len(run)
    assert m["admissible"] is False and m["benchmark_score"] == math.inf


# --- stability --------------------------------------------------------------------------


def test_slow_motion_is_stable_a_5hz_oscillation_is_not(s: Scenario, arrays: Arrays) -> None:
    m = metrics_of(s, arrays)
    assert m["stable"] is True
    assert m["osc_rms"] < 1e-3  # 0.2 Hz passes the 0.2 s average almost untouched
    assert m["max_abs_q"] == pytest.approx(0.3, rel=1e-6)
    t = arrays["t"]
    wobble = 0.05 * np.sin(2 * np.pi * 5.0 * t)
    arrays["q_m"] = arrays["q_m"] + wobble
    arrays["q_s"] = arrays["q_s"] + delayed(wobble, D)
    m = metrics_of(s, arrays)
    assert m["osc_rms"] == pytest.approx(0.05 / math.sqrt(2.0), rel=0.02)
    assert m["stable"] is False and m["finite"] is True
    assert metrics_of(s, arrays, osc_threshold=0.05)["stable"] is True


def test_oscillation_in_the_first_half_only_is_forgiven(s: Scenario, arrays: Arrays) -> None:
    n = s.n_ticks
    t = arrays["t"]
    wobble = 0.05 * np.sin(2 * np.pi * 5.0 * t) * (np.arange(n) < n // 2 - 200)
    arrays["q_s"] = arrays["q_s"] + wobble
    assert metrics_of(s, arrays)["stable"] is True


def test_divergence_and_non_finite_values(s: Scenario, arrays: Arrays) -> None:
    a = {k: v.copy() for k, v in arrays.items()}
    a["q_s"][-1] = 2.0
    m = metrics_of(s, a)
    assert m["max_abs_q"] == 2.0 and m["stable"] is False
    assert m["excursion"] == pytest.approx(2.0 - 0.3, rel=1e-6)
    # A swing just inside the intent's range ± 0.2 rad is allowed, just outside is not.
    a = {k: v.copy() for k, v in arrays.items()}
    a["q_m"][len(a["q_m"]) // 3] = -0.19
    assert metrics_of(s, a)["stable"] is True
    a["q_m"][len(a["q_m"]) // 3] = -0.21
    assert metrics_of(s, a)["stable"] is False
    a["q_m"][7] = np.nan
    assert math.isnan(metrics_of(s, a)["excursion"])
    a = {k: v.copy() for k, v in arrays.items()}
    a["t_s"][100] = np.nan
    m = metrics_of(s, a)
    assert m["finite"] is False and m["stable"] is False
    a = {k: v.copy() for k, v in arrays.items()}
    a["t1_true"][::7] = np.nan  # lost packets: NaN by design
    assert metrics_of(s, a)["stable"] is True
    a["t2_eff"][5] = np.inf  # but never infinite
    assert metrics_of(s, a)["finite"] is False


def test_a_diverged_run_scores_without_warnings(s: Scenario, arrays: Arrays) -> None:
    # filterwarnings = error: an overflow or inf − inf inside the scores would fail here
    arrays["q_s"][2000:] = np.inf
    arrays["q_m"][3000:] = 1e200
    arrays["t_s"][2500:] = -np.inf
    arrays["m_hat_s"][1000:] = 0.0
    m = metrics_of(s, arrays)
    assert m["stable"] is False and m["finite"] is False
    assert m["max_abs_q"] == np.inf
    assert math.isnan(m["pe_min_eig_by_observer"]["s"])
    assert math.isnan(m["pos_rmse"]) or m["pos_rmse"] == np.inf


def test_oscillation_rms_by_hand() -> None:
    # a square wave of ±1 with a period of 2 ticks about a window of 2h + 1 = 3 ticks:
    # mean over (-1, 1, -1) is -1/3, the residual ±4/3
    q = np.tile([1.0, -1.0], 50)
    assert tm.oscillation_rms(q, dt=1.0, window=2.0) == pytest.approx(4.0 / 3.0, rel=1e-12)
    assert math.isnan(tm.oscillation_rms(np.zeros(5), dt=1e-3))  # shorter than a window


# --- persistence of excitation ------------------------------------------------------------


def excite(a: Arrays, obs: str, m_hat: float, column_zero: bool = False) -> None:
    """A 4-tick pattern whose Gram is known in closed form (M̂ = ``m_hat``).

    With ``v = (1, 3, −1, −3)`` (so ``tanh(v/ε) = sgn v`` exactly) and ``a = (1, −1, 1, −1)``,
    four ticks sum to ``FᵀF = M̂⁻² [[4, 0, 0, 0], [0, 20, 8, 0], [0, 8, 4, 0], [0, 0, 0, 4]]``,
    whose smallest eigenvalue is ``M̂⁻² (12 − 8√2)``; a 1 s window holds 250 patterns.
    """
    n = a["t"].shape[0]
    v = np.resize([1.0, 3.0, -1.0, -3.0], n)
    acc = np.resize([1.0, -1.0, 1.0, -1.0], n)
    vel = {"m": "qd_m_hat", "s": "qd_s_hat", "v": "qd_hat_v"}[obs]
    a[vel] = v
    a[f"qdd_hat_{obs}"] = 0.0 * acc if column_zero else acc
    a[f"m_hat_{obs}"] = np.full(n, m_hat)


def test_pe_min_eig_by_hand(s: Scenario, arrays: Arrays) -> None:
    excite(arrays, "m", 0.5)
    excite(arrays, "s", 1.0)
    excite(arrays, "v", 1.0)
    m = metrics_of(s, arrays)
    lam = 0.25 * (12.0 - 8.0 * math.sqrt(2.0))  # = 3 − 2√2: 250 patterns × dt
    by = m["pe_min_eig_by_observer"]
    assert by["m"] == pytest.approx(4.0 * lam, rel=1e-9)  # 1/M̂² = 4
    assert by["s"] == pytest.approx(lam, rel=1e-9)
    assert by["v"] == pytest.approx(lam, rel=1e-9)
    assert m["pe_min_eig"] == pytest.approx(3.0 - 2.0 * math.sqrt(2.0), rel=1e-9)
    # half the window, half the Gram
    half = metrics_of(s, arrays, pe_window=0.5)
    assert half["pe_min_eig"] == pytest.approx(lam / 2.0, rel=1e-9)


def test_pe_min_eig_vanishes_without_excitation(s: Scenario, arrays: Arrays) -> None:
    excite(arrays, "m", 1.0)
    excite(arrays, "s", 1.0, column_zero=True)  # no acceleration: M cannot be identified
    excite(arrays, "v", 1.0)
    m = metrics_of(s, arrays)
    assert abs(m["pe_min_eig_by_observer"]["s"]) < 1e-12
    assert m["pe_min_eig"] == m["pe_min_eig_by_observer"]["s"]
    assert m["pe_min_eig_by_observer"]["m"] > 0.1


def test_windowed_gram_of_constant_rows() -> None:
    # constant rows: G = W·dt·FᵀF in every window, rank one, smallest eigenvalue 0
    f = np.array([1.0, 2.0, 3.0, 4.0])
    F = np.tile(f, (4000, 1))
    G = tm.windowed_gram(F, dt=1e-3, window=1.0, hop=0.1)
    assert G.shape == (31, 4, 4)  # starts 0, 0.1, ..., 3.0 s: full windows only
    np.testing.assert_allclose(G, np.broadcast_to(np.outer(f, f), G.shape), rtol=1e-12)
    eig = np.linalg.eigvalsh(G)
    np.testing.assert_allclose(eig[:, -1], 30.0, rtol=1e-12)  # |f|² · W·dt
    assert np.all(np.abs(eig[:, :3]) < 1e-10)
    # and the cumulative sum agrees with a direct sum on a random run
    rng = np.random.default_rng(0)
    R = rng.standard_normal((2500, 4))
    G = tm.windowed_gram(R, dt=1e-3, window=0.7, hop=0.3)
    for j, g in enumerate(G):
        w = R[300 * j : 300 * j + 700]
        np.testing.assert_allclose(g, w.T @ w * 1e-3, rtol=1e-10, atol=1e-12)
    assert G.shape[0] == 7
    assert tm.windowed_gram(R[:10], dt=1e-3, window=1.0, hop=0.1).shape == (0, 4, 4)


@pytest.mark.parametrize(("n", "window", "hop"), [(2500, 0.7, 0.3), (2000, 1.0, 0.1),
                                                  (1000, 1.0, 0.1), (1999, 0.333, 0.001)])
def test_windowed_gram_is_as_accurate_as_a_direct_sum(n: int, window: float, hop: float) -> None:
    # a burst of huge rows at the start (a diverged M̂) must not swamp the later windows,
    # as it would in one cumulative sum over the whole run
    rng = np.random.default_rng(n)
    R = rng.standard_normal((n, 4))
    R[:50] *= 1e9
    G = tm.windowed_gram(R, dt=1e-3, window=window, hop=hop)
    w, h = round(window / 1e-3), round(hop / 1e-3)
    assert G.shape[0] == (n - w) // h + 1
    for j, g in enumerate(G):
        rows = R[h * j : h * j + w]
        direct = rows.T @ rows * 1e-3
        np.testing.assert_allclose(g, direct, rtol=1e-11, atol=1e-12 * np.abs(direct).max())
        if h * j >= 50:  # clear of the burst: the smallest eigenvalue too
            lo = np.linalg.eigvalsh(direct)[0]
            assert np.linalg.eigvalsh(g)[0] == pytest.approx(lo, rel=1e-9)


def test_pe_rows_and_short_runs() -> None:
    F = tm.regressor_rows([2.0], [4.0], [-1.0], eps=1e-3, sign=-1.0)
    np.testing.assert_array_equal(F, [[-2.0, 0.5, 0.5, -0.5]])
    assert math.isnan(tm.pe_min_eig([1.0] * 10, [1.0] * 10, [1.0] * 10, 1e-3, 1.0, 1e-3))
    with pytest.raises(InputError) as e:
        tm.windowed_gram(np.zeros((10, 4)), dt=1e-3, window=1.0, hop=1e-4)
    assert e.value.field == "pe_hop"


# --- Run: construction, access, files, figures ------------------------------------------


def test_run_access(s: Scenario, arrays: Arrays) -> None:
    run = Run(s, arrays, {"lost_forward": 3, "detections_s": 1})
    assert len(run) == s.n_ticks
    assert run.names == list(ARRAYS)
    assert run.q_s is arrays["q_s"]  # float64 already: not copied
    assert run["q_s"] is run.q_s and run.t is arrays["t"]
    assert "q_s" in run and "q_x" not in run
    assert run.counters == {"lost_forward": 3, "detections_s": 1}
    assert run.scenario == s
    assert "q_s" in dir(run)
    with pytest.raises(AttributeError, match="q_x"):
        _ = run.q_x
    with pytest.raises(KeyError):
        _ = run["q_x"]
    assert repr(run).startswith("<Run 'custom': 4000 ticks")
    m = run.metrics()
    assert m["counters"] == run.counters and m["counters"] is not run.counters
    # integers and lists become float64 arrays
    r2 = Run(s, {"t": [0, 1, 2], "x": np.array([1, 2, 3], dtype=np.int32)})
    assert r2.x.dtype == np.float64 and r2.counters == {}


@pytest.mark.parametrize(
    ("arrays", "field"),
    [
        ({"t": np.zeros(5), "q_s": np.zeros(4)}, "q_s"),
        ({"t": np.zeros(5), "q_s": np.zeros((5, 1))}, "q_s"),
        ({"q_s": np.zeros(5)}, "t"),
        ({"t": np.zeros(5), "_q": np.zeros(5)}, "_q"),
        ({"t": np.zeros(5), "q s": np.zeros(5)}, "q s"),
        ({"t": np.zeros(5), "file": np.zeros(5)}, "file"),
        ({"t": np.zeros(5), "q": ["a", "b", "c", "d", "e"]}, "q"),
    ],
)
def test_run_refuses_bad_arrays(arrays: Arrays, field: str) -> None:
    with pytest.raises(InputError) as e:
        Run(Scenario(), arrays, {})
    assert e.value.field == field


def test_run_needs_a_valid_scenario(arrays: Arrays) -> None:
    bad = scenario()
    bad.wall.k_e = -1.0
    with pytest.raises(ConfigError):
        Run(bad, arrays, {})
    with pytest.raises(InputError):
        Run({"wall": {}}, arrays, {})  # type: ignore[arg-type]


def test_metrics_name_a_missing_array(s: Scenario, arrays: Arrays) -> None:
    del arrays["tau_hat"]
    with pytest.raises(InputError) as e:
        Run(s, arrays, {}).metrics()
    assert e.value.field == "tau_hat"
    with pytest.raises(InputError) as e:
        Run(s, synthetic(s), {}).metrics(pe_window=0.0)
    assert e.value.field == "pe_window"


def test_save_load_round_trip_bit_exact(tmp_path: Path, arrays: Arrays) -> None:
    s = scenario(**{"wall.k_e": 0.1 + 0.2, "seed": 12, "ieaob_s.x0": [0, 0, 4e-3, 0, 0, 0]})
    rng = np.random.default_rng(1)
    arrays["q_s"] = rng.standard_normal(s.n_ticks) * 1e-300  # tiny, and subnormal
    arrays["t_e"][3] = -0.0
    counters = {"lost_forward": 17, "tau_mean": 0.1 + 0.2, "reacquisitions": 0}
    run = Run(s, arrays, counters)
    path = run.save(tmp_path / "run.npz")
    assert path == tmp_path / "run.npz" and path.is_file()
    back = teleop_asp.load(path)
    assert back.names == run.names
    for name in run.names:
        assert back[name].dtype == np.float64
        assert back[name].tobytes() == run[name].tobytes(), name
    assert back.scenario == s
    assert back.counters == counters and type(back.counters["lost_forward"]) is int
    with zipfile.ZipFile(path) as z:
        assert "__version__.npy" in z.namelist()
    with np.load(path) as raw:
        assert str(raw["__version__"][()]) == teleop_asp.__version__
        assert json.loads(str(raw["__counters__"][()])) == counters
    assert back.fault is None
    # a run the controllers stopped early keeps why
    faulted = Run(s, arrays, counters, fault="link silent for 0.5 s at tick 1200")
    back = teleop_asp.load(faulted.save(tmp_path / "faulted.npz"))
    assert back.fault == faulted.fault
    assert back.metrics()["fault"] == faulted.fault
    # a name without .npz is written as given
    assert run.save(tmp_path / "run.bin") == tmp_path / "run.bin"
    assert teleop_asp.load(tmp_path / "run.bin").scenario == s


def test_load_refuses_what_is_not_a_run(tmp_path: Path, arrays: Arrays) -> None:
    s = scenario()
    cases: dict[str, object] = {}
    (tmp_path / "text.npz").write_text("hello")
    (tmp_path / "empty.npz").write_bytes(b"")
    np.save(tmp_path / "one.npy", np.zeros(3))
    np.savez(tmp_path / "plain.npz", t=np.zeros(3))
    np.savez(tmp_path / "badtoml.npz", t=np.zeros(3), __scenario__=np.array("[wall"),
             __counters__=np.array("{}"), __version__=np.array("0"))  # fmt: skip
    np.savez(tmp_path / "badcount.npz", t=np.zeros(3), __scenario__=np.array(s.to_toml()),
             __counters__=np.array("[1, 2]"), __version__=np.array("0"))  # fmt: skip
    np.savez(tmp_path / "notext.npz", t=np.zeros(3), __scenario__=np.zeros(2),
             __counters__=np.array("{}"), __version__=np.array("0"))  # fmt: skip
    good = Run(s, arrays, {}).save(tmp_path / "good.npz")
    (tmp_path / "cut.npz").write_bytes(good.read_bytes()[:1000])
    for name in ("text.npz", "empty.npz", "one.npy", "plain.npz", "badtoml.npz",
                 "badcount.npz", "notext.npz", "cut.npz"):  # fmt: skip
        with pytest.raises(InputError) as e:
            teleop_asp.load(tmp_path / name)
        assert e.value.field == "path", name
        cases[name] = e.value
    assert "__scenario__" in str(cases["plain.npz"])
    with pytest.raises(FileNotFoundError):
        teleop_asp.load(tmp_path / "missing.npz")


def test_plot_writes_the_four_figures(tmp_path: Path, s: Scenario, arrays: Arrays) -> None:
    pytest.importorskip("matplotlib")
    paths = Run(s, arrays, {}).plot(tmp_path / "figs", dpi=60)
    names = ["fig4_position_force.png", "fig5_parameters.png", "fig6_vim_parameters.png",
             "delay.png"]  # fmt: skip
    assert [p.name for p in paths] == names
    for p in paths:
        assert p.parent == tmp_path / "figs"
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 5_000


def test_plot_marks_a_stop_and_takes_a_name(tmp_path: Path, s: Scenario, arrays: Arrays) -> None:
    pytest.importorskip("matplotlib")
    plain = Run(s, arrays, {}).plot(tmp_path / "plain", dpi=60)[0]
    stopped = Run(s, arrays, {"fault_tick": 2000.0}).plot(
        tmp_path / "stopped", dpi=60, fig4_name="fig7_a2.png"
    )
    assert stopped[0].name == "fig7_a2.png" and stopped[0].parent == tmp_path / "stopped"
    # the stop is drawn: the figure differs from the same run without one
    assert stopped[0].read_bytes() != plain.read_bytes()


def test_plot_names_a_missing_array(tmp_path: Path, s: Scenario, arrays: Arrays) -> None:
    del arrays["t_fb"]
    with pytest.raises(InputError) as e:
        Run(s, arrays, {}).plot(tmp_path)
    assert e.value.field == "t_fb"


def test_teleop_validates_and_copies() -> None:
    s = scenario()
    tele = Teleop(s)
    assert tele.scenario == s and tele.scenario is not s
    s.wall.k_e = 5.0
    assert tele.scenario.wall.k_e == 1.0
    bad = scenario()
    bad.dt = 0.0
    with pytest.raises(ConfigError) as e:
        Teleop(bad)
    assert e.value.field == "dt"


def test_a1_only_arrays_may_be_nan_for_a_comparison_controller(
    s: Scenario, arrays: Arrays
) -> None:
    a = {k: v.copy() for k, v in arrays.items()}
    a["m_hat_s"][:] = np.nan
    a["tau_hat"][:] = np.nan
    assert metrics_of(s, a)["finite"] is False
    assert metrics_of(s.replace(controller="a2"), a)["finite"] is True
    a["q_s"][10] = np.nan  # but never the plant's own signals
    assert metrics_of(s.replace(controller="a2"), a)["finite"] is False
