"""The named scenarios: the paper's experiment as printed, and its tuned variant.

``paper`` runs section IV.A's settings as printed (DESIGN §5); ``paper_tuned`` runs the same
plant, operator, wall and channels with the observer settings that work. Both are reported,
neither hidden. The core states the presets and the defaults (``teleop_core::scenario``);
the functions here read them from it. ``Scenario()`` is ``paper_tuned()`` but for its name,
and a scenario file that leaves settings out takes them from it; a test holds the
dataclasses' own defaults equal to the core's (``tests/test_scenario.py``).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable

from .errors import known
from .scenario import (
    TUNED_DELAY_R,
    TUNED_LEARN_GATE,
    TUNED_MASTER_P0_PARAMS,
    TUNED_PHI,
    TUNED_Q_T,
    TUNED_R,
    Scenario,
    _preset_table,
    tuned_delay_observer,
    tuned_observers,
    tuned_smc,
)

__all__ = [
    "TUNED_DELAY_R",
    "TUNED_LEARN_GATE",
    "TUNED_MASTER_P0_PARAMS",
    "TUNED_PHI",
    "TUNED_Q_T",
    "TUNED_R",
    "available",
    "get",
    "paper",
    "paper_tuned",
    "tuned",
    "tuned_delay_observer",
    "tuned_observers",
    "tuned_smc",
]


def _preset(name: str, seed: int) -> Scenario:
    """The core's preset ``name`` with ``seed``, validated."""
    return _fresh(_read_preset(name), seed)


def _fresh(cached: Scenario, seed: int) -> Scenario:
    """A copy of a cached scenario with ``seed``, validated (the seed is the caller's)."""
    s = copy.deepcopy(cached)
    s.seed = seed
    s.validate()
    return s


@functools.cache
def _read_preset(name: str) -> Scenario:
    return Scenario.from_dict(_preset_table(name))


def paper(seed: int = 0) -> Scenario:
    """Section IV.A (A1) as printed.

    The printed IEAOB settings (``Observer.paper()`` for the master, the slave and the VIM,
    each from its printed ``X̂0``: the slave's and the VIM's 20 % low), the printed delay
    observer (``DelayObserverCfg.paper()``), ``K_p = 0.5``, ``K_v = 5``, ``K_f = 0.8``, the
    sliding mode with ``K_l = K_s = 1.2`` and the paper's ``sgn`` (``phi = 0``), delays
    ``U[0.04, 0.2] s`` each way, the wall at 0.25 rad, 18 s at 1 kHz. The operator's and the
    wall's impedances, which the paper does not give, are the defaults of
    :class:`~teleop_asp.scenario.Operator` and :class:`~teleop_asp.scenario.Wall`.

    Parameters
    ----------
    seed : int, optional
        Seed of the channels and the noise.

    Returns
    -------
    Scenario
        A new object on every call, named ``"paper"``.
    """
    return _preset("paper", seed)


def paper_tuned(seed: int = 0) -> Scenario:
    """The paper's plant, operator, wall and channels with the tuned observers.

    As :func:`paper`, but :func:`tuned_observers`, :func:`tuned_delay_observer` and
    :func:`tuned_smc`.

    Parameters
    ----------
    seed : int, optional
        As :func:`paper`'s.

    Returns
    -------
    Scenario
        A new object on every call, named ``"paper_tuned"``; the default of ``Scenario()``.
    """
    return _preset("paper_tuned", seed)


def tuned(controller: str, seed: int = 0) -> Scenario:
    """The paper's plant with ``controller`` and its settings as the one tuning protocol
    found them (docs/tuning.md: ``teleop-asp tune all``, shipped in
    ``teleop_asp/tuned/<controller>.toml``). Evaluate on held-out seeds
    (:data:`teleop_asp.benchmark.HELD_OUT`), never the training seeds 0–4.

    Parameters
    ----------
    controller : str
        One of ``"a1"``, ``"direct"``, ``"a2"``, ``"a3"``, ``"wave"``, ``"tdpa"``.
    seed : int, optional
        Seed of the channels and the noise.

    Returns
    -------
    Scenario
        A new object on every call, named ``"tuned_<controller>"``.

    Raises
    ------
    ConfigError
        For a controller without shipped settings.
    """
    return _fresh(_read_tuned(controller), seed)


@functools.cache
def _read_tuned(controller: str) -> Scenario:
    from importlib.resources import files

    from .tuning import SPACES

    known(SPACES, controller, "controller with tuned settings", "controller")
    text = (files("teleop_asp") / "tuned" / f"{controller}.toml").read_text()
    return Scenario.from_toml(text)


_REGISTRY: dict[str, Callable[[int], Scenario]] = {
    "paper": paper,
    "paper_tuned": paper_tuned,
}


def available() -> list[str]:
    """Names of the named scenarios.

    Returns
    -------
    list of str
    """
    return list(_REGISTRY)


def get(name: str, seed: int = 0) -> Scenario:
    """The named scenario ``name`` with ``seed``.

    Parameters
    ----------
    name : str
        One of :func:`available`.
    seed : int, optional
        Seed of the channels and the noise.

    Returns
    -------
    Scenario
        A new object on every call (the registry's factory called with ``seed``).

    Raises
    ------
    ConfigError
        For an unknown name (``.field == "name"``), listing the known ones.
    """
    return known(_REGISTRY, name, "scenario", "name")(seed)
