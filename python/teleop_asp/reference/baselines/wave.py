"""NumPy twin of ``crates/teleop-core/src/control/baselines/wave.rs``: wave variables
(Niemeyer and Slotine) over a packet channel, with the joint observer that the wave and
TDPA baselines share.

One class or function per Rust item, in the same order of operations, so that the two
agree to rounding:

* :class:`Common` (``baselines/mod.rs``): what every baseline shares with A1;
* :class:`ForwardPacket`, :class:`FeedbackPacket` (``packet.rs``, with ``aux``);
* :class:`ObserverSettings`, :class:`JointObserver`: a fixed-gain observer of
  ``[q, q̇, d]`` (position, velocity, external torque) on the model joint, its three
  error poles at ``exp(−ω_o dt)``;
* :class:`WaveSettings`, :class:`WaveSender`, :class:`WaveReceiver`: encoding, and the
  reconstruction of a received wave (``√(1 − Ṫ)`` scaling, a passive low-pass, drift
  correction on the wave integral, the energy limit);
* :class:`WaveMaster`, :class:`WaveSlave`: the two ends.

Sign convention (power into the channel at each end, ``docs/baselines/wave.md``):
the master sends ``u_m = (b q̇_m + τ_m)/√(2b)`` and reads ``τ_m = b q̇_m − √(2b) v_m``,
``τ_m`` the force the channel resists the master with (it applies ``T_m = −τ_m``); the
slave reads ``u_s`` and returns ``v_s = (b q̇_sd − τ_s)/√(2b)``, ``τ_s`` the force the
channel pushes the slave's servo with at the velocity ``q̇_sd`` (it applies ``T_s = τ_s``).
Then ``q̇_m τ_m = ½(u_m² − v_m²)`` flows into the channel and ``q̇_sd τ_s = ½(u_s² − v_s²)``
out of it.

Aux slots: forward ``[u_m, ∫u_m dt, ∫½u_m² dt, τ_m]``; feedback
``[v_s, ∫v_s dt, ∫½v_s² dt, τ_s]`` (the integrals over the sender's ticks up to and
including this one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ...errors import ConfigError, NumericalError
from .. import _checks
from ..controllers import (
    PACKET_MAX,
    Echo,
    FeedbackPacket,
    ForwardPacket,
    Gains,
    clamp_torque,
    friction,
    hold_freshest,
    screen,
)

__all__ = [
    "AUX",
    "Common",
    "Echo",
    "FeedbackPacket",
    "ForwardPacket",
    "JointObserver",
    "MasterOutputs",
    "ObserverSettings",
    "SlaveOutputs",
    "WaveMaster",
    "WaveReceiver",
    "WaveSender",
    "WaveSettings",
    "WaveSlave",
    "observer_gains",
    "plausible_reading",
    "wave_decode_slave",
    "wave_master_force",
]

AUX = 4
"""Number of controller-specific values a packet carries (``packet::AUX``)."""

Aux = tuple[float, float, float, float]

NAN = math.nan


# --- baselines/mod.rs ---------------------------------------------------------------------


@dataclass(frozen=True)
class Common:
    """What every baseline shares with A1 on the same plant (``baselines::Common``).

    Parameters
    ----------
    dt : float
        Tick, s.
    gains : Gains
        The printed ``K_p``, ``K_v``, ``K_f``.
    master_inertia, master_vv, master_vc : float
        The master's model.
    slave_inertia, slave_vv, slave_vc : float
        The slave's model (20 % low in the paper).
    master_torque_limit, slave_torque_limit : float
        N·m (> 0, may be infinite).
    """

    dt: float = 1e-3
    gains: Gains = field(default_factory=Gains)
    master_inertia: float = 5e-3
    master_vv: float = -1.5e-3
    master_vc: float = 1e-3
    slave_inertia: float = 4e-3
    slave_vv: float = -1.2e-3
    slave_vc: float = 0.8e-3
    master_torque_limit: float = 0.5
    slave_torque_limit: float = 0.5

    @classmethod
    def paper(cls) -> Common:
        """The paper's experiment (``Common::paper``)."""
        return cls()

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.dt"`` and so on."""
        _checks.positive(f"{prefix}.dt", self.dt)
        self.gains.validate(f"{prefix}.gains")
        _checks.positive(f"{prefix}.master_inertia", self.master_inertia)
        _checks.positive(f"{prefix}.slave_inertia", self.slave_inertia)
        for name, v in (
            ("master_vv", self.master_vv),
            ("master_vc", self.master_vc),
            ("slave_vv", self.slave_vv),
            ("slave_vc", self.slave_vc),
        ):
            _checks.finite(f"{prefix}.{name}", v)
        for name, v in (
            ("master_torque_limit", self.master_torque_limit),
            ("slave_torque_limit", self.slave_torque_limit),
        ):
            if v != math.inf:
                _checks.positive(f"{prefix}.{name}", v)


# --- packets (packet.rs) ------------------------------------------------------------------


@dataclass
class MasterOutputs:
    """What a baseline master computed this tick (the fields of ``MasterOutputs`` it has;
    every other field of the Rust struct is NaN)."""

    q_hat: float = NAN
    qd_hat: float = NAN
    t_h_hat: float = NAN
    t_e_recv: float = NAN
    t_fb: float = NAN
    torque: float = NAN


@dataclass
class SlaveOutputs:
    """What a baseline slave computed this tick (the fields of ``SlaveOutputs`` it has)."""

    q_hat: float = NAN
    qd_hat: float = NAN
    t_e_hat: float = NAN
    q_ref: float = NAN
    qd_ref: float = NAN
    torque: float = NAN


def plausible_reading(y: float) -> bool:
    """Whether an encoder reading is used (``wave::plausible_reading``): finite and within
    :data:`~teleop_asp.reference.controllers.PACKET_MAX` in magnitude. Every baseline
    treats any other reading as missing, exactly like a NaN one."""
    return abs(y) <= PACKET_MAX


# --- the joint observer -------------------------------------------------------------------


@dataclass(frozen=True)
class ObserverSettings:
    """The joint observer's settings (``ObserverSettings``).

    Parameters
    ----------
    bandwidth : float
        ``ω_o``, rad/s (> 0): the three poles of the estimation error sit at
        ``exp(−ω_o dt)``. *[inferred]* 80 rad/s.
    eps : float
        Smoothing velocity of the modelled Coulomb friction's sign, rad/s (> 0; A1's
        ``1e-3``).
    """

    bandwidth: float = 80.0
    eps: float = 1e-3

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.bandwidth"`` or ``"{prefix}.eps"``."""
        _checks.positive(f"{prefix}.bandwidth", self.bandwidth)
        _checks.positive(f"{prefix}.eps", self.eps)


def observer_gains(bandwidth: float, inertia: float, dt: float) -> tuple[float, float, float]:
    """The gains ``(l₁, l₂, l₃)`` that put the error poles of :class:`JointObserver` at
    ``p = exp(−ω_o dt)`` (thrice).

    The error of the current-estimate observer evolves as ``(I − L C) A``, ``A`` the
    tick of the model ``[q, q̇, d]`` (``d`` entering as ``d/M``), ``C = [1, 0, 0]``;
    matching its characteristic polynomial with ``(z − p)³`` gives
    ``l₁ = 1 − p³``, ``l₂ = 3(1 − p)²(1 + p)/(2 dt)``, ``l₃ = M (1 − p)³/dt²``.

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
    tuple of float
        ``(l₁, l₂ [1/s], l₃ [N·m/rad])``.
    """
    p = math.exp(-bandwidth * dt)
    c = 1.0 - p
    return (1.0 - p * p * p, 3.0 * c * c * (1.0 + p) / (2.0 * dt), inertia * c * c * c / (dt * dt))


class JointObserver:
    """A fixed-gain observer of ``[q, q̇, d]`` on the model joint (``JointObserver``).

    The model is ``M q̈ + T_f(q̇) = u + d``: ``d`` is the external torque as it enters
    (37), ``+T_h`` at the master, ``−T_e`` at the slave, held constant over a tick;
    ``T_f`` is (23) with the model's coefficients and the smooth sign. The first finite
    reading sets ``q``; a non-finite one skips the update (the prediction stands).

    Parameters
    ----------
    settings : ObserverSettings
    inertia, vv, vc : float
        The model joint (``Common``'s values for the side).
    dt : float
        Tick, s.
    prefix : str
        Prefix of the field names in errors.
    """

    def __init__(
        self,
        settings: ObserverSettings,
        inertia: float,
        vv: float,
        vc: float,
        dt: float,
        prefix: str,
    ) -> None:
        settings.validate(prefix)
        _checks.positive(f"{prefix}.inertia", inertia)
        _checks.positive(f"{prefix}.dt", dt)
        self.m = inertia
        self.vv = vv
        self.vc = vc
        self.eps = settings.eps
        self.dt = dt
        self.l = observer_gains(settings.bandwidth, inertia, dt)
        self.x = [0.0, 0.0, 0.0]
        self.started = False

    def update(self, y: float) -> None:
        """Fuse the encoder reading ``y`` (skipped unless :func:`plausible_reading`)."""
        if not plausible_reading(y):
            return
        if not self.started:
            self.x[0] = y
            self.started = True
            return
        e = y - self.x[0]
        self.x[0] += self.l[0] * e
        self.x[1] += self.l[1] * e
        self.x[2] += self.l[2] * e

    def propagate(self, u: float) -> None:
        """Predict over one tick with the torque ``u`` applied (exact for constant
        acceleration)."""
        q, qd, d = self.x
        a = (u + d - friction(self.vv, self.vc, qd, self.eps)) / self.m
        self.x[0] = q + self.dt * qd + 0.5 * self.dt * self.dt * a
        self.x[1] = qd + self.dt * a

    @property
    def q(self) -> float:
        """``q̂``, rad."""
        return self.x[0]

    @property
    def qd(self) -> float:
        """``q̂̇``, rad/s."""
        return self.x[1]

    @property
    def d(self) -> float:
        """``d̂``, N·m (external torque as it enters the model)."""
        return self.x[2]


# --- waves ------------------------------------------------------------------------------


@dataclass(frozen=True)
class WaveSettings:
    """Wave-variable settings (``WaveSettings``), all *[inferred]* (see the docs).

    Parameters
    ----------
    b : float
        Wave impedance, N·m·s/rad (> 0); 0.1.
    rate_window : int
        Ticks over which ``Ṫ`` is estimated from the held packets' send times
        (0: no ``√(1 − Ṫ)`` scaling; at most 100 000); 1.
    filter_cutoff : float
        Cut-off of the low-pass on received waves, rad/s (>= 0; 0: no filter); 30.
    drift_gain : float
        Gain of the wave-integral drift correction, 1/s (>= 0, ``λ dt <= 1``; 0: none); 5.
    energy_limit : bool
        Never let a receiver put out more wave energy than it was sent; on.
    observer : ObserverSettings
        The joint observer of both ends.
    """

    b: float = 0.1
    rate_window: int = 1
    filter_cutoff: float = 30.0
    drift_gain: float = 5.0
    energy_limit: bool = True
    observer: ObserverSettings = field(default_factory=ObserverSettings)

    @classmethod
    def paper(cls) -> WaveSettings:
        """The defaults (``WaveSettings::paper``)."""
        return cls()

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.b"`` and so on."""
        _checks.positive(f"{prefix}.b", self.b)
        _checks.integer_in(f"{prefix}.rate_window", self.rate_window, 0, MAX_RATE_WINDOW)
        _checks.nonnegative(f"{prefix}.filter_cutoff", self.filter_cutoff)
        _checks.nonnegative(f"{prefix}.drift_gain", self.drift_gain)
        self.observer.validate(f"{prefix}.observer")

    def validate_for(self, prefix: str, dt: float) -> None:
        """:meth:`validate`, and ``drift_gain·dt <= 1`` (the correction closes at most the
        whole gap in one tick)."""
        self.validate(prefix)
        drift_gain_for_tick(f"{prefix}.drift_gain", self.drift_gain, dt)


def drift_gain_for_tick(field: str, gain: float, dt: float) -> None:
    """Raise :class:`ConfigError` naming ``field`` unless ``gain·dt <= 1``."""
    if gain * dt > 1.0:
        raise ConfigError(
            f"invalid setting {field} = {gain}: must be <= 1/dt = {1.0 / dt}",
            field=field,
            value=str(gain),
        )


MAX_RATE_WINDOW = 100_000
"""Largest ``rate_window``, ticks (``wave::MAX_RATE_WINDOW``)."""


class WaveSender:
    """The running integral and energy of the waves one end sends (``WaveSender``).

    Parameters
    ----------
    dt : float
        Tick, s.
    """

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.integral = 0.0
        self.energy = 0.0

    def send(self, w: float) -> Aux:
        """Account for the wave ``w`` sent this tick; return the first three aux slots
        ``(w, ∫w dt, ∫½w² dt)`` with the fourth 0."""
        self.integral += w * self.dt
        self.energy += 0.5 * w * w * self.dt
        return (w, self.integral, self.energy, 0.0)


class WaveReceiver:
    """Rebuilds a wave from the freshest packet held, one tick at a time (``WaveReceiver``).

    Per tick, with ``(s, w, W, E)`` the held packet's send time, wave, wave integral and
    wave energy:

    1. ``√(1 − Ṫ)`` scaling, ``1 − Ṫ̂ = (s_k − s_{k−N})/(N dt)`` over the last ``N =
       rate_window`` ticks (fewer at the start; none when ``N = 0``);
    2. the low-pass ``y += α(x − y)``, ``α = ω dt/(1 + ω dt)`` (backward Euler: gain ≤ 1
       at every frequency, so it never adds wave energy);
    3. the drift correction ``+ λ (W − ∫w_out dt)``;
    4. the energy limit ``|w_out| ≤ √(2 (E − ∫½w_out² dt)/dt)``.

    Parameters
    ----------
    settings : WaveSettings
    dt : float
        Tick, s.
    """

    def __init__(self, settings: WaveSettings, dt: float) -> None:
        self.dt = dt
        self.window = settings.rate_window
        wc = settings.filter_cutoff
        self.filter = wc > 0.0
        self.alpha = wc * dt / (1.0 + wc * dt)
        self.drift_gain = settings.drift_gain
        self.energy_limit = settings.energy_limit
        self.sent_hist = [0.0] * (self.window + 1)
        self.head = 0
        self.pushed = False
        self.intervals = 0
        self.filtered = 0.0
        self.integral = 0.0
        self.energy = 0.0
        self.scale = NAN
        self.out = 0.0

    def step(self, held: tuple[float, float, float, float] | None) -> float:
        """One tick with the held packet's ``(sent, w, ∫w dt, ∫½w² dt)`` (Rust's
        ``HeldWave``), ``None`` before the first.

        Returns
        -------
        float
            The wave put out (0 before the first packet).
        """
        if held is None:
            self.out = 0.0
            return 0.0
        sent, w, w_int, w_energy = held
        # (1) √(1 − Ṫ): the held packet's send time advances by (1 − Ṫ)·dt per tick.
        scale = 1.0
        if self.window > 0:
            n = len(self.sent_hist)
            self.head = (self.head + 1) % n
            self.sent_hist[self.head] = sent
            if self.intervals < self.window and self.pushed:
                self.intervals += 1
            self.pushed = True
            if self.intervals > 0:
                oldest = self.sent_hist[(self.head + n - self.intervals) % n]
                rate = (sent - oldest) / (self.intervals * self.dt)
                scale = math.sqrt(max(rate, 0.0))
        self.scale = scale
        x = scale * w
        # (2) a passive low-pass.
        if self.filter:
            self.filtered += self.alpha * (x - self.filtered)
            out = self.filtered
        else:
            out = x
        # (3) drift: what the sender integrated and this end has not put out.
        out += self.drift_gain * (w_int - self.integral)
        # (4) never more energy out than in.
        if self.energy_limit:
            budget = max(w_energy - self.energy, 0.0)
            w_max = math.sqrt(2.0 * budget / self.dt)
            out = min(max(out, -w_max), w_max)
        self.integral += out * self.dt
        self.energy += 0.5 * out * out * self.dt
        self.out = out
        return out


def wave_master_force(b: float, qd: float, v: float) -> tuple[float, float]:
    """The master end: ``τ_m = b q̇_m − √(2b) v_m`` and ``u_m = (b q̇_m + τ_m)/√(2b)``.

    Returns
    -------
    tuple of float
        ``(τ_m, u_m)``.
    """
    s = math.sqrt(2.0 * b)
    tau = b * qd - s * v
    return tau, (b * qd + tau) / s


def wave_decode_slave(
    b: float, k_p: float, k_v: float, u: float, q_sd: float, q: float, qd: float
) -> tuple[float, float, float]:
    """The slave end: the PD servo on the decoded reference, solved with the decoding.

    ``τ_s = K_v (q̇_sd − q̇_s) + K_p (q_sd − q_s)`` and ``q̇_sd = (√(2b) u_s − τ_s)/b``
    together give ``τ_s = [K_v (√(2/b) u_s − q̇_s) + K_p (q_sd − q_s)]/(1 + K_v/b)``;
    ``v_s = (b q̇_sd − τ_s)/√(2b)``.

    Returns
    -------
    tuple of float
        ``(τ_s, q̇_sd, v_s)``.
    """
    s = math.sqrt(2.0 * b)
    tau = (k_v * (s * u / b - qd) + k_p * (q_sd - q)) / (1.0 + k_v / b)
    qd_sd = (s * u - tau) / b
    return tau, qd_sd, (b * qd_sd - tau) / s


class WaveMaster:
    """The master end of the wave-variable baseline (``WaveMaster``).

    Parameters
    ----------
    settings : WaveSettings
    common : Common
    """

    def __init__(self, settings: WaveSettings, common: Common) -> None:
        common.validate("common")
        settings.validate_for("wave", common.dt)
        self.b = settings.b
        self.dt = common.dt
        self.torque_limit = common.master_torque_limit
        self.observer = JointObserver(
            settings.observer,
            common.master_inertia,
            common.master_vv,
            common.master_vc,
            common.dt,
            "wave.observer",
        )
        self.sender = WaveSender(common.dt)
        self.receiver = WaveReceiver(settings, common.dt)
        self.held: FeedbackPacket | None = None
        self.rejected = 0
        """Packets dropped as implausible (``packet::screen``)."""
        self.q0 = NAN
        self.impulse = 0.0
        self.tick = 0
        self.out = MasterOutputs()

    def step(self, y: float, packet: FeedbackPacket | None) -> tuple[float, ForwardPacket]:
        """One tick: the encoder reading and the packet that arrived, if any (an
        implausible one, ``aux`` included, is dropped and counted in ``rejected``).

        Returns
        -------
        tuple
            ``(torque, forward packet)``.
        """
        p, dropped = screen(packet, True)
        self.rejected += dropped
        if p is not None:
            self.held, _ = hold_freshest(self.held, p)
        self.observer.update(y)
        q, qd, d = self.observer.q, self.observer.qd, self.observer.d
        h = self.held
        v = self.receiver.step(None if h is None else (h.sent, h.aux[0], h.aux[1], h.aux[2]))
        tau, u = wave_master_force(self.b, qd, v)
        # The channel resists the master with τ_m: the motor applies −τ_m (T_m + T_h = M q̈).
        raw = -tau
        if not math.isfinite(raw):
            raise NumericalError("wave master torque is not finite")
        torque = clamp_torque(raw, self.torque_limit)
        self.observer.propagate(torque)
        a = self.sender.send(u)
        # The wave integral sent is the one the master's *position* implies,
        # ∫u dt = (b q_m + ∫τ_m dt)/√(2b): integrating the velocity estimate drifts from
        # the position estimate, and the slave's drift correction steers towards this.
        if math.isnan(self.q0):
            self.q0 = q
        self.impulse += tau * self.dt
        w_int = (self.b * (q - self.q0) + self.impulse) / math.sqrt(2.0 * self.b)
        self.out = MasterOutputs(
            q_hat=q,
            qd_hat=qd,
            t_h_hat=d,
            t_e_recv=0.0 if h is None else h.t_e,
            t_fb=tau,
            torque=torque,
        )
        pkt = ForwardPacket(
            seq=self.tick,
            sent=self.tick * self.dt,
            q=q,
            qd=qd,
            aux=(a[0], w_int, a[2], tau),
        )
        self.tick += 1
        return torque, pkt


class WaveSlave:
    """The slave end of the wave-variable baseline (``WaveSlave``).

    Parameters
    ----------
    settings : WaveSettings
    common : Common
    """

    def __init__(self, settings: WaveSettings, common: Common) -> None:
        common.validate("common")
        settings.validate_for("wave", common.dt)
        self.b = settings.b
        self.gains = common.gains
        self.dt = common.dt
        self.torque_limit = common.slave_torque_limit
        self.observer = JointObserver(
            settings.observer,
            common.slave_inertia,
            common.slave_vv,
            common.slave_vc,
            common.dt,
            "wave.observer",
        )
        self.sender = WaveSender(common.dt)
        self.receiver = WaveReceiver(settings, common.dt)
        self.held: ForwardPacket | None = None
        self.rejected = 0
        """Packets dropped as implausible (``packet::screen``)."""
        self.q_sd = NAN
        self.impulse = 0.0
        self.tick = 0
        self.out = SlaveOutputs()

    def step(self, y: float, packet: ForwardPacket | None) -> tuple[float, FeedbackPacket]:
        """One tick: the encoder reading and the packet that arrived, if any (an
        implausible one, ``aux`` included, is dropped and counted in ``rejected``).

        Returns
        -------
        tuple
            ``(torque, feedback packet)``.
        """
        p, dropped = screen(packet, True)
        self.rejected += dropped
        if p is not None:
            self.held, _ = hold_freshest(self.held, p)
        self.observer.update(y)
        q, qd, d = self.observer.q, self.observer.qd, self.observer.d
        # The reference starts where the slave is.
        if math.isnan(self.q_sd):
            self.q_sd = q
        h = self.held
        u = self.receiver.step(None if h is None else (h.sent, h.aux[0], h.aux[1], h.aux[2]))
        tau, qd_sd, v = wave_decode_slave(
            self.b, self.gains.k_p, self.gains.k_v, u, self.q_sd, q, qd
        )
        if not math.isfinite(tau):
            raise NumericalError("wave slave torque is not finite")
        torque = clamp_torque(tau, self.torque_limit)
        self.observer.propagate(torque)
        a = self.sender.send(v)
        t_e = -d
        self.out = SlaveOutputs(
            q_hat=q, qd_hat=qd, t_e_hat=t_e, q_ref=self.q_sd, qd_ref=qd_sd, torque=torque
        )
        pkt = FeedbackPacket(
            seq=self.tick,
            sent=self.tick * self.dt,
            q=q,
            qd=qd,
            t_e=t_e,
            torque=torque,
            impulse=self.impulse,
            echo=None if h is None else Echo(h.seq, h.sent, h.q),
            aux=(a[0], a[1], a[2], tau),
        )
        self.q_sd += self.dt * qd_sd
        self.impulse += torque * self.dt
        self.tick += 1
        return torque, pkt
