"""The ablation of A1 (teleop_asp.ablation): each variant changes what it claims to change,
and nothing else."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleop_asp import InputError, Teleop, ablation, scenarios

# 4 s: free motion, then the first contact (from about 1.5 s).
SHORT = scenarios.paper_tuned(3).replace(duration=4.0)


@pytest.fixture(scope="module")
def rows_and_runs() -> tuple[list[dict[str, object]], dict[str, object]]:
    rows = ablation.ablate(SHORT, seeds=[3])
    full = Teleop(SHORT).run()
    mean_rtt = float(np.nanmean(full.rtt_eff))
    runs = {
        v: Teleop(ablation.variant(SHORT, v, mean_rtt)).run() for v in ablation.VARIANTS
    }
    return rows, {"full_run": full, "mean_rtt": mean_rtt, **runs}


def test_full_is_a1_unchanged(rows_and_runs: tuple) -> None:
    rows, r = rows_and_runs
    for name in r["full_run"].names:
        assert r["full"][name].tobytes() == r["full_run"][name].tobytes(), name
    full_row = next(x for x in rows if x["variant"] == "full")
    assert full_row["pos_rmse_free"] == r["full_run"].metrics()["pos_rmse_free"]
    assert [x["variant"] for x in rows] == list(ablation.VARIANTS)


def test_the_frozen_round_trips_are_held(rows_and_runs: tuple) -> None:
    rows, r = rows_and_runs
    low, high = ablation.nominal_round_trip(SHORT)
    assert (low, high) == pytest.approx((0.08, 0.4))  # U[0.04, 0.2] s each way
    for v, want in (("tau_frozen_mean", r["mean_rtt"]), ("tau_frozen_low", low),
                    ("tau_frozen_high", high), ("no_smc_tau_frozen_high", high)):  # fmt: skip
        tau = r[v].tau_hat
        live = np.arange(len(tau)) < (r[v].counters["fault_tick"] % (len(tau) + 1))
        assert np.all(tau[live] == want) and np.all(np.isnan(tau[~live])), v
        assert next(x for x in rows if x["variant"] == v)["tau_held"] == want
    assert 0.04 < r["mean_rtt"] < 0.2  # the freshest packet: far below the nominal mean
    # without the sliding term, a predictor fixed at the nominal largest round trip (0.4 s,
    # far above the ~0.11 s held) runs away until the soft limits stop it
    assert r["no_smc_tau_frozen_high"].fault is not None
    assert r["tau_frozen_high"].fault is None
    assert not np.all(r["full"].tau_hat == r["full"].tau_hat[-1])  # the estimate moves


def test_the_timestamp_round_trip_is_the_echos_age(rows_and_runs: tuple) -> None:
    _, r = rows_and_runs
    run = r["tau_timestamp"]
    echo = np.isfinite(run.rtt_eff)
    assert np.count_nonzero(echo) > 0.9 * len(run)
    # the age the master reads from the echo's send time is the effective round trip
    np.testing.assert_allclose(run.tau_hat[echo], run.rtt_eff[echo], rtol=0, atol=1e-12)
    assert np.all(run.tau_hat[: np.argmax(echo)] == SHORT.delay_observer.tau0)
    assert run.metrics()["tau_abs_err_mean"] < 1e-12


def test_the_parts_switched_off_are_off(rows_and_runs: tuple) -> None:
    _, r = rows_and_runs
    assert np.any(r["full"].t_sliding != 0.0) and np.all(r["no_smc"].t_sliding == 0.0)
    assert np.any(r["full"].t_ve != 0.0) and np.all(r["no_vim_env"].t_ve == 0.0)
    off = r["no_predictor"]
    np.testing.assert_array_equal(off.t_fb, off.t_e_recv)
    assert not np.array_equal(r["full"].t_fb, r["full"].t_e_recv)
    assert np.any(off.t_sliding != 0.0)  # the sliding term stays
    held = r["no_param_learning"]
    for side in ("m", "s", "v"):
        for p in ("m_hat", "vv_hat", "vc_hat"):
            col = held[f"{p}_{side}"]
            assert np.all(col == col[0]), (side, p)
            assert not np.all(r["full"][f"{p}_{side}"] == r["full"][f"{p}_{side}"][0]) or (
                side == "m"
            ), (side, p)  # the master's parameters start exact and barely move


def test_conditions_and_bad_input() -> None:
    c = ablation.conditions(SHORT)
    assert list(c) == list(ablation.CONDITIONS)
    assert c["4x stiffer wall"].wall.k_e == 4.0 * SHORT.wall.k_e
    step = c["delay step 0.03 -> 0.15 s"].forward.delay
    assert step.kind == "piecewise" and step.delays == [0.03, 0.15]
    assert ablation.nominal_round_trip(c["delay step 0.03 -> 0.15 s"]) == (0.06, 0.3)
    with pytest.raises(InputError):
        ablation.variant(SHORT, "no_everything", 0.1)
    with pytest.raises(InputError):
        ablation.ablate(SHORT, seeds=[])


def test_the_table_pairs_each_variant_with_full() -> None:
    rows = [
        {"variant": v, "seed": s, "admissible": 1, "stable": 1, "pos_rmse_free": 0.01 + d,
         "force_rmse_contact": 0.02, "drag_free": 0.005, "benchmark_score": 3.5}
        for v, d in (("full", 0.0), ("no_smc", 0.002)) for s in range(3)
    ]  # fmt: skip
    rows[-1]["benchmark_score"] = math.inf
    rows[-1]["admissible"] = 0
    text = ablation.ablation_table(rows)
    assert "| full | 3/3 | 3/3 | 10 | 20 | 5 | 3.5 |" in text
    assert "| no_smc | 2/3 | 3/3 | 12, +2 [+2, +2] |" in text
    assert "inf, +0 [+0, +0] (2 pairs) |" in text  # the inf run is left out, and said so
    for r in rows[3:]:
        r["benchmark_score"] = math.inf
    assert "| inf, n/a |" in ablation.ablation_table(rows)  # no finite pair: no difference
