"""The comparison controllers through the binding (``teleop_asp.Master`` / ``Slave`` with
``controller`` ``"a2"``, ``"a3"``, ``"wave"``, ``"tdpa"``) against their laws as stated in
``teleop_asp.reference.baselines``.

In the normal regime (plausible readings, packets arriving in order) the Rust controllers'
supervisory machinery (the sequence window of the held packet, the screening of packets
and readings, the finite-torque check) does nothing, so each side is the composition of
its law functions: the generators below compose them, one per side, with the values a
baseline takes from a scenario (``sim::scenarios::with_baseline``: ``dt``, the gains, the
models ``x0[2:5]`` or the Phantom defaults, the devices' torque limits; its own table).

A short run (300–800 ticks) of the Rust pair: quantised encoder readings of a smooth
motion, the slave's reading pressed beyond a wall for a stretch (so that the
environment-torque estimates are non-zero), and packets carried with random delays, kept in
order (each arrives no earlier than the one sent before it) and in some runs lost now and
then. Both get the same readings and packets (the twin reads the Rust packets it holds);
after every tick the torque, the values of the packet sent and every entry of
``outputs()`` must agree to ``rtol = 1e-9``, ``atol = 1e-12`` (an entry the twin does not
fill, ``safe`` among them, must be NaN in Rust), and the Rust side must have dropped no
packet (the regime is the normal one). Where A3 without a torque limit runs away, the Rust
side's NumericalError must come at the tick where the twin's torque stops being finite.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import teleop_asp
from teleop_asp import NumericalError, Scenario, scenarios
from teleop_asp.reference.baselines import cdob, filters, rbfnn, tdpa, wave

RTOL = 1e-9
ATOL = 1e-12
ENCODER = 4.2e-4
NAN = math.nan
# The Phantom model with_baseline takes where a scenario's observer has no x0.
X0_MASTER = (0.0, 0.0, 5e-3, -1.5e-3, 1e-3, 0.0)
X0_SLAVE = (0.0, 0.0, 4e-3, -1.2e-3, 0.8e-3, 0.0)


# --- what a twin is given -------------------------------------------------------------------


@dataclass(frozen=True)
class Model:
    """One side's model joint and torque limit."""

    inertia: float
    vv: float
    vc: float
    limit: float


@dataclass(frozen=True)
class Plain:
    """The values a baseline takes from a scenario, as ``with_baseline`` fans them out."""

    dt: float
    k_p: float
    k_v: float
    k_f: float
    master: Model
    slave: Model
    table: Any  # the baseline's own settings (s.a2, s.a3, s.wave, s.tdpa)


def plain(s: Scenario) -> Plain:
    m = X0_MASTER if s.ieaob_m.x0 is None else tuple(s.ieaob_m.x0)
    v = X0_SLAVE if s.ieaob_s.x0 is None else tuple(s.ieaob_s.x0)
    return Plain(
        dt=s.dt,
        k_p=s.gains.k_p,
        k_v=s.gains.k_v,
        k_f=s.gains.k_f,
        master=Model(m[2], m[3], m[4], s.master_device.torque_limit),
        slave=Model(v[2], v[3], v[4], s.slave_device.torque_limit),
        table=getattr(s, s.controller),
    )


# --- the sides, composed from the laws ------------------------------------------------------


class Tick(NamedTuple):
    raw: float  # the law's torque before the limit
    torque: float
    packet: dict[str, Any]
    outputs: dict[str, float]


# A side: sent (reading, the packet held or None), yields that tick's Tick.
Side = Generator[Tick, tuple[float, Any], None]
# A law of the wave and TDPA sides: sent (the joint observer's estimate, the packet held or
# None), yields that tick's Tick (:func:`observed`).
Law = Generator[Tick, tuple[Any, Any], None]


def clamp(x: float, limit: float) -> float:
    return min(max(x, -limit), limit)


def master_tick(
    raw: float, m: Model, q: float, qd: float, aux: Any, t_h: float, t_e: float, t_fb: float
) -> Tick:
    torque = clamp(raw, m.limit)
    out = {"q_hat": q, "qd_hat": qd, "t_h_hat": t_h, "t_e_recv": t_e, "t_fb": t_fb}
    return Tick(raw, torque, {"q": q, "qd": qd, "aux": tuple(aux)}, out | {"torque": torque})


def slave_tick(
    raw: float, m: Model, q: float, qd: float, t_e: float, aux: Any, q_ref: float, qd_ref: float
) -> Tick:
    torque = clamp(raw, m.limit)
    packet = {"q": q, "qd": qd, "t_e": t_e, "torque": torque, "aux": tuple(aux)}
    out = {"q_hat": q, "qd_hat": qd, "t_e_hat": t_e, "q_ref": q_ref, "qd_ref": qd_ref}
    return Tick(raw, torque, packet, out | {"torque": torque})


def joint_observer(c: Plain, m: Model) -> Callable[[Any, float, float], Any]:
    """The joint observer of the wave and TDPA sides: predict with the torque applied, fuse."""
    o = c.table.observer
    gains = filters.observer_gains(o.bandwidth, m.inertia, c.dt)

    def tick(x: Any, torque: float, y: float) -> Any:
        x = filters.joint_observer_predict(x, torque, m.inertia, m.vv, m.vc, o.eps, c.dt)
        return filters.joint_observer_update(x, y, gains)

    return tick


def observed(law: Callable[[Plain, float], Law], who: str) -> Callable[[Plain], Side]:
    """A wave or TDPA side: ``law(c, q0)`` behind the joint observer of ``c.master`` or
    ``c.slave`` (``who``), started at rest at the first reading ``q0``. Each tick the law is
    sent the estimate ``[q, q̇, d]`` and the packet held; the torque of the Tick it yields
    is fed back to the observer with the next reading."""

    def side(c: Plain) -> Side:
        observe = joint_observer(c, getattr(c, who))
        y, h = yield
        x = np.array([y, 0.0, 0.0])
        tick = law(c, y)
        next(tick)
        while True:
            t = tick.send((x, h))
            y, h = yield t
            x = observe(x, t.torque, y)

    return side


def wave_receiver(c: Plain) -> Callable[[Any], Any]:
    """The wave rebuilt from the packet held, each tick (0 before the first): the receiving
    filter's state and the send times held kept from tick to tick."""
    w = c.table
    r, held_sent = np.zeros(3), deque[float](maxlen=w.rate_window + 1)

    def receive(h: Any) -> Any:
        nonlocal r
        if h is None:
            return 0.0
        held_sent.append(h.sent)
        x = wave.rate_scale(np.array(held_sent), c.dt) * h.aux[0]
        r, v = wave.receive(
            r, x, h.aux[1], h.aux[2], w.filter_cutoff, w.drift_gain, w.energy_limit, c.dt
        )
        return v

    return receive


def wave_master(c: Plain, q0: float) -> Law:
    w, m = c.table, c.master
    receive, sent, impulse = wave_receiver(c), np.zeros(2), 0.0
    x, h = yield
    while True:
        q, qd, d = x
        tau, u = wave.wave_master_force(w.b, qd, receive(h))
        sent = wave.send(sent, u, c.dt)
        impulse += tau * c.dt
        aux = (u, wave.master_wave_integral(w.b, q, q0, impulse), sent[1], tau)
        x, h = yield master_tick(-tau, m, q, qd, aux, d, 0.0 if h is None else h.t_e, tau)


def wave_slave(c: Plain, q_sd: float) -> Law:
    w, m = c.table, c.slave
    receive, sent = wave_receiver(c), np.zeros(2)
    x, h = yield
    while True:
        q, qd, d = x
        tau, qd_sd, v = wave.wave_decode_slave(w.b, c.k_p, c.k_v, receive(h), q_sd, q, qd)
        sent = wave.send(sent, v, c.dt)
        t = slave_tick(tau, m, q, qd, -d, (v, sent[0], sent[1], tau), q_sd, qd_sd)
        q_sd += c.dt * qd_sd
        x, h = yield t


def tdpa_master(c: Plain, q0: float) -> Law:
    p, m = c.table, c.master
    e = np.zeros(3)
    x, h = yield
    while True:
        q, qd, d = x
        f, e_remote = (0.0, 0.0) if h is None else (h.t_e, h.aux[0])
        e, f_pc, alpha = tdpa.impedance_pc(e, e_remote, f, qd, c.dt, p.passivity_control)
        x, h = yield master_tick(-c.k_f * f_pc, m, q, qd, (*e, alpha), d, f, f_pc)


def tdpa_slave(c: Plain, q_hold: float) -> Law:
    p, m = c.table, c.slave
    e, delta, f = np.zeros(3), 0.0, 0.0
    x, h = yield
    while True:
        q, qd, d = x
        if h is None:
            q_ref, qd_ref, beta = q_hold, 0.0, 0.0
        else:
            e, delta, q_ref, qd_ref, beta = tdpa.slave_reference(
                e, delta, h.aux[0], h.q, h.qd, f, p.drift_gain, c.dt, p.passivity_control
            )
        raw = c.k_p * (q_ref - q) + c.k_v * (qd_ref - qd)
        t = slave_tick(raw, m, q, qd, -d, (*e, beta), q_ref, qd_ref)
        f = -d
        x, h = yield t


def cdob_side(c: Plain, m: Model) -> tuple[float, float, Callable[..., Any]]:
    """``(J_f, p_scale)`` and the side's DOB and RTOB."""
    a = c.table
    j_f = c.master.inertia if a.j_f is None else a.j_f

    def observers(z: Any, torque: float, v: float) -> Any:
        return cdob.acceleration_observers(
            z, torque, v, a.g_d, a.g_reac, m.inertia, m.vv, m.vc, a.friction_eps, c.dt
        )

    return j_f, cdob.gain_scale(a.gain_dimension, j_f), observers


def cdob_master(c: Plain) -> Side:
    a, m = c.table, c.master
    j_f, ps, observers = cdob_side(c, m)
    y, h = yield
    q, v, torque, acc_v = y, 0.0, 0.0, 0.0
    z, xv, d = np.zeros(2), np.array([y, 0.0]), np.zeros(2)
    while True:
        z, dis, reac = observers(z, torque, v)
        t_h = -reac
        x_rx, t_e = (xv, 0.0) if h is None else (np.array([h.q, h.qd]), h.t_e)
        if a.cdob:
            d, (q_s, v_s) = cdob.cdob_correct(d, xv, x_rx, a.g_c, c.dt)
        else:
            q_s, v_s = x_rx
        acc_p = cdob.position_mode(q - q_s, v - v_s, c.k_p, c.k_v, ps)
        acc_f = cdob.force_mode(t_h, t_e, c.k_f, j_f)
        acc_v = 0.5 * (acc_f + cdob.position_mode(q - xv[0], v - xv[1], c.k_p, c.k_v, ps))
        raw = cdob.acceleration_torque(0.5 * (acc_f - acc_p), dis, m.inertia)
        aux = (t_h, q_s, v_s, d[0] if a.cdob else 0.0)
        t = master_tick(raw, m, q, v, aux, t_h, t_e, t_e + j_f * acc_p / c.k_f)
        torque = t.torque
        y, h = yield t
        q, v = cdob.pseudo_derivative(q, v, y, a.g_v, c.dt)
        xv = cdob.virtual_slave(xv, acc_v, c.dt)


def cdob_slave(c: Plain) -> Side:
    a, m = c.table, c.slave
    j_f, ps, observers = cdob_side(c, m)
    y, h = yield
    q, v, torque, z = y, 0.0, 0.0, np.zeros(2)
    while True:
        z, dis, t_e = observers(z, torque, v)
        q_m, v_m, t_h = (q, 0.0, 0.0) if h is None else (h.q, h.qd, h.aux[0])
        acc_p = cdob.position_mode(q_m - q, v_m - v, c.k_p, c.k_v, ps)
        acc = 0.5 * (cdob.force_mode(t_h, t_e, c.k_f, j_f) + acc_p)
        raw = cdob.acceleration_torque(acc, dis, m.inertia)
        q_ref, qd_ref = (NAN, NAN) if h is None else (h.q, h.qd)
        t = slave_tick(raw, m, q, v, t_e, (acc, dis, 0.0, 0.0), q_ref, qd_ref)
        torque = t.torque
        y, h = yield t
        q, v = cdob.pseudo_derivative(q, v, y, a.g_v, c.dt)


def rbfnn_side(c: Plain, m: Model) -> tuple[Callable[..., Any], Callable[..., Any]]:
    """The side's law (torque, then the weights) and external-torque observer."""
    a = c.table
    centres = np.array(a.centres)
    keys = ("lambda_", "k_v", "gamma_n", "width", "d_d", "c_d", "g_d")
    gains = {k: getattr(a, k) for k in keys}

    def law(w: Any, q: float, qd: float, *ref: float) -> Any:
        terms = rbfnn.lewis_law(w, q, qd, *ref, centres=centres, **gains)
        return terms, rbfnn.weight_update(w, terms.h, terms.r, a.gamma, a.kappa, c.dt)

    def observer(z: float, torque: float, qd: float) -> Any:
        return rbfnn.external_torque(
            z, torque, qd, a.observer_cutoff, m.inertia, m.vv, m.vc, a.friction_eps, c.dt
        )

    return law, observer


def rbfnn_master(c: Plain) -> Side:
    a, m = c.table, c.master
    law, observer = rbfnn_side(c, m)
    y, h = yield
    q, qd, z, torque, w = y, 0.0, 0.0, 0.0, np.zeros(np.shape(a.centres)[1])
    q_d, qd_d = y, 0.0
    while True:
        z, t_h = observer(z, torque, qd)
        t_e = 0.0 if h is None else h.t_e
        q_d, qd_d, qdd_d = rbfnn.admittance(
            q_d, qd_d, t_h, t_e, c.k_f, m.inertia, a.admittance_damping, c.dt
        )
        terms, w = law(w, q, qd, q_d, qd_d, qdd_d)
        aux = (q_d, terms.r, terms.network, math.sqrt(w @ w))
        t = master_tick(terms.raw, m, q, qd, aux, t_h, t_e, t_e)
        torque = t.torque
        y, h = yield t
        q, qd = y, rbfnn.filtered_difference(qd, q, y, a.velocity_cutoff, c.dt)


def rbfnn_slave(c: Plain) -> Side:
    a, m = c.table, c.slave
    law, observer = rbfnn_side(c, m)
    fd = rbfnn.filtered_difference
    y, h = yield
    q, qd, z, torque, w = y, 0.0, 0.0, 0.0, np.zeros(np.shape(a.centres)[1])
    qd_d = qdd_d = 0.0  # the reference filters' outputs
    prev: tuple[float, float] | None = None  # and their last inputs
    while True:
        z, d = observer(z, torque, qd)
        if h is None:
            q_d = q
        else:
            q_d = h.q
            p_q, p_qd = (q_d, 0.0) if prev is None else prev  # started at rest
            qd_d = fd(qd_d, p_q, q_d, a.reference_cutoff, c.dt)
            qdd_d = fd(qdd_d, p_qd, qd_d, a.reference_cutoff, c.dt)
            prev = (q_d, qd_d)
        terms, w = law(w, q, qd, q_d, qd_d, qdd_d)
        aux = (q_d, terms.r, terms.network, math.sqrt(w @ w))
        q_ref, qd_ref = (NAN, NAN) if h is None else (q_d, qd_d)
        t = slave_tick(terms.raw, m, q, qd, -d, aux, q_ref, qd_ref)
        torque = t.torque
        y, h = yield t
        q, qd = y, fd(qd, q, y, a.velocity_cutoff, c.dt)


SIDES: dict[str, tuple[Callable[[Plain], Side], Callable[[Plain], Side]]] = {
    "a2": (cdob_master, cdob_slave),
    "a3": (rbfnn_master, rbfnn_slave),
    "wave": (observed(wave_master, "master"), observed(wave_slave, "slave")),
    "tdpa": (observed(tdpa_master, "master"), observed(tdpa_slave, "slave")),
}


# --- the comparison --------------------------------------------------------------------------


@dataclass
class Diff:
    """The largest difference seen, and where."""

    abs: float = 0.0
    where: str = ""

    def check(self, what: str, rust: float, twin: float) -> None:
        r, t = float(rust), float(twin)
        if math.isnan(r) or math.isnan(t):
            assert math.isnan(r) and math.isnan(t), f"{what}: rust {r!r} vs twin {t!r}"
            return
        d = abs(r - t)
        if d > self.abs:
            self.abs, self.where = d, what
        assert d <= ATOL + RTOL * abs(r), f"{what}: rust {r!r} vs twin {t!r} (diff {d:.3e})"

    def packet(self, what: str, rust: Any, twin: dict[str, Any]) -> None:
        for k, v in twin.items():
            if k == "aux":
                for i, (a, b) in enumerate(zip(rust.aux, v, strict=True)):
                    self.check(f"{what}.aux[{i}]", a, b)
            else:
                self.check(f"{what}.{k}", getattr(rust, k), v)

    def outputs(self, what: str, rust: dict[str, float], twin: dict[str, float]) -> None:
        assert not set(twin) - set(rust), f"{what}: twin outputs not in Rust"
        for k, r in rust.items():
            self.check(f"{what}[{k!r}]", r, twin.get(k, NAN))


@dataclass(frozen=True)
class Run:
    """One drawn run."""

    seed: int
    ticks: int
    delay_fwd: tuple[int, int]  # ticks, inclusive bounds
    delay_fb: tuple[int, int]
    lossy: bool = False


class Link:
    """Packets in order: each arrives at its drawn delay, but not before the one sent before
    it, one a tick; some lost where ``loss > 0``."""

    def __init__(self, delay: tuple[int, int], loss: float, rng: random.Random) -> None:
        self.delay, self.loss, self.rng = delay, loss, rng
        self.queue: deque[tuple[int, Any]] = deque()
        self.last = 0

    def send(self, k: int, p: Any) -> None:
        self.last = max(self.last, k + self.rng.randint(*self.delay))
        if self.rng.random() >= self.loss:
            self.queue.append((self.last, p))

    def receive(self, k: int) -> Any:
        return self.queue.popleft()[1] if self.queue and self.queue[0][0] <= k else None


def quantise(x: float) -> float:
    return round(x / ENCODER) * ENCODER


# Non-default tables, to check every setting a law takes reaches it from the scenario.
TABLES: dict[str, dict[str, Any]] = {
    "a2": {"a2.g_c": 40.0, "a2.g_v": 150.0, "a2.j_f": 6e-3, "a2.gain_dimension": "torque"},
    "a3": {
        "a3.lambda_": 3.0,
        "a3.gamma": 40.0,
        "a3.kappa": 0.2,
        "a3.width": 0.6,
        "a3.admittance_damping": 0.02,
        "a3.reference_cutoff": 150.0,
    },
    "wave": {
        "wave.rate_window": 4,
        "wave.filter_cutoff": 0.0,
        "wave.energy_limit": False,
        "wave.observer.bandwidth": 60.0,
        "wave.b": 0.2,
    },
    "tdpa": {"tdpa.drift_gain": 3.0, "tdpa.observer.eps": 2e-3, "tdpa.observer.bandwidth": 50.0},
}
OFF: dict[str, dict[str, Any]] = {
    "a2": {"a2.cdob": False},
    "a3": {"a3.g_d": 0.0, "a3.d_d": 0.0},
    "wave": {"wave.rate_window": 0, "wave.drift_gain": 0.0},
    "tdpa": {"tdpa.passivity_control": False},
}
VARIANTS = ["paper_tuned", "non_default_common", "no_torque_limit", "non_default_table", "off"]


def scenario_for(controller: str, variant: str) -> Scenario:
    # The readings here are synthetic (they do not follow the torques), fast enough for the
    # soft limits to stop a side: those are not twinned (control/limits.rs), so they are
    # kept out of the comparison with a working range far beyond the motion.
    s = scenarios.paper_tuned().replace(
        controller=controller, **{"safety.q_range": 1e3, "safety.q_limit": 999.0}
    )
    if variant == "non_default_common":
        # Torque limits low enough that every baseline saturates on both sides.
        return s.replace(
            **{
                "dt": 5e-4,
                "gains.k_p": 0.7,
                "gains.k_v": 4.0,
                "gains.k_f": 0.9,
                "ieaob_m.x0": [0.0, 0.0, 6e-3, -1.1e-3, 1.3e-3, 0.0],
                "ieaob_s.x0": [0.0, 0.0, 3.5e-3, -0.9e-3, 0.6e-3, 0.0],
                "master_device.torque_limit": 0.12,
                "slave_device.torque_limit": 0.15,
            }
        )
    if variant == "no_torque_limit":
        # A3's printed model (G_d cos q = 19.6 N·m) saturates the 0.5 N·m limit, so only
        # this shows its raw law in the torque. The readings do not respond to the torque,
        # so A3's admittance (driven by T̂_h ≈ −T) runs away within about 170 ticks.
        return s.replace(
            **{"master_device.torque_limit": math.inf, "slave_device.torque_limit": math.inf}
        )
    if variant == "non_default_table":
        return s.replace(**TABLES[controller])
    if variant == "off":
        return s.replace(**OFF[controller])
    return s


def run_pair(controller: str, variant: str, run: Run) -> tuple[Diff, float]:
    """Run the Rust pair and the twins; return the differences and the largest |T̂_e|."""
    s = scenario_for(controller, variant)
    c = plain(s)
    rust = (teleop_asp.Master(s), teleop_asp.Slave(s))
    twins = tuple(make(c) for make in SIDES[controller])
    for t in twins:
        next(t)
    rng = random.Random(run.seed)
    loss = 0.1 if run.lossy else 0.0
    links = (Link(run.delay_fb, loss, rng), Link(run.delay_fwd, loss, rng))  # into m, s
    held: list[Any] = [None, None]
    impulse = 0.0  # the twin slave's ∫T_s dt before this tick
    amp, freq = rng.uniform(0.2, 0.4), rng.uniform(0.8, 2.0) * (1e-3 / s.dt)
    lag = rng.uniform(0.01, 0.05)
    diff = Diff()
    t_e_max = 0.0
    for k in range(run.ticks):
        t = k * s.dt
        x_m = amp * math.sin(2 * math.pi * freq * t) + 0.05
        x_s = amp * math.sin(2 * math.pi * freq * (t - lag)) + 0.05
        if x_s > s.wall.position:  # pressed into a stiff wall: the reading barely passes it
            x_s = s.wall.position + 0.05 * (x_s - s.wall.position)
        for side, y in enumerate((quantise(x_m), quantise(x_s))):
            p = links[side].receive(k)
            held[side] = held[side] if p is None else p
            twin = twins[side].send((y, held[side]))
            what = f"tick {k} {('master', 'slave')[side]}"
            try:
                torque, sent = rust[side].step(y, p)
            except NumericalError:
                assert not math.isfinite(twin.raw), f"{what}: Rust refused {twin.raw!r}"
                return diff, t_e_max
            assert math.isfinite(twin.raw), f"{what}: Rust took {torque!r}"
            assert rust[side].counters()["packets_rejected"] == 0, what
            diff.check(f"{what} torque", torque, twin.torque)
            if side == 1:
                twin.packet["impulse"] = impulse
                impulse += twin.torque * s.dt
                t_e_max = max(t_e_max, abs(sent.t_e))
            diff.packet(f"{what} packet", sent, twin.packet)
            diff.outputs(f"{what} outputs", rust[side].outputs(), twin.outputs)
            links[1 - side].send(k, sent)
    return diff, t_e_max


runs = st.builds(
    Run,
    seed=st.integers(0, 2**32 - 1),
    ticks=st.integers(300, 600),
    delay_fwd=st.tuples(st.integers(1, 20), st.integers(0, 60)).map(lambda d: (d[0], d[0] + d[1])),
    delay_fb=st.tuples(st.integers(1, 20), st.integers(0, 60)).map(lambda d: (d[0], d[0] + d[1])),
    lossy=st.booleans(),
)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("controller", list(SIDES))
@settings(max_examples=4)
@given(run=runs)
def test_binding_matches_the_twin(controller: str, variant: str, run: Run) -> None:
    with np.errstate(over="ignore", invalid="ignore"):  # A3's runaway without a limit
        _, t_e_max = run_pair(controller, variant, run)
    # The wall stretch made the environment-torque estimate work.
    assert t_e_max > 1e-4


@pytest.mark.parametrize("controller", list(SIDES))
def test_fixed_seed_runs_match_with_a_fixed_delay(controller: str) -> None:
    for variant in VARIANTS:
        run = Run(seed=7, ticks=800, delay_fwd=(40, 40), delay_fb=(40, 40))
        with np.errstate(over="ignore", invalid="ignore"):
            _, t_e_max = run_pair(controller, variant, run)
        assert t_e_max > 1e-4


def test_the_binding_builds_the_baselines_without_an_ieaob() -> None:
    for controller in SIDES:
        s = scenario_for(controller, "paper_tuned")
        assert teleop_asp.Master(s).x is None
        assert teleop_asp.Slave(s).x is None
