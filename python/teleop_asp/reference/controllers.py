"""NumPy twin of ``crates/teleop-core/src/control/``: the master (24a) and slave (24b)
controllers of A1, with the adaptive Smith predictor (7), the sliding-mode term (33)–(36)
and the virtual internal model (11)–(15), read as DESIGN §3.3–§3.7 read them.

One class or function per Rust item, in the same order of operations, so that the two
agree to rounding (``tests/test_controllers_twin.py``):

* :func:`friction` and :func:`clamp_torque` (``control/mod.rs``);
* :class:`DelayLine` and :func:`smith_feedback` (``asp.rs``):
  ``T_fb(t) = T̂_ve(t) + T̂_e,received(t) − T̂_ve(t − τ̂(t))``;
* :class:`SlidingMode` (``smc.rs``): ``σ̇ = M̂ q̈̂_m / K_f − T̂_h + T̂_ve``,
  ``T_sliding = −K_l σ − K_s sw(σ)``, ``sw`` the sign or ``sat(σ/φ)``;
* :class:`EnvironmentRls` and :class:`Vim` (``vim.rs``): IEAOB_v on the slave's time base,
  a unilateral spring–damper fitted by recursive least squares, and a virtual slave;
* the packets of ``packet.rs`` (:class:`ForwardPacket`, :class:`FeedbackPacket`,
  :class:`Echo`, with ``link_up``), their plausibility (``valid``: :data:`PACKET_MAX`,
  :data:`IMPULSE_MAX`), :func:`hold_freshest` and :func:`screen` (an implausible packet is
  dropped as if lost, and counted);
* :class:`SafetySettings`, :class:`Guard` and :class:`Watchdog` (``safety.rs``): the
  measurement guard in front of each observer (non-finite, out-of-range, frozen and
  χ²-gated readings, re-acquisition) and the link watchdog (:class:`Mode`: normal, the
  safe state with its reason, the blend back), with :func:`fuse_guarded` and
  :func:`propagate_recovering` (``master.rs``);
* :class:`Master` and :class:`Slave` (``master.rs``, ``slave.rs``), built from the scenario
  dict of :meth:`teleop_asp.scenario.Scenario.to_dict` as ``crates/teleop-py/src/config.rs``
  reads it (the ``safety`` table included), with their safe states (the master's damping,
  the slave's hold) and ``counters()``.

Rust's ``f64::max`` returns the other operand when one is NaN, Python's ``max`` does not;
:func:`_fmax` is the former, used where the Rust code calls ``max``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from ..errors import ConfigError, InputError, NumericalError
from . import _checks
from .delay_observer import DelayObserver
from .ieaob import Ieaob

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "BLIND",
    "IMPULSE_MAX",
    "K_IDENTIFIED",
    "MASTER_OUTPUTS",
    "M_MIN",
    "PACKET_MAX",
    "SAFE_CODES",
    "SLAVE_OUTPUTS",
    "DelayLine",
    "Echo",
    "EnvironmentRls",
    "FeedbackPacket",
    "ForwardPacket",
    "Gains",
    "Guard",
    "Master",
    "Mode",
    "SafetySettings",
    "Slave",
    "SlidingMode",
    "SmcSettings",
    "Vim",
    "VimSettings",
    "Watchdog",
    "blind_torque",
    "clamp_torque",
    "friction",
    "fuse_guarded",
    "hold_freshest",
    "param_sd",
    "propagate_recovering",
    "screen",
    "smith_feedback",
]

M_MIN = 1e-5
"""Floor of the inertia estimates, kg·m² (``PhantomJoint1::DEFAULT_M_MIN``)."""

K_IDENTIFIED = 1e-3
"""Smallest stiffness (N·m/rad) at which the fitted environment is taken as identified."""


def _fmax(a: float, b: float) -> float:
    """``a.max(b)`` as Rust's ``f64::max``: a NaN operand yields the other one."""
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a >= b else b


def _prefixed(prefix: str, e: ConfigError | InputError) -> ConfigError | InputError:
    """The error with its field prefixed, as the Rust ``Error::prefixed``."""
    field = f"{prefix}.{e.field}" if e.field is not None else prefix
    msg = str(e).replace(f"{e.field} ", f"{field} ", 1) if e.field is not None else str(e)
    if isinstance(e, ConfigError):
        return ConfigError(msg, field=field, value=e.value)
    return InputError(msg, field=field)


# --- packets (packet.rs) ----------------------------------------------------------------

PACKET_MAX = 1e6
"""Largest magnitude of any value a plausible packet carries (``packet::PACKET_MAX``)."""

IMPULSE_MAX = 1e9
"""Largest magnitude of a plausible torque impulse, N·m·s (``packet::IMPULSE_MAX``)."""


def _plausible(v: float) -> bool:
    """``v`` is finite and within :data:`PACKET_MAX` (a NaN is not)."""
    return abs(v) <= PACKET_MAX


@dataclass(frozen=True)
class ForwardPacket:
    """Master → slave.

    Parameters
    ----------
    seq : int
        Sequence number (the master's tick).
    sent : float
        Send time, s (master clock).
    q : float
        Master position estimate ``q̂_m``, rad.
    qd : float
        Master velocity estimate ``q̂̇_m``, rad/s (DESIGN §3.4).
    aux : tuple of 4 float, optional
        Controller-specific values (``packet::AUX``); zero for A1, used by the comparison
        controllers of :mod:`teleop_asp.reference.baselines`.
    link_up : bool, optional
        The sender has heard its peer within ``t_max`` (A1's link watchdog); ``False``
        sends the receiver to its safe state too. Always ``True`` from the baselines.
    """

    seq: int
    sent: float
    q: float
    qd: float
    aux: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    link_up: bool = True

    def valid(self, aux: bool) -> bool:
        """Whether the payload is plausible (``ForwardPacket::check``): ``q``, ``qd`` (and,
        with ``aux``, every ``aux`` value) within :data:`PACKET_MAX`, ``sent`` finite."""
        aux_ok = not aux or all(_plausible(a) for a in self.aux)
        return _plausible(self.q) and _plausible(self.qd) and math.isfinite(self.sent) and aux_ok


@dataclass(frozen=True)
class Echo:
    """The master sample a slave echoes back.

    Parameters
    ----------
    seq : int
        Sequence number of the echoed :class:`ForwardPacket`.
    sent : float
        Its send time, s (master clock).
    q : float
        Its position, rad.
    """

    seq: int
    sent: float
    q: float


@dataclass(frozen=True)
class FeedbackPacket:
    """Slave → master.

    Parameters
    ----------
    seq : int
        Sequence number (the slave's tick).
    sent : float
        Send time, s (slave clock).
    q, qd : float
        Slave position and velocity estimates, rad and rad/s.
    t_e : float
        Estimated environment torque ``T̂_e``, N·m.
    torque : float
        The slave's control torque ``T_s`` of this tick, N·m.
    impulse : float
        ``Σ T_s·dt`` over the slave's ticks before this one, N·m·s.
    echo : Echo or None
        The freshest master sample the slave held, ``None`` before the first arrived.
    aux : tuple of 4 float, optional
        Controller-specific values; zero for A1.
    link_up : bool, optional
        The sender has heard its peer within ``t_max`` (see :class:`ForwardPacket`).
    """

    seq: int
    sent: float
    q: float
    qd: float
    t_e: float
    torque: float
    impulse: float
    echo: Echo | None = None
    aux: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    link_up: bool = True

    def valid(self, aux: bool) -> bool:
        """Whether the payload is plausible (``FeedbackPacket::check``): ``q``, ``qd``,
        ``t_e``, ``torque``, the echo's ``q`` (and, with ``aux``, every ``aux`` value)
        within :data:`PACKET_MAX`, ``impulse`` within :data:`IMPULSE_MAX`, ``sent`` and
        the echo's ``sent`` finite."""
        e = self.echo
        echo_ok = e is None or (_plausible(e.q) and math.isfinite(e.sent))
        aux_ok = not aux or all(_plausible(a) for a in self.aux)
        return (
            _plausible(self.q)
            and _plausible(self.qd)
            and _plausible(self.t_e)
            and _plausible(self.torque)
            and abs(self.impulse) <= IMPULSE_MAX
            and math.isfinite(self.sent)
            and echo_ok
            and aux_ok
        )


Packet = TypeVar("Packet", ForwardPacket, FeedbackPacket)


def hold_freshest(held: Packet | None, p: Packet) -> tuple[Packet | None, bool]:
    """``packet::Held::receive`` for a plausible packet of the same stream: ``(p, True)``
    if ``p`` is fresher (a higher sequence number) than ``held``, else ``(held, False)``.
    The sequence window and the resynchronisation on foreign packets are not twinned: they
    are bookkeeping, tested in Rust (``packet.rs``)."""
    if held is None or p.seq > held.seq:
        return p, True
    return held, False


def screen(packet: Packet | None, aux: bool) -> tuple[Packet | None, int]:
    """``packet::screen``: ``(packet, 0)`` if it is plausible (:meth:`ForwardPacket.valid`,
    :meth:`FeedbackPacket.valid`), ``(None, 1)`` for an implausible one (dropped as if
    lost, counted), ``(None, 0)`` without a packet."""
    if packet is None:
        return None, 0
    if packet.valid(aux):
        return packet, 0
    return None, 1


# --- control/mod.rs ---------------------------------------------------------------------


@dataclass(frozen=True)
class Gains:
    """The gains (25): ``C_p(s) = K_v s + K_p``, ``C_f(s) = K_f``.

    Parameters
    ----------
    k_p : float
        Position gain, N·m/rad (>= 0).
    k_v : float
        Velocity gain, N·m·s/rad (>= 0).
    k_f : float
        Force gain (> 0).
    """

    k_p: float = 0.5
    k_v: float = 5.0
    k_f: float = 0.8

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.k_p"`` and so on."""
        _checks.nonnegative(f"{prefix}.k_p", self.k_p)
        _checks.nonnegative(f"{prefix}.k_v", self.k_v)
        _checks.positive(f"{prefix}.k_f", self.k_f)


def friction(vv: float, vc: float, qd: float, eps: float) -> float:
    """Estimated friction (23) with the observer's smooth sign: ``v̂_c tanh(q̇/ε) + v̂_v q̇``.

    Parameters
    ----------
    vv, vc : float
        Viscous and Coulomb coefficients.
    qd : float
        Velocity, rad/s.
    eps : float
        Smoothing velocity, rad/s.

    Returns
    -------
    float
        N·m.
    """
    return vc * math.tanh(qd / eps) + vv * qd


def param_sd(P: FloatArray) -> tuple[float, float, float]:
    """Standard deviations of a 1-DOF IEAOB's ``[M̂, v̂_v, v̂_c]`` from its covariance.

    Parameters
    ----------
    P : ndarray, shape (6, 6)

    Returns
    -------
    tuple of float
    """
    return (math.sqrt(P[2, 2]), math.sqrt(P[3, 3]), math.sqrt(P[4, 4]))


def clamp_torque(x: float, limit: float) -> float:
    """``x`` clamped to ``±limit`` (``limit`` may be infinite)."""
    return min(max(x, -limit), limit)


# --- asp.rs -----------------------------------------------------------------------------


class DelayLine:
    """A fixed-capacity history of one signal, read at fractional delays.

    Parameters
    ----------
    max_delay : float
        The line holds at least this many seconds (>= 0).
    dt : float
        Tick, s (> 0).
    initial : float
        The signal's value before the first push (finite).
    """

    def __init__(self, max_delay: float, dt: float, initial: float) -> None:
        self.dt = _checks.positive("dt", dt)
        max_delay = _checks.nonnegative("max_delay", max_delay)
        initial = _checks.finite("initial", initial)
        n = math.ceil(max_delay / self.dt) + 2
        self._buf = [initial] * n
        self._head = 0

    def push(self, v: float) -> None:
        """Store this tick's value (the newest, at delay 0)."""
        self._head = (self._head + 1) % len(self._buf)
        self._buf[self._head] = float(v)

    def at(self, delay: float) -> float:
        """The value ``delay`` seconds ago, linearly interpolated between ticks.

        A negative delay (and, as Rust's ``f64::max`` has it, a NaN one) reads the newest
        value; one beyond the capacity the oldest.

        Parameters
        ----------
        delay : float
            s.

        Returns
        -------
        float
        """
        n = len(self._buf)
        d = _fmax(delay / self.dt, 0.0)
        top = float(n - 1)
        if math.isnan(d) or d >= top:
            return self._buf[(self._head + 1) % n]
        fi = math.floor(d)
        frac = d - fi
        i = int(fi)
        a = self._buf[(self._head + n - i) % n]
        b = self._buf[(self._head + n - i - 1) % n]
        return a + frac * (b - a)

    def slope(self, delay: float) -> float:
        """``∂at(delay)/∂delay``: the slope of the interpolated history at ``delay``, 1/s
        times the signal's unit (0 where :meth:`at` is held at the newest or oldest value).

        How much an error in the delay moves the value read: a jump of the signal
        between two ticks reads as a slope of the jump over ``dt``.
        """
        n = len(self._buf)
        d = delay / self.dt
        if not 0.0 <= d < float(n - 1):  # also NaN
            return 0.0
        i = math.floor(d)
        a = self._buf[(self._head + n - i) % n]
        b = self._buf[(self._head + n - i - 1) % n]
        return (b - a) / self.dt

    @property
    def capacity(self) -> float:
        """The longest delay that can be read exactly, s."""
        return (len(self._buf) - 1) * self.dt


def smith_feedback(t_ve: float, t_e_received: float, t_ve_delayed: float) -> float:
    """The fed-back torque of the Smith predictor (DESIGN §3.3).

    ``T_fb = T̂_ve(t) + T̂_e,received(t) − T̂_ve(t − τ̂)``, N·m.
    """
    return t_ve + t_e_received - t_ve_delayed


# --- smc.rs -----------------------------------------------------------------------------


@dataclass(frozen=True)
class SmcSettings:
    """Gains of (36) and the boundary layer.

    Parameters
    ----------
    k_l : float
        Linear gain, 1/s (>= 0).
    k_s : float
        Switching gain, N·m (>= 0).
    phi : float
        Boundary-layer width, N·m·s (>= 0; 0 is the paper's ``sgn``).
    """

    k_l: float = 1.2
    k_s: float = 1.2
    phi: float = 0.0

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.k_l"`` and so on."""
        _checks.nonnegative(f"{prefix}.k_l", self.k_l)
        _checks.nonnegative(f"{prefix}.k_s", self.k_s)
        _checks.nonnegative(f"{prefix}.phi", self.phi)


class SlidingMode:
    """The sliding variable (33) and the law (36), ``σ(0) = 0``.

    Parameters
    ----------
    settings : SmcSettings
    prefix : str
        Prefix of the field names in errors.
    """

    def __init__(self, settings: SmcSettings, prefix: str = "smc") -> None:
        settings.validate(prefix)
        self.settings = settings
        self.sigma = 0.0

    def step(self, sigma_dot: float, dt: float) -> float:
        """Integrate ``σ̇`` over ``dt`` (forward Euler, (33)) and return ``T_sliding`` (36).

        Raises
        ------
        NumericalError
            If ``sigma_dot`` is not finite (``σ`` is left as it was).
        """
        if not math.isfinite(sigma_dot):
            raise NumericalError("sliding variable rate is not finite")
        self.sigma += dt * sigma_dot
        return self.torque()

    def torque(self) -> float:
        """``T_sliding = −K_l σ − K_s sw(σ)`` at the current ``σ``, N·m."""
        s = self.sigma
        phi = self.settings.phi
        if phi > 0.0:
            sw = min(max(s / phi, -1.0), 1.0)
        elif s > 0.0:
            sw = 1.0
        elif s < 0.0:
            sw = -1.0
        else:
            sw = 0.0
        return -self.settings.k_l * s - self.settings.k_s * sw

    def reset(self) -> None:
        """Restart from ``σ = 0`` (on leaving the safe state)."""
        self.sigma = 0.0


# --- vim.rs -----------------------------------------------------------------------------


#: Most ticks IEAOB_v is propagated in one call while catching up (``vim::CATCHUP_SPAN``).
CATCHUP_SPAN = 10


@dataclass(frozen=True)
class VimSettings:
    """Settings of the VIM's environment identification and virtual slave.

    Parameters
    ----------
    contact_threshold : float
        Received ``T̂_e`` (N·m) above which a sample is fitted (>= 0).
    forgetting : float
        RLS forgetting factor per fitted sample, in ``(0, 1]``.
    p0 : float
        Initial RLS covariance (times the identity) and its cap, > 0.
    k_max : float
        Largest stiffness reported, N·m/rad (> 0).
    b_max : float
        Largest damping reported, N·m·s/rad (>= 0).
    max_catchup : int
        Most slave ticks IEAOB_v is propagated for one packet (>= 1).
    substeps : int
        Integration substeps of the virtual slave per tick (``1..=1000``).
    """

    contact_threshold: float = 5e-3
    forgetting: float = 0.999
    p0: float = 1e4
    k_max: float = 1e3
    b_max: float = 10.0
    max_catchup: int = 250
    substeps: int = 4

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.forgetting"`` and so on."""
        _checks.nonnegative(f"{prefix}.contact_threshold", self.contact_threshold)
        _checks.positive(f"{prefix}.forgetting", self.forgetting)
        if self.forgetting > 1.0:
            raise _checks._refuse(f"{prefix}.forgetting", self.forgetting, "must be in (0, 1]")
        _checks.positive(f"{prefix}.p0", self.p0)
        _checks.positive(f"{prefix}.k_max", self.k_max)
        _checks.nonnegative(f"{prefix}.b_max", self.b_max)
        _checks.integer_in(f"{prefix}.max_catchup", self.max_catchup, 1, 2**32 - 1)
        _checks.integer_in(f"{prefix}.substeps", self.substeps, 1, 1000)


class EnvironmentRls:
    """Recursive least squares of a unilateral spring–damper ``T = k q + c + b q̇``.

    ``θ = [k, c, b]`` starts at 0 with ``P = p0·I``; the contact position is
    ``x_c = −c/k``.

    Parameters
    ----------
    settings : VimSettings
    """

    def __init__(self, settings: VimSettings) -> None:
        self.theta: FloatArray = np.zeros(3)
        self.P: FloatArray = np.eye(3) * settings.p0
        self.lam = settings.forgetting
        self.p_cap = settings.p0
        self.k_max = settings.k_max
        self.b_max = settings.b_max
        self.fitted = 0

    def update(self, q: float, qd: float, t: float) -> None:
        """Fit one contact sample ``(q, q̇, T)``; a non-finite one is ignored.

        The covariance is divided by the forgetting factor only while no diagonal entry
        would then exceed ``p0`` (no wind-up in directions a static contact does not
        excite); the fit itself stays unconstrained, the bounds apply to the read-outs.
        """
        if not (math.isfinite(q) and math.isfinite(qd) and math.isfinite(t)):
            return
        phi = np.array([q, 1.0, qd])
        pphi = self.P @ phi
        denom = self.lam + float(phi @ pphi)
        if not (math.isfinite(denom) and denom > 0.0):
            return
        gain = pphi / denom
        err = t - float(phi @ self.theta)
        theta = self.theta + gain * err
        P = self.P - np.outer(gain, pphi)
        if float(np.max(np.diag(P))) / self.lam <= self.p_cap:
            P = P / self.lam
        P = (P + P.T) * 0.5
        if np.all(np.isfinite(theta)) and np.all(np.isfinite(P)):
            self.theta = theta
            self.P = P
            self.fitted += 1

    def torque(self, q: float, qd: float) -> float:
        """The predicted environment torque at ``(q, q̇)``, N·m: zero until identified,
        zero outside the contact position, never negative."""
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
    """The VIM: IEAOB_v, the virtual environment and the virtual slave (DESIGN §3.5).

    Parameters
    ----------
    settings : VimSettings
    gains : Gains
        The copy of the slave law's gains.
    observer : Ieaob
        IEAOB_v (side ``"slave"``); its ``dt`` is the tick.
    """

    def __init__(self, settings: VimSettings, gains: Gains, observer: Ieaob) -> None:
        settings.validate("vim")
        gains.validate("gains")
        self.settings = settings
        self.gains = gains
        self.dt = observer.dt
        self.ieaob = observer
        self.env = EnvironmentRls(settings)
        self._last: tuple[int, float] | None = None
        self.last_torque = 0.0
        self.q_v = 0.0
        self.qd_v = 0.0
        self.t_ve = 0.0
        self.truncated = 0
        self._out: dict[str, float] = {}
        self.param_sd = (0.0, 0.0, 0.0)
        self._refresh_outputs()

    def observe(self, packet: FeedbackPacket) -> None:
        """Take in a newly received slave packet: catch IEAOB_v up to its tick with the mean
        slave torque over the gap (from the impulses) and fuse its position, holding its
        parameters while the slave reports contact (``|T̂_e|`` above the threshold), then
        fit the environment if it is. Older or repeated packets are ignored. A numerical
        failure of the catch-up (which is then cut short) or of the update is recovered
        from (:meth:`Ieaob.recover`); IEAOB_v's health is checked after."""
        if self._last is not None:
            s, impulse_then = self._last
            if packet.seq <= s:
                return
            gap = packet.seq - s
        else:
            gap = packet.seq
            impulse_then = 0.0
        gap_f = float(gap)
        mean = (packet.impulse - impulse_then) / (gap_f * self.dt) if gap > 0 else packet.torque
        if gap > self.settings.max_catchup:
            self.truncated += 1
            n = self.settings.max_catchup
        else:
            n = gap
        u = mean if math.isfinite(mean) else packet.torque
        # Across the gap in spans of at most CATCHUP_SPAN ticks (``Vim::observe``).
        left = n
        while left > 0:
            span = min(left, CATCHUP_SPAN)
            try:
                self.ieaob.propagate(u, ticks=span)
            except (InputError, NumericalError):
                # A numerical failure across the gap: recover and start again from here.
                self.ieaob.recover()
                break
            left -= span
        # The slave reports contact: its wall is no random walk, hold the parameters.
        contact = abs(packet.t_e) > self.settings.contact_threshold
        try:
            self.ieaob.update_holding(packet.q, contact)
        except NumericalError:
            self.ieaob.recover()
        self.ieaob.check_health()
        self._last = (packet.seq, packet.impulse)
        self.last_torque = packet.torque
        if contact and packet.t_e > 0.0:
            self.env.update(packet.q, packet.qd, packet.t_e)

    def step(self, q_m: float, qd_m: float) -> float:
        """Advance the virtual slave one tick towards ``(q̂_m, q̂̇_m)``; return ``T̂_ve``.

        The copy of (24b) feeds the previous tick's ``T̂_ve`` forward, the friction fed
        forward cancels the model's own, and the velocity term is implicit.

        Raises
        ------
        InputError
            If the master estimate is not finite.
        NumericalError
            If the virtual slave's state is not finite.
        """
        if not (math.isfinite(q_m) and math.isfinite(qd_m)):
            raise InputError("master estimate must be finite", field="q_m")
        m = float(self.ieaob.x[2])
        h = self.dt / float(self.settings.substeps)
        q, qd = self.q_v, self.qd_v
        t_ve_prev = self.t_ve
        k_p, k_v = self.gains.k_p, self.gains.k_v
        for _ in range(self.settings.substeps):
            t_e = self.env.torque(q, qd)
            rest = k_p * (q_m - q) + k_v * qd_m + t_ve_prev - t_e
            qd = (m * qd + h * rest) / (m + h * k_v)
            q += h * qd
        if not (math.isfinite(q) and math.isfinite(qd)):
            raise NumericalError("virtual slave state is not finite")
        self.q_v = q
        self.qd_v = qd
        self.t_ve = self.env.torque(q, qd)
        self._refresh_outputs()
        return self.t_ve

    def _refresh_outputs(self) -> None:
        x = self.ieaob.x
        xc = self.env.contact_position()
        self.param_sd = param_sd(self.ieaob.P)
        self._out = {
            "q_v": self.q_v,
            "qd_v": self.qd_v,
            "t_ve": self.t_ve,
            "m_hat": float(x[2]),
            "vv_hat": float(x[3]),
            "vc_hat": float(x[4]),
            "qd_hat": float(x[1]),
            "qdd_hat": self.ieaob.acceleration(self.last_torque),
            "ke_hat": self.env.stiffness(),
            "xc_hat": math.nan if xc is None else xc,
            "be_hat": self.env.damping(),
        }

    def outputs(self) -> dict[str, float]:
        """What the VIM produced at its last :meth:`step` (keys as ``VimOutputs``)."""
        return dict(self._out)


# --- safety.rs --------------------------------------------------------------------------

_U32_MAX = 2**32 - 1


@dataclass(frozen=True)
class SafetySettings:
    """Settings of the measurement guard and the link watchdog (``SafetySettings``), shared
    by A1's master and slave (``docs/faults.md``).

    Parameters
    ----------
    t_max : float
        Silence (no fresh packet) after which a side enters its safe state, s (> 0; ``inf``
        turns the watchdog off).
    damping : float
        The master's damping in the safe state, N·m·s/rad (>= 0).
    ramp : float
        Time to blend back from the safe torque to the law's, s (>= 0).
    q_range : float
        Largest plausible ``|position|`` of a reading or a packet, rad (> 0).
    q_limit : float
        The working range of the soft limits, rad (``0 < q_limit < q_range``; the limits
        themselves, ``control/limits.rs``, are bookkeeping tested in Rust, not twinned).
    chi2 : float
        χ² gate on a reading's normalised innovation (> 0; ``inf`` turns it off).
    gate_floor : float
        Smallest ``|ν|`` the gate refuses, rad (>= 0).
    reacquire : int
        Consecutive gated readings after which the observer re-acquires (>= 1).
    frozen_ticks : int
        Identical readings after which a repeated one is frozen (0: off).
    recovery_limit : float
        Observer recoveries, leaking with the time constant :data:`RECOVERY_TAU`, beyond
        which the controller stops (> 0; ``inf``: never).
    """

    t_max: float = 0.25
    damping: float = 0.01
    ramp: float = 0.1
    q_range: float = math.pi
    q_limit: float = 1.0
    chi2: float = 25.0
    gate_floor: float = 0.05
    reacquire: int = 20
    frozen_ticks: int = 0
    recovery_limit: float = 5.0

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.t_max"`` and so on."""
        if not self.t_max > 0.0:
            raise _checks._refuse(f"{prefix}.t_max", self.t_max, "must be > 0")
        _checks.nonnegative(f"{prefix}.damping", self.damping)
        _checks.nonnegative(f"{prefix}.ramp", self.ramp)
        _checks.positive(f"{prefix}.q_range", self.q_range)
        _checks.positive(f"{prefix}.q_limit", self.q_limit)
        if not self.q_limit < self.q_range:
            raise _checks._refuse(
                f"{prefix}.q_limit", self.q_limit, f"must be < q_range = {self.q_range}"
            )
        if not self.chi2 > 0.0:
            raise _checks._refuse(f"{prefix}.chi2", self.chi2, "must be > 0")
        _checks.nonnegative(f"{prefix}.gate_floor", self.gate_floor)
        if self.reacquire == 0:
            raise _checks._refuse(f"{prefix}.reacquire", 0, "must be >= 1")
        if not self.recovery_limit > 0.0:
            raise _checks._refuse(
                f"{prefix}.recovery_limit", self.recovery_limit, "must be > 0 (inf allowed)"
            )

    @classmethod
    def of(cls, scenario: Mapping[str, Any]) -> SafetySettings:
        """The ``safety`` table of a scenario dict as ``config.rs`` reads it (the defaults
        for an absent table or key), validated."""
        t = scenario.get("safety")
        d = cls()
        if t is None:
            return d
        unknown = set(t) - {f.name for f in fields(cls)}
        if unknown:
            key = sorted(unknown)[0]
            raise ConfigError(
                f"invalid setting safety.{key}: unknown key", field=f"safety.{key}", value=key
            )
        kw: dict[str, Any] = {}
        for f in fields(cls):
            v = t.get(f.name)
            if v is None:
                continue
            if f.name in ("reacquire", "frozen_ticks"):
                kw[f.name] = _checks.integer_in(f"safety.{f.name}", v, 0, _U32_MAX)
            else:
                kw[f.name] = float(v)
        s = replace(d, **kw)
        s.validate("safety")
        return s


#: Time constant of the leak of :class:`EstimatorTrip`, s (``RECOVERY_TAU``).
RECOVERY_TAU = 1.0


class EstimatorTrip:
    """The estimator trip (``EstimatorTrip``): the observers' recoveries integrated with
    a leak of time constant :data:`RECOVERY_TAU`; past ``recovery_limit`` it fires, for
    good."""

    def __init__(self, settings: SafetySettings, dt: float) -> None:
        self.decay = math.exp(-dt / RECOVERY_TAU)
        self.limit = settings.recovery_limit
        self.load = 0.0
        self.seen = 0
        self.tripped = False

    def step(self, total: int) -> bool:
        """Take the total of recoveries so far; whether the trip has fired."""
        new = max(total - self.seen, 0)
        self.seen = total
        self.load = self.load * self.decay + float(new)
        if self.load > self.limit:
            self.tripped = True
        return self.tripped


def _tripped() -> NumericalError:
    return NumericalError(
        "the controller has stopped: its observers failed repeatedly (docs/faults.md, "
        "the estimator trip); hold the device from its encoder"
    )


# The guard's verdicts (``Screened``).
FUSE = "fuse"
REACQUIRE = "reacquire"
NON_FINITE = "non_finite"
OUT_OF_RANGE = "out_of_range"
FROZEN = "frozen"
GATED = "gated"


def _same_bits(a: float, b: float) -> bool:
    """``a.to_bits() == b.to_bits()`` for ``a`` finite: equal and of the same sign."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


class Guard:
    """The measurement guard (``Guard``): whether a reading may be fused.

    Parameters
    ----------
    settings : SafetySettings
    """

    def __init__(self, settings: SafetySettings) -> None:
        self.q_range = settings.q_range
        self.chi2 = settings.chi2
        self.gate_floor = settings.gate_floor
        self.reacquire = settings.reacquire
        self.frozen_ticks = settings.frozen_ticks
        self.last = math.nan
        self.same = 0
        self.gated_run = 0
        self.unfused_run = 0
        """Consecutive readings not fused."""
        self.counts: dict[str, int] = dict.fromkeys(
            ("non_finite", "out_of_range", "frozen", "gated", "reacquired"), 0
        )
        """What the guard decided so far (``GuardCounts``)."""

    def screen(self, y: float, q_prior: float, var: float) -> str:
        """Judge reading ``y`` against the prior position ``q_prior`` with variance ``var``
        (``P_qq + R``), count the verdict and return it (:data:`FUSE`, :data:`REACQUIRE`,
        :data:`NON_FINITE`, :data:`OUT_OF_RANGE`, :data:`FROZEN` or :data:`GATED`)."""
        if not math.isfinite(y):
            self.counts["non_finite"] += 1
            verdict = NON_FINITE
        elif abs(y) > self.q_range:
            self.counts["out_of_range"] += 1
            verdict = OUT_OF_RANGE
        else:
            self.same = self.same + 1 if _same_bits(y, self.last) else 0
            self.last = y
            nu = y - q_prior
            if self.frozen_ticks > 0 and self.same >= self.frozen_ticks:
                self.counts["frozen"] += 1
                verdict = FROZEN
            elif abs(nu) > self.gate_floor and (nu * nu > self.chi2 * var or math.isnan(var)):
                self.gated_run += 1
                if self.gated_run >= self.reacquire:
                    self.gated_run = 0
                    self.counts["reacquired"] += 1
                    verdict = REACQUIRE
                else:
                    self.counts["gated"] += 1
                    verdict = GATED
            else:
                self.gated_run = 0
                verdict = FUSE
        self.unfused_run = 0 if verdict in (FUSE, REACQUIRE) else self.unfused_run + 1
        return verdict


# The reasons of the safe state (``SafeReason``) and their codes.
SILENCE = "silence"
PEER_SILENT = "peer_silent"
SENSOR = "sensor"
SAFE_CODES = {SILENCE: 1.0, PEER_SILENT: 2.0, SENSOR: 3.0}
"""``SafeReason::code``: 1 silence, 2 peer silent, 3 sensor (0 is "not safe")."""


@dataclass(frozen=True)
class Mode:
    """What the watchdog decided for a tick's torque (``Mode``): ``kind`` ``"normal"``,
    ``"safe"`` (with its ``reason``) or ``"blend"`` (``alpha·law + (1 − alpha)·safe``)."""

    kind: str
    reason: str | None = None
    alpha: float = 1.0


_NORMAL = Mode("normal")


def _round_u32(x: float) -> int:
    """``x.round().min(u32::MAX as f64) as u32`` for ``x >= 0`` (half away from zero)."""
    if x >= float(_U32_MAX):
        return _U32_MAX
    r = math.floor(x)
    return int(r + 1 if x - r >= 0.5 else r)


class Watchdog:
    """The link watchdog and the safe-state bookkeeping of one side (``Watchdog``).

    Parameters
    ----------
    settings : SafetySettings
    dt : float
        Tick, s.
    """

    def __init__(self, settings: SafetySettings, dt: float) -> None:
        # The 1e-9 absorbs the rounding of t_max/dt (0.25 s at 1 ms is 250 ticks).
        self.t_max_ticks = settings.t_max / dt + 1e-9
        self.ramp_ticks = _round_u32(settings.ramp / dt)
        self.silence = 0
        self.state: str | None = None
        """The reason of the safe state the side is in, ``None`` when it is not."""
        self.ramp = 0
        self.entries = 0
        self.safe_ticks = 0
        self.last_entry: tuple[int, str] | None = None

    def heard(self, fresh: bool) -> None:
        """A fresh packet arrived this tick, or not. Call once per tick first."""
        self.silence = 0 if fresh else self.silence + 1

    def link_up(self) -> bool:
        """Whether this side hears its peer (what its packets' ``link_up`` says)."""
        return float(self.silence) <= self.t_max_ticks

    def decide(self, tick: int, peer_link_up: bool, unfused_run: int) -> Mode:
        """This tick's mode from the peer's ``link_up`` and the run of readings not
        fused."""
        if not self.link_up():
            cause: str | None = SILENCE
        elif not peer_link_up:
            cause = PEER_SILENT
        elif float(unfused_run) > self.t_max_ticks:
            cause = SENSOR
        else:
            cause = None
        if self.state is None and cause is not None:
            self.entries += 1
            self.last_entry = (tick, cause)
            self.state = cause
        elif self.state is not None and cause is not None:
            self.state = cause
        elif self.state is not None:
            self.state = None
            self.ramp = self.ramp_ticks
        if self.state is not None:
            self.safe_ticks += 1
            return Mode("safe", self.state)
        if self.ramp > 0:
            a = 1.0 - float(self.ramp) / float(self.ramp_ticks + 1)
            self.ramp -= 1
            return Mode("blend", alpha=a)
        return _NORMAL

    def code(self) -> float:
        """The ``safe`` output: 0 normal, else the reason's code."""
        return 0.0 if self.state is None else SAFE_CODES[self.state]


def fuse_guarded(ieaob: Ieaob, guard: Guard, y: float) -> FloatArray:
    """Screen ``y`` with ``guard`` and fuse it into ``ieaob`` if it passes, re-acquiring
    first if the guard says so (``safety::Supervisor::fuse``); a numerical failure of the
    update is recovered from and the reading dropped. Returns the posterior."""
    q_prior = float(ieaob._x[0])
    var = float(ieaob._P[0, 0] + ieaob._R[0, 0])
    verdict = guard.screen(y, q_prior, var)
    if verdict == REACQUIRE:
        ieaob.reacquire(y - q_prior)
    fused = verdict in (FUSE, REACQUIRE)
    try:
        ieaob.update(y if fused else math.nan)
    except NumericalError:
        ieaob.recover()
    return ieaob.x


#: Longest time, s, a safe state damps the last fused velocity (``limits::BLIND``).
BLIND = 1.0


def blind_torque(
    safety: SafetySettings, dt: float, unfused_run: int, qd_last: float
) -> float | None:
    """``Supervisor::blind``: ``None`` when this tick's reading was fused; else the safe
    torque without one, ``−damping·qd_last`` for up to ``min(t_max, BLIND)`` of unfused
    readings, then 0."""
    if unfused_run == 0:
        return None
    if float(unfused_run) <= min(safety.t_max, BLIND) / dt:
        return -safety.damping * qd_last
    return 0.0


def propagate_recovering(ieaob: Ieaob, torque: float) -> None:
    """Propagate ``ieaob`` with ``torque``; on a failure recover and try once more
    (``master::propagate_recovering``)."""
    try:
        ieaob.propagate(torque)
    except (InputError, NumericalError):
        ieaob.recover()
        ieaob.propagate(torque)


def _counters(
    rejected: int, guard: Guard, watchdog: Watchdog, ieaob: Ieaob, health_faults: int
) -> dict[str, int]:
    """What ``teleop_asp._core.Master.counters()`` / ``Slave.counters()`` return for A1."""
    return {
        "packets_rejected": rejected,
        **guard.counts,
        "safe_entries": watchdog.entries,
        "safe_ticks": watchdog.safe_ticks,
        "recoveries": ieaob.recoveries,
        "health_faults": health_faults,
    }


# --- master.rs, slave.rs ----------------------------------------------------------------

MASTER_OUTPUTS = (
    "q_hat", "qd_hat", "t_h_hat", "m_hat", "vv_hat", "vc_hat", "qdd_hat", "tau_hat",
    "t_e_recv", "t_ve", "t_ve_delayed", "t_fb", "t_sliding", "sigma", "torque", "q_v",
    "qd_v", "m_hat_v", "vv_hat_v", "vc_hat_v", "qd_hat_v", "qdd_hat_v", "ke_hat", "xc_hat",
    "be_hat", "safe",
)  # fmt: skip
"""The keys of :meth:`Master.outputs`, as ``teleop_asp._core.Master.outputs()``."""

SLAVE_OUTPUTS = (
    "q_hat", "qd_hat", "t_e_hat", "m_hat", "vv_hat", "vc_hat", "qdd_hat", "q_ref", "qd_ref",
    "torque", "safe",
)  # fmt: skip
"""The keys of :meth:`Slave.outputs`, as ``teleop_asp._core.Slave.outputs()``."""


def _observer(t: Mapping[str, Any], side: str, dt: float, prefix: str) -> Ieaob:
    """An IEAOB from its scenario table, as ``config.rs`` reads it (``m_min`` 1e-5)."""
    try:
        return Ieaob(
            side,
            dt,
            t["x0"],
            t["q"],
            t["r"],
            t["p0"],
            eps=t["eps"],
            m_min=M_MIN,
            detect=t["detect"],
            cusum_drift=t["cusum_drift"],
            cusum_threshold=t["cusum_threshold"],
            jump_var_q=t["jump_var_q"],
            jump_var_qd=t["jump_var_qd"],
            jump_var_t=t["jump_var_t"],
            refractory=t["refractory"],
            learn_gate=t.get("learn_gate"),
            contact_q_t=t.get("contact_q_t"),
        )
    except (ConfigError, InputError) as e:
        raise _prefixed(prefix, e) from None


def _delay_observer(t: Mapping[str, Any], dt: float) -> DelayObserver:
    try:
        return DelayObserver(
            t["order"],
            dt,
            t["tau0"],
            t["tau_min"],
            t["tau_max"],
            t["q"],
            t["r"],
            t["p0"],
            reacquire=t["reacquire"],
            bank_size=t["bank_size"],
            bank_window=t["bank_window"],
            detect_window=t["detect_window"],
            detect_threshold=t["detect_threshold"],
            holdoff=t["holdoff"],
        )
    except (ConfigError, InputError) as e:
        raise _prefixed("delay_observer", e) from None


def _torque_limit(v: float) -> float:
    limit = float(v)
    if limit != math.inf:
        _checks.positive("torque_limit", limit)
    return limit


def _gains(t: Mapping[str, Any]) -> Gains:
    g = Gains(k_p=float(t["k_p"]), k_v=float(t["k_v"]), k_f=float(t["k_f"]))
    g.validate("gains")
    return g


class Master:
    """The master side of A1 (or of direct force reflection, with the predictor off).

    Built from a scenario dict (:meth:`teleop_asp.scenario.Scenario.to_dict`) as
    ``teleop_asp._core.Master`` is: controller ``"a1"`` runs the Smith predictor and, if
    ``smc.enabled``, the sliding term; ``"direct"`` neither. Observers ``ieaob_m`` and
    ``ieaob_v`` (``x0`` None: the side's printed default; optional ``learn_gate``),
    ``delay_observer``, ``vim``, ``gains``, the torque limit of ``master_device``, and the
    measurement guard and link watchdog of ``safety`` (the defaults if it is absent).

    Parameters
    ----------
    scenario : mapping
        The scenario dict.

    Raises
    ------
    ConfigError
        Naming the first invalid setting as the Rust core does (``"gains.k_f"``,
        ``"ieaob_m.q[5]"``, ``"delay_observer.tau0"``, ``"vim.forgetting"``,
        ``"safety.t_max"``, ...).
    """

    def __init__(self, scenario: Mapping[str, Any]) -> None:
        dt = float(scenario["dt"])
        controller = scenario["controller"]
        if controller not in ("a1", "direct"):
            raise ConfigError(
                f"invalid setting controller = {controller}: must be one of 'a1', 'direct'",
                field="controller",
                value=str(controller),
            )
        self.asp = controller == "a1"
        smc_t = scenario["smc"]
        smc = (
            SmcSettings(float(smc_t["k_l"]), float(smc_t["k_s"]), float(smc_t["phi"]))
            if self.asp and smc_t["enabled"]
            else None
        )
        self.safety = SafetySettings.of(scenario)
        self.gains = _gains(scenario["gains"])
        self.torque_limit = _torque_limit(scenario["master_device"]["torque_limit"])
        self.dt = dt
        self.ieaob = _observer(scenario["ieaob_m"], "master", dt, "ieaob_m")
        self.delay = _delay_observer(scenario["delay_observer"], dt)
        v = scenario["vim"]
        vim_settings = VimSettings(
            contact_threshold=float(v["contact_threshold"]),
            forgetting=float(v["forgetting"]),
            p0=float(v["p0"]),
            k_max=float(v["k_max"]),
            b_max=float(v["b_max"]),
            max_catchup=v["max_catchup"],
            substeps=v["substeps"],
        )
        vim_settings.validate("vim")
        self.vim = Vim(
            vim_settings, self.gains, _observer(scenario["ieaob_v"], "slave", dt, "ieaob_v")
        )
        self.smc = None if smc is None else SlidingMode(smc, "smc")
        self.line = DelayLine(self.delay.tau_max, dt, 0.0)
        self.held: FeedbackPacket | None = None
        self.torque = 0.0
        self.tick = 0
        self.last_fused_qd = 0.0
        self.guard = Guard(self.safety)
        self.watchdog = Watchdog(self.safety, dt)
        self.trip = EstimatorTrip(self.safety, dt)
        self.rejected = 0
        """Packets dropped as implausible."""
        self.health_faults = 0
        """Ticks on which IEAOB_m's health check failed (each followed by its recovery)."""
        # Before the first tick, as Rust's `MasterOutputs::default()`: all zero.
        self._out: dict[str, float] = dict.fromkeys(MASTER_OUTPUTS, 0.0)
        self.param_sd = (0.0, 0.0, 0.0)
        """Standard deviations of ``M̂_m``, ``v̂_vm``, ``v̂_cm`` after the last tick."""

    @property
    def x(self) -> FloatArray:
        """IEAOB_m's state estimate ``[q, q̇, M, v_v, v_c, T_h]``, shape (6,)."""
        return self.ieaob.x

    def step(self, y: float, packet: FeedbackPacket | None = None) -> tuple[float, ForwardPacket]:
        """One tick (``Master::step``).

        1. a packet with a position (or echo) beyond ``q_range``, or not plausible
        (:meth:`FeedbackPacket.valid`), is dropped and counted in ``rejected``; one
        fresher than the one held replaces it and is given to the VIM; the watchdog hears
        whether one did; 2. the guard screens ``y`` and IEAOB_m fuses it if it passes
        (:func:`fuse_guarded`); the watchdog decides the mode; 3. the delay observer
        takes ``u = q̂_m`` and the echo held (none in the safe state); 4. the VIM
        advances, its history gives ``T̂_ve(t − τ̂)``; 5. ``T_fb``; 6. the sliding term
        (off, ``σ = 0``, in the safe state and the blend back); 7. (24a), clamped; in the
        safe state ``−damping·q̂̇_m`` instead, blended back over the ramp; IEAOB_m is
        propagated with it (:func:`propagate_recovering`), its health checked and its
        recoveries taken into the estimator trip.

        Parameters
        ----------
        y : float
            Encoder reading, rad (one the guard refuses is not fused).
        packet : FeedbackPacket or None
            A slave packet that arrived this tick (one no fresher than the one held is
            ignored, an implausible one dropped and counted).

        Returns
        -------
        torque : float
            N·m.
        packet : ForwardPacket
            The packet to send.

        Raises
        ------
        NumericalError
            A non-finite torque, a failure the recoveries cannot mend, or the estimator
            trip (then on every later call).
        """
        if self.trip.tripped:
            raise _tripped()
        fresh = False
        if packet is not None:
            q_range = self.safety.q_range
            e = packet.echo
            in_range = abs(packet.q) <= q_range and (e is None or abs(e.q) <= q_range)
            if not (in_range and packet.valid(False)):
                self.rejected += 1
            else:
                self.held, fresh = hold_freshest(self.held, packet)
                if fresh:
                    self.vim.observe(packet)
        self.watchdog.heard(fresh)

        u_prev = self.torque
        x = fuse_guarded(self.ieaob, self.guard, y)
        q, qd, m, vv, vc, t_h = (float(v) for v in x)
        if self.guard.unfused_run == 0:
            self.last_fused_qd = qd
        qdd = self.ieaob.acceleration(u_prev)
        held = self.held
        peer_up = held is None or held.link_up
        mode = self.watchdog.decide(self.tick, peer_up, self.guard.unfused_run)
        safe = mode.kind == "safe"

        # (19)–(20): the echo held is the master sample the round trip ago; stale and not
        # used in the safe state.
        live = not safe and held is not None and held.echo is not None
        echo = held.echo.q if live and held is not None and held.echo is not None else math.nan
        tau = self.delay.step(q, echo)

        t_ve = self.vim.step(q, qd)
        self.line.push(t_ve)
        t_ve_delayed = self.line.at(tau)
        t_e_recv = 0.0 if held is None else held.t_e

        if self.asp:
            t_fb = smith_feedback(t_ve, t_e_recv, t_ve_delayed)
            # (33) with (32): σ̇ = M q̈/K_f − T̂_h + T̂_ve; off (σ = 0) in the safe state
            # and the blend back.
            if self.smc is None:
                t_sliding = 0.0
            elif mode.kind == "normal":
                t_sliding = self.smc.step(m * qdd / self.gains.k_f - t_h + t_ve, self.dt)
            else:
                self.smc.reset()
                t_sliding = 0.0
        else:
            t_fb, t_sliding = t_e_recv, 0.0

        # (24a) as DESIGN §3.3 reads it.
        raw = (
            self.gains.k_f * (t_h - t_fb + t_sliding)
            - t_h
            + friction(vv, vc, qd, self.ieaob.eps)
        )
        if not math.isfinite(raw) and not safe:
            raise NumericalError("master torque is not finite")
        law = clamp_torque(raw if math.isfinite(raw) else 0.0, self.torque_limit)
        # The safe state: damping only, no force feedback; without a fused reading, no
        # torque from the prediction.
        blind = blind_torque(self.safety, self.dt, self.guard.unfused_run, self.last_fused_qd)
        damp = clamp_torque(
            -self.safety.damping * qd if blind is None else blind, self.torque_limit
        )
        if mode.kind == "normal":
            torque = law
        elif mode.kind == "safe":
            torque = damp
        else:
            a = mode.alpha
            torque = clamp_torque(a * law + (1.0 - a) * damp, self.torque_limit)
        propagate_recovering(self.ieaob, torque)
        if self.ieaob.check_health() is not None:
            self.health_faults += 1
        failures = (
            self.ieaob.recoveries - self.guard.counts["reacquired"] + self.vim.ieaob.recoveries
        )
        if self.trip.step(failures):
            raise _tripped()
        self.torque = torque
        self.param_sd = param_sd(self.ieaob.P)
        vo = self.vim.outputs()
        self._out = {
            "q_hat": q,
            "qd_hat": qd,
            "t_h_hat": t_h,
            "m_hat": m,
            "vv_hat": vv,
            "vc_hat": vc,
            "qdd_hat": qdd,
            "tau_hat": tau,
            "t_e_recv": t_e_recv,
            "t_ve": vo["t_ve"],
            "t_ve_delayed": t_ve_delayed,
            "t_fb": t_fb,
            "t_sliding": t_sliding,
            "sigma": 0.0 if self.smc is None else self.smc.sigma,
            "torque": torque,
            "safe": self.watchdog.code(),
            "q_v": vo["q_v"],
            "qd_v": vo["qd_v"],
            "m_hat_v": vo["m_hat"],
            "vv_hat_v": vo["vv_hat"],
            "vc_hat_v": vo["vc_hat"],
            "qd_hat_v": vo["qd_hat"],
            "qdd_hat_v": vo["qdd_hat"],
            "ke_hat": vo["ke_hat"],
            "xc_hat": vo["xc_hat"],
            "be_hat": vo["be_hat"],
        }
        out = ForwardPacket(
            seq=self.tick,
            sent=float(self.tick) * self.dt,
            q=q,
            qd=qd,
            link_up=self.watchdog.link_up(),
        )
        self.tick += 1
        return torque, out

    def outputs(self) -> dict[str, float]:
        """This tick's outputs, with the keys of ``teleop_asp._core.Master.outputs()``."""
        return dict(self._out)

    def counters(self) -> dict[str, int]:
        """What the fault handling counted, as ``teleop_asp._core.Master.counters()``."""
        return _counters(self.rejected, self.guard, self.watchdog, self.ieaob, self.health_faults)


class Slave:
    """The slave side: IEAOB_s and the PD law (24b).

    ``T_s = K_p (q̂_m,r − q̂_s) + K_v (q̂̇_m,r − q̂̇_s) + T̂_e + T̂_fs``, the master's estimate as
    last received (before the first packet: hold the current position). In the safe state
    ``T_s = K_p (q_hold − q̂_s) − K_v q̂̇_s + T̂_fs``, ``q_hold`` the position on entry.

    Parameters
    ----------
    scenario : mapping
        The scenario dict: ``gains``, ``ieaob_s`` (optional ``learn_gate``), ``dt``,
        ``slave_device.torque_limit`` and ``safety``.
    """

    def __init__(self, scenario: Mapping[str, Any]) -> None:
        dt = float(scenario["dt"])
        self.safety = SafetySettings.of(scenario)
        self.gains = _gains(scenario["gains"])
        self.torque_limit = _torque_limit(scenario["slave_device"]["torque_limit"])
        self.dt = dt
        self.ieaob = _observer(scenario["ieaob_s"], "slave", dt, "ieaob_s")
        self.held: ForwardPacket | None = None
        self.impulse = 0.0
        self.tick = 0
        self.last_fused_qd = 0.0
        self.guard = Guard(self.safety)
        self.watchdog = Watchdog(self.safety, dt)
        self.trip = EstimatorTrip(self.safety, dt)
        self.rejected = 0
        """Packets dropped as implausible."""
        self.health_faults = 0
        """Ticks on which IEAOB_s's health check failed (each followed by its recovery)."""
        self.hold: float | None = None
        self.entries_seen = 0
        """The position held in the safe state (latched on entry, cleared in the normal
        mode)."""
        # Before the first tick, as Rust's `SlaveOutputs::default()`: all zero.
        self._out: dict[str, float] = dict.fromkeys(SLAVE_OUTPUTS, 0.0)
        self.param_sd = (0.0, 0.0, 0.0)
        """Standard deviations of ``M̂_s``, ``v̂_vs``, ``v̂_cs`` after the last tick."""

    @property
    def x(self) -> FloatArray:
        """IEAOB_s's state estimate ``[q, q̇, M, v_v, v_c, T_e]``, shape (6,)."""
        return self.ieaob.x

    def step(self, y: float, packet: ForwardPacket | None = None) -> tuple[float, FeedbackPacket]:
        """One tick (``Slave::step``): take the packet (one with ``|q|`` beyond ``q_range``
        or implausible is dropped and counted), screen and fuse ``y``, decide the mode,
        (24b) from the posterior (the hold torque in the safe state, blended back over the
        ramp), propagate, check IEAOB_s's health.

        Parameters
        ----------
        y : float
            Encoder reading, rad (one the guard refuses is not fused).
        packet : ForwardPacket or None
            A master packet that arrived this tick (an older one than held is ignored, an
            implausible one dropped and counted).

        Returns
        -------
        torque : float
            N·m.
        packet : FeedbackPacket
            The packet to send, echoing the master packet held.

        Raises
        ------
        NumericalError
            A non-finite torque, a failure the recoveries cannot mend, or the estimator
            trip (then on every later call).
        """
        if self.trip.tripped:
            raise _tripped()
        fresh = False
        if packet is not None:
            if abs(packet.q) > self.safety.q_range or not packet.valid(False):
                self.rejected += 1
            else:
                self.held, fresh = hold_freshest(self.held, packet)
        self.watchdog.heard(fresh)
        x = fuse_guarded(self.ieaob, self.guard, y)
        q, qd, m, vv, vc, t_e = (float(v) for v in x)
        if self.guard.unfused_run == 0:
            self.last_fused_qd = qd
        held = self.held
        peer_up = held is None or held.link_up
        mode = self.watchdog.decide(self.tick, peer_up, self.guard.unfused_run)
        f = friction(vv, vc, qd, self.ieaob.eps)
        # Before the first master sample: hold the current position.
        q_ref, qd_ref = (q, 0.0) if held is None else (held.q, held.qd)
        # (24b).
        raw = self.gains.k_p * (q_ref - q) + self.gains.k_v * (qd_ref - qd) + t_e + f
        if not math.isfinite(raw) and mode.kind != "safe":
            raise NumericalError("slave torque is not finite")
        law = clamp_torque(raw if math.isfinite(raw) else 0.0, self.torque_limit)
        # The safe state: hold the position of entry with the PD, no T̂_e fed forward; a
        # new entry (even during a blend back) takes a new position.
        if self.watchdog.entries != self.entries_seen:
            self.entries_seen = self.watchdog.entries
            self.hold = None
        if mode.kind == "safe":
            if self.hold is None:
                self.hold = q
            q_hold = self.hold
        else:
            q_hold = q if self.hold is None else self.hold
        blind = blind_torque(self.safety, self.dt, self.guard.unfused_run, self.last_fused_qd)
        hold = clamp_torque(
            self.gains.k_p * (q_hold - q) - self.gains.k_v * qd + f if blind is None else blind,
            self.torque_limit,
        )
        if mode.kind == "normal":
            torque = law
        elif mode.kind == "safe":
            torque = hold
        else:
            a = mode.alpha
            torque = clamp_torque(a * law + (1.0 - a) * hold, self.torque_limit)
        if mode.kind == "normal":
            self.hold = None
        qdd = self.ieaob.acceleration(torque)
        propagate_recovering(self.ieaob, torque)
        if self.ieaob.check_health() is not None:
            self.health_faults += 1
        if self.trip.step(self.ieaob.recoveries - self.guard.counts["reacquired"]):
            raise _tripped()
        self.param_sd = param_sd(self.ieaob.P)
        self._out = {
            "q_hat": q,
            "qd_hat": qd,
            "t_e_hat": t_e,
            "m_hat": m,
            "vv_hat": vv,
            "vc_hat": vc,
            "qdd_hat": qdd,
            "q_ref": math.nan if held is None else held.q,
            "qd_ref": math.nan if held is None else held.qd,
            "torque": torque,
            "safe": self.watchdog.code(),
        }
        out = FeedbackPacket(
            seq=self.tick,
            sent=float(self.tick) * self.dt,
            q=q,
            qd=qd,
            t_e=t_e,
            torque=torque,
            impulse=self.impulse,
            echo=None if held is None else Echo(seq=held.seq, sent=held.sent, q=held.q),
            link_up=self.watchdog.link_up(),
        )
        self.impulse += torque * self.dt
        self.tick += 1
        return torque, out

    def outputs(self) -> dict[str, float]:
        """This tick's outputs, with the keys of ``teleop_asp._core.Slave.outputs()``."""
        return dict(self._out)

    def counters(self) -> dict[str, int]:
        """What the fault handling counted, as ``teleop_asp._core.Slave.counters()``."""
        return _counters(self.rejected, self.guard, self.watchdog, self.ieaob, self.health_faults)
