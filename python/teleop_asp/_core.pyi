"""Type stub of the compiled extension ``teleop_asp._core`` (hand-written, kept exact)."""

import os
from collections.abc import Mapping, Sequence
from typing import Any, Generic, Protocol, TypeVar, final

import numpy as np
import numpy.typing as npt

PADE_MAX_ORDER: int
#: Largest tau_max of a DelayObserver (s): a round trip of at most a minute.
MAX_TAU: float
#: Plausibility bound of a standalone estimator's inputs: a larger u is refused, a larger
#: y skipped.
SIGNAL_MAX: float
#: The arrays only A1 (and direct force reflection) records: its observers' parameters,
#: the delay estimate, the VIM, the sliding term and the safe states.
A1_ONLY: tuple[str, ...]

def pade_ss(
    tau: float, order: int, dt: float | None = None, realization: str = "paper"
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], float]:
    """Padé approximation of e^{-tau s} in state space, eqs. (16)-(18)."""

def pade_ss_dtau(
    tau: float, order: int, realization: str = "paper"
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], float]:
    """Exact derivatives (dA, dB, dC, dD) of pade_ss with respect to tau."""

@final
class DelayObserver:
    """Round-trip delay observer (eqs. 16-20) with change detection and re-acquisition."""

    def __new__(
        cls, settings: Mapping[str, Any] | object | None = None, /, **overrides: Any
    ) -> DelayObserver:
        """From a scenario's ``delay_observer`` table (a dict or a ``DelayObserverCfg``),
        keywords over it, and the tick ``dt``; the rest takes its order's defaults."""
    @classmethod
    def paper(cls, dt: float = 1e-3) -> DelayObserver:
        """The settings printed in section IV.A."""
    def step(self, u: float, y: float) -> float:
        """Fuse the echo y, propagate with u, check health; return the delay estimate (s)."""
    def run(self, u: npt.ArrayLike, y: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Step over whole arrays (T,), the GIL released (Ctrl-C stops it); return the
        estimates (T,)."""
    @property
    def tau(self) -> float: ...
    @property
    def x(self) -> npt.NDArray[np.float64]: ...
    @property
    def P(self) -> npt.NDArray[np.float64]: ...
    @property
    def skipped(self) -> int: ...
    @property
    def reacquisitions(self) -> int: ...
    @property
    def recoveries(self) -> int: ...
    @property
    def nis_avg(self) -> float: ...
    @property
    def order(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def tau_min(self) -> float: ...
    @property
    def tau_max(self) -> float: ...

@final
class Ieaob:
    """The IEAOB (eqs. 3, 13, 21-23) of one 1-DOF Phantom joint (eq. 37)."""

    def __new__(
        cls,
        side: str,
        dt: float = 1e-3,
        x0: npt.ArrayLike | None = None,
        q: npt.ArrayLike | None = None,
        r: npt.ArrayLike | None = None,
        p0: npt.ArrayLike | None = None,
        *,
        eps: float = 1e-3,
        m_min: float = 1e-5,
        detect: bool = True,
        cusum_drift: float = 0.5,
        cusum_threshold: float = 10.0,
        jump_var_q: float = 1e-6,
        jump_var_qd: float = 1e-2,
        jump_var_t: float = 1e-4,
        refractory: int = 200,
        learn_gate: float | None = None,
        contact_q_t: float | None = None,
    ) -> Ieaob: ...
    @classmethod
    def paper(cls, side: str, dt: float = 1e-3) -> Ieaob:
        """Section IV.A as printed for side, the force-jump detector off."""
    def step(self, y: npt.ArrayLike, u: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Fuse y of this tick, propagate with u, check health; return the estimate for the
        next tick (6,)."""
    def run(self, y: npt.ArrayLike, u: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """step over whole arrays (T,) or (T, 1), the GIL released (Ctrl-C stops it);
        return the estimates (T, 6)."""
    @property
    def x(self) -> npt.NDArray[np.float64]: ...
    @property
    def P(self) -> npt.NDArray[np.float64]: ...
    @property
    def skipped(self) -> int: ...
    @property
    def recoveries(self) -> int: ...
    @property
    def detections(self) -> int: ...
    @property
    def held(self) -> int: ...
    @property
    def learn_gate(self) -> float | None: ...
    @property
    def cusum(self) -> npt.NDArray[np.float64]: ...
    @property
    def nis(self) -> float: ...
    @property
    def side(self) -> str: ...
    @property
    def dt(self) -> float: ...
    @property
    def n_states(self) -> int: ...
    @property
    def eps(self) -> float: ...
    @property
    def m_min(self) -> float: ...
    @property
    def detect(self) -> bool: ...

class _HasToDict(Protocol):
    def to_dict(self) -> dict[str, Any]: ...

# (arrays, counters, fault message or None, events as (tick, side, what))
_RunTuple = tuple[
    dict[str, npt.NDArray[np.float64]], dict[str, float], str | None, list[tuple[int, str, str]]
]

def validate_scenario(scenario: Mapping[str, Any] | _HasToDict | str) -> None:
    """Check every setting of a scenario (a Scenario, its dict or TOML text) in the core."""

def scenario_toml(name: str | None = None, seed: int = 0) -> str:
    """The core's defaults (``name`` None) or its preset ``name``, as TOML text."""

def simulate(
    config: Mapping[str, Any] | _HasToDict | str,
) -> _RunTuple:
    """Run one scenario (Scenario.to_dict()) in the core: (arrays, counters, fault, events)."""

class _Packet:
    """What ForwardPacket and FeedbackPacket share (a stub-only base: at runtime each is
    its own class): the sender's tick, send time, position and velocity, aux and link_up."""

    @property
    def link_up(self) -> bool: ...
    @property
    def aux(self) -> tuple[float, float, float, float]: ...
    def __eq__(self, value: object, /) -> bool: ...
    @property
    def seq(self) -> int: ...
    @property
    def sent(self) -> float: ...
    @property
    def q(self) -> float: ...
    @property
    def qd(self) -> float: ...

@final
class ForwardPacket(_Packet):
    """A master -> slave packet."""

    def __new__(
        cls,
        seq: int,
        sent: float,
        q: float,
        qd: float,
        aux: Sequence[float] | None = None,
        link_up: bool = True,
    ) -> ForwardPacket: ...

@final
class FeedbackPacket(_Packet):
    """A slave -> master packet, with the echo of the freshest master packet held."""

    def __new__(
        cls,
        seq: int,
        sent: float,
        q: float,
        qd: float,
        t_e: float,
        torque: float,
        impulse: float,
        echo_seq: int | None = None,
        echo_sent: float | None = None,
        echo_q: float | None = None,
        aux: Sequence[float] | None = None,
        link_up: bool = True,
    ) -> FeedbackPacket: ...
    @property
    def t_e(self) -> float: ...
    @property
    def torque(self) -> float: ...
    @property
    def impulse(self) -> float: ...
    @property
    def echo_seq(self) -> int | None: ...
    @property
    def echo_sent(self) -> float | None: ...
    @property
    def echo_q(self) -> float | None: ...

_Rx = TypeVar("_Rx")
_Tx = TypeVar("_Tx")

class _Controller(Generic[_Rx, _Tx]):
    """What Master and Slave share (a stub-only base: at runtime each is its own class):
    one side's controller, receiving ``_Rx`` packets and sending ``_Tx`` ones."""

    def step(self, y: float, packet: _Rx | None = None) -> tuple[float, _Tx]: ...
    def outputs(self) -> dict[str, float]: ...
    def hold(self, y: float) -> float: ...
    @property
    def stopped(self) -> str | None: ...
    def counters(self) -> dict[str, int]: ...
    @property
    def x(self) -> npt.NDArray[np.float64] | None: ...
    @property
    def tick(self) -> int: ...

@final
class Master(_Controller[FeedbackPacket, ForwardPacket]):
    """The master controller of a scenario: (24a) with the Smith predictor and SMC."""

    def __new__(cls, scenario: Mapping[str, Any] | _HasToDict | str) -> Master: ...

@final
class Slave(_Controller[ForwardPacket, FeedbackPacket]):
    """The slave controller of a scenario: IEAOB_s and the PD law (24b)."""

    def __new__(cls, scenario: Mapping[str, Any] | _HasToDict | str) -> Slave: ...

def simulate_many(
    configs: Sequence[Mapping[str, Any] | _HasToDict | str],
    threads: int | None = None,
    columns: Sequence[str] | None = None,
) -> list[_RunTuple]:
    """Run many scenarios on threads, the GIL released: one (arrays, counters, fault, events)
    each."""

_ScoredTuple = tuple[
    dict[str, Any],
    dict[str, npt.NDArray[np.float64]],
    dict[str, float],
    str | None,
    list[tuple[int, str, str]],
]

def score(
    config: Mapping[str, Any] | _HasToDict | str,
    *,
    record: bool = True,
    osc_threshold: float | None = None,
    pe_window: float | None = None,
    pe_hop: float | None = None,
    pe_tol: float | None = None,
) -> _ScoredTuple:
    """Run one scenario and score it as it runs: (scores, arrays, counters, fault, events)."""

def score_many(
    configs: Sequence[Mapping[str, Any] | _HasToDict | str],
    threads: int | None = None,
    *,
    record: bool = False,
    osc_threshold: float | None = None,
    pe_window: float | None = None,
    pe_hop: float | None = None,
    pe_tol: float | None = None,
) -> list[_ScoredTuple]:
    """Run and score many scenarios on threads, the GIL released; without record no
    columns are kept."""

def score_arrays(
    config: Mapping[str, Any] | _HasToDict | str,
    arrays: Mapping[str, npt.NDArray[np.float64]],
    fault_tick: int,
    *,
    osc_threshold: float | None = None,
    pe_window: float | None = None,
    pe_hop: float | None = None,
    pe_tol: float | None = None,
) -> dict[str, Any]:
    """Score a recorded run's arrays in the core (the scores of score())."""

def _simulate_preset(
    name: str, seed: int, duration: float
) -> _RunTuple:
    """Run a preset of the core ("paper", "paper_tuned", "direct") for duration s."""

def soak(
    scenario: Mapping[str, Any] | _HasToDict | str, ticks: int, every: int = 10000
) -> dict[str, Any]:
    """Run ticks ticks keeping checks, extremes and a sample every `every` ticks: a dict."""

def monotonic() -> float:
    """Seconds of CLOCK_MONOTONIC, the clock of the nodes' epochs."""

def run_node(
    side: str,
    scenario: Mapping[str, Any] | _HasToDict | str,
    bind: str,
    peer: str,
    *,
    key_file: str | os.PathLike[str] | None = None,
    duration: float | None = None,
    emulate: bool | None = None,
    insecure: bool | None = None,
    start_at: float | None = None,
    spin: float | None = None,
    realtime: bool | None = None,
    device: str | None = None,
    hd_library: str | os.PathLike[str] | None = None,
) -> tuple[
    dict[str, npt.NDArray[np.float64]],
    list[tuple[int, str, str]],
    str | None,
    dict[str, Any],
]:
    """Run one side as a real-time process over UDP: (arrays, events, fault, stats)."""
