"""Rust ``teleop_asp._core.Master`` / ``Slave`` against their NumPy twins in
``teleop_asp.reference.controllers``, and the twin's pieces against known answers.

Hypothesis draws a scenario variant (the default or ``paper_tuned`` observers; controller
``"a1"`` with the sliding term's ``sgn``, a boundary layer, or none; ``"direct"``; the
learning gate and the contact ``Q_T`` on or off; the delay observer's re-acquisition on or
off; half the time the default ``safety``, else a short ``t_max`` of 5–40 ms with a ramp
and a damping, and now and then a tight ``q_range``, a small ``chi2``, ``gate_floor`` and
``reacquire`` and ``frozen_ticks``, so that the measurement guard refuses, freezes and
re-acquires readings and the link watchdog enters and leaves the safe state) and a short
run (50–300 ticks) of the pair in closed loop: true joints driven by the Rust torques, an
operator impedance pulling the master along a smooth random intent, a wall the slave runs
into (its ``T̂_e`` above the VIM's threshold, so the environment fit runs), encoder noise
and NaN readings (sometimes a side blind for 50 ticks: a sensor fault), and a channel with
random per-packet delays, loss and duplicates (so packets arrive at random ticks, out of
order, stale or repeated, and carry the echoes of packets the master really sent),
sometimes an outage of 30 or 60 ticks in both directions (the safe state, its reason
passed to the peer with ``link_up = False``), and sometimes corrupted packets (a payload
value ±1e12, 2e6 or a position ±5 rad, dropped and counted; in ``aux``, which A1 does not
read, taken; the binding refuses NaN and ±∞ at construction, so those are checked on the
twin alone). The twins get exactly the inputs the Rust controllers get, and every output
(torque, every field of the packet sent, every entry of ``outputs()``, the observer state
``.x``) must agree after every tick to ``rtol = 1e-9`` (of the largest magnitude the
quantity has had in the run) and ``atol = 1e-12``; the safe state (``outputs()["safe"]``),
``link_up`` and ``counters()`` (packets dropped, the guard's verdicts, safe-state entries
and ticks, recoveries, health faults) exactly.

Two places where that would test rounding rather than the code are handled, each with
its measured reason (see :func:`_valid` and :func:`_tau_explained`): an observer whose
parameters have absorbed the contact until its loop is unstable or its model stiff
(compared up to there), and ``T̂_ve(t − τ̂)`` read across a jump of ``T̂_ve`` at a ``τ̂``
that the two implementations give to 1e-10 relative (allowed for by the slope times the
difference of the two ``τ̂``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pytest
from hypothesis import event, given, note
from hypothesis import strategies as st

from teleop_asp import ConfigError, InputError, NumericalError, _core, scenarios
from teleop_asp.reference import controllers as ref
from teleop_asp.reference import ieaob as ref_ieaob
from teleop_asp.reference import kalman
from teleop_asp.scenario import DelayObserverCfg, Observer, Scenario

RTOL = 1e-9
ATOL = 1e-12
# After a jump of T̂_ve has amplified τ̂'s rounding into the loop (see `drive`).
RTOL_PERTURBED = 1e-7
DT = 1e-3

Core = Any  # the compiled classes carry no stubs


# --- packet converters -------------------------------------------------------------------


def forward_to_core(p: ref.ForwardPacket) -> Core:
    """A twin :class:`ref.ForwardPacket` as a ``_core.ForwardPacket``."""
    return _core.ForwardPacket(p.seq, p.sent, p.q, p.qd, aux=list(p.aux), link_up=p.link_up)


def forward_from_core(p: Core) -> ref.ForwardPacket:
    """A ``_core.ForwardPacket`` as a twin :class:`ref.ForwardPacket`."""
    return ref.ForwardPacket(
        seq=p.seq, sent=p.sent, q=p.q, qd=p.qd, aux=tuple(p.aux), link_up=p.link_up
    )


def feedback_to_core(p: ref.FeedbackPacket) -> Core:
    """A twin :class:`ref.FeedbackPacket` as a ``_core.FeedbackPacket``."""
    args = (p.seq, p.sent, p.q, p.qd, p.t_e, p.torque, p.impulse)
    aux, up = list(p.aux), p.link_up
    if p.echo is None:
        return _core.FeedbackPacket(*args, aux=aux, link_up=up)
    return _core.FeedbackPacket(*args, p.echo.seq, p.echo.sent, p.echo.q, aux=aux, link_up=up)


def feedback_from_core(p: Core) -> ref.FeedbackPacket:
    """A ``_core.FeedbackPacket`` as a twin :class:`ref.FeedbackPacket`."""
    echo = None if p.echo_seq is None else ref.Echo(p.echo_seq, p.echo_sent, p.echo_q)
    return ref.FeedbackPacket(
        seq=p.seq,
        sent=p.sent,
        q=p.q,
        qd=p.qd,
        t_e=p.t_e,
        torque=p.torque,
        impulse=p.impulse,
        echo=echo,
        aux=tuple(p.aux),
        link_up=p.link_up,
    )


# --- comparison --------------------------------------------------------------------------


@dataclass
class Worst:
    """Per quantity: the largest difference seen, ``|a − b| / (atol + rtol·scale + extra)``.

    ``scale`` is the largest ``|b|`` the quantity has had so far in the run, not its
    value at the tick: a velocity or a friction estimate crossing zero carries the
    rounding of its whole range (as ``tests/test_delay_observer.py`` compares
    norm-relative and ``tests/test_ieaob_twin.py`` against ``max(|x|, √P)``).
    ``rel`` keeps the plain ``|a − b| / |b|`` where ``|b| ≥ 1e-3·scale``, for the report.
    ``rtol`` is :data:`RTOL` unless :func:`drive` loosens it (see there).
    """

    ratio: dict[str, float] = field(default_factory=dict)
    scale: dict[str, float] = field(default_factory=dict)
    rel: dict[str, float] = field(default_factory=dict)
    rtol: float = RTOL

    def see(self, name: str, a: float, b: float, tick: int, extra: float = 0.0) -> None:
        if math.isnan(b) or math.isnan(a):
            assert math.isnan(a) and math.isnan(b), (tick, name, a, b)
            return
        scale = max(self.scale.get(name, 0.0), abs(b))
        self.scale[name] = scale
        r = abs(a - b) / (ATOL + self.rtol * scale + extra)
        assert r <= 1.0, (
            f"tick {tick}: {name} = {a!r} (Rust) vs {b!r} (NumPy), scale {scale}, "
            f"rtol {self.rtol}, extra {extra}"
        )
        self.ratio[name] = max(self.ratio.get(name, 0.0), r)
        if abs(b) >= 1e-3 * scale > 0.0:
            self.rel[name] = max(self.rel.get(name, 0.0), abs(a - b) / abs(b))

    def worst(self) -> float:
        return max(self.ratio.values(), default=0.0)


def _compare(
    rust: Core,
    twin: ref.Master | ref.Slave,
    ta: float,
    tb: float,
    w: Worst,
    k: int,
    extra: dict[str, float] | None = None,
) -> None:
    extra = extra or {}
    w.see("torque", ta, tb, k)
    oa, ob = rust.outputs(), twin.outputs()
    assert set(oa) == set(ob)
    # The safe state and what the fault handling counted are decisions: exact.
    assert oa["safe"] == ob["safe"], (k, oa["safe"], ob["safe"])
    # (The soft limits' count of inconsistent readings is not twinned: control/limits.rs.)
    counts = {k: v for k, v in rust.counters().items() if k != "inconsistent"}
    assert counts == twin.counters(), (k, counts, twin.counters())
    for key in oa:
        w.see(key, oa[key], ob[key], k, extra.get(key, 0.0))
    for i, (a, b) in enumerate(zip(np.asarray(rust.x), twin.x, strict=True)):
        w.see(f"x[{i}]", float(a), float(b), k)
    assert rust.tick == twin.tick


def _compare_forward(pa: Core, pb: ref.ForwardPacket, w: Worst, k: int) -> None:
    assert (pa.seq, pa.sent, pa.link_up) == (pb.seq, pb.sent, pb.link_up), k
    assert tuple(pa.aux) == pb.aux, k
    w.see("packet.q", pa.q, pb.q, k)
    w.see("packet.qd", pa.qd, pb.qd, k)


def _compare_feedback(pa: Core, pb: ref.FeedbackPacket, w: Worst, k: int) -> None:
    assert (pa.seq, pa.sent, pa.link_up) == (pb.seq, pb.sent, pb.link_up), k
    assert tuple(pa.aux) == pb.aux, k
    for name in ("q", "qd", "t_e", "torque", "impulse"):
        w.see(f"packet.{name}", getattr(pa, name), getattr(pb, name), k)
    if pb.echo is None:
        assert pa.echo_seq is None
    else:
        # The echo is a copy of the packet the slave holds: exact.
        assert (pa.echo_seq, pa.echo_sent, pa.echo_q) == (pb.echo.seq, pb.echo.sent, pb.echo.q)


# --- inputs: a closed loop of true joints, an operator, a wall and a random channel -------


@dataclass
class Joint:
    """A true 1-DOF joint (37), ``M q̈ + v_c tanh(q̇/ε) + v_v q̇ = T + T_ext``, from rest;
    Euler with 10 substeps per tick (the observers' own model, so their data fit it)."""

    m: float = 5e-3
    vv: float = -1.5e-3
    vc: float = 1e-3
    q: float = 0.0
    qd: float = 0.0

    def advance(self, torque: float, external: Callable[[float, float], float]) -> None:
        h = DT / 10
        for _ in range(10):
            friction = self.vc * math.tanh(self.qd / 1e-3) + self.vv * self.qd
            a = (torque + external(self.q, self.qd) - friction) / self.m
            self.q += h * self.qd
            self.qd += h * a


@dataclass
class Channel:
    """One direction: each packet delayed ``1..=max_delay`` ticks or lost; the receiver
    gets, per tick, the freshest of the packets that arrive then (so out-of-order arrivals
    deliver stale packets, which the controllers must ignore), and now and then a
    duplicate of the last one delivered."""

    rng: np.random.Generator
    max_delay: int
    loss: float
    duplicate: float
    queue: dict[int, list[Any]]
    last: Any = None

    def send(self, k: int, packet: Any) -> None:
        if self.rng.random() >= self.loss:
            at = k + int(self.rng.integers(1, self.max_delay + 1))
            self.queue.setdefault(at, []).append(packet)

    def receive(self, k: int) -> Any:
        arrived = self.queue.pop(k, [])
        if arrived:
            self.last = max(arrived, key=lambda p: p.seq)
            return self.last
        if self.last is not None and self.rng.random() < self.duplicate:
            return self.last
        return None


@dataclass
class Run:
    """One random run: ``n`` ticks, the operator's intent, the wall, the channel."""

    n: int
    seed: int
    amplitude: float
    wall: float
    k_e: float
    b_e: float
    max_delay: int
    loss: float
    noise: float
    nan_rate: float
    corrupt: float = 0.0
    outage: tuple[int, int] = (0, 0)  # (first tick, ticks) during which no packet arrives
    blind: tuple[str, int, int] = ("master", 0, 0)  # (side, first tick, ticks) of NaN readings


runs = st.builds(
    Run,
    n=st.integers(50, 300),
    seed=st.integers(0, 2**32 - 1),
    amplitude=st.floats(0.05, 0.3),
    wall=st.floats(2e-3, 0.015),
    k_e=st.floats(0.3, 3.0),
    b_e=st.floats(0.0, 0.01),
    max_delay=st.integers(1, 80),
    loss=st.sampled_from([0.0, 0.3, 0.8]),
    noise=st.sampled_from([0.0, 1e-5, 1e-4]),
    nan_rate=st.sampled_from([0.0, 0.02, 0.1]),
    corrupt=st.sampled_from([0.0, 0.0, 0.05, 0.2]),
    outage=st.tuples(st.integers(5, 150), st.sampled_from([0, 0, 30, 60])),
    blind=st.tuples(
        st.sampled_from(["master", "slave"]), st.integers(5, 150), st.sampled_from([0, 0, 0, 50])
    ),
)

# What a corrupting link makes of a value: the simulated channel's ±1e12 (NaN and ±∞ the
# binding refuses at a packet's construction), 2e6 beyond PACKET_MAX, and for a position
# ±5 rad (plausible, but beyond q_range). All are dropped but in `aux`, which A1 neither
# checks nor reads. (A plausible but wrong impulse, torque or T̂_e would be taken: it
# throws the VIM's observer into the diverged regime that `_valid` stops comparing at.)
CORRUPTIONS = {
    "position": (1e12, -1e12, 5.0, -5.0),
    "impulse": (1e12, -1e12),
    "other": (1e12, -1e12, 2e6, -2e6),
}


def _corrupt(p: Any, rng: np.random.Generator) -> Any:
    """A copy of the ``_core`` packet ``p`` with one payload value damaged (as the
    simulated channel's ``corrupt``: the header, sequence number and send time, intact)."""
    if isinstance(p, _core.ForwardPacket):
        t: Any = forward_from_core(p)
        names = ["q", "qd", "aux"]
    else:
        t = feedback_from_core(p)
        names = ["q", "qd", "t_e", "torque", "impulse", "aux"] + (["echo"] * (t.echo is not None))
    name = names[int(rng.integers(len(names)))]
    kind = "position" if name in ("q", "echo") else "impulse" if name == "impulse" else "other"
    values = CORRUPTIONS[kind]
    v = float(values[int(rng.integers(len(values)))])
    if name == "aux":
        aux = list(t.aux)
        aux[int(rng.integers(4))] = v
        t = replace(t, aux=tuple(aux))
    elif name == "echo":
        t = replace(t, echo=replace(t.echo, q=v))
    else:
        t = replace(t, **{name: v})
    return forward_to_core(t) if isinstance(t, ref.ForwardPacket) else feedback_to_core(t)


def _intent(rng: np.random.Generator, n: int, amplitude: float) -> np.ndarray:
    """A smooth motion from rest at 0: ``Σ A_i (1 − cos ω_i t)``, shape (n,)."""
    t = np.arange(n) * DT
    A = amplitude * rng.uniform(0.2, 1.0, 2)[:, None]
    w = 2.0 * np.pi * rng.uniform(0.5, 3.0, 2)[:, None]
    out: np.ndarray = np.sum(A * (1.0 - np.cos(w * t)), axis=0)
    return out


def _encoder(rng: np.random.Generator, q: float, run: Run) -> float:
    if rng.random() < run.nan_rate:
        return math.nan
    return q + run.noise * float(rng.standard_normal())


def _scenario(
    controller: str,
    smc: bool,
    phi: float,
    gate: float | None,
    reacquire: bool,
    bank: int,
    tuned: bool = False,
    contact_q_t: float | None = None,
    safety: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The generic observer settings (``Observer()``, ``DelayObserverCfg()``), or
    ``paper_tuned``'s, with the controller, sliding term, learning gate and contact ``Q_T``
    (all three observers), the delay observer's re-acquisition and the ``safety`` entries
    set. The soft limits (``control/limits.rs``, not twinned) are kept out of the way: a
    working range just inside a ``q_range`` far beyond the motion, unless ``safety`` sets
    ``q_range``."""
    s = scenarios.paper_tuned()
    if not tuned:
        s.ieaob_m, s.ieaob_s, s.ieaob_v = Observer(), Observer(), Observer()
        s.delay_observer = DelayObserverCfg()
    d = s.to_dict()
    d["controller"] = controller
    d["smc"]["enabled"] = smc
    d["smc"]["phi"] = phi
    d["delay_observer"]["reacquire"] = reacquire
    d["delay_observer"]["bank_size"] = bank
    for side in ("ieaob_m", "ieaob_s", "ieaob_v"):
        d[side]["learn_gate"] = gate
        d[side]["contact_q_t"] = contact_q_t
    d["safety"].update({"q_range": 1e3, **(safety or {})})
    d["safety"]["q_limit"] = 0.999 * d["safety"]["q_range"]
    return d


@st.composite
def safeties(draw: st.DrawFn) -> dict[str, Any]:
    """Half the time the defaults (which a run of 300 ticks hardly triggers); else a short
    ``t_max`` (5–40 ticks: the watchdog enters and leaves the safe state within the run,
    and each side tells the other with ``link_up``), a ramp, a damping, and now and then a
    small ``chi2``/``gate_floor``/``reacquire`` and ``frozen_ticks``
    (the guard refuses, re-acquires and freezes readings, and a sensor fault follows)."""
    if draw(st.booleans()):
        return {}
    tight = draw(st.booleans())  # a guard that refuses readings of an encoder with noise
    return {
        "t_max": draw(st.floats(5e-3, 40e-3)),
        "damping": draw(st.sampled_from([0.0, 0.01, 0.05])),
        "ramp": draw(st.sampled_from([0.0, 3e-3, 0.02, 0.1])),
        # (A consistent reading beyond q_range now stops the side: the soft limits of
        # control/limits.rs, not twinned. The guard's out-of-range refusals are left to
        # glitches, tests/test_faults.py.)
        "q_range": draw(st.sampled_from([math.pi, 2.0])),
        "chi2": draw(st.sampled_from([1.0, 4.0])) if tight else 25.0,
        "gate_floor": draw(st.sampled_from([0.0, 1e-4, 1e-3])) if tight else 0.05,
        "reacquire": draw(st.sampled_from([20, 5, 1])),
        "frozen_ticks": draw(st.sampled_from([0, 0, 2, 5])),
    }


@st.composite
def variants(draw: st.DrawFn) -> dict[str, Any]:
    controller = draw(st.sampled_from(["a1", "a1", "direct"]))
    return _scenario(
        controller,
        smc=draw(st.booleans()) if controller == "a1" else True,
        phi=draw(st.just(0.0) | st.floats(1e-3, 0.05)),
        gate=draw(st.none() | st.floats(2e-3, 0.05)),
        reacquire=draw(st.booleans()),
        bank=draw(st.integers(3, 20)),
        tuned=draw(st.booleans()),
        contact_q_t=draw(st.none() | st.sampled_from([1e-10, 1e-8, 1e-6])),
        safety=draw(safeties()),
    )


STIFFNESS_MAX = 2.0


def _valid(master: ref.Master, slave: ref.Slave) -> bool:
    """The twin is where two correct implementations can agree to 1e-9.

    Pushed into a wall without the learning gate, or pulled by an operator whose impedance
    it cannot tell from its own parameters, an observer can let its parameters absorb the
    external torque (DESIGN §5). Three regimes follow where rounding differences of 1e-16
    between two correct implementations reach 1e-9 within tens of ticks, so agreement is
    required up to the tick where the twin enters one of them:

    * ``M̂_s < K_v·dt/2``: the loop of the slave's PD through its own observer is
      discretely unstable (DESIGN §3.4), multiplying any difference by about
      ``|1 − K_v·dt/M̂_s|`` per tick, the torque banging between its limits (measured: all
      16 failures of 100 unguarded runs; 1e-15 before, tenfold every three ticks after);
    * a stiff observer, ``dt·(|v̂_v| + |v̂_c|/ε)/M̂ > STIFFNESS_MAX`` (the bound on its
      Jacobian's ``(q, q̇)`` block, 0.2 with the Phantom's values; above 2 the tick needs
      over four RK4 steps): ``v̂_c`` tens of times its value makes the smooth sign so steep
      that every zero crossing of ``q̇̂`` amplifies differences (measured: 1e-14 to 1e-9
      within six ticks once it passed about 5);
    * as ``tests/test_ieaob_twin.py``: ``M̂ < 1e-3`` or ``|q̇̂| > 20`` rad/s, a diverged
      filter.
    """
    if slave.x[2] < slave.gains.k_v * slave.dt / 2:
        return False
    for obs in (master.ieaob, slave.ieaob, master.vim.ieaob):
        x = obs.x
        stiffness = obs.dt * (abs(x[3]) + abs(x[4]) / obs.eps) / x[2]
        if x[2] < 1e-3 or abs(x[1]) > 20.0 or stiffness > STIFFNESS_MAX:
            return False
    return True


def _tau_explained(rust: Core, twin: ref.Master, w: Worst) -> dict[str, float]:
    """What the difference of the two ``τ̂`` explains of ``T̂_ve(t − τ̂)``, and the switch
    to :data:`RTOL_PERTURBED`.

    ``τ̂`` agrees to about 1e-10 relative (the delay observer's EKF is over-confident on
    held echoes, and a re-acquisition resets it; ``tests/test_delay_observer.py``). The
    delay line reads ``T̂_ve`` at ``τ̂``, so its value moves by ``slope·Δτ̂``, and ``T̂_ve``
    jumps where the virtual slave meets the identified wall or the fit first identifies
    it (0.19 N·m in one tick, a slope of 190 N·m/s, was measured): there a rounding-level
    ``Δτ̂`` of 2e-11 s moved ``T̂_ve(t − τ̂)`` by 4.6e-9 N·m, exactly ``slope·Δτ̂``. It is
    allowed for in ``t_ve_delayed`` and ``t_fb``; once it exceeds their strict tolerance,
    the two controllers have had genuinely different torques (by up to that much), and
    their difference from then on is the closed loop's response to that perturbation, not
    rounding: the rest of the run is compared at ``RTOL_PERTURBED`` (measured: 3e-8
    relative at most; this happened in one run of about a thousand).
    """
    oa, ob = rust.outputs(), twin.outputs()
    # A τ̂ clamped to [tau_min, tau_max] restarts the EKF from the bound with a covariance
    # its update has just shrunk by orders of magnitude; the next update amplifies the
    # rounding of the two implementations from 1e-15 to about 1e-8 relative (measured:
    # 8.7e-16 at the tick after the clamp, 6.5e-9 the tick after, at most 1.8e-8, steady
    # from there, with the generic delay observer's r = 1e-6 and a noisy encoder): the rest
    # of the run is compared at RTOL_PERTURBED.
    d = twin.delay
    if ob["tau_hat"] in (d.tau_min, d.tau_max):
        w.rtol = max(w.rtol, RTOL_PERTURBED)
    dtau = abs(oa["tau_hat"] - ob["tau_hat"])
    slope = max(abs(twin.line.slope(ob["tau_hat"])), abs(twin.line.slope(oa["tau_hat"])))
    explained = 2.0 * slope * dtau
    if not twin.asp:
        # Direct force reflection logs T̂_ve(t − τ̂) but does not use it.
        return {"t_ve_delayed": explained}
    strict = ATOL + RTOL * max(w.scale.get("t_ve_delayed", 0.0), abs(ob["t_ve_delayed"]))
    if explained > strict:
        w.rtol = max(w.rtol, RTOL_PERTURBED)
    return {"t_ve_delayed": explained, "t_fb": explained}


@dataclass
class Outcome:
    """What :func:`drive` compared: the worst differences, the twins, the ticks compared."""

    master: Worst
    slave: Worst
    twin_master: ref.Master
    twin_slave: ref.Slave
    ticks: int
    safe: set[tuple[str, float]] = field(default_factory=set)
    link_down: set[str] = field(default_factory=set)


def drive(d: dict[str, Any], run: Run) -> Outcome:
    """Run the Rust pair in closed loop and feed its NumPy twins the same inputs.

    The operator is an impedance (``K_h = 0.5``, ``B_h = 0.02``) pulling the master towards
    a smooth intent; the slave meets a wall. The plants are driven by the Rust torques;
    every encoder reading and packet the Rust controllers get, the twins get too (as twin
    packets), and every output is compared after every tick, until the twin leaves the
    valid regime (:func:`_valid`).
    """
    rng = np.random.default_rng(run.seed)
    intent = _intent(rng, run.n, run.amplitude)
    master, slave = Joint(), Joint()
    fwd = Channel(rng, run.max_delay, run.loss, 0.05, {})
    fb = Channel(rng, run.max_delay, run.loss, 0.05, {})
    rm, tm = _core.Master(d), ref.Master(d)
    rs, ts = _core.Slave(d), ref.Slave(d)
    wm, ws = Worst(), Worst()
    out = Outcome(wm, ws, tm, ts, 0)

    def wall(q: float, qd: float) -> float:
        return -max(run.k_e * (q - run.wall) + run.b_e * qd, 0.0) if q > run.wall else 0.0

    assert rm.outputs() == tm.outputs() and rs.outputs() == ts.outputs()  # all zero

    def within(window: tuple[int, int]) -> bool:
        return window[0] <= k < window[0] + window[1]

    for k in range(run.n):
        ym, ys = _encoder(rng, master.q, run), _encoder(rng, slave.q, run)
        if within(run.blind[1:]):
            ym, ys = (math.nan, ys) if run.blind[0] == "master" else (ym, math.nan)
        pf, pm = fb.receive(k), fwd.receive(k)
        if within(run.outage):
            pf = pm = None
        if run.corrupt > 0.0:
            if pf is not None and rng.random() < run.corrupt:
                pf = _corrupt(pf, rng)
            if pm is not None and rng.random() < run.corrupt:
                pm = _corrupt(pm, rng)
        ta, pa = rm.step(ym, pf)
        tb, pb = tm.step(ym, None if pf is None else feedback_from_core(pf))
        extra = _tau_explained(rm, tm, wm)
        _compare(rm, tm, ta, tb, wm, k, extra)
        _compare_forward(pa, pb, wm, k)
        sa, qa = rs.step(ys, pm)
        sb, qb = ts.step(ys, None if pm is None else forward_from_core(pm))
        _compare(rs, ts, sa, sb, ws, k)
        _compare_feedback(qa, qb, ws, k)
        fwd.send(k, pa)
        fb.send(k, qa)
        # The converters round-trip.
        assert feedback_from_core(feedback_to_core(qb)) == qb
        assert forward_from_core(forward_to_core(pb)) == pb
        out.safe |= {("master", tm.outputs()["safe"]), ("slave", ts.outputs()["safe"])}
        out.link_down |= {side for side, p in (("master", pb), ("slave", qb)) if not p.link_up}
        if not _valid(tm, ts):
            break
        r = float(intent[k])
        master.advance(ta, lambda q, qd, r=r: 0.5 * (r - q) - 0.02 * qd)
        slave.advance(sa, wall)
    out.ticks = tm.tick
    return out


# --- Rust against NumPy ------------------------------------------------------------------


@given(variants(), runs)
def test_master_and_slave_agree_tick_by_tick(d: dict[str, Any], run: Run) -> None:
    out = drive(d, run)
    worst_m = max(out.master.ratio.values(), default=0.0)
    worst_s = max(out.slave.ratio.values(), default=0.0)
    note(f"largest |a-b|/(atol+rtol|b|): master {worst_m:.3g}, slave {worst_s:.3g}")
    if out.ticks < run.n:
        event("an observer left its valid regime: compared up to there")
    if out.twin_master.vim.env.fitted:
        event("the wall was fitted")
    for side, code in sorted(out.safe):
        if code:
            event(f"{side} safe state, reason {code:g}")
    for side in sorted(out.link_down):
        event(f"{side} sent link_up = False")
    for side, c in (("master", out.twin_master.counters()), ("slave", out.twin_slave.counters())):
        for name in ("packets_rejected", "gated", "reacquired", "frozen", "out_of_range"):
            if c[name]:
                event(f"{side} {name}")
        if c["recoveries"] > c["reacquired"] or c["health_faults"]:
            event(f"{side} observer recovered")


@given(runs)
def test_a1_in_contact_fits_the_wall(run: Run) -> None:
    # A1 with a boundary layer over a prompt, lossless link pushed into the wall: the
    # slave's T̂_e crosses the contact threshold, so the VIM's environment fit and its
    # prediction T̂_ve are compared too.
    # The tuned observers with their learning gate keep their parameters through the
    # contact, so the whole run is compared.
    d = _scenario("a1", smc=True, phi=0.01, gate=5e-3, reacquire=True, bank=10, tuned=True)
    run = replace(run, n=300, amplitude=0.3, wall=2e-3, max_delay=10, loss=0.0)
    out = drive(d, run)
    if out.ticks == run.n:
        assert out.twin_master.vim.env.fitted > 0
    else:
        event("an observer left its valid regime: compared up to there")


# --- the pieces against known answers ----------------------------------------------------


def test_delay_line_interpolates_and_holds() -> None:
    line = ref.DelayLine(0.01, 1e-3, 0.0)
    for k in range(20):
        line.push(float(k))
    assert line.at(0.0) == 19.0
    assert abs(line.at(3e-3) - 16.0) < 1e-12
    assert abs(line.at(3.25e-3) - 15.75) < 1e-9
    # Beyond the capacity: the oldest sample held; a negative delay: the newest.
    assert line.at(1.0) == line.at(line.capacity) == 8.0
    assert line.at(-1.0) == 19.0
    # NaN reads the newest, as Rust's f64::max(NaN, 0) = 0 has it.
    assert line.at(math.nan) == 19.0
    # The slope of what is read, per second of delay: the history falls by 1 per tick.
    assert line.slope(3.25e-3) == -1000.0
    assert line.slope(-1.0) == line.slope(1.0) == line.slope(math.nan) == 0.0
    # Before history: the initial value.
    line = ref.DelayLine(0.1, 1e-3, 0.5)
    line.push(1.0)
    assert line.at(0.05) == 0.5
    assert abs(line.at(0.5e-3) - 0.75) < 1e-12


def test_smith_predictor_cancels_an_exact_delay() -> None:
    # T̂_e arriving exactly τ late with τ̂ = τ: T_fb is the undelayed prediction, up to the
    # linear interpolation's f''·dt²/8.
    tau = 0.0834
    line = ref.DelayLine(0.5, DT, 0.0)

    def f(t: float) -> float:
        return 1.5 + math.sin(3.0 * t)

    for k in range(2000):
        t = k * DT
        line.push(f(t))
        received = f(t - tau) if t >= tau else 0.0
        fb = ref.smith_feedback(f(t), received, line.at(tau))
        if t > 0.2:
            assert abs(fb - f(t)) < 1e-5


def test_sliding_mode_converges_against_a_constant_disturbance() -> None:
    # σ̇ = T + d: σ enters the boundary layer and T → −d.
    d = 0.05
    s = ref.SlidingMode(ref.SmcSettings(k_l=1.2, k_s=1.2, phi=0.01))
    t = 0.0
    for _ in range(5000):
        t = s.step(t + d, 1e-3)
    assert abs(t + d) < 1e-9
    assert abs(s.sigma) < 0.01
    # With sgn it chatters with amplitude K_s.
    s = ref.SlidingMode(ref.SmcSettings())
    flips, last = 0, 0.0
    for _ in range(1000):
        t = s.step(t + d, 1e-3)
        flips += int(math.copysign(1.0, t) != math.copysign(1.0, last))
        last = t
    assert flips > 400 and abs(t) > 1.0
    with pytest.raises(NumericalError):
        s.step(math.nan, 1e-3)
    with pytest.raises(ConfigError) as e:
        ref.SlidingMode(ref.SmcSettings(k_l=-1.0))
    assert e.value.field == "smc.k_l"


def _fit_wall(settings: ref.VimSettings, k: float, b: float, xc: float) -> ref.EnvironmentRls:
    rls = ref.EnvironmentRls(settings)
    for i in range(3000):
        t = i * 1e-3
        q = 0.3 + 0.04 * math.sin(2.0 * t)
        qd = 0.08 * math.cos(2.0 * t)
        rls.update(q, qd, k * (q - xc) + b * qd)
    return rls


def test_rls_identifies_a_spring_damper_from_noiseless_data() -> None:
    k, b, xc = 2.0, 0.01, 0.25
    # RLS from P0 = p0·I is ridge regression with penalty |θ|²/p0: from noiseless data the
    # only error is that penalty's bias, ∝ 1/p0 (the covariance cap stops forgetting from
    # erasing it). With p0 = 1e12 the fit is exact to rounding ...
    rls = _fit_wall(ref.VimSettings(p0=1e12), k, b, xc)
    assert rls.fitted == 3000
    assert abs(rls.stiffness() - k) < 1e-12 * k
    assert abs((rls.contact_position() or math.nan) - xc) < 1e-13
    assert abs(rls.damping() - b) < 1e-12
    # ... and with the default p0 = 1e4 within the Rust unit test's bounds.
    rls = _fit_wall(ref.VimSettings(), k, b, xc)
    assert abs(rls.stiffness() - k) < 1e-3 * k
    assert abs((rls.contact_position() or math.nan) - xc) < 1e-4
    assert abs(rls.damping() - b) < 1e-3
    # Unilateral: nothing outside the wall, never pulling.
    assert rls.torque(0.2, 0.5) == 0.0
    assert rls.torque(0.26, -5.0) == 0.0
    assert abs(rls.torque(0.26, 0.1) - (k * 0.01 + b * 0.1)) < 1e-4
    # Non-finite samples are ignored.
    rls.update(math.nan, 0.0, 1.0)
    assert rls.fitted == 3000
    # Unidentified: predicts nothing.
    fresh = ref.EnvironmentRls(ref.VimSettings())
    assert fresh.contact_position() is None and fresh.torque(1.0, 1.0) == 0.0
    # The stiffness read out is bounded, and beyond k_max the contact is unidentified.
    stiff = _fit_wall(ref.VimSettings(p0=1e12, k_max=1.0), k, b, xc)
    assert stiff.stiffness() == 1.0 and stiff.contact_position() is None


def test_vim_ignores_old_packets_and_cuts_long_silences() -> None:
    obs = ref_ieaob.Ieaob("slave")
    vim = ref.Vim(ref.VimSettings(), ref.Gains(), obs)
    p = ref.FeedbackPacket(seq=10, sent=0.01, q=0.0, qd=0.0, t_e=0.0, torque=0.0, impulse=0.0)
    vim.observe(p)
    x = vim.ieaob.x
    vim.observe(ref.FeedbackPacket(5, 0.005, 0.0, 0.0, 0.0, 0.0, 0.0))
    np.testing.assert_array_equal(vim.ieaob.x, x)
    vim.observe(ref.FeedbackPacket(10_000, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert vim.truncated == 1
    # The virtual slave follows a consistent master motion (time constant K_v/K_p = 10 s).
    vim = ref.Vim(ref.VimSettings(), ref.Gains(), ref_ieaob.Ieaob("slave"))
    worst = 0.0
    for i in range(3000):
        t = (i + 1) * 1e-3
        vim.step(0.1 * math.sin(t), 0.1 * math.cos(t))
        worst = max(worst, abs(vim.q_v - 0.1 * math.sin(t)))
    assert worst < 1e-3
    assert vim.t_ve == 0.0


def test_friction_and_clamp() -> None:
    assert ref.friction(-1.5e-3, 1e-3, 0.0, 1e-3) == 0.0
    assert abs(ref.friction(-1.5e-3, 1e-3, 1.0, 1e-3) - (1e-3 - 1.5e-3)) < 1e-15
    assert ref.clamp_torque(2.0, 0.5) == 0.5
    assert ref.clamp_torque(-2.0, 0.5) == -0.5
    assert ref.clamp_torque(2.0, math.inf) == 2.0


def test_learn_gate_holds_the_parameters() -> None:
    # Partial update with every state updated is the full update.
    rng = np.random.default_rng(1)
    A = rng.standard_normal((6, 6))
    P = A @ A.T + np.eye(6)
    x = rng.standard_normal(6)
    H = np.eye(1, 6)
    R = np.array([[0.1]])
    nu = np.array([0.3])
    full = kalman.joseph_update(x, P, nu, H, R)
    part = kalman.joseph_update_partial(x, P, nu, H, R, np.ones(6, dtype=bool))
    np.testing.assert_allclose(part[0], full[0], rtol=1e-14)
    np.testing.assert_allclose(part[1], full[1], rtol=1e-13, atol=1e-14)
    # Holding states 2..4: their estimate and variance do not move, P stays PD.
    upd = np.array([True, True, False, False, False, True])
    xh, Ph, _ = kalman.joseph_update_partial(x, P, nu, H, R, upd)
    np.testing.assert_array_equal(xh[2:5], x[2:5])
    np.testing.assert_array_equal(np.diag(Ph)[2:5], np.diag(P)[2:5])
    assert np.min(np.linalg.eigvalsh(Ph)) > 0.0
    # In the observer: above the gate the parameters are held and counted.
    x0 = [0.0, 0.0, 4e-3, -1.2e-3, 0.8e-3, 0.02]
    obs = ref_ieaob.Ieaob("slave", x0=x0, learn_gate=0.01)
    free = ref_ieaob.Ieaob("slave", x0=x0)
    for o in (obs, free):
        for _ in range(20):
            o.propagate(0.05)
        o.update(0.01)
    assert obs.held == 1 and free.held == 0
    np.testing.assert_array_equal(obs.x[2:5], x0[2:5])
    assert np.any(free.x[2:5] != x0[2:5])
    # On the tick the detector fires, and while it rests after, the gate holds too,
    # whatever |T̂|.
    kw: dict[str, Any] = {"cusum_threshold": 1.0, "refractory": 5}
    gated = ref_ieaob.Ieaob("slave", learn_gate=1.0, **kw)
    ungated = ref_ieaob.Ieaob("slave", **kw)
    for o in (gated, ungated):
        o.propagate(0.05)
        before = o.x
        o.update(0.01)  # a 70-sigma innovation: the detector fires
        assert o.detections == 1
        assert np.any(o.x[2:5] != before[2:5]) == (o is ungated)
        o.propagate(0.05)
        before = o.x
        o.update(0.011)
        learnt = np.any(o.x[2:5] != before[2:5])
        assert learnt == (o is ungated)
    assert gated.held == 2 and ungated.held == 0
    # While holding, T_ext's random walk takes contact_q_t per tick instead of q[5].
    for t0, holding, q_t in ((0.01, True, 1e-6), (0.0, False, 1e-12)):
        x0 = [0.0, 0.0, 4e-3, -1.2e-3, 0.8e-3, t0]
        o = ref_ieaob.Ieaob("slave", x0=x0, learn_gate=1e-3, contact_q_t=1e-6)
        o.update(0.0)
        assert o.holding == holding
        before = o.P[5, 5]
        o.propagate(0.0)
        assert abs(o.P[5, 5] - before - q_t) < 1e-15
    with pytest.raises(ConfigError) as e:
        ref_ieaob.Ieaob("slave", contact_q_t=-1.0)
    assert e.value.field == "contact_q_t"
    # A caller may hold the parameters for one update (the VIM in contact).
    obs = ref_ieaob.Ieaob("slave")
    obs.propagate(0.05)
    before = obs.x
    obs.update_holding(0.001, True)
    np.testing.assert_array_equal(obs.x[2:5], before[2:5])
    assert obs.x[0] != before[0] and obs.held == 1
    # step() is update() then propagate().
    a, b = ref_ieaob.Ieaob("master"), ref_ieaob.Ieaob("master")
    for k in range(30):
        y = 1e-3 * k if k % 7 else math.nan
        a.step(y, 0.01)
        b.update(y)
        assert abs(b.acceleration(0.01) - ref_ieaob.phantom_joint_f(b.x, 0.01, 1.0, 1e-3)[1]) == 0
        b.propagate(0.01)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.P, b.P)
    assert a.skipped == b.skipped > 0


def _pair_step(
    rust: Core, twin: ref.Master | ref.Slave, y: float, packet: Any
) -> tuple[float, float]:
    """Step both with the same reading and ``_core`` packet; compare outputs, counters,
    states and the packets sent exactly (the same inputs from the same state)."""
    tp = None
    if packet is not None:
        tp = (
            forward_from_core(packet)
            if isinstance(packet, _core.ForwardPacket)
            else feedback_from_core(packet)
        )
    ta, pa = rust.step(y, packet)
    tb, pb = twin.step(y, tp)  # type: ignore[arg-type]
    w = Worst()
    _compare(rust, twin, ta, tb, w, twin.tick)
    if isinstance(pb, ref.ForwardPacket):
        _compare_forward(pa, pb, w, twin.tick)
    else:
        _compare_feedback(pa, pb, w, twin.tick)
    return ta, tb


def test_implausible_packets_are_dropped_and_counted() -> None:
    # A packet holding a value beyond PACKET_MAX, or a position (its echo's too) beyond
    # q_range, is dropped as if lost and counted; the tick runs on what was held.
    d = Scenario().to_dict()
    rm, tm = _core.Master(d), ref.Master(d)
    good = _core.FeedbackPacket(0, 0.0, 1e-3, 0.0, 0.02, 0.01, 0.0, 0, 0.0, 0.0)
    _pair_step(rm, tm, 0.0, good)
    assert tm.held is not None and tm.held.seq == 0
    bad = [
        _core.FeedbackPacket(1, 1e-3, 1e12, 0.0, 0.0, 0.0, 0.0),
        _core.FeedbackPacket(2, 2e-3, 0.0, -2e6, 0.0, 0.0, 0.0),
        _core.FeedbackPacket(3, 3e-3, 0.0, 0.0, 1e12, 0.0, 0.0),
        _core.FeedbackPacket(4, 4e-3, 0.0, 0.0, 0.0, 1e12, 0.0),
        _core.FeedbackPacket(5, 5e-3, 4.0, 0.0, 0.0, 0.0, 0.0),
        _core.FeedbackPacket(6, 6e-3, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, 1e12),
        _core.FeedbackPacket(7, 7e-3, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, -4.0),
        _core.FeedbackPacket(8, 8e-3, 0.0, 0.0, 0.0, 0.0, 2e9),  # beyond IMPULSE_MAX
    ]
    for n, p in enumerate(bad, start=1):
        _pair_step(rm, tm, 0.0, p)
        assert rm.counters()["packets_rejected"] == tm.counters()["packets_rejected"] == n
        assert tm.held is not None and tm.held.seq == 0
        assert tm.outputs()["t_e_recv"] == 0.02
    # A1 neither checks nor reads aux: that one is taken.
    big = _core.FeedbackPacket(9, 9e-3, 0.0, 0.0, 0.0, 0.0, 0.0, aux=[1e12, 0.0, -1e12, 0.0])
    _pair_step(rm, tm, 0.0, big)
    assert tm.held is not None and tm.held.seq == 9 and tm.rejected == len(bad)

    rs, ts = _core.Slave(d), ref.Slave(d)
    _pair_step(rs, ts, 0.0, _core.ForwardPacket(0, 0.0, 1e-3, 0.0))
    for n, fwd in enumerate(
        [
            _core.ForwardPacket(1, 1e-3, 1e12, 0.0),
            _core.ForwardPacket(2, 2e-3, 0.0, 2e6),
            _core.ForwardPacket(3, 3e-3, -4.0, 0.0),
        ],
        start=1,
    ):
        _pair_step(rs, ts, 0.0, fwd)
        assert rs.counters()["packets_rejected"] == ts.counters()["packets_rejected"] == n
        assert ts.held is not None and ts.held.seq == 0
    _pair_step(rs, ts, 0.0, _core.ForwardPacket(4, 4e-3, 0.0, 0.0, aux=[1e12, 0.0, 0.0, 0.0]))
    assert ts.held is not None and ts.held.seq == 4

    # NaN and ±∞ the binding refuses at construction; the twins drop and count them.
    with pytest.raises(InputError):
        _core.ForwardPacket(0, 0.0, math.nan, 0.0)
    with pytest.raises(InputError):
        _core.FeedbackPacket(0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf)
    m, s = ref.Master(d), ref.Slave(d)
    for tp in (
        ref.FeedbackPacket(0, 0.0, math.nan, 0.0, 0.0, 0.0, 0.0),
        ref.FeedbackPacket(0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf),
        ref.FeedbackPacket(0, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0),
        ref.FeedbackPacket(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, ref.Echo(0, 0.0, math.inf)),
    ):
        m.step(0.0, tp)
    for fp in (
        ref.ForwardPacket(0, 0.0, 0.0, math.inf),
        ref.ForwardPacket(0, 0.0, math.nan, 0.0),
        ref.ForwardPacket(0, -math.inf, 0.0, 0.0),
    ):
        s.step(0.0, fp)
    assert (m.rejected, m.held, m.tick) == (4, None, 4)
    assert (s.rejected, s.held, s.tick) == (3, None, 3)
    assert ref.ForwardPacket(0, 0.0, 0.0, 0.0, aux=(math.nan, 0.0, 0.0, 0.0)).valid(False)
    assert not ref.ForwardPacket(0, 0.0, 0.0, 0.0, aux=(math.nan, 0.0, 0.0, 0.0)).valid(True)


def test_the_watchdog_and_the_guard_as_rust_tests_them() -> None:
    # safety.rs's unit tests, on the twin.
    g = ref.Guard(ref.SafetySettings(frozen_ticks=3, reacquire=3, gate_floor=1e-3))
    verdicts = [
        g.screen(math.nan, 0.0, 1e-8),
        g.screen(4.0, 0.0, 1e-8),
        g.screen(1e-4, 0.0, 1e-8),
        g.screen(9e-4, 0.0, 1e-8),
        g.screen(4.99e-3, 0.0, 1e-6),
        g.screen(5.01e-3, 0.0, 1e-6),
        g.screen(4e-3, 0.0, 1e-8),
        g.screen(8e-3, 0.0, 1e-8),
    ]
    assert verdicts == [
        ref.NON_FINITE, ref.OUT_OF_RANGE, ref.FUSE, ref.FUSE, ref.FUSE, ref.GATED, ref.GATED,
        ref.REACQUIRE,
    ]  # fmt: skip
    assert g.unfused_run == 0
    assert [g.screen(8e-3, 8e-3, 1e-8) for _ in range(3)] == [ref.FUSE, ref.FUSE, ref.FROZEN]
    assert g.unfused_run == 1
    assert g.counts == {
        "non_finite": 1, "out_of_range": 1, "frozen": 1, "gated": 2, "reacquired": 1
    }  # fmt: skip
    w = ref.Watchdog(ref.SafetySettings(t_max=0.005, ramp=0.003), 1e-3)
    modes = []
    for k in range(12):
        w.heard(k == 0 or k >= 9)
        modes.append(w.decide(k, True, 0))
    assert all(m.kind == "normal" for m in modes[:6])
    assert modes[6] == modes[8] == ref.Mode("safe", ref.SILENCE)
    assert (modes[9].kind, modes[9].alpha, modes[11].alpha) == ("blend", 0.25, 0.75)
    assert (w.entries, w.safe_ticks, w.last_entry) == (1, 3, (6, ref.SILENCE))
    assert w.decide(12, False, 0) == ref.Mode("safe", ref.PEER_SILENT)
    assert w.decide(13, True, 100) == ref.Mode("safe", ref.SENSOR)
    # Rust's round: half away from zero.
    assert [ref._round_u32(x) for x in (0.5, 1.5, 2.5, 2.4999, 0.0)] == [1, 2, 3, 2, 0]


def test_the_observer_checks_its_health_recovers_and_reacquires() -> None:
    # ieaob.rs's check_health / recover / reacquire on the twin (the binding's Ieaob has
    # none of them; the closed loop compares their counts with the Rust controllers').
    o = ref_ieaob.Ieaob("slave", detect=True)
    for k in range(5):
        o.update(1e-4 * k)
        o.propagate(0.01)
    assert o.check_health() is None and o.recoveries == 0
    P, p0 = o.P, ref_ieaob.default_settings("slave")["p0"]
    o.reacquire(0.02)
    Q = o.P
    nu2 = 0.02 * 0.02
    # Opened by ν² and (ν/dt)² = 400, the latter capped at 1e-2·HEALTH_GROWTH·P₀ = 1.0 so
    # that the health check does not take the re-acquisition for a runaway.
    cap = 1e-2 * ref_ieaob.HEALTH_GROWTH
    assert Q[0, 0] == p0[0] + nu2 and Q[1, 1] == min(p0[1] + nu2 / (1e-3 * 1e-3), cap * p0[1])
    assert Q[1, 1] == 1.0
    o.propagate(0.0)
    assert o.check_health() is None
    assert np.count_nonzero(Q[:2, :]) == np.count_nonzero(Q[:, :2]) == 2
    np.testing.assert_array_equal(Q[2:, 2:], P[2:, 2:])
    assert o.recoveries == 1
    P = o.P
    # A non-finite entry is reset to x0's, P to P0, the CUSUM cleared.
    o._x[1] = math.nan
    o._g[:] = 3.0
    assert o.check_health() == "non_finite"
    assert o.x[1] == 0.0 and np.array_equal(o.P, np.diag(p0)) and np.all(o.cusum == 0.0)
    faults = []
    for damage in ("unbounded", "asymmetric", "indefinite"):
        P = o.P
        if damage == "unbounded":
            P[5, 5] = 1.01e8 * p0[5]
        elif damage == "asymmetric":
            P[0, 1] = 1e-3 * P[0, 0]
        else:
            P[0, 1] = P[1, 0] = 2.0 * math.sqrt(P[0, 0] * P[1, 1])
        o._P = P
        faults.append(o.check_health())
    assert faults == ["unbounded", "asymmetric", "indefinite"]
    assert o.recoveries == 5 and np.array_equal(o.P, np.diag(p0))
    # A failed update is not committed (Rust's joseph_update refuses a non-finite result).
    o._P[0, 0] = math.inf
    before = o.x
    with pytest.raises(NumericalError):
        o.update(0.0)
    np.testing.assert_array_equal(o.x, before)


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("vim", "forgetting"), 1.5, "vim.forgetting"),
        (("vim", "substeps"), 0, "vim.substeps"),
        (("gains", "k_f"), 0.0, "gains.k_f"),
        (("ieaob_m", "q"), [0.0, 0.0, 0.0, 0.0, 0.0, -1.0], "ieaob_m.q[5]"),
        (("ieaob_v", "eps"), -1.0, "ieaob_v.eps"),
        (("ieaob_m", "learn_gate"), -1.0, "ieaob_m.learn_gate"),
        (("ieaob_v", "contact_q_t"), -1.0, "ieaob_v.contact_q_t"),
        (("ieaob_m", "x0"), [0.0, 0.0, 1e-7, 0.0, 0.0, 0.0], "ieaob_m.x0[2]"),
        (("delay_observer", "tau0"), 1.0, "delay_observer.tau0"),
        (("smc", "k_s"), -1.0, "smc.k_s"),
        (("master_device", "torque_limit"), 0.0, "torque_limit"),
        (("safety", "t_max"), 0.0, "safety.t_max"),
        (("safety", "ramp"), -1.0, "safety.ramp"),
        (("safety", "q_range"), math.inf, "safety.q_range"),
        (("safety", "reacquire"), 0, "safety.reacquire"),
        (("safety", "frozen_ticks"), -1, "safety.frozen_ticks"),
    ],
)
def test_both_masters_refuse_the_same_settings(
    path: tuple[str, str], value: object, field: str
) -> None:
    d = Scenario().to_dict()
    d[path[0]][path[1]] = value
    for cls in (_core.Master, ref.Master):
        with pytest.raises(ConfigError) as e:
            cls(d)
        assert e.value.field == field, cls
