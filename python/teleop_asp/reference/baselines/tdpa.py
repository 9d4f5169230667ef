"""The time-domain passivity approach (Hannaford and Ryu 2002; Ryu, Artigas, Preusche 2010)
on a position–force architecture, as plain functions: the maths of
``crates/teleop-core/src/control/baselines/tdpa.rs`` (``docs/baselines/tdpa.md``).

The master sends ``(q̂_m, q̂̇_m)``; the slave's PD tracks them,
``T_s = K_p (q_ref − q̂_s) + K_v (q̇_ref − q̂̇_s)``; the slave returns ``F_s = T̂_e``; the
master renders ``T_m = −K_f F'``. Both sides estimate ``[q, q̇, d]`` with the joint observer
of :mod:`.filters` (``T̂_e = −d̂``).

The network's ports are ``(F, q̂̇_m)`` at the master (``fv > 0``: the operator pushes
energy in) and ``(F_s, q̇_ref)`` at the slave (``fv > 0``: energy flows out into the
environment), ``F_s`` the force sent the tick before. Each port's passivity observer (PO)
accumulates ``E_in += ΔT·max(p, 0)``, ``E_out += ΔT·max(−p, 0)``, ``p`` the power into the
network; each side sends its ``E_in``, and when ``W = E_in,remote − E_out`` would go
negative the passivity controller (PC) dissipates exactly the deficit: a variable damper
on the force at the master (:func:`impedance_pc`), a variable compliance on the velocity
at the slave (:func:`admittance_pc`, inside :func:`slave_reference`).

A port's energies are an array ``e = [E_in, E_out, E_PC]``, J (0 at the start).

Aux slots: forward ``[E_in,m, E_out,m, E_PC,m, α]``, feedback
``[E_in,s, E_out,s, E_PC,s, β]``.
"""

from __future__ import annotations

import numpy as np

from .filters import FloatArray

__all__ = ["admittance_pc", "impedance_pc", "passivity_observer", "slave_reference"]


def passivity_observer(e: FloatArray, e_remote_in: float) -> float:
    """The PO, ``W = E_in,remote − E_out``: never negative after the PC acts.

    Parameters
    ----------
    e : ndarray, shape (3,)
        The port's ``[E_in, E_out, E_PC]``.
    e_remote_in : float
        The other port's ``E_in`` as last received (0 before the first packet).

    Returns
    -------
    float
        J.
    """
    return e_remote_in - float(e[1])


def impedance_pc(
    e: FloatArray, e_remote_in: float, f: float, v: float, dt: float, control: bool
) -> tuple[FloatArray, float, float]:
    """The master's PO and impedance-type PC for one tick.

    ``p = f v`` is the power into the network. When ``p < 0`` and
    ``W = E_in,remote − (E_out + ΔT |p|)`` would be negative, the damper
    ``α = −W/(v² ΔT)`` gives ``F' = f + α v``, whose output is exactly
    ``E_in,remote − E_out``.

    Parameters
    ----------
    e : ndarray, shape (3,)
        ``[E_in, E_out, E_PC]`` before this tick.
    e_remote_in : float
        The slave's ``E_in`` received (feedback ``aux[0]``).
    f : float
        The force received, ``T̂_e`` (0 before the first packet), N·m.
    v : float
        The port velocity ``q̂̇_m``, rad/s.
    dt : float
        Tick, s.
    control : bool
        Whether the PC may act (``passivity_control``).

    Returns
    -------
    e : ndarray, shape (3,)
    f_pc : float
        ``F'``, N·m.
    alpha : float
        ``α``, N·m·s/rad (0 when the PC does not act).
    """
    e_in, e_out, e_pc = e
    p = f * v
    if p >= 0.0:
        return np.array([e_in + p * dt, e_out, e_pc]), f, 0.0
    w = e_remote_in - (e_out + -p * dt)
    if control and w < 0.0:
        alpha = -w / (v * v * dt)
        f_pc = f + alpha * v
        return np.array([e_in, e_out + -(f_pc * v) * dt, e_pc + -w]), f_pc, alpha
    return np.array([e_in, e_out + -p * dt, e_pc]), f, 0.0


def admittance_pc(
    e: FloatArray, e_remote_in: float, f: float, v: float, dt: float, control: bool
) -> tuple[FloatArray, float, float]:
    """The slave's PO and admittance-type PC for one tick.

    ``p = f v`` is the power out of the network. When ``p > 0`` and
    ``W = E_in,remote − (E_out + ΔT p)`` would be negative, the compliance
    ``β = W/(f² ΔT)`` gives ``q̇' = v + β f``, whose output is exactly
    ``E_in,remote − E_out``.

    Parameters
    ----------
    e, e_remote_in, dt, control
        As for :func:`impedance_pc`, ``e_remote_in`` the master's (forward ``aux[0]``).
    f : float
        The port force ``F_s``, N·m.
    v : float
        The velocity to command, rad/s.

    Returns
    -------
    e : ndarray, shape (3,)
    v_pc : float
        ``q̇'``, rad/s.
    beta : float
        ``β``, rad/(N·m·s) (0 when the PC does not act).
    """
    e_in, e_out, e_pc = e
    p = f * v
    if p <= 0.0:
        return np.array([e_in + -p * dt, e_out, e_pc]), v, 0.0
    w = e_remote_in - (e_out + p * dt)
    if control and w < 0.0:
        beta = w / (f * f * dt)
        v_pc = v + beta * f
        return np.array([e_in, e_out + (f * v_pc) * dt, e_pc + -w]), v_pc, beta
    return np.array([e_in, e_out + p * dt, e_pc]), v, 0.0


def slave_reference(
    e: FloatArray,
    delta: float,
    e_remote_in: float,
    q_m: float,
    qd_m: float,
    f: float,
    drift_gain: float,
    dt: float,
    control: bool,
) -> tuple[FloatArray, float, float, float, float]:
    """The slave's reference from the master's sample, through its PC.

    ``q̇ = q̂̇_m − λ δ`` *[inferred pull]* passes the slave's port (:func:`admittance_pc`,
    so the pull is paid for from the energy budget); ``δ += (q̇' − q̂̇_m) ΔT`` is the offset
    the PC left; ``q_ref = q̂_m + δ``, ``q̇_ref = q̇'``. Before the first packet the slave
    holds where it started (``q_ref = q̂_s(0)``, ``q̇_ref = 0``).

    Parameters
    ----------
    e : ndarray, shape (3,)
        The slave port's energies.
    delta : float
        ``δ`` before this tick, rad (0 at the start).
    e_remote_in : float
        The master's ``E_in`` received.
    q_m, qd_m : float
        The master's ``q̂_m``, ``q̂̇_m`` received.
    f : float
        ``F_s``, the ``T̂_e`` sent the tick before (0 at the first), N·m.
    drift_gain : float
        ``λ``, 1/s.
    dt : float
        Tick, s.
    control : bool
        Whether the PC may act.

    Returns
    -------
    e : ndarray, shape (3,)
    delta : float
    q_ref, qd_ref : float
    beta : float
    """
    e, v_pc, beta = admittance_pc(e, e_remote_in, f, qd_m - drift_gain * delta, dt, control)
    delta += (v_pc - qd_m) * dt
    return e, delta, q_m + delta, v_pc, beta
