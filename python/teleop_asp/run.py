"""Running a scenario: :class:`Teleop`, and what a run returns, :class:`Run`.

``Teleop(scenario).run()`` hands ``scenario.to_dict()`` to the Rust core
(``teleop_asp._core.simulate``), which simulates the whole run, and wraps the per-tick
arrays and the counters it returns in a :class:`Run`: attribute access to every array,
the scores (:meth:`Run.metrics`, docs/metrics.md), the figures (:meth:`Run.plot`) and an
exact ``.npz`` round trip (:meth:`Run.save`, :func:`load`).
"""

from __future__ import annotations

import copy
import json
import re
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import metrics as _metrics
from ._npz import NPY_HEADER_MAX, Archive, BadArchiveError
from .errors import ConfigError, InputError, TeleopError
from .scenario import Scenario

__all__ = ["ARRAYS", "MAX_LOAD_BYTES", "MAX_TEXT_CHARS", "Run", "Teleop", "load"]

FloatArray = npt.NDArray[np.float64]

#: The arrays a simulated run holds, shape (T,), SI units, with their meaning.
ARRAYS: dict[str, str] = {
    "t": "time of the tick (s)",
    "q_intent": "the operator's intended position (rad)",
    "q_m": "true master position (rad)",
    "qd_m": "true master velocity (rad/s)",
    "q_s": "true slave position (rad)",
    "qd_s": "true slave velocity (rad/s)",
    "q_m_meas": "master encoder reading (rad)",
    "q_s_meas": "slave encoder reading (rad)",
    "q_m_hat": "master IEAOB position estimate (rad)",
    "qd_m_hat": "master IEAOB velocity estimate (rad/s)",
    "q_s_hat": "slave IEAOB position estimate (rad)",
    "qd_s_hat": "slave IEAOB velocity estimate (rad/s)",
    "q_m_recv": "master position estimate as held at the slave, NaN before the first (rad)",
    "qd_m_recv": "master velocity estimate as held at the slave, NaN before the first (rad/s)",
    "t_h": "true operator torque (N·m)",
    "t_e": "true environment torque, >= 0 pushing back (N·m)",
    "t_h_hat": "operator torque estimate of the master IEAOB (N·m)",
    "t_e_hat": "environment torque estimate of the slave IEAOB (N·m)",
    "t_e_recv": "slave's T̂_e as held at the master (N·m)",
    "t_ve": "VIM predicted environment torque T̂_ve (N·m)",
    "t_ve_delayed": "T̂_ve(t − τ̂) (N·m)",
    "t_fb": "torque fed back to the master (N·m)",
    "t_sliding": "sliding-mode torque (36) (N·m)",
    "sigma": "sliding surface (33) (N·m·s)",
    "t_m": "torque applied to the master (N·m)",
    "t_s": "torque applied to the slave (N·m)",
    "t1_true": "forward delay drawn for the packet sent this tick, NaN if lost (s)",
    "t2_true": "feedback delay drawn for the packet sent this tick, NaN if lost (s)",
    "t1_eff": "age of the freshest forward packet held at the slave, NaN before the first (s)",
    "t2_eff": "age of the freshest feedback packet held at the master, NaN before the first (s)",
    "rtt_eff": "age of the master sample echoed in the freshest feedback packet (s)",
    "tau_hat": "delay observer estimate of the round trip (s)",
    "m_hat_m": "master IEAOB inertia estimate (kg·m²)",
    "vv_hat_m": "master IEAOB viscous friction estimate (N·m·s/rad)",
    "vc_hat_m": "master IEAOB Coulomb friction estimate (N·m)",
    "m_sd_m": "std of the master IEAOB inertia estimate, from its P (kg·m²)",
    "vv_sd_m": "std of the master IEAOB viscous friction estimate, from its P (N·m·s/rad)",
    "vc_sd_m": "std of the master IEAOB Coulomb friction estimate, from its P (N·m)",
    "m_hat_s": "slave IEAOB inertia estimate (kg·m²)",
    "vv_hat_s": "slave IEAOB viscous friction estimate (N·m·s/rad)",
    "vc_hat_s": "slave IEAOB Coulomb friction estimate (N·m)",
    "m_sd_s": "std of the slave IEAOB inertia estimate, from its P (kg·m²)",
    "vv_sd_s": "std of the slave IEAOB viscous friction estimate, from its P (N·m·s/rad)",
    "vc_sd_s": "std of the slave IEAOB Coulomb friction estimate, from its P (N·m)",
    "m_hat_v": "VIM IEAOB inertia estimate (kg·m²)",
    "vv_hat_v": "VIM IEAOB viscous friction estimate (N·m·s/rad)",
    "vc_hat_v": "VIM IEAOB Coulomb friction estimate (N·m)",
    "m_sd_v": "std of the VIM IEAOB inertia estimate, from its P (kg·m²)",
    "vv_sd_v": "std of the VIM IEAOB viscous friction estimate, from its P (N·m·s/rad)",
    "vc_sd_v": "std of the VIM IEAOB Coulomb friction estimate, from its P (N·m)",
    "qdd_hat_m": "acceleration of the master IEAOB's model (rad/s²)",
    "qdd_hat_s": "acceleration of the slave IEAOB's model (rad/s²)",
    "qdd_hat_v": "acceleration of the VIM IEAOB's model (rad/s²)",
    "qd_hat_v": "VIM IEAOB velocity estimate (rad/s)",
    "q_v": "VIM virtual slave position (rad)",
    "qd_v": "VIM virtual slave velocity (rad/s)",
    "ke_hat": "VIM identified wall stiffness (N·m/rad)",
    "xc_hat": "VIM identified wall position, NaN while none is identified (rad)",
    "be_hat": "VIM identified wall damping (N·m·s/rad)",
    "contact": "1.0 when the true slave is beyond the wall, else 0.0",
    "safe_m": "master safe state: 0 normal, 1 silence, 2 slave hears nothing, 3 sensor lost, "
    "4 system fault state; NaN for a controller without a watchdog",
    "safe_s": "slave safe state, coded as safe_m",
    "t_m_cmd": "torque the master controller (or the system's fault state) commanded, before "
    "the device's saturation (N·m)",
    "t_s_cmd": "torque commanded to the slave, before the device's saturation (N·m)",
}

#: The arrays an A1 run records (a comparison controller's, less metrics.A1_ONLY).
_RECORDED = frozenset(ARRAYS)

# Keys of a saved run that are not arrays; names of arrays must not clash with them, nor
# with the parameters of numpy.savez_compressed.
_META = ("__scenario__", "__counters__", "__version__")
_OPTIONAL_META = ("__fault__", "__events__")  # absent from files of before they existed
_RESERVED = frozenset(("file", "allow_pickle"))


class Run:
    """One simulated run: per-tick arrays, the scenario that made them, and counters.

    Every array is an attribute (``run.q_s``) and an item (``run["q_s"]``); ``run.names``
    lists them and ``len(run)`` is the number of ticks ``T``. A simulated run holds the
    arrays of :data:`ARRAYS`; a run built by hand may hold any, but ``t`` is required.

    Parameters
    ----------
    scenario : Scenario
        The settings of the run (validated here).
    arrays : mapping of str to array_like, shape (T,)
        Per-tick arrays, converted to float64; names must be identifiers not starting
        with ``_``.
    counters : mapping of str to number
        Event counts and totals of the run (detections, losses, ...), kept as given.
    fault : str or None, optional
        Why the controllers stopped before the end (a numerical failure their recoveries
        could not mend), as the simulation reported it; ``None`` for a run that went to
        the end.
    events : sequence of (tick, side, what), optional
        What happened during the run, in order (see :attr:`events`).

    Raises
    ------
    InputError
        If an array is not 1-D or numeric, the lengths differ (``.field`` the first array
        that differs), ``t`` is missing, or a name is not allowed.
    ConfigError
        If the scenario does not validate.
    """

    def __init__(
        self,
        scenario: Scenario,
        arrays: Mapping[str, npt.ArrayLike],
        counters: Mapping[str, float] | None = None,
        *,
        fault: str | None = None,
        events: Iterable[tuple[int, str, str]] = (),
    ) -> None:
        if not isinstance(scenario, Scenario):
            raise InputError(
                f"scenario must be a Scenario, not {type(scenario).__name__}", field="scenario"
            )
        scenario.validate()
        self._init(scenario, arrays, counters, fault, events)

    @classmethod
    def _simulated(cls, scenario: Scenario, result: Sequence[Any]) -> Run:
        """The run the core has just simulated from ``scenario``, which it was validated
        for, from the core's ``(arrays, counters, fault message or None, events)``: every
        check of :class:`Run` but validating the scenario again (2–3 ms)."""
        fault = result[2] if len(result) > 2 else None
        events = result[3] if len(result) > 3 else ()
        run = cls.__new__(cls)
        run._init(scenario, result[0], result[1], fault, events)
        return run

    def _init(
        self,
        scenario: Scenario,
        arrays: Mapping[str, npt.ArrayLike],
        counters: Mapping[str, float] | None,
        fault: str | None,
        events: Iterable[tuple[int, str, str]],
    ) -> None:
        out: dict[str, FloatArray] = {}
        n: int | None = None
        first = ""
        for name, x in arrays.items():
            if not (isinstance(name, str) and name.isidentifier()) or name.startswith("_"):
                raise InputError(
                    f"array name {name!r} must be an identifier not starting with '_'",
                    field=str(name),
                )
            if name in _RESERVED:
                raise InputError(f"array name {name!r} is reserved", field=name)
            try:
                a = np.asarray(x, dtype=np.float64)
            except (TypeError, ValueError, OverflowError) as exc:  # 10**400 overflows
                raise InputError(f"array {name!r} is not numeric: {exc}", field=name) from exc
            if a.ndim != 1:
                raise InputError(f"array {name!r} must be 1-D, got shape {a.shape}", field=name)
            if n is None:
                n, first = a.shape[0], name
            elif a.shape[0] != n:
                raise InputError(
                    f"array {name!r} has {a.shape[0]} ticks, {first!r} has {n}: all arrays "
                    "must have the same length",
                    field=name,
                )
            out[name] = a
        if "t" not in out:
            raise InputError("a run needs the array 't' (time of each tick)", field="t")
        self._scenario = scenario
        self._arrays = out
        self._counters: dict[str, float] = dict(counters or {})
        if fault is not None and not isinstance(fault, str):
            raise InputError(f"fault must be a str or None, not {fault!r}", field="fault")
        self._fault = fault
        evs: list[dict[str, Any]] = []
        for e in events:
            try:
                tick, side, what = e
                evs.append(
                    {"tick": int(tick), "t": int(tick) * scenario.dt, "side": str(side),
                     "what": str(what)}
                )
            except (TypeError, ValueError, OverflowError) as exc:  # int(inf) overflows
                raise InputError(
                    f"an event must be (tick, side, what), not {e!r}", field="events"
                ) from exc
        self._events = evs

    # --- access -------------------------------------------------------------------------

    @property
    def scenario(self) -> Scenario:
        """The settings of the run."""
        return self._scenario

    @property
    def counters(self) -> dict[str, float]:
        """Event counts and totals of the run, as the simulation returned them."""
        return self._counters

    @property
    def fault(self) -> str | None:
        """Why the controllers stopped early, or ``None`` if the run went to the end."""
        return self._fault

    @property
    def events(self) -> list[dict[str, Any]]:
        """What happened, in order: dicts of ``tick``, ``t`` (s), ``side``
        (``"master"``, ``"slave"``, ``"system"``) and ``what`` (``"safe:silence"``,
        ``"safe:peer_silent"``, ``"safe:sensor"``, ``"resume"``, ``"fault"``;
        ``docs/faults.md``)."""
        return self._events

    @property
    def names(self) -> list[str]:
        """Names of the arrays, in the order they were given."""
        return list(self._arrays)

    @property
    def t(self) -> FloatArray:
        """Time of each tick (s), shape (T,)."""
        return self._arrays["t"]

    @property
    def arrays(self) -> dict[str, FloatArray]:
        """The arrays by name (a new dict of the same arrays)."""
        return dict(self._arrays)

    def __getattr__(self, name: str) -> FloatArray:
        if name.startswith("_"):  # also while unpickling, before __init__
            raise AttributeError(name)
        try:
            return self._arrays[name]
        except KeyError:
            raise AttributeError(f"this run has no array {name!r}") from None

    def __getitem__(self, name: str) -> FloatArray:
        try:
            return self._arrays[name]
        except KeyError:
            raise KeyError(f"this run has no array {name!r}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._arrays

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return int(self._arrays["t"].shape[0])

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(self._arrays))

    def __repr__(self) -> str:
        fault = f", fault {self._fault!r}" if self._fault else ""
        return (
            f"<Run {self._scenario.name!r}: {len(self)} ticks, {len(self._arrays)} arrays, "
            f"{len(self._counters)} counters{fault}>"
        )

    # --- scores, figures, files ---------------------------------------------------------

    def metrics(self, *, reference: bool = False, **options: float) -> dict[str, Any]:
        """The scores of the run (docs/metrics.md, :func:`teleop_asp.metrics.compute`).

        Parameters
        ----------
        reference : bool, optional
            Score with :func:`teleop_asp.metrics.compute`, the NumPy reference twin, even
            where the core could (see the notes): the scores of the committed results
            (``docs/results``), which the core's match to the last bits only.
        **options : float
            The scoring options of :func:`teleop_asp.metrics.compute`, by name (its
            defaults where left out): ``osc_threshold`` (``stable`` requires ``osc_rms``
            below this, rad), ``pe_window`` and ``pe_hop`` (length and spacing of the
            windows of the persistence-of-excitation Gram, s), ``pe_tol`` (smallest
            eigenvalue above which a window counts as excited).

        Returns
        -------
        dict
            Position and force tracking (``pos_rmse``, ``pos_rmse_free``,
            ``pos_rmse_contact``, ``force_rmse_contact``, ``force_rmse_contact_rel``),
            estimate errors (``t_h_est_rmse``, ``t_e_est_rmse``, ``tau_bias``,
            ``tau_abs_err_mean``, ``master_param_rel_err``, ``slave_param_rel_err``,
            ``vim_param_rel_err``), effort and chattering (``effort``, ``effort_m``,
            ``effort_s``, ``chattering``, ``chattering_m``, ``chattering_s``), stability
            (``max_abs_q``, ``osc_rms``, ``finite``, ``stable``), the benchmark's
            (``drag_free``, ``saturation``, ``admissible``, ``benchmark_score``),
            excitation (``pe_min_eig``, ``pe_min_eig_by_observer``,
            ``pe_excited_fraction``), ``counters`` and ``fault`` (:attr:`fault`). The
            ticks after a fault are scored too (docs/metrics.md).

        Raises
        ------
        InputError
            If an array the scores need is missing.

        Notes
        -----
        A run that holds exactly the arrays its controller records (a simulated or loaded
        run) is scored by the core (``_core.score_arrays``, the scores a Monte-Carlo
        computes as it runs); any other run by :func:`teleop_asp.metrics.compute`, its
        reference twin (equal to relative 1e-9, ``tests/test_core_scores.py``).
        """
        out = None if reference else self._core_metrics(options)
        if out is None:
            out = _metrics.compute(self._arrays, self._scenario, self._counters, **options)
        out["fault"] = self._fault
        return out

    def _core_metrics(self, options: Mapping[str, float]) -> dict[str, Any] | None:
        """The core's scores of the run, or ``None`` where :func:`metrics.compute` must
        score it (a run built by hand with other arrays, a fault tick that is no int)."""
        from . import _core

        settings = _metrics.check_options(**options)  # a bad option: compute's errors
        a1 = self._scenario.controller in _metrics.A1_CONTROLLERS
        if set(self._arrays) != (_RECORDED if a1 else _RECORDED - _metrics.A1_ONLY):
            return None
        fault_tick = self._counters.get("fault_tick", -1)
        try:
            tick = int(fault_tick)
        except (TypeError, ValueError, OverflowError):
            return None
        if tick != fault_tick or not -(2**63) <= tick < 2**63:
            return None
        out: dict[str, Any] = _core.score_arrays(
            self._scenario.to_dict(), self._arrays, tick, **settings
        )
        out["counters"] = dict(self._counters)
        return out

    def plot(
        self, path: str | Path, *, dpi: int = 120, fig4_name: str | None = None
    ) -> list[Path]:
        """Write the figures of the run (Figs. 4–6 of the paper, and the delay) as PNG.

        Parameters
        ----------
        path : str or Path
            Directory, created if missing.
        dpi : int, optional
            Resolution.
        fig4_name : str or None, optional
            Another file name for Fig. 4 (the moment a fault stopped the controllers is
            marked on it).

        Returns
        -------
        list of Path
            ``fig4_position_force.png``, ``fig5_parameters.png``,
            ``fig6_vim_parameters.png``, ``delay.png`` in ``path`` (a comparison
            controller's run has no parameter estimates: no ``fig5`` or ``fig6``).

        Raises
        ------
        ImportError
            If matplotlib is not installed (``pip install "teleop-asp[plot]"``).
        """
        from .plots import plot_run

        tick = self._counters.get("fault_tick", -1.0)
        stopped = None if tick < 0 else tick * self._scenario.dt
        return plot_run(self._arrays, self._scenario, path, dpi=dpi, stopped_at=stopped,
                        fig4_name=fig4_name)  # fmt: skip

    def save(self, path: str | Path) -> Path:
        """Write the run to one compressed ``.npz`` file, exactly.

        The file holds every array under its name, the scenario as TOML text
        (``__scenario__``), the counters as JSON (``__counters__``), the fault as JSON
        (``__fault__``, a string or null) and the version of teleop-asp that wrote it
        (``__version__``). :func:`load` reads it back bit for bit.

        Parameters
        ----------
        path : str or Path
            The file, written as named (no suffix is added).

        Returns
        -------
        Path

        Raises
        ------
        InputError
            If the run has more ticks than its scenario (``n_ticks``), or an event outside
            them, which :func:`load` would refuse.
        """
        from . import __version__

        if len(self) > self._scenario.n_ticks:
            raise InputError(
                f"this run has {len(self)} ticks, its scenario only {self._scenario.n_ticks}: "
                "load() reads no more ticks than the scenario holds; lengthen its duration",
                field="t",
            )
        for e in self._events:
            if not 0 <= e["tick"] <= self._scenario.n_ticks:
                raise InputError(
                    f"an event at tick {e['tick']} lies outside the run (0 .. "
                    f"{self._scenario.n_ticks}), which load() would refuse",
                    field="events",
                )
        p = Path(path)
        payload: dict[str, Any] = dict(self._arrays)
        payload["__scenario__"] = np.array(self._scenario.to_toml())
        payload["__counters__"] = np.array(json.dumps(self._counters))
        payload["__fault__"] = np.array(json.dumps(self._fault))
        payload["__events__"] = np.array(
            json.dumps([[e["tick"], e["side"], e["what"]] for e in self._events])
        )
        payload["__version__"] = np.array(__version__)
        with p.open("wb") as f:
            np.savez_compressed(f, **payload)
        return p


#: Largest total size of a saved run's members, uncompressed, that :func:`load` reads by
#: default (1 GiB: some 2·10⁶ ticks, 34 min at 1 kHz, of every array of :data:`ARRAYS`).
MAX_LOAD_BYTES = 2**30
#: Longest text entry of a saved run (the scenario's TOML, JSON), characters; NumPy
#: stores them as UTF-32, four bytes a character.
MAX_TEXT_CHARS = 2**24
#: Deepest nesting of the JSON entries (the events are a list of lists).
_MAX_JSON_DEPTH = 4
# Counts the core keeps as 64-bit integers; hand-built runs may give ints.
_COUNTER_INT_RANGE = (-(2**63), 2**64)

_Refuse = Callable[[str], InputError]


def load(path: str | Path, *, max_bytes: int = MAX_LOAD_BYTES) -> Run:
    """Read a run written by :meth:`Run.save`.

    The file is read as a file that may be hostile: only a regular file; each member's
    uncompressed size is checked against the zip's directory before it is inflated (the
    text entries against :data:`MAX_TEXT_CHARS`, each array against what a run of its
    scenario's ``n_ticks`` can hold), and all of them against ``max_bytes``; JSON is
    bounded in size and depth, and what it holds checked for type and range.

    Parameters
    ----------
    path : str or Path
    max_bytes : int, optional
        Largest total the archive's members may take uncompressed, bytes (default
        :data:`MAX_LOAD_BYTES`, 1 GiB).

    Returns
    -------
    Run
        The same arrays (bit for bit, in the same order), scenario and counters.

    Raises
    ------
    InputError
        If the file is not a saved run (``.field == "path"``): not a regular file, not an
        ``.npz`` archive, larger than the limits, damaged, or holding entries of the wrong
        kind, type or range.
    FileNotFoundError
        If there is no such file (and other ``OSError`` s of opening it).
    """
    p = Path(path)

    def refuse(why: str) -> InputError:
        return InputError(f"{p} is not a saved teleop-asp run: {why}", field="path")

    try:
        with Archive(p, max_bytes) as z:
            missing = [k for k in _META if k not in z.names]
            if missing:
                raise refuse(f"no {', '.join(missing)}")
            meta = {
                k: _text_entry(z, k, refuse) for k in (*_META, *_OPTIONAL_META) if k in z.names
            }
            version = meta["__version__"]
            try:
                scenario = Scenario.from_toml(meta["__scenario__"])
            except ConfigError as exc:
                raise refuse(
                    f"its scenario (written by teleop-asp {version}) is invalid: {exc}"
                ) from exc
            # a run holds at most n_ticks ticks of float64 (Run.save refuses longer ones)
            limit = NPY_HEADER_MAX + 8 * scenario.n_ticks
            arrays = {k: z.read(k, limit) for k in z.names if k not in meta}
    except BadArchiveError as exc:
        raise refuse(str(exc)) from exc
    counters = _counters(_json_entry(meta["__counters__"], "counters", refuse), refuse)
    fault = None
    if "__fault__" in meta:
        fault = _json_entry(meta["__fault__"], "fault", refuse)
        if fault is not None and not isinstance(fault, str):
            raise refuse("its fault is neither a string nor null")
    events: Any = []
    if "__events__" in meta:
        events = _events(_json_entry(meta["__events__"], "events", refuse), scenario, refuse)
    try:
        return Run(scenario, arrays, counters, fault=fault, events=events)
    except InputError as exc:  # a 2-D array, say: named as the file, as documented
        raise refuse(str(exc)) from exc


def _text_entry(z: Archive, key: str, refuse: _Refuse) -> str:
    a = z.read(key, NPY_HEADER_MAX + 4 * MAX_TEXT_CHARS)
    if a.shape != () or a.dtype.kind != "U":
        raise refuse(f"{key} is not a text entry")
    return str(a[()])


def _json_entry(text: str, what: str, refuse: _Refuse) -> Any:
    depth = 0
    # brackets outside strings: strings first removed (escapes included)
    for m in re.finditer(r"[\[\]{}]", re.sub(r'"(?:[^"\\]|\\.)*"', "", text)):
        if m.group() in "[{":
            depth += 1
            if depth > _MAX_JSON_DEPTH:
                raise refuse(f"its {what} are nested deeper than {_MAX_JSON_DEPTH}")
        else:
            depth -= 1
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError; an int of 4300 digits
        raise refuse(f"its {what} are not JSON: {exc}") from exc


def _counters(counters: Any, refuse: _Refuse) -> dict[str, float]:
    if not isinstance(counters, dict):
        raise refuse("its counters are not a JSON object")
    lo, hi = _COUNTER_INT_RANGE
    for k, v in counters.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise refuse(f"its counter {k!r} is not a number: {v!r}")
        if isinstance(v, int) and not lo <= v < hi:
            raise refuse(f"its counter {k!r} is out of range")
    return counters


def _events(events: Any, scenario: Scenario, refuse: _Refuse) -> list[tuple[int, str, str]]:
    if not isinstance(events, list):
        raise refuse("its events are not a JSON list")
    out = []
    for e in events:
        if not (isinstance(e, list) and len(e) == 3):
            raise refuse(f"an event is not [tick, side, what]: {e!r}"[:200])
        tick, side, what = e
        if isinstance(tick, bool) or not isinstance(tick, int):
            raise refuse(f"an event's tick is not an integer: {tick!r}"[:200])
        if not 0 <= tick <= scenario.n_ticks:
            raise refuse(f"an event's tick {tick} is outside the run (0 .. {scenario.n_ticks})")
        if not (isinstance(side, str) and isinstance(what, str)):
            raise refuse(f"an event's side and what are not text: {e!r}"[:200])
        out.append((tick, side, what))
    return out


class Teleop:
    """A teleoperation system set up from a :class:`Scenario`, ready to run.

    Parameters
    ----------
    scenario : Scenario
        Validated here, and copied: later changes to the argument do not reach the run.

    Raises
    ------
    ConfigError
        If the scenario does not validate.
    InputError
        If ``scenario`` is not a :class:`Scenario` (as :class:`Run`).

    Examples
    --------
    >>> from teleop_asp import Teleop, scenarios
    >>> run = Teleop(scenarios.paper(seed=1)).run()  # doctest: +SKIP
    >>> run.metrics()["pos_rmse_free"]  # doctest: +SKIP
    """

    def __init__(self, scenario: Scenario) -> None:
        if not isinstance(scenario, Scenario):
            raise InputError(
                f"scenario must be a Scenario, not {type(scenario).__name__}", field="scenario"
            )
        scenario.validate()
        self._scenario = copy.deepcopy(scenario)

    @property
    def scenario(self) -> Scenario:
        """The settings this system runs (a copy of the argument)."""
        return self._scenario

    def run(self) -> Run:
        """Simulate the whole scenario in the Rust core.

        Returns
        -------
        Run
            With a copy of the scenario, the arrays of :data:`ARRAYS`, the counters and,
            if the controllers stopped early, the fault.

        Raises
        ------
        ConfigError
            If the scenario (changed since construction) no longer validates, or the core
            refuses a setting.
        TeleopError
            If the compiled core has no ``simulate`` (an old build).
        """
        from . import _core

        simulate = getattr(_core, "simulate", None)
        if simulate is None:
            raise TeleopError(
                "this build of teleop_asp._core has no simulate(); rebuild the extension "
                "(pip install -e . or maturin develop)"
            )
        scenario = copy.deepcopy(self._scenario)
        return Run._simulated(scenario, simulate(scenario._validated_dict()))

    def __repr__(self) -> str:
        s = self._scenario
        return f"<Teleop {s.name!r}: {s.controller}, {s.duration} s at dt = {s.dt} s>"
