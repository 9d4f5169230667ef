"""The filters and observers the comparison controllers share, as plain functions.

* the fixed-gain observer of ``[q, q̇, d]`` on the model joint that the wave and TDPA
  baselines run on both sides (``crates/teleop-core/src/control/filters.rs``,
  ``JointObserver``): :func:`observer_gains`, :func:`joint_observer_update`,
  :func:`joint_observer_predict`;
* the backward-Euler low-pass ``g/(s+g)`` (``baselines/cdob.rs``, ``LowPass``):
  :func:`low_pass`;
* the first-order disturbance observer ``τ̂ = g/(s+g)(τ − T̂_f + g J q̇) − g J q̇``
  (``BASELINES.md`` §A2): A2's DOB and RTOB (``cdob.rs``, ``DisturbanceObserver``) and,
  with the opposite sign, A3's external-torque observer (``rbfnn.rs``,
  ``ExternalTorqueObserver``): :func:`disturbance_observer`.

Each function takes the state and the inputs and returns the new state (and output); none
keeps anything between calls. The joint model is ``M q̈ + T_f(q̇) = u + d`` (DESIGN §2),
``T_f`` the friction (23) with the smooth sign (:func:`~..controllers.friction`), ``d`` the
external torque as it enters: ``+T_h`` at the master, ``−T_e`` at the slave.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from ..controllers import friction

__all__ = [
    "FloatArray",
    "disturbance_observer",
    "joint_observer_predict",
    "joint_observer_update",
    "low_pass",
    "observer_gains",
]

FloatArray = npt.NDArray[np.float64]

_T = TypeVar("_T", float, FloatArray)


def observer_gains(bandwidth: float, inertia: float, dt: float) -> FloatArray:
    """The gains that put the three error poles of the joint observer at ``p = exp(−ω_o dt)``.

    The error of the current-estimate observer evolves as ``(I − L C) A``, ``A`` one tick of
    the model ``[q, q̇, d]`` (``d`` entering as ``d/M``), ``C = [1, 0, 0]``; matching its
    characteristic polynomial with ``(z − p)³`` gives ``l₁ = 1 − p³``,
    ``l₂ = 3(1 − p)²(1 + p)/(2 dt)``, ``l₃ = M (1 − p)³/dt²``.

    Parameters
    ----------
    bandwidth : float
        ``ω_o``, rad/s.
    inertia : float
        Model inertia ``M``, kg·m².
    dt : float
        Tick, s.

    Returns
    -------
    ndarray, shape (3,)
        ``L = [l₁, l₂ (1/s), l₃ (N·m/rad)]``.
    """
    p = math.exp(-bandwidth * dt)
    c = 1.0 - p
    return np.array(
        [1.0 - p * p * p, 3.0 * c * c * (1.0 + p) / (2.0 * dt), inertia * c * c * c / (dt * dt)]
    )


def joint_observer_update(x: FloatArray, y: float, gains: FloatArray) -> FloatArray:
    """Fuse the encoder reading: ``x ← x + L (y − q̂)``.

    The observer starts from its first reading, ``x = [y₀, 0, 0]``, which is not fused.

    Parameters
    ----------
    x : ndarray, shape (3,)
        ``[q̂, q̂̇, d̂]`` predicted for this tick.
    y : float
        Encoder reading, rad.
    gains : ndarray, shape (3,)
        ``L`` (:func:`observer_gains`).

    Returns
    -------
    ndarray, shape (3,)
    """
    return x + gains * (y - float(x[0]))


def joint_observer_predict(
    x: FloatArray, u: float, inertia: float, vv: float, vc: float, eps: float, dt: float
) -> FloatArray:
    """Predict one tick with the torque ``u`` applied, ``d`` held (exact for a constant
    acceleration ``a = (u + d − T_f(q̇))/M``).

    Parameters
    ----------
    x : ndarray, shape (3,)
        ``[q̂, q̂̇, d̂]`` after this tick's reading.
    u : float
        Motor torque applied over the tick, N·m.
    inertia, vv, vc : float
        The model joint.
    eps : float
        Smoothing velocity of the Coulomb sign, rad/s.
    dt : float
        Tick, s.

    Returns
    -------
    ndarray, shape (3,)
        ``[q̂ + dt q̂̇ + ½dt² a, q̂̇ + dt a, d̂]``.
    """
    q, qd, d = x
    a = (u + d - friction(vv, vc, qd, eps)) / inertia
    return np.array([q + dt * qd + 0.5 * dt * dt * a, qd + dt * a, d])


def low_pass(y: _T, x: _T, g: float, dt: float) -> _T:
    """``g/(s+g)`` by backward Euler: ``y_k = (y_{k−1} + g dt x_k)/(1 + g dt)``.

    Parameters
    ----------
    y : float or ndarray
        The last output.
    x : float or ndarray, the shape of ``y``
        This tick's input.
    g : float
        Cut-off, rad/s.
    dt : float
        Tick, s.

    Returns
    -------
    float or ndarray, the shape of ``y``
    """
    gdt = g * dt
    return (y + gdt * x) / (1.0 + gdt)


def disturbance_observer(
    z: float, torque: float, qd: float, t_f: float, g: float, inertia: float, dt: float
) -> tuple[float, float]:
    """One tick of ``τ̂ = g/(s+g)(τ − T̂_f + g J q̇) − g J q̇`` (``BASELINES.md`` §A2).

    The pseudo-derivative form of ``g/(s+g)(τ − T̂_f − J s q̇)``: no acceleration is taken.
    In Ohnishi's sign ``J q̈ = τ − τ_dis``, so ``τ̂ = −d̂`` for the model above: with
    ``T̂_f = 0`` A2's DOB, with the modelled friction its RTOB (``τ̂_reac,m = −T̂_h``,
    ``τ̂_reac,s = T̂_e``) and A3's observer (``T̂_h = −τ̂`` at the master, ``T̂_e = τ̂`` at the
    slave). A constant ``d`` at constant velocity or acceleration is recovered exactly in
    the discrete steady state.

    Parameters
    ----------
    z : float
        The filter's state (0 at the start).
    torque : float
        The torque applied over the last tick (the one that produced ``qd``), N·m.
    qd : float
        This tick's velocity, rad/s.
    t_f : float
        The modelled friction to remove, N·m.
    g : float
        Cut-off, rad/s.
    inertia : float
        Nominal inertia ``J``, kg·m².
    dt : float
        Tick, s.

    Returns
    -------
    z : float
        The new state.
    tau_hat : float
        ``τ̂``, N·m.
    """
    gj = g * inertia
    z = low_pass(z, torque - t_f + gj * qd, g, dt)
    return z, z - gj * qd
