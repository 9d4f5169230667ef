"""NumPy twin of the control laws of A1 (``crates/teleop-core/src/control/``): the master
law (24a) with the adaptive Smith predictor (7) and the sliding-mode term (33)–(36), the
slave law (24b), and the virtual internal model (11)–(15), read as DESIGN §3.3–§3.7 read
them.

* :func:`friction` and :func:`clamp_torque` (``control/mod.rs``);
* :class:`DelayLine` and :func:`smith_feedback` (``asp.rs``):
  ``T_fb(t) = T̂_ve(t) + T̂_e,received(t) − T̂_ve(t − τ̂(t))``;
* :func:`sliding_rate`, :func:`sliding_torque` and :class:`SlidingMode` (``smc.rs``):
  ``σ̇ = M̂ q̈̂_m / K_f − T̂_h + T̂_ve``, ``T_sliding = −K_l σ − K_s sw(σ)``, ``sw`` the sign
  or ``sat(σ/φ)``;
* :func:`master_torque` (24a) and :func:`slave_torque` (24b) (``master.rs``,
  ``slave.rs``);
* :class:`EnvironmentRls` and :class:`Vim` (``vim.rs``): IEAOB_v on the slave's time base,
  a unilateral spring–damper fitted by recursive least squares, and a virtual slave.

Every parameter is explicit and taken as given (the core validates the settings). What
surrounds the laws in the core, the packets and the freshest one held, the measurement
guard, the link watchdog and the safe states, the soft limits and the estimator trip
(``docs/faults.md``), does nothing in the normal regime and is not twinned: it is tested
in Rust (``control::{packet, safety, limits, master, slave}::tests``).
``tests/test_controllers_twin.py`` composes these pieces tick by tick beside the core's
``Master`` and ``Slave``.

Rust's ``f64::max`` returns the other operand when one is NaN, Python's ``max`` does not;
:func:`_fmax` is the former, used where the Rust code calls ``max``.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import FloatArray
from .ieaob import Ieaob

__all__ = [
    "CATCHUP_SPAN",
    "K_IDENTIFIED",
    "DelayLine",
    "EnvironmentRls",
    "SlidingMode",
    "Vim",
    "clamp_torque",
    "friction",
    "master_torque",
    "slave_torque",
    "sliding_rate",
    "sliding_torque",
    "smith_feedback",
]

K_IDENTIFIED = 1e-3
"""Smallest stiffness (N·m/rad) at which the fitted environment is taken as identified."""

CATCHUP_SPAN = 10
"""Most ticks IEAOB_v is propagated in one call while catching up (``vim::CATCHUP_SPAN``)."""


def _fmax(a: float, b: float) -> float:
    """``a.max(b)`` as Rust's ``f64::max``: a NaN operand yields the other one."""
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a >= b else b


def friction(vv: float, vc: float, qd: float, eps: float) -> float:
    """Estimated friction (23) with the observer's smooth sign, ``v̂_c tanh(q̇/ε) + v̂_v q̇``,
    N·m, for the coefficients ``v̂_v``, ``v̂_c``, the velocity ``q̇`` (rad/s) and ``ε``."""
    return vc * math.tanh(qd / eps) + vv * qd


def clamp_torque(x: float, limit: float) -> float:
    """``x`` clamped to ``±limit`` (``limit`` may be infinite)."""
    return min(max(x, -limit), limit)


# --- asp.rs -----------------------------------------------------------------------------


class DelayLine:
    """A fixed-capacity history of one signal, read at fractional delays.

    Parameters
    ----------
    max_delay : float
        The line holds at least this many seconds.
    dt : float
        Tick, s.
    initial : float
        The signal's value before the first push.
    """

    def __init__(self, max_delay: float, dt: float, initial: float) -> None:
        self.dt = dt
        self._buf = [initial] * (math.ceil(max_delay / dt) + 2)
        self._head = 0

    def push(self, v: float) -> None:
        """Store this tick's value (the newest, at delay 0)."""
        self._head = (self._head + 1) % len(self._buf)
        self._buf[self._head] = v

    def _pair(self, i: int) -> tuple[float, float]:
        """The values ``i`` and ``i + 1`` ticks ago."""
        n = len(self._buf)
        return self._buf[(self._head + n - i) % n], self._buf[(self._head + n - i - 1) % n]

    def at(self, delay: float) -> float:
        """The value ``delay`` seconds ago, linearly interpolated between ticks.

        A negative delay (and, as Rust's ``f64::max`` has it, a NaN one) reads the newest
        value; one beyond the capacity the oldest.
        """
        n = len(self._buf)
        d = _fmax(delay / self.dt, 0.0)
        if d >= float(n - 1):
            return self._buf[(self._head + 1) % n]
        i = math.floor(d)
        a, b = self._pair(i)
        return a + (d - i) * (b - a)

    def slope(self, delay: float) -> float:
        """``∂at(delay)/∂delay``, the signal's unit per second (0 where :meth:`at` holds the
        newest or oldest value): how much an error in the delay moves the value read."""
        d = delay / self.dt
        if not 0.0 <= d < float(len(self._buf) - 1):  # also NaN
            return 0.0
        a, b = self._pair(math.floor(d))
        return (b - a) / self.dt

    @property
    def capacity(self) -> float:
        """The longest delay that can be read exactly, s."""
        return (len(self._buf) - 1) * self.dt


def smith_feedback(t_ve: float, t_e_received: float, t_ve_delayed: float) -> float:
    """The fed-back torque of the Smith predictor (DESIGN §3.3), N·m:
    ``T_fb = T̂_ve(t) + T̂_e,received(t) − T̂_ve(t − τ̂)``."""
    return t_ve + t_e_received - t_ve_delayed


# --- smc.rs -----------------------------------------------------------------------------


def sliding_rate(m: float, qdd: float, k_f: float, t_h: float, t_ve: float) -> float:
    """``σ̇`` of (33) with (32): ``M̂ q̈̂ / K_f − T̂_h + T̂_ve``, N·m."""
    return m * qdd / k_f - t_h + t_ve


def sliding_torque(sigma: float, k_l: float, k_s: float, phi: float) -> float:
    """The law (36), ``T_sliding = −K_l σ − K_s sw(σ)``, N·m: ``sw`` is ``sat(σ/φ)`` for a
    boundary layer ``φ > 0``, else the sign (0 at ``σ = 0``)."""
    sw = min(max(sigma / phi, -1.0), 1.0) if phi > 0.0 else float(np.sign(sigma))
    return -k_l * sigma - k_s * sw


class SlidingMode:
    """The sliding variable (33), from ``σ(0) = 0``, and its torque (36).

    Parameters
    ----------
    k_l : float
        Linear gain, 1/s.
    k_s : float
        Switching gain, N·m.
    phi : float
        Boundary-layer width, N·m·s (0 is the paper's ``sgn``).
    """

    def __init__(self, k_l: float, k_s: float, phi: float) -> None:
        self.k_l, self.k_s, self.phi = k_l, k_s, phi
        self.sigma = 0.0

    def step(self, sigma_dot: float, dt: float) -> float:
        """Integrate ``σ̇`` over ``dt`` (forward Euler) and return ``T_sliding``, N·m."""
        self.sigma += dt * sigma_dot
        return sliding_torque(self.sigma, self.k_l, self.k_s, self.phi)


# --- master.rs, slave.rs ----------------------------------------------------------------


def master_torque(k_f: float, t_h: float, t_fb: float, t_sliding: float, f: float) -> float:
    """The master law (24a) as DESIGN §3.3 reads it, N·m:
    ``T_m = K_f (T̂_h − T_fb + T_sliding) − T̂_h + F̂_m``, ``F̂_m`` the friction (23)."""
    return k_f * (t_h - t_fb + t_sliding) - t_h + f


def slave_torque(
    k_p: float, k_v: float, q_ref: float, qd_ref: float, q: float, qd: float, t_e: float, f: float
) -> float:
    """The slave law (24b), N·m:
    ``T_s = K_p (q̂_m,r − q̂_s) + K_v (q̂̇_m,r − q̂̇_s) + T̂_e + F̂_s``."""
    return k_p * (q_ref - q) + k_v * (qd_ref - qd) + t_e + f


# --- vim.rs -----------------------------------------------------------------------------


class EnvironmentRls:
    """Recursive least squares of a unilateral spring–damper ``T = k q + c + b q̇``.

    ``θ = [k, c, b]`` starts at 0 with ``P = p0·I``; the contact position is
    ``x_c = −c/k``.

    Parameters
    ----------
    forgetting : float
        Forgetting factor ``λ`` per fitted sample, in ``(0, 1]``.
    p0 : float
        Initial covariance (times the identity) and the cap of its diagonal.
    k_max, b_max : float
        Largest stiffness (N·m/rad) and damping (N·m·s/rad) read out.
    """

    def __init__(self, forgetting: float, p0: float, k_max: float, b_max: float) -> None:
        self.theta: FloatArray = np.zeros(3)
        self.P: FloatArray = np.eye(3) * p0
        self.lam, self.p_cap, self.k_max, self.b_max = forgetting, p0, k_max, b_max
        self.fitted = 0

    def update(self, q: float, qd: float, t: float) -> None:
        """Fit one contact sample ``(q, q̇, T)``: ``φ = [q, 1, q̇]``,
        ``g = Pφ / (λ + φᵀPφ)``, ``θ ← θ + g (T − φᵀθ)``, ``P ← (P − g φᵀP) / λ``.

        ``P`` is divided by ``λ`` only while no diagonal entry would then exceed ``p0`` (no
        wind-up in directions a static contact does not excite). A non-finite sample, or
        one that would leave ``θ`` or ``P`` non-finite, is ignored.
        """
        phi = np.array([q, 1.0, qd])
        pphi = self.P @ phi
        denom = self.lam + float(phi @ pphi)
        if not (math.isfinite(q) and math.isfinite(qd) and math.isfinite(t)):
            return
        if not (math.isfinite(denom) and denom > 0.0):
            return
        gain = pphi / denom
        theta = self.theta + gain * (t - float(phi @ self.theta))
        P = self.P - np.outer(gain, pphi)
        if float(np.max(np.diag(P))) / self.lam <= self.p_cap:
            P = P / self.lam
        P = (P + P.T) * 0.5
        if np.all(np.isfinite(theta)) and np.all(np.isfinite(P)):
            self.theta, self.P = theta, P
            self.fitted += 1

    def torque(self, q: float, qd: float) -> float:
        """The predicted environment torque at ``(q, q̇)``, N·m: zero until identified and
        outside the contact position, never negative."""
        xc = self.contact_position()
        if xc is not None and q > xc:
            return _fmax(self.stiffness() * (q - xc) + self.damping() * qd, 0.0)
        return 0.0

    def stiffness(self) -> float:
        """``k̂`` within ``[0, k_max]``, N·m/rad."""
        return min(max(float(self.theta[0]), 0.0), self.k_max)

    def damping(self) -> float:
        """``b̂`` within ``[0, b_max]``, N·m·s/rad."""
        return min(max(float(self.theta[2]), 0.0), self.b_max)

    def contact_position(self) -> float | None:
        """``x̂_c = −c/k̂``, rad; ``None`` while ``k̂`` is outside ``[1e-3, k_max]``."""
        k = float(self.theta[0])
        if K_IDENTIFIED <= k <= self.k_max:
            return -float(self.theta[1]) / k
        return None


class Vim:
    """The VIM (DESIGN §3.5): IEAOB_v, the identified environment and the virtual slave.

    Parameters
    ----------
    observer : Ieaob
        IEAOB_v (``sign = −1``); its ``dt`` is the tick.
    env : EnvironmentRls
        The environment's fit.
    k_p, k_v : float
        The slave law's gains (its copy drives the virtual slave).
    contact_threshold : float
        Received ``T̂_e`` (N·m) above which the slave is in contact: the sample is fitted
        and IEAOB_v holds its parameters.
    max_catchup : int
        Most slave ticks IEAOB_v is propagated for one packet.
    substeps : int
        Integration substeps of the virtual slave per tick.
    """

    def __init__(
        self,
        observer: Ieaob,
        env: EnvironmentRls,
        k_p: float,
        k_v: float,
        contact_threshold: float,
        max_catchup: int,
        substeps: int,
    ) -> None:
        self.ieaob, self.env = observer, env
        self.k_p, self.k_v = k_p, k_v
        self.contact_threshold, self.max_catchup, self.substeps = (
            contact_threshold,
            max_catchup,
            substeps,
        )
        self.dt = observer.dt
        self.last: tuple[int, float] | None = None
        self.last_torque = 0.0
        self.q_v = self.qd_v = self.t_ve = 0.0

    def observe(
        self, seq: int, q: float, qd: float, t_e: float, torque: float, impulse: float
    ) -> None:
        """Take in a fresh slave packet: propagate IEAOB_v across the gap since the last
        one with the mean slave torque ``Δimpulse / (gap·dt)`` (at most ``max_catchup``
        ticks, in spans of :data:`CATCHUP_SPAN`), fuse its position (holding the parameters
        in contact), and fit the environment in contact."""
        seq_then, impulse_then = (0, 0.0) if self.last is None else self.last
        gap = seq - seq_then
        mean = (impulse - impulse_then) / (gap * self.dt) if gap > 0 else torque
        u = mean if math.isfinite(mean) else torque
        left = min(gap, self.max_catchup)
        while left > 0:
            span = min(left, CATCHUP_SPAN)
            self.ieaob.propagate(u, ticks=span)
            left -= span
        contact = abs(t_e) > self.contact_threshold
        self.ieaob.update(q, hold_parameters=contact)
        self.last = (seq, impulse)
        self.last_torque = torque
        if contact and t_e > 0.0:
            self.env.update(q, qd, t_e)

    def step(self, q_m: float, qd_m: float) -> float:
        """Advance the virtual slave one tick towards ``(q̂_m, q̂̇_m)``; return ``T̂_ve``, N·m.

        Per substep ``h``: the copy of (24b) feeding the previous tick's ``T̂_ve`` forward
        (the friction fed forward cancels the model's own) against the identified
        environment, the velocity term implicit:
        ``q̇ ← (M̂ q̇ + h (K_p (q_m − q) + K_v q̇_m + T̂_ve,prev − T_e(q, q̇))) / (M̂ + h K_v)``,
        ``q ← q + h q̇``.
        """
        m = float(self.ieaob.x[2])
        h = self.dt / float(self.substeps)
        q, qd = self.q_v, self.qd_v
        for _ in range(self.substeps):
            rest = self.k_p * (q_m - q) + self.k_v * qd_m + self.t_ve - self.env.torque(q, qd)
            qd = (m * qd + h * rest) / (m + h * self.k_v)
            q += h * qd
        self.q_v, self.qd_v = q, qd
        self.t_ve = self.env.torque(q, qd)
        return self.t_ve
