"""A3, the RBF neural-network adaptive controller of Lewis, Liu and Yesildirek (IEEE TNN
6(3), 1995) in its textbook form, as plain functions: the maths of
``crates/teleop-core/src/control/baselines/rbfnn.rs`` (``BASELINES.md`` §A3;
``docs/baselines/rbfnn.md`` lists the choices not printed in the paper).

Per side, with a reference ``(q_d, q̇_d, q̈_d)`` and ``e = q_d − q``:

* ``r = ė + Λe``, ``q̇_r = q̇_d + Λe``, ``q̈_r = q̈_d + Λė`` (Lewis (2.9), (2.11));
* regressor ``z = [e, ė, q_d, q̇_d, q̈_d]``, seven Gaussian units
  ``h_j = exp(−‖z − c_j‖²/b²)`` (:func:`gaussians`);
* ``τ = D_d q̈_r + C_d q̇_r + G_d cos q + Ŵᵀh + K_v r + γ_N sgn(r)`` (:func:`lewis_law`);
* ``Ŵ̇ = Γ h r − κ Γ |r| Ŵ`` (the e-modification, Lewis (3.21)), forward Euler at the
  tick, ``Ŵ(0) = 0`` (:func:`weight_update`).

The slave tracks the master position last received, ``q̇_d`` and ``q̈_d`` its cascaded
filtered differences (:func:`filtered_difference`, started at rest at the first packet;
before it the slave holds ``q_d = q̂_s``). The master tracks an admittance driven by the
operator torque it estimates minus the reflected one (:func:`admittance`), started at the
first reading. Velocities are filtered differences of the encoder, started at rest at the
first reading; ``T̂_h`` and ``T̂_e`` come from a first-order observer of the external torque
on the side's model (:func:`external_torque`) *[inferred]*: A3 prints no force estimator,
and force reflection needs one.

Aux slots (both directions): ``[q_d, r, Ŵᵀh, ‖Ŵ‖₂]`` (the network output with the
weights before this tick's update, the norm after it).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..controllers import friction
from .filters import FloatArray, disturbance_observer

__all__ = [
    "LawTerms",
    "admittance",
    "external_torque",
    "filtered_difference",
    "gaussians",
    "lewis_law",
    "sgn",
    "weight_update",
]


def sgn(x: float) -> float:
    """The robust term's sign: ``1``, ``−1``, and ``0`` at ``0`` (and for NaN), as MATLAB's
    ``sign``."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


def gaussians(z: FloatArray, centres: FloatArray, width: float) -> FloatArray:
    """The hidden layer ``h_j = exp(−‖z − c_j‖²/b²)``.

    Parameters
    ----------
    z : ndarray, shape (5,)
        ``[e, ė, q_d, q̇_d, q̈_d]``.
    centres : ndarray, shape (5, 7)
        ``E``: column ``j`` is the centre ``c_j``.
    width : float
        ``b``.

    Returns
    -------
    ndarray, shape (7,)
    """
    d = z[:, None] - centres
    return np.exp(-np.sum(d * d, axis=0) / (width * width))  # type: ignore[no-any-return]


class LawTerms(NamedTuple):
    """The pieces of one tick of :func:`lewis_law`, N·m unless stated."""

    r: float
    """``r = ė + Λe``, rad/s."""
    h: FloatArray
    """The hidden layer, shape (7,)."""
    network: float
    """``Ŵᵀh``."""
    nominal: float
    """``D_d q̈_r + C_d q̇_r + G_d cos q``."""
    feedback: float
    """``K_v r``."""
    robust: float
    """``γ_N sgn(r)``."""
    raw: float
    """Their sum, before the torque limit."""


def lewis_law(
    weights: FloatArray,
    q: float,
    qd: float,
    q_d: float,
    qd_d: float,
    qdd_d: float,
    *,
    lambda_: float,
    k_v: float,
    gamma_n: float,
    width: float,
    centres: FloatArray,
    d_d: float,
    c_d: float,
    g_d: float,
) -> LawTerms:
    """The torque for the state ``(q, q̇)`` and the reference ``(q_d, q̇_d, q̈_d)``.

    ``τ = D_d q̈_r + C_d q̇_r + G_d cos q + Ŵᵀh + K_v r + γ_N sgn(r)``: Lewis's
    ``f = M q̈_r + V q̇_r + G`` (2.11) split into a nominal part fed forward *[inferred
    form]* and the network for the residual, the filtered-error feedback and the robust
    term ``(ε_N + b_d) sgn(r)``.

    Parameters
    ----------
    weights : ndarray, shape (7,)
        ``Ŵ`` before this tick's update.
    q, qd : float
        The side's position and velocity estimates.
    q_d, qd_d, qdd_d : float
        The reference.
    lambda_, k_v, gamma_n, width, d_d, c_d, g_d : float
        ``Λ``, ``K_v``, ``γ_N``, ``b``, ``D_d``, ``C_d``, ``G_d``.
    centres : ndarray, shape (5, 7)
        ``E``.

    Returns
    -------
    LawTerms
    """
    e = q_d - q
    ed = qd_d - qd
    r = ed + lambda_ * e
    h = gaussians(np.array([e, ed, q_d, qd_d, qdd_d]), centres, width)
    network = float(weights @ h)
    nominal = d_d * (qdd_d + lambda_ * ed) + c_d * (qd_d + lambda_ * e) + g_d * math.cos(q)
    feedback = k_v * r
    robust = gamma_n * sgn(r)
    return LawTerms(r, h, network, nominal, feedback, robust, nominal + network + feedback + robust)


def weight_update(
    weights: FloatArray, h: FloatArray, r: float, gamma: float, kappa: float, dt: float
) -> FloatArray:
    """One forward-Euler step of ``Ŵ̇ = Γ h r − κ Γ |r| Ŵ`` (Lewis (3.21)).

    Parameters
    ----------
    weights : ndarray, shape (7,)
    h : ndarray, shape (7,)
        This tick's hidden layer.
    r : float
        This tick's filtered error.
    gamma, kappa : float
        ``Γ``, ``κ``.
    dt : float
        Tick, s.

    Returns
    -------
    ndarray, shape (7,)
    """
    return weights + dt * gamma * (h * r - kappa * abs(r) * weights)


def filtered_difference(v: float, prev: float, x: float, cutoff: float, dt: float) -> float:
    """``s/(τs + 1)`` by backward Euler: ``v_k = (τ v_{k−1} + x_k − x_{k−1})/(τ + dt)``,
    ``τ = 1/cutoff``.

    Started at rest at a first sample ``x₀`` (``v = 0``, ``prev = x₀``): no spike from the
    jump to it.

    Parameters
    ----------
    v : float
        The last estimate.
    prev : float
        The last sample.
    x : float
        This tick's sample.
    cutoff : float
        rad/s.
    dt : float
        Tick, s.

    Returns
    -------
    float
    """
    tau = 1.0 / cutoff
    return (tau * v + (x - prev)) / (tau + dt)


def external_torque(
    z: float,
    torque: float,
    qd: float,
    cutoff: float,
    inertia: float,
    vv: float,
    vc: float,
    eps: float,
    dt: float,
) -> tuple[float, float]:
    """``d̂ = g/(s+g)(M q̈ + T_f(q̇) − T)`` on the model ``M q̈ + T_f(q̇) = T + d``: the
    disturbance observer of :mod:`.filters` with the modelled friction removed, ``d̂ = −τ̂``.
    ``d`` is ``T_h`` at the master and ``−T_e`` at the slave.

    Parameters
    ----------
    z : float
        The filter's state (0 at the start).
    torque : float
        The torque applied over the last tick (0 at the first), N·m.
    qd : float
        This tick's velocity, rad/s.
    cutoff : float
        ``g`` (``observer_cutoff``), rad/s.
    inertia, vv, vc, eps : float
        The side's model, and the smoothing velocity of its Coulomb sign
        (``friction_eps``, rad/s).
    dt : float
        Tick, s.

    Returns
    -------
    z : float
    d_hat : float
        N·m.
    """
    t_f = friction(vv, vc, qd, eps)
    z, tau_hat = disturbance_observer(z, torque, qd, t_f, cutoff, inertia, dt)
    return z, -tau_hat


def admittance(
    q_d: float,
    qd_d: float,
    t_h: float,
    t_e: float,
    k_f: float,
    inertia: float,
    damping: float,
    dt: float,
) -> tuple[float, float, float]:
    """The master's reference *[inferred]*: ``M q̈_d = T̂_h − K_f T̂_e,recv − B_a q̇_d``,
    semi-implicit Euler; its ``q̈_d`` is exact, not differenced.

    Parameters
    ----------
    q_d, qd_d : float
        The reference before this tick (started at the first reading, at rest).
    t_h : float
        ``T̂_h``, N·m.
    t_e : float
        ``T̂_e`` received (0 before the first packet), N·m.
    k_f : float
        The force gain.
    inertia : float
        ``M``, the master's model inertia.
    damping : float
        ``B_a`` (``admittance_damping``), N·m·s/rad.
    dt : float
        Tick, s.

    Returns
    -------
    q_d, qd_d, qdd_d : float
    """
    qdd_d = (t_h - k_f * t_e - damping * qd_d) / inertia
    qd_d += dt * qdd_d
    return q_d + dt * qd_d, qd_d, qdd_d
