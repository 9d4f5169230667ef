"""teleop-asp: bilateral teleoperation over delayed networks.

A Rust core (``teleop_asp._core``) with NumPy twins of its numerics in
:mod:`teleop_asp.reference`; a run is set up as a :class:`Scenario` (named ones in
:mod:`teleop_asp.scenarios`), simulated by :class:`Teleop` and scored and drawn by
:class:`Run`.
"""

from __future__ import annotations

from importlib.metadata import version as _version
from typing import Any

from . import reference, scenarios
from ._core import (
    DelayObserver,
    FeedbackPacket,
    ForwardPacket,
    Ieaob,
    Master,
    Slave,
    pade_ss,
    pade_ss_dtau,
)
from .ablation import ablate
from .batch import monte_carlo, runs
from .compare import Comparison, compare, delay_sweep, stiffness_sweep
from .errors import ConfigError, InputError, NumericalError, SafetyError, TeleopError
from .run import Run, Teleop, load
from .scenario import (
    Channel,
    Delay,
    DelayObserverCfg,
    Device,
    Gains,
    Intent,
    Loss,
    Observer,
    Operator,
    Safety,
    Scenario,
    Smc,
    Vim,
    Wall,
)
from .tuning import tune, tune_all

__version__: str = _version("teleop-asp")  # single source: [workspace.package] version

__all__ = [
    "Channel",
    "Comparison",
    "ConfigError",
    "Delay",
    "DelayObserver",
    "DelayObserverCfg",
    "Device",
    "FeedbackPacket",
    "ForwardPacket",
    "Gains",
    "Ieaob",
    "InputError",
    "Intent",
    "Loss",
    "Master",
    "NumericalError",
    "Observer",
    "Operator",
    "Run",
    "Safety",
    "SafetyError",
    "Scenario",
    "Slave",
    "Smc",
    "Teleop",
    "TeleopError",
    "Vim",
    "Wall",
    "__version__",
    "ablate",
    "analysis",
    "compare",
    "delay_sweep",
    "identifiability",
    "load",
    "monte_carlo",
    "pade_ss",
    "pade_ss_dtau",
    "reference",
    "runs",
    "scenarios",
    "stiffness_sweep",
    "tune",
    "tune_all",
]


#: Submodules loaded when first used (``teleop_asp.analysis``), not at import: they are
#: offline studies, and importing them cost every user of the package.
_LAZY = ("analysis", "identifiability")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
