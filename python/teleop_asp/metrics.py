"""Scores of one run, as plain functions on its arrays (docs/metrics.md).

Every function takes per-tick arrays of shape ``(T,)`` (SI units) and returns plain floats;
:func:`compute` gathers them into the dict that :meth:`teleop_asp.Run.metrics` returns.
Undefined scores (no tick to average over) are NaN, never a warning.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _core
from .errors import InputError
from .scenario import Device, Scenario

__all__ = [
    "A1_CONTROLLERS",
    "A1_ONLY",
    "BENCHMARK_SCALES",
    "MAX_EXCURSION",
    "MAX_SATURATION",
    "NAN_BY_DESIGN",
    "OSC_WINDOW",
    "READINGS",
    "all_finite",
    "benchmark_score",
    "chattering",
    "check_options",
    "compute",
    "delay_errors",
    "delayed_by_age",
    "effort",
    "held_age",
    "max_abs",
    "oscillation_rms",
    "param_rel_err",
    "pe_min_eig",
    "regressor_rows",
    "rms",
    "saturation",
    "scalar_scores",
    "tracking_errors",
    "windowed_gram",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Arrays that are NaN by design where nothing is defined yet (a lost packet; before the
#: first packet or echo; the VIM's wall position before a wall is identified):
#: :func:`all_finite` lets them be NaN, never ±inf.
NAN_BY_DESIGN: frozenset[str] = frozenset(
    {
        "t1_true", "t2_true", "t1_eff", "t2_eff", "rtt_eff",
        "q_m_recv", "qd_m_recv", "t_e_recv", "xc_hat",
    }
)  # fmt: skip
#: The sensor readings: inputs to the controllers, not their outputs, so an injected
#: sensor fault (NaN, ``+inf``; ``docs/faults.md``) in them is no instability.
READINGS: frozenset[str] = frozenset({"q_m_meas", "q_s_meas"})
#: What only A1 computes (its observers, delay estimate, VIM, sliding term and safe
#: states), as the core states it: a run of a comparison controller (``docs/baselines/``)
#: does not record these arrays, and its scores of them are NaN.
A1_ONLY: frozenset[str] = frozenset(_core.A1_ONLY)
#: Controllers that compute the arrays of :data:`A1_ONLY`.
A1_CONTROLLERS = frozenset({"a1", "direct"})
#: ``admissible`` allows the motors at their limits on at most this fraction of ticks: a
#: loop that holds only because a saturated motor clips it is a relay, not a controller.
MAX_SATURATION = 0.2
#: The scales of the terms of :func:`benchmark_score`: 10 mrad of free-motion error, 10
#: mN·m of contact-force error, 10 mN·m of free-space drag.
BENCHMARK_SCALES: dict[str, float] = {
    "pos_rmse_free": 0.01,
    "force_rmse_contact": 0.01,
    "drag_free": 0.01,
}
#: Length of the centred moving average that :func:`oscillation_rms` removes (s).
OSC_WINDOW = 0.2
#: A run is ``stable`` only while both joints stay within this of the range of the
#: operator's intended motion (rad): a loop that holds may overshoot the intent, or stop at
#: the wall short of it, but one that swings a fifth of a radian beyond everything the hand
#: asked for is bouncing, even when the torque limit keeps the swing bounded.
MAX_EXCURSION = 0.2


def _f64(x: npt.ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def rms(x: npt.ArrayLike) -> float:
    """Root mean square ``sqrt(mean(x²))``.

    Parameters
    ----------
    x : array_like, shape (n,)

    Returns
    -------
    float
        NaN if ``x`` is empty.
    """
    a = _f64(x)
    if a.size == 0:
        return math.nan
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run scores inf or NaN
        return float(np.sqrt(np.mean(np.square(a))))


def delayed_by_age(
    x: npt.ArrayLike, age: npt.ArrayLike, dt: float
) -> tuple[FloatArray, BoolArray]:
    """``x`` as seen through a link whose held sample is ``age`` old.

    ``x_delayed[k] = x[k − d_k]`` with ``d_k = round(age[k] / dt)`` ticks.

    Parameters
    ----------
    x : array_like, shape (T,)
        Signal at the sender, per tick.
    age : array_like, shape (T,)
        Age of the sample held at the receiver at each tick (s); NaN where none is held.
    dt : float
        Tick (s).

    Returns
    -------
    x_delayed : ndarray, shape (T,)
        NaN where undefined.
    defined : ndarray of bool, shape (T,)
        False where ``age`` is NaN (or negative), or ``k − d_k < 0``.
    """
    xa, aa = _f64(x), _f64(age)
    n = xa.shape[0]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(aa) & (aa >= 0.0) & (aa < (n + 1) * dt)
    d = np.zeros(n, dtype=np.int64)
    d[ok] = np.rint(aa[ok] / dt).astype(np.int64)
    src = np.arange(n, dtype=np.int64) - d
    ok &= src >= 0
    out = np.full(n, np.nan)
    out[ok] = xa[src[ok]]
    return out, ok


def tracking_errors(
    q_m: npt.ArrayLike,
    q_s: npt.ArrayLike,
    t_h: npt.ArrayLike,
    t_e: npt.ArrayLike,
    t1_eff: npt.ArrayLike,
    contact: npt.ArrayLike,
    dt: float,
) -> dict[str, float]:
    """Position and force tracking against the master as the slave received it.

    At tick ``k`` the slave acts on the master sample ``d_k = round(t1_eff[k] / dt)`` ticks
    old (:func:`delayed_by_age`); ticks where that is undefined are left out. ``e_s = q_s −
    q_m(t − t1)`` and ``e_f = T_h(t − t1) − T_e`` (the errors of the proof of Theorem 1,
    (29)): the operator should feel, ``t1`` earlier, what the slave feels.

    Parameters
    ----------
    q_m, q_s : array_like, shape (T,)
        True master and slave positions (rad).
    t_h, t_e : array_like, shape (T,)
        True operator and environment torques (N·m).
    t1_eff : array_like, shape (T,)
        Age of the forward packet held at the slave (s), NaN before the first.
    contact : array_like, shape (T,)
        1 where the slave is beyond the wall, else 0.
    dt : float
        Tick (s).

    Returns
    -------
    dict of str to float
        ``pos_rmse`` (all defined ticks), ``pos_rmse_free`` (contact 0), ``pos_rmse_contact``
        (contact 1), in rad; ``force_rmse_contact`` (N·m) and ``force_rmse_contact_rel``
        (divided by the RMS of ``t_e`` on the same ticks); ``drag_free``, the RMS of
        ``t_h`` on the ticks of ``pos_rmse_free`` (N·m: what the operator feels moving the
        master in free space). NaN where no tick qualifies.
    """
    qm_d, ok = delayed_by_age(q_m, t1_eff, dt)
    th_d, _ = delayed_by_age(t_h, t1_eff, dt)
    qs, te = _f64(q_s), _f64(t_e)
    in_contact = _f64(contact) > 0.5
    e_s = qs - qm_d
    e_f = th_d - te
    cont = ok & in_contact
    f = rms(e_f[cont])
    te_rms = rms(te[cont])
    return {
        "pos_rmse": rms(e_s[ok]),
        "pos_rmse_free": rms(e_s[ok & ~in_contact]),
        "pos_rmse_contact": rms(e_s[cont]),
        "force_rmse_contact": f,
        "force_rmse_contact_rel": f / te_rms if te_rms > 0.0 else math.nan,
        "drag_free": rms(_f64(t_h)[ok & ~in_contact]),
    }


def held_age(t1_eff: npt.ArrayLike, fault_tick: int) -> FloatArray:
    """``t1_eff`` with the ticks from a fault on scored too.

    From the tick a controller fault stopped the run (``counters["fault_tick"]``), the
    system holds the devices and no packet age is logged (NaN); the scores go on aligning
    the slave with the master by the last age defined before the fault, so that a run
    which stops early is scored over its whole length, its held devices included.

    Parameters
    ----------
    t1_eff : array_like, shape (T,)
        Age of the forward packet held at the slave (s), NaN where none is held.
    fault_tick : int
        The tick of the fault, or negative for a run without one.

    Returns
    -------
    ndarray, shape (T,)
        A copy; unchanged without a fault or without an age defined before it.
    """
    age: FloatArray = np.array(_f64(t1_eff), dtype=np.float64)
    if 0 <= fault_tick < age.shape[0]:
        before = age[:fault_tick]
        defined = np.flatnonzero(np.isfinite(before))
        if defined.size:
            age[fault_tick:] = before[defined[-1]]
    return age


def saturation(
    t_m_cmd: npt.ArrayLike, t_s_cmd: npt.ArrayLike, limit_m: float, limit_s: float
) -> float:
    """Fraction of ticks on which either commanded torque is at or beyond its motor's
    limit.

    A command that is not finite counts as saturated (the motor would sit at its limit).

    Parameters
    ----------
    t_m_cmd, t_s_cmd : array_like, shape (T,)
        Torques commanded to the master and the slave, before the devices' saturation
        (N·m).
    limit_m, limit_s : float
        The devices' torque limits (N·m, ``inf``: none).

    Returns
    -------
    float
        In ``[0, 1]``; NaN for an empty run.
    """
    m, sl = _f64(t_m_cmd), _f64(t_s_cmd)
    if m.size == 0:
        return math.nan
    with np.errstate(invalid="ignore"):
        at = ~(np.abs(m) < limit_m) | ~(np.abs(sl) < limit_s)
    return float(np.count_nonzero(at) / m.size)


def benchmark_score(m: Mapping[str, Any]) -> float:
    """The one number the benchmark ranks by (docs/metrics.md).

    ``pos_rmse_free / 10 mrad + force_rmse_contact / 10 mN·m + drag_free / 10 mN·m``
    (:data:`BENCHMARK_SCALES`): free-motion tracking, absolute contact force and the drag
    the operator feels, each against a scale a user notices, so that no design wins by
    one term alone. ``inf`` unless the run is ``admissible``, or when a term is NaN (a
    run without contact, say, has no force score).

    Parameters
    ----------
    m : mapping
        The scores of a run (:func:`compute`), with ``admissible``.

    Returns
    -------
    float
        The sum of the three scaled terms (dimensionless), or ``inf``.
    """
    terms = [float(m[k]) / scale for k, scale in BENCHMARK_SCALES.items()]
    if not m["admissible"] or any(math.isnan(x) for x in terms):
        return math.inf
    return float(sum(terms))


def delay_errors(tau_hat: npt.ArrayLike, rtt_eff: npt.ArrayLike) -> tuple[float, float]:
    """Error of the round-trip estimate against the effective round trip.

    Over the second half of the run (ticks ``k >= T // 2``), on the ticks where
    ``rtt_eff`` is defined (and ``tau_hat`` is not NaN).

    Parameters
    ----------
    tau_hat : array_like, shape (T,)
        Delay observer estimate (s).
    rtt_eff : array_like, shape (T,)
        Age of the master sample echoed in the freshest feedback packet (s), NaN before
        the first echo.

    Returns
    -------
    tau_bias : float
        ``mean(tau_hat) − mean(rtt_eff)`` (s).
    tau_abs_err_mean : float
        ``mean(|tau_hat − rtt_eff|)`` (s). Both NaN if no tick qualifies.
    """
    th, rt = _f64(tau_hat), _f64(rtt_eff)
    n = th.shape[0]
    use = np.isfinite(rt) & ~np.isnan(th)
    use[: n // 2] = False
    if not np.any(use):
        return math.nan, math.nan
    bias = float(np.mean(th[use]) - np.mean(rt[use]))
    return bias, float(np.mean(np.abs(th[use] - rt[use])))


def param_rel_err(
    m_hat: npt.ArrayLike, vv_hat: npt.ArrayLike, vc_hat: npt.ArrayLike, truth: Device
) -> dict[str, float]:
    """Relative error of the parameter estimates at the last tick.

    ``|estimate[T−1] − true| / |true|``.

    Parameters
    ----------
    m_hat, vv_hat, vc_hat : array_like, shape (T,)
        Estimates of ``M`` (kg·m²), ``v_v`` (N·m·s/rad) and ``v_c`` (N·m).
    truth : Device
        The true joint.

    Returns
    -------
    dict of str to float
        ``{"M": .., "v_v": .., "v_c": ..}``, NaN for an empty run or a true value of 0.
    """
    out = {}
    for key, est, true in (
        ("M", m_hat, truth.m),
        ("v_v", vv_hat, truth.v_v),
        ("v_c", vc_hat, truth.v_c),
    ):
        a = _f64(est)
        out[key] = float(abs(a[-1] - true) / abs(true)) if a.size and true != 0 else math.nan
    return out


def effort(torque: npt.ArrayLike, dt: float) -> float:
    """Control effort ``∫ T² dt``, exact for a torque held over each tick.

    Parameters
    ----------
    torque : array_like, shape (T,)
        Applied torque (N·m).
    dt : float
        Tick (s).

    Returns
    -------
    float
        N²·m²·s.
    """
    return float(np.sum(np.square(_f64(torque))) * dt)


def chattering(torque: npt.ArrayLike, duration: float) -> float:
    """Total variation of the torque per second, ``Σ |T[k+1] − T[k]| / duration``.

    Parameters
    ----------
    torque : array_like, shape (T,)
        Applied torque (N·m).
    duration : float
        Length of the run (s).

    Returns
    -------
    float
        N·m/s.
    """
    return float(np.sum(np.abs(np.diff(_f64(torque)))) / duration)


def max_abs(*xs: npt.ArrayLike) -> float:
    """Largest ``|x|`` over all the arrays (NaN if any holds a NaN, or all are empty).

    Parameters
    ----------
    *xs : array_like, shape (T,)

    Returns
    -------
    float
    """
    a = np.concatenate([np.abs(_f64(x)).ravel() for x in xs]) if xs else np.empty(0)
    return float(np.max(a)) if a.size else math.nan


def excursion(q_intent: npt.ArrayLike, *xs: npt.ArrayLike) -> float:
    """How far the joints leave the range of the intended motion (rad, 0 if never).

    Parameters
    ----------
    q_intent : array_like, shape (T,)
        The operator's intended position.
    *xs : array_like, shape (T,)
        The joint positions.

    Returns
    -------
    float
        ``max(0, max q − max q_intent, min q_intent − min q)`` over all ``xs``; NaN if any
        value is NaN.
    """
    qi = _f64(q_intent)
    arrays = [_f64(x) for x in xs]
    if np.isnan(qi).any() or any(np.isnan(a).any() for a in arrays):
        return math.nan
    lo, hi = float(np.min(qi)), float(np.max(qi))
    out = 0.0
    for a in arrays:
        out = max(out, float(np.max(a)) - hi, lo - float(np.min(a)))
    return out


def oscillation_rms(q: npt.ArrayLike, dt: float, window: float = OSC_WINDOW) -> float:
    """RMS of ``q`` about its centred moving average, over the second half of the run.

    The average runs over ``2h + 1`` ticks, ``h = round(window / (2 dt))`` (201 ticks for
    0.2 s at 1 kHz), so motion slower than ``1/window`` passes almost untouched and what
    remains is oscillation (a limit cycle, chattering). Only ticks ``k >= T // 2`` whose
    whole window lies inside the run are scored.

    Parameters
    ----------
    q : array_like, shape (T,)
        Position (rad).
    dt : float
        Tick (s).
    window : float, optional
        Length of the moving average (s).

    Returns
    -------
    float
        rad; NaN if no tick qualifies.
    """
    a = _f64(q)
    n = a.shape[0]
    h = round(window / (2.0 * dt))
    k = np.arange(max(n // 2, h), n - h)
    if k.size == 0:
        return math.nan
    c = np.concatenate(([0.0], np.cumsum(a)))
    mean = (c[k + h + 1] - c[k - h]) / (2 * h + 1)
    return rms(a[k] - mean)


def all_finite(
    arrays: Mapping[str, npt.ArrayLike], may_be_nan: frozenset[str] = NAN_BY_DESIGN
) -> bool:
    """Whether no array holds a NaN or ±inf (those of ``may_be_nan`` may hold NaN).

    Parameters
    ----------
    arrays : mapping of str to array_like, shape (T,)
    may_be_nan : frozenset of str, optional
        :data:`NAN_BY_DESIGN`, and for a comparison controller also :data:`A1_ONLY`.

    Returns
    -------
    bool
    """
    for name, x in arrays.items():
        a = _f64(x)
        bad = np.isinf(a) if name in may_be_nan else ~np.isfinite(a)
        if np.any(bad):
            return False
    return True


def regressor_rows(
    m_hat: npt.ArrayLike,
    qdd_hat: npt.ArrayLike,
    qd_hat: npt.ArrayLike,
    eps: float,
    sign: float,
) -> FloatArray:
    """Rows ``[F23, F24, F25, F26]`` of the IEAOB's Jacobian (22b) of a 1-DOF joint.

    ``F_k = [−a/M̂, −v/M̂, −tanh(v/ε)/M̂, sign/M̂]``: the sensitivity of the model's
    acceleration to ``M``, ``v_v``, ``v_c`` and ``T_ext``, with ``a = q̈̂``, ``v = q̇̂``.

    Parameters
    ----------
    m_hat : array_like, shape (T,)
        Inertia estimate ``M̂`` (kg·m²).
    qdd_hat : array_like, shape (T,)
        Acceleration of the observer's model (rad/s²).
    qd_hat : array_like, shape (T,)
        Velocity estimate (rad/s).
    eps : float
        Width of the smooth sign (rad/s), as in the observer.
    sign : float
        +1 on the master (``+T_h``), −1 on the slave and the VIM (``−T_e``).

    Returns
    -------
    ndarray, shape (T, 4)
        Columns in units of ``(rad/s²)/(kg·m²)``, ``(rad/s²)/(N·m·s/rad)``,
        ``(rad/s²)/(N·m)``, ``(rad/s²)/(N·m)``.
    """
    m, a, v = _f64(m_hat), _f64(qdd_hat), _f64(qd_hat)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = 1.0 / m
        return np.column_stack((-a * inv, -v * inv, -np.tanh(v / eps) * inv, sign * inv))


def windowed_gram(F: npt.ArrayLike, dt: float, window: float, hop: float) -> FloatArray:
    """Windowed Gram matrices ``G_j = Σ_{k ∈ [s_j, s_j + W)} F_kᵀ F_k · dt``.

    Windows of ``W = round(window / dt)`` ticks start every ``H = round(hop / dt)`` ticks,
    ``s_j = j H``; only full windows are kept. Computed in O(T) from cumulative sums of the
    outer products, restarted every ``W`` ticks (van Herk / Gil–Werman): cut the run into
    chunks of ``W`` ticks, sum each forwards (prefix ``P``) and backwards (suffix ``S``);
    a window starting at offset ``i`` of chunk ``c`` is ``S_c[i] + P_{c+1}[i − 1]``. Each
    sum runs over at most ``W`` ticks next to the window, so the rounding error is that of
    a direct sum (about ``1e-16`` times the entries of the two chunks the window touches),
    not of one cumulative sum over the whole run, in which a burst of huge rows (a diverged
    ``M̂``) would swamp every later window.

    Parameters
    ----------
    F : array_like, shape (T, p)
        Rows ``F_k``.
    dt : float
        Tick (s).
    window, hop : float
        Window length and spacing (s).

    Returns
    -------
    ndarray, shape (n_windows, p, p)
        ``n_windows = 0`` if the run is shorter than one window.

    Raises
    ------
    InputError
        If ``window`` or ``hop`` is shorter than half a tick, or ``F`` is not 2-D.
    """
    Fa = _f64(F)
    if Fa.ndim != 2:
        raise InputError(f"F must be 2-D (T, p), got shape {Fa.shape}", field="F")
    # At most T + 1 ticks: a window (or hop) longer than the run is as good as any longer
    # one, and window / dt may overflow to inf (round(inf) raises). NaN: refused below.
    cap = Fa.shape[0] + 1.0
    w, h = (round(min(x / dt, cap)) if x / dt == x / dt else 0 for x in (window, hop))
    if w < 1:
        raise InputError(f"window {window!r} s is shorter than one tick", field="pe_window")
    if h < 1:
        raise InputError(f"hop {hop!r} s is shorter than one tick", field="pe_hop")
    n, p = Fa.shape
    starts = np.arange(0, n - w + 1, h, dtype=np.int64)
    if starts.size == 0:
        return np.zeros((0, p, p))
    m = -(-n // w) * w  # n rounded up to whole chunks
    with np.errstate(invalid="ignore", over="ignore"):
        outer = np.zeros((m, p, p))
        outer[:n] = Fa[:, :, None] * Fa[:, None, :]
        chunks = outer.reshape(m // w, w, p, p)
        prefix = np.cumsum(chunks, axis=1).reshape(m, p, p)
        suffix = np.cumsum(chunks[:, ::-1], axis=1)[:, ::-1].reshape(m, p, p)
        G = suffix[starts].copy()  # the whole window when it starts a chunk (i = 0)
        across = starts % w != 0
        G[across] += prefix[starts[across] + w - 1]
        return np.asarray(G * dt, dtype=np.float64)


def pe_min_eig(
    m_hat: npt.ArrayLike,
    qdd_hat: npt.ArrayLike,
    qd_hat: npt.ArrayLike,
    eps: float,
    sign: float,
    dt: float,
    window: float = 1.0,
    hop: float = 0.1,
) -> float:
    """Persistence of excitation, conditions 5–7 of Theorem 1, for one observer.

    The smallest eigenvalue, over all windows, of the windowed Gram (:func:`windowed_gram`)
    of the rows :func:`regressor_rows`: ``α5`` of condition 5 (``β5``, ``γ5`` of 6, 7) as
    observed on this run. Near 0: some direction of ``(M, v_v, v_c, T_ext)`` is not excited
    in some window, and the observer cannot tell it apart there.

    Not dimensionless: ``G`` mixes the units of the four columns (see
    :func:`regressor_rows`, times s), so the number is comparable only between runs scored
    in the same (SI) units, and it scales as ``1/M̂²``.

    Parameters
    ----------
    m_hat, qdd_hat, qd_hat : array_like, shape (T,)
        As :func:`regressor_rows`.
    eps, sign : float
        As :func:`regressor_rows`.
    dt : float
        Tick (s).
    window, hop : float, optional
        Window length and spacing (s).

    Returns
    -------
    float
        NaN if no full window fits or some window holds a non-finite value. ``G`` is
        positive semi-definite, so a negative eigenvalue is rounding of a 0 and is
        reported as 0.
    """
    rows = regressor_rows(m_hat, qdd_hat, qd_hat, eps, sign)
    return _pe_scores(rows, dt, window, hop, 0.0)[0]


def _pe_scores(
    rows: FloatArray, dt: float, window: float, hop: float, tol: float
) -> tuple[float, float]:
    """:func:`pe_min_eig` of the regressor ``rows``, and the fraction of the windows whose
    Gram's smallest eigenvalue exceeds ``tol`` (in the Gram's SI units), from one Gram.

    :func:`pe_min_eig` is the worst window: a single window of rest, or of a static
    contact, makes it 0; the fraction says how much of the run met conditions 5–7. Both
    NaN if no full window fits or some window holds a non-finite value.
    """
    G = windowed_gram(rows, dt, window, hop)
    if G.shape[0] == 0 or not np.all(np.isfinite(G)):
        return math.nan, math.nan
    smallest = np.linalg.eigvalsh(G)[:, 0]
    return max(float(np.min(smallest)), 0.0), float(np.mean(smallest > tol))


# --- everything, for Run.metrics ----------------------------------------------------------

# observer → (M̂, q̈̂, q̇̂ arrays, the Scenario field of its settings, sign of T_ext)
_PE_OBSERVERS = {
    "m": ("m_hat_m", "qdd_hat_m", "qd_m_hat", "ieaob_m", 1.0),
    "s": ("m_hat_s", "qdd_hat_s", "qd_s_hat", "ieaob_s", -1.0),
    "v": ("m_hat_v", "qdd_hat_v", "qd_hat_v", "ieaob_v", -1.0),
}


def compute(
    arrays: Mapping[str, npt.ArrayLike],
    scenario: Scenario,
    counters: Mapping[str, float] | None = None,
    *,
    osc_threshold: float = 0.02,
    pe_window: float = 1.0,
    pe_hop: float = 0.1,
    pe_tol: float = 1e-3,
) -> dict[str, Any]:
    """Every score of a run (docs/metrics.md).

    Parameters
    ----------
    arrays : mapping of str to array_like, shape (T,)
        The run's arrays, named as :class:`teleop_asp.Run` documents.
    scenario : Scenario
        The run's settings (``dt``, ``duration``, the true devices, the observers' ``eps``).
    counters : mapping of str to number, optional
        Copied into the result under ``"counters"``; its ``"fault_tick"`` (if >= 0) marks
        the tick from which the run is scored with the last packet age (:func:`held_age`).
    osc_threshold : float, optional
        ``stable`` requires ``osc_rms`` below this (rad).
    pe_window, pe_hop : float, optional
        Window length and spacing of the persistence-of-excitation Gram (s).
    pe_tol : float, optional
        Smallest eigenvalue above which a window counts as excited
        (``pe_excited_fraction``).

    Returns
    -------
    dict
        Floats ``pos_rmse``, ``pos_rmse_free``, ``pos_rmse_contact``,
        ``force_rmse_contact``, ``force_rmse_contact_rel``, ``t_h_est_rmse``,
        ``t_e_est_rmse``, ``tau_bias``, ``tau_abs_err_mean``, ``effort``, ``effort_m``,
        ``effort_s``, ``chattering``, ``chattering_m``, ``chattering_s``, ``max_abs_q``,
        ``excursion``, ``osc_rms``, ``pe_min_eig``, ``drag_free``, ``saturation``,
        ``benchmark_score``; bools ``finite``, ``stable`` and ``admissible``; dicts
        ``slave_param_rel_err``, ``master_param_rel_err``, ``vim_param_rel_err``
        (keys ``"M"``, ``"v_v"``, ``"v_c"``), ``pe_min_eig_by_observer`` and
        ``pe_excited_fraction`` (keys ``"m"``, ``"s"``, ``"v"``) and ``counters``.

    Raises
    ------
    InputError
        If an array the scores need is missing (``.field`` its name), or a setting of the
        scoring is not positive.
    """
    check_options(
        osc_threshold=osc_threshold, pe_window=pe_window, pe_hop=pe_hop, pe_tol=pe_tol
    )

    def get(name: str) -> FloatArray:
        try:
            return _f64(arrays[name])
        except KeyError:
            if name in A1_ONLY and scenario.controller not in A1_CONTROLLERS:
                # A comparison controller has none of these: its scores of them are NaN.
                return np.full(get("t").shape, math.nan)
            raise InputError(f"the run has no array {name!r}", field=name) from None

    # A diverged run holds ±inf and huge values: its scores are inf or NaN, not warnings.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        out = _compute(
            get, arrays, scenario, counters or {}, osc_threshold, pe_window, pe_hop, pe_tol
        )
    out["counters"] = dict(counters or {})
    return out


def check_options(
    *,
    osc_threshold: float = 0.02,
    pe_window: float = 1.0,
    pe_hop: float = 0.1,
    pe_tol: float = 1e-3,
) -> dict[str, float]:
    """The scoring options of :func:`compute`, checked, with its defaults.

    Parameters
    ----------
    osc_threshold, pe_window, pe_hop, pe_tol : float, optional
        As :func:`compute`.

    Returns
    -------
    dict of str to float
        All four by name, as floats (what the core's scorer takes:
        ``teleop_asp._core.score_many``, ``score_arrays``).

    Raises
    ------
    InputError
        If one is not a number, or not finite and > 0 (``.field`` its name).
    """
    settings = {
        "osc_threshold": osc_threshold,
        "pe_window": pe_window,
        "pe_hop": pe_hop,
        "pe_tol": pe_tol,
    }
    out: dict[str, float] = {}
    for name, v in settings.items():
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise InputError(f"{name} must be a number, got {v!r}", field=name)
        try:
            fv = float(v)
        except OverflowError:  # an int beyond the doubles, 10**400 say
            fv = math.inf
        if not (math.isfinite(fv) and fv > 0.0):
            got = repr(v) if math.isfinite(fv) or not isinstance(v, int) else "an int beyond 1e308"
            raise InputError(f"{name} must be finite and > 0, got {got}", field=name)
        out[name] = fv
    return out


def scalar_scores(m: Mapping[str, Any]) -> dict[str, float | int]:
    """The scores of :func:`compute` that are single numbers, for a table row or CSV: each
    number as it is, each bool as 0 or 1 (the dicts, ``counters`` and ``fault`` left out).

    Parameters
    ----------
    m : mapping
        The result of :func:`compute` (or :meth:`teleop_asp.Run.metrics`).

    Returns
    -------
    dict of str to float or int
    """
    out: dict[str, float | int] = {}
    for k, v in m.items():
        if isinstance(v, bool):
            out[k] = int(v)
        elif isinstance(v, (int, float)):
            out[k] = v
    return out


def _compute(
    get: Callable[[str], FloatArray],
    arrays: Mapping[str, npt.ArrayLike],
    scenario: Scenario,
    counters: Mapping[str, float],
    osc_threshold: float,
    pe_window: float,
    pe_hop: float,
    pe_tol: float,
) -> dict[str, Any]:
    dt, duration = scenario.dt, scenario.duration
    out: dict[str, Any] = {}
    fault_tick = int(counters.get("fault_tick", -1))
    t1 = held_age(get("t1_eff"), fault_tick)
    out.update(
        tracking_errors(get("q_m"), get("q_s"), get("t_h"), get("t_e"), t1, get("contact"), dt)
    )
    out["t_h_est_rmse"] = rms(get("t_h_hat") - get("t_h"))
    out["t_e_est_rmse"] = rms(get("t_e_hat") - get("t_e"))
    out["tau_bias"], out["tau_abs_err_mean"] = delay_errors(get("tau_hat"), get("rtt_eff"))
    for key, side, truth in (
        ("master_param_rel_err", "m", scenario.master_device),
        ("slave_param_rel_err", "s", scenario.slave_device),
        ("vim_param_rel_err", "v", scenario.slave_device),  # the VIM models the slave
    ):
        out[key] = param_rel_err(
            get(f"m_hat_{side}"), get(f"vv_hat_{side}"), get(f"vc_hat_{side}"), truth
        )
    t_m, t_s = get("t_m"), get("t_s")
    out["effort_m"], out["effort_s"] = effort(t_m, dt), effort(t_s, dt)
    out["effort"] = out["effort_m"] + out["effort_s"]
    out["chattering_m"] = chattering(t_m, duration)
    out["chattering_s"] = chattering(t_s, duration)
    out["chattering"] = out["chattering_m"] + out["chattering_s"]
    q_m, q_s = get("q_m"), get("q_s")
    out["max_abs_q"] = max_abs(q_m, q_s)
    out["excursion"] = excursion(get("q_intent"), q_m, q_s)
    osc = [oscillation_rms(q_m, dt), oscillation_rms(q_s, dt)]
    out["osc_rms"] = math.nan if any(math.isnan(o) for o in osc) else max(osc)
    may_be_nan = NAN_BY_DESIGN
    if scenario.controller not in A1_CONTROLLERS:
        may_be_nan = NAN_BY_DESIGN | A1_ONLY
    outputs = {k: v for k, v in arrays.items() if k not in READINGS}
    out["finite"] = all_finite(outputs, may_be_nan)
    out["stable"] = bool(
        out["finite"] and out["excursion"] < MAX_EXCURSION and out["osc_rms"] < osc_threshold
    )
    out["saturation"] = saturation(
        get("t_m_cmd"),
        get("t_s_cmd"),
        scenario.master_device.torque_limit,
        scenario.slave_device.torque_limit,
    )
    out["admissible"] = bool(out["stable"] and out["saturation"] <= MAX_SATURATION)
    out["benchmark_score"] = benchmark_score(out)
    by_obs: dict[str, float] = {}
    frac: dict[str, float] = {}
    for obs, (m_name, a_name, v_name, settings, sign) in _PE_OBSERVERS.items():
        eps = getattr(scenario, settings).eps
        rows = regressor_rows(get(m_name), get(a_name), get(v_name), eps, sign)
        by_obs[obs], frac[obs] = _pe_scores(rows, dt, pe_window, pe_hop, pe_tol)
    vals = list(by_obs.values())
    out["pe_min_eig"] = math.nan if any(math.isnan(v) for v in vals) else min(vals)
    out["pe_min_eig_by_observer"] = by_obs
    out["pe_excited_fraction"] = frac
    return out
