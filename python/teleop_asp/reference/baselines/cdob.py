"""NumPy twin of ``crates/teleop-core/src/control/baselines/cdob.rs``: baseline A2, the
communication disturbance observer (CDOB) of Natori, Tsuji, Ohnishi, Hace and Jezernik
(IEEE TIE 57(3), 2010) on Ohnishi's four-channel acceleration-based bilateral control.

One class or function per Rust item, in the same order of operations, so that the two can
agree tick by tick to rounding (``docs/baselines/cdob.md`` gives the law and its readings):

* :class:`LowPass`: ``g/(s+g)`` by backward Euler, ``y_k = (y_{k−1} + g·dt·x_k)/(1 + g·dt)``;
* :class:`PseudoDerivative`: the encoder's ``g_v s/(s+g_v)``,
  ``v_k = (v_{k−1} + g_v Δq)/(1 + g_v dt)``, ``Δq`` the increment per tick since the last
  valid reading;
* :class:`DisturbanceObserver`: ``τ̂ = g/(s+g)(τ − T̂_f + g J_n q̇) − g J_n q̇`` (the DOB
  with ``T̂_f = 0``, the RTOB with the modelled friction);
* :class:`AccelerationJoint`: one side's velocity, DOB and RTOB, and
  ``τ = J_n ẍ_ref + τ̂_dis``;
* :class:`NetworkDisturbanceObserver`: the CDOB, ``q̃_s = q_s,rx + Q(q_v − q_s,rx)``, ``q_v``
  an undelayed virtual slave;
* :class:`CdobMaster` and :class:`CdobSlave`, exchanging :class:`ForwardPacket` and
  :class:`FeedbackPacket` (the fields of ``control/packet.rs``, ``aux`` included).

:class:`Common` is the twin of ``control/baselines/mod.rs``'s ``Common``. Errors are those
of the Rust core: :class:`~teleop_asp.errors.ConfigError` naming the dotted field,
none for a packet: an implausible one (a value not finite or beyond ``PACKET_MAX``) is
dropped as if lost and counted in ``rejected``, as ``packet::screen`` does. A reading that
is not :func:`~teleop_asp.reference.baselines.wave.plausible_reading` is missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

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
from .wave import plausible_reading

__all__ = [
    "AUX",
    "AccelerationJoint",
    "CdobMaster",
    "CdobSettings",
    "CdobSlave",
    "Common",
    "DisturbanceObserver",
    "Echo",
    "FeedbackPacket",
    "ForwardPacket",
    "GainDimension",
    "LowPass",
    "MasterOutputs",
    "NetworkDisturbanceObserver",
    "PseudoDerivative",
    "SlaveOutputs",
]

AUX = 4
"""Number of controller-specific values a packet carries (``packet::AUX``)."""

Aux = tuple[float, float, float, float]

GainDimension = Literal["acceleration", "torque"]
"""How ``K_p``, ``K_v`` are read (``GainDimension``): ``"acceleration"``, rad/s² per rad
and per rad/s (Ohnishi's convention, the default); ``"torque"``, N·m per rad and per rad/s
as in A1, turned into an acceleration by ``j_f``."""

_NAN = math.nan
_ZERO_AUX: Aux = (0.0, 0.0, 0.0, 0.0)


# --- packets (control/packet.rs) --------------------------------------------------------


# --- control/baselines/mod.rs -----------------------------------------------------------


@dataclass(frozen=True)
class Common:
    """What every baseline shares with A1 (twin of ``baselines::Common``).

    Parameters
    ----------
    dt : float
        Tick, s.
    gains : Gains
        ``K_p``, ``K_v``, ``K_f``.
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


# --- settings ---------------------------------------------------------------------------


@dataclass(frozen=True)
class CdobSettings:
    """Settings of A2 (``CdobSettings``); the gains ``K_p``, ``K_v``, ``K_f`` are
    ``Common.gains`` (A2's printed values are section IV.A's).

    Parameters
    ----------
    g_d : float
        DOB cut-off, rad/s (printed: 25).
    g_reac : float
        RTOB cut-off, rad/s (printed: 50).
    g_c : float
        CDOB cut-off, rad/s (*[inferred]* ``= g_d``).
    g_v : float
        Pseudo-derivative cut-off of the velocity, rad/s (*[inferred]*: 200).
    friction_eps : float
        Smoothing velocity of the modelled Coulomb sign in the RTOB, rad/s (*[inferred]*:
        ``1e-3``, the IEAOB's).
    j_f : float or None
        Inertia that turns torques into accelerations in the bilateral law, kg·m²
        (*[inferred]*); ``None``: the master's model inertia.
    gain_dimension : {"acceleration", "torque"}
        How ``K_p``, ``K_v`` are read (*[inferred]*: ``"acceleration"``).
    cdob : bool
        The CDOB on (A2) or off (the plain four-channel law over the delay).
    """

    g_d: float = 25.0
    g_reac: float = 50.0
    g_c: float = 25.0
    g_v: float = 200.0
    friction_eps: float = 1e-3
    j_f: float | None = None
    gain_dimension: GainDimension = "acceleration"
    cdob: bool = True

    @classmethod
    def paper(cls) -> CdobSettings:
        """The printed cut-offs and the inferred choices (``CdobSettings::paper``)."""
        return cls()

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.g_d"`` and so on."""
        for name, v in (
            ("g_d", self.g_d),
            ("g_reac", self.g_reac),
            ("g_c", self.g_c),
            ("g_v", self.g_v),
            ("friction_eps", self.friction_eps),
        ):
            _checks.positive(f"{prefix}.{name}", v)
        if self.j_f is not None:
            _checks.positive(f"{prefix}.j_f", self.j_f)
        if self.gain_dimension not in ("acceleration", "torque"):
            f = f"{prefix}.gain_dimension"
            raise ConfigError(
                f"invalid setting {f} = {self.gain_dimension}: "
                "must be 'acceleration' or 'torque'",
                field=f,
                value=str(self.gain_dimension),
            )


# --- filters ----------------------------------------------------------------------------


class LowPass:
    """``g/(s+g)`` by backward Euler: ``y_k = (y_{k−1} + g·dt·x_k) / (1 + g·dt)``.

    Parameters
    ----------
    g : float
        Cut-off, rad/s (> 0).
    dt : float
        Tick, s (> 0).
    y0 : float
        Initial output (finite).
    """

    def __init__(self, g: float, dt: float, y0: float) -> None:
        _checks.positive("g", g)
        _checks.positive("dt", dt)
        self.gdt = g * dt
        self.den = 1.0 + self.gdt
        self.y = _checks.finite("y0", y0)

    def step(self, x: float) -> float:
        """Advance one tick with input ``x``; return the output."""
        self.y = (self.y + self.gdt * x) / self.den
        return self.y

    def value(self) -> float:
        """The last output."""
        return self.y


class PseudoDerivative:
    """The encoder's position and pseudo-derivative velocity ``g s/(s+g)``.

    Backward Euler, ``v_k = (v_{k−1} + g Δq) / (1 + g dt)``, ``Δq`` the increment per
    tick since the last valid reading (a gap of ``n`` ticks spreads the increment over
    them). A non-finite reading holds ``q`` and ``v``. Before the first valid reading
    ``q = 0``, ``v = 0``; the first one sets ``q`` without a velocity step.

    Parameters
    ----------
    g : float
        Cut-off, rad/s (> 0).
    dt : float
        Tick, s (> 0).
    """

    def __init__(self, g: float, dt: float) -> None:
        self.g = _checks.positive("g", g)
        self.den = 1.0 + g * _checks.positive("dt", dt)
        self.q = 0.0
        self.v = 0.0
        self.valid = False
        self.gap = 0

    def update(self, y: float) -> tuple[float, float]:
        """Fuse reading ``y`` (not :func:`~.wave.plausible_reading`: missing); return
        ``(q, v)``."""
        self.gap += 1
        if plausible_reading(y):
            if self.valid:
                dq = (y - self.q) / self.gap
                self.v = (self.v + self.g * dq) / self.den
            self.q = y
            self.valid = True
            self.gap = 0
        return (self.q, self.v)


class DisturbanceObserver:
    """``τ̂ = g/(s+g)(τ − T̂_f + g J_n q̇) − g J_n q̇``, backward Euler.

    With ``T̂_f = 0`` the DOB's ``τ̂_dis``; with the modelled friction the RTOB's reaction
    torque. ``τ`` is the torque applied over the last tick, ``q̇`` this tick's velocity.

    Parameters
    ----------
    g : float
        Cut-off, rad/s (> 0).
    j_n : float
        Nominal inertia, kg·m² (> 0).
    dt : float
        Tick, s (> 0).
    """

    def __init__(self, g: float, j_n: float, dt: float) -> None:
        self.lp = LowPass(g, dt, 0.0)
        self.gj = g * _checks.positive("j_n", j_n)
        self.out = 0.0

    def estimate(self, torque: float, qd: float, t_f: float) -> float:
        """Advance one tick; return ``τ̂``."""
        z = self.lp.step(torque - t_f + self.gj * qd)
        self.out = z - self.gj * qd
        return self.out

    def value(self) -> float:
        """The last estimate."""
        return self.out


class AccelerationJoint:
    """One side's acceleration control: velocity, DOB, RTOB, ``τ = J_n ẍ_ref + τ̂_dis``.

    Parameters
    ----------
    settings : CdobSettings
        ``g_v``, ``g_d``, ``g_reac``, ``friction_eps``.
    j_n, vv, vc : float
        The side's model inertia and friction.
    torque_limit : float
        N·m (> 0, may be infinite).
    dt : float
        Tick, s.
    """

    def __init__(
        self,
        settings: CdobSettings,
        j_n: float,
        vv: float,
        vc: float,
        torque_limit: float,
        dt: float,
    ) -> None:
        self.sense = PseudoDerivative(settings.g_v, dt)
        self.dob = DisturbanceObserver(settings.g_d, j_n, dt)
        self.rtob = DisturbanceObserver(settings.g_reac, j_n, dt)
        self.j_n = j_n
        self.vv = vv
        self.vc = vc
        self.eps = settings.friction_eps
        self.torque_limit = torque_limit
        self.torque = 0.0

    def observe(self, y: float) -> tuple[float, float, float, float]:
        """Fuse reading ``y``; return ``(q, q̇, τ̂_dis, τ̂_reac)``."""
        q, v = self.sense.update(y)
        dis = self.dob.estimate(self.torque, v, 0.0)
        reac = self.rtob.estimate(self.torque, v, friction(self.vv, self.vc, v, self.eps))
        return (q, v, dis, reac)

    def command(self, acc_ref: float, dis: float) -> float:
        """``τ = J_n ẍ_ref + τ̂_dis``, clamped; kept as the observers' next input."""
        raw = self.j_n * acc_ref + dis
        if not math.isfinite(raw):
            raise NumericalError("A2 torque is not finite")
        self.torque = clamp_torque(raw, self.torque_limit)
        return self.torque


class NetworkDisturbanceObserver:
    """The CDOB: the delayed slave state corrected towards an undelayed virtual slave.

    The virtual slave is the nominal slave under ideal acceleration control,
    ``q̈_v = a``, ``a`` the slave's acceleration reference computed at the master from
    the master's undelayed state and the virtual slave's own, integrated by
    semi-implicit Euler. The network disturbance is ``d = x_v − x_rx``; ``d̂ = Q d``,
    ``Q = g_c/(s+g_c)``; ``x̃ = x_rx + d̂``, for ``x`` the position and the velocity.

    Parameters
    ----------
    g_c : float
        Cut-off, rad/s (> 0).
    dt : float
        Tick, s (> 0).
    """

    def __init__(self, g_c: float, dt: float) -> None:
        self.lp_q = LowPass(g_c, dt, 0.0)
        self.lp_v = LowPass(g_c, dt, 0.0)
        self.dt = dt
        self.q_v = 0.0
        self.v_v = 0.0
        self.a = 0.0
        self.started = False

    def advance(self, q0: float) -> tuple[float, float]:
        """Advance the virtual slave one tick (started at rest at ``q0``); return it."""
        if self.started:
            self.v_v += self.dt * self.a
            self.q_v += self.dt * self.v_v
        else:
            self.q_v = q0
            self.v_v = 0.0
            self.started = True
        return (self.q_v, self.v_v)

    def correct(self, q_rx: float, v_rx: float) -> tuple[float, float, float, float]:
        """Return ``(q̃, q̃̇, d̂_q, d̂_v)`` from the delayed slave state."""
        dq = self.lp_q.step(self.q_v - q_rx)
        dv = self.lp_v.step(self.v_v - v_rx)
        return (q_rx + dq, v_rx + dv, dq, dv)

    def drive(self, a: float) -> None:
        """The virtual slave's acceleration over the next tick, rad/s²."""
        self.a = a

    def state(self) -> tuple[float, float]:
        """The virtual slave's ``(q_v, q̇_v)``."""
        return (self.q_v, self.v_v)


# --- outputs ----------------------------------------------------------------------------


@dataclass
class MasterOutputs:
    """The fields of ``MasterOutputs`` A2 fills (the others are NaN in Rust)."""

    q_hat: float = _NAN
    qd_hat: float = _NAN
    t_h_hat: float = _NAN
    t_e_recv: float = _NAN
    t_fb: float = _NAN
    torque: float = _NAN


@dataclass
class SlaveOutputs:
    """The fields of ``SlaveOutputs`` A2 fills (the others are NaN in Rust)."""

    q_hat: float = _NAN
    qd_hat: float = _NAN
    t_e_hat: float = _NAN
    q_ref: float = _NAN
    qd_ref: float = _NAN
    torque: float = _NAN


def _scales(settings: CdobSettings, common: Common) -> tuple[float, float]:
    """``(j_f, p_scale)``: the law's inertia and the factor on ``K_p e + K_v ė``."""
    settings.validate("cdob")
    common.validate("common")
    j_f = common.master_inertia if settings.j_f is None else settings.j_f
    p_scale = 1.0 if settings.gain_dimension == "acceleration" else 1.0 / j_f
    return (j_f, p_scale)


# --- master and slave -------------------------------------------------------------------


class CdobMaster:
    """The master of A2: the master half of the four-channel law, with the CDOB.

    ``ẍ_m,ref = ½[K_f (T̂_h − T̂_e,rx)/J_f − K_p (q_m − q̃_s) − K_v (q̇_m − q̃̇_s)]``,
    ``T̂_h = −τ̂_reac,m``; ``aux = [T̂_h, q̃_s, q̃̇_s, d̂_q]``.

    Parameters
    ----------
    settings : CdobSettings
    common : Common
        Validated with the prefix ``"common"`` (``settings`` with ``"cdob"``).
    """

    def __init__(self, settings: CdobSettings, common: Common) -> None:
        self.j_f, self.p_scale = _scales(settings, common)
        self.gains = common.gains
        self.cdob_on = settings.cdob
        self.dt = common.dt
        self.joint = AccelerationJoint(
            settings,
            common.master_inertia,
            common.master_vv,
            common.master_vc,
            common.master_torque_limit,
            common.dt,
        )
        self.cdob = NetworkDisturbanceObserver(settings.g_c, common.dt)
        self.held: FeedbackPacket | None = None
        self.rejected = 0
        """Packets dropped as implausible (``packet::screen``)."""
        self._tick = 0
        self.out = MasterOutputs()

    def step(self, y: float, packet: FeedbackPacket | None) -> tuple[float, ForwardPacket]:
        """One tick: reading ``y`` (NaN: missing), the slave packet that arrived, if any
        (an implausible one is dropped and counted in ``rejected``).

        Returns
        -------
        torque : float
            N·m, within the limit.
        packet : ForwardPacket
            To send.
        """
        p, dropped = screen(packet, False)
        self.rejected += dropped
        if p is not None:
            self.held, _ = hold_freshest(self.held, p)
        g = self.gains
        q, v, dis, reac = self.joint.observe(y)
        t_h = -reac
        q_v, v_v = self.cdob.advance(q)
        if self.held is not None:
            q_rx, v_rx, t_e_rx = self.held.q, self.held.qd, self.held.t_e
        else:
            q_rx, v_rx, t_e_rx = q_v, v_v, 0.0
        if self.cdob_on:
            q_s, v_s, d_q, _ = self.cdob.correct(q_rx, v_rx)
        else:
            q_s, v_s, d_q = q_rx, v_rx, 0.0
        acc_p = self.p_scale * (g.k_p * (q - q_s) + g.k_v * (v - v_s))
        acc_f = g.k_f * (t_h - t_e_rx) / self.j_f
        acc_ref = 0.5 * (acc_f - acc_p)
        acc_p_v = self.p_scale * (g.k_p * (q - q_v) + g.k_v * (v - v_v))
        self.cdob.drive(0.5 * (acc_f + acc_p_v))
        torque = self.joint.command(acc_ref, dis)
        self.out = MasterOutputs(
            q_hat=q,
            qd_hat=v,
            t_h_hat=t_h,
            t_e_recv=t_e_rx,
            t_fb=t_e_rx + self.j_f * acc_p / g.k_f,
            torque=torque,
        )
        out = ForwardPacket(
            seq=self._tick,
            sent=self._tick * self.dt,
            q=q,
            qd=v,
            aux=(t_h, q_s, v_s, d_q),
        )
        self._tick += 1
        return (torque, out)

    def outputs(self) -> MasterOutputs:
        """This tick's outputs."""
        return self.out

    def tick(self) -> int:
        """Ticks done."""
        return self._tick


class CdobSlave:
    """The slave of A2: the slave half of the four-channel law.

    ``ẍ_s,ref = ½[K_f (T̂_h,rx − T̂_e)/J_f + K_p (q_m,rx − q_s) + K_v (q̇_m,rx − q̇_s)]``,
    ``T̂_e = τ̂_reac,s``; ``aux = [ẍ_s,ref, τ̂_dis,s, 0, 0]``.

    Parameters
    ----------
    settings : CdobSettings
    common : Common
    """

    def __init__(self, settings: CdobSettings, common: Common) -> None:
        self.j_f, self.p_scale = _scales(settings, common)
        self.gains = common.gains
        self.dt = common.dt
        self.joint = AccelerationJoint(
            settings,
            common.slave_inertia,
            common.slave_vv,
            common.slave_vc,
            common.slave_torque_limit,
            common.dt,
        )
        self.held: ForwardPacket | None = None
        self.rejected = 0
        """Packets dropped as implausible (``packet::screen``)."""
        self.impulse = 0.0
        self._tick = 0
        self.out = SlaveOutputs()

    def step(self, y: float, packet: ForwardPacket | None) -> tuple[float, FeedbackPacket]:
        """One tick: reading ``y`` (NaN: missing), the master packet that arrived, if any
        (an implausible one, or one whose ``aux[0]`` is, is dropped and counted in
        ``rejected``).

        Returns
        -------
        torque : float
            N·m, within the limit.
        packet : FeedbackPacket
            To send.
        """
        # Of the aux slots the slave reads only T̂_h: one beyond PACKET_MAX drops it too.
        if packet is not None and not abs(packet.aux[0]) <= PACKET_MAX:
            self.rejected += 1
            packet = None
        p, dropped = screen(packet, False)
        self.rejected += dropped
        if p is not None:
            self.held, _ = hold_freshest(self.held, p)
        g = self.gains
        q, v, dis, t_e = self.joint.observe(y)
        held = self.held
        if held is not None:
            q_ref, v_ref, t_h_rx = held.q, held.qd, held.aux[0]
        else:
            q_ref, v_ref, t_h_rx = q, 0.0, 0.0
        acc_p = self.p_scale * (g.k_p * (q_ref - q) + g.k_v * (v_ref - v))
        acc_f = g.k_f * (t_h_rx - t_e) / self.j_f
        acc_ref = 0.5 * (acc_f + acc_p)
        torque = self.joint.command(acc_ref, dis)
        self.out = SlaveOutputs(
            q_hat=q,
            qd_hat=v,
            t_e_hat=t_e,
            q_ref=held.q if held is not None else _NAN,
            qd_ref=held.qd if held is not None else _NAN,
            torque=torque,
        )
        out = FeedbackPacket(
            seq=self._tick,
            sent=self._tick * self.dt,
            q=q,
            qd=v,
            t_e=t_e,
            torque=torque,
            impulse=self.impulse,
            echo=None if held is None else Echo(seq=held.seq, sent=held.sent, q=held.q),
            aux=(acc_ref, dis, 0.0, 0.0),
        )
        self.impulse += torque * self.dt
        self._tick += 1
        return (torque, out)

    def outputs(self) -> SlaveOutputs:
        """This tick's outputs."""
        return self.out

    def tick(self) -> int:
        """Ticks done."""
        return self._tick
