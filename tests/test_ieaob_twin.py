"""Rust ``teleop_asp.Ieaob`` against its NumPy twin ``teleop_asp.reference.ieaob``.

Hypothesis draws valid settings (both sides, detector on or off) and a measurement/torque
sequence of a true joint (random parameters, PD tracking of a random reference, a force
step, noise, NaN gaps), feeds both filters the same ticks and requires ``x`` and ``P`` to
agree after every tick to 1e-9 relative, the skipped updates, the detections and the
CUSUM too, and the core's health check never to fire (it is not twinned). Entries that
are near zero are compared relative to their own scale: ``x_i`` to ``max(|x_i|, √P_ii)``
and ``P_ij`` to ``√(P_ii P_jj)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st

import teleop_asp
from ieaob_harness import twin_ieaob
from teleop_asp import ConfigError, InputError
from teleop_asp.reference import ieaob as ref
from teleop_asp.scenario import Observer

RTOL = 1e-9


def _log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


@st.composite
def settings(draw: st.DrawFn) -> dict[str, Any]:
    side = draw(st.sampled_from(["master", "slave"]))
    x0 = [
        draw(st.floats(-0.1, 0.1)),
        draw(st.floats(-0.5, 0.5)),
        draw(st.floats(3e-3, 8e-3)),
        draw(st.floats(-3e-3, 3e-3)),
        draw(st.floats(0.0, 2e-3)),
        draw(st.floats(-0.05, 0.05)),
    ]
    q = [
        draw(st.just(0.0) | _log_uniform(1e-16, 1e-10)),
        draw(_log_uniform(1e-12, 1e-8)),
        draw(_log_uniform(1e-22, 1e-12)),
        draw(_log_uniform(1e-22, 1e-12)),
        draw(_log_uniform(1e-22, 1e-12)),
        draw(_log_uniform(1e-14, 1e-6)),
    ]
    p0 = [
        draw(_log_uniform(1e-10, 1e-6)),
        draw(_log_uniform(1e-8, 1e-4)),
        draw(_log_uniform(1e-10, 1e-6)),
        draw(_log_uniform(1e-10, 1e-6)),
        draw(_log_uniform(1e-10, 1e-6)),
        draw(_log_uniform(1e-6, 1e-3)),
    ]
    return {
        "side": side,
        "dt": draw(st.sampled_from([1e-3, 5e-4, 2e-3])),
        "x0": x0,
        "q": q,
        "r": draw(_log_uniform(1e-10, 1e-6)),
        "p0": p0,
        "eps": draw(_log_uniform(1e-4, 1e-1)),
        "m_min": draw(_log_uniform(1e-6, 1e-3)),
        "detect": draw(st.booleans()),
        "cusum_drift": draw(st.floats(0.0, 1.0)),
        "cusum_threshold": draw(st.floats(1.0, 12.0)),
        "jump_var_q": draw(_log_uniform(1e-9, 1e-5)),
        "jump_var_qd": draw(_log_uniform(1e-5, 1e-1)),
        "jump_var_t": draw(_log_uniform(1e-6, 1e-3)),
        "refractory": draw(st.integers(0, 40)),
    }


@st.composite
def sequences(draw: st.DrawFn, s: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(y, u) of a true joint consistent with the settings ``s``: its initial state and
    parameters are ``x0 + √p0 · z``, ``|z| ≤ 3``; then Euler with 10 substeps, PD tracking of
    a random two-sine reference, a force step at a random tick, Gaussian noise of variance
    ``r`` and a few non-finite measurements."""
    n = draw(st.integers(1, 120))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    z = rng.uniform(-3.0, 3.0, 6)
    q, qd, m, vv, vc, te0 = np.asarray(s["x0"]) + np.sqrt(np.asarray(s["p0"])) * z
    m = max(m, 1e-3)
    vc = max(vc, 0.0)
    sign = 1.0 if s["side"] == "master" else -1.0
    t_step = draw(st.integers(0, 150))
    f_step = draw(st.floats(-0.05, 0.05))
    sigma = math.sqrt(s["r"])
    amp = rng.uniform(0.0, 0.2, 2)
    freq = rng.uniform(0.2, 3.0, 2)
    y = np.empty(n)
    u = np.empty(n)
    dt = s["dt"]
    h = dt / 10
    for k in range(n):
        t = k * dt
        r = float(np.sum(amp * np.sin(2 * np.pi * freq * t)))
        rd = float(np.sum(amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t)))
        u[k] = 2.0 * (r - q) + 0.1 * (rd - qd)
        y[k] = q + sigma * rng.standard_normal()
        te = te0 + (f_step if k >= t_step else 0.0)
        for _ in range(10):
            a = (u[k] + sign * te - vc * np.sign(qd) - vv * qd) / m
            q += h * qd
            qd += h * a
    gaps = draw(st.lists(st.integers(0, n - 1), max_size=5))
    for i in gaps:
        y[i] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    return y, u


@st.composite
def cases(draw: st.DrawFn) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray]]:
    s = draw(settings())
    return s, draw(sequences(s))


def _twin(s: dict[str, Any]) -> ref.Ieaob:
    """The twin of ``teleop_asp.Ieaob(**s)`` (the gate and contact variance off)."""
    jump = ref.Jump(
        s["cusum_drift"], s["cusum_threshold"], s["jump_var_q"], s["jump_var_qd"],
        s["jump_var_t"], s["refractory"],
    )  # fmt: skip
    return ref.Ieaob(
        1.0 if s["side"] == "master" else -1.0,
        s["dt"],
        s["x0"],
        np.diag(s["p0"]),
        np.diag(s["q"]),
        s["r"],
        s["eps"],
        s["m_min"],
        jump if s["detect"] else None,
        None,
        None,
    )


def _sane(twin: ref.Ieaob) -> bool:
    """The filter is in its valid regime: ``M̂`` not collapsed, the velocity bounded.

    Outside it (a diverged EKF: ``M̂`` near its floor, ``q̇`` of hundreds of rad/s) the
    problem is so ill-conditioned that rounding differences of 1e-16 grow past 1e-9 in a
    few ticks; agreement is required up to the tick where the twin leaves this regime.
    """
    x = twin.x
    return bool(x[2] >= 1e-3 and abs(x[1]) <= 20.0)


def _assert_close(rust: Any, twin: ref.Ieaob, k: int) -> None:
    xa, xb = rust.x, twin.x
    Pa, Pb = rust.P, twin.P
    sd = np.sqrt(np.abs(np.diag(Pb)))
    xscale = np.maximum(np.abs(xb), sd)
    assert np.all(np.abs(xa - xb) <= RTOL * xscale), (k, xa, xb)
    pscale = np.outer(sd, sd)
    assert np.all(np.abs(Pa - Pb) <= RTOL * pscale), (k, np.max(np.abs(Pa - Pb) / pscale))
    assert rust.skipped == twin.skipped
    assert rust.detections == twin.detections, k
    assert rust.recoveries == 0, k
    np.testing.assert_allclose(rust.cusum, twin.g, rtol=RTOL, atol=RTOL)


@given(cases())
def test_rust_and_numpy_agree_tick_by_tick(
    case: tuple[dict[str, Any], tuple[np.ndarray, np.ndarray]],
) -> None:
    s, (y, u) = case
    rust = teleop_asp.Ieaob(**s)
    twin = _twin(s)
    _assert_close(rust, twin, -1)
    n_sane = len(y)
    for k in range(len(y)):
        rust.step(y[k], u[k])
        twin.step(y[k], u[k])
        if not _sane(twin):
            event("left the valid regime")
            n_sane = k
            break
        _assert_close(rust, twin, k)
    # `run` is the same as the steps, in one call.
    X = teleop_asp.Ieaob(**s).run(y, u)
    again = _twin(s)
    Xt = np.array([again.step(yk, uk) for yk, uk in zip(y[:n_sane], u[:n_sane], strict=True)])
    np.testing.assert_allclose(X[:n_sane], Xt, rtol=RTOL, atol=RTOL * 1e-3)
    assert np.all(np.isfinite(X))


@given(st.sampled_from(["master", "slave"]), st.data())
def test_paper_settings_agree(side: str, data: st.DataObject) -> None:
    # The core's Ieaob.paper against the twin of the scenario's printed observer.
    twin = twin_ieaob(Observer.paper(), side, 1e-3)
    s = {"side": side, "dt": 1e-3, "x0": twin.x, "p0": Observer.paper().p0, "r": 1e-8}
    y, u = data.draw(sequences(s))
    rust = teleop_asp.Ieaob.paper(side)
    for k in range(len(y)):
        rust.step(y[k], u[k])
        twin.step(y[k], u[k])
        if not _sane(twin):
            event("left the valid regime")
            break
        _assert_close(rust, twin, k)


@pytest.mark.parametrize(
    ("kwargs", "field", "exc"),
    [
        ({"side": "up"}, "side", ConfigError),
        ({"dt": -1.0}, "dt", ConfigError),
        ({"eps": 0.0}, "eps", ConfigError),
        ({"m_min": 0.0}, "m_min", ConfigError),
        ({"r": 0.0}, "r", ConfigError),
        ({"q": [0.0, 0.0, 0.0, -1.0, 0.0, 0.0]}, "q[3]", ConfigError),
        ({"p0": [1.0, 1.0, 0.0, 1.0, 1.0, 1.0]}, "p0[2]", ConfigError),
        ({"x0": [0.0, np.nan, 4e-3, 0.0, 0.0, 0.0]}, "x0[1]", ConfigError),
        ({"x0": [0.0, 0.0, 1e-7, 0.0, 0.0, 0.0]}, "x0[2]", ConfigError),
        ({"cusum_threshold": -1.0}, "cusum_threshold", ConfigError),
        ({"refractory": -3}, "refractory", ConfigError),
        ({"x0": [0.0] * 7}, "x0", InputError),
        ({"q": np.zeros((2, 2))}, "q", InputError),
    ],
)
def test_the_core_refuses_what_the_twin_takes_as_given(
    kwargs: dict[str, Any], field: str, exc: type[Exception]
) -> None:
    with pytest.raises(exc) as e:
        teleop_asp.Ieaob(**{"side": "slave", **kwargs})
    assert getattr(e.value, "field", None) == field


def test_twin_functions_state_the_maths() -> None:
    # F of the drift against central differences, both sides.
    x = np.array([0.1, 0.02, 4.5e-3, -1.3e-3, 0.9e-3, 0.015])
    for sign in (1.0, -1.0):
        F = ref.phantom_joint_jacobian(x, 0.07, sign, 1e-2)
        for k in range(6):
            h = 1e-7 * max(abs(x[k]), 1e-3)
            e = np.zeros(6)
            e[k] = h
            fd = (
                ref.phantom_joint_f(x + e, 0.07, sign, 1e-2)
                - ref.phantom_joint_f(x - e, 0.07, sign, 1e-2)
            ) / (2 * h)
            np.testing.assert_allclose(F[:, k], fd, rtol=1e-6, atol=1e-6)
    assert ref.rk4_substeps(x, 0.0, 1e-3, -1.0, 1e-3) == 1
    # A tiny inertia makes the smooth sign stiff: the tick is split.
    stiff = x.copy()
    stiff[1:3] = (0.0, 1e-5)
    assert ref.rk4_substeps(stiff, 0.0, 1e-3, -1.0, 1e-3) > 1
    assert ref.cusum_step(0.0, 0.0, 2.0, 0.5) == (1.5, 0.0)
    assert ref.cusum_step(1.0, 0.25, -2.0, 0.5) == (0.0, 1.75)
