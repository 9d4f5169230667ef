"""Baseline A2, the communication disturbance observer (CDOB) of Natori, Tsuji, Ohnishi,
Hace and Jezernik (IEEE TIE 57(3), 2010) on Ohnishi's four-channel acceleration-based
bilateral control, as plain functions: the maths of
``crates/teleop-core/src/control/baselines/cdob.rs`` (``BASELINES.md`` §A2;
``docs/baselines/cdob.md`` gives the law as built and every reading).

Each side runs acceleration control: a pseudo-derivative velocity
(:func:`pseudo_derivative`), a DOB and an RTOB (:func:`acceleration_observers`, the
disturbance observer of :mod:`.filters`) and ``τ = J_n ẍ_ref + τ̂_dis``
(:func:`acceleration_torque`). The bilateral law splits the two modes between the sides
(Ohnishi's quarry matrix ``½[1 1; 1 −1]``), with ``C_p = K_p + K_v s``
(:func:`position_mode`) and ``C_f = K_f`` (:func:`force_mode`):

* master: ``ẍ_m,ref = ½[K_f (T̂_h − T̂_e,rx)/J_f − C_p (q_m − q̃_s)]``, ``T̂_h = −τ̂_reac,m``;
* slave: ``ẍ_s,ref = ½[K_f (T̂_h,rx − T̂_e)/J_f + C_p (q_m,rx − q_s)]``, ``T̂_e = τ̂_reac,s``.

The CDOB sits on the master *[inferred side]*: an undelayed virtual slave
(:func:`virtual_slave`), driven by the slave's half of the law with the master's current
state, gives the undelayed model response ``x_v``; the network disturbance
``d = x_v − x_rx`` is low-passed, ``d̂ = Q d``, ``Q = g_c/(s+g_c)``, and the master closes
its loop on ``x̃_s = x_rx + d̂`` (:func:`cdob_correct`). With ``Q = 1`` the delay leaves the
characteristic equation, ``Y/R = C G_n e^{−sT}/(1 + C G_n Q + C G_n (1−Q) e^{−sT})``.
Before the first packet the master takes ``x_rx = x_v`` (``d = 0``) and ``T̂_e,rx = 0``,
the slave ``q_m,rx = q̂_s``, ``q̇_m,rx = 0``, ``T̂_h,rx = 0`` *[inferred]*.

Every first-order filter is backward Euler. Aux slots: forward
``[T̂_h, q̃_s, q̃̇_s, d̂_q]``, feedback ``[ẍ_s,ref, τ̂_dis,s, 0, 0]``.
"""

from __future__ import annotations

import numpy as np

from ..controllers import friction
from .filters import FloatArray, disturbance_observer, low_pass

__all__ = [
    "acceleration_observers",
    "acceleration_torque",
    "cdob_correct",
    "force_mode",
    "gain_scale",
    "position_mode",
    "pseudo_derivative",
    "virtual_slave",
]


def gain_scale(gain_dimension: str, j_f: float) -> float:
    """The factor on ``K_p e + K_v ė`` *[inferred reading]*: 1 for ``"acceleration"``
    (rad/s² per rad and per rad/s, Ohnishi's), ``1/J_f`` for ``"torque"`` (N·m, as A1's).

    Parameters
    ----------
    gain_dimension : {"acceleration", "torque"}
    j_f : float
        ``J_f``, the law's inertia, kg·m² (``j_f``, or the master's model inertia).

    Returns
    -------
    float
    """
    return 1.0 if gain_dimension == "acceleration" else 1.0 / j_f


def pseudo_derivative(q: float, v: float, y: float, g: float, dt: float) -> tuple[float, float]:
    """The encoder's velocity ``g s/(s+g)``: ``v_k = (v_{k−1} + g (y_k − y_{k−1}))/(1 + g dt)``.

    The first reading sets ``q = y₀`` with ``v = 0``.

    Parameters
    ----------
    q, v : float
        The last reading, rad, and velocity, rad/s.
    y : float
        This tick's reading, rad.
    g : float
        Cut-off ``g_v``, rad/s.
    dt : float
        Tick, s.

    Returns
    -------
    q, v : float
    """
    return y, (v + g * (y - q)) / (1.0 + g * dt)


def acceleration_observers(
    z: FloatArray,
    torque: float,
    v: float,
    g_d: float,
    g_reac: float,
    inertia: float,
    vv: float,
    vc: float,
    eps: float,
    dt: float,
) -> tuple[FloatArray, float, float]:
    """One side's DOB (``T̂_f = 0``) and RTOB (the modelled friction removed).

    Parameters
    ----------
    z : ndarray, shape (2,)
        The DOB's and the RTOB's filter states (0 at the start).
    torque : float
        The torque applied over the last tick (0 at the first), N·m.
    v : float
        This tick's velocity (:func:`pseudo_derivative`), rad/s.
    g_d, g_reac : float
        Cut-offs, rad/s.
    inertia, vv, vc : float
        The side's model: ``J_n`` and the friction (23).
    eps : float
        Smoothing velocity of the Coulomb sign (``friction_eps``), rad/s.
    dt : float
        Tick, s.

    Returns
    -------
    z : ndarray, shape (2,)
    dis : float
        ``τ̂_dis``, N·m.
    reac : float
        ``τ̂_reac``, N·m.
    """
    z_dis, dis = disturbance_observer(z[0], torque, v, 0.0, g_d, inertia, dt)
    t_f = friction(vv, vc, v, eps)
    z_reac, reac = disturbance_observer(z[1], torque, v, t_f, g_reac, inertia, dt)
    return np.array([z_dis, z_reac]), dis, reac


def acceleration_torque(acc_ref: float, dis: float, inertia: float) -> float:
    """``τ = J_n ẍ_ref + τ̂_dis`` (before the torque limit; the observers see the torque
    applied)."""
    return inertia * acc_ref + dis


def position_mode(e: float, ed: float, k_p: float, k_v: float, p_scale: float) -> float:
    """``C_p`` on a position and velocity error: ``p_scale (K_p e + K_v ė)``, rad/s²."""
    return p_scale * (k_p * e + k_v * ed)


def force_mode(t_h: float, t_e: float, k_f: float, j_f: float) -> float:
    """``C_f`` on the reaction torques: ``K_f (T̂_h − T̂_e)/J_f``, rad/s² (driven to zero:
    the common mode ``−T̂_h + T̂_e``)."""
    return k_f * (t_h - t_e) / j_f


def virtual_slave(xv: FloatArray, a: float, dt: float) -> FloatArray:
    """One tick of the virtual slave ``q̈_v = a``, semi-implicit Euler.

    It starts at rest where the master starts *[inferred: aligned sides]*. Its ``a`` is
    ``½[K_f (T̂_h − T̂_e,rx)/J_f + C_p (q_m − q_v)]`` of the tick before: the slave's half
    with the master's current state, no environment model.

    Parameters
    ----------
    xv : ndarray, shape (2,)
        ``[q_v, q̇_v]``.
    a : float
        rad/s².
    dt : float
        Tick, s.

    Returns
    -------
    ndarray, shape (2,)
    """
    v = xv[1] + dt * a
    return np.array([xv[0] + dt * v, v])


def cdob_correct(
    d: FloatArray, xv: FloatArray, x_rx: FloatArray, g_c: float, dt: float
) -> tuple[FloatArray, FloatArray]:
    """The CDOB: ``d̂ = Q (x_v − x_rx)``, ``x̃_s = x_rx + d̂``, for the position and velocity.

    Parameters
    ----------
    d : ndarray, shape (2,)
        ``[d̂_q, d̂_v]`` of the tick before (0 at the start).
    xv : ndarray, shape (2,)
        The virtual slave this tick (:func:`virtual_slave`).
    x_rx : ndarray, shape (2,)
        The delayed slave state received, ``[q_s, q̇_s]``.
    g_c : float
        Cut-off of ``Q``, rad/s.
    dt : float
        Tick, s.

    Returns
    -------
    d : ndarray, shape (2,)
    x_tilde : ndarray, shape (2,)
        ``[q̃_s, q̃̇_s]``.
    """
    d = low_pass(d, xv - x_rx, g_c, dt)
    return d, x_rx + d
