"""The analyses a reviewer of a teleoperation benchmark asks for beyond two RMSEs
(docs/analysis.md): the energy audit of a run and of every controller on the paper's active
plant and on a damped one; transparency in frequency (the impedance the operator feels
against the environment's); the Z-width (the walls rendered stably, for a light and a firm
grasp and hands off); delay laws beside the paper's (correlated, heavy-tailed, a transport
delay) and operators that differ per seed. ``teleop-asp analyse`` runs them.

The energy audit (:func:`energy`) integrates the power the operator and the environment put
into the teleoperator, ``T_h q̇_m − T_e q̇_s`` (DESIGN §2: ``T_e ≥ 0`` when the wall pushes
back on the slave, so ``−T_e q̇_s`` is the power the wall delivers). Started at rest, a
passive teleoperator never gives back more than it received: the running integral never
falls below zero. The paper's devices have a negative viscous friction
(``v_v = −1.5·10⁻³``, an active joint), so a run on them may fail that test whatever the
controller does; the audit says how much.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._stats import clopper_pearson
from .compare import held_through
from .errors import InputError, known
from .metrics import FloatArray
from .scenario import Scenario

__all__ = [
    "CONDITIONS",
    "DAMPED_PLANT",
    "DELAY_LAWS",
    "GRASPS",
    "OPERATOR_RANGES",
    "PASSIVITY_TOLERANCE",
    "PLANTS",
    "SEGMENT",
    "SETTLE",
    "ZWIDTH_B_E",
    "ZWIDTH_K_E",
    "conditions_audit",
    "conditions_paired",
    "conditions_table",
    "energy",
    "energy_audit",
    "energy_table",
    "impedance",
    "multisine",
    "transparency",
    "transparency_audit",
    "transparency_table",
    "varied_operator",
    "with_delay",
    "zwidth",
    "zwidth_audit",
    "zwidth_boundaries",
    "zwidth_table",
]  # fmt: skip

#: An energy this far below zero (J) still counts as passive: the integral's rounding and
#: the trapezoidal rule's error on a damped motion are far below it, the energies of the
#: paper's experiment (0.1 N·m over 0.4 rad: 40 mJ) far above.
PASSIVITY_TOLERANCE = 1e-6

_COLUMNS = ("t_h", "q_m", "t_e", "q_s")


def _column(run: Any, name: str) -> FloatArray:
    try:
        a = np.asarray(run[name], dtype=np.float64)
    except (KeyError, IndexError, TypeError) as exc:
        raise InputError(f"the energy audit needs the column {name!r}", field=name) from exc
    if a.ndim != 1:
        raise InputError(f"column {name!r} must be one-dimensional, got shape {a.shape}",
                         field=name)  # fmt: skip
    return a


def energy(run: Any) -> dict[str, Any]:
    """The energy the operator and the environment deliver to the teleoperator.

    Each tick's work is the trapezoidal rule on the positions the run recorded,
    ``½(T_k + T_{k+1})(q_{k+1} − q_k)``: exact for a spring (a wall's or a grasp's), so a
    stored energy shows as stored, not as a rounding artefact.

    Parameters
    ----------
    run : Run or mapping of str to array
        A :class:`teleop_asp.Run`, or any mapping with the columns ``t_h``, ``q_m``,
        ``t_e``, ``q_s`` (N·m, rad), each of shape ``(n,)``.

    Returns
    -------
    dict
        ``delivered``: ``(n,)`` the energy delivered from the start to each tick, J
        (``delivered[0] = 0``); ``operator`` and ``environment``: ``(n,)`` its two parts,
        ``∫ T_h dq_m`` and ``−∫ T_e dq_s``; ``min``: the smallest of ``delivered``, J
        (the most the teleoperator gave back beyond what it received); ``passive``:
        whether ``min >= -PASSIVITY_TOLERANCE``.

    Raises
    ------
    InputError
        For a missing column, columns of different lengths, or a value that is not finite.
    """
    cols = {name: _column(run, name) for name in _COLUMNS}
    n = {a.size for a in cols.values()}
    if len(n) != 1:
        sizes = ", ".join(str(a.size) for a in cols.values())
        raise InputError(f"the columns {', '.join(_COLUMNS)} differ in length: {sizes}",
                         field="run")  # fmt: skip
    for name, a in cols.items():
        if not np.all(np.isfinite(a)):
            raise InputError(f"column {name!r} holds a value that is not finite", field=name)
    operator = _work(cols["t_h"], cols["q_m"])
    environment = -_work(cols["t_e"], cols["q_s"])
    delivered = operator + environment
    low = float(delivered.min()) if delivered.size else 0.0
    return {
        "delivered": delivered,
        "operator": operator,
        "environment": environment,
        "min": low,
        "passive": bool(low >= -PASSIVITY_TOLERANCE),
    }


def _work(torque: FloatArray, q: FloatArray) -> FloatArray:
    """``∫ torque dq`` at each tick, by the trapezoidal rule, starting at 0."""
    out = np.zeros_like(q)
    if q.size > 1:
        out[1:] = np.cumsum(0.5 * (torque[1:] + torque[:-1]) * np.diff(q))
    return out


#: The damped plant of the audit: both joints with the printed viscous friction's size and
#: a passive sign, and the observers' initial models with it (the master's exact, the
#: slave's and the VIM's 20 % low, as section IV.A sets them on the printed plant).
DAMPED_PLANT: dict[str, Any] = {
    "master_device.v_v": 1.5e-3,
    "slave_device.v_v": 1.5e-3,
    "ieaob_m.x0": [0.0, 0.0, 5.0e-3, 1.5e-3, 1.0e-3, 0.0],
    "ieaob_s.x0": [0.0, 0.0, 4.0e-3, 1.2e-3, 0.8e-3, 0.0],
    "ieaob_v.x0": [0.0, 0.0, 4.0e-3, 1.2e-3, 0.8e-3, 0.0],
}
#: The plants the audit runs on: the paper's (``v_v = −1.5·10⁻³``, active) and the damped.
PLANTS: dict[str, dict[str, Any]] = {"printed": {}, "damped": DAMPED_PLANT}


def energy_audit(
    controllers: Sequence[str] | None = None,
    seeds: Iterable[int] | None = None,
    *,
    base: Scenario | None = None,
    plants: Sequence[str] = tuple(PLANTS),
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """The energy audit of every controller, printed and tuned, on each plant.

    Parameters
    ----------
    controllers, seeds, base, threads
        As :func:`teleop_asp.pareto.pareto` (by default every controller, the held-out
        seeds, ``paper_tuned``'s plant, world and network).
    plants : sequence of str, optional
        Keys of :data:`PLANTS`.

    Returns
    -------
    list of dict
        One per controller, settings (as :func:`teleop_asp.pareto.settings_of`), plant and
        seed: ``controller``, ``settings``, ``plant``, ``seed``, ``min`` and ``final`` (J),
        ``passive``, ``stable`` and ``admissible`` (0 or 1).
    """
    from . import scenarios, tuning
    from .batch import map_runs
    from .benchmark import HELD_OUT
    from .pareto import settings_of

    base = base or scenarios.paper_tuned()
    seeds = [int(s) for s in (HELD_OUT if seeds is None else seeds)]
    if not seeds:
        raise InputError("the energy audit needs at least one seed", field="seeds")
    for plant in plants:
        if plant not in PLANTS:
            raise InputError(f"unknown plant {plant!r}; known: {', '.join(PLANTS)}",
                             field="plants")  # fmt: skip
    plan = [(c, which, plant, s.replace(**PLANTS[plant]))
            for c, which, s in settings_of(base, list(controllers or tuning.SPACES))
            for plant in plants]  # fmt: skip
    batch = [s.replace(seed=seed) for *_, s in plan for seed in seeds]
    keys = [(c, which, plant, seed) for c, which, plant, _ in plan for seed in seeds]

    def audit(r: Any) -> dict[str, float]:
        e, m = energy(r), r.metrics()
        return {"min": e["min"], "final": float(e["delivered"][-1]),
                "passive": float(e["passive"]), "stable": float(m["stable"]),
                "admissible": float(m["admissible"])}  # fmt: skip

    return [{"controller": c, "settings": which, "plant": plant, "seed": seed, **a}
            for (c, which, plant, seed), a in zip(keys, map_runs(audit, batch, threads),
                                                  strict=True)]  # fmt: skip


def _groups(rows: Sequence[dict[str, Any]], third: str) -> dict[tuple[str, ...], list[Any]]:
    """The rows by controller, settings and ``third``, in the order they first appear."""
    out: dict[tuple[str, ...], list[Any]] = {}
    for r in rows:
        out.setdefault((r["controller"], r["settings"], r[third]), []).append(r)
    return out


def energy_table(rows: Sequence[dict[str, Any]]) -> str:
    """The audit's Markdown table: per controller, settings and plant, the seeds on which
    the teleoperator stayed passive (with the Clopper–Pearson 95 % interval of that
    fraction), the median and worst of the energy it gave back beyond what it received
    (``−min``, mJ), and the seeds stable.

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`energy_audit`.

    Returns
    -------
    str
    """
    lines = [
        "| controller | settings | plant | passive [95 % interval] | energy given back, "
        "median (worst) (mJ) | stable |",
        "|---|---|---|---:|---:|---:|",
    ]
    for key, mine in _groups(rows, "plant").items():
        k, n = sum(int(r["passive"]) for r in mine), len(mine)
        _, lo, hi = clopper_pearson(k, n)
        back = np.maximum(-np.array([float(r["min"]) for r in mine]), 0.0) * 1e3
        stable = sum(int(r["stable"]) for r in mine)
        lines.append(f"| {' | '.join(key)} | {k}/{n} [{lo:.2f}, {hi:.2f}] | "
                     f"{np.median(back):.3g} ({back.max():.3g}) | {stable}/{n} |")  # fmt: skip
    return "\n".join(lines)


# --- transparency in frequency ----------------------------------------------------------

#: Length of one Welch segment of the transparency estimate, s: its inverse (0.05 Hz) is
#: the frequency grid every excited line sits on.
SEGMENT = 20.0


def multisine(
    duration: float,
    dt: float,
    band: tuple[float, float] = (0.1, 10.0),
    lines: int = 24,
    peak: float = 0.04,
    resolution: float = 1.0 / SEGMENT,
) -> tuple[FloatArray, FloatArray]:
    """A periodic multisine of log-spaced lines over ``band``, each on the grid
    ``resolution`` (so that a segment of ``1/resolution`` s holds whole periods of every
    line and needs no window), of equal amplitude, its crest factor lowered by clipping
    (Schroeder's phases to start, then 200 rounds of clipping the peaks at 80 % and
    restoring the lines' amplitudes), and scaled to the peak ``peak``.

    Parameters
    ----------
    duration, dt : float
        The samples ``t = 0, dt, ...`` below ``duration``, s.
    band : (float, float), optional
        Lowest and highest line, Hz.
    lines : int, optional
        Lines asked for (fewer where two land on one grid point).
    peak : float, optional
        The largest ``|x|``, rad.
    resolution : float, optional
        The frequency grid, Hz; its inverse is the signal's period.

    Returns
    -------
    freq : ndarray, shape (k,)
        The lines, Hz.
    x : ndarray, shape (n,)
        The signal.
    """
    lo, hi = band
    if not (0 < lo < hi < 0.5 / dt) or lines < 1 or not peak > 0 or not resolution > 0:
        raise InputError(f"a multisine needs 0 < low < high < Nyquist, lines >= 1 and a "
                         f"positive peak; got band {band}, {lines} lines, peak {peak}",
                         field="band")  # fmt: skip
    k = np.unique(np.round(np.geomspace(lo, hi, lines) / resolution)).astype(np.int64)
    k = k[k > 0]
    n = len(k)
    period = round(1.0 / (resolution * dt))  # samples in one period
    spectrum = np.zeros(period // 2 + 1, dtype=np.complex128)
    # Schroeder (1970): phi_k = -pi k (k - 1) / n for lines of equal power
    spectrum[k] = np.exp(-1j * np.pi * np.arange(1, n + 1) * np.arange(n) / n)
    x = np.fft.irfft(spectrum, period)
    for _ in range(200):
        top = 0.8 * np.abs(x).max()
        phase = np.angle(np.fft.rfft(np.clip(x, -top, top))[k])
        spectrum[k] = np.exp(1j * phase)
        x = np.fft.irfft(spectrum, period)
    reps = int(np.ceil(round(duration / dt) / period))
    x = np.tile(x, reps)[: round(duration / dt)]
    freq = np.asarray(k * resolution, dtype=np.float64)
    return freq, np.asarray(x * (peak / float(np.abs(x).max())), dtype=np.float64)


def impedance(
    velocity: FloatArray, force: FloatArray, dt: float, freq: FloatArray,
    segment: float = SEGMENT,
) -> tuple[NDArray[np.complex128], FloatArray]:  # fmt: skip
    """The impedance ``F/v`` at the lines ``freq`` by the ratio of cross-spectra (the H1
    estimate ``S_vF / S_vv``, Welch's average over segments of ``segment`` s, half
    overlapping) and the coherence of ``v`` and ``F`` there. The segments are not
    windowed: the excitation is periodic in ``segment`` (:func:`multisine`), so each line
    falls on a bin with no leakage.

    Parameters
    ----------
    velocity, force : ndarray, shape (n,) or (m, n)
        One record, or ``m`` records whose spectra are averaged (seeds), rad/s and N·m.
    dt : float
        Sample period, s.
    freq : ndarray, shape (k,)
        Where to read it, Hz (on the grid ``1/segment``).
    segment : float, optional
        Welch segment, s.

    Returns
    -------
    z : ndarray of complex, shape (k,)
        N·m·s/rad.
    coherence : ndarray, shape (k,)
        In [0, 1].
    """
    v = np.atleast_2d(np.asarray(velocity, dtype=np.float64))
    f = np.atleast_2d(np.asarray(force, dtype=np.float64))
    if v.shape != f.shape:
        raise InputError(f"velocity and force differ in shape: {v.shape}, {f.shape}",
                         field="force")  # fmt: skip
    m = round(segment / dt)
    if v.shape[1] < m:
        raise InputError(f"a record of {v.shape[1] * dt:.3g} s is shorter than one "
                         f"segment of {segment} s", field="velocity")  # fmt: skip
    starts = range(0, v.shape[1] - m + 1, m // 2)
    bins = np.round(np.asarray(freq) * m * dt).astype(np.int64)
    s_vv = np.zeros(len(bins))
    s_ff = np.zeros(len(bins))
    s_vf = np.zeros(len(bins), dtype=np.complex128)
    for rv, rf in zip(v, f, strict=True):
        for a in starts:
            fv = np.fft.rfft(rv[a : a + m] - rv[a : a + m].mean())[bins]
            ff = np.fft.rfft(rf[a : a + m] - rf[a : a + m].mean())[bins]
            s_vv += np.abs(fv) ** 2
            s_ff += np.abs(ff) ** 2
            s_vf += np.conj(fv) * ff
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(s_vv > 0, s_vf / s_vv, 0.0)
        coh = np.where(s_vv * s_ff > 0, np.abs(s_vf) ** 2 / (s_vv * s_ff), 0.0)
    return z.astype(np.complex128), np.clip(coh, 0.0, 1.0)


#: Where the transparency is read after the start: the ramp into the wall settles.
SETTLE = 4.0


def _band(freq: FloatArray, ok: NDArray[np.bool_]) -> tuple[float, float] | None:
    """The widest run of consecutive lines where ``ok`` holds: ``(low, high)`` Hz."""
    best: tuple[int, int] | None = None
    i = 0
    while i < len(ok):
        if ok[i]:
            j = i
            while j + 1 < len(ok) and ok[j + 1]:
                j += 1
            if best is None or j - i > best[1] - best[0]:
                best = (i, j)
            i = j + 1
        else:
            i += 1
    return None if best is None else (float(freq[best[0]]), float(freq[best[1]]))


def transparency(
    scenario: Scenario,
    seeds: Iterable[int] = range(5),
    band: tuple[float, float] = (0.1, 10.0),
    *,
    contact: bool = True,
    duration: float = 4.0 + 3 * SEGMENT,
    threads: int | None = None,
) -> dict[str, Any]:
    """The impedance the operator feels, against the environment's, in frequency.

    The operator's intent is a multisine (:func:`multisine`, 0.04 rad peak) about a push
    into the wall (``contact=True``: centred 0.1 rad past it, so the slave stays in
    contact) or about the start in free space (``contact=False``), reached by a 2 s
    ramp; after :data:`SETTLE` s the transmitted impedance ``Z_t = T_h / q̇_m``
    (:func:`impedance`, spectra averaged over the seeds) is read at the lines.

    Parameters
    ----------
    scenario : Scenario
        The controller and plant; its operator's intent and duration are replaced.
    seeds : iterable of int, optional
    band : (float, float), optional
        Hz.
    contact : bool, optional
        Against the wall, or in free space.
    duration : float, optional
        Of each run, s (at least ``SETTLE`` plus one segment).
    threads : int or None, optional

    Returns
    -------
    dict
        ``freq`` (Hz, shape (k,)), ``z_t``, ``z_e`` (complex, shape (k,)): the
        transmitted impedance and the environment's (``b_e + K_e/(jω)`` against the
        wall; in free space the bare master device's, ``jωM + v_v``, the least an
        operator can feel without the master cancelling its own dynamics), ``coherence``
        (shape (k,)), ``band_3db``: the widest run of lines with ``|Z_t/Z_e|`` within
        ±3 dB and coherence at least 0.9, ``(low, high)`` Hz, or ``None``; ``stable``:
        the seeds that stayed stable, of ``seeds``.
    """
    import dataclasses

    from . import Intent
    from .batch import runs

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise InputError("transparency needs at least one seed", field="seeds")
    dt = scenario.dt
    trace_dt = 5e-3
    freq, x = multisine(duration, trace_dt, band)
    t = np.arange(len(x)) * trace_dt
    centre = scenario.wall.position + 0.1 if contact else 0.0
    ramp = np.clip(t / 2.0, 0.0, 1.0)
    q_i = ramp * centre + np.where(t >= 2.0, x, 0.0) * ramp
    intent = Intent(kind="trace", positions=[float(v) for v in q_i], trace_dt=trace_dt)
    operator = dataclasses.replace(scenario.operator, intent=intent)
    s = scenario.replace(duration=duration, operator=operator)
    done = runs([s.replace(seed=seed) for seed in seeds], threads)
    a = round(SETTLE / dt)
    z_t, coh = impedance(np.array([r["qd_m"][a:] for r in done]),
                         np.array([r["t_h"][a:] for r in done]), dt, freq)  # fmt: skip
    w = 2.0 * np.pi * freq
    if contact:
        z_e = scenario.wall.b_e + scenario.wall.k_e / (1j * w)
    else:
        z_e = 1j * w * scenario.master_device.m + scenario.master_device.v_v
    ratio = np.abs(z_t / z_e)
    ok = (np.abs(20.0 * np.log10(np.maximum(ratio, 1e-300))) <= 3.0) & (coh >= 0.9)
    return {"freq": freq, "z_t": z_t, "z_e": np.asarray(z_e, dtype=np.complex128),
            "coherence": coh, "band_3db": _band(freq, ok),
            "stable": sum(bool(r.metrics()["stable"]) for r in done)}  # fmt: skip



# --- Z-width ---------------------------------------------------------------------------


def _refine(ks: list[float], bs: list[float], held: dict[tuple[float, float], bool]
            ) -> list[tuple[float, float]]:  # fmt: skip
    """The points between neighbours of the grid ``ks × bs`` whose verdicts differ: the
    geometric midpoint in ``K_e`` (and in ``b_e`` where both are positive, else the
    arithmetic one)."""
    def mid(a: float, b: float) -> float:
        return math.sqrt(a * b) if a > 0 and b > 0 else 0.5 * (a + b)

    out: list[tuple[float, float]] = []
    for i, k in enumerate(ks):
        for j, b in enumerate(bs):
            if i + 1 < len(ks) and held[(k, b)] != held[(ks[i + 1], b)]:
                out.append((mid(k, ks[i + 1]), b))
            if j + 1 < len(bs) and held[(k, b)] != held[(k, bs[j + 1])]:
                out.append((k, mid(b, bs[j + 1])))
    return list(dict.fromkeys(out))


def zwidth(
    scenario: Scenario,
    k_e: Sequence[float] = (0.25, 1.0, 4.0, 16.0, 64.0, 256.0),
    b_e: Sequence[float] = (0.0, 0.005, 0.05, 0.5),
    seeds: Iterable[int] = range(20),
    *,
    refine: bool = True,
    threads: int | None = None,
    evaluate: Any = None,
) -> list[dict[str, Any]]:
    """The stiffness–damping region of walls a controller renders stably (its Z-width).

    Every wall ``(K_e, b_e)`` of the grid runs on every seed; with ``refine``, the points
    between grid neighbours whose verdicts (stable on every seed or not) differ run too,
    so the boundary is located to half a grid step.

    Parameters
    ----------
    scenario : Scenario
        The controller, plant and operator; its wall's ``k_e`` and ``b_e`` are replaced.
    k_e, b_e : sequence of float
        The grid, N·m/rad and N·m·s/rad (``k_e > 0``, ``b_e >= 0``), ascending.
    seeds : iterable of int, optional
    refine : bool, optional
    threads : int or None, optional
    evaluate : callable or None, optional
        ``evaluate(k_e, b_e)`` giving the number of seeds stable, in place of running the
        scenario (for a known boundary; tests).

    Returns
    -------
    list of dict
        One per wall run, in the order run: ``k_e``, ``b_e``, ``stable`` (seeds stable),
        ``seeds``, ``stable_fraction``, ``lo``, ``hi`` (its Clopper–Pearson 95 %
        interval).
    """
    from .batch import score_runs

    seeds = [int(s) for s in seeds]
    ks, bs = [float(k) for k in k_e], [float(b) for b in b_e]
    if not seeds or not ks or not bs:
        raise InputError("the Z-width needs seeds and a grid", field="seeds")
    if any(not k > 0 for k in ks) or any(not b >= 0 for b in bs) or ks != sorted(ks) \
            or bs != sorted(bs):  # fmt: skip
        raise InputError("the grid must be ascending, k_e > 0, b_e >= 0", field="k_e")

    def run(points: list[tuple[float, float]]) -> list[int]:
        if evaluate is not None:
            return [int(evaluate(k, b)) for k, b in points]
        batch = [scenario.replace(seed=seed, **{"wall.k_e": k, "wall.b_e": b})
                 for k, b in points for seed in seeds]  # fmt: skip
        done = [bool(m["stable"]) for m in score_runs(batch, threads)]
        n = len(seeds)
        return [sum(done[i * n : (i + 1) * n]) for i in range(len(points))]

    grid = [(k, b) for k in ks for b in bs]
    counts = dict(zip(grid, run(grid), strict=True))
    if refine:
        extra = _refine(ks, bs, {p: c == len(seeds) for p, c in counts.items()})
        counts |= dict(zip(extra, run(extra), strict=True))
    out = []
    for (k, b), c in counts.items():
        frac, lo, hi = clopper_pearson(c, len(seeds))
        out.append({"k_e": k, "b_e": b, "stable": c, "seeds": len(seeds),
                    "stable_fraction": frac, "lo": lo, "hi": hi})  # fmt: skip
    return out


# --- operators that differ ---------------------------------------------------------------

#: The ranges a varied operator is drawn from, per seed: each waypoint position of the
#: intent scaled by one factor (amplitude), its times by another (timing: a faster or
#: slower operator), the grasp's stiffness and damping by a third, log-uniform (a light or a
#: firm hand). The paper's operator is the centre of each range.
OPERATOR_RANGES: dict[str, tuple[float, float]] = {
    "amplitude": (0.8, 1.2),
    "timing": (0.85, 1.15),
    "grasp": (0.5, 2.0),
}


def varied_operator(scenario: Scenario, seed: int) -> Scenario:
    """``scenario`` with its operator drawn for ``seed`` from :data:`OPERATOR_RANGES`
    (amplitude and timing uniform, grasp log-uniform), the seed set too: a condition in
    which every seed is also another operator.

    Parameters
    ----------
    scenario : Scenario
        Its operator's intent must be waypoints (the Fig. 4 motion by default).
    seed : int
        Seeds the draw (NumPy's PCG64, independent of the channel's) and the run.

    Returns
    -------
    Scenario

    Raises
    ------
    InputError
        For an intent that is not waypoints.
    """
    import dataclasses

    op = scenario.operator
    if op.intent.kind != "waypoints":
        raise InputError(f"a varied operator needs a waypoint intent, not {op.intent.kind!r}",
                         field="operator.intent.kind")  # fmt: skip
    rng = np.random.default_rng([0x0FE7A70, int(seed)])
    amp = rng.uniform(*OPERATOR_RANGES["amplitude"])
    timing = rng.uniform(*OPERATOR_RANGES["timing"])
    lo, hi = OPERATOR_RANGES["grasp"]
    grasp = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    times = [float(t * timing) for t in op.intent.times]
    positions = [float(q * amp) for q in op.intent.positions]
    intent = dataclasses.replace(op.intent, times=times, positions=positions)
    operator = dataclasses.replace(op, k_h=op.k_h * grasp, b_h=op.b_h * grasp, intent=intent)
    return scenario.replace(seed=int(seed), operator=operator)


# --- delays and operators that look like the field ------------------------------------

#: The delay laws of the conditions audit (each way, the other settings of
#: ``scenario.Delay`` at their defaults), all with a mean packet delay near the paper's
#: 0.12 s: ``"uniform"`` the paper's i.i.d. ``U[0.04, 0.2] s``; ``"random_walk"`` correlated
#: (a reflected walk on the same band, crossing it in about 2.6 s); ``"pareto"``
#: heavy-tailed, i.i.d. Pareto from 0.04 s with tail index 1.15, truncated at 1 s (mean
#: 0.121 s, 14 % of packets slower than the paper's 0.2 s bound); ``"transport"`` the
#: variable transport delay ``y(t) = u(t − τ(t))``, the walk smoothed with a 0.5 s lag, so
#: that no packet overtakes another.
DELAY_LAWS: dict[str, dict[str, Any]] = {
    "uniform": {"kind": "uniform", "low": 0.04, "high": 0.2},
    "random_walk": {"kind": "random_walk", "value": 0.12, "sigma": 0.1, "low": 0.04,
                    "high": 0.2},
    "pareto": {"kind": "pareto", "low": 0.04, "high": 1.0, "alpha": 1.15},
    "transport": {"kind": "transport", "value": 0.12, "sigma": 0.1, "low": 0.04,
                  "high": 0.2, "smoothing": 0.5},
}  # fmt: skip

#: The conditions of :func:`conditions_audit`: each delay law of :data:`DELAY_LAWS` with the
#: paper's operator, and ``"varied_operator"`` (the paper's uniform delays, an operator
#: drawn per seed by :func:`varied_operator`).
CONDITIONS: tuple[str, ...] = (*DELAY_LAWS, "varied_operator")


def with_delay(scenario: Scenario, law: str) -> Scenario:
    """``scenario`` with both directions' delays following ``law``.

    Parameters
    ----------
    scenario : Scenario
    law : str
        A key of :data:`DELAY_LAWS`.

    Returns
    -------
    Scenario
    """
    settings = known(DELAY_LAWS, law, "delay law", field="law")
    changes = {f"{way}.delay.{k}": v for way in ("forward", "feedback")
               for k, v in settings.items()}  # fmt: skip
    return scenario.replace(**changes)


def _in_condition(s: Scenario, condition: str, seed: int) -> Scenario:
    if condition == "varied_operator":
        return varied_operator(s, seed)
    return with_delay(s, condition).replace(seed=seed)


def conditions_audit(
    controllers: Sequence[str] | None = None,
    seeds: Iterable[int] | None = None,
    *,
    base: Scenario | None = None,
    conditions: Sequence[str] = CONDITIONS,
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """Every controller, printed and tuned, under each condition of :data:`CONDITIONS`.

    The settings tuned on the paper's uniform delays and operator are run as they are:
    the audit asks how far a result carries to links and hands it was not tuned on.

    Parameters
    ----------
    controllers, seeds, base, threads
        As :func:`energy_audit`.
    conditions : sequence of str, optional
        Keys of :data:`CONDITIONS`.

    Returns
    -------
    list of dict
        One per controller, settings, condition and seed: ``controller``, ``settings``,
        ``condition``, ``seed``, the scalar scores of :meth:`teleop_asp.Run.metrics`, and
        the mean over the run's second half of the packets' own forward delay
        (``delay_packet``, s), of the age of the forward packet held (``delay_held``, s)
        and of the effective round trip (``rtt_eff``, s).
    """
    from . import scenarios, tuning
    from .batch import map_runs
    from .benchmark import HELD_OUT
    from .metrics import scalar_scores
    from .pareto import settings_of

    base = base or scenarios.paper_tuned()
    seeds = [int(s) for s in (HELD_OUT if seeds is None else seeds)]
    if not seeds:
        raise InputError("the conditions audit needs at least one seed", field="seeds")
    for c in conditions:
        known(dict.fromkeys(CONDITIONS), c, "condition", field="conditions")
    plan = [(c, which, cond, s) for c, which, s in settings_of(base, list(controllers or
            tuning.SPACES)) for cond in conditions]  # fmt: skip
    batch = [_in_condition(s, cond, seed) for _, _, cond, s in plan for seed in seeds]
    keys = [(c, which, cond, seed) for c, which, cond, _ in plan for seed in seeds]

    def scores(r: Any) -> dict[str, Any]:
        half = len(r["t"]) // 2
        means = {name: float(np.nanmean(np.asarray(r[col])[half:]))
                 for name, col in (("delay_packet", "t1_true"), ("delay_held", "t1_eff"),
                                   ("rtt_eff", "rtt_eff"))}  # fmt: skip
        return {**scalar_scores(r.metrics()), **means}

    return [{"controller": c, "settings": which, "condition": cond, "seed": seed, **m}
            for (c, which, cond, seed), m in zip(keys, map_runs(scores, batch, threads),
                                                 strict=True)]  # fmt: skip


def conditions_table(rows: Sequence[dict[str, Any]]) -> str:
    """The conditions audit's Markdown tables: the mean benchmark score of the admissible
    runs of each setting under each condition, with the runs admissible; then, per
    condition, the delays (the packets' own mean, the held packet's age, the effective
    round trip) over the admissible runs (a run stopped by a fault records no delays past
    it; the channel is the seed's whatever the controller).

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`conditions_audit`.

    Returns
    -------
    str
    """
    conds = list(dict.fromkeys(r["condition"] for r in rows))
    lines = [
        "| controller | settings | " + " | ".join(conds) + " |",
        "|---|---|" + "---:|" * len(conds),
    ]
    settings = dict.fromkeys((r["controller"], r["settings"]) for r in rows)
    for c, which in settings:
        cells = []
        for cond in conds:
            here = [r for r in rows if (r["controller"], r["settings"], r["condition"])
                    == (c, which, cond)]  # fmt: skip
            ok = [float(r["benchmark_score"]) for r in here if int(r["admissible"])]
            mean = f"{np.mean(ok):.3g}" if ok else "n/a"
            cells.append(f"{mean} ({len(ok)}/{len(here)})")
        lines.append(f"| {c} | {which} | " + " | ".join(cells) + " |")
    lines += ["", "| condition | packet delay, mean (ms) | age of the packet held, mean (ms) "
              "| effective round trip, mean (ms) |", "|---|---:|---:|---:|"]  # fmt: skip
    for cond in conds:
        here = [r for r in rows if r["condition"] == cond and int(r["admissible"])]
        cells = [f"{1e3 * np.mean([r[k] for r in here]):.1f}" if here else "n/a"
                 for k in ("delay_packet", "delay_held", "rtt_eff")]  # fmt: skip
        lines.append(f"| {cond} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def conditions_paired(rows: Sequence[dict[str, Any]], baseline: str = "a1") -> str:
    """Under each condition, the tuned ``baseline`` against every other tuned controller on
    the benchmark score, seed by seed (:meth:`teleop_asp.Comparison.paired`: two-sided
    Wilcoxon, Holm over the controllers of one condition).

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`conditions_audit`.
    baseline : str, optional

    Returns
    -------
    str
        A Markdown table, one row per condition and controller.
    """
    from . import scenarios
    from .benchmark import paired_cells
    from .compare import Comparison

    lines = [
        f"| condition | {baseline} against | seeds where {baseline} scores lower | "
        f"difference, other − {baseline} [95 % interval] | p (Holm) |",
        "|---|---|---:|---:|---:|",
    ]
    for cond in dict.fromkeys(r["condition"] for r in rows):
        mine = [dict(r) for r in rows if r["condition"] == cond and r["settings"] == "tuned"]
        score = {(r["controller"], r["seed"]): r["benchmark_score"] for r in mine}
        for t in Comparison(scenarios.paper_tuned(), mine).paired("benchmark_score", baseline):
            lines.append(f"| {cond} " + paired_cells(t, score, baseline))
    return "\n".join(lines)


def transparency_audit(
    controllers: Sequence[str] | None = None,
    seeds: Iterable[int] = range(5),
    *,
    base: Scenario | None = None,
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """:func:`transparency` of every controller, printed and tuned (the settings of
    :func:`teleop_asp.pareto.settings_of`), against the wall and in free space.

    Parameters
    ----------
    controllers, base, threads
        As :func:`energy_audit`.
    seeds : iterable of int, optional
        The seeds whose spectra are averaged (default 0–4).

    Returns
    -------
    list of dict
        One per setting, condition (``"wall"``, ``"free"``) and line: ``controller``,
        ``settings``, ``condition``, ``freq`` (Hz), ``z_t_abs``, ``z_t_phase`` (deg),
        ``ratio_db`` (``20 log10 |Z_t/Z_e|``), ``ratio_phase`` (deg), ``coherence``,
        ``band_low``, ``band_high`` (the ±3 dB band of :func:`transparency`, Hz; 0 when
        there is none) and ``stable`` (seeds stable).
    """
    from . import scenarios, tuning
    from .pareto import settings_of

    base = base or scenarios.paper_tuned()
    seeds = [int(s) for s in seeds]
    out: list[dict[str, Any]] = []
    for c, which, s in settings_of(base, list(controllers or tuning.SPACES)):
        for cond, contact in (("wall", True), ("free", False)):
            r = transparency(s, seeds, contact=contact, threads=threads)
            lo, hi = r["band_3db"] or (0.0, 0.0)
            ratio = np.abs(r["z_t"] / r["z_e"])
            for i, f in enumerate(r["freq"]):
                out.append({"controller": c, "settings": which, "condition": cond,
                            "freq": float(f), "z_t_abs": float(abs(r["z_t"][i])),
                            "z_t_phase": float(np.degrees(np.angle(r["z_t"][i]))),
                            "ratio_db": float(20.0 * np.log10(max(ratio[i], 1e-300))),
                            "ratio_phase": float(np.degrees(np.angle(r["z_t"][i] / r["z_e"][i]))),
                            "coherence": float(r["coherence"][i]), "band_low": lo,
                            "band_high": hi, "stable": float(r["stable"])})  # fmt: skip
    return out


def transparency_table(rows: Sequence[dict[str, Any]]) -> str:
    """The transparency audit's Markdown table: per setting and condition, the ±3 dB band,
    ``|Z_t/Z_e|`` at 1 Hz and at 10 Hz (dB), the median coherence and the seeds stable.

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`transparency_audit`.

    Returns
    -------
    str
    """
    lines = [
        "| controller | settings | condition | ±3 dB band (Hz) | Z_t/Z_e at 1 Hz (dB) | "
        "at 10 Hz (dB) | median coherence | stable |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for key, mine in _groups(rows, "condition").items():
        freq = np.array([r["freq"] for r in mine])
        db = np.array([r["ratio_db"] for r in mine])
        lo, hi = mine[0]["band_low"], mine[0]["band_high"]
        band = "none" if hi == 0 else f"{lo:.3g}–{hi:.3g}"
        at1 = db[int(np.argmin(np.abs(freq - 1.0)))]
        coh = float(np.median([r["coherence"] for r in mine]))
        lines.append(f"| {' | '.join(key)} | {band} | {at1:+.1f} | {db[-1]:+.1f} | "
                     f"{coh:.2f} | {int(mine[0]['stable'])} |")  # fmt: skip
    return "\n".join(lines)


#: The grasps of the Z-width audit: the operator's ``K_h`` and ``B_h`` times a factor (the
#: paper's hand is 1), when the hand lets go (``None``: never) and the plant (a key of
#: :data:`PLANTS`). ``"hands-off"`` is the paper's hand released at 3 s, in the middle of
#: the first contact (1.5–4.2 s); on the paper's active plant a released master runs away
#: whatever the controller, so it is also run on the damped plant.
GRASPS: dict[str, tuple[float, float | None, str]] = {
    "light": (0.5, None, "printed"),
    "firm": (2.0, None, "printed"),
    "hands-off": (1.0, 3.0, "printed"),
    "hands-off, damped plant": (1.0, 3.0, "damped"),
}
#: The walls of the Z-width audit: ``K_e`` (N·m/rad) and ``b_e`` (N·m·s/rad).
ZWIDTH_K_E: tuple[float, ...] = (1.0, 4.0, 16.0, 64.0, 256.0)
ZWIDTH_B_E: tuple[float, ...] = (0.0, 0.05)


def zwidth_audit(
    controllers: Sequence[str] | None = None,
    seeds: Iterable[int] | None = None,
    *,
    base: Scenario | None = None,
    settings: Sequence[str] = ("printed", "tuned"),
    grasps: Sequence[str] = tuple(GRASPS),
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """:func:`zwidth` of every controller at ``settings``, for each grasp of
    :data:`GRASPS` (a light and a firm hand, and hands off), on the grid
    :data:`ZWIDTH_K_E` × :data:`ZWIDTH_B_E`, refined.

    Parameters
    ----------
    controllers, seeds, base, threads
        As :func:`energy_audit`.
    settings : sequence of str, optional
        Which of :func:`teleop_asp.pareto.settings_of`'s settings.
    grasps : sequence of str, optional
        Keys of :data:`GRASPS`.

    Returns
    -------
    list of dict
        :func:`zwidth`'s rows, each with ``controller``, ``settings`` and ``grasp``.
    """
    import dataclasses

    from . import scenarios, tuning
    from .benchmark import HELD_OUT
    from .pareto import settings_of

    base = base or scenarios.paper_tuned()
    seeds = [int(s) for s in (HELD_OUT if seeds is None else seeds)]
    out: list[dict[str, Any]] = []
    for c, which, s in settings_of(base, list(controllers or tuning.SPACES)):
        if which not in settings:
            continue
        for g in grasps:
            f, release, plant = known(GRASPS, g, "grasp", "grasps")
            op = dataclasses.replace(s.operator, k_h=s.operator.k_h * f, b_h=s.operator.b_h * f,
                                     release_at=release)  # fmt: skip
            held = s.replace(operator=op, **PLANTS[plant])
            for r in zwidth(held, ZWIDTH_K_E, ZWIDTH_B_E, seeds, threads=threads):
                out.append({"controller": c, "settings": which, "grasp": g, **r})
    return out


def zwidth_boundaries(
    rows: Sequence[dict[str, Any]],
) -> dict[tuple[str, ...], list[tuple[float, float, float]]]:
    """Per controller, settings and grasp, at each wall damping of :data:`ZWIDTH_B_E`, the
    stiffest wall that, with every softer wall run (the grid's and the refined points), was
    stable on every seed (0 when none was), and the softest that was not (``inf`` when
    none failed): the Pareto search's reading (:func:`teleop_asp.compare.held_through`).

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`zwidth_audit`.

    Returns
    -------
    dict
        ``(controller, settings, grasp)`` → ``[(b_e, held, fails), ...]``, ``b_e``
        ascending.
    """
    bs = sorted({float(r["b_e"]) for r in rows if r["b_e"] in ZWIDTH_B_E})
    out: dict[tuple[str, ...], list[tuple[float, float, float]]] = {}
    for key, mine in _groups(rows, "grasp").items():
        out[key] = []
        for b in bs:
            pts = sorted((float(r["k_e"]), r["stable"] == r["seeds"]) for r in mine
                         if r["b_e"] == b)  # fmt: skip
            held, failed = held_through(pts)
            out[key].append((b, 0.0 if held is None else held,
                             math.inf if failed is None else failed))  # fmt: skip
    return out


def zwidth_table(rows: Sequence[dict[str, Any]]) -> str:
    """The Z-width audit's Markdown table: per controller, settings and grasp, at each wall
    damping of the grid, the walls of :func:`zwidth_boundaries`.

    Parameters
    ----------
    rows : sequence of dict
        Of :func:`zwidth_audit`.

    Returns
    -------
    str
    """
    bounds = zwidth_boundaries(rows)
    bs = [b for b, _, _ in next(iter(bounds.values()))] if bounds else []
    lines = [
        "| controller | settings | grasp | "
        + " | ".join(f"stiffest K_e stable at b_e = {b:g}" for b in bs) + " |",
        "|---|---|---|" + "---:|" * len(bs),
    ]
    for key, found in bounds.items():
        cells = []
        for _, top, fail in found:
            if top == 0.0:
                cells.append(f"none (fails at {fail:.3g})")
            elif math.isinf(fail):
                cells.append(f"≥ {top:g}")
            else:
                cells.append(f"{top:.3g} (fails at {fail:.3g})")
        lines.append(f"| {' | '.join(key)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
