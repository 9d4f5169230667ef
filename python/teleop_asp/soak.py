"""A soak test: hours of operation of one scenario in the Rust core, without its log.

:func:`soak` runs ``ticks`` ticks of a scenario (by default :func:`default_scenario`: the
``paper_tuned`` experiment with the operator repeating a 0.45 rad, 5.5 s sine that crosses
the 0.25 rad wall once a period; 10^7 ticks are 2.8 h) with ``_core.soak``, which stores
nothing per tick: it checks every tick and keeps extremes, and every ``every`` ticks one
row of samples (``teleop_core::sim::soak``). A log of 10^7 ticks would be 5 GB.

Checked every tick, in the core:

- every logged value finite (those of :data:`teleop_asp.metrics.NAN_BY_DESIGN` may be NaN,
  never ±inf);
- the covariances ``P`` of IEAOB_m, IEAOB_s and IEAOB_v positive definite (a Cholesky
  factor exists) and symmetric; their smallest and largest eigenvalues every ``every``
  ticks;
- the running range of the nine parameter estimates, of every ``P`` diagonal entry, of
  ``|t_m|``, ``|t_s|`` (and the ticks at the torque limit), of ``|q_m|``, ``|q_s|``.

:attr:`SoakResult.healthy` is the verdict of :attr:`SoakResult.checks`, against the bounds
of :class:`SoakBounds` (written down there). ``benches/soak.py`` is the script that runs
the full soak and writes its summary.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _core, scenarios
from .errors import InputError
from .metrics import MAX_EXCURSION
from .scenario import Device, Intent, Scenario

__all__ = [
    "DEFAULT_EVERY",
    "DEFAULT_TICKS",
    "SOAK_INTENT",
    "SoakBounds",
    "SoakResult",
    "default_scenario",
    "soak",
]

FloatArray = npt.NDArray[np.float64]

#: Ticks of the full soak: 10^7 (2.78 h at 1 kHz).
DEFAULT_TICKS = 10_000_000
#: Sampling interval of the full soak, ticks (10 s at 1 kHz: 1000 rows).
DEFAULT_EVERY = 10_000
#: The soak's repeating operator motion (DESIGN's trial motion): ``0.45 sin(2π t / 5.5)``
#: rad, above the 0.25 rad wall for about 1.8 s of each 5.5 s period. The same as
#: ``teleop_core::sim::soak::soak_intent``.
SOAK_INTENT = Intent(kind="sine", amplitude=0.45, period=5.5, phase=0.0, offset=0.0)

#: The observers whose covariance the soak checks, and the suffix of their figures.
OBSERVERS = {"ieaob_m": "_m", "ieaob_s": "_s", "ieaob_v": "_v"}
#: The parameters (suffix of the estimate's name) and the device setting each estimates.
PARAMETERS = {"m_hat": "m", "vv_hat": "v_v", "vc_hat": "v_c"}


def default_scenario(seed: int = 0) -> Scenario:
    """``paper_tuned(seed)`` with the operator following :data:`SOAK_INTENT`.

    Parameters
    ----------
    seed : int, optional
        As :func:`teleop_asp.scenarios.paper_tuned`'s.

    Returns
    -------
    Scenario
        A new object on every call.
    """
    return scenarios.paper_tuned(seed).replace(
        name="paper_tuned_soak", **{"operator.intent": dataclasses.replace(SOAK_INTENT)}
    )


@dataclass(frozen=True)
class SoakBounds:
    """What a healthy soak stays within.

    The parameter bounds are relative to the true value of the device each observer
    estimates (IEAOB_m: the master's; IEAOB_s and IEAOB_v: the slave's). They are bounds
    against divergence, not accuracy targets: the estimates start 20 % low (the slave's and
    the VIM's), and the friction estimates wander while contact and fast reversals leave
    them little to learn from (``docs/scenarios.md``).

    Parameters
    ----------
    m_ratio : tuple of float, shape (2,)
        ``M̂ / M`` within ``[low, high]`` throughout: ``(0.5, 2.0)``.
    friction_band : float
        ``|v̂_v − v_v| <= friction_band · |v_v|`` and ``|v̂_c − v_c| <= friction_band · v_c``
        throughout: 3 (a sign error of ``v_v`` is within it, a runaway is not).
    excursion : float
        ``|q_m|``, ``|q_s|`` at most ``excursion`` (rad) beyond the largest ``|q_intent|``:
        :data:`teleop_asp.metrics.MAX_EXCURSION` (0.2), the ``stable`` verdict's margin.
    """

    m_ratio: tuple[float, float] = (0.5, 2.0)
    friction_band: float = 3.0
    excursion: float = MAX_EXCURSION

    def parameter_range(self, param: str, device: Device) -> tuple[float, float]:
        """The allowed range of the estimate ``param`` of ``device``.

        Parameters
        ----------
        param : {"m_hat", "vv_hat", "vc_hat"}
            The estimate.
        device : Device
            The device it estimates (its true values).

        Returns
        -------
        tuple of float, shape (2,)
            ``(low, high)``.
        """
        true = float(getattr(device, PARAMETERS[param]))
        if param == "m_hat":
            return self.m_ratio[0] * true, self.m_ratio[1] * true
        half = self.friction_band * abs(true)
        return true - half, true + half


def _intent_peak(intent: Intent) -> float:
    """Largest ``|q_intent|`` of ``intent`` over all time (rad)."""
    if intent.kind == "sine":
        return abs(intent.offset) + abs(intent.amplitude)
    return max((abs(p) for p in intent.positions), default=0.0)


@dataclass
class SoakResult:
    """What :func:`soak` found.

    Parameters
    ----------
    scenario : Scenario
        The scenario run (its ``duration`` ignored).
    report : dict
        The core's summary (``_core.soak`` without ``samples`` and ``counters``): scalars
        such as ``non_finite_ticks``, ``p_min_eig_s``, ``m_hat_s_min``, ``max_abs_t_s``, and
        the arrays ``p_diag_min_m`` ... of shape (6,).
    samples : dict of str to ndarray, shape (ceil(ticks / every),)
        One row every ``every`` ticks from tick 0: ``t``, ``q_m``, ``q_s``, ``q_intent``,
        ``m_hat_m``, ``m_hat_s``, ``m_hat_v``, ``vv_hat_s``, ``vc_hat_s``, ``t_h_hat``,
        ``t_e_hat``, ``tau_hat``, ``p_min_eig_{m,s,v}``, ``p_max_diag_{m,s,v}``.
    counters : dict of str to float
        The system's counters at the end (as :meth:`teleop_asp.Run.counters`).
    fault : str or None
        The fault that stopped the controllers, if any.
    wall_time : float
        Seconds the soak took.
    bounds : SoakBounds
        The bounds :attr:`checks` applies.
    """

    scenario: Scenario
    report: dict[str, Any]
    samples: dict[str, FloatArray]
    counters: dict[str, float]
    fault: str | None
    wall_time: float
    bounds: SoakBounds = field(default_factory=SoakBounds)

    @property
    def ticks(self) -> int:
        """Ticks run."""
        return int(self.report["ticks"])

    def parameter_ranges(self) -> dict[str, tuple[float, float, float, float]]:
        """Each estimate's range against its bounds.

        Returns
        -------
        dict of str to tuple of float, shape (4,)
            ``name -> (min, max, low, high)`` for the nine estimates ``m_hat_m`` ...
            ``vc_hat_v``: the range seen and the range allowed.
        """
        s = self.scenario
        devices = {"_m": s.master_device, "_s": s.slave_device, "_v": s.slave_device}
        out = {}
        for sfx, device in devices.items():
            for param in PARAMETERS:
                name = param + sfx
                low, high = self.bounds.parameter_range(param, device)
                out[name] = (
                    float(self.report[name + "_min"]),
                    float(self.report[name + "_max"]),
                    low,
                    high,
                )
        return out

    @property
    def q_limit(self) -> float:
        """The bound on ``|q_m|``, ``|q_s|`` (rad): the intent's peak plus the excursion."""
        return _intent_peak(self.scenario.operator.intent) + self.bounds.excursion

    @property
    def checks(self) -> dict[str, bool]:
        """Each check of the verdict.

        Returns
        -------
        dict of str to bool
            ``no_fault``; ``all_finite`` (no non-finite tick); per observer
            ``p_pd_ieaob_m`` ... (no tick without a Cholesky factor, no health fault of
            the controller's own check and no recovery but the guard's re-acquisitions,
            the smallest sampled eigenvalue > 0, the relative asymmetry within 1e-9);
            ``torque_m``, ``torque_s`` (``|t| <= limit``, the torque commanded);
            ``position`` (both within :attr:`q_limit`); per estimate ``m_hat_m`` ...
            (within :meth:`parameter_ranges`).
        """
        r, c = self.report, self.counters
        out = {"no_fault": self.fault is None, "all_finite": r["non_finite_ticks"] == 0}
        for obs, sfx in OBSERVERS.items():
            health = c[f"{obs}_health_faults"]
            # Recoveries other than the guard's re-acquisitions: every one replaced an
            # unhealthy P by P₀ before the soak's own check could see it.
            side = {"ieaob_m": "master", "ieaob_s": "slave"}.get(obs)
            reacquired = c[f"{side}_reacquired"] if side else 0.0
            out[f"p_pd_{obs}"] = bool(
                r[f"p_not_pd_ticks{sfx}"] == 0
                and health == 0
                and c[f"{obs}_recoveries"] == reacquired
                and r[f"p_min_eig{sfx}"] > 0.0
                and r[f"p_max_asymmetry{sfx}"] <= 1e-9
            )
        for sfx in ("_m", "_s"):
            out[f"torque{sfx}"] = bool(r[f"max_abs_t{sfx}"] <= r[f"torque_limit{sfx}"])
        out["position"] = bool(max(r["max_abs_q_m"], r["max_abs_q_s"]) <= self.q_limit)
        for name, (lo, hi, low, high) in self.parameter_ranges().items():
            out[name] = bool(low <= lo and hi <= high)
        return out

    @property
    def healthy(self) -> bool:
        """Whether every one of :attr:`checks` passed."""
        return all(self.checks.values())

    def summary(self) -> dict[str, Any]:
        """The figures of the soak, JSON-serialisable.

        Returns
        -------
        dict
            ``healthy``, ``checks``, ``ticks``, ``every``, ``duration_s``, ``wall_time_s``,
            ``ns_per_tick``, ``fault``, every scalar of :attr:`report` (arrays as lists),
            ``parameters`` (:meth:`parameter_ranges` as ``{min, max, low, high}``),
            ``q_limit``, the last sampled estimates (``final``) and :attr:`counters`.
        """
        out: dict[str, Any] = {
            "healthy": self.healthy,
            "checks": self.checks,
            "ticks": self.ticks,
            "every": int(self.report["every"]),
            "duration_s": float(self.report["duration"]),
            "wall_time_s": self.wall_time,
            "ns_per_tick": self.wall_time / self.ticks * 1e9,
            "fault": self.fault,
        }
        for k, v in self.report.items():
            if k in out or k in ("duration", "every", "ticks"):
                continue
            out[k] = _plain(v)
        out["parameters"] = {
            name: {"min": lo, "max": hi, "low": low, "high": high}
            for name, (lo, hi, low, high) in self.parameter_ranges().items()
        }
        out["q_limit"] = self.q_limit
        out["final"] = {k: float(v[-1]) for k, v in self.samples.items() if len(v)}
        out["counters"] = dict(self.counters)
        return out


def _plain(v: Any) -> Any:
    """``v`` as JSON can hold it: arrays as lists, non-finite floats as None."""
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, list):
        return [_plain(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def soak(
    scenario: Scenario | None = None,
    ticks: int = DEFAULT_TICKS,
    every: int = DEFAULT_EVERY,
    bounds: SoakBounds | None = None,
) -> SoakResult:
    """Run a soak test of ``scenario`` in the core.

    Parameters
    ----------
    scenario : Scenario, optional
        An A1 scenario (``controller`` ``"a1"`` or ``"direct"``); its ``duration`` is
        ignored. Default :func:`default_scenario`.
    ticks : int, optional
        Ticks to run, ``>= 1``. Default :data:`DEFAULT_TICKS` (10^7).
    every : int, optional
        Sampling interval, ticks, ``>= 1``. Default :data:`DEFAULT_EVERY`.
    bounds : SoakBounds, optional
        The bounds of the verdict. Default ``SoakBounds()``.

    Returns
    -------
    SoakResult

    Raises
    ------
    InputError
        For ``ticks`` or ``every`` not an int ``>= 1``, a scenario that is not a
        :class:`Scenario`, or a comparison controller (it has no observers to check).
    ConfigError
        For a scenario that does not validate.
    """
    if scenario is None:
        scenario = default_scenario()
    elif not isinstance(scenario, Scenario):
        raise InputError(
            f"scenario must be a Scenario, not {type(scenario).__name__}", field="scenario"
        )
    t0 = time.perf_counter()
    out = _core.soak(scenario.to_dict(), ticks, every)
    wall = time.perf_counter() - t0
    samples = out.pop("samples")
    counters = out.pop("counters")
    fault = out.pop("fault")
    return SoakResult(
        scenario=scenario,
        report=out,
        samples=samples,
        counters=counters,
        fault=fault,
        wall_time=wall,
        bounds=SoakBounds() if bounds is None else bounds,
    )
