"""The Cramér–Rao bound on the observers' parameters (teleop_asp.identifiability,
docs/identifiability.md): the recursion against known answers, the bound on short runs of
A1, the command."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

import teleop_asp as ta
from teleop_asp import identifiability as idf
from teleop_asp.errors import InputError
from teleop_asp.reference import ieaob as ri
from teleop_asp.reference.kalman import joseph_update


def _linear_model(seed: int, n: int = 4, T: int = 60):
    """A random linear time-varying model with a constant last state (no process noise on
    it, as the parameters), a scalar reading and a few ticks without one."""
    rng = np.random.default_rng(seed)
    Phi = np.eye(n) + 0.2 * rng.standard_normal((T - 1, n, n))
    Phi[:, -1, :] = 0.0
    Phi[:, -1, -1] = 1.0
    B = rng.standard_normal((T - 1, n, n - 1)) * 0.3
    B[:, -1, :] = 0.0
    Qd = B @ np.swapaxes(B, 1, 2)
    A = rng.standard_normal((n, n))
    P0 = A @ A.T + np.eye(n)
    P0[-1, :-1] = P0[:-1, -1] = 0.0
    h = rng.standard_normal(n)
    measured = rng.random(T) > 0.2
    return P0, Phi, Qd, h, 0.3, measured


def _kalman_covariance(P0, Phi, Qd, h, r, measured, seed: int = 0):
    """The covariance of a Kalman filter run on data simulated from the model."""
    rng = np.random.default_rng(seed)
    n = P0.shape[0]
    x_true = np.linalg.cholesky(P0) @ rng.standard_normal(n)
    x, P = np.zeros(n), P0.copy()
    H, R = h[None, :], np.array([[r]])
    for k in range(measured.shape[0]):
        if measured[k]:
            y = h @ x_true + math.sqrt(r) * rng.standard_normal()
            x, P, _ = joseph_update(x, P, np.array([y - h @ x]), H, R)
        if k < measured.shape[0] - 1:
            w = np.linalg.cholesky(Qd[k] + 1e-300 * np.eye(n)) @ rng.standard_normal(n)
            x_true = Phi[k] @ x_true + w
            x, P = Phi[k] @ x, Phi[k] @ P @ Phi[k].T + Qd[k]
    return P


def test_the_bound_of_a_linear_model_is_the_kalman_filters_covariance():
    for seed in range(3):
        P0, Phi, Qd, h, r, measured = _linear_model(seed)
        bound = idf.pcrb(P0, Phi, Qd, h, r, measured)
        kf = _kalman_covariance(P0, Phi, Qd, h, r, measured, seed)
        np.testing.assert_allclose(bound, kf, rtol=1e-10, atol=1e-12 * np.abs(kf).max())


def test_the_covariance_form_is_tichavskys_information_recursion():
    # With an invertible Q: J⁺ = D22 − D21 (J + D11)⁻¹ D12, D11 = ΦᵀQ⁻¹Φ, D12 = −ΦᵀQ⁻¹,
    # D22 = Q⁻¹ + h r⁻¹ hᵀ at a reading (additive Gaussian noise, linear model).
    rng = np.random.default_rng(7)
    n, T, r = 3, 40, 0.05
    Phi = np.eye(n) + 0.3 * rng.standard_normal((T - 1, n, n))
    B = rng.standard_normal((T - 1, n, n))
    Qd = B @ np.swapaxes(B, 1, 2) + 0.1 * np.eye(n)
    P0 = np.diag([1.0, 2.0, 0.5])
    h = np.array([1.0, -0.5, 0.2])
    measured = rng.random(T) > 0.3
    J = np.linalg.inv(P0)
    if measured[0]:
        J = J + np.outer(h, h) / r
    for k in range(T - 1):
        Qi = np.linalg.inv(Qd[k])
        D11 = Phi[k].T @ Qi @ Phi[k]
        D12 = -Phi[k].T @ Qi
        D22 = Qi + (np.outer(h, h) / r if measured[k + 1] else 0.0)
        J = D22 - D12.T @ np.linalg.solve(J + D11, D12)
    np.testing.assert_allclose(idf.pcrb(P0, Phi, Qd, h, r, measured), np.linalg.inv(J),
                               rtol=1e-9)  # fmt: skip


def test_the_kalman_filter_attains_the_bound_in_a_monte_carlo():
    # A constant-velocity target and a constant bias (a "parameter"): the filter is
    # efficient, so its mean squared error over many runs is the bound.
    rng = np.random.default_rng(3)
    T, runs, dt, r = 50, 4000, 0.1, 0.04
    F = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    Q = np.diag([0.0, 0.01, 0.0])
    P0 = np.diag([1.0, 0.5, 0.3])
    h = np.array([1.0, 0.3, 1.0])
    Phi, Qd = np.tile(F, (T - 1, 1, 1)), np.tile(Q, (T - 1, 1, 1))
    measured = np.ones(T, dtype=bool)
    bound = idf.pcrb(P0, Phi, Qd, h, r, measured)
    x = np.sqrt(np.diag(P0)) * rng.standard_normal((runs, 3))
    xh, P = np.zeros((runs, 3)), P0.copy()
    for k in range(T):
        y = x @ h + math.sqrt(r) * rng.standard_normal(runs)
        K = P @ h / (h @ P @ h + r)
        xh = xh + np.outer(y - xh @ h, K)
        P = (np.eye(3) - np.outer(K, h)) @ P
        if k < T - 1:
            x = x @ F.T + np.sqrt(np.diag(Q)) * rng.standard_normal((runs, 3))
            xh, P = xh @ F.T, F @ P @ F.T + Q
    mse = np.mean((xh - x) ** 2, axis=0)
    # 4000 runs: the sample variance is within ~3·√(2/4000) = 7 % of the truth.
    np.testing.assert_allclose(mse, np.diag(bound), rtol=0.08)


def test_a_held_reading_is_the_limit_of_an_unbounded_unmodelled_input():
    P0, Phi, Qd, h, r, measured = _linear_model(1)
    T, n = measured.shape[0], P0.shape[0]
    g = np.zeros((T, n))
    g[:, 0] = 1.0
    g[:, 1] = 0.5
    held = np.zeros(T, dtype=bool)
    held[10:30] = True
    exact = idf.pcrb(P0, Phi, Qd, h, r, measured, held, g)
    # The same input with a large finite variance, entering just before each held reading.
    Qbig = Qd.copy()
    c = g @ h
    for k in np.flatnonzero(held & measured):
        Qbig[k - 1] += np.outer(g[k], g[k]) * (1e7 * r / c[k] ** 2)
    finite = idf.pcrb(P0, Phi, Qbig, h, r, measured)
    np.testing.assert_allclose(exact, finite, rtol=1e-5, atol=1e-9 * np.abs(exact).max())
    # The state the input does not move (the constant one) learns nothing from held ones.
    only_held = idf.pcrb(P0, Phi, Qd, h, r, measured & held, held, g)
    assert only_held[-1, -1] == pytest.approx(P0[-1, -1], rel=1e-12)


def test_a_parameter_the_readings_do_not_see_is_unidentifiable():
    P0, Phi, Qd, h, r, measured = _linear_model(2)
    P0[-2, :] = P0[:, -2] = 0.0
    P0[-2, -2] = 1.0
    # Two constant states; the first enters nothing: unidentifiable, its bound its prior.
    for M in (Phi, Qd):
        M[:, -2, :] = 0.0
        M[:, :, -2] = 0.0
    Phi[:, -2, -2] = 1.0
    h[-2] = 0.0
    P = idf.pcrb(P0, Phi, Qd, h, r, measured)
    info, sd = idf.data_information(P[-2:, -2:], P0[-2:, -2:])
    assert sd[0] == math.inf and math.isfinite(sd[1]) and sd[1] > 0
    assert P[-2, -2] == pytest.approx(1.0, rel=1e-12)
    assert np.all(np.isfinite(info)) and info[0, 0] == 0.0


def test_the_tick_transition_is_the_observers_own_propagation():
    rng = np.random.default_rng(5)
    x = np.array([[0.1, 0.3, 5e-3, -1.5e-3, 1e-3, 0.02],
                  [0.0, 2e-4, 5e-3, -1.5e-3, 1e-3, 0.0],
                  [0.2, 1e-4, 4e-5, 1e-3, 2e-3, 0.1]])  # fmt: skip
    u = np.array([0.05, -0.01, 0.2])
    qc = np.diag([1e-14, 1e-10, 0.0, 0.0, 0.0, 1e-10]) / 1e-3
    Phi, Qd = idf.tick_transitions(x, u, 1e-3, -1.0, 1e-3, qc)
    assert ri.rk4_substeps(x[2], u[2], 1e-3, -1.0, 1e-3) > 1  # a stiff tick is split
    for k in range(3):
        A = rng.standard_normal((6, 6))
        P = A @ A.T * 1e-6
        _, P_ref = ri.ieaob_predict(x[k], P, u[k], 1e-3, qc, -1.0, 1e-3)
        P_here = Phi[k] @ P @ Phi[k].T + Qd[k]
        np.testing.assert_allclose(P_here, P_ref, rtol=1e-9, atol=1e-12 * np.abs(P_ref).max())


def _short(duration: float = 2.0, **changes):
    return ta.scenarios.paper_tuned(0).replace(duration=duration, **changes)


def _finite_or_inf(b: idf.Bound) -> bool:
    arrays = (b.truth, b.estimate, b.estimate_sd, b.prior_sd, b.bound_sd, b.data_sd,
              b.free_sd, b.ungated_sd, b.information, b.z, b.z_free)  # fmt: skip
    return not any(np.any(np.isnan(a)) for a in arrays)


def test_a_short_run_end_to_end_for_both_observers():
    run = ta.Teleop(_short()).run()
    for side in idf.SIDES:
        b = idf.crb(run, side)
        assert _finite_or_inf(b)
        assert np.all((b.bound_sd > 0) & (b.bound_sd <= b.prior_sd * (1 + 1e-12)))
        assert np.all(b.bound_sd >= b.ungated_sd * (1 - 1e-9))
        assert 0 < b.admitted <= b.readings
        assert b.duration == pytest.approx(2.0)
        rows = b.rows()
        assert [r["parameter"] for r in rows] == list(idf.PARAMETERS)
    # The VIM's readings are the packets it took in, fewer than the slave's ticks.
    slave, vim = idf.crb(run, "slave"), idf.crb(run, "vim")
    assert vim.readings == run.counters["feedback_delivered"] < slave.readings == len(run)
    assert np.all(np.isfinite(vim.bound_sd)) and np.all(vim.bound_sd < vim.prior_sd)
    # A scenario is run first.
    b = idf.crb(_short(1.0), "slave")
    assert b.duration == pytest.approx(1.0)


def test_the_bound_shrinks_with_longer_and_richer_motion():
    far = {"wall.position": 5.0}  # free motion throughout
    one = idf.crb(_short(1.0, **far), "slave")
    two = idf.crb(_short(2.0, **far), "slave")
    assert np.all(two.bound_sd < one.bound_sd)
    sine = {"operator.intent": {"kind": "sine", "period": 1.0}, **far}
    small = idf.crb(_short(1.5, **{**sine, "operator.intent.amplitude": 0.05}), "slave")
    large = idf.crb(_short(1.5, **{**sine, "operator.intent.amplitude": 0.3}), "slave")
    # A wider motion (faster, harder accelerations) tells more about M and v_v; the
    # Coulomb term is a sign, which it does not make clearer.
    assert np.all(large.bound_sd[:2] < 0.5 * small.bound_sd[:2])


def test_an_observer_that_never_learns_reports_unidentifiable():
    run = ta.Teleop(_short(**{"ieaob_s.learn_gate": 0.0, "ieaob_v.learn_gate": 0.0})).run()
    for side in idf.SIDES:
        b = idf.crb(run, side)
        assert b.admitted == 0
        assert np.all(b.data_sd == math.inf) and not np.any(b.identifiable)
        np.testing.assert_allclose(b.bound_sd, b.prior_sd, rtol=1e-9)
        assert _finite_or_inf(b)


def test_bad_input_is_refused_with_typed_errors():
    run = ta.Teleop(_short(0.5)).run()
    with pytest.raises(InputError) as e:
        idf.crb(run, "master")
    assert e.value.field == "side"
    with pytest.raises(InputError) as e:
        idf.crb(run, "slave", q=[1.0, 2.0])
    assert e.value.field == "q"
    with pytest.raises(InputError) as e:
        idf.crb(run, "slave", r=-1.0)
    assert e.value.field == "r"
    with pytest.raises(InputError) as e:
        idf.crb(ta.Teleop(_short(0.5, controller="direct")).run(), "slave")
    assert e.value.field == "controller"
    with pytest.raises(InputError):
        idf.crb("paper_tuned", "slave")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        idf.pcrb(np.eye(2), np.zeros((3, 2, 2)), np.zeros((3, 2, 2)), [1.0, 0.0], 1.0,
                 np.ones(5, dtype=bool))  # fmt: skip
    with pytest.raises(InputError):
        idf.tick_transitions(np.zeros((2, 6)), [0.0, 0.0], 1e-3, -1.0, 1e-3, np.eye(6))


def test_the_command_writes_the_table(tmp_path, capsys):
    rows = idf.identifiability_table(_short(1.0), seeds=[0, 1])
    assert len(rows) == 2 * len(idf.SIDES) * len(idf.PARAMETERS)
    md, path = idf.write_table(rows, tmp_path, "short")
    with path.open() as f:
        read = list(csv.DictReader(f))
    assert len(read) == len(rows)
    assert {r["side"] for r in read} == set(idf.SIDES)
    assert all(float(r["bound_sd"]) > 0 for r in read)
    text = md.read_text()
    assert "| slave | `v_v` |" in text and "nan" not in text.lower()
    # The module's command line, with a one-seed run of a short scenario from a file.
    toml = tmp_path / "short.toml"
    _short(0.5).save(toml)
    out = tmp_path / "out"
    assert idf.main([str(toml), "--seeds", "1", "--out", str(out)]) == 0
    assert (out / "identifiability.md").is_file() and (out / "identifiability.csv").is_file()
    assert "Identifiability" in capsys.readouterr().out
    assert idf.main(["no_such_scenario", "--out", str(out)]) == 2
