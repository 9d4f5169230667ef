"""The ``teleop-asp run`` subcommand: run scenarios, write their figures and metrics.

``teleop-asp run paper paper_tuned --out results`` runs the paper's experiment as printed
and with the tuned observers (DESIGN §5), writes per scenario ``results/<name>/`` with the
figures (Figs. 4–6 and the delay), ``metrics.json``, ``scenario.toml`` and ``run.npz``,
and ``results/metrics.md``, a table of both, and prints that table.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import scenarios
from .errors import ConfigError, InputError
from .run import Run, Teleop
from .scenario import SEED_MAX, Scenario

__all__ = [
    "SWEEP_STIFFNESSES",
    "ablate_command",
    "add_ablate_parser",
    "add_analyse_parser",
    "add_benchmark_parser",
    "add_compare_parsers",
    "add_pareto_parser",
    "add_parser",
    "add_tune_parser",
    "analyse_command",
    "benchmark_command",
    "compare_command",
    "load_scenario",
    "metrics_table",
    "pareto_command",
    "reproduce_command",
    "run_command",
    "seed_range",
    "sweep_command",
    "sweep_markdown",
    "tune_command",
]

#: Rows of the summary table: (metric key, label, unit scale, unit).
_ROWS: tuple[tuple[str, str, float, str], ...] = (
    ("stable", "stable", 1.0, ""),
    ("admissible", "admissible (stable, a motor at its limit on ≤ 20 % of ticks)", 1.0, ""),
    ("benchmark_score", "benchmark score (free position + contact force + drag)", 1.0, ""),
    ("pos_rmse_free", "position RMSE, free motion", 1e3, "mrad"),
    ("pos_rmse_contact", "position RMSE, contact", 1e3, "mrad"),
    ("force_rmse_contact", "force RMSE in contact (T_h vs T_e)", 1e3, "mN·m"),
    ("force_rmse_contact_rel", "  relative to the RMS of T_e", 1.0, ""),
    ("drag_free", "drag in free motion (RMS of T_h)", 1e3, "mN·m"),
    ("saturation", "ticks with a motor at its torque limit", 100.0, "%"),
    ("tau_bias", "τ̂ bias vs effective round trip", 1e3, "ms"),
    ("tau_abs_err_mean", "mean abs(τ̂ − effective round trip)", 1e3, "ms"),
    ("slave_M", "slave M̂ error", 100.0, "%"),
    ("slave_v_v", "slave v̂_v error", 100.0, "%"),
    ("slave_v_c", "slave v̂_c error", 100.0, "%"),
    ("master_M", "master M̂ error", 100.0, "%"),
    ("vim_M", "VIM M̂ error", 100.0, "%"),
    ("chattering", "chattering (torque variation)", 1.0, "N·m/s"),
    ("effort", "effort ∫(T_m² + T_s²)", 1e3, "mN²m²s"),
    ("pe_min_eig", "PE: smallest Gram eigenvalue", 1.0, ""),
    ("pe_excited_s", "PE: slave windows excited", 100.0, "%"),
    ("max_abs_q", "max abs(q)", 1.0, "rad"),
    ("fault_time", "controllers stopped by a fault at", 1.0, "s"),
)


def load_scenario(name_or_path: str, seed: int | None = None) -> Scenario:
    """A built-in scenario by name, or a scenario from a TOML file.

    Parameters
    ----------
    name_or_path : str
        One of :func:`teleop_asp.scenarios.available`, or the path of a ``.toml`` file.
    seed : int or None, optional
        Overrides the scenario's seed.

    Returns
    -------
    Scenario
        Validated, with ``seed`` when given.

    Raises
    ------
    ConfigError
        For an unknown name (suggesting the closest known one) or an invalid file.
    OSError
        If the file cannot be read (``FileNotFoundError``, ...).
    """
    known = scenarios.available()
    if name_or_path in known:
        s = scenarios.get(name_or_path)
    elif name_or_path.endswith(".toml"):
        s = Scenario.load(name_or_path)
    else:
        close = difflib.get_close_matches(name_or_path, known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(
            f"unknown scenario {name_or_path!r}{hint}: give one of {', '.join(known)} "
            "or a .toml file",
            field="scenario",
            value=name_or_path,
        )
    return s if seed is None else s.replace(seed=seed)


def seed_range(text: str) -> range:
    """The seeds of ``--seeds``: a count (``20``: seeds 0 to 19) or a half-open range
    (``100:120``: seeds 100 to 119).

    Parameters
    ----------
    text : str

    Returns
    -------
    range
        Non-empty, within ``0 .. 2**63 - 1``.

    Raises
    ------
    argparse.ArgumentTypeError
        For anything else: 0 or a negative count, an empty or reversed range, a negative
        seed, text that is neither.
    """
    try:
        if ":" in text:
            a, b = (int(x) for x in text.split(":"))
            r = range(a, b)
        else:
            r = range(int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"give a count (20) or a half-open range A:B (100:120), not {text!r}"
        ) from None
    if ":" not in text and len(r) == 0:
        raise argparse.ArgumentTypeError(f"a count of seeds must be >= 1, not {text!r}")
    if len(r) == 0:
        raise argparse.ArgumentTypeError(f"the range {text!r} is empty: A:B needs A < B")
    if r.start < 0 or r[-1] > SEED_MAX:
        raise argparse.ArgumentTypeError(f"seeds must lie in 0 .. 2**63 - 1, not {text!r}")
    return r


def _seeds_option(p: Any, default: str, what: str = "", flag: str = "--seeds") -> None:
    """Add a seeds option (:func:`seed_range`) to the parser ``p``; ``what`` ends its help."""
    p.add_argument(
        flag, type=seed_range, default=default, metavar="N|A:B",
        help="seeds: a count N (seeds 0 to N-1) or a half-open range A:B (A to B-1)" + what,
    )  # fmt: skip


def _scenario_argument(p: Any) -> None:
    """Add the positional scenario of a command (:func:`load_scenario`) to the parser ``p``."""
    p.add_argument("scenario", nargs="?", default="paper_tuned", help="name or .toml file")


def _command(
    sub: Any,
    name: str,
    about: tuple[str, str],
    *,
    scenario: bool = True,
    seeds: tuple[str, str] | None = None,
    out: str = "results",
    plots: str | None = None,
) -> Any:
    """Add the subcommand ``name`` with the arguments the commands share; the caller adds
    its own to the parser this returns.

    ``about`` is its help and description; ``scenario`` adds the positional scenario,
    ``seeds`` a ``--seeds`` option (its default and the end of its help), ``out`` is the
    default of ``--out`` and ``plots``, when given, the help of ``--no-plots``.
    """
    p = sub.add_parser(name, help=about[0], description=about[1])
    if scenario:
        _scenario_argument(p)
    if seeds is not None:
        _seeds_option(p, *seeds)
    p.add_argument("--out", default=out, help="output directory")
    if plots is not None:
        p.add_argument("--no-plots", action="store_true", help=plots)
    return p


def _inputs(args: argparse.Namespace) -> tuple[Path, Scenario]:
    """The first steps of a command on one scenario: ``--out``, created, then the
    scenario, loaded (so that an output directory that cannot be written fails first)."""
    return _out_dir(args.out), load_scenario(args.scenario)


def _report(path: Path, text: str, end: str = "") -> int:
    """The last step of a command: write ``text + end`` to ``path``, print ``text``, and
    return the exit status 0."""
    path.write_text(text + end)
    print(text)
    return 0


def _out_dir(path: str) -> Path:
    """``--out``, created (an OSError if it cannot be)."""
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    return out


def _inside(out: Path, name: str) -> Path:
    """``out / name``, refused if it resolves outside ``out`` (a name such as ``../x``, which
    :meth:`Scenario.validate` already refuses, or a symbolic link that leads elsewhere)."""
    d = out / name
    root, target = out.resolve(), d.resolve()
    if target == root or not target.is_relative_to(root):
        raise InputError(
            f"refusing to write {d}: it resolves to {target}, which is not inside --out "
            f"{root}",
            field="out",
        )
    return d


def _flat(m: dict[str, Any]) -> dict[str, Any]:
    out = dict(m)
    for who in ("slave", "master", "vim"):
        for k, v in m[f"{who}_param_rel_err"].items():
            out[f"{who}_{k}"] = v
    out["pe_excited_s"] = m["pe_excited_fraction"]["s"]
    tick = m["counters"].get("fault_tick", -1.0)
    out["fault_time"] = None if tick < 0 else tick * m["dt"]
    return out


def _fmt(v: Any, scale: float) -> str:
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    x = float(v) * scale
    return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.3e}"


def metrics_table(runs: Sequence[tuple[str, dict[str, Any]]]) -> str:
    """A Markdown table of the scores of some runs, one column per run.

    Parameters
    ----------
    runs : sequence of (str, dict)
        Column title and :meth:`teleop_asp.Run.metrics` of each run.

    Returns
    -------
    str
    """
    flat = [(name, _flat(m)) for name, m in runs]
    head = "| metric | " + " | ".join(name for name, _ in flat) + " |"
    sep = "|---|" + "---:|" * len(flat)
    lines = [head, sep]
    for key, label, scale, unit in _ROWS:
        lab = f"{label} ({unit})" if unit else label
        lines.append(f"| {lab} | " + " | ".join(_fmt(m[key], scale) for _, m in flat) + " |")
    return "\n".join(lines)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def run_command(args: argparse.Namespace) -> int:
    """Run ``teleop-asp run`` with parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenarios`` (list of str), ``seed`` (int or None), ``out`` (str), ``no_plots``.

    Returns
    -------
    int
        Exit status: 0.

    Raises
    ------
    TeleopError
        For an invalid scenario, or one whose directory would not be inside ``OUT``.
    OSError
        If a file cannot be read or written.
    """
    out = _out_dir(args.out)
    todo = [load_scenario(item, args.seed) for item in args.scenarios]  # all checked first
    results: list[tuple[str, dict[str, Any]]] = []
    for s in todo:
        d = _inside(out, s.name)
        run: Run = Teleop(s).run()
        m = run.metrics()
        m["dt"] = s.dt
        d.mkdir(parents=True, exist_ok=True)
        s.save(d / "scenario.toml")
        run.save(d / "run.npz")
        (d / "metrics.json").write_text(json.dumps(_jsonable(m), indent=2, sort_keys=True))
        figs = [] if args.no_plots else run.plot(d)
        print(f"{s.name} (seed {s.seed}): {len(run)} ticks -> {d}/ ({len(figs)} figures)")
        if run.fault is not None:
            print(f"  fault: {run.fault}")
        results.append((f"{s.name} (seed {s.seed})", m))
    table = metrics_table(results)
    print()
    return _report(out / "metrics.md", table, "\n")


def add_parser(sub: Any) -> None:
    """Add the ``run`` subcommand to an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        From :meth:`argparse.ArgumentParser.add_subparsers`; so for every ``add_*parser``.
    """
    about = (
        "run scenarios and write their figures and metrics",
        "Run one or more scenarios (built-in names: "
        + ", ".join(scenarios.available())
        + "; or .toml files written by Scenario.save) and write, per scenario, "
        "OUT/<name>/ with the figures in the manner of the paper's Figs. 4-6, "
        "metrics.json, scenario.toml and run.npz, and OUT/metrics.md comparing them.",
    )
    p = _command(sub, "run", about, scenario=False,
                 plots="skip the figures (no matplotlib needed)")  # fmt: skip
    p.add_argument(
        "scenarios", nargs="*", default=["paper", "paper_tuned"],
        help="scenario names or .toml files (default: paper paper_tuned)",
    )  # fmt: skip
    p.add_argument(
        "--seed", type=int, default=None,
        help="seed of every scenario, 0 .. 2**63 - 1 (default: each scenario's own)",
    )  # fmt: skip


#: Wall stiffnesses of the default sweep, N·m/rad.
SWEEP_STIFFNESSES: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0, 2.0, 4.0, 8.0, 16.0)


def sweep_markdown(sweep: dict[str, Any]) -> str:
    """A stiffness sweep (:func:`teleop_asp.compare.stiffness_sweep`) as a Markdown table.

    Parameters
    ----------
    sweep : dict

    Returns
    -------
    str
    """
    ks = sweep["stiffnesses"]
    head = "| controller | " + " | ".join(f"{k:g}" for k in ks) + " | stiffest stable |"
    lines = [
        f"Stable runs of {sweep['seeds']} seeds per wall stiffness K_e (N·m/rad):",
        "",
        head,
        "|---|" + "---:|" * (len(ks) + 1),
    ]
    for c, counts in sweep["stable"].items():
        best = sweep["stiffest"][c]
        lines.append(
            f"| {c} | "
            + " | ".join(str(n) for n in counts)
            + f" | {'none' if best is None else f'{best:g}'} |"
        )
    return "\n".join(lines)


def compare_command(args: argparse.Namespace) -> int:
    """``teleop-asp compare``: every controller on one scenario over seeds.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario``, ``controllers``, ``seeds`` and ``out``.

    Returns
    -------
    int
        Exit status: 0; so for every ``*_command``.
    """
    from .compare import compare

    out, s = _inputs(args)
    c = compare(s, args.controllers, args.seeds, progress=True)
    c.to_csv(out / "compare.csv")
    try:
        c.to_parquet(out / "compare.parquet")
    except ImportError as exc:
        print(f"teleop-asp: compare.parquet not written: {exc}", file=sys.stderr)
    return _report(out / "compare.md", c.to_markdown(), "\n")


def sweep_command(args: argparse.Namespace) -> int:
    """``teleop-asp sweep``: the stiffest wall each controller keeps stable.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario``, ``controllers``, ``stiffness``, ``delays`` (None: the scenario's),
        ``seeds`` and ``out``.

    Returns
    -------
    int
    """
    from .compare import delay_sweep, stiffness_sweep, sweep_to_parquet

    out, s = _inputs(args)
    if args.delays:
        ranges = [_delay_range(r) for r in args.delays]
        sweeps = delay_sweep(s, ranges, args.stiffness, args.controllers, args.seeds, progress=True)
    else:
        sweeps = [stiffness_sweep(s, args.stiffness, args.controllers, args.seeds, progress=True)]
    parts = []
    for sw in sweeps:
        head = ""
        if "delay" in sw:
            lo, hi = sw["delay"]
            head = f"Delays U[{lo:g}, {hi:g}] s each way.\n\n"
        parts.append(head + sweep_markdown(sw))
    counts = [{k: v for k, v in sw.items() if k != "rows"} for sw in sweeps]
    (out / "sweep.json").write_text(json.dumps(counts if args.delays else counts[0], indent=2))
    try:
        sweep_to_parquet(sweeps, out / "sweep.parquet")
    except ImportError as exc:
        print(f"teleop-asp: sweep.parquet not written: {exc}", file=sys.stderr)
    return _report(out / "sweep.md", "\n\n".join(parts), "\n")


def _delay_range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise ConfigError(
            f"a delay range is LOW:HIGH in seconds, got {text!r}", field="delays", value=text
        ) from None
    if not (0.0 <= lo <= hi):
        raise ConfigError(f"need 0 <= LOW <= HIGH, got {text!r}", field="delays", value=text)
    return lo, hi


def reproduce_command(args: argparse.Namespace) -> int:
    """``teleop-asp reproduce``: the paper's experiment with every controller.

    Per controller, the figures of a seed-0 run (Figs. 4, 7, 8 for A1, A2, A3), the table
    of 20 seeds and the stiffness sweep.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario``, ``seeds`` (of the table), ``sweep_seeds``, ``out`` and ``no_plots``.

    Returns
    -------
    int
    """
    from .compare import ALL_CONTROLLERS, compare, stiffness_sweep

    out, base = _inputs(args)
    for c in ALL_CONTROLLERS:
        run = Teleop(base.replace(controller=c, seed=0)).run()
        # A2's and A3's Fig. 4 are the paper's Figs. 7 and 8.
        name = {"a2": "fig7_a2.png", "a3": "fig8_a3.png"}.get(c)
        figs = [] if args.no_plots else run.plot(out / c, fig4_name=name)
        print(f"{c}: {len(figs)} figures -> {out / c}/")
    comp = compare(base, ALL_CONTROLLERS, args.seeds, progress=True)
    comp.to_csv(out / "compare.csv")
    sw = stiffness_sweep(base, SWEEP_STIFFNESSES, ALL_CONTROLLERS, args.sweep_seeds, progress=True)
    (out / "sweep.json").write_text(json.dumps(sw, indent=2))
    if not args.no_plots:
        from .plots import plot_sweep

        plot_sweep(sw, out / "stiffness_sweep.png")
    text = f"# {base.name}: every controller\n\n{comp.to_markdown()}\n\n{sweep_markdown(sw)}\n"
    return _report(out / "reproduce.md", text)


def add_compare_parsers(sub: Any) -> None:
    """Add ``compare``, ``sweep`` and ``reproduce`` to an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    from .compare import ALL_CONTROLLERS

    every = " ".join(ALL_CONTROLLERS)
    for name, about, seeds in (
        ("compare", (
            "every controller on one scenario over seeds: a table with 95 %% intervals",
            "Run each controller on the scenario (name or .toml) over the same seeds and "
            "write OUT/compare.md (mean [95 % interval, Student's t] per score) and "
            "OUT/compare.csv.",
        ), "20"),
        ("sweep", (
            "the stiffest wall each controller keeps stable",
            "For each controller, count the seeds that stay stable at each wall stiffness; "
            "write OUT/sweep.md and OUT/sweep.json.",
        ), "5"),
    ):  # fmt: skip
        p = _command(sub, name, about, seeds=(seeds, ""))
        p.add_argument(
            "--controllers", nargs="+", default=list(ALL_CONTROLLERS), metavar="NAME",
            help=f"controllers to {name} (default: {every})",
        )  # fmt: skip
    p.add_argument(
        "--stiffness", nargs="+", type=float, default=list(SWEEP_STIFFNESSES), metavar="K_E",
        help="wall stiffnesses, N·m/rad, increasing (default: "
        + " ".join(f"{k:g}" for k in SWEEP_STIFFNESSES) + ")",
    )  # fmt: skip
    p.add_argument(
        "--delays", nargs="+", metavar="LOW:HIGH", default=None,
        help="sweep each range of uniform per-packet delays each way, s "
        "(default: the scenario's delays)",
    )  # fmt: skip
    about = (
        "the paper's experiment with every controller: figures, table, sweep",
        "Run A1, A2, A3, wave variables, TDPA and direct force reflection on the scenario; "
        "write per controller the figures of seed 0 (Figs. 4, 7, 8 for A1, A2, A3), "
        "OUT/compare.csv, and OUT/reproduce.md with the table over the seeds "
        "(mean [95 % interval]) and the stiffness sweep.",
    )
    p = _command(sub, "reproduce", about, seeds=("20", " of the table"),
                 plots="skip the figures")  # fmt: skip
    _seeds_option(p, "5", " of the stiffness sweep", flag="--sweep-seeds")


# --- teleop-asp tune -------------------------------------------------------------------


def add_tune_parser(sub: Any) -> None:
    """Add ``tune`` to an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    from .tuning import SPACES

    about = (
        "tune one controller by the benchmark's protocol (needs teleop-asp[tune])",
        "Search the controller's declared tunable settings with Optuna's seeded TPE on the "
        "scenario (the mean benchmark score over the training seeds at its wall and a 4x "
        "stiffer one); write OUT/<controller>.toml (the tuned scenario), "
        "OUT/<controller>_trials.csv and OUT/<controller>_convergence.png.",
    )
    p = _command(sub, "tune", about, scenario=False, seeds=("5", " to train on (default 5)"),
                 out="results/tune", plots="skip the convergence figure")  # fmt: skip
    p.add_argument(
        "controller", choices=[*SPACES, "all"],
        help="the controller to tune, or all of them by the same budget (tune_all)",
    )  # fmt: skip
    _scenario_argument(p)
    p.add_argument("--trials", type=int, default=200, help="the budget (default 200)")
    p.add_argument(
        "--max-trials", type=int, default=None,
        help="with all: while any study still improves in its last quarter, every study "
        "runs on to twice the budget, up to this (default twice --trials)",
    )  # fmt: skip
    p.add_argument("--sampler-seed", type=int, default=0, help="seed of the sampler")


def tune_command(args: argparse.Namespace) -> int:
    """``teleop-asp tune``.

    Parameters
    ----------
    args : argparse.Namespace
        ``controller`` (a name or ``all``), ``scenario``, ``trials``, ``max_trials``,
        ``seeds``, ``sampler_seed``, ``out`` and ``no_plots``.

    Returns
    -------
    int
    """
    from .tuning import SPACES, tune, tune_all, write_result

    out, base = _inputs(args)
    seeds = list(args.seeds)
    if args.controller == "all":
        results = tune_all(base, tuple(SPACES), args.trials, seeds, args.sampler_seed,
                           max_trials=args.max_trials, progress=True)  # fmt: skip
    else:
        r = tune(base, args.controller, args.trials, seeds, args.sampler_seed, progress=True)
        results = {r.controller: r}
    for r in results.values():  # every study's settings and trials first, then figures
        write_result(r, out, plot=False)
    if not args.no_plots:
        from .plots import plot_convergence

        for r in results.values():
            plot_convergence(r, out / f"{r.controller}_convergence.png")
    for r in results.values():
        starts = ", ".join(f"{k} {v:.4g}" for k, v in r.start_points.items())
        print(f"{r.controller}: best {r.best_value:.4g} after {r.trials} trials ({starts})")
        if r.improved_late:
            print(f"{r.controller}: still improving in the last quarter: rerun with --trials "
                  f"{2 * r.trials}")  # fmt: skip
    return 0


# --- teleop-asp ablate -----------------------------------------------------------------


def add_ablate_parser(sub: Any) -> None:
    """Add ``ablate`` to an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    about = (
        "A1 with each of its parts switched off or frozen, at three conditions",
        "Run A1 and each variant of it (teleop_asp.ablation.VARIANTS) at the scenario's "
        "wall, a 4x stiffer wall and a delay step 0.03 -> 0.15 s each way; write "
        "OUT/ablation.md (paired differences from the full scheme) and OUT/ablation.csv.",
    )
    _command(sub, "ablate", about, out="results/ablation",
             seeds=("100:120", " (default 100:120, held out from the tuning's 0-4)"))  # fmt: skip


def ablate_command(args: argparse.Namespace) -> int:
    """``teleop-asp ablate``.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario``, ``seeds`` and ``out``.

    Returns
    -------
    int
    """
    from .ablation import ablate, ablation_table, conditions
    from .benchmark import write_csv

    out, base = _inputs(args)
    seeds = list(args.seeds)
    parts = [f"# Ablation of A1 on {base.name}, seeds {seeds[0]}–{seeds[-1]}", ""]
    every: list[dict[str, Any]] = []
    for cond, s in conditions(base).items():
        rows = ablate(s, seeds)
        every += [{"condition": cond, **r} for r in rows]
        parts += [f"## {cond}", "", ablation_table(rows), ""]
    write_csv(every, out / "ablation.csv")
    return _report(out / "ablation.md", "\n".join(parts))


# --- teleop-asp benchmark --------------------------------------------------------------


def add_benchmark_parser(sub: Any) -> None:
    """Add ``benchmark`` to an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    about = (
        "every controller as printed and as tuned, on held-out seeds",
        "Run each controller's start points and its shipped tuned settings on the held-out "
        "seeds; write OUT/benchmark.md and OUT/benchmark.csv.",
    )
    _command(sub, "benchmark", about, scenario=False, seeds=("100:120", " (default 100:120)"),
             out="results/benchmark")  # fmt: skip


def benchmark_command(args: argparse.Namespace) -> int:
    """``teleop-asp benchmark``.

    Parameters
    ----------
    args : argparse.Namespace
        ``seeds`` and ``out``.

    Returns
    -------
    int
    """
    from .benchmark import benchmark, report, write_csv

    out = _out_dir(args.out)
    rows = benchmark(seeds=list(args.seeds))
    write_csv(rows, out / "benchmark.csv")
    return _report(out / "benchmark.md", report(rows))


# --- teleop-asp pareto -----------------------------------------------------------------


def add_pareto_parser(sub: Any) -> None:
    """Add ``pareto`` to an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    about = (
        "each controller's errors against the stiffest wall it holds, printed and tuned",
        "For each controller as printed, as paper_tuned where that differs, and as tuned, "
        "find the stiffest wall it keeps stable, and admissible, on every seed (a grid of 1 "
        "to 256 times the scenario's K_e, bisected twice past the last wall that held), "
        "beside its "
        "free-motion position and contact-force errors at the scenario's wall; write "
        "OUT/pareto.md, OUT/pareto.csv, OUT/pareto_walls.csv and OUT/pareto.png.",
    )
    _command(sub, "pareto", about, seeds=("100:120", " (default 100:120)"),
             out="results/pareto", plots="skip the figure")  # fmt: skip


def pareto_command(args: argparse.Namespace) -> int:
    """``teleop-asp pareto``.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario`` (the plant), ``seeds``, ``out``, ``no_plots``.

    Returns
    -------
    int
    """
    from .benchmark import write_csv
    from .pareto import pareto, pareto_table

    out, base = _inputs(args)
    summary, walls = pareto(seeds=list(args.seeds), base=base)
    write_csv(summary, out / "pareto.csv")
    write_csv(walls, out / "pareto_walls.csv")
    if not args.no_plots:
        from .plots import plot_pareto

        plot_pareto(summary, out / "pareto.png")
    seeds = list(args.seeds)
    head = (f"# Errors at the scenario's wall against the stiffest wall held, seeds "
            f"{seeds[0]}–{seeds[-1]}\n\n")  # fmt: skip
    return _report(out / "pareto.md", head + pareto_table(summary), "\n")


# --- teleop-asp analyse ----------------------------------------------------------------


def add_analyse_parser(sub: Any) -> None:
    """Add ``analyse`` to an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    about = (
        "the analyses beyond two RMSEs (energy, delays and operators, transparency, "
        "Z-width), printed and tuned",
        "Run every controller, printed and tuned, on the paper's active plant and on a "
        "damped one, and audit the energy the operator and the wall deliver to the "
        "teleoperator (OUT/energy.md, OUT/energy.csv); run each under other delay laws "
        "(correlated, heavy-tailed, a transport delay) and with an operator drawn per seed "
        "(OUT/conditions.md, .csv); drive each with a multisine intent against the wall and "
        "in free space and estimate the impedance the operator feels (OUT/transparency.md, "
        ".csv, .png; --transparency-seeds); docs/analysis.md.",
    )
    p = _command(sub, "analyse", about, seeds=("100:120", " (default 100:120)"),
                 out="results/analysis", plots="skip the figures")  # fmt: skip
    _seeds_option(p, "100:105", " whose spectra are averaged (default 100:105)",
                  flag="--transparency-seeds")  # fmt: skip
    p.add_argument("--zwidth", action="store_true",
                   help="also the Z-width of every controller, printed and tuned, for a light "
                   "and a firm grasp and hands off over --seeds (about 7 min on two cores): "
                   "OUT/zwidth.md, .csv, .png")  # fmt: skip


def analyse_command(args: argparse.Namespace) -> int:
    """``teleop-asp analyse``.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario`` (the plant), ``seeds``, ``out``.

    Returns
    -------
    int
    """
    from .analysis import (
        conditions_audit,
        conditions_paired,
        conditions_table,
        energy_audit,
        energy_table,
        transparency_audit,
        transparency_table,
    )
    from .benchmark import write_csv

    out, base = _inputs(args)
    seeds = list(args.seeds)
    rows = energy_audit(seeds=seeds, base=base)
    write_csv(rows, out / "energy.csv")
    head = (f"# Energy audit on {base.name}, seeds {seeds[0]}–{seeds[-1]}: the energy the "
            "operator and the wall deliver to the teleoperator\n\n")  # fmt: skip
    _report(out / "energy.md", head + energy_table(rows), "\n")
    crows = conditions_audit(seeds=seeds, base=base)
    write_csv(crows, out / "conditions.csv")
    head = (f"# Delays and operators on {base.name}, seeds {seeds[0]}–{seeds[-1]}: the mean "
            "benchmark score of the admissible runs (admissible runs)\n\n")  # fmt: skip
    body = (conditions_table(crows) + "\n\n## Tuned A1 against each tuned controller, per "
            "condition (benchmark score)\n\n" + conditions_paired(crows))  # fmt: skip
    _report(out / "conditions.md", head + body, "\n")
    if args.zwidth:
        from .analysis import zwidth_audit, zwidth_table

        wrows = zwidth_audit(seeds=seeds, base=base)
        write_csv(wrows, out / "zwidth.csv")
        if not args.no_plots:
            from .plots import plot_zwidth

            plot_zwidth(wrows, out / "zwidth.png")
        head = (f"# Z-width on {base.name}, seeds {seeds[0]}–{seeds[-1]}: the walls rendered "
                "stably on every seed\n\n")  # fmt: skip
        _report(out / "zwidth.md", head + zwidth_table(wrows), "\n")
    ts = list(args.transparency_seeds)
    zrows = transparency_audit(seeds=ts, base=base)
    write_csv(zrows, out / "transparency.csv")
    if not args.no_plots:
        from .plots import plot_transparency

        plot_transparency(zrows, out / "transparency.png")
    head = (f"# Transparency on {base.name}, seeds {ts[0]}–{ts[-1]} averaged: the impedance "
            "the operator feels against the environment's\n\n")  # fmt: skip
    return _report(out / "transparency.md", head + transparency_table(zrows), "\n")
