"""One teleoperation experiment, as data: :class:`Scenario` and its parts.

A :class:`Scenario` holds every setting of one run: the two devices, the operator and the
wall, the two channels, the gains and the settings of every observer. It is plain data
(mutable ``@dataclass`` es of builtins) with

- :meth:`Scenario.validate`, which refuses the first invalid setting with a
  :class:`~teleop_asp.errors.ConfigError` naming it by its dotted path
  (``"wall.k_e"``, ``"forward.delay.low"``, ``"ieaob_s.q[5]"``);
- :meth:`Scenario.to_dict` / :meth:`Scenario.from_dict`, the nested dict of builtins that
  the Rust core (``teleop_asp._core.simulate``) receives;
- :meth:`Scenario.to_toml` / :meth:`Scenario.from_toml` (and :meth:`Scenario.save` /
  :meth:`Scenario.load`), an exact text round trip (floats are written with ``repr``);
- :meth:`Scenario.replace`, a validated copy with some settings changed by dotted key.

Units are SI throughout (rad, rad/s, N·m, kg·m², s). The named scenarios of the paper are
in :mod:`teleop_asp.scenarios`.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib
import math
import numbers
import re
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._files import UnsafeFileError, read_bounded
from .errors import ConfigError

__all__ = [
    "FIG4_POSITIONS",
    "FIG4_TIMES",
    "CdobCfg",
    "Channel",
    "Delay",
    "DelayObserverCfg",
    "Device",
    "Gains",
    "Intent",
    "Loss",
    "Observer",
    "Operator",
    "Predictor",
    "RbfnnCfg",
    "Scenario",
    "Smc",
    "TdpaCfg",
    "Vim",
    "Wall",
    "WaveCfg",
    "WaveObserverCfg",
]

# The intended motion of Fig. 4: three excursions to 0.45 rad, beyond the wall at 0.25 rad,
# so that contact falls near [1.5, 4.2], [6.3, 11] and [12.9, 16.5] s (DESIGN §5).
FIG4_TIMES: tuple[float, ...] = (
    0.0, 0.65, 2.15, 3.6, 4.8, 5.4, 6.8, 10.4, 11.6, 12.0, 13.4, 15.9, 17.1, 18.0,
)  # fmt: skip
FIG4_POSITIONS: tuple[float, ...] = (
    0.0, 0.0, 0.45, 0.45, 0.0, 0.0, 0.45, 0.45, 0.0, 0.0, 0.45, 0.45, 0.0, 0.0,
)  # fmt: skip

#: The controllers a scenario can run (``Scenario.controller``).
CONTROLLERS = ("a1", "direct", "a2", "a3", "wave", "tdpa")
#: Seeds are written to TOML, whose integers are 64-bit signed.
SEED_MAX = 2**63 - 1
#: The core's rule for a scenario's name (``teleop_core::scenario``), for documentation: a
#: slug, safe as one component of a path (it names the directory ``teleop-asp run``
#: writes), 1 to 64 characters; ``..`` is refused besides.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
#: Largest scenario file :meth:`Scenario.load` reads, bytes (1 MiB: a delay trace of
#: some 45 000 samples).
MAX_FILE_BYTES = 2**20

# --- the parts --------------------------------------------------------------------------


@dataclass
class Device:
    """One simulated 1-DOF Phantom joint (37): ``M q̈ + v_c sgn(q̇) + v_v q̇ = T_motor ± T_ext``.

    Parameters
    ----------
    m : float
        Inertia ``M`` (kg·m², > 0).
    v_v : float
        Viscous friction coefficient (N·m·s/rad). The paper prints a negative value
        (DESIGN §3.8), so any finite value is accepted.
    v_c : float
        Coulomb friction (N·m, >= 0).
    substeps : int
        Integration substeps per control tick (1..=1000).
    stiction_velocity : float
        Half-width of the stick band of Karnopp's friction model (rad/s, > 0).
    encoder_resolution : float
        Quantisation step of the encoder (rad, >= 0; 0: none).
    noise_sigma : float
        Standard deviation of additive position noise (rad, >= 0).
    torque_limit : float
        Saturation of the motor torque ``|T| <= torque_limit`` (N·m, > 0; ``inf``: none).
    q0, qd0 : float
        Initial position (rad) and velocity (rad/s).
    fault : {"none", "nan", "inf", "frozen", "offset"}
        A sensor fault injected into the encoder readings the controller sees during
        ``[fault_start, fault_end)``: NaN, ``+inf``, the last good reading repeated, or the
        reading plus ``fault_offset`` (``docs/faults.md``).
    fault_start, fault_end : float
        The fault's window (s, finite, ``fault_start < fault_end`` unless ``"none"``).
    fault_offset : float
        The offset of an ``"offset"`` fault (rad, finite).
    """

    m: float = 5e-3
    v_v: float = -1.5e-3
    v_c: float = 1e-3
    substeps: int = 10
    stiction_velocity: float = 1e-3
    encoder_resolution: float = 4.2e-4
    noise_sigma: float = 0.0
    torque_limit: float = 0.5
    q0: float = 0.0
    qd0: float = 0.0
    fault: str = "none"
    fault_start: float = 0.0
    fault_end: float = 0.0
    fault_offset: float = 0.0


@dataclass
class Intent:
    """The motion the operator intends, which the operator's impedance tracks.

    Parameters
    ----------
    kind : {"waypoints", "sine", "trace"}
        ``"waypoints"``: rest-to-rest smoothstep moves through ``(times, positions)``,
        ``positions[0]`` before the first time and the last position after the last;
        ``"sine"``: ``offset + amplitude · sin(2π t / period + phase)``; ``"trace"``:
        ``positions`` sampled every ``trace_dt`` from ``t = 0``, interpolated linearly, the
        ends held.
    times : list of float, shape (n,)
        Waypoint times (s), strictly increasing. Default: the Fig. 4 motion
        (:data:`FIG4_TIMES`).
    positions : list of float, shape (n,)
        Waypoint positions (rad), or the trace. Default :data:`FIG4_POSITIONS`.
    amplitude : float
        Sine amplitude (rad).
    period : float
        Sine period (s, > 0).
    phase : float
        Sine phase (rad).
    offset : float
        Sine offset (rad).
    trace_dt : float
        Sampling interval of the trace (s, > 0).
    """

    kind: str = "waypoints"
    times: list[float] = field(default_factory=lambda: list(FIG4_TIMES))
    positions: list[float] = field(default_factory=lambda: list(FIG4_POSITIONS))
    amplitude: float = 0.45
    period: float = 5.5
    phase: float = 0.0
    offset: float = 0.0
    trace_dt: float = 1e-3


@dataclass
class Operator:
    """The operator: an impedance tracking the intended motion.

    ``T_h = k_h (q_intent − q_m) + b_h (q̇_intent − q̇_m)``, until the hand lets go.

    Parameters
    ----------
    k_h : float
        Stiffness (N·m/rad, >= 0).
    b_h : float
        Damping (N·m·s/rad, >= 0).
    intent : Intent
        The intended motion.
    release_at : float or None
        When the hand lets go of the master (s, >= 0): ``T_h = 0`` from then on (hands
        off); ``None`` (``false`` in TOML): never.
    """

    k_h: float = 0.5
    b_h: float = 0.02
    intent: Intent = field(default_factory=Intent)
    release_at: float | None = None


@dataclass
class Wall:
    """The environment: a one-sided spring-damper wall.

    ``T_e = max(0, k_e (q_s − position) + b_e q̇_s)`` beyond ``position``, 0 before it;
    ``T_e >= 0`` pushes the slave back.

    Parameters
    ----------
    position : float
        Contact position (rad).
    k_e : float
        Stiffness (N·m/rad, >= 0).
    b_e : float
        Damping (N·m·s/rad, >= 0).
    """

    position: float = 0.25
    k_e: float = 1.0
    b_e: float = 0.005


@dataclass
class Delay:
    """The delay process of one direction, drawn per packet.

    Parameters
    ----------
    kind : {"uniform", "constant", "piecewise", "random_walk", "trace", "pareto", "transport"}
        ``"uniform"``: i.i.d. on ``[low, high]``; ``"constant"``: ``value``;
        ``"piecewise"``: ``delays[i]`` from ``times[i]`` on; ``"random_walk"``: from
        ``value``, steps of standard deviation ``sigma·√dt``, reflected into
        ``[low, high]``; ``"trace"``: ``trace[k]`` for the packet sent at tick ``k``, the
        last value held past the end; ``"pareto"``: i.i.d. Pareto of tail index ``alpha``
        truncated to ``[low, high]`` (heavy-tailed, bounded; ``low > 0``);
        ``"transport"``: a variable transport delay ``y(t) = u(t − τ(t))``, the random walk
        smoothed by a first-order lag of time constant ``smoothing``, so that ``τ``
        changes smoothly and packets never overtake one another (docs/simulation.md).
    value : float
        Constant delay, or start of the random walk or of the transport delay (s, >= 0).
    low, high : float
        Bounds (s, ``0 <= low <= high``).
    times : list of float, shape (n,)
        Switching times of the piecewise delay (s), strictly increasing from exactly 0.
    delays : list of float, shape (n,)
        Piecewise delays (s, >= 0).
    sigma : float
        Intensity of the random walk (s/√s, >= 0).
    trace : list of float, shape (n,)
        One delay per send tick (s, >= 0; at least one).
    alpha : float
        Tail index of the Pareto delay (> 0; smaller is heavier).
    smoothing : float
        Time constant of the transport delay's lag (s, > 0, and >= ``high − low`` so that
        ``τ`` falls slower than time passes).
    """

    kind: str = "uniform"
    value: float = 0.1
    low: float = 0.04
    high: float = 0.2
    times: list[float] = field(default_factory=lambda: [0.0])
    delays: list[float] = field(default_factory=lambda: [0.1])
    sigma: float = 0.01
    trace: list[float] = field(default_factory=list)
    alpha: float = 1.5
    smoothing: float = 0.5


@dataclass
class Loss:
    """Packet loss of one direction.

    Parameters
    ----------
    kind : {"none", "bernoulli", "gilbert_elliott"}
        ``"bernoulli"``: each packet lost with probability ``p``; ``"gilbert_elliott"``:
        a two-state Markov chain, good → bad with ``p_good_to_bad`` and bad → good with
        ``p_bad_to_good`` per packet, losing with ``loss_good`` / ``loss_bad`` in each state.
    p, p_good_to_bad, p_bad_to_good, loss_good, loss_bad : float
        Probabilities, in ``[0, 1]``.
    """

    kind: str = "none"
    p: float = 0.0
    p_good_to_bad: float = 0.0
    p_bad_to_good: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0


@dataclass
class Channel:
    """One direction of the network: a delay process, losses and duplicates.

    Parameters
    ----------
    delay : Delay
        Delay of each packet.
    loss : Loss
        Loss of packets.
    duplicate : float
        Probability that a packet is delivered twice (``[0, 1]``).
    outages : list of [start, end]
        Windows (s, finite, ``start < end``) during which every packet sent is lost.
    corrupt : float
        Probability that a packet that gets through arrives with a payload value NaN,
        infinite or far out of range (``[0, 1]``); the receiver drops and counts it.
    """

    delay: Delay = field(default_factory=Delay)
    loss: Loss = field(default_factory=Loss)
    duplicate: float = 0.0
    outages: list[list[float]] = field(default_factory=list)
    corrupt: float = 0.0


@dataclass
class Gains:
    """Gains of the position and force controllers (25): ``C_p = K_v s + K_p``, ``C_f = K_f``.

    Parameters
    ----------
    k_p : float
        Position gain (N·m/rad, >= 0).
    k_v : float
        Velocity gain (N·m·s/rad, >= 0).
    k_f : float
        Force gain (dimensionless, > 0; the sliding surface (33) divides by it).
    """

    k_p: float = 0.5
    k_v: float = 5.0
    k_f: float = 0.8


@dataclass
class Smc:
    """The sliding-mode term (36): ``T_sliding = −K_l σ − K_s sat(σ/φ)``.

    Parameters
    ----------
    enabled : bool
        Whether the master adds ``T_sliding``.
    k_l : float
        Linear gain (1/s, >= 0).
    k_s : float
        Switching gain (N·m, >= 0).
    phi : float
        Width of the boundary layer of ``sat(σ/φ)`` (N·m·s, >= 0); 0 is the paper's ``sgn``.
    """

    enabled: bool = True
    k_l: float = 1.2
    k_s: float = 1.2
    phi: float = 0.0


_Printed = typing.TypeVar("_Printed", bound="_PrintedSettings")


class _PrintedSettings:
    """An estimator's settings that section IV.A prints: :meth:`paper` gives them, as the
    core's ``paper`` preset states them at :attr:`_PAPER_AT`; :meth:`tuned` gives the
    defaults of the class, those that work (DESIGN §5)."""

    _PAPER_AT: typing.ClassVar[str]

    @classmethod
    def tuned(cls: type[_Printed]) -> _Printed:
        """The tuned settings: the defaults of the class.

        Returns
        -------
        the class
        """
        return cls()

    @classmethod
    def paper(cls: type[_Printed]) -> _Printed:
        """The settings printed in section IV.A (the core's ``paper`` preset).

        Returns
        -------
        the class
        """
        return _preset_part(cls, "paper", cls._PAPER_AT)


@dataclass
class Observer(_PrintedSettings):
    """Settings of one IEAOB (21): the master's, the slave's or the VIM's.

    The same settings as :class:`teleop_asp.Ieaob`; state ``X = [q, q̇, M, v_v, v_c, T_ext]``.
    :meth:`tuned` (the defaults): small parameter noise, the force-jump detector on;
    :meth:`paper`: the printed settings, the detector off (the same for the master, the
    slave and the VIM).

    Parameters
    ----------
    x0 : list of float, shape (6,), or None
        Initial estimate; ``None``: the side's printed ``X̂0`` (section IV.A: the master's
        true values, the slave's and the VIM's 20 % low). ``x0[2]`` (``M̂``) >= 1e-5.
    q : list of float, shape (6,)
        Diagonal of the process-noise covariance per tick (>= 0).
    r : float
        Variance of the position measurement (rad², > 0).
    p0 : list of float, shape (6,)
        Diagonal of the initial covariance (> 0).
    eps : float
        Width of the smooth sign ``tanh(q̇/ε)`` of the friction model (rad/s, > 0).
    detect : bool
        Whether the force-jump detector runs (docs/ieaob.md).
    cusum_drift : float
        Drift of the detector's CUSUM (>= 0).
    cusum_threshold : float
        Alarm threshold of the CUSUM (> 0).
    jump_var_q, jump_var_qd, jump_var_t : float
        Variance added to ``q``, ``q̇``, ``T_ext`` on a detection (>= 0).
    refractory : int
        Ticks after a detection during which no other is raised (0..2³²−1).
    learn_gate : float or None
        Beyond the paper: learn ``M``, ``v_v``, ``v_c`` only while ``|T̂_ext|`` is below this
        (N·m, >= 0) and the detector rests; above it they are held (docs/ieaob.md).
        ``None``: always learn (the paper's filter; ``false`` in TOML, which has no null).
    contact_q_t : float or None
        Beyond the paper: the per-tick variance of ``T_ext`` while the parameters are held
        (>= 0), in place of ``q[5]``: against a wall the external torque moves with the
        joint. ``None``: ``q[5]`` throughout.
    """

    x0: list[float] | None = None
    q: list[float] = field(default_factory=lambda: [1e-14, 1e-10, 1e-20, 1e-20, 1e-20, 1e-12])
    r: float = 1e-8
    p0: list[float] = field(default_factory=lambda: [1e-8, 1e-6, 1e-6, 1e-6, 1e-6, 1e-4])
    eps: float = 1e-3
    detect: bool = True
    cusum_drift: float = 0.5
    cusum_threshold: float = 10.0
    jump_var_q: float = 1e-6
    jump_var_qd: float = 1e-2
    jump_var_t: float = 1e-4
    refractory: int = 200
    learn_gate: float | None = None
    contact_q_t: float | None = None

    _PAPER_AT = "ieaob_m"


@dataclass
class DelayObserverCfg(_PrintedSettings):
    """Settings of the round-trip delay observer (16)–(20), as :class:`teleop_asp.DelayObserver`.

    :meth:`tuned` (the defaults): re-acquisition on (docs/delay_observer.md); :meth:`paper`:
    the printed settings, re-acquisition off. The printed ``X̂_t0 = 0`` puts ``τ̂0 = 0``
    outside ``[tau_min, tau_max]``; it starts at ``tau_min`` instead, the nearest valid value
    (as ``teleop_asp.DelayObserver.paper``).

    Parameters
    ----------
    order : int
        Padé order (1..10).
    tau0 : float
        Initial estimate (s), in ``[tau_min, tau_max]``.
    tau_min, tau_max : float
        Clamp of the estimate (s, ``0 < tau_min < tau_max <= 60``), Assumption 1. ``tau``
        is a round trip: a minute bounds it (:data:`MAX_TAU`; the Earth–Moon round trip is
        2.6 s) and the buffers sized by it.
    q : list of float, shape (order + 1,)
        Diagonal of the process-noise covariance (>= 0).
    r : float
        Variance of the echo measurement (rad², > 0).
    p0 : list of float, shape (order + 1,)
        Diagonal of the initial covariance (> 0).
    reacquire : bool
        Whether a detected jump of the delay triggers re-acquisition by a bank of models.
    bank_size : int
        Models in the re-acquisition bank (3..=10000, as the NumPy twin; the core allocates
        the bank up front, so a huge bank would exhaust memory).
    bank_window : float
        Window over which the bank scores its models (s, >= dt).
    detect_window : float
        Window of the jump detector (s, >= dt).
    detect_threshold : float
        Threshold of the jump detector (> 0).
    holdoff : float
        Time after a re-acquisition during which no other starts (s, >= 0).
    """

    order: int = 2
    tau0: float = 0.1
    tau_min: float = 0.01
    tau_max: float = 0.5
    q: list[float] = field(default_factory=lambda: [1e-10] * 3)
    r: float = 1e-6
    p0: list[float] = field(default_factory=lambda: [1e-2] * 3)
    reacquire: bool = True
    bank_size: int = 50
    bank_window: float = 0.02
    detect_window: float = 0.02
    detect_threshold: float = 4.0
    holdoff: float = 0.03

    _PAPER_AT = "delay_observer"


@dataclass
class Vim:
    """Settings of the virtual internal model (11)–(15) (DESIGN §3.5).

    The VIM is a virtual slave in contact with a virtual wall identified online, by
    recursive least squares with forgetting, from the slave data that reach the master.

    Parameters
    ----------
    contact_threshold : float
        Received ``T̂_e`` above which a sample is fitted to the wall model (N·m, >= 0).
    forgetting : float
        Forgetting factor of the wall's least squares (``(0, 1]``).
    p0 : float
        Initial covariance of the wall's least squares (> 0).
    k_max : float
        Upper bound of the identified stiffness (N·m/rad, > 0).
    b_max : float
        Upper bound of the identified damping (N·m·s/rad, >= 0).
    max_catchup : int
        Most slave ticks the VIM's IEAOB is propagated for one packet (1..2³²−1).
    substeps : int
        Integration substeps of the virtual slave per tick (1..=1000).
    environment : bool
        The identified wall acts on the virtual slave and gives ``T̂_ve``; ``False`` (an
        ablation): the virtual slave moves freely and ``T̂_ve = 0`` (the fit still runs).
    """

    contact_threshold: float = 5e-3
    forgetting: float = 0.999
    p0: float = 1e4
    k_max: float = 1e3
    b_max: float = 10.0
    max_catchup: int = 250
    substeps: int = 4
    environment: bool = True


#: Where A1's Smith predictor takes its round trip (``Predictor.delay``).
DELAY_SOURCES = ("estimated", "fixed", "timestamp")


@dataclass
class Predictor:
    """A1's Smith predictor (7): whether it runs and where its round trip comes from.

    The defaults are the paper's scheme; the other settings are its ablation
    (:func:`teleop_asp.ablate`, docs/controllers.md).

    Parameters
    ----------
    enabled : bool
        The Smith correction ``T_fb = T̂_ve + (T̂_e,recv − T̂_ve(t − τ))``; ``False``: the
        master feeds back the received ``T̂_e`` as it is (the VIM and the sliding term
        stay).
    delay : {"estimated", "fixed", "timestamp"}
        ``"estimated"``: the delay observer's ``τ̂`` (16)–(20); ``"fixed"``:
        :attr:`fixed_delay`, a fixed Smith predictor; ``"timestamp"``: the age of the
        echoed master sample held, from its send time (growing while no fresher echo
        arrives; frozen while the link is down; ``tau0`` before the first).
    fixed_delay : float
        The round trip held with ``delay = "fixed"`` (s, within the delay observer's
        ``[tau_min, tau_max]``).
    """

    enabled: bool = True
    delay: str = "estimated"
    fixed_delay: float = 0.1


# --- the comparison controllers (docs/baselines/) ---------------------------------------

#: How CDOB's printed ``K_p``, ``K_v`` are read (``CdobCfg.gain_dimension``).
GAIN_DIMENSIONS = ("acceleration", "torque")
#: Inputs and units of A3's RBF network (``RbfnnCfg.centres`` is ``INPUTS × UNITS``).
RBFNN_INPUTS = 5
RBFNN_UNITS = 7
#: Largest ``WaveCfg.rate_window`` (ticks).
MAX_RATE_WINDOW = 100_000

# 0.1 × [−1.5 −1 −0.5 0 0.5 1 1.5], each entry the product ``0.1 * v`` as the core computes
# it (``PAPER_CENTRES`` of ``rbfnn.rs``).
_PAPER_CENTRE_ROW = (0.1 * -1.5, -0.1, 0.1 * -0.5, 0.0, 0.1 * 0.5, 0.1, 0.1 * 1.5)


def _paper_centres() -> list[list[float]]:
    return [list(_PAPER_CENTRE_ROW) for _ in range(RBFNN_INPUTS)]


@dataclass
class CdobCfg:
    """Settings of A2, the communication disturbance observer (``docs/baselines/cdob.md``).

    The defaults are ``CdobSettings::paper()``. Its printed ``K_p``, ``K_v``, ``K_f`` are
    :attr:`Scenario.gains`. Values marked *[inferred]* are not printed in the paper.

    Parameters
    ----------
    g_d : float
        Cut-off of the disturbance observer (DOB) (rad/s, > 0). Printed: 25.
    g_reac : float
        Cut-off of the reaction-torque observer (RTOB) (rad/s, > 0). Printed: 50.
    g_c : float
        Cut-off of the CDOB (rad/s, > 0). *[inferred]* ``= g_d``.
    g_v : float
        Cut-off of the pseudo-derivative velocity (rad/s, > 0). *[inferred]* 200, four
        times ``g_reac``.
    friction_eps : float
        Smoothing velocity of the modelled Coulomb sign the RTOB removes,
        ``v_c tanh(q̇/ε)`` (rad/s, > 0). *[inferred]* 1e-3, the IEAOB's.
    j_f : float or None
        Inertia that turns torques into accelerations in the bilateral law, one value for
        both sides (kg·m², > 0); ``None``: the master's model inertia. *[inferred]*
    gain_dimension : {"acceleration", "torque"}
        How ``K_p``, ``K_v`` are read: ``"acceleration"``, ``ẍ_ref = K_p e + K_v ė``
        (Ohnishi's); ``"torque"``, ``ẍ_ref = (K_p e + K_v ė)/J_f`` as in A1.
        *[inferred]* ``"acceleration"``.
    cdob : bool
        The CDOB on (A2) or off (the plain four-channel law over the delay).
    """

    g_d: float = 25.0
    g_reac: float = 50.0
    g_c: float = 25.0
    g_v: float = 200.0
    friction_eps: float = 1e-3
    j_f: float | None = None
    gain_dimension: str = "acceleration"
    cdob: bool = True


@dataclass
class RbfnnCfg:
    """Settings of A3, the RBF-network adaptive controller (``docs/baselines/rbfnn.md``).

    The defaults are ``RbfnnSettings::paper()``, the same on both sides. Values marked
    *[inferred]* are not printed in the paper.

    Parameters
    ----------
    lambda_ : float
        ``Λ`` of ``r = ė + Λe`` (1/s, > 0). Printed: 5. (``lambda`` is a Python keyword, so
        the setting is ``lambda_`` here, in the dict and in TOML.)
    k_v : float
        ``K_v`` (N·m·s/rad, >= 0). Printed: 50.
    gamma_n : float
        ``γ_N = ε_N + b_d``, the robust term's gain (N·m, >= 0). Printed: 0.3.
    gamma : float
        ``Γ``, the adaptation gain ``Γ·I`` (>= 0). Printed: 2.5.
    kappa : float
        ``κ``, the e-modification gain (>= 0). Printed: 0.01.
    width : float
        ``b``, the Gaussians' width (> 0). Printed: 0.2.
    centres : list of list of float, shape (5, 7)
        ``E``: ``centres[i][j]`` is input ``i`` of unit ``j`` (finite). Printed: every row
        ``0.1 × [−1.5, −1, −0.5, 0, 0.5, 1, 1.5]``.
    d_d : float
        ``D_d``, the nominal model's inertia multiplying ``q̈_r`` (finite). Printed: 1.8.
    c_d : float
        ``C_d``, the nominal model's Coriolis term multiplying ``q̇_r`` (finite). Printed: 0.
    g_d : float
        ``G_d``, the nominal model's gravity, entering as ``G_d cos q`` (finite). Printed:
        19.6 (the ``cos q`` is *[inferred]*).
    velocity_cutoff : float
        Cut-off of the filtered difference that gives ``q̂̇`` from the encoder (rad/s, > 0).
        *[inferred]* 200.
    reference_cutoff : float
        Cut-off of the filtered differences that give the slave's ``q̇_d``, ``q̈_d`` from the
        held master position (rad/s, > 0). *[inferred]* 200.
    observer_cutoff : float
        Cut-off of the external-torque observers (``T̂_h``, ``T̂_e``) (rad/s, > 0).
        *[inferred]* 200.
    friction_eps : float
        Smoothing velocity of the sign in the observers' model friction (rad/s, > 0).
        *[inferred]* 1e-3, the IEAOB's.
    admittance_damping : float
        Damping ``B_a`` of the master's admittance (N·m·s/rad, >= 0). *[inferred]* 0.
    """

    lambda_: float = 5.0
    k_v: float = 50.0
    gamma_n: float = 0.3
    gamma: float = 2.5
    kappa: float = 0.01
    width: float = 0.2
    centres: list[list[float]] = field(default_factory=_paper_centres)
    d_d: float = 1.8
    c_d: float = 0.0
    g_d: float = 19.6
    velocity_cutoff: float = 200.0
    reference_cutoff: float = 200.0
    observer_cutoff: float = 200.0
    friction_eps: float = 1e-3
    admittance_damping: float = 0.0


@dataclass
class WaveObserverCfg:
    """The fixed-gain joint observer of ``[q, q̇, d]`` of the wave and TDPA baselines.

    *[inferred]* throughout: the baselines have no IEAOB, so they get the textbook
    estimator (``ObserverSettings::paper()``; ``docs/baselines/tdpa.md``).

    Parameters
    ----------
    bandwidth : float
        ``ω_o``: the three poles of the estimation error sit at ``exp(−ω_o dt)``
        (rad/s, > 0). *[inferred]* 80.
    eps : float
        Smoothing velocity of the modelled Coulomb friction's sign (rad/s, > 0).
        *[inferred]* 1e-3.
    """

    bandwidth: float = 80.0
    eps: float = 1e-3


@dataclass
class WaveCfg:
    """Settings of the wave-variable baseline (``docs/baselines/wave.md``).

    Nothing here is printed in the paper: every value is *[inferred]*
    (``WaveSettings::paper()``).

    Parameters
    ----------
    b : float
        Wave impedance (N·m·s/rad, > 0). *[inferred]* 0.1.
    rate_window : int
        Ticks over which ``Ṫ`` is read from the held packets' send times for the
        ``√(1 − Ṫ)`` scaling (0..=100000; 0: no scaling). *[inferred]* 1.
    filter_cutoff : float
        Cut-off of the low-pass on each received wave (rad/s, >= 0; 0: none).
        *[inferred]* 30.
    drift_gain : float
        Gain ``λ`` of the drift correction on the wave integral (1/s, >= 0,
        ``λ dt <= 1``; 0: none). *[inferred]* 5.
    energy_limit : bool
        Never put out more wave energy than was sent. *[inferred]* on.
    observer : WaveObserverCfg
        The joint observer of both ends.
    """

    b: float = 0.1
    rate_window: int = 1
    filter_cutoff: float = 30.0
    drift_gain: float = 5.0
    energy_limit: bool = True
    observer: WaveObserverCfg = field(default_factory=WaveObserverCfg)


@dataclass
class TdpaCfg:
    """Settings of the time-domain passivity baseline (``docs/baselines/tdpa.md``).

    The defaults are ``TdpaSettings::paper()``; nothing here is printed in the paper.

    Parameters
    ----------
    passivity_control : bool
        Run the passivity controllers (``False``: the observers only, i.e. plain
        position–force reflection with its energies logged).
    drift_gain : float
        ``λ``: the slave's reference is pulled back towards the master's position at this
        rate, out of the energy budget (1/s, >= 0, ``λ dt <= 1``). *[inferred]* 1.
    observer : WaveObserverCfg
        The joint observer of both sides.
    """

    passivity_control: bool = True
    drift_gain: float = 1.0
    observer: WaveObserverCfg = field(default_factory=WaveObserverCfg)


@dataclass
class Safety:
    """A1's measurement guard and link watchdog, and every controller's soft limits
    (``docs/faults.md``), shared by the master and the slave.

    Parameters
    ----------
    t_max : float
        Silence (no fresh packet) after which a side enters its safe state (s, > 0;
        ``inf``: never).
    damping : float
        The master's damping in the safe state, and either side's on the last consistent
        velocity when no reading can be trusted (N·m·s/rad, > ``-v_v`` of both devices:
        the printed plant's negative viscous term makes a joint left alone speed up).
    ramp : float
        Time to blend from the safe torque back to the law's on resuming (s, >= 0).
    q_range : float
        Largest plausible ``|position|`` of a reading or a packet (rad, > 0).
    q_limit : float
        The working range ``|q| <= q_limit`` of both joints (rad, ``0 < q_limit < q_range``),
        for every controller: a side whose joint, braking at full torque, would not stop
        inside it (``|q| + 2|q̇|dt + 2·q̇²/(2 τ_lim/M) > q_limit`` moving outwards, ``M`` the
        model's inertia) stops for good and its device is held; so does one whose joint is
        found beyond ``q_range`` (``docs/faults.md``). 1 rad, about the turn of a Phantom's
        base joint.
    chi2 : float
        χ² gate on a reading's normalised innovation (> 0; ``inf``: off).
    gate_floor : float
        Smallest innovation the gate refuses (rad, >= 0): a reading is gated when it is
        both improbable (``chi2``) and this far from the prediction. The tuned observers
        lag fast transients by up to 17 mrad on readings that are right
        (``docs/faults.md``).
    reacquire : int
        Consecutive gated readings after which the observer re-acquires (>= 1).
    frozen_ticks : int
        Identical readings after which a repeated one is not fused (>= 0; 0: off, right
        for an encoder without noise, which reads the same count for seconds at rest).
    recovery_limit : float
        The estimator trip: observer recoveries, leaking with a time constant of 1 s,
        beyond which a controller stops for good and the device is held from its encoder
        (> 0; ``inf``: never).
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


# --- the defaults: the paper's experiment with the tuned observers ----------------------
#
# A Scenario's defaults are ``teleop_asp.scenarios.paper_tuned()`` (but for its name): the
# paper's plant, operator, wall and channels, whose parts default to those values already,
# and the observer and sliding-mode settings of the core's ``paper_tuned`` preset
# (``teleop_core::scenario``), read from it here, not restated (docs/scenarios.md). The
# ``TUNED_*`` constants at the end of the module name the values in which they differ from
# the parts' own defaults.


def tuned_observers() -> tuple[Observer, Observer, Observer]:
    """The tuned IEAOB settings of the master, the slave and the VIM (the defaults).

    The tuned defaults of :class:`teleop_asp.Ieaob` with, for the master, the parameters'
    initial variance :data:`TUNED_MASTER_P0_PARAMS`, for all three the measurement
    variance :data:`TUNED_R`, and for the slave and the VIM,
    ``Q_T =`` :data:`TUNED_Q_T` and the learning gate :data:`TUNED_LEARN_GATE`: the
    core's ``paper_tuned`` preset.

    Returns
    -------
    tuple of Observer
        ``(ieaob_m, ieaob_s, ieaob_v)``, new objects on every call.
    """
    m, s, v = (_preset_part(Observer, "paper_tuned", k) for k in ("ieaob_m", "ieaob_s", "ieaob_v"))
    return m, s, v


def tuned_delay_observer() -> DelayObserverCfg:
    """The tuned delay observer (the default): the defaults of
    :class:`teleop_asp.DelayObserver` with the echo variance :data:`TUNED_DELAY_R` (the
    core's ``paper_tuned`` preset).

    Returns
    -------
    DelayObserverCfg
    """
    return _preset_part(DelayObserverCfg, "paper_tuned", "delay_observer")


def tuned_smc() -> Smc:
    """The tuned sliding mode (the default): the paper's gains, a boundary layer
    :data:`TUNED_PHI` (the core's ``paper_tuned`` preset).

    Returns
    -------
    Smc
    """
    return _preset_part(Smc, "paper_tuned", "smc")


@functools.cache
def _preset_table(name: str) -> Mapping[str, Any]:
    """The core's preset ``name`` (seed 0) as the table of its TOML text, read once."""
    from . import _core

    return _parse_toml(_core.scenario_toml(name, 0))


_Part = typing.TypeVar("_Part")


def _preset_part(tp: type[_Part], name: str, key: str) -> _Part:
    """A new ``tp`` holding the part ``key`` of the core's preset ``name``."""
    part = copy.deepcopy(_read_part(name, key))
    assert isinstance(part, tp)
    return part


@functools.cache
def _read_part(name: str, key: str) -> Any:
    tp = _hints(Scenario)[key]
    return _coerce(tp, _preset_table(name)[key], key)


# --- the scenario -----------------------------------------------------------------------


@dataclass
class Scenario:
    """Every setting of one teleoperation run.

    Parameters
    ----------
    name : str
        A label (``"paper"``, ``"custom"``, ...), also the name of the directory that
        ``teleop-asp run`` writes: 1 to 64 letters, digits, ``.``, ``_`` or ``-``, starting
        with a letter or a digit, without ``..`` (:data:`NAME_PATTERN`).
    controller : {"a1", "direct", "a2", "a3", "wave", "tdpa"}
        ``"a1"``: the paper's controller (ASP + IEAOB + SMC); ``"direct"``: direct force
        reflection, the baseline; ``"a2"`` (communication disturbance observer), ``"a3"``
        (RBF network), ``"wave"`` (wave variables), ``"tdpa"`` (time-domain passivity):
        the comparison controllers of ``docs/baselines/``, with the settings of the part
        of the same name (:attr:`a2`, ...), on the same plant, world, network and seed.
    duration : float
        Length of the run (s, > 0); the run has ``round(duration / dt)`` ticks, 1 to 1e10.
    dt : float
        Control tick (s, > 0).
    seed : int
        Seed of every random process (channels, noise), in ``0 .. 2**63 − 1``.
    master_device, slave_device : Device
        The true joints.
    operator : Operator
        The operator's impedance and intended motion.
    wall : Wall
        The environment.
    forward, feedback : Channel
        Master → slave and slave → master.
    gains : Gains
        Position and force gains (25).
    smc : Smc
        The sliding-mode term (36).
    ieaob_m, ieaob_s, ieaob_v : Observer
        The IEAOBs of the master, the slave and the VIM.
    delay_observer : DelayObserverCfg
        The round-trip delay observer.
    vim : Vim
        The virtual internal model.
    predictor : Predictor
        A1's Smith predictor (on, with the estimated round trip, by default).
    a2 : CdobCfg
        A2 (communication disturbance observer); used when ``controller = "a2"``.
    a3 : RbfnnCfg
        A3 (RBF network); used when ``controller = "a3"``.
    wave : WaveCfg
        The wave-variable baseline; used when ``controller = "wave"``.
    tdpa : TdpaCfg
        The time-domain passivity baseline; used when ``controller = "tdpa"``.
    safety : Safety
        A1's measurement guard and link watchdog (its safe states).

    Examples
    --------
    >>> s = Scenario().replace(**{"wall.k_e": 3.0, "seed": 4})
    >>> Scenario.from_toml(s.to_toml()) == s
    True
    """

    name: str = "custom"
    controller: str = "a1"
    duration: float = 18.0
    dt: float = 1e-3
    seed: int = 0
    master_device: Device = field(default_factory=Device)
    slave_device: Device = field(default_factory=Device)
    operator: Operator = field(default_factory=Operator)
    wall: Wall = field(default_factory=Wall)
    forward: Channel = field(default_factory=Channel)
    feedback: Channel = field(default_factory=Channel)
    gains: Gains = field(default_factory=Gains)
    smc: Smc = field(default_factory=lambda: tuned_smc())
    ieaob_m: Observer = field(default_factory=lambda: tuned_observers()[0])
    ieaob_s: Observer = field(default_factory=lambda: tuned_observers()[1])
    ieaob_v: Observer = field(default_factory=lambda: tuned_observers()[2])
    delay_observer: DelayObserverCfg = field(default_factory=lambda: tuned_delay_observer())
    vim: Vim = field(default_factory=Vim)
    predictor: Predictor = field(default_factory=Predictor)
    a2: CdobCfg = field(default_factory=CdobCfg)
    a3: RbfnnCfg = field(default_factory=RbfnnCfg)
    wave: WaveCfg = field(default_factory=WaveCfg)
    tdpa: TdpaCfg = field(default_factory=TdpaCfg)
    safety: Safety = field(default_factory=Safety)

    @property
    def n_ticks(self) -> int:
        """Number of ticks of the run, ``duration / dt`` rounded half away from zero (as the
        core rounds it)."""
        x = self.duration / self.dt
        if not math.isfinite(x):
            return 0  # not a run (validate() says why)
        q = math.floor(x)
        return q + 1 if x - q >= 0.5 else q  # x - q is exact: no rounding up of 0.49999...

    def validate(self) -> None:
        """Check every setting, in the core (``teleop_core::scenario``, the one place the
        rules are stated).

        The types of the fields first (a number where a number belongs, lists of the
        right kind; :meth:`to_dict`), then every value, each table whole.

        Raises
        ------
        ConfigError
            Naming the first invalid setting by its dotted path (``.field``, e.g.
            ``"forward.delay.low"`` or ``"ieaob_s.q[5]"``) and its value (``.value``).
        """
        self._validated_dict()

    def _validated_dict(self) -> dict[str, Any]:
        """:meth:`validate`, returning :meth:`to_dict` (one pass over the fields for both)."""
        from . import _core

        # The parts as instances of their types, every leaf of its type, as a dict.
        out = _coerce(Scenario, self, "", plain=True, instances=True)
        assert isinstance(out, dict)
        _core.validate_scenario(out)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a nested dict of builtins, keyed by the field names.

        This is what ``teleop_asp._core.simulate`` receives. Floats are ``float``, integers
        ``int``, lists new ``list`` s; ``x0 = None`` stays ``None``. The values are not
        validated (see :meth:`validate`), only their types.

        Returns
        -------
        dict
        """
        out = _coerce(Scenario, self, "", plain=True)
        assert isinstance(out, dict)
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Scenario:
        """Build and validate a scenario from a nested mapping.

        Parameters
        ----------
        d : mapping
            As :meth:`to_dict` returns; missing keys (at any level) take the defaults of
            ``Scenario()``, which are ``paper_tuned``'s.

        Returns
        -------
        Scenario
            Validated; every setting ``d`` leaves out at its default.

        Raises
        ------
        ConfigError
            For an unknown key (naming every unknown key of that table, ``.field`` the
            first), a value of the wrong type, or an invalid value.
        """
        s = _coerce(cls, d, "")
        assert isinstance(s, Scenario)
        s.validate()
        return s

    def to_toml(self) -> str:
        """The scenario as TOML text, one table per part.

        Floats are written with ``repr``, so :meth:`from_toml` gives back the same scenario
        exactly. TOML has no null: a ``None`` is left out where it is the default
        (``x0 = None``) and written as ``false`` where it is not (``learn_gate = false``,
        the paper's filter, whose default is ``paper_tuned``'s gate).

        Returns
        -------
        str
        """
        lines = ["# teleop-asp scenario"]
        _write_table(lines, "", self.to_dict(), Scenario().to_dict())
        return "\n".join(lines) + "\n"

    @classmethod
    def from_toml(cls, text: str) -> Scenario:
        """Parse and validate a scenario written by :meth:`to_toml` (or by hand).

        Parameters
        ----------
        text : str
            TOML text; missing keys take the defaults of ``Scenario()`` (``paper_tuned``'s).

        Returns
        -------
        Scenario
            Validated; the text's settings, every other at its default.

        Raises
        ------
        ConfigError
            For text that is not TOML, an unknown key, or an invalid setting.
        """
        return cls.from_dict(_parse_toml(text))

    def save(self, path: str | Path) -> Path:
        """Write the scenario to a ``.toml`` file (UTF-8).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
            The file written.
        """
        p = Path(path)
        p.write_text(self.to_toml(), encoding="utf-8")
        return p

    @classmethod
    def load(cls, path: str | Path, *, max_bytes: int = MAX_FILE_BYTES) -> Scenario:
        """Read and validate a scenario from a ``.toml`` file.

        Only a regular file is read (a FIFO, a device such as ``/dev/zero`` or a directory
        is refused before reading), of at most ``max_bytes`` bytes.

        Parameters
        ----------
        path : str or Path
        max_bytes : int, optional
            Largest file read, bytes (default :data:`MAX_FILE_BYTES`, 1 MiB).

        Returns
        -------
        Scenario
            Validated, as :meth:`from_toml` reads the file's text.

        Raises
        ------
        ConfigError
            As :meth:`from_toml`; for a file that is not UTF-8 text, not a regular file, or
            larger than ``max_bytes`` (``.field == "path"``).
        OSError
            If the file cannot be opened (``FileNotFoundError``, ``PermissionError``).
        """
        try:
            text = read_bounded(path, max_bytes).decode("utf-8")
        except UnsafeFileError as exc:
            raise ConfigError(f"not a scenario file: {exc}", field="path", value=str(path)) from exc
        except UnicodeDecodeError as exc:
            raise ConfigError(f"not a valid TOML scenario: {path} is not UTF-8: {exc}") from exc
        return cls.from_toml(text)

    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with some settings changed.

        Parameters
        ----------
        **changes
            Settings by name or dotted path, a list item by index in the last part:
            ``s.replace(seed=4)``, ``s.replace(**{"wall.k_e": 3.0, "ieaob_s.q[5]": 1e-10})``.
            A part may be replaced whole, by an instance or by a dict of its fields (the
            fields the dict leaves out take the defaults of ``Scenario()`` at that path, not
            their current values).

        Returns
        -------
        Scenario
            A new scenario; ``self`` is not changed.

        Raises
        ------
        ConfigError
            For an unknown path (``.field`` the key as given), a value of the wrong type, or
            a result that does not validate.
        """
        new = copy.deepcopy(self)
        for key, value in changes.items():
            _set_path(new, key, value)
        new.validate()
        return new


# --- checks -----------------------------------------------------------------------------


def _join(at: str, name: str) -> str:
    return f"{at}.{name}" if at else name


def _text(value: object) -> str:
    if isinstance(value, int) and value.bit_length() > 4000:  # str() refuses > 4300 digits
        return f"<an integer of {value.bit_length()} bits>"
    return repr(value) if isinstance(value, float) else str(value)


def _refuse(field: str, value: object, reason: str) -> ConfigError:
    text = _text(value)
    return ConfigError(f"invalid setting {field} = {text}: {reason}", field=field, value=text)


# --- types: one walk for validation, to_dict, from_dict and replace ---------------------


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """The resolved field types of part class ``cls`` (cached)."""
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _field_names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _coerce(
    tp: Any,
    value: Any,
    at: str,
    *,
    plain: bool = False,
    instances: bool = False,
    default: Any = None,
) -> Any:
    """``value`` as type ``tp`` (a part class, float, int, bool, str, list[float] or
    ``list[float] | None``), or a ConfigError naming ``at``.

    A part is accepted as an instance (``plain=False``: returned as is after checking its
    fields; ``plain=True``: as a dict) or, unless ``instances``, as a mapping of its fields
    (unknown keys refused, missing ones taken from ``default``, the part as the defaults of
    a :class:`Scenario` hold it at ``at``; without one, from ``tp()``). Integers are
    accepted for floats, never bools for numbers.
    """
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        hints = _hints(tp)
        if isinstance(value, tp):
            items = {name: getattr(value, name) for name in _field_names(tp)}
            out = {
                k: _coerce(hints[k], v, _join(at, k), plain=plain, instances=instances)
                for k, v in items.items()
            }
            return out if plain else value
        if isinstance(value, Mapping) and not instances:
            names = _field_names(tp)
            unknown = [k for k in value if k not in names]
            if unknown:
                where = f"[{at}]" if at else "the scenario"
                raise ConfigError(
                    f"unknown setting(s) {', '.join(map(str, unknown))} in {where}; "
                    f"known: {', '.join(names)}",
                    field=_join(at, str(unknown[0])),
                    value=_text(value[unknown[0]]),
                )
            obj = copy.deepcopy(default) if isinstance(default, tp) else tp()
            for k, v in value.items():
                setattr(obj, k, _coerce(hints[k], v, _join(at, k), default=getattr(obj, k)))
            return _coerce(tp, obj, at, plain=True) if plain else obj
        raise _refuse(at, value, f"must be a table of {tp.__name__} settings")
    if tp is float:
        if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
            try:
                return float(value)
            except OverflowError:  # an int beyond the doubles, 10**400 say
                raise _refuse(at, value, "must be a number within the doubles") from None
        raise _refuse(at, value, "must be a number")
    if tp is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
            return int(value)
        raise _refuse(at, value, "must be an integer")
    if tp is bool:
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        raise _refuse(at, value, "must be true or false")
    if tp is str:
        if isinstance(value, str):
            return value
        raise _refuse(at, value, "must be a string")
    args = typing.get_args(tp)
    if typing.get_origin(tp) is list:
        if isinstance(value, np.ndarray) and value.ndim >= 1:
            value = value.tolist()
        if isinstance(value, (list, tuple)):
            return [_coerce(args[0], v, f"{at}[{i}]") for i, v in enumerate(value)]
        raise _refuse(at, value, "must be a list of numbers")
    if type(None) in args:  # X | None; ``false`` is None too (TOML has no null)
        if value is None or value is False:
            return None
        (inner,) = (a for a in args if a is not type(None))
        return _coerce(inner, value, at, plain=plain)
    raise TypeError(f"no rule for the type {tp!r} of {at}")  # a new field type: add a rule


_KEY = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


def _default_at(parts: Sequence[str]) -> Any:
    """The part a default :class:`Scenario` holds at the dotted path ``parts`` (valid)."""
    obj: Any = Scenario()
    for part in parts:
        obj = getattr(obj, part)
    return obj


def _set_path(root: Scenario, key: str, value: Any) -> None:
    """Set the setting at dotted ``key`` (last part optionally ``name[i]``) of ``root``."""
    parts = key.split(".")

    def unknown(why: str) -> ConfigError:
        return ConfigError(f"unknown setting {key!r}: {why}", field=key, value=_text(value))

    obj: Any = root
    for depth, part in enumerate(parts):
        m = _KEY.match(part)
        cls = type(obj)
        if m is None or m.group(1) not in _field_names(cls):
            known = ", ".join(_field_names(cls))
            raise unknown(f"{'.'.join(parts[: depth + 1])!r} is not one of {known}")
        name, index = m.group(1), m.group(2)
        tp = _hints(cls)[name]
        last = depth == len(parts) - 1
        if not last:
            if index is not None or not dataclasses.is_dataclass(tp):
                raise unknown(f"{part!r} has no settings below it")
            obj = getattr(obj, name)
        elif index is None:
            # checked first, copied after: a value that cannot be copied (a generator, say)
            # is refused as of the wrong type, not a TypeError of deepcopy. A part given as a
            # dict fills its gaps from the defaults of a Scenario at this path.
            default = _default_at(parts) if dataclasses.is_dataclass(tp) else None
            setattr(obj, name, copy.deepcopy(_coerce(tp, value, key, default=default)))
        else:
            items = getattr(obj, name)
            i = int(index)
            if not isinstance(items, list):
                raise unknown(f"{name!r} is not a list")
            if i >= len(items):
                raise unknown(f"{name!r} has {len(items)} values")
            # a list of floats, or of lists of floats (``a3.centres``)
            item = typing.get_args(tp)[0] if typing.get_origin(tp) is list else float
            items[i] = copy.deepcopy(_coerce(item, value, key))


# --- TOML -------------------------------------------------------------------------------


def _parse_toml(text: str) -> dict[str, Any]:
    try:
        toml = importlib.import_module("tomllib")  # Python >= 3.11
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        try:
            toml = importlib.import_module("tomli")  # the same parser, as a package
        except ModuleNotFoundError as exc:
            raise ImportError("reading TOML on Python 3.10 needs `pip install tomli`") from exc
    if not isinstance(text, str):
        raise ConfigError(f"not a valid TOML scenario: a str is needed, not {type(text).__name__}")
    try:
        d = toml.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer of over 4300 digits
        raise ConfigError(f"not a valid TOML scenario: {exc}") from exc
    except RecursionError:  # arrays or inline tables nested thousands deep
        raise ConfigError("not a valid TOML scenario: nested too deeply") from None
    assert isinstance(d, dict)
    return d


_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
                 "\r": "\\r"}  # fmt: skip


def _toml_string(s: str) -> str:
    out = []
    for ch in s:
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)  # shortest text that reads back to the same double; "inf", "nan" too
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, list):
        items = [_toml_value(x) for x in v]
        if any(isinstance(x, list) for x in v):  # a list of lists: one row a line
            return "[\n    " + ",\n    ".join(items) + ",\n]"
        if len(items) <= 8:
            return "[" + ", ".join(items) + "]"
        rows = [", ".join(items[i : i + 8]) for i in range(0, len(items), 8)]
        return "[\n    " + ",\n    ".join(rows) + ",\n]"
    raise TypeError(f"cannot write {v!r} to TOML")


def _write_table(
    lines: list[str], at: str, d: Mapping[str, Any], defaults: Mapping[str, Any]
) -> None:
    """Append ``d`` as the table ``at``: its values first, then its sub-tables. TOML has no
    null: a ``None`` is written as ``false`` where the default (``defaults``, the same
    table of ``Scenario().to_dict()``) is not ``None``, and left out where it is."""
    if at:
        lines.extend(("", f"[{at}]"))
    for k, v in d.items():
        if isinstance(v, Mapping):
            continue
        if v is not None:
            lines.append(f"{k} = {_toml_value(v)}")
        elif defaults.get(k) is not None:
            lines.append(f"{k} = false")
    for k, v in d.items():
        if isinstance(v, Mapping):
            _write_table(lines, _join(at, k), v, defaults.get(k, {}))


# --- what the tuned defaults change (read from the core's preset, above) ------------------

#: ``paper_tuned``: per-tick variance of ``T_e`` in the slave and VIM observers. The tuned
#: default ``1e-12`` suits force *steps* (the jump detector re-opens the variance); a wall
#: spring changes ``T_e`` with the joint's own motion, which a slower random walk cannot
#: follow, and the velocity estimate then takes the difference (docs/scenarios.md).
TUNED_Q_T: float = tuned_observers()[1].q[5]
#: ``paper_tuned``: learning gate of the slave and VIM observers, N·m (docs/ieaob.md).
TUNED_LEARN_GATE: float = typing.cast(float, tuned_observers()[1].learn_gate)
#: ``paper_tuned``: initial variance of the master observer's parameters: the master's
#: model is known exactly (section IV.A), and with ``T_h`` unknown its inertia is not
#: identifiable (the operator's torque and ``M q̈`` cannot be told apart).
TUNED_MASTER_P0_PARAMS: float = tuned_observers()[0].p0[2]
#: ``paper_tuned``: the sliding term's boundary layer, N·m·s.
TUNED_PHI: float = tuned_smc().phi
#: ``paper_tuned``: variance of the delay observer's echo (rad²), the paper's ``R_t``. The
#: freshest-packet receiver makes the round trip jump by tens of ms from tick to tick, so
#: the echo of a moving master misses the model by ``|q̇| δτ`` ≈ 0.5 rad/s × 20 ms = 0.01 rad;
#: with the default 1e-6 (1 mrad) the change detector reads that jitter as delay jumps
#: (~150 re-acquisitions a run instead of ~1, docs/scenarios.md).
TUNED_DELAY_R: float = tuned_delay_observer().r
#: ``paper_tuned``: the observers' measurement variance, that of the encoder's uniform
#: quantisation ``Δ²/12`` (rad²), ``Δ`` the default encoder step (1.47e-8 for 4.2e-4 rad).
TUNED_R: float = tuned_observers()[0].r
