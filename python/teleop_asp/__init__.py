"""teleop-asp: bilateral teleoperation over delayed networks.

A Rust core (``teleop_asp._core``) with NumPy twins of its numerics in
:mod:`teleop_asp.reference`.
"""

from __future__ import annotations

from importlib.metadata import version as _version

from . import reference
from ._core import DelayObserver, Ieaob, pade_ss, pade_ss_dtau
from .errors import ConfigError, InputError, NumericalError, TeleopError

__version__: str = _version("teleop-asp")  # single source: [workspace.package] version

__all__ = [
    "ConfigError",
    "DelayObserver",
    "Ieaob",
    "InputError",
    "NumericalError",
    "TeleopError",
    "__version__",
    "pade_ss",
    "pade_ss_dtau",
    "reference",
]
