"""Rust ``teleop_asp._core.Master`` / ``Slave`` against the NumPy twins of A1's laws in
``teleop_asp.reference``, composed here tick by tick, and the twins' pieces against known
answers.

:class:`TwinMaster` and :class:`TwinSlave` compose the twin functions in the core's order
of operations (``Master::step``, ``Slave::step``) for the normal regime: the packets, the
measurement guard, the link watchdog, the safe states, the soft limits and the estimator
trip do nothing there (Rust tests them, ``control::{packet, safety, limits}``), so the
scenarios run here switch them off (:data:`QUIET`: no silence limit, no χ² gate, no trip,
a working range far beyond the motion) and the comparison asserts they stayed quiet.

Hypothesis draws a scenario variant (the default or ``paper_tuned`` observers; controller
``"a1"`` with the sliding term's ``sgn``, a boundary layer, or none; ``"direct"``; the
learning gate and the contact ``Q_T`` on or off; the delay observer's re-acquisition on or
off) and a short run (50–300 ticks) of the pair in closed loop: true joints driven by the
Rust torques, an operator impedance pulling the master along a smooth random intent, a
wall the slave runs into (its ``T̂_e`` above the VIM's threshold, so the environment fit
runs), encoder noise and NaN readings (sometimes a side blind for 50 ticks), and a channel
with random per-packet delays, loss and duplicates (so packets arrive at random ticks, out
of order, stale or repeated, and carry the echoes of packets the master really sent),
sometimes an outage of 30 or 60 ticks in both directions (the VIM catches up across it).
The twins get exactly the inputs the Rust controllers get, and every output (torque,
every field of the packet sent, every entry of ``outputs()``, the observer state ``.x``)
must agree after every tick to ``rtol = 1e-9`` (of the largest magnitude the quantity has
had in the run) and ``atol = 1e-12``; the packets' headers and echoes exactly.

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

from ieaob_harness import twin_delay_observer, twin_ieaob
from teleop_asp import ConfigError, _core, scenarios
from teleop_asp.reference import controllers as ref
from teleop_asp.reference import ieaob as ref_ieaob
from teleop_asp.reference import kalman
from teleop_asp.scenario import DelayObserverCfg, Observer, Safety, Scenario
from teleop_asp.scenario import Vim as VimCfg

RTOL = 1e-9
ATOL = 1e-12
# After a jump of T̂_ve has amplified τ̂'s rounding into the loop (see `drive`).
RTOL_PERTURBED = 1e-7
DT = 1e-3

Core = Any  # the compiled classes carry no stubs

#: The supervisory machinery switched off: no silence limit, no χ² gate, no estimator
#: trip, readings and packets plausible and the working range far beyond any motion.
QUIET = Safety(t_max=math.inf, chi2=math.inf, recovery_limit=math.inf, q_range=1e3, q_limit=999.0)

#: What the supervisory machinery counted that must stay zero in the normal regime (the
#: guard's count of NaN readings, ``non_finite``, is the observers' skipped updates, and
#: the soft limits' ``inconsistent`` readings, NaN ones among them, only counted there).
QUIET_COUNTS = ("packets_rejected", "out_of_range", "frozen", "gated", "reacquired",
                "safe_entries", "safe_ticks")  # fmt: skip


# --- the laws composed: the harness ------------------------------------------------------


class TwinMaster:
    """A1's master (or direct force reflection) composed of the twins, as ``Master::step``
    in the normal regime: hold the freshest slave packet (and give it to the VIM), fuse
    the reading into IEAOB_m, the delay observer on the echo held, the VIM, the Smith
    feedback and the sliding term, (24a) clamped, IEAOB_m propagated with it."""

    def __init__(self, s: Scenario) -> None:
        self.dt, self.gains, self.limit = s.dt, s.gains, s.master_device.torque_limit
        self.asp = s.controller == "a1"
        self.ieaob = twin_ieaob(s.ieaob_m, "master", s.dt)
        self.delay = twin_delay_observer(s.delay_observer, s.dt)
        v = s.vim
        self.vim = ref.Vim(
            twin_ieaob(s.ieaob_v, "slave", s.dt),
            ref.EnvironmentRls(v.forgetting, v.p0, v.k_max, v.b_max),
            s.gains.k_p,
            s.gains.k_v,
            v.contact_threshold,
            v.max_catchup,
            v.substeps,
        )
        self.smc = (
            ref.SlidingMode(s.smc.k_l, s.smc.k_s, s.smc.phi) if self.asp and s.smc.enabled else None
        )
        self.line = ref.DelayLine(s.delay_observer.tau_max, s.dt, 0.0)
        self.held: Core = None
        self.torque = 0.0
        self.tick = 0
        self.out: dict[str, float] = {}

    def step(self, y: float, p: Core) -> tuple[float, Core]:
        """One tick with reading ``y`` and the ``_core.FeedbackPacket`` ``p`` (or None):
        the torque and the ``_core.ForwardPacket`` to send, as ``Master.step``."""
        if p is not None and (self.held is None or p.seq > self.held.seq):
            self.held = p
            self.vim.observe(p.seq, p.q, p.qd, p.t_e, p.torque, p.impulse)
        held, g = self.held, self.gains
        q, qd, m, vv, vc, t_h = (float(v) for v in self.ieaob.update(y))
        qdd = self.ieaob.acceleration(self.torque)
        echo = math.nan if held is None or held.echo_q is None else held.echo_q
        tau = self.delay.step(q, echo)
        t_ve = self.vim.step(q, qd)
        self.line.push(t_ve)
        t_ve_delayed = self.line.at(tau)
        t_e_recv = 0.0 if held is None else held.t_e
        t_fb, t_sliding = t_e_recv, 0.0
        if self.asp:
            t_fb = ref.smith_feedback(t_ve, t_e_recv, t_ve_delayed)
            if self.smc is not None:
                t_sliding = self.smc.step(ref.sliding_rate(m, qdd, g.k_f, t_h, t_ve), self.dt)
        f = ref.friction(vv, vc, qd, self.ieaob.eps)
        self.torque = ref.clamp_torque(
            ref.master_torque(g.k_f, t_h, t_fb, t_sliding, f), self.limit
        )
        self.ieaob.propagate(self.torque)
        vim = self.vim
        xv = vim.ieaob.x
        xc = vim.env.contact_position()
        self.out = {
            "q_hat": q, "qd_hat": qd, "t_h_hat": t_h, "m_hat": m, "vv_hat": vv, "vc_hat": vc,
            "qdd_hat": qdd, "tau_hat": tau, "t_e_recv": t_e_recv, "t_ve": t_ve,
            "t_ve_delayed": t_ve_delayed, "t_fb": t_fb, "t_sliding": t_sliding,
            "sigma": 0.0 if self.smc is None else self.smc.sigma, "torque": self.torque,
            "q_v": vim.q_v, "qd_v": vim.qd_v, "m_hat_v": xv[2], "vv_hat_v": xv[3],
            "vc_hat_v": xv[4], "qd_hat_v": xv[1],
            "qdd_hat_v": vim.ieaob.acceleration(vim.last_torque),
            "ke_hat": vim.env.stiffness(), "xc_hat": math.nan if xc is None else xc,
            "be_hat": vim.env.damping(),
        }  # fmt: skip
        sent = _core.ForwardPacket(self.tick, self.tick * self.dt, q, qd)
        self.tick += 1
        return self.torque, sent


class TwinSlave:
    """A1's slave composed of the twins, as ``Slave::step`` in the normal regime: hold the
    freshest master packet, fuse the reading into IEAOB_s, (24b) from the posterior
    (before the first packet: hold the position) clamped, IEAOB_s propagated with it."""

    def __init__(self, s: Scenario) -> None:
        self.dt, self.gains, self.limit = s.dt, s.gains, s.slave_device.torque_limit
        self.ieaob = twin_ieaob(s.ieaob_s, "slave", s.dt)
        self.held: Core = None
        self.impulse = 0.0
        self.tick = 0
        self.out: dict[str, float] = {}

    def step(self, y: float, p: Core) -> tuple[float, Core]:
        """One tick with reading ``y`` and the ``_core.ForwardPacket`` ``p`` (or None):
        the torque and the ``_core.FeedbackPacket`` to send, echoing the packet held, as
        ``Slave.step``."""
        if p is not None and (self.held is None or p.seq > self.held.seq):
            self.held = p
        held, g = self.held, self.gains
        q, qd, m, vv, vc, t_e = (float(v) for v in self.ieaob.update(y))
        q_ref, qd_ref = (q, 0.0) if held is None else (held.q, held.qd)
        f = ref.friction(vv, vc, qd, self.ieaob.eps)
        torque = ref.clamp_torque(
            ref.slave_torque(g.k_p, g.k_v, q_ref, qd_ref, q, qd, t_e, f), self.limit
        )
        qdd = self.ieaob.acceleration(torque)
        self.ieaob.propagate(torque)
        self.out = {
            "q_hat": q, "qd_hat": qd, "t_e_hat": t_e, "m_hat": m, "vv_hat": vv, "vc_hat": vc,
            "qdd_hat": qdd, "q_ref": math.nan if held is None else held.q,
            "qd_ref": math.nan if held is None else held.qd, "torque": torque,
        }  # fmt: skip
        payload = (self.tick, self.tick * self.dt, q, qd, t_e, torque, self.impulse)
        echo = () if held is None else (held.seq, held.sent, held.q)
        sent = _core.FeedbackPacket(*payload, *echo)
        self.impulse += torque * self.dt
        self.tick += 1
        return torque, sent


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
    twin: TwinMaster | TwinSlave,
    w: Worst,
    k: int,
    extra: dict[str, float] | None = None,
) -> None:
    """Every output, the observer state and the tick; the supervisory machinery quiet."""
    extra = extra or {}
    oa = rust.outputs()
    assert oa.pop("safe") == 0.0, k
    assert set(oa) == set(twin.out)
    counts = rust.counters()
    assert all(counts[name] == 0 for name in QUIET_COUNTS), (k, counts)
    for key in oa:
        w.see(key, oa[key], twin.out[key], k, extra.get(key, 0.0))
    for i, (a, b) in enumerate(zip(np.asarray(rust.x), twin.ieaob.x, strict=True)):
        w.see(f"x[{i}]", float(a), float(b), k)
    assert rust.tick == twin.tick


def _compare_sent(pa: Core, pb: Core, w: Worst, k: int) -> None:
    """The packets the core and the twin sent: the header, ``aux``, ``link_up`` and the
    echo (a copy of the packet held) exactly, the payload as any output."""
    for name in ("seq", "sent", "link_up", "aux", "echo_seq", "echo_sent", "echo_q"):
        if hasattr(pb, name):
            assert getattr(pa, name) == getattr(pb, name), (k, name)
    for name in ("q", "qd", "t_e", "torque", "impulse"):
        if hasattr(pb, name):
            w.see(f"packet.{name}", getattr(pa, name), getattr(pb, name), k)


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
    outage=st.tuples(st.integers(5, 150), st.sampled_from([0, 0, 30, 60])),
    blind=st.tuples(
        st.sampled_from(["master", "slave"]), st.integers(5, 150), st.sampled_from([0, 0, 0, 50])
    ),
)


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
) -> Scenario:
    """The generic observer settings (``Observer()``, ``DelayObserverCfg()``), or
    ``paper_tuned``'s, with the controller, sliding term, learning gate and contact ``Q_T``
    (all three observers) and the delay observer's re-acquisition set, and the supervisory
    machinery :data:`QUIET`."""
    s = scenarios.paper_tuned()
    if not tuned:
        s.ieaob_m, s.ieaob_s, s.ieaob_v = Observer(), Observer(), Observer()
        s.delay_observer = DelayObserverCfg()
    s.controller = controller
    s.smc = replace(s.smc, enabled=smc, phi=phi)
    s.delay_observer = replace(s.delay_observer, reacquire=reacquire, bank_size=bank)
    s.ieaob_m, s.ieaob_s, s.ieaob_v = (
        replace(o, learn_gate=gate, contact_q_t=contact_q_t)
        for o in (s.ieaob_m, s.ieaob_s, s.ieaob_v)
    )
    s.safety = QUIET
    return s


@st.composite
def variants(draw: st.DrawFn) -> Scenario:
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
    )


STIFFNESS_MAX = 2.0


def _valid(master: TwinMaster, slave: TwinSlave) -> bool:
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
    if slave.ieaob.x[2] < slave.gains.k_v * slave.dt / 2:
        return False
    for obs in (master.ieaob, slave.ieaob, master.vim.ieaob):
        x = obs.x
        stiffness = obs.dt * (abs(x[3]) + abs(x[4]) / obs.eps) / x[2]
        if x[2] < 1e-3 or abs(x[1]) > 20.0 or stiffness > STIFFNESS_MAX:
            return False
    return True


def _tau_explained(rust: Core, twin: TwinMaster, w: Worst) -> dict[str, float]:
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
    oa, ob = rust.outputs(), twin.out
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
    twin_master: TwinMaster
    twin_slave: TwinSlave
    ticks: int


def drive(s: Scenario, run: Run) -> Outcome:
    """Run the Rust pair in closed loop and step the twins beside it with the same inputs.

    The operator is an impedance (``K_h = 0.5``, ``B_h = 0.02``) pulling the master towards
    a smooth intent; the slave meets a wall. The plants are driven by the Rust torques;
    every encoder reading and packet the Rust controllers get, the twins get too, and
    every output is compared after every tick, until the twin leaves the valid regime
    (:func:`_valid`) or an observer of the core recovers from a health fault (not
    twinned: ``estimation::ieaob::tests``).
    """
    rng = np.random.default_rng(run.seed)
    intent = _intent(rng, run.n, run.amplitude)
    master, slave = Joint(), Joint()
    fwd = Channel(rng, run.max_delay, run.loss, 0.05, {})
    fb = Channel(rng, run.max_delay, run.loss, 0.05, {})
    rm, tm = _core.Master(s), TwinMaster(s)
    rs, ts = _core.Slave(s), TwinSlave(s)
    wm, ws = Worst(), Worst()
    out = Outcome(wm, ws, tm, ts, 0)

    def wall(q: float, qd: float) -> float:
        return -max(run.k_e * (q - run.wall) + run.b_e * qd, 0.0) if q > run.wall else 0.0

    def within(window: tuple[int, int]) -> bool:
        return window[0] <= k < window[0] + window[1]

    for k in range(run.n):
        ym, ys = _encoder(rng, master.q, run), _encoder(rng, slave.q, run)
        if within(run.blind[1:]):
            ym, ys = (math.nan, ys) if run.blind[0] == "master" else (ym, math.nan)
        pf, pm = fb.receive(k), fwd.receive(k)
        if within(run.outage):
            pf = pm = None
        ta, pa = rm.step(ym, pf)
        tb, pb = tm.step(ym, pf)
        sa, qa = rs.step(ys, pm)
        sb, qb = ts.step(ys, pm)
        if rm.counters()["recoveries"] or rs.counters()["recoveries"]:
            event("an observer of the core recovered: compared up to there")
            break
        extra = _tau_explained(rm, tm, wm)
        wm.see("torque", ta, tb, k)
        _compare(rm, tm, wm, k, extra)
        _compare_sent(pa, pb, wm, k)
        ws.see("torque", sa, sb, k)
        _compare(rs, ts, ws, k)
        _compare_sent(qa, qb, ws, k)
        fwd.send(k, pa)
        fb.send(k, qa)
        if not _valid(tm, ts):
            event("an observer left its valid regime: compared up to there")
            break
        r = float(intent[k])
        master.advance(ta, lambda q, qd, r=r: 0.5 * (r - q) - 0.02 * qd)
        slave.advance(sa, wall)
    out.ticks = tm.tick
    return out


# --- Rust against NumPy ------------------------------------------------------------------


@given(variants(), runs)
def test_master_and_slave_agree_tick_by_tick(s: Scenario, run: Run) -> None:
    out = drive(s, run)
    note(
        f"largest |a-b|/(atol+rtol|b|): master {out.master.worst():.3g}, "
        f"slave {out.slave.worst():.3g}"
    )
    if out.twin_master.vim.env.fitted:
        event("the wall was fitted")
    if out.twin_master.delay.reacquisitions:
        event("the delay observer re-acquired")
    assert out.ticks > 0


@given(runs)
def test_a1_in_contact_fits_the_wall(run: Run) -> None:
    # A1 with a boundary layer over a prompt, lossless link pushed into the wall: the
    # slave's T̂_e crosses the contact threshold, so the VIM's environment fit and its
    # prediction T̂_ve are compared too.
    # The tuned observers with their learning gate keep their parameters through the
    # contact, so the whole run is compared.
    s = _scenario("a1", smc=True, phi=0.01, gate=5e-3, reacquire=True, bank=10, tuned=True)
    run = replace(run, n=300, amplitude=0.3, wall=2e-3, max_delay=10, loss=0.0)
    out = drive(s, run)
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
    s = ref.SlidingMode(k_l=1.2, k_s=1.2, phi=0.01)
    t = 0.0
    for _ in range(5000):
        t = s.step(t + d, 1e-3)
    assert abs(t + d) < 1e-9
    assert abs(s.sigma) < 0.01
    # With sgn it chatters with amplitude K_s.
    s = ref.SlidingMode(k_l=1.2, k_s=1.2, phi=0.0)
    flips, last = 0, 0.0
    for _ in range(1000):
        t = s.step(t + d, 1e-3)
        flips += int(math.copysign(1.0, t) != math.copysign(1.0, last))
        last = t
    assert flips > 400 and abs(t) > 1.0
    assert ref.sliding_torque(0.0, 1.2, 1.2, 0.0) == 0.0
    assert ref.sliding_torque(0.005, 1.0, 2.0, 0.01) == -0.005 - 1.0
    # (33) with (32): M q̈/K_f − T̂_h + T̂_ve.
    assert ref.sliding_rate(2e-3, 10.0, 0.8, 0.01, 0.03) == 2e-3 * 10.0 / 0.8 - 0.01 + 0.03


def test_the_laws_are_24a_and_24b() -> None:
    # (24a): with K_f = 1 the operator feels T_fb exactly, less the friction fed forward.
    assert ref.master_torque(1.0, 0.3, 0.1, 0.0, 0.02) == -0.1 + 0.02
    assert ref.master_torque(0.8, 0.3, 0.1, 0.05, 0.0) == 0.8 * (0.3 - 0.1 + 0.05) - 0.3
    # (24b): PD on the received master state, T̂_e and the friction fed forward.
    assert ref.slave_torque(0.5, 5.0, 0.2, 0.1, 0.1, 0.0, 0.01, 0.0) == 0.05 + 0.5 + 0.01


def _fit_wall(p0: float, k_max: float, k: float, b: float, xc: float) -> ref.EnvironmentRls:
    v = VimCfg()
    rls = ref.EnvironmentRls(v.forgetting, p0, k_max, v.b_max)
    for i in range(3000):
        t = i * 1e-3
        q = 0.3 + 0.04 * math.sin(2.0 * t)
        qd = 0.08 * math.cos(2.0 * t)
        rls.update(q, qd, k * (q - xc) + b * qd)
    return rls


def test_rls_identifies_a_spring_damper_from_noiseless_data() -> None:
    k, b, xc = 2.0, 0.01, 0.25
    v = VimCfg()
    # RLS from P0 = p0·I is ridge regression with penalty |θ|²/p0: from noiseless data the
    # only error is that penalty's bias, ∝ 1/p0 (the covariance cap stops forgetting from
    # erasing it). With p0 = 1e12 the fit is exact to rounding ...
    rls = _fit_wall(1e12, v.k_max, k, b, xc)
    assert rls.fitted == 3000
    assert abs(rls.stiffness() - k) < 1e-12 * k
    assert abs((rls.contact_position() or math.nan) - xc) < 1e-13
    assert abs(rls.damping() - b) < 1e-12
    # ... and with the default p0 = 1e4 within the Rust unit test's bounds.
    rls = _fit_wall(v.p0, v.k_max, k, b, xc)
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
    fresh = ref.EnvironmentRls(v.forgetting, v.p0, v.k_max, v.b_max)
    assert fresh.contact_position() is None and fresh.torque(1.0, 1.0) == 0.0
    # The stiffness read out is bounded, and beyond k_max the contact is unidentified.
    stiff = _fit_wall(1e12, 1.0, k, b, xc)
    assert stiff.stiffness() == 1.0 and stiff.contact_position() is None


def _vim() -> ref.Vim:
    v = VimCfg()
    env = ref.EnvironmentRls(v.forgetting, v.p0, v.k_max, v.b_max)
    observer = twin_ieaob(Observer(), "slave", DT)
    return ref.Vim(observer, env, 0.5, 5.0, v.contact_threshold, v.max_catchup, v.substeps)


def test_the_vim_catches_up_and_its_virtual_slave_follows() -> None:
    # A packet after a silence: IEAOB_v is propagated across the gap (at most max_catchup
    # ticks, CATCHUP_SPAN at a time) with the mean slave torque, from the impulses, before
    # the update.
    vim, twin = _vim(), twin_ieaob(Observer(), "slave", DT)
    vim.observe(10_000, 1e-4, 0.0, 0.0, 0.0, 10_000 * DT * 0.01)
    for _ in range(VimCfg().max_catchup // ref.CATCHUP_SPAN):
        twin.propagate(0.01, ticks=ref.CATCHUP_SPAN)
    twin.update(1e-4)
    np.testing.assert_array_equal(vim.ieaob.x, twin.x)
    assert vim.last == (10_000, 10_000 * DT * 0.01) and vim.last_torque == 0.0
    # The virtual slave follows a consistent master motion (time constant K_v/K_p = 10 s).
    vim = _vim()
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
    # The Schmidt update with every state updated is the full update.
    rng = np.random.default_rng(1)
    A = rng.standard_normal((6, 6))
    P = A @ A.T + np.eye(6)
    x = rng.standard_normal(6)
    H = np.eye(1, 6)
    R = np.array([[0.1]])
    nu = np.array([0.3])
    full = kalman.joseph_update(x, P, nu, H, R)
    part = kalman.joseph_update(x, P, nu, H, R, np.ones(6, dtype=bool))
    np.testing.assert_array_equal(part[0], full[0])
    np.testing.assert_array_equal(part[1], full[1])
    # Holding states 2..4: their estimate and variance do not move, P stays PD.
    xh, Ph, _ = kalman.joseph_update(x, P, nu, H, R, ~ref_ieaob.HELD)
    np.testing.assert_array_equal(xh[2:5], x[2:5])
    np.testing.assert_array_equal(np.diag(Ph)[2:5], np.diag(P)[2:5])
    assert np.min(np.linalg.eigvalsh(Ph)) > 0.0

    def observer(**kw: Any) -> ref_ieaob.Ieaob:
        return twin_ieaob(replace(Observer(), **kw), "slave", DT)

    # In the observer: above the gate the parameters are held and counted.
    x0 = [0.0, 0.0, 4e-3, -1.2e-3, 0.8e-3, 0.02]
    obs, free = observer(x0=x0, learn_gate=0.01), observer(x0=x0)
    for o in (obs, free):
        for _ in range(20):
            o.propagate(0.05)
        o.update(0.01)
    assert obs.held == 1 and free.held == 0
    np.testing.assert_array_equal(obs.x[2:5], x0[2:5])
    assert np.any(free.x[2:5] != x0[2:5])
    # On the tick the detector fires, and while it rests after, the gate holds too,
    # whatever |T̂|.
    gated = observer(learn_gate=1.0, cusum_threshold=1.0, refractory=5)
    ungated = observer(cusum_threshold=1.0, refractory=5)
    for o in (gated, ungated):
        o.propagate(0.05)
        before = o.x.copy()
        o.update(0.01)  # a 70-sigma innovation: the detector fires
        assert o.detections == 1
        assert np.any(o.x[2:5] != before[2:5]) == (o is ungated)
        o.propagate(0.05)
        before = o.x.copy()
        o.update(0.011)
        assert np.any(o.x[2:5] != before[2:5]) == (o is ungated)
    assert gated.held == 2 and ungated.held == 0
    # While holding, T_ext's random walk takes contact_q_t per tick instead of q[5].
    for t0, holding, q_t in ((0.01, True, 1e-6), (0.0, False, 1e-12)):
        o = observer(x0=[0.0, 0.0, 4e-3, -1.2e-3, 0.8e-3, t0], learn_gate=1e-3, contact_q_t=1e-6)
        o.update(0.0)
        assert o.holding == holding
        before = o.P[5, 5]
        o.propagate(0.0)
        assert abs(o.P[5, 5] - before - q_t) < 1e-15
    # A caller may hold the parameters for one update (the VIM in contact).
    obs = observer()
    obs.propagate(0.05)
    before = obs.x.copy()
    obs.update(0.001, hold_parameters=True)
    np.testing.assert_array_equal(obs.x[2:5], before[2:5])
    assert obs.x[0] != before[0] and obs.held == 1
    # step() is update() then propagate().
    a, b = observer(), observer()
    for k in range(30):
        y = 1e-3 * k if k % 7 else math.nan
        a.step(y, 0.01)
        b.update(y)
        assert b.acceleration(0.01) == ref_ieaob.phantom_joint_f(b.x, 0.01, -1.0, 1e-3)[1]
        b.propagate(0.01)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.P, b.P)
    assert a.skipped == b.skipped > 0


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("vim", "forgetting"), 1.5, "vim.forgetting"),
        (("vim", "substeps"), 0, "vim.substeps"),
        (("gains", "k_f"), 0.0, "gains.k_f"),
        (("ieaob_m", "q"), [0.0, 0.0, 0.0, 0.0, 0.0, -1.0], "ieaob_m.q[5]"),
        (("ieaob_v", "eps"), -1.0, "ieaob_v.eps"),
        (("ieaob_m", "x0"), [0.0, 0.0, 1e-7, 0.0, 0.0, 0.0], "ieaob_m.x0[2]"),
        (("delay_observer", "tau0"), 1.0, "delay_observer.tau0"),
        (("smc", "k_s"), -1.0, "smc.k_s"),
        (("safety", "t_max"), 0.0, "safety.t_max"),
    ],
)
def test_the_core_refuses_what_the_twins_take_as_given(
    path: tuple[str, str], value: object, field: str
) -> None:
    # The twins do not validate: the core does, once, naming the setting.
    d = Scenario().to_dict()
    d[path[0]][path[1]] = value
    with pytest.raises(ConfigError) as e:
        _core.Master(d)
    assert e.value.field == field
