"""Master and slave as two real-time processes over UDP (docs/realtime.md).

:func:`run_master` and :func:`run_slave` run one side of a scenario in this process: its
controller on the simulated device (the master with the operator model, the slave against
the wall), at the scenario's tick on a Rust thread against absolute deadlines, the GIL
released, over a UDP link to the peer, the packets sent passed through the scenario's
channel model (``emulate``). Each returns a :class:`SideRun`: the side's arrays, its events
and the loop's and the link's figures (:attr:`SideRun.realtime`).

:func:`loopback` starts both sides as two processes (``python -m teleop_asp.cli master``
and ``slave``) on 127.0.0.1, from a common epoch, waits for both, and merges their logs
into one :class:`~teleop_asp.Run` with the columns of a simulated run, scored by
:meth:`~teleop_asp.Run.metrics` as one.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

from .errors import InputError, TeleopError
from .run import ARRAYS, Run, load
from .scenario import Scenario

__all__ = [
    "REALTIME_FIELDS",
    "SideRun",
    "add_parsers",
    "command",
    "free_ports",
    "loopback",
    "merge",
    "release",
    "run_master",
    "run_slave",
    "spawn_side",
    "write_realtime",
]

#: The fields every ``realtime.json`` holds (docs/realtime.md says what each means).
REALTIME_FIELDS: tuple[str, ...] = (
    "side",
    "ticks",
    "deadline_misses",
    "period_p50_us",
    "period_p99_us",
    "period_p999_us",
    "period_max_us",
    "packets_rx",
    "packets_accepted",
    "packets_rejected",
    "events",
    "realtime",
)

#: How long a side has to start and say it is ready, s.
READY_TIMEOUT = 60.0
#: The lead of the common epoch over the moment both sides are told it, s.
LEAD = 0.3


class SideRun(Run):
    """One side's run: a :class:`~teleop_asp.Run` of the side's arrays, with its figures.

    Parameters
    ----------
    scenario : Scenario
        The scenario the side ran (its duration the run's).
    arrays : mapping of str to array_like, shape (T,)
        The side's columns (``t`` and those of :data:`teleop_asp.run.ARRAYS` it has).
    realtime : mapping
        The loop's and the link's figures (:data:`REALTIME_FIELDS` and more); its numbers
        are also the run's :attr:`~teleop_asp.Run.counters`.
    fault : str or None, optional
        Why the controller stopped early, if it did.
    events : sequence of (tick, side, what), optional
        Safe-state entries and exits, the fault, a stop.
    """

    def __init__(
        self,
        scenario: Scenario,
        arrays: Mapping[str, npt.ArrayLike],
        realtime: Mapping[str, Any],
        *,
        fault: str | None = None,
        events: Iterable[tuple[int, str, str]] = (),
    ) -> None:
        super().__init__(scenario, arrays, _numbers(realtime), fault=fault, events=events)
        self._realtime = dict(realtime)

    @property
    def side(self) -> str:
        """``"master"`` or ``"slave"``."""
        return str(self._realtime.get("side", ""))

    @property
    def realtime(self) -> dict[str, Any]:
        """The loop's and the link's figures, as written to ``realtime.json``."""
        return self._realtime


def _numbers(stats: Mapping[str, Any]) -> dict[str, float]:
    """The plain numbers of ``stats`` (and one per reason of ``packets_rejected``)."""
    out: dict[str, float] = {}
    for k, v in stats.items():
        if isinstance(v, bool) or v is None:
            continue
        if isinstance(v, (int, float)):
            out[k] = v
    for reason, n in dict(stats.get("packets_rejected") or {}).items():
        out[f"packets_rejected_{reason}"] = n
    return out


def _run_side(
    side: str,
    scenario: Scenario,
    bind: str,
    peer: str,
    *,
    key_file: str | os.PathLike[str] | None,
    duration: float | None,
    emulate: bool,
    insecure: bool,
    start_at: float | None,
    spin: float,
    realtime: bool,
    device: str = "sim",
    hd_library: str | os.PathLike[str] | None = None,
) -> SideRun:
    from . import _core

    if not isinstance(scenario, Scenario):
        raise InputError(
            f"scenario must be a Scenario, not {type(scenario).__name__}", field="scenario"
        )
    s = scenario if duration is None else scenario.replace(duration=duration)
    s.validate()
    arrays, events, fault, stats = _core.run_node(
        side,
        s.to_dict(),
        bind,
        peer,
        key_file=_path_arg(key_file, "key_file"),
        emulate=emulate,
        insecure=insecure,
        start_at=start_at,
        spin=spin,
        realtime=realtime,
        device=device,
        hd_library=_path_arg(hd_library, "hd_library"),
    )
    return SideRun(s, arrays, stats, fault=fault, events=events)


def _path_arg(value: object, field: str) -> str | None:
    """``value`` as a str path (None stays None); an :class:`InputError` naming ``field``
    for anything but a str or a path-like giving a str."""
    if value is None:
        return None
    if isinstance(value, str):
        return value
    if isinstance(value, os.PathLike):
        p = os.fspath(value)
        if isinstance(p, str):
            return p
    raise InputError(
        f"{field} must be a str or a path, not {type(value).__name__}", field=field
    )


def run_master(
    scenario: Scenario,
    bind: str,
    peer: str,
    *,
    key_file: str | os.PathLike[str] | None = None,
    duration: float | None = None,
    emulate: bool = True,
    insecure: bool = False,
    start_at: float | None = None,
    spin: float = 0.0,
    realtime: bool = False,
    device: str = "sim",
    hd_library: str | os.PathLike[str] | None = None,
) -> SideRun:
    """Run the master of ``scenario`` in this process, talking to a slave over UDP.

    Parameters
    ----------
    scenario : Scenario
        The settings of both sides (the slave must run the same).
    bind, peer : str
        ``HOST:PORT`` of this side and of the slave.
    key_file : str or path-like or None, optional
        The pre-shared key (``head -c 32 /dev/urandom > link.key; chmod 600 link.key``:
        a key file that others may read is refused), the same file on both sides;
        ``None``: no key, loopback addresses only unless ``insecure``.
    duration : float or None, optional
        Overrides the scenario's (s).
    emulate : bool, optional
        Pass each packet sent through the scenario's forward channel model (delays, loss,
        ...) before it goes on the socket; off for a real network or ``tc netem``.
    insecure : bool, optional
        Allow a link without a key off the loopback addresses.
    start_at : float or None, optional
        The epoch of tick 0, in seconds of ``time.monotonic()``; give both sides the same
        one. ``None``: when the loop starts.
    spin : float, optional
        Spin this long (s) before each tick instead of sleeping (keeps a core busy).
    realtime : bool, optional
        Ask for ``SCHED_FIFO`` and locked memory (``realtime["realtime"]`` says what was
        granted).
    device : str, optional
        ``"sim"`` (the simulated joint with its operator) or ``"openhaptics"`` (joint 1
        of a Touch/Phantom through OpenHaptics' HD library, the controller stepped in
        HD's servo callback at 1 kHz; ``start_at`` and ``spin`` are then not used).
    hd_library : str or path-like or None, optional
        The HD library for ``"openhaptics"`` (default ``libHD.so`` on the loader's path).

    Returns
    -------
    SideRun
        The master's arrays (shape (T,) each), events and figures. A signal whose handler
        raises (Ctrl-C) stops the run cleanly: the log so far, ``realtime["interrupted"]``
        true.

    Raises
    ------
    ConfigError
        For an invalid scenario, address, key file or duration, an address that cannot
        be bound, or an HD library or device that cannot be opened (``.field`` names
        which: ``"hd_library"``, ``"device"``).
    InputError
        For a ``key_file`` or ``hd_library`` that is neither a str nor a path.
    """
    return _run_side(
        "master",
        scenario,
        bind,
        peer,
        key_file=key_file,
        duration=duration,
        emulate=emulate,
        insecure=insecure,
        start_at=start_at,
        spin=spin,
        realtime=realtime,
        device=device,
        hd_library=hd_library,
    )


def run_slave(
    scenario: Scenario,
    bind: str,
    peer: str,
    *,
    key_file: str | os.PathLike[str] | None = None,
    duration: float | None = None,
    emulate: bool = True,
    insecure: bool = False,
    start_at: float | None = None,
    spin: float = 0.0,
    realtime: bool = False,
    device: str = "sim",
    hd_library: str | os.PathLike[str] | None = None,
) -> SideRun:
    """Run the slave of ``scenario`` in this process, talking to a master over UDP.

    Parameters
    ----------
    scenario : Scenario
    bind, peer : str
        ``HOST:PORT`` of this side and of the master.
    key_file, duration, emulate, insecure, start_at, spin, realtime, device, hd_library
        As :func:`run_master` (``emulate`` passes the feedback packets through the
        scenario's feedback channel model).

    Returns
    -------
    SideRun
        The slave's arrays (shape (T,) each), events and figures.

    Raises
    ------
    ConfigError
        As :func:`run_master`.
    """
    return _run_side(
        "slave",
        scenario,
        bind,
        peer,
        key_file=key_file,
        duration=duration,
        emulate=emulate,
        insecure=insecure,
        start_at=start_at,
        spin=spin,
        realtime=realtime,
        device=device,
        hd_library=hd_library,
    )


def merge(master: Run, slave: Run, scenario: Scenario) -> Run:
    """One run from the logs of the two sides, with the columns of a simulated run.

    Each column comes from the side that has it; a side that stopped early (killed, say)
    is padded with NaN to the longer one's length. ``t`` is ``k·dt``.

    Parameters
    ----------
    master, slave : Run
        The two sides' runs (:class:`SideRun`, or loaded from their ``run.npz``).
    scenario : Scenario
        The scenario both ran (its duration the run's).

    Returns
    -------
    Run
        Arrays of shape (T,) in the order of :data:`teleop_asp.run.ARRAYS`; counters of
        both sides prefixed ``master_`` and ``slave_``; the events of both in tick order;
        the fault of either.
    """
    n = max(len(master), len(slave))
    arrays: dict[str, npt.NDArray[np.float64]] = {"t": np.arange(n, dtype=np.float64) * scenario.dt}
    for name in ARRAYS:
        if name == "t":
            continue
        src = master if name in master else slave if name in slave else None
        if src is None:
            continue
        col = np.full(n, math.nan)
        a = src[name]
        col[: len(a)] = a
        arrays[name] = col
    counters: dict[str, float] = {}
    for side, r in (("master", master), ("slave", slave)):
        counters.update({f"{side}_{k}": v for k, v in r.counters.items()})
    events = sorted(
        ((e["tick"], e["side"], e["what"]) for e in (*master.events, *slave.events)),
        key=lambda e: e[0],
    )
    faults = [
        f"{side}: {r.fault}"
        for side, r in (("master", master), ("slave", slave))
        if r.fault is not None
    ]
    return Run(scenario, arrays, counters, fault="; ".join(faults) or None, events=events)


def free_ports(n: int = 2, host: str = "127.0.0.1") -> list[int]:
    """``n`` UDP ports free on ``host`` now (bound to port 0 and released).

    Parameters
    ----------
    n : int, optional
    host : str, optional

    Returns
    -------
    list of int
    """
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((host, 0))
            socks.append(s)
        return [int(s.getsockname()[1]) for s in socks]
    finally:
        for s in socks:
            s.close()


def spawn_side(
    side: str,
    scenario_path: str | os.PathLike[str],
    bind: str,
    peer: str,
    out: str | os.PathLike[str],
    *,
    duration: float | None = None,
    key_file: str | os.PathLike[str] | None = None,
    emulate: bool = True,
    extra: Sequence[str] = (),
) -> subprocess.Popen[str]:
    """Start ``python -m teleop_asp.cli SIDE`` waiting for its epoch (:func:`release`).

    Parameters
    ----------
    side : str
        ``"master"`` or ``"slave"``.
    scenario_path : str or path-like
        A ``.toml`` file of the scenario.
    bind, peer : str
        ``HOST:PORT``.
    out : str or path-like
        Where it writes ``run.npz``, ``realtime.json`` and ``scenario.toml``.
    duration : float or None, optional
    key_file : str or path-like or None, optional
    emulate : bool, optional
    extra : sequence of str, optional
        More arguments.

    Returns
    -------
    subprocess.Popen
        With text pipes on stdin and stdout (it prints ``ready``, then waits for
        ``go EPOCH``), stderr to a file ``out/stderr.txt``.
    """
    cmd = [
        sys.executable,
        "-m",
        "teleop_asp.cli",
        side,
        os.fspath(scenario_path),
        "--bind",
        bind,
        "--peer",
        peer,
        "--out",
        os.fspath(out),
        "--sync-stdin",
        "--emulate",
        "on" if emulate else "off",
        *extra,
    ]
    if duration is not None:
        cmd += ["--duration", repr(float(duration))]
    if key_file is not None:
        cmd += ["--key-file", os.fspath(key_file)]
    Path(out).mkdir(parents=True, exist_ok=True)
    err = (Path(out) / "stderr.txt").open("w")
    try:
        return subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, text=True
        )
    finally:
        err.close()


def _readline(stream: IO[str], deadline: float) -> str:
    import selectors

    with selectors.DefaultSelector() as sel:
        sel.register(stream, selectors.EVENT_READ)
        if not sel.select(max(0.0, deadline - time.monotonic())):
            return ""
    return stream.readline()


def release(
    procs: Iterable[subprocess.Popen[str]], lead: float = LEAD, timeout: float = READY_TIMEOUT
) -> float:
    """Wait until every process of :func:`spawn_side` is ready, then give all the same
    epoch, ``lead`` seconds ahead.

    Parameters
    ----------
    procs : iterable of subprocess.Popen
    lead : float, optional
        s.
    timeout : float, optional
        How long each may take to be ready, s.

    Returns
    -------
    float
        The epoch, s of ``time.monotonic()``.

    Raises
    ------
    TeleopError
        If one exits or is not ready in time.
    """
    ps = list(procs)
    deadline = time.monotonic() + timeout
    for p in ps:
        assert p.stdout is not None
        line = _readline(p.stdout, deadline).strip()
        if line != "ready":
            raise TeleopError(f"a side did not start (said {line!r}, exit {p.poll()})")
    epoch = time.monotonic() + lead
    for p in ps:
        assert p.stdin is not None
        p.stdin.write(f"go {epoch!r}\n")
        p.stdin.flush()
    return epoch


def write_realtime(path: str | os.PathLike[str], realtime: Mapping[str, Any]) -> Path:
    """Write a side's figures as JSON (non-finite numbers as null).

    Parameters
    ----------
    path : str or path-like
    realtime : mapping
        :attr:`SideRun.realtime`.

    Returns
    -------
    Path
    """
    p = Path(path)
    p.write_text(json.dumps(_jsonable(dict(realtime)), indent=2, sort_keys=True) + "\n")
    return p


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def loopback(
    scenario: Scenario,
    duration: float | None = None,
    out: str | os.PathLike[str] | None = None,
    *,
    key_file: str | os.PathLike[str] | None = None,
    emulate: bool = True,
    plots: bool = False,
    realtime: bool = False,
) -> Run:
    """Run both sides as two processes on 127.0.0.1 and merge their logs.

    Parameters
    ----------
    scenario : Scenario
    duration : float or None, optional
        Overrides the scenario's (s).
    out : str or path-like or None, optional
        Directory for ``scenario.toml``, ``master/`` and ``slave/`` (each with
        ``run.npz``, ``realtime.json`` and ``stderr.txt``), the merged ``run.npz``,
        ``metrics.json`` and, with ``plots``, the figures (the run's, and
        ``period_histogram.png``: :func:`teleop_asp.plots.plot_period_histogram`);
        ``None``: a temporary one, removed.
    key_file : str or path-like or None, optional
        A key for both sides.
    emulate : bool, optional
        Emulate the scenario's channel on the sending sides.
    plots : bool, optional
        Write the figures into ``out``.
    realtime : bool, optional
        Have both sides ask for ``SCHED_FIFO`` and locked memory.

    Returns
    -------
    Run
        The merged run (:func:`merge`), with the scenario of the given duration.

    Raises
    ------
    TeleopError
        If a side fails (its stderr quoted) or does not start.
    ConfigError
        For an invalid scenario.
    """
    if not isinstance(scenario, Scenario):
        raise InputError(
            f"scenario must be a Scenario, not {type(scenario).__name__}", field="scenario"
        )
    s = scenario if duration is None else scenario.replace(duration=duration)
    s.validate()
    with tempfile.TemporaryDirectory(prefix="teleop-loopback-") as tmp:
        root = Path(tmp) if out is None else Path(out)
        root.mkdir(parents=True, exist_ok=True)
        path = root / "scenario.toml"
        s.save(path)
        pm, ps = free_ports(2)
        addr = {"master": f"127.0.0.1:{pm}", "slave": f"127.0.0.1:{ps}"}
        procs: dict[str, subprocess.Popen[str]] = {}
        try:
            for side, other in (("master", "slave"), ("slave", "master")):
                procs[side] = spawn_side(
                    side,
                    path,
                    addr[side],
                    addr[other],
                    root / side,
                    key_file=key_file,
                    emulate=emulate,
                    extra=["--realtime"] if realtime else [],
                )
            release(procs.values())
            _wait_all(procs.values(), s.duration + 60.0)
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                p.wait()
                for f in (p.stdin, p.stdout):
                    if f is not None:
                        with contextlib.suppress(OSError):
                            f.close()
        for side, p in procs.items():
            if p.returncode != 0:
                tail = (root / side / "stderr.txt").read_text()[-2000:]
                raise TeleopError(f"the {side} exited with {p.returncode}: {tail.strip()}")
        sides = {side: load(root / side / "run.npz") for side in procs}
        run = merge(sides["master"], sides["slave"], s)
        m = run.metrics()
        (root / "metrics.json").write_text(
            json.dumps(_jsonable(m), indent=2, sort_keys=True) + "\n"
        )
        run.save(root / "run.npz")
        if plots:
            from .plots import plot_period_histogram

            run.plot(root)
            plot_period_histogram(
                [root / side / "realtime.json" for side in ("master", "slave")],
                root / "period_histogram.png",
            )
    return run


def _wait_all(procs: Iterable[subprocess.Popen[str]], timeout: float) -> None:
    """Wait for every process; a Ctrl-C meanwhile (which reached them too) waits on."""
    deadline = time.monotonic() + timeout
    for p in procs:
        while True:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
                break
            except KeyboardInterrupt:
                continue
            except subprocess.TimeoutExpired:
                raise TeleopError(f"a side did not finish within {timeout:.0f} s") from None


# --- the command line ---------------------------------------------------------------------


def _duration(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, not {text!r}")
    return v


def add_parsers(sub: Any) -> None:
    """Add ``master``, ``slave`` and ``loopback`` to an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    for side, other in (("master", "slave"), ("slave", "master")):
        p = sub.add_parser(
            side,
            help=f"run the {side} as a real-time process over UDP",
            description=f"Run the {side} of SCENARIO on a device (the simulated joint, or a "
            "Touch/Phantom through OpenHaptics) at the "
            f"scenario's tick, talking to the {other} over UDP (docs/realtime.md). "
            "SIGINT or SIGTERM ramps it to its hold, writes its log and exits 0.",
        )
        p.add_argument("scenario", help="name or .toml file")
        p.add_argument("--bind", required=True, metavar="HOST:PORT", help="local address")
        p.add_argument("--peer", required=True, metavar="HOST:PORT", help=f"the {other}'s address")
        p.add_argument(
            "--duration",
            type=_duration,
            default=None,
            metavar="S",
            help="run length, s (default: the scenario's)",
        )
        p.add_argument(
            "--device",
            choices=["sim", "openhaptics"],
            default="sim",
            help="device backend: the simulated joint, or joint 1 of a Touch/Phantom "
            "through OpenHaptics (docs/realtime.md)",
        )
        p.add_argument(
            "--hd-library",
            default=None,
            metavar="PATH",
            help="the OpenHaptics HD library for --device openhaptics (default: libHD.so)",
        )
        p.add_argument(
            "--key-file",
            default=None,
            metavar="PATH",
            help="pre-shared key, the same file on both sides (default: none, "
            "loopback addresses only)",
        )
        p.add_argument(
            "--insecure",
            action="store_true",
            help="allow a link without a key off the loopback addresses",
        )
        p.add_argument(
            "--emulate",
            choices=["on", "off"],
            default="on",
            help="pass the packets sent through the scenario's channel model",
        )
        p.add_argument(
            "--realtime",
            action="store_true",
            help="ask for SCHED_FIFO and locked memory (reported, never required)",
        )
        p.add_argument(
            "--spin-us",
            type=float,
            default=0.0,
            metavar="US",
            help="spin this long before each tick (keeps a core busy)",
        )
        p.add_argument(
            "--out",
            default=None,
            metavar="DIR",
            help="write run.npz, realtime.json and scenario.toml here (default: nothing written)",
        )
        # For loopback and the tests: say "ready", then take the epoch from stdin.
        p.add_argument("--sync-stdin", action="store_true", help=argparse.SUPPRESS)
    p = sub.add_parser(
        "loopback",
        help="run master and slave as two processes on 127.0.0.1",
        description="Start the master and the slave of SCENARIO as two processes on "
        "127.0.0.1 from a common epoch, wait for both, merge their logs into one run and "
        "write OUT/metrics.json, OUT/run.npz, the figures, and OUT/master/realtime.json, "
        "OUT/slave/realtime.json.",
    )
    p.add_argument("scenario", nargs="?", default="paper_tuned", help="name or .toml file")
    p.add_argument(
        "--duration",
        type=_duration,
        default=None,
        metavar="S",
        help="run length, s (default: the scenario's)",
    )
    p.add_argument("--key-file", default=None, metavar="PATH", help="a key for both sides")
    p.add_argument(
        "--emulate",
        choices=["on", "off"],
        default="on",
        help="emulate the scenario's channel on the sending sides",
    )
    p.add_argument("--out", default="results/loopback", help="output directory")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="have both sides ask for SCHED_FIFO and locked memory",
    )


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _side_command(args: argparse.Namespace) -> int:
    from .experiment import load_scenario

    s = load_scenario(args.scenario)
    if args.duration is not None:
        s = s.replace(duration=args.duration)
    out = None if args.out is None else Path(args.out)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    if args.key_file is None:
        print(
            f"teleop-asp {args.command}: warning: no --key-file: the link is not authenticated",
            file=sys.stderr,
        )
    signal.signal(signal.SIGTERM, _interrupt)
    start_at = None
    if args.sync_stdin:
        print("ready", flush=True)
        word, _, value = sys.stdin.readline().partition(" ")
        try:
            start_at = float(value)
        except ValueError:
            start_at = math.nan
        if word != "go" or not math.isfinite(start_at):
            raise InputError("expected 'go EPOCH' on stdin", field="sync_stdin")
    fn = run_master if args.command == "master" else run_slave
    run = fn(
        s,
        args.bind,
        args.peer,
        key_file=args.key_file,
        emulate=args.emulate == "on",
        insecure=args.insecure,
        start_at=start_at,
        spin=args.spin_us * 1e-6,
        realtime=args.realtime,
        device=args.device,
        hd_library=args.hd_library,
    )
    rt = run.realtime
    if out is not None:
        s.save(out / "scenario.toml")
        run.save(out / "run.npz")
        write_realtime(out / "realtime.json", rt)
    print(
        f"{args.command}: {rt['ticks']} ticks, {rt['deadline_misses']} deadline misses, "
        f"period p50/p99/p99.9/max {_us(rt['period_p50_us'])}/{_us(rt['period_p99_us'])}/"
        f"{_us(rt['period_p999_us'])}/{_us(rt['period_max_us'])} us, "
        f"{rt['packets_accepted']}/{rt['packets_rx']} datagrams accepted"
        + (", interrupted" if rt["interrupted"] else ""),
        flush=True,
    )
    return 0


def _us(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.0f}"


def _loopback_command(args: argparse.Namespace) -> int:
    from .experiment import _out_dir, load_scenario

    out = _out_dir(args.out)
    s = load_scenario(args.scenario)
    run = loopback(
        s,
        args.duration,
        out,
        key_file=args.key_file,
        emulate=args.emulate == "on",
        plots=not args.no_plots,
        realtime=args.realtime,
    )
    m = run.metrics()
    for side in ("master", "slave"):
        rt = json.loads((out / side / "realtime.json").read_text())
        print(
            f"{side}: {rt['ticks']} ticks, {rt['deadline_misses']} deadline misses, "
            f"period p50/p99/p99.9/max {_us(rt['period_p50_us'])}/"
            f"{_us(rt['period_p99_us'])}/{_us(rt['period_p999_us'])}/"
            f"{_us(rt['period_max_us'])} us, {rt['packets_accepted']}/{rt['packets_rx']} "
            "datagrams accepted"
        )
    print(
        f"stable: {m['stable']}, position RMSE {m['pos_rmse'] * 1e3:.3g} mrad, contact "
        f"force RMSE {m['force_rmse_contact'] * 1e3:.3g} mN·m -> {out}/"
    )
    return 0


def command(args: argparse.Namespace) -> int:
    """``teleop-asp master``, ``slave`` or ``loopback`` with parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        From the parsers of :func:`add_parsers`.

    Returns
    -------
    int
        Exit status: 0 (also after a clean stop on SIGINT or SIGTERM).
    """
    if args.command == "loopback":
        return _loopback_command(args)
    return _side_command(args)
