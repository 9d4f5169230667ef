"""Figures of one run in the manner of the paper's Figs. 4–6, and the delay.

matplotlib is optional (``pip install "teleop-asp[plot]"``) and imported only here, when a
figure is drawn. The figures are drawn on matplotlib's Agg canvas directly, without
``pyplot``: nothing global changes (the user's backend stays as it is) and no figure is
left open in a registry.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import InputError
from .metrics import A1_CONTROLLERS, A1_ONLY, delayed_by_age
from .scenario import Device, Scenario

__all__ = ["FIGURES", "NEEDED", "plot_convergence", "plot_run", "plot_sweep"]

FloatArray = npt.NDArray[np.float64]

#: The arrays the figures draw (those of :data:`teleop_asp.metrics.A1_ONLY` only for A1).
NEEDED = (
    "t", "contact", "q_m", "t1_eff", "q_s", "q_s_hat", "t_h", "t_h_hat", "t_e", "t_e_hat",
    "t_fb", "m_hat_m", "vv_hat_m", "vc_hat_m", "m_hat_s", "vv_hat_s", "vc_hat_s", "m_hat_v",
    "vv_hat_v", "vc_hat_v", "rtt_eff", "t2_eff", "tau_hat",
)  # fmt: skip
#: The files :func:`plot_run` writes, in order (a comparison controller has no parameter
#: estimates: its run has no ``fig5`` or ``fig6``).
FIGURES = (
    "fig4_position_force.png",
    "fig5_parameters.png",
    "fig6_vim_parameters.png",
    "delay.png",
)


def _matplotlib() -> tuple[Any, Any]:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError('plotting needs matplotlib: pip install "teleop-asp[plot]"') from exc
    return Figure, FigureCanvasAgg


def _save(fig: Any, canvas: Any, path: str | Path, dpi: int) -> Path:
    """Draw ``fig`` on an Agg ``canvas`` into the PNG ``path`` (its directory created), and
    free what it holds (no pyplot registry to close it from)."""
    canvas(fig)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi)
    fig.clear()
    return p


def _contact_spans(t: FloatArray, contact: FloatArray) -> list[tuple[float, float]]:
    """``(start, end)`` times of the runs of ticks with ``contact > 0.5``."""
    on = np.concatenate(([False], contact > 0.5, [False]))
    edges = np.flatnonzero(np.diff(on.astype(np.int8)))
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    starts, ends = edges[::2], edges[1::2]
    return [(float(t[a]), float(t[b - 1]) + dt) for a, b in zip(starts, ends, strict=True)]


def _shade(ax: Any, spans: list[tuple[float, float]]) -> None:
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color="0.9", zorder=0, label="contact" if i == 0 else None)


def _parameter_column(axes: Any, t: FloatArray, est: list[FloatArray], truth: Device,
                      who: str, color: str) -> None:  # fmt: skip
    names = (r"$\hat M$ [kg·m²]", r"$\hat v_v$ [N·m·s/rad]", r"$\hat v_c$ [N·m]")
    for ax, e, true, name in zip(axes, est, (truth.m, truth.v_v, truth.v_c), names, strict=True):
        ax.plot(t, e, color=color, label=f"{who} estimate")
        ax.axhline(true, color="k", linestyle="--", linewidth=1.0, label="true")
        # At least ±50 % of the true value, as the paper's Figs. 5–6 show it, and no
        # offset notation: an estimate a millionth off is drawn on the line.
        fin = e[np.isfinite(e)]
        lo, hi = true - 0.5 * abs(true), true + 0.5 * abs(true)
        if fin.size:
            lo, hi = min(lo, float(fin.min())), max(hi, float(fin.max()))
        pad = 0.05 * (hi - lo)
        ax.set_ylim(lo - pad, hi + pad)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(who)
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")


def plot_run(
    arrays: Mapping[str, FloatArray],
    scenario: Scenario,
    path: str | Path,
    *,
    dpi: int = 120,
    stopped_at: float | None = None,
    fig4_name: str | None = None,
) -> list[Path]:
    """Write the figures of a run (:data:`FIGURES`) into the directory ``path``.

    - ``fig4_position_force.png``: (a) ``q_m``, ``q_m(t − t1)``, ``q_s``, ``q̂_s`` and the
      wall; (b) ``T_h``, ``T̂_h``, ``T_e``, ``T̂_e``, ``T_fb``; contact shaded (Fig. 4).
    - ``fig5_parameters.png``: ``M̂``, ``v̂_v``, ``v̂_c`` of the master's and the slave's
      IEAOB against the true values (Fig. 5).
    - ``fig6_vim_parameters.png``: the same for the VIM's IEAOB, against the slave (Fig. 6).
    - ``delay.png``: ``τ̂``, the effective round trip per tick and as a 0.5 s mean, and the
      channel's nominal smallest and largest round trips
      (:func:`teleop_asp.ablation.nominal_round_trip`).

    A comparison controller has no IEAOB, VIM or delay observer: its run gets ``fig4`` and
    ``delay.png`` without ``τ̂``.

    Parameters
    ----------
    arrays : mapping of str to ndarray, shape (T,)
        The run's arrays (see :class:`teleop_asp.Run`).
    scenario : Scenario
        The run's settings (wall, true devices, ``dt``, name).
    path : str or Path
        Directory, created if missing.
    dpi : int, optional
        Resolution of the PNG files.
    stopped_at : float or None, optional
        When a fault stopped the controllers (s): marked on Fig. 4.
    fig4_name : str or None, optional
        The file name of Fig. 4 (default ``fig4_position_force.png``; the reproduction
        names A2's and A3's after the paper's Figs. 7 and 8).

    Returns
    -------
    list of Path
        The files written, in the order of :data:`FIGURES`.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    InputError
        If an array of :data:`NEEDED` is missing.
    """
    a1 = scenario.controller in A1_CONTROLLERS
    missing = [n for n in NEEDED if n not in arrays and (a1 or n not in A1_ONLY)]
    if missing:
        raise InputError(f"cannot plot: the run has no {', '.join(missing)}", field=missing[0])
    Figure, FigureCanvasAgg = _matplotlib()
    out_dir = Path(path)
    out_dir.mkdir(parents=True, exist_ok=True)
    a = arrays
    t = a["t"]
    spans = _contact_spans(t, a["contact"])
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        written.append(_save(fig, FigureCanvasAgg, out_dir / name, dpi))

    # Fig. 4: position and force
    fig = Figure(figsize=(9.0, 7.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    q_m_delayed, _ = delayed_by_age(a["q_m"], a["t1_eff"], scenario.dt)
    _shade(ax1, spans)
    ax1.plot(t, a["q_m"], label=r"$q_m$")
    ax1.plot(t, q_m_delayed, label=r"$q_m(t - t_1)$", linestyle=":")
    ax1.plot(t, a["q_s"], label=r"$q_s$")
    ax1.plot(t, a["q_s_hat"], label=r"$\hat q_s$", linestyle="--")
    ax1.axhline(scenario.wall.position, color="k", linewidth=1.0, label="wall")
    ax1.set_ylabel("position [rad]")
    ax1.set_title(f"(a) position response: {scenario.name}, controller {scenario.controller}")
    ax1.legend(loc="best", fontsize="small", ncols=3)
    ax1.grid(True, alpha=0.3)
    _shade(ax2, spans)
    ax2.plot(t, a["t_h"], label=r"$T_h$")
    ax2.plot(t, a["t_h_hat"], label=r"$\hat T_h$", linestyle="--")
    ax2.plot(t, a["t_e"], label=r"$T_e$")
    ax2.plot(t, a["t_e_hat"], label=r"$\hat T_e$", linestyle="--")
    ax2.plot(t, a["t_fb"], label=r"$T_{fb}$", linestyle=":")
    ax2.set_ylabel("torque [N·m]")
    ax2.set_xlabel("t [s]")
    ax2.set_title("(b) force response")
    ax2.legend(loc="best", fontsize="small", ncols=3)
    ax2.grid(True, alpha=0.3)
    if stopped_at is not None:
        for ax in (ax1, ax2):
            ax.axvline(stopped_at, color="C3", linewidth=1.5, linestyle="--")
        ax1.annotate(f"controllers stopped ({stopped_at:.2f} s)", (stopped_at, 1.0),
                     xycoords=("data", "axes fraction"), xytext=(3, -12),
                     textcoords="offset points", color="C3", fontsize="small")  # fmt: skip
    save(fig, fig4_name or FIGURES[0])

    if a1:
        # Fig. 5: master and slave IEAOB parameters
        fig = Figure(figsize=(10.0, 7.0), layout="constrained")
        axes = fig.subplots(3, 2, sharex=True)
        _parameter_column(axes[:, 0], t, [a["m_hat_m"], a["vv_hat_m"], a["vc_hat_m"]],
                          scenario.master_device, "master", "C0")  # fmt: skip
        _parameter_column(axes[:, 1], t, [a["m_hat_s"], a["vv_hat_s"], a["vc_hat_s"]],
                          scenario.slave_device, "slave", "C1")  # fmt: skip
        fig.suptitle(f"IEAOB parameter estimates: {scenario.name}")
        save(fig, FIGURES[1])

        # Fig. 6: VIM parameters
        fig = Figure(figsize=(6.0, 7.0), layout="constrained")
        axes = fig.subplots(3, 1, sharex=True)
        _parameter_column(axes, t, [a["m_hat_v"], a["vv_hat_v"], a["vc_hat_v"]],
                          scenario.slave_device, "VIM", "C2")  # fmt: skip
        fig.suptitle(f"VIM parameter estimates (true: the slave): {scenario.name}")
        save(fig, FIGURES[2])

    # Delay
    fig = Figure(figsize=(9.0, 4.0), layout="constrained")
    ax = fig.subplots()
    rtt = np.asarray(a["rtt_eff"], dtype=np.float64)
    ax.plot(t, rtt, label="effective round trip (per tick)", color="0.75", linewidth=0.6)
    ax.plot(t, _rolling_mean(rtt, max(1, round(0.5 / scenario.dt))), color="0.2",
            label="effective round trip, 0.5 s mean")  # fmt: skip
    if a1:
        ax.plot(t, a["tau_hat"], label=r"$\hat\tau$", color="C3")
    from .ablation import nominal_round_trip

    low, high = nominal_round_trip(scenario)
    for v, what in ((low, "smallest"), (high, "largest")):
        ax.axhline(v, color="C0", linewidth=0.8, linestyle="--")
        ax.annotate(f"channel's nominal {what} round trip, {v * 1e3:.0f} ms", (0.0, v),
                    xycoords=("axes fraction", "data"), xytext=(4, 2),
                    textcoords="offset points", fontsize="x-small", color="C0")  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel("delay [s]")
    ax.set_title(f"round-trip delay: {scenario.name}")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    save(fig, FIGURES[3])
    return written


def _rolling_mean(x: FloatArray, n: int) -> FloatArray:
    """Centred mean over ``n`` ticks of the defined (finite) values; NaN where none."""
    ok = np.isfinite(x)
    k = np.ones(n)
    num = np.convolve(np.where(ok, x, 0.0), k, mode="same")
    den = np.convolve(ok.astype(np.float64), k, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        out: FloatArray = np.where(den > 0, num / np.maximum(den, 1.0), np.nan)
    return out


def plot_sweep(sweep: Mapping[str, Any], path: str | Path, *, dpi: int = 120) -> Path:
    """The stiffness sweep (:func:`teleop_asp.stiffness_sweep`) as a figure: the fraction of
    seeds stable against the wall stiffness, one line per controller.

    Parameters
    ----------
    sweep : mapping
        ``stiffnesses``, ``seeds``, ``stable`` as the sweep returns them.
    path : str or Path
        The PNG file to write.
    dpi : int, optional

    Returns
    -------
    Path
    """
    Figure, FigureCanvasAgg = _matplotlib()
    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ks = list(sweep["stiffnesses"])
    n = float(sweep["seeds"])
    markers = "osD^vP*X"
    for i, (c, counts) in enumerate(sweep["stable"].items()):
        # Coinciding lines are told apart by their markers and dashes, not by moving them.
        ax.plot(ks, [k / n for k in counts], marker=markers[i % len(markers)],
                linestyle=("-", "--", ":", "-.")[i % 4], alpha=0.85, label=c)  # fmt: skip
    ax.set_xscale("log")
    ax.set_xlabel("wall stiffness K_e [N·m/rad]")
    ax.set_ylabel(f"fraction of {int(n)} seeds stable")
    ax.set_ylim(-0.05, 1.12)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    ax.set_title("stiffest wall kept stable, paper's delays")
    return _save(fig, FigureCanvasAgg, path, dpi)


def plot_convergence(result: Any, path: str | Path, *, dpi: int = 120) -> Path:
    """The convergence of a tuning study: each trial's objective and the best so far.

    Parameters
    ----------
    result : teleop_asp.tuning.TuneResult
        The study.
    path : str or Path
        The PNG file.
    dpi : int, optional
        Resolution.

    Returns
    -------
    Path

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    Figure, FigureCanvasAgg = _matplotlib()
    values = np.asarray(result.values, dtype=np.float64)
    best = np.asarray(result.best_so_far(), dtype=np.float64)
    trial = np.arange(values.size)
    fig = Figure(figsize=(8.0, 4.0), layout="constrained")
    ax = fig.subplots()
    ok = np.isfinite(values)
    ax.plot(trial[ok], values[ok], ".", color="0.6", label="trial (admissible)")
    ax.plot(trial, np.where(np.isfinite(best), best, np.nan), color="C3", label="best so far")
    n_start = len(result.start_points)
    ax.axvline(n_start - 0.5, color="k", linewidth=0.8, linestyle=":")
    from .tuning import LATE_FRACTION

    ax.axvline((1.0 - LATE_FRACTION) * values.size - 0.5, color="0.4", linewidth=0.8,
               linestyle="--")  # fmt: skip
    if ok.any():
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no admissible trial: every objective is inf", ha="center",
                transform=ax.transAxes)  # fmt: skip
    ax.set_xlabel("trial")
    ax.set_ylabel("objective: mean benchmark score")
    inadmissible = int(np.count_nonzero(~ok))
    ax.set_title(
        f"tuning {result.controller}: {values.size} trials, {inadmissible} inadmissible "
        f"(not drawn), seeds {result.seeds}"
    )
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return _save(fig, FigureCanvasAgg, path, dpi)


def plot_pareto(
    summary: Sequence[Mapping[str, Any]], path: str | Path, *, dpi: int = 120
) -> Path:
    """Accuracy against the stiffest wall (:func:`teleop_asp.pareto.pareto`): free-motion
    position error and absolute contact-force error at the paper's wall against the
    stiffest wall stable on every seed, one colour per controller, one marker per setting
    (printed hollow, ``paper_tuned`` square, tuned filled), a line from each controller's
    printed setting to its tuned one. Down and to the right is better.

    Parameters
    ----------
    summary : sequence of mapping
        The summary rows of :func:`teleop_asp.pareto.pareto`.
    path : str or Path
        The PNG file.
    dpi : int, optional

    Returns
    -------
    Path

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    Figure, FigureCanvasAgg = _matplotlib()
    fig = Figure(figsize=(11.0, 4.6), layout="constrained")
    axes = fig.subplots(1, 2, sharex=True)
    stiff = [float(r["stable_k_e"]) for r in summary if float(r["stable_k_e"]) > 0]
    none_at = 0.5 * min(stiff) if stiff else 0.5  # where "no wall held" is drawn
    controllers = list(dict.fromkeys(str(r["controller"]) for r in summary))
    style = {"printed": ("o", "none"), "paper_tuned": ("s", "none"), "tuned": ("o", None)}
    panels = (("pos_rmse_free", "free-motion position RMSE [mrad]"),
              ("force_rmse_contact", "contact force RMSE [mN·m]"))  # fmt: skip
    for ax, (key, label) in zip(axes, panels, strict=True):
        for i, c in enumerate(controllers):
            color = f"C{i}"
            mine = [r for r in summary if r["controller"] == c]
            xs, ys = [], []
            for r in mine:
                k = float(r["stable_k_e"]) or none_at
                y, lo, hi = (1e3 * float(r[k2]) for k2 in (key, f"{key}_lo", f"{key}_hi"))
                marker, face = style.get(str(r["settings"]), ("D", None))
                ax.errorbar([k], [y], yerr=[[max(y - lo, 0.0)], [max(hi - y, 0.0)]],
                            marker=marker, color=color, markerfacecolor=face or color,
                            markersize=8, capsize=3, linestyle="none",
                            label=f"{c} {r['settings']}")  # fmt: skip
                if r["settings"] in ("printed", "tuned"):
                    xs.append(k)
                    ys.append(y)
            if len(xs) == 2:
                ax.plot(xs, ys, color=color, linewidth=0.8, alpha=0.6)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.axvline(none_at, color="0.7", linestyle=":", linewidth=0.8)
        ax.set_xlabel("stiffest wall stable on every seed, K_e [N·m/rad] (dotted: none)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    n = summary[0]["seeds"] if summary else 0
    axes[0].set_title(f"errors at the paper's wall, {n} held-out seeds (mean, 95 % interval)")
    axes[1].legend(loc="best", fontsize="x-small", ncol=2)
    return _save(fig, FigureCanvasAgg, path, dpi)


def plot_transparency(
    rows: Sequence[Mapping[str, Any]], path: str | Path, *, dpi: int = 120
) -> Path:
    """The transparency audit (:func:`teleop_asp.analysis.transparency_audit`):
    ``|Z_t/Z_e|`` (dB) and its phase against frequency, against the wall and in free
    space, one colour per controller, tuned solid and printed dashed; lines of coherence
    below 0.9 are drawn faint.

    Parameters
    ----------
    rows : sequence of mapping
        Of :func:`teleop_asp.analysis.transparency_audit`.
    path : str or Path
        The PNG file.
    dpi : int, optional

    Returns
    -------
    Path

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    Figure, FigureCanvasAgg = _matplotlib()
    fig = Figure(figsize=(11.0, 7.0), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    controllers = list(dict.fromkeys(str(r["controller"]) for r in rows))
    for col, cond in enumerate(("wall", "free")):
        for i, c in enumerate(controllers):
            for which, style in (("tuned", "-"), ("printed", "--")):
                mine = [r for r in rows if (r["controller"], r["settings"], r["condition"])
                        == (c, which, cond)]  # fmt: skip
                if not mine:
                    continue
                f = np.array([r["freq"] for r in mine])
                good = np.array([r["coherence"] >= 0.9 for r in mine])
                for ax, key in ((axes[0, col], "ratio_db"), (axes[1, col], "ratio_phase")):
                    y = np.array([r[key] for r in mine])
                    ax.plot(f, y, style, color=f"C{i}", alpha=0.35, linewidth=0.8)
                    ax.plot(f, np.where(good, y, np.nan), style, color=f"C{i}",
                            label=f"{c} {which}" if key == "ratio_db" else None)  # fmt: skip
        ref = "the wall's b_e + K_e/jω" if cond == "wall" else "the bare master's jωM + v_v"
        axes[0, col].set_title(f"{cond}: Z_t against {ref}")
        axes[0, col].axhspan(-3.0, 3.0, color="0.9", zorder=0)
        axes[0, col].set_ylabel("|Z_t/Z_e| [dB]")
        axes[1, col].set_ylabel("phase of Z_t/Z_e [deg]")
        axes[1, col].set_xlabel("frequency [Hz]")
        for ax in axes[:, col]:
            ax.set_xscale("log")
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 1].legend(loc="best", fontsize="x-small", ncol=2)
    return _save(fig, FigureCanvasAgg, path, dpi)


def plot_zwidth(rows: Sequence[Mapping[str, Any]], path: str | Path, *, dpi: int = 120) -> Path:
    """The Z-width audit (:func:`teleop_asp.analysis.zwidth_audit`): one panel per grasp,
    the boundary of the walls ``(b_e, K_e)`` each setting rendered stably on every seed
    (:func:`teleop_asp.analysis.zwidth_boundaries`; its region is below), one colour per
    controller, tuned solid and printed dashed, each shifted a little along ``b_e`` so that
    equal boundaries stay apart. A setting that held no wall is drawn at the bottom edge
    (``x``), one that held every wall run at the top (``^``).

    Parameters
    ----------
    rows : sequence of mapping
        Of :func:`teleop_asp.analysis.zwidth_audit`.
    path : str or Path
        The PNG file.
    dpi : int, optional

    Returns
    -------
    Path

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    from .analysis import zwidth_boundaries

    Figure, FigureCanvasAgg = _matplotlib()
    bounds = zwidth_boundaries([dict(r) for r in rows])
    grasps = list(dict.fromkeys(k[2] for k in bounds))
    controllers = list(dict.fromkeys(k[0] for k in bounds))
    ks = [float(r["k_e"]) for r in rows]
    floor, ceil = min(ks) / 2.0, max(ks) * 2.0
    b_all = [float(r["b_e"]) for r in rows]
    shift = (max(b_all) - min(b_all) or 1.0) * 0.012
    fig = Figure(figsize=(3.6 * max(len(grasps), 1), 4.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(len(grasps), 1), sharey=True))
    for ax, grasp in zip(axes, grasps, strict=False):
        for i, c in enumerate(controllers):
            for which, style in (("tuned", "-"), ("printed", "--")):
                found = bounds.get((c, which, grasp))
                if not found:
                    continue
                b = np.array([x for x, _, _ in found]) + shift * (i - len(controllers) / 2)
                top = np.array([ceil if math.isinf(f) else min(max(h, floor), ceil)
                                for _, h, f in found])  # fmt: skip
                ax.plot(b, top, style, color=f"C{i}", label=f"{c} {which}")
                for x, y, (_, h, f) in zip(b, top, found, strict=True):
                    mark = "^" if math.isinf(f) else ("x" if h == 0.0 else "o")
                    ax.plot([x], [y], mark, color=f"C{i}",
                            fillstyle="full" if which == "tuned" else "none")  # fmt: skip
        ax.set_title(grasp)
        ax.set_yscale("log")
        ax.set_ylim(floor / 1.6, ceil * 1.6)
        ax.set_xlabel("wall damping b_e [N·m·s/rad]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("stiffest wall stable on every seed, K_e [N·m/rad]")
    axes[-1].legend(loc="best", fontsize="x-small")
    return _save(fig, FigureCanvasAgg, path, dpi)


def plot_period_histogram(
    realtime_json_paths: Sequence[str | Path], path: str | Path, *, dpi: int = 120
) -> Path:
    """The histogram of the loop's periods (the time between consecutive wake-ups), one
    line per side, from the ``period_histogram_us`` bins of each side's
    ``realtime.json`` (``teleop-asp master|slave|loopback``, docs/realtime.md): its 1 µs
    bins summed over 10 µs, as bars on a log scale, the nominal period dashed, the count
    beyond the histogram's range (if any) in the legend.

    Parameters
    ----------
    realtime_json_paths : sequence of str or Path
        ``realtime.json`` files (typically ``DIR/master/realtime.json`` and
        ``DIR/slave/realtime.json``); each is labelled by its ``side``.
    path : str or Path
        The PNG file.
    dpi : int, optional

    Returns
    -------
    Path

    Raises
    ------
    InputError
        If no file is given, or one holds no ``period_histogram_us`` list of
        ``[lower edge µs, count]`` pairs (``.field`` is ``"realtime_json_paths"``).
    ImportError
        If matplotlib is not installed.
    """
    import json

    paths = [Path(p) for p in realtime_json_paths]
    if not paths:
        raise InputError("no realtime.json given", field="realtime_json_paths")
    sides: list[tuple[str, FloatArray, FloatArray, int, float]] = []
    for p in paths:
        rt = json.loads(p.read_text())
        bins = rt.get("period_histogram_us") if isinstance(rt, dict) else None
        if not isinstance(bins, list) or not all(
            isinstance(b, list) and len(b) == 2 for b in bins
        ):
            raise InputError(
                f"{p} holds no period_histogram_us list of [edge, count] pairs",
                field="realtime_json_paths",
            )
        dt_us = float(rt.get("dt", 1e-3)) * 1e6
        # The last bin may be the count above the histogram's range (its edge the
        # range's end, 20 000 µs: teleop_core::net::rt::HISTOGRAM_BINS).
        limit = 20_000
        edges = np.array([float(e) for e, _ in bins])
        counts = np.array([float(c) for _, c in bins])
        above = 0
        if edges.size and edges[-1] >= limit:
            above = int(counts[-1])
            edges, counts = edges[:-1], counts[:-1]
        name = str(rt.get("side") or p.parent.name or p.stem)
        sides.append((name, edges, counts, above, dt_us))
    Figure, FigureCanvasAgg = _matplotlib()
    fig = Figure(figsize=(7.0, 3.8), layout="constrained")
    ax = fig.subplots()
    width = 10.0  # µs: the 1 µs bins summed in tens, drawn as bars (empty ones not drawn)
    for i, (name, edges, counts, above, _) in enumerate(sides):
        n = int(counts.sum()) + above
        label = f"{name} ({n} periods" + (f", {above} beyond 20 ms)" if above else ")")
        left = np.floor(edges / width) * width
        uniq, inv = np.unique(left, return_inverse=True)
        summed = np.bincount(inv, weights=counts)
        ax.bar(uniq, summed, width=width, align="edge", color=f"C{i}", alpha=0.6,
               label=label)  # fmt: skip
    dt_us = sides[0][4]
    ax.axvline(dt_us, color="k", ls="--", lw=0.8, label=f"nominal {dt_us:.0f} µs")
    ax.set_yscale("log")
    ax.set_ylim(bottom=0.7)
    ax.set_xlabel(f"period between wake-ups [µs] ({width:.0f} µs bins)")
    ax.set_ylabel("count")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, FigureCanvasAgg, path, dpi)
