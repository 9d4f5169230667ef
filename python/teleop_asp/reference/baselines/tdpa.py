"""NumPy twin of ``crates/teleop-core/src/control/baselines/tdpa.rs``: the time-domain
passivity approach (Hannaford and Ryu 2002; Ryu, Artigas, Preusche 2010) on a
position–force architecture.

One class or function per Rust item, in the same order of operations:

* :class:`TdpaSettings`;
* :class:`PortEnergy`: a port's passivity observer, ``E_in += ΔT·max(fv, 0)``,
  ``E_out += ΔT·max(−fv, 0)``, with the energy its controller dissipated;
* :func:`impedance_pc` (master) and :func:`admittance_pc` (slave): the passivity
  controllers, which dissipate exactly the deficit
  ``W = E_in,remote − E_out,local`` when it would go negative;
* :class:`TdpaMaster`, :class:`TdpaSlave`.

The architecture: the master sends ``(q̂_m, q̂̇_m)``; the slave's PD tracks them,
``T_s = K_p (q_ref − q̂_s) + K_v (q̇_ref − q̂̇_s)``; the slave returns its environment
torque estimate ``F_s = T̂_e``; the master renders ``T_m = −K_f F``. The network's two
ports are ``(F, q̂̇_m)`` at the master (``fv > 0``: the operator pushes energy in) and
``(F_s, q̇_ref)`` at the slave (``fv > 0``: energy flows out into the environment). The
master's PC is a variable damper on the force, ``F' = F + α q̂̇_m``; the slave's a variable
compliance on the velocity, ``q̇' = q̇ + β F_s``.

Aux slots: forward ``[E_in,m, E_out,m, E_PC,m, α]``, feedback
``[E_in,s, E_out,s, E_PC,s, β]`` (cumulative, J; ``α`` N·m·s/rad, ``β`` rad/(N·m·s)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ...errors import NumericalError
from .. import _checks
from ..controllers import clamp_torque, hold_freshest, screen
from .wave import (
    Common,
    Echo,
    FeedbackPacket,
    ForwardPacket,
    JointObserver,
    MasterOutputs,
    ObserverSettings,
    SlaveOutputs,
    drift_gain_for_tick,
)

__all__ = [
    "PortEnergy",
    "TdpaMaster",
    "TdpaSettings",
    "TdpaSlave",
    "admittance_pc",
    "impedance_pc",
]


@dataclass(frozen=True)
class TdpaSettings:
    """TDPA settings (``TdpaSettings``).

    Parameters
    ----------
    passivity_control : bool
        Run the passivity controllers (``False``: the observers only, i.e. plain
        position–force reflection with its energies logged).
    drift_gain : float
        ``λ``, 1/s (>= 0, ``λ dt <= 1``): the slave's reference is pulled back towards
        the master's position, ``q̇ = q̂̇_m − λ δ``, ``δ`` the offset the PC left; the pull
        passes through the slave's PO, so it is paid for from the energy budget.
        *[inferred]* 1/s.
    observer : ObserverSettings
        The joint observer of both sides.
    """

    passivity_control: bool = True
    drift_gain: float = 1.0
    observer: ObserverSettings = field(default_factory=ObserverSettings)

    @classmethod
    def paper(cls) -> TdpaSettings:
        """The defaults (``TdpaSettings::paper``)."""
        return cls()

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.drift_gain"`` and so on."""
        _checks.nonnegative(f"{prefix}.drift_gain", self.drift_gain)
        self.observer.validate(f"{prefix}.observer")

    def validate_for(self, prefix: str, dt: float) -> None:
        """:meth:`validate`, and ``drift_gain·dt <= 1``."""
        self.validate(prefix)
        drift_gain_for_tick(f"{prefix}.drift_gain", self.drift_gain, dt)


@dataclass
class PortEnergy:
    """One port's passivity observer (``PortEnergy``), J.

    Attributes
    ----------
    e_in : float
        Energy that entered the network here, ``Σ ΔT·max(fv, 0)``.
    e_out : float
        Energy that left it here (after the PC), ``Σ ΔT·max(−fv, 0)``.
    e_pc : float
        Energy the PC dissipated.
    e_remote_in : float
        The other port's ``E_in`` as last received.
    """

    e_in: float = 0.0
    e_out: float = 0.0
    e_pc: float = 0.0
    e_remote_in: float = 0.0

    @property
    def w(self) -> float:
        """The PO, ``E_in,remote − E_out`` (never negative after the PC acts)."""
        return self.e_remote_in - self.e_out


def impedance_pc(
    port: PortEnergy, f: float, v: float, dt: float, control: bool
) -> tuple[float, float]:
    """The master's PO and impedance-type PC for one tick.

    ``fv`` is the power into the network; if it is negative (energy leaves here) and
    ``W = E_in,remote − (E_out + ΔT·|fv|)`` would be negative, the damper
    ``α = −W/(v² ΔT)`` makes the port put out exactly ``E_in,remote − E_out``.

    Parameters
    ----------
    port : PortEnergy
        Updated in place.
    f : float
        The force received, N·m.
    v : float
        The port velocity, rad/s.
    dt : float
        Tick, s.
    control : bool
        Whether the PC may act.

    Returns
    -------
    tuple of float
        ``(F', α)``.
    """
    p = f * v
    if p >= 0.0:
        port.e_in += p * dt
        return f, 0.0
    e_out = port.e_out + -p * dt
    w = port.e_remote_in - e_out
    if control and w < 0.0:
        alpha = -w / (v * v * dt)
        f_pc = f + alpha * v
        port.e_pc += -w
        port.e_out += -(f_pc * v) * dt
        return f_pc, alpha
    port.e_out = e_out
    return f, 0.0


def admittance_pc(
    port: PortEnergy, f: float, v: float, dt: float, control: bool
) -> tuple[float, float]:
    """The slave's PO and admittance-type PC for one tick.

    ``fv`` is the power out of the network into the slave's side; if it is positive
    and ``W = E_in,remote − (E_out + ΔT·fv)`` would be negative, the compliance
    ``β = W/(f² ΔT)`` makes the port put out exactly ``E_in,remote − E_out``.

    Returns
    -------
    tuple of float
        ``(v', β)``.
    """
    p = f * v
    if p <= 0.0:
        port.e_in += -p * dt
        return v, 0.0
    e_out = port.e_out + p * dt
    w = port.e_remote_in - e_out
    if control and w < 0.0:
        beta = w / (f * f * dt)
        v_pc = v + beta * f
        port.e_pc += -w
        port.e_out += (f * v_pc) * dt
        return v_pc, beta
    port.e_out = e_out
    return v, 0.0


class TdpaMaster:
    """The master side (``TdpaMaster``).

    Parameters
    ----------
    settings : TdpaSettings
    common : Common
    """

    def __init__(self, settings: TdpaSettings, common: Common) -> None:
        common.validate("common")
        settings.validate_for("tdpa", common.dt)
        self.control = settings.passivity_control
        self.k_f = common.gains.k_f
        self.dt = common.dt
        self.torque_limit = common.master_torque_limit
        self.observer = JointObserver(
            settings.observer,
            common.master_inertia,
            common.master_vv,
            common.master_vc,
            common.dt,
            "tdpa.observer",
        )
        self.port = PortEnergy()
        self.held: FeedbackPacket | None = None
        self.rejected = 0
        """Packets dropped as implausible (``packet::screen``)."""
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
        f = 0.0 if h is None else h.t_e
        if h is not None:
            self.port.e_remote_in = h.aux[0]
        f_pc, alpha = impedance_pc(self.port, f, qd, self.dt, self.control)
        raw = -self.k_f * f_pc
        if not math.isfinite(raw):
            raise NumericalError("tdpa master torque is not finite")
        torque = clamp_torque(raw, self.torque_limit)
        self.observer.propagate(torque)
        self.out = MasterOutputs(
            q_hat=q, qd_hat=qd, t_h_hat=d, t_e_recv=f, t_fb=f_pc, torque=torque
        )
        pkt = ForwardPacket(
            seq=self.tick,
            sent=self.tick * self.dt,
            q=q,
            qd=qd,
            aux=(self.port.e_in, self.port.e_out, self.port.e_pc, alpha),
        )
        self.tick += 1
        return torque, pkt


class TdpaSlave:
    """The slave side (``TdpaSlave``).

    Parameters
    ----------
    settings : TdpaSettings
    common : Common
    """

    def __init__(self, settings: TdpaSettings, common: Common) -> None:
        common.validate("common")
        settings.validate_for("tdpa", common.dt)
        self.control = settings.passivity_control
        self.drift_gain = settings.drift_gain
        self.gains = common.gains
        self.dt = common.dt
        self.torque_limit = common.slave_torque_limit
        self.observer = JointObserver(
            settings.observer,
            common.slave_inertia,
            common.slave_vv,
            common.slave_vc,
            common.dt,
            "tdpa.observer",
        )
        self.port = PortEnergy()
        self.held: ForwardPacket | None = None
        self.rejected = 0
        """Packets dropped as implausible (``packet::screen``)."""
        self.hold_q = math.nan
        self.delta = 0.0
        self.f_prev = 0.0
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
        t_e = -d
        h = self.held
        if h is None:
            # Before the first master sample: hold where the slave started.
            if math.isnan(self.hold_q):
                self.hold_q = q
            q_ref, qd_ref, beta = self.hold_q, 0.0, 0.0
        else:
            self.port.e_remote_in = h.aux[0]
            v = h.qd - self.drift_gain * self.delta
            v_pc, beta = admittance_pc(self.port, self.f_prev, v, self.dt, self.control)
            self.delta += (v_pc - h.qd) * self.dt
            q_ref, qd_ref = h.q + self.delta, v_pc
        raw = self.gains.k_p * (q_ref - q) + self.gains.k_v * (qd_ref - qd)
        if not math.isfinite(raw):
            raise NumericalError("tdpa slave torque is not finite")
        torque = clamp_torque(raw, self.torque_limit)
        self.observer.propagate(torque)
        self.out = SlaveOutputs(
            q_hat=q, qd_hat=qd, t_e_hat=t_e, q_ref=q_ref, qd_ref=qd_ref, torque=torque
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
            aux=(self.port.e_in, self.port.e_out, self.port.e_pc, beta),
        )
        self.f_prev = t_e
        self.impulse += torque * self.dt
        self.tick += 1
        return torque, pkt
