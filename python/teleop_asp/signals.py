"""Test signals: operator-like motions and their echoes through a delay.

Used by the demonstration, the tests and the benchmarks, so that every figure quoted for
the delay observer comes from one definition of its input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .errors import InputError

__all__ = ["JointRun", "delayed_echo", "joint_run", "jumping_delay", "sweep"]

FloatArray = npt.NDArray[np.float64]


def sweep(
    duration: float, dt: float = 1e-3, amplitude: float = 0.3, freq: float = 0.2, phase: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """An operator-like sweep ``amplitude · sin(2π freq t + phase)``.

    Parameters
    ----------
    duration : float
        Length (s).
    dt : float, optional
        Tick (s).
    amplitude : float, optional
        Amplitude (rad).
    freq : float, optional
        Frequency (Hz).
    phase : float, optional
        Phase (rad).

    Returns
    -------
    t : ndarray, shape (T,)
        Tick times, ``T = round(duration / dt)``.
    u : ndarray, shape (T,)
        Position (rad).
    """
    n = round(duration / dt)
    t = np.arange(n, dtype=np.float64) * dt
    u = amplitude * np.sin(2.0 * np.pi * freq * t + phase)
    return t, np.asarray(u, dtype=np.float64)


def jumping_delay(
    duration: float,
    dt: float = 1e-3,
    low: float = 0.08,
    high: float = 0.4,
    period: float = 1.0,
    seed: int = 0,
) -> FloatArray:
    """A piecewise-constant round-trip delay, drawn uniformly on ``[low, high]`` every
    ``period`` seconds.

    Parameters
    ----------
    duration, dt : float
        Length and tick (s).
    low, high : float, optional
        Range of the delay (s).
    period : float, optional
        Time between jumps (s).
    seed : int, optional
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    ndarray, shape (T,)
        Delay at each tick (s).
    """
    n = round(duration / dt)
    per = round(period / dt)
    rng = np.random.default_rng(seed)
    levels = rng.uniform(low, high, size=n // per + 1)
    return np.asarray(np.repeat(levels, per)[:n], dtype=np.float64)


def delayed_echo(
    u: npt.ArrayLike,
    tau: float | npt.ArrayLike,
    dt: float = 1e-3,
    sigma: float = 0.0,
    seed: int = 0,
) -> FloatArray:
    """The echo ``y_k = u_{k − d_k} + noise`` of ``u`` through a round-trip delay, with
    ``d_k = round(tau_k / dt)`` ticks; NaN where nothing has come back yet.

    Parameters
    ----------
    u : array_like, shape (T,)
        Sent signal.
    tau : float or array_like, shape (T,)
        Round-trip delay (s), constant or per tick.
    dt : float, optional
        Tick (s).
    sigma : float, optional
        Standard deviation of additive Gaussian noise.
    seed : int, optional
        Seed of the noise.

    Returns
    -------
    ndarray, shape (T,)
    """
    ua = np.asarray(u, dtype=np.float64)
    n = ua.shape[0]
    taus = np.broadcast_to(np.asarray(tau, dtype=np.float64), (n,))
    if ua.ndim != 1 or np.any(~np.isfinite(taus)) or np.any(taus < 0):
        raise InputError("u must be 1-D and tau finite and >= 0", field="tau")
    k = np.arange(n) - np.round(taus / dt).astype(np.int64)
    y = np.full(n, np.nan)
    ok = k >= 0
    y[ok] = ua[k[ok]]
    if sigma > 0:
        y = y + sigma * np.random.default_rng(seed).standard_normal(n)
    return y


# The true joint of the IEAOB runs (docs/ieaob.md): the paper's values, section IV.A.
M_TRUE = 5.0e-3
VV_TRUE = -1.5e-3
VC_TRUE = 1.0e-3
TRUTH = np.array([M_TRUE, VV_TRUE, VC_TRUE])
DT = 1e-3
SUBSTEPS = 10
SIGMA = 1e-4
KP, KD = 2.0, 0.1
# (amplitude rad, frequency Hz) of the reference's sines.
SINES = ((0.15, 0.23), (0.12, 0.61), (0.08, 1.07), (0.05, 1.73), (0.03, 2.0))


@dataclass
class JointRun:
    """One simulated run of the true joint, per tick.

    Attributes
    ----------
    y : ndarray, shape (T,)
        Measured position ``q + η`` (rad).
    u : ndarray, shape (T,)
        Motor torque applied over the tick (N·m).
    t_ext : ndarray, shape (T,)
        True external torque (N·m).
    q, qd : ndarray, shape (T,)
        True position (rad) and velocity (rad/s) at the start of the tick.
    """

    y: FloatArray
    u: FloatArray
    t_ext: FloatArray
    q: FloatArray
    qd: FloatArray


def joint_run(
    seed: int,
    *,
    side: str = "slave",
    duration: float = 18.0,
    step_time: float | None = None,
    step: float = 0.02,
    sigma: float = SIGMA,
) -> JointRun:
    """Simulate the true 1-DOF Phantom joint (37) under PD tracking of a sum of sines.

    ``M q̈ + v_c sgn(q̇) + v_v q̇ = u ± T_ext`` with the paper's true values, RK4 with
    ``SUBSTEPS`` substeps per tick under zero-order-hold torque; ``T_ext`` is 0, or
    ``step`` from ``step_time`` on. The run of ``docs/ieaob.md``.

    Parameters
    ----------
    seed : int
        Seeds the phases of the reference and the measurement noise.
    side : {"master", "slave"}, optional
        Sign of the external torque (``+T_h`` / ``−T_e``).
    duration : float, optional
        Length (s).
    step_time : float or None, optional
        When the external torque steps (s); ``None``: never.
    step : float, optional
        Size of the step (N·m).
    sigma : float, optional
        Standard deviation of the position noise (rad).

    Returns
    -------
    JointRun
    """
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * math.pi, len(SINES))
    sign = 1.0 if side == "master" else -1.0
    n = round(duration / DT)
    y = np.empty(n)
    u_out = np.empty(n)
    te_out = np.zeros(n)
    q_out = np.empty(n)
    qd_out = np.empty(n)
    noise = sigma * rng.standard_normal(n)
    h = DT / SUBSTEPS
    q = qd = 0.0
    for k in range(n):
        t = k * DT
        te = step if (step_time is not None and t >= step_time) else 0.0
        r = rd = 0.0
        for (a, f), ph in zip(SINES, phases, strict=True):
            w = 2.0 * math.pi * f
            r += a * math.sin(w * t + ph)
            rd += a * w * math.cos(w * t + ph)
        u = KP * (r - q) + KD * (rd - qd)
        q_out[k], qd_out[k], te_out[k], u_out[k] = q, qd, te, u
        y[k] = q + noise[k]
        c = u + sign * te

        def acc(v: float, c: float = c) -> float:
            s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
            return (c - VC_TRUE * s - VV_TRUE * v) / M_TRUE

        for _ in range(SUBSTEPS):
            a1 = acc(qd)
            v2 = qd + 0.5 * h * a1
            a2 = acc(v2)
            v3 = qd + 0.5 * h * a2
            a3 = acc(v3)
            v4 = qd + h * a3
            a4 = acc(v4)
            q += h / 6.0 * (qd + 2.0 * v2 + 2.0 * v3 + v4)
            qd += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return JointRun(y, u_out, te_out, q_out, qd_out)
