"""The named scenarios: the paper's experiment as printed, and its tuned variant.

``paper`` runs section IV.A's settings as printed (DESIGN §5); ``paper_tuned`` runs the same
plant, operator, wall and channels with the observer settings that work. Both are reported,
neither hidden. The core states the presets and the defaults (``teleop_core::scenario``);
the Python side restates the tuned settings in :mod:`teleop_asp.scenario` (``tuned_observers``
and the two functions below it, re-exported here), because they are the defaults of every
:class:`~teleop_asp.scenario.Scenario`: ``Scenario()`` is ``paper_tuned()`` but for its name,
and a scenario file that leaves settings out takes them from it. A test holds both sides
equal (``tests/test_scenario.py``).
"""

from __future__ import annotations

from collections.abc import Callable

from .errors import ConfigError
from .scenario import (
    TUNED_DELAY_R,
    TUNED_LEARN_GATE,
    TUNED_MASTER_P0_PARAMS,
    TUNED_PHI,
    TUNED_Q_T,
    TUNED_R,
    Channel,
    Delay,
    DelayObserverCfg,
    Gains,
    Observer,
    Scenario,
    Smc,
    Wall,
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
    "tuned_delay_observer",
    "tuned_observers",
    "tuned_smc",
]


def _paper_channel() -> Channel:
    # Section IV.A: "random variables with a uniform distribution over [0.04, 0.2] s".
    return Channel(delay=Delay(kind="uniform", low=0.04, high=0.2))


def _paper_plant(name: str, seed: int) -> Scenario:
    """What both scenarios share: devices, operator, wall, channels, gains, tick, length."""
    return Scenario(
        name=name,
        controller="a1",
        duration=18.0,
        dt=1e-3,
        seed=seed,
        wall=Wall(position=0.25),
        forward=_paper_channel(),
        feedback=_paper_channel(),
        gains=Gains(k_p=0.5, k_v=5.0, k_f=0.8),
    )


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
    """
    s = _paper_plant("paper", seed)
    s.ieaob_m = Observer.paper()
    s.ieaob_s = Observer.paper()
    s.ieaob_v = Observer.paper()
    s.delay_observer = DelayObserverCfg.paper()
    s.smc = Smc(enabled=True, k_l=1.2, k_s=1.2, phi=0.0)
    s.validate()
    return s


def paper_tuned(seed: int = 0) -> Scenario:
    """The paper's plant, operator, wall and channels with the tuned observers.

    As :func:`paper`, but :func:`tuned_observers`, :func:`tuned_delay_observer` and
    :func:`tuned_smc`.

    Parameters
    ----------
    seed : int, optional
        Seed of the channels and the noise.

    Returns
    -------
    Scenario
    """
    s = _paper_plant("paper_tuned", seed)
    s.ieaob_m, s.ieaob_s, s.ieaob_v = tuned_observers()
    s.delay_observer = tuned_delay_observer()
    s.smc = tuned_smc()
    s.validate()
    return s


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

    Raises
    ------
    ConfigError
        For an unknown name (``.field == "name"``), listing the known ones.
    """
    try:
        make = _REGISTRY[name]
    except (KeyError, TypeError):
        raise ConfigError(
            f"unknown scenario {name!r}; known: {', '.join(_REGISTRY)}",
            field="name",
            value=str(name),
        ) from None
    return make(seed)
