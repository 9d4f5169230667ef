"""Wave variables (Niemeyer and Slotine) over a packet channel, as plain functions: the
maths of ``crates/teleop-core/src/control/baselines/wave.rs`` (``docs/baselines/wave.md``).

Power into the channel at each end is ``q̇ τ = ½(u² − v²)``, ``u`` the wave towards the
slave, ``v`` the one back:

* the master sends ``u_m = (b q̂̇_m + τ_m)/√(2b)`` and reads ``τ_m = b q̂̇_m − √(2b) v_m``,
  the force the channel resists it with; its motor applies ``T_m = −τ_m``
  (:func:`wave_master_force`);
* the slave decodes ``u_s`` into the velocity reference ``q̇_sd = (√(2b) u_s − τ_s)/b`` of
  the PD servo ``τ_s = K_v (q̇_sd − q̂̇_s) + K_p (q_sd − q̂_s)``, both at once, and returns
  ``v_s = (b q̇_sd − τ_s)/√(2b)``; its motor applies ``T_s = τ_s``
  (:func:`wave_decode_slave`).

Each end sends, with its wave, the running integral and energy of what it sent
(:func:`send`); the receiver rebuilds a wave from the packet it holds
(:func:`rate_scale`, :func:`receive`): ``√(1 − Ṫ)`` scaling, a passive low-pass, a drift
correction on the wave integral, and an energy limit. The master's wave integral is the
one its position implies (:func:`master_wave_integral`). Both ends estimate ``[q, q̇, d]``
with the joint observer of :mod:`.filters`.

Aux slots: forward ``[u_m, ∫u_m dt, ∫½u_m² dt, τ_m]``, feedback
``[v_s, ∫v_s dt, ∫½v_s² dt, τ_s]`` (integrals over the sender's ticks up to and including
this one; the forward integral is :func:`master_wave_integral`).
"""

from __future__ import annotations

import math

import numpy as np

from .filters import FloatArray

__all__ = [
    "master_wave_integral",
    "rate_scale",
    "receive",
    "send",
    "wave_decode_slave",
    "wave_master_force",
]


def wave_master_force(b: float, qd: float, v: float) -> tuple[float, float]:
    """The master end: ``τ_m = b q̇_m − √(2b) v_m`` and ``u_m = (b q̇_m + τ_m)/√(2b)``.

    Parameters
    ----------
    b : float
        Wave impedance, N·m·s/rad.
    qd : float
        ``q̂̇_m``, rad/s.
    v : float
        The returning wave as rebuilt (:func:`receive`).

    Returns
    -------
    tau : float
        ``τ_m``, N·m (the motor applies ``−τ_m``).
    u : float
        ``u_m``, the wave to send.
    """
    s = math.sqrt(2.0 * b)
    tau = b * qd - s * v
    return tau, (b * qd + tau) / s


def wave_decode_slave(
    b: float, k_p: float, k_v: float, u: float, q_sd: float, q: float, qd: float
) -> tuple[float, float, float]:
    """The slave end: the PD servo on the decoded reference, solved with the decoding.

    ``τ_s = K_v (q̇_sd − q̇_s) + K_p (q_sd − q_s)`` and ``q̇_sd = (√(2b) u_s − τ_s)/b``
    together give ``τ_s = [K_v (√(2b) u_s/b − q̇_s) + K_p (q_sd − q_s)]/(1 + K_v/b)``; then
    ``v_s = (b q̇_sd − τ_s)/√(2b)``. The reference position integrates ``q̇_sd`` (forward
    Euler, from where the slave starts).

    Parameters
    ----------
    b : float
        Wave impedance, N·m·s/rad.
    k_p, k_v : float
        The servo's gains.
    u : float
        The incoming wave as rebuilt (:func:`receive`).
    q_sd : float
        The reference position, rad.
    q, qd : float
        ``q̂_s``, ``q̂̇_s``.

    Returns
    -------
    tau : float
        ``τ_s``, N·m.
    qd_sd : float
        ``q̇_sd``, rad/s.
    v : float
        ``v_s``, the wave to send.
    """
    s = math.sqrt(2.0 * b)
    tau = (k_v * (s * u / b - qd) + k_p * (q_sd - q)) / (1.0 + k_v / b)
    qd_sd = (s * u - tau) / b
    return tau, qd_sd, (b * qd_sd - tau) / s


def master_wave_integral(b: float, q: float, q0: float, impulse: float) -> float:
    """The wave integral the master's position implies, ``(b (q̂_m − q̂_m(0)) + ∫τ_m dt)/√(2b)``
    *[inferred]*: integrating the velocity estimate would wander from the position, and the
    slave's drift correction steers towards this.

    Parameters
    ----------
    b : float
        Wave impedance.
    q, q0 : float
        ``q̂_m`` now and at the first tick, rad.
    impulse : float
        ``∫τ_m dt`` up to and including this tick, N·m·s.

    Returns
    -------
    float
    """
    return (b * (q - q0) + impulse) / math.sqrt(2.0 * b)


def send(sent: FloatArray, w: float, dt: float) -> FloatArray:
    """Account for the wave ``w`` sent this tick.

    Parameters
    ----------
    sent : ndarray, shape (2,)
        ``[∫w dt, ∫½w² dt]`` before this tick (0 at the start).
    w : float
    dt : float
        Tick, s.

    Returns
    -------
    ndarray, shape (2,)
        The same after it (aux slots 1 and 2).
    """
    return np.array([sent[0] + w * dt, sent[1] + 0.5 * w * w * dt])


def rate_scale(sent: FloatArray, dt: float) -> float:
    """``√(1 − Ṫ̂)``: the held packet's send time advances by ``(1 − Ṫ) dt`` a tick, so
    ``1 − Ṫ̂ = (s_k − s_{k−n})/(n dt)`` over the last ``n`` ticks.

    With the freshest-packet hold and ``n = 1`` the scale is 0 between arrivals and
    ``√(Δs/dt)`` on one: the energy of the ``Δs`` the arrival covers.

    Parameters
    ----------
    sent : ndarray, shape (n + 1,)
        The held packet's send time on each of the last ``n + 1`` ticks, oldest first
        (``n = min(rate_window, ticks held − 1)``; ``rate_window = 0``: pass the last one).

    Returns
    -------
    float
        1 for ``n = 0``.
    """
    n = len(sent) - 1
    if n == 0:
        return 1.0
    return math.sqrt(max((sent[-1] - sent[0]) / (n * dt), 0.0))


def receive(
    r: FloatArray,
    x: float,
    integral: float,
    energy: float,
    cutoff: float,
    drift_gain: float,
    energy_limit: bool,
    dt: float,
) -> tuple[FloatArray, float]:
    """Rebuild the wave put out this tick from the held packet's (scaled) wave.

    1. the low-pass ``y += α (x − y)``, ``α = ω dt/(1 + ω dt)`` (backward Euler: its gain is
       at most 1 at every frequency, so it adds no wave energy; none for ``ω = 0``);
    2. the drift correction ``+ λ (W − ∫w_out dt)``;
    3. the energy limit ``|w_out| ≤ √(2 (E − ∫½w_out² dt)/dt)``.

    Before the first packet the receiver puts out 0 and ``r`` stays at 0.

    Parameters
    ----------
    r : ndarray, shape (3,)
        ``[y, ∫w_out dt, ∫½w_out² dt]``: the filter's output and what was put out before.
    x : float
        The held wave times :func:`rate_scale`.
    integral, energy : float
        The held packet's ``W = ∫w dt`` and ``E = ∫½w² dt`` (aux slots 1 and 2).
    cutoff : float
        ``ω``, rad/s (``filter_cutoff``).
    drift_gain : float
        ``λ``, 1/s.
    energy_limit : bool
    dt : float
        Tick, s.

    Returns
    -------
    r : ndarray, shape (3,)
    out : float
        ``w_out``.
    """
    y = r[0]
    if cutoff > 0.0:
        y += cutoff * dt / (1.0 + cutoff * dt) * (x - y)
        out = y
    else:
        out = x
    out += drift_gain * (integral - r[1])
    if energy_limit:
        w_max = math.sqrt(2.0 * max(energy - r[2], 0.0) / dt)
        out = min(max(out, -w_max), w_max)
    return np.array([y, r[1] + out * dt, r[2] + 0.5 * out * out * dt]), out
