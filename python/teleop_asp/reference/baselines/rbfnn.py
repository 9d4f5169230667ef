"""NumPy twin of ``crates/teleop-core/src/control/baselines/rbfnn.rs``: A3, the RBF
neural-network adaptive controller of Lewis, Liu and Yesildirek (IEEE TNN 6(3), 1995) in
its textbook form, on both sides of the teleoperator (``../shared/BASELINES.md`` §A3).

Per side, with ``e = q_d − q``:

* ``r = ė + Λe``; regressor ``z = [e, ė, q_d, q̇_d, q̈_d]``; seven Gaussian units
  ``h_j = exp(−‖z − c_j‖² / b²)`` (:func:`gaussians`);
* ``τ = D_d q̈_r + C_d q̇_r + G_d cos q + Ŵᵀh + K_v r + γ_N sgn(r)``,
  ``q̇_r = q̇_d + Λe``, ``q̈_r = q̈_d + Λė`` (:class:`LewisLaw`);
* ``Ŵ̇ = Γ h r − κ Γ |r| Ŵ`` (e-modification), forward Euler at the tick.

The slave tracks the master position as last received; the master tracks the reference
of an admittance driven by the operator torque it estimates minus the reflected
environment torque, ``M q̈_d = T̂_h − K_f T̂_e,recv`` (:class:`RbfnnMaster`). Velocities
and reference derivatives are filtered differences (:class:`DirtyDerivative`); ``T̂_h``
and ``T̂_e`` come from a first-order external-torque observer on the side's model
(:class:`ExternalTorqueObserver`). The choices not printed in the paper are listed in
``docs/baselines/rbfnn.md``.

Every class mirrors a Rust item in the same order of operations, so that the two agree
tick by tick to rounding. The packets are this module's own :class:`ForwardPacket` and
:class:`FeedbackPacket` (the fields of ``packet.rs``, ``aux`` included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ...errors import ConfigError, NumericalError
from .. import _checks
from ..controllers import (
    Echo,
    FeedbackPacket,
    ForwardPacket,
    clamp_torque,
    friction,
    hold_freshest,
    screen,
)
from .wave import plausible_reading

__all__ = [
    "AUX",
    "INPUTS",
    "UNITS",
    "Common",
    "DirtyDerivative",
    "Echo",
    "ExternalTorqueObserver",
    "FeedbackPacket",
    "ForwardPacket",
    "Gains",
    "LawTerms",
    "LewisLaw",
    "RbfnnMaster",
    "RbfnnSettings",
    "RbfnnSlave",
    "clamp_torque",
    "friction",
    "gaussians",
    "paper_centres",
    "sgn",
]

INPUTS = 5
"""Inputs of the network: ``z = [e, ė, q_d, q̇_d, q̈_d]``."""

UNITS = 7
"""Gaussian units of the network."""

AUX = 4
"""Controller-specific values a packet carries."""

Centres = tuple[tuple[float, ...], ...]


def paper_centres() -> Centres:
    """The printed centres ``E = 0.1·[−1.5 −1 −0.5 0 0.5 1 1.5]`` in each of the 5 rows.

    Returns
    -------
    tuple of 5 tuples of 7 floats
        ``centres[i][j]`` is input ``i`` of unit ``j``.
    """
    row = tuple(0.1 * v for v in (-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5))
    return tuple(row for _ in range(INPUTS))


# --- packets (packet.rs) ----------------------------------------------------------------


# --- what A3 shares with A1 (baselines/mod.rs, control/mod.rs) --------------------------


@dataclass(frozen=True)
class Gains:
    """The gains ``K_p``, ``K_v``, ``K_f`` of section IV.A (A3 uses ``K_f`` only).

    Parameters
    ----------
    k_p, k_v : float
        Position and velocity gains (>= 0).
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


@dataclass(frozen=True)
class Common:
    """What every baseline shares with A1 (``baselines::Common``); defaults: the paper.

    Parameters
    ----------
    dt : float
        Tick, s.
    gains : Gains
        The printed gains.
    master_inertia, master_vv, master_vc : float
        The master's model (exact).
    slave_inertia, slave_vv, slave_vc : float
        The slave's model (20 % low).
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

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.dt"`` and so on."""
        _checks.positive(f"{prefix}.dt", self.dt)
        self.gains.validate(f"{prefix}.gains")
        _checks.positive(f"{prefix}.master_inertia", self.master_inertia)
        _checks.positive(f"{prefix}.slave_inertia", self.slave_inertia)
        for name in ("master_vv", "master_vc", "slave_vv", "slave_vc"):
            _checks.finite(f"{prefix}.{name}", getattr(self, name))
        for name in ("master_torque_limit", "slave_torque_limit"):
            v = getattr(self, name)
            if v != math.inf:
                _checks.positive(f"{prefix}.{name}", v)


# --- settings ---------------------------------------------------------------------------


@dataclass(frozen=True)
class RbfnnSettings:
    """Settings of A3, the same on both sides (``RbfnnSettings``); defaults: :meth:`paper`.

    Parameters
    ----------
    lambda_ : float
        ``Λ`` of ``r = ė + Λe``, 1/s (> 0). Printed: 5.
    k_v : float
        ``K_v``, N·m·s/rad (>= 0). Printed: 50.
    gamma_n : float
        ``γ_N = ε_N + b_d``, the robust term's gain, N·m (>= 0). Printed: 0.3.
    gamma : float
        ``Γ``, the adaptation gain (``Γ·I``, >= 0). Printed: 2.5.
    kappa : float
        ``κ``, the e-modification gain (>= 0). Printed: 0.01.
    width : float
        ``b`` of the Gaussians (> 0). Printed: 0.2.
    centres : tuple of 5 tuples of 7 floats
        ``E``, ``centres[i][j]`` the centre of unit ``j`` on input ``i`` (finite).
    d_d, c_d, g_d : float
        The nominal model ``D_d q̈_r + C_d q̇_r + G_d cos q`` (finite). Printed: 1.8, 0, 19.6.
    velocity_cutoff : float
        Cut-off of the filtered difference of the encoder, rad/s (> 0). *Inferred*: 200.
    reference_cutoff : float
        Cut-off of the filtered differences giving the slave's ``q̇_d``, ``q̈_d``, rad/s
        (> 0). *Inferred*: 200.
    observer_cutoff : float
        Cut-off of the external-torque observers (``T̂_h``, ``T̂_e``), rad/s (> 0).
        *Inferred*: 200.
    friction_eps : float
        Smoothing velocity of the model friction's sign, rad/s (> 0). *Inferred*: 1e-3.
    admittance_damping : float
        Damping of the master's admittance, N·m·s/rad (>= 0). *Inferred*: 0.
    """

    lambda_: float = 5.0
    k_v: float = 50.0
    gamma_n: float = 0.3
    gamma: float = 2.5
    kappa: float = 0.01
    width: float = 0.2
    centres: Centres = field(default_factory=paper_centres)
    d_d: float = 1.8
    c_d: float = 0.0
    g_d: float = 19.6
    velocity_cutoff: float = 200.0
    reference_cutoff: float = 200.0
    observer_cutoff: float = 200.0
    friction_eps: float = 1e-3
    admittance_damping: float = 0.0

    @classmethod
    def paper(cls) -> RbfnnSettings:
        """The printed values and the inferred defaults."""
        return cls()

    def validate(self, prefix: str) -> None:
        """Raise :class:`ConfigError` naming ``"{prefix}.lambda_"`` and so on.

        Raises
        ------
        ConfigError
            The first invalid setting, checked in the Rust order.
        """
        _checks.positive(f"{prefix}.lambda_", self.lambda_)
        _checks.nonnegative(f"{prefix}.k_v", self.k_v)
        _checks.nonnegative(f"{prefix}.gamma_n", self.gamma_n)
        _checks.nonnegative(f"{prefix}.gamma", self.gamma)
        _checks.nonnegative(f"{prefix}.kappa", self.kappa)
        _checks.positive(f"{prefix}.width", self.width)
        if len(self.centres) != INPUTS or any(len(row) != UNITS for row in self.centres):
            raise ConfigError(
                f"invalid setting {prefix}.centres: must be {INPUTS} rows of {UNITS}",
                field=f"{prefix}.centres",
                value=f"{len(self.centres)} rows",
            )
        for i, row in enumerate(self.centres):
            for j, c in enumerate(row):
                _checks.finite(f"{prefix}.centres[{i}][{j}]", c)
        _checks.finite(f"{prefix}.d_d", self.d_d)
        _checks.finite(f"{prefix}.c_d", self.c_d)
        _checks.finite(f"{prefix}.g_d", self.g_d)
        _checks.positive(f"{prefix}.velocity_cutoff", self.velocity_cutoff)
        _checks.positive(f"{prefix}.reference_cutoff", self.reference_cutoff)
        _checks.positive(f"{prefix}.observer_cutoff", self.observer_cutoff)
        _checks.positive(f"{prefix}.friction_eps", self.friction_eps)
        _checks.nonnegative(f"{prefix}.admittance_damping", self.admittance_damping)


# --- pieces -----------------------------------------------------------------------------


def sgn(x: float) -> float:
    """The sign of the robust term: ``1``, ``−1``, and ``0`` at ``0`` (and for NaN)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


def gaussians(z: tuple[float, ...], centres: Centres, width: float) -> list[float]:
    """The hidden layer ``h_j = exp(−‖z − c_j‖² / b²)``.

    Parameters
    ----------
    z : tuple of 5 floats
        ``[e, ė, q_d, q̇_d, q̈_d]``.
    centres : tuple of 5 tuples of 7 floats
        ``centres[i][j]``: input ``i`` of unit ``j``.
    width : float
        ``b``.

    Returns
    -------
    list of 7 floats
    """
    b2 = width * width
    h = [0.0] * UNITS
    for j in range(UNITS):
        s = 0.0
        for i in range(INPUTS):
            d = z[i] - centres[i][j]
            s += d * d
        h[j] = math.exp(-s / b2)
    return h


class DirtyDerivative:
    """A filtered difference, ``s/(τs + 1)`` by backward Euler (``DirtyDerivative``).

    ``v_k = (τ v_{k−1} + x_k − x_{k−1}) / (τ + dt)``, ``τ = 1/cutoff``.

    Parameters
    ----------
    cutoff : float
        rad/s (> 0).
    dt : float
        Tick, s (> 0).
    """

    def __init__(self, cutoff: float, dt: float) -> None:
        self.tau = 1.0 / cutoff
        self.dt = dt
        self.prev = 0.0
        self.value = 0.0

    def reset(self, x: float) -> None:
        """Start from ``x`` at rest."""
        self.prev = x
        self.value = 0.0

    def update(self, x: float) -> float:
        """Take this tick's sample; return the derivative estimate."""
        self.value = (self.tau * self.value + (x - self.prev)) / (self.tau + self.dt)
        self.prev = x
        return self.value


class ExternalTorqueObserver:
    """A first-order observer of the external torque on a joint (``ExternalTorqueObserver``).

    With the model ``M q̈ + T_f(q̇) = T + d``, ``d̂ = g/(s+g)·(M q̈ + T_f − T)``, realised
    without differentiating the velocity: ``y = g/(s+g)·(T − T_f + g M q̇)`` by backward
    Euler, ``d̂ = g M q̇ − y``. ``d`` is ``T_h`` on the master and ``−T_e`` on the slave.

    Parameters
    ----------
    cutoff : float
        ``g``, rad/s.
    m, vv, vc : float
        The model.
    eps : float
        Smoothing velocity of the friction's sign, rad/s.
    dt : float
        Tick, s.
    """

    def __init__(self, cutoff: float, m: float, vv: float, vc: float, eps: float, dt: float):
        self.g = cutoff
        self.m = m
        self.vv = vv
        self.vc = vc
        self.eps = eps
        self.dt = dt
        self.y = 0.0

    def update(self, qd: float, torque: float) -> float:
        """One tick: ``qd`` this tick's velocity, ``torque`` the torque applied over the tick
        that led to it. Returns ``d̂``, N·m."""
        gm = self.g * self.m
        u = torque - friction(self.vv, self.vc, qd, self.eps) + gm * qd
        self.y = (self.y + self.g * self.dt * u) / (1.0 + self.g * self.dt)
        return gm * qd - self.y


@dataclass(frozen=True)
class LawTerms:
    """The pieces of one tick of :class:`LewisLaw` (``LawTerms``).

    Attributes
    ----------
    e, ed, r : float
        ``e``, ``ė``, ``r = ė + Λe``.
    network : float
        ``Ŵᵀh`` (the weights before this tick's update).
    nominal : float
        ``D_d q̈_r + C_d q̇_r + G_d cos q``.
    feedback : float
        ``K_v r``.
    robust : float
        ``γ_N sgn(r)``.
    raw : float
        Their sum, before the torque limit.
    """

    e: float
    ed: float
    r: float
    network: float
    nominal: float
    feedback: float
    robust: float
    raw: float


class LewisLaw:
    """One side's law and weights (``LewisLaw``).

    Parameters
    ----------
    s : RbfnnSettings
    dt : float
        Tick, s (the forward-Euler step of the weights).
    """

    def __init__(self, s: RbfnnSettings, dt: float) -> None:
        self.s = s
        self.dt = dt
        self.weights = [0.0] * UNITS
        self.h = [0.0] * UNITS

    def step(self, q: float, qd: float, q_d: float, qd_d: float, qdd_d: float) -> LawTerms:
        """The torque for the state ``(q, q̇)`` and the reference ``(q_d, q̇_d, q̈_d)``, then
        one forward-Euler step of the weights.

        Returns
        -------
        LawTerms
        """
        s = self.s
        e = q_d - q
        ed = qd_d - qd
        r = ed + s.lambda_ * e
        self.h = gaussians((e, ed, q_d, qd_d, qdd_d), s.centres, s.width)
        network = 0.0
        for j in range(UNITS):
            network += self.weights[j] * self.h[j]
        qd_r = qd_d + s.lambda_ * e
        qdd_r = qdd_d + s.lambda_ * ed
        nominal = s.d_d * qdd_r + s.c_d * qd_r + s.g_d * math.cos(q)
        feedback = s.k_v * r
        robust = s.gamma_n * sgn(r)
        raw = nominal + network + feedback + robust
        # Ŵ̇ = Γ h r − κ Γ |r| Ŵ, forward Euler.
        leak = s.kappa * abs(r)
        for j in range(UNITS):
            self.weights[j] += self.dt * s.gamma * (self.h[j] * r - leak * self.weights[j])
        return LawTerms(e, ed, r, network, nominal, feedback, robust, raw)

    def weight_norm(self) -> float:
        """``‖Ŵ‖₂``."""
        s = 0.0
        for w in self.weights:
            s += w * w
        return math.sqrt(s)


# --- the two sides ----------------------------------------------------------------------

MASTER_OUTPUTS = ("q_hat", "qd_hat", "t_h_hat", "t_e_recv", "t_fb", "torque")
SLAVE_OUTPUTS = ("q_hat", "qd_hat", "t_e_hat", "q_ref", "qd_ref", "torque")


class RbfnnMaster:
    """A3's master (``RbfnnMaster``): force reflection through an admittance reference.

    Per tick: keep the freshest slave packet; read the encoder (a NaN holds the estimates);
    ``T̂_h`` from the observer; the admittance ``M q̈_d = T̂_h − K_f T̂_e,recv − B_a q̇_d``
    (semi-implicit Euler); the law tracking ``q_d``; clamp.

    Parameters
    ----------
    settings : RbfnnSettings
    common : Common

    Raises
    ------
    ConfigError
        Naming ``"rbfnn.<field>"`` or ``"common.<field>"``.
    """

    def __init__(self, settings: RbfnnSettings, common: Common) -> None:
        settings.validate("rbfnn")
        common.validate("common")
        self.dt = common.dt
        self.k_f = common.gains.k_f
        self.m_a = common.master_inertia
        self.b_a = settings.admittance_damping
        self.torque_limit = common.master_torque_limit
        self.law = LewisLaw(settings, common.dt)
        self.vel = DirtyDerivative(settings.velocity_cutoff, common.dt)
        self.dob = ExternalTorqueObserver(
            settings.observer_cutoff,
            common.master_inertia,
            common.master_vv,
            common.master_vc,
            settings.friction_eps,
            common.dt,
        )
        self.held: FeedbackPacket | None = None
        self.rejected = 0
        """Packets dropped as implausible (``packet::screen``)."""
        self.primed = False
        self.q = 0.0
        self.qd = 0.0
        self.t_h = 0.0
        self.q_d = 0.0
        self.qd_d = 0.0
        self.torque = 0.0
        self.tick = 0
        self.terms: LawTerms | None = None
        self._out: dict[str, float] = dict.fromkeys(MASTER_OUTPUTS, math.nan)

    def step(self, y: float, packet: FeedbackPacket | None = None) -> tuple[float, ForwardPacket]:
        """One tick (``RbfnnMaster::step``).

        Parameters
        ----------
        y : float
            Encoder reading, rad (NaN: missing).
        packet : FeedbackPacket or None
            The slave packet that arrived this tick, if any (an implausible one is dropped
            and counted in ``rejected``).

        Returns
        -------
        torque : float
            N·m, within the limit.
        packet : ForwardPacket

        Raises
        ------
        NumericalError
            A non-finite torque.
        """
        p, dropped = screen(packet, False)
        self.rejected += dropped
        if p is not None:
            self.held, _ = hold_freshest(self.held, p)
        if plausible_reading(y):
            if not self.primed:
                self.vel.reset(y)
                self.q_d = y
                self.qd_d = 0.0
                self.primed = True
            self.q = y
            self.qd = self.vel.update(y)
            self.t_h = self.dob.update(self.qd, self.torque)
        t_e_recv = 0.0 if self.held is None else self.held.t_e
        qdd_d = (self.t_h - self.k_f * t_e_recv - self.b_a * self.qd_d) / self.m_a
        self.qd_d += self.dt * qdd_d
        self.q_d += self.dt * self.qd_d
        terms = self.law.step(self.q, self.qd, self.q_d, self.qd_d, qdd_d)
        if not math.isfinite(terms.raw):
            raise NumericalError("rbfnn master torque is not finite")
        torque = clamp_torque(terms.raw, self.torque_limit)
        self.torque = torque
        self.terms = terms
        self._out = {
            "q_hat": self.q,
            "qd_hat": self.qd,
            "t_h_hat": self.t_h,
            "t_e_recv": t_e_recv,
            "t_fb": t_e_recv,
            "torque": torque,
        }
        out = ForwardPacket(
            seq=self.tick,
            sent=float(self.tick) * self.dt,
            q=self.q,
            qd=self.qd,
            aux=(self.q_d, terms.r, terms.network, self.law.weight_norm()),
        )
        self.tick += 1
        return torque, out

    def outputs(self) -> dict[str, float]:
        """This tick's outputs (the filled fields of ``MasterOutputs``; the rest NaN)."""
        return dict(self._out)


class RbfnnSlave:
    """A3's slave (``RbfnnSlave``): the law tracking the master position as received.

    ``q_d`` is the freshest master position held; ``q̇_d`` and ``q̈_d`` are filtered
    differences of it (reset at the first packet). Before the first packet the slave
    holds its position (``q_d = q̂``, derivatives 0).

    Parameters
    ----------
    settings : RbfnnSettings
    common : Common
    """

    def __init__(self, settings: RbfnnSettings, common: Common) -> None:
        settings.validate("rbfnn")
        common.validate("common")
        self.dt = common.dt
        self.torque_limit = common.slave_torque_limit
        self.law = LewisLaw(settings, common.dt)
        self.vel = DirtyDerivative(settings.velocity_cutoff, common.dt)
        self.ref_v = DirtyDerivative(settings.reference_cutoff, common.dt)
        self.ref_a = DirtyDerivative(settings.reference_cutoff, common.dt)
        self.dob = ExternalTorqueObserver(
            settings.observer_cutoff,
            common.slave_inertia,
            common.slave_vv,
            common.slave_vc,
            settings.friction_eps,
            common.dt,
        )
        self.held: ForwardPacket | None = None
        self.rejected = 0
        """Packets dropped as implausible (``packet::screen``)."""
        self.primed = False
        self.q = 0.0
        self.qd = 0.0
        self.t_e = 0.0
        self.torque = 0.0
        self.impulse = 0.0
        self.tick = 0
        self.terms: LawTerms | None = None
        self._out: dict[str, float] = dict.fromkeys(SLAVE_OUTPUTS, math.nan)

    def step(self, y: float, packet: ForwardPacket | None = None) -> tuple[float, FeedbackPacket]:
        """One tick (``RbfnnSlave::step``).

        Parameters
        ----------
        y : float
            Encoder reading, rad (NaN: missing).
        packet : ForwardPacket or None
            The master packet that arrived this tick, if any (an implausible one is dropped
            and counted in ``rejected``).

        Returns
        -------
        torque : float
            N·m, within the limit.
        packet : FeedbackPacket

        Raises
        ------
        NumericalError
            A non-finite torque.
        """
        p, dropped = screen(packet, False)
        self.rejected += dropped
        if p is not None:
            if self.held is None:
                # No spike from the jump to the first reference.
                self.ref_v.reset(p.q)
                self.ref_a.reset(0.0)
            self.held, _ = hold_freshest(self.held, p)
        if plausible_reading(y):
            if not self.primed:
                self.vel.reset(y)
                self.primed = True
            self.q = y
            self.qd = self.vel.update(y)
            self.t_e = -self.dob.update(self.qd, self.torque)
        held = self.held
        if held is None:
            q_d, qd_d, qdd_d = self.q, 0.0, 0.0
        else:
            q_d = held.q
            qd_d = self.ref_v.update(q_d)
            qdd_d = self.ref_a.update(qd_d)
        terms = self.law.step(self.q, self.qd, q_d, qd_d, qdd_d)
        if not math.isfinite(terms.raw):
            raise NumericalError("rbfnn slave torque is not finite")
        torque = clamp_torque(terms.raw, self.torque_limit)
        self.torque = torque
        self.terms = terms
        self._out = {
            "q_hat": self.q,
            "qd_hat": self.qd,
            "t_e_hat": self.t_e,
            "q_ref": math.nan if held is None else q_d,
            "qd_ref": math.nan if held is None else qd_d,
            "torque": torque,
        }
        out = FeedbackPacket(
            seq=self.tick,
            sent=float(self.tick) * self.dt,
            q=self.q,
            qd=self.qd,
            t_e=self.t_e,
            torque=torque,
            impulse=self.impulse,
            echo=None if held is None else Echo(seq=held.seq, sent=held.sent, q=held.q),
            aux=(q_d, terms.r, terms.network, self.law.weight_norm()),
        )
        self.impulse += torque * self.dt
        self.tick += 1
        return torque, out

    def outputs(self) -> dict[str, float]:
        """This tick's outputs (the filled fields of ``SlaveOutputs``; the rest NaN)."""
        return dict(self._out)
