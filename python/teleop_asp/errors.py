"""Exceptions raised by teleop-asp.

Every error the Rust core reports reaches Python as one of these; all derive from
:class:`TeleopError`, and the setting/input errors are also :class:`ValueError`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypeVar

__all__ = ["ConfigError", "InputError", "NumericalError", "SafetyError", "TeleopError", "known"]

T = TypeVar("T")


class TeleopError(Exception):
    """Base class of every error raised by teleop-asp."""


class ConfigError(TeleopError, ValueError):
    """An invalid setting.

    Parameters
    ----------
    message : str
        Human-readable description, naming the field, its value and why it was refused.
    field : str or None, optional
        Name of the offending setting, e.g. ``"tau"`` or ``"q[3]"``.
    value : str or None, optional
        The offending value, as text.

    Attributes
    ----------
    field : str or None
        Name of the offending setting.
    value : str or None
        The offending value, as text.
    """

    field: str | None
    value: str | None

    def __init__(self, message: str, *, field: str | None = None, value: str | None = None):
        super().__init__(message)
        self.field = field
        self.value = value


def known(table: Mapping[str, T], key: object, what: str, field: str) -> T:
    """``table[key]``, or a :class:`ConfigError` naming the unknown ``key`` and every known
    one (``.field`` is ``field``).

    Parameters
    ----------
    table : mapping
        The known names.
    key : object
        The name asked for.
    what : str
        What a name names, for the message (``"scenario"``, ``"controller"``).
    field : str
        The setting that holds the name.

    Returns
    -------
    object
        The entry.
    """
    try:
        return table[key]  # type: ignore[index]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown {what} {key!r}; known: {', '.join(table)}", field=field,
                          value=str(key)) from None  # fmt: skip


class InputError(TeleopError, ValueError):
    """An invalid per-call input (wrong shape, non-finite value where one is required).

    Parameters
    ----------
    message : str
        Human-readable description, naming the argument and the expected shape.
    field : str or None, optional
        Name of the offending argument.

    Attributes
    ----------
    field : str or None
        Name of the offending argument.
    """

    field: str | None

    def __init__(self, message: str, *, field: str | None = None):
        super().__init__(message)
        self.field = field


class NumericalError(TeleopError, ArithmeticError):
    """A numerical failure, e.g. a covariance that is not positive definite."""


class SafetyError(TeleopError):
    """A side stopped for good by its soft limits, or after its controller failed.

    Raised by ``Master.step`` / ``Slave.step`` on the tick a side stops and on every tick
    after; the device is then held with ``Master.hold(y)`` / ``Slave.hold(y)``
    (``docs/faults.md``).

    Parameters
    ----------
    message : str
        Which side, why, the reading and the limit.
    side : str or None, optional
        ``"master"`` or ``"slave"``.
    reason : str or None, optional
        ``"soft_limit"`` (its braking distance would pass ``safety.q_limit``),
        ``"out_of_range"`` (a consistent reading beyond ``safety.q_range``),
        ``"controller"`` or ``"device"`` (the device's driver reported an error: the
        ``openhaptics`` backend's ``hdGetError``).

    Attributes
    ----------
    side : str or None
    reason : str or None
    """

    side: str | None
    reason: str | None

    def __init__(self, message: str, *, side: str | None = None, reason: str | None = None):
        super().__init__(message)
        self.side = side
        self.reason = reason
