"""The comparison controllers through the binding (``teleop_asp.Master`` / ``Slave`` with
``controller`` ``"a2"``, ``"a3"``, ``"wave"``, ``"tdpa"``) against their NumPy twins in
``teleop_asp.reference.baselines``.

The twins are built with the baseline's ``paper()`` settings and a ``Common`` made as
``sim::scenarios::with_baseline`` makes it from the scenario (``dt``, the gains, the
observers' ``x0[2:5]`` or the Phantom defaults, the devices' torque limits). A short run
(300–800 ticks) of the Rust pair in closed loop: quantised encoder readings of a smooth
motion, a few NaN readings (sometimes the very first), the slave's reading pressed beyond
a wall for a stretch (so that the environment-torque estimates are non-zero), and packets
carried with random per-packet delays (so they arrive late, out of order or stale). In
some runs a link corrupts packets now and then (a payload value made ±1e12, 2e6 or −5:
beyond ``PACKET_MAX``, or ``IMPULSE_MAX``, the packet is dropped and counted, else taken as
it is; the binding refuses NaN and ±∞ at construction) and the encoder reads a value
beyond ``PACKET_MAX`` (a missing reading). The twins get exactly the inputs the Rust
controllers get (the Rust packets converted to the twin's dataclasses, ``aux``, the echo
and ``link_up`` included); after every tick the torque, every field of the packet sent and
every entry of ``outputs()`` must agree to ``rtol = 1e-9``, ``atol = 1e-12`` (an entry NaN
on one side must be NaN on the other; the entries a twin does not fill, ``safe`` among
them, are NaN in Rust), and the packets dropped (``counters()["packets_rejected"]``,
the twin's ``rejected``) exactly.
"""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import teleop_asp
from teleop_asp import Scenario, TeleopError, scenarios
from teleop_asp.reference.baselines import cdob, rbfnn, tdpa, wave

RTOL = 1e-9
ATOL = 1e-12
ENCODER = 4.2e-4
X0_MASTER = (0.0, 0.0, 5e-3, -1.5e-3, 1e-3, 0.0)
X0_SLAVE = (0.0, 0.0, 4e-3, -1.2e-3, 0.8e-3, 0.0)


@dataclass(frozen=True)
class Twin:
    """How to build one baseline's twin."""

    module: ModuleType  # the module holding Common, Echo and the packets
    master: Callable[..., Any]
    slave: Callable[..., Any]
    settings: Any


TWINS: dict[str, Twin] = {
    "a2": Twin(cdob, cdob.CdobMaster, cdob.CdobSlave, cdob.CdobSettings.paper()),
    "a3": Twin(rbfnn, rbfnn.RbfnnMaster, rbfnn.RbfnnSlave, rbfnn.RbfnnSettings.paper()),
    "wave": Twin(wave, wave.WaveMaster, wave.WaveSlave, wave.WaveSettings.paper()),
    "tdpa": Twin(wave, tdpa.TdpaMaster, tdpa.TdpaSlave, tdpa.TdpaSettings.paper()),
}


def common_of(s: Scenario, module: ModuleType) -> Any:
    """The twin ``Common`` of ``with_baseline``: dt, gains, x0[2:5], torque limits."""
    m = X0_MASTER if s.ieaob_m.x0 is None else tuple(s.ieaob_m.x0)
    v = X0_SLAVE if s.ieaob_s.x0 is None else tuple(s.ieaob_s.x0)
    gains_cls = type(module.Common().gains)
    return module.Common(
        dt=s.dt,
        gains=gains_cls(k_p=s.gains.k_p, k_v=s.gains.k_v, k_f=s.gains.k_f),
        master_inertia=m[2],
        master_vv=m[3],
        master_vc=m[4],
        slave_inertia=v[2],
        slave_vv=v[3],
        slave_vc=v[4],
        master_torque_limit=s.master_device.torque_limit,
        slave_torque_limit=s.slave_device.torque_limit,
    )


# --- conversions and comparisons ----------------------------------------------------------


def to_twin_forward(p: teleop_asp.ForwardPacket, module: ModuleType) -> Any:
    return module.ForwardPacket(
        seq=p.seq, sent=p.sent, q=p.q, qd=p.qd, aux=tuple(p.aux), link_up=p.link_up
    )


def to_twin_feedback(p: teleop_asp.FeedbackPacket, module: ModuleType) -> Any:
    echo = None
    if p.echo_seq is not None:
        assert p.echo_sent is not None
        assert p.echo_q is not None
        echo = module.Echo(seq=p.echo_seq, sent=p.echo_sent, q=p.echo_q)
    return module.FeedbackPacket(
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


# What a corrupting link makes of a value (finite: the binding refuses NaN and ±∞).
CORRUPTIONS = (1e12, -1e12, 2e6, -5.0)


def corrupted(p: Any, rng: random.Random) -> Any:
    """The binding's packet ``p`` with one payload value damaged (header intact)."""
    v = rng.choice(CORRUPTIONS)
    forward = isinstance(p, teleop_asp.ForwardPacket)
    names = ["q", "qd", "aux"] if forward else ["q", "qd", "t_e", "torque", "impulse", "aux"]
    if not forward and p.echo_seq is not None:
        names.append("echo_q")
    name = rng.choice(names)
    aux = list(p.aux)
    if name == "aux":
        aux[rng.randrange(4)] = v
    if forward:
        f = {"q": p.q, "qd": p.qd, name: v}
        return teleop_asp.ForwardPacket(p.seq, p.sent, f["q"], f["qd"], aux=aux)
    f = {k: getattr(p, k) for k in ("q", "qd", "t_e", "torque", "impulse", "echo_q")}
    f[name] = v
    return teleop_asp.FeedbackPacket(
        p.seq,
        p.sent,
        f["q"],
        f["qd"],
        f["t_e"],
        f["torque"],
        f["impulse"],
        p.echo_seq,
        p.echo_sent,
        f["echo_q"],
        aux=aux,
    )


def forward_fields(p: Any) -> dict[str, Any]:
    return {
        "seq": p.seq,
        "sent": p.sent,
        "q": p.q,
        "qd": p.qd,
        "aux": tuple(p.aux),
        "link_up": p.link_up,
    }


def feedback_fields(p: Any) -> dict[str, Any]:
    if isinstance(p, teleop_asp.FeedbackPacket):
        echo = (p.echo_seq, p.echo_sent, p.echo_q)
    else:
        echo = (None, None, None) if p.echo is None else (p.echo.seq, p.echo.sent, p.echo.q)
    return {
        "seq": p.seq,
        "sent": p.sent,
        "q": p.q,
        "qd": p.qd,
        "t_e": p.t_e,
        "torque": p.torque,
        "impulse": p.impulse,
        "echo_seq": echo[0],
        "echo_sent": echo[1],
        "echo_q": echo[2],
        "aux": tuple(p.aux),
        "link_up": p.link_up,
    }


def twin_outputs(ctrl: Any) -> dict[str, float]:
    """The twin's outputs as a dict (``outputs()`` where it has one, else ``.out``)."""
    out = ctrl.outputs() if hasattr(ctrl, "outputs") else ctrl.out
    if dataclasses.is_dataclass(out):
        return dataclasses.asdict(out)  # type: ignore[arg-type]
    return dict(out)


class Diff:
    """The largest differences seen, and the first disagreement."""

    def __init__(self) -> None:
        self.abs = 0.0
        self.rel = 0.0
        self.where = ""

    def check(self, what: str, rust: Any, twin: Any) -> None:
        if rust is None or twin is None or isinstance(rust, int) or isinstance(twin, int):
            # (bool is an int: link_up is compared exactly too)
            assert rust == twin, f"{what}: rust {rust!r} != twin {twin!r}"
            return
        r, t = float(rust), float(twin)
        if math.isnan(r) or math.isnan(t):
            assert math.isnan(r) and math.isnan(t), f"{what}: rust {r!r} vs twin {t!r}"
            return
        d = abs(r - t)
        if d > self.abs:
            self.abs = d
            self.where = what
        if d > 0.0:
            self.rel = max(self.rel, d / max(abs(r), abs(t)))
        assert d <= ATOL + RTOL * abs(r), f"{what}: rust {r!r} vs twin {t!r} (diff {d:.3e})"

    def fields(self, what: str, rust: dict[str, Any], twin: dict[str, Any]) -> None:
        assert rust.keys() == twin.keys(), what
        for k, r in rust.items():
            if k == "aux":
                assert len(r) == len(twin[k]) == 4, f"{what}.aux"
                for i, (a, b) in enumerate(zip(r, twin[k], strict=True)):
                    self.check(f"{what}.aux[{i}]", a, b)
            else:
                self.check(f"{what}.{k}", r, twin[k])

    def outputs(self, what: str, rust: dict[str, float], twin: dict[str, float]) -> None:
        extra = set(twin) - set(rust)
        assert not extra, f"{what}: twin outputs not in Rust: {extra}"
        for k, r in rust.items():
            self.check(f"{what}[{k!r}]", r, twin.get(k, math.nan))


# --- the run ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """One drawn run."""

    seed: int
    ticks: int
    delay_fwd: tuple[int, int]  # ticks, inclusive bounds
    delay_fb: tuple[int, int]
    nan_first: bool
    corrupt: bool = False


def quantise(x: float) -> float:
    return round(x / ENCODER) * ENCODER


def scenario_for(controller: str, variant: int) -> Scenario:
    # The readings here are synthetic (they do not follow the torques), fast enough for the
    # soft limits to stop a side: those are not twinned (control/limits.rs), so they are
    # kept out of the comparison with a working range far beyond the motion.
    s = scenarios.paper_tuned().replace(
        controller=controller, **{"safety.q_range": 1e3, "safety.q_limit": 999.0}
    )
    if variant == 1:
        # Not the defaults, to check every field of Common is taken from the scenario
        # (torque limits low enough that every baseline saturates on both sides).
        s = s.replace(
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
    elif variant == 2:
        # No torque limit: A3's printed model (G_d cos q = 19.6 N·m) saturates the 0.5 N·m
        # one, so only this shows its raw law in the torque. The readings do not respond
        # to the torque, so A3's admittance (driven by T̂_h ≈ −T) runs away within about
        # 170 ticks and both sides raise NumericalError at the same step (see _both).
        s = s.replace(
            **{"master_device.torque_limit": math.inf, "slave_device.torque_limit": math.inf}
        )
    return s


def run_pair(controller: str, variant: int, run: Run) -> tuple[Diff, float]:
    """Run the Rust pair and the twins; return the differences and the largest |T̂_e|."""
    s = scenario_for(controller, variant)
    twin = TWINS[controller]
    common = common_of(s, twin.module)
    rm, rs = teleop_asp.Master(s), teleop_asp.Slave(s)
    tm, ts = twin.master(twin.settings, common), twin.slave(twin.settings, common)
    rng = random.Random(run.seed)
    dt = s.dt
    wall = s.wall.position
    amp = rng.uniform(0.2, 0.4)
    freq = rng.uniform(0.8, 2.0) * (1e-3 / dt)  # cycles over about the same ticks
    lag = rng.uniform(0.01, 0.05)
    nan_m = set(rng.sample(range(run.ticks), 5))
    nan_s = set(rng.sample(range(run.ticks), 5))
    if run.nan_first:
        nan_m.add(0)
        nan_s.add(0)
    # Readings beyond PACKET_MAX: as missing as a NaN one.
    huge_m = set(rng.sample(range(run.ticks), 3)) if run.corrupt else set()
    huge_s = set(rng.sample(range(run.ticks), 3)) if run.corrupt else set()
    fwd: list[tuple[int, int, teleop_asp.ForwardPacket]] = []  # (arrival, order, packet)
    fb: list[tuple[int, int, teleop_asp.FeedbackPacket]] = []
    diff = Diff()
    t_e_max = 0.0
    for k in range(run.ticks):
        t = k * dt
        x_m = amp * math.sin(2 * math.pi * freq * t) + 0.05
        x_s = amp * math.sin(2 * math.pi * freq * (t - lag)) + 0.05
        if x_s > wall:  # pressed into a stiff wall: the reading barely goes past it
            x_s = wall + 0.05 * (x_s - wall)
        y_m = math.nan if k in nan_m else 1e7 if k in huge_m else quantise(x_m)
        y_s = math.nan if k in nan_s else -1e7 if k in huge_s else quantise(x_s)

        # One packet per tick and direction: the earliest due (so late ones come stale).
        p_fb = _pop_due(fb, k)
        p_fwd = _pop_due(fwd, k)
        if run.corrupt:
            if p_fb is not None and rng.random() < 0.05:
                p_fb = corrupted(p_fb, rng)
            if p_fwd is not None and rng.random() < 0.05:
                p_fwd = corrupted(p_fwd, rng)

        p_fb_twin = None if p_fb is None else to_twin_feedback(p_fb, twin.module)
        stepped = _both(rm, tm, y_m, p_fb, p_fb_twin)
        if stepped is None:
            break
        (tq_rm, out_rm), (tq_tm, out_tm) = stepped
        diff.check(f"tick {k} master torque", tq_rm, tq_tm)
        diff.fields(f"tick {k} forward", forward_fields(out_rm), forward_fields(out_tm))
        diff.outputs(f"tick {k} master outputs", rm.outputs(), twin_outputs(tm))
        diff.check(f"tick {k} master rejected", rm.counters()["packets_rejected"], tm.rejected)

        p_fwd_twin = None if p_fwd is None else to_twin_forward(p_fwd, twin.module)
        stepped = _both(rs, ts, y_s, p_fwd, p_fwd_twin)
        if stepped is None:
            break
        (tq_rs, out_rs), (tq_ts, out_ts) = stepped
        diff.check(f"tick {k} slave torque", tq_rs, tq_ts)
        diff.fields(f"tick {k} feedback", feedback_fields(out_rs), feedback_fields(out_ts))
        diff.outputs(f"tick {k} slave outputs", rs.outputs(), twin_outputs(ts))
        diff.check(f"tick {k} slave rejected", rs.counters()["packets_rejected"], ts.rejected)
        t_e_max = max(t_e_max, abs(out_rs.t_e))

        fwd.append((k + rng.randint(*run.delay_fwd), k, out_rm))
        fb.append((k + rng.randint(*run.delay_fb), k, out_rs))
    return diff, t_e_max


def _both(rust: Any, twin: Any, y: float, p_rust: Any, p_twin: Any) -> Any:
    """Both sides' ``step`` results, or ``None`` if both refused with the same error (as
    A3 does without a torque limit, once its open-loop admittance has run away)."""
    try:
        r = rust.step(y, p_rust)
    except TeleopError as e:
        with pytest.raises(type(e)):
            twin.step(y, p_twin)
        return None
    return r, twin.step(y, p_twin)


def _pop_due(queue: list[tuple[int, int, Any]], k: int) -> Any:
    due = [item for item in queue if item[0] <= k]
    if not due:
        return None
    first = min(due, key=lambda item: (item[0], item[1]))
    queue.remove(first)
    return first[2]


runs = st.builds(
    Run,
    seed=st.integers(0, 2**32 - 1),
    ticks=st.integers(300, 600),
    delay_fwd=st.tuples(st.integers(1, 20), st.integers(0, 60)).map(lambda d: (d[0], d[0] + d[1])),
    delay_fb=st.tuples(st.integers(1, 20), st.integers(0, 60)).map(lambda d: (d[0], d[0] + d[1])),
    nan_first=st.booleans(),
    corrupt=st.booleans(),
)


@pytest.mark.parametrize(
    "variant", [0, 1, 2], ids=["paper_tuned", "non_default_common", "no_torque_limit"]
)
@pytest.mark.parametrize("controller", list(TWINS))
@settings(max_examples=4)
@given(run=runs)
def test_binding_matches_the_twin(controller: str, variant: int, run: Run) -> None:
    _, t_e_max = run_pair(controller, variant, run)
    # The wall stretch made the environment-torque estimate work.
    assert t_e_max > 1e-4


@pytest.mark.parametrize("controller", list(TWINS))
def test_fixed_seed_runs_match_with_a_fixed_delay(controller: str) -> None:
    for variant in (0, 1, 2):
        run = Run(seed=7, ticks=800, delay_fwd=(40, 40), delay_fb=(40, 40), nan_first=False)
        _, t_e_max = run_pair(controller, variant, run)
        assert t_e_max > 1e-4


def test_the_binding_builds_the_baselines_without_an_ieaob() -> None:
    for controller in TWINS:
        s = scenario_for(controller, 0)
        assert teleop_asp.Master(s).x is None
        assert teleop_asp.Slave(s).x is None
