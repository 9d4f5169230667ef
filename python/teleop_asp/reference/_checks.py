"""Validation helpers of the NumPy reference, raising the same errors as the Rust core."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ..errors import ConfigError, InputError

FloatArray = npt.NDArray[np.float64]

#: Largest magnitude of a plausible input or measurement of a standalone estimator
#: (``estimation::SIGNAL_MAX``): a larger ``u`` is refused, a larger ``y`` skipped.
SIGNAL_MAX = 1e6


def _refuse(field: str, value: object, reason: str) -> ConfigError:
    return ConfigError(
        f"invalid setting {field} = {value}: {reason}", field=field, value=str(value)
    )


def finite(field: str, v: float) -> float:
    """Return ``v`` as a float, or raise :class:`ConfigError` if it is not finite."""
    x = float(v)
    if not math.isfinite(x):
        raise _refuse(field, v, "must be finite")
    return x


def positive(field: str, v: float) -> float:
    """Return ``v`` as a float, or raise :class:`ConfigError` unless finite and > 0."""
    x = float(v)
    if not (math.isfinite(x) and x > 0.0):
        raise _refuse(field, v, "must be finite and > 0")
    return x


def nonnegative(field: str, v: float) -> float:
    """Return ``v`` as a float, or raise :class:`ConfigError` unless finite and >= 0."""
    x = float(v)
    if not (math.isfinite(x) and x >= 0.0):
        raise _refuse(field, v, "must be finite and >= 0")
    return x


def integer_in(field: str, v: int, lo: int, hi: int) -> int:
    """Return ``v``, or raise :class:`ConfigError` unless it is an integer in ``lo..=hi``."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= int(v) <= hi:
        raise _refuse(field, v, f"must be an integer in {lo}..={hi}")
    return int(v)


def covariance(field: str, v: npt.ArrayLike, n: int, *, definite: bool) -> FloatArray:
    """A covariance given as a length-``n`` diagonal or an ``(n, n)`` matrix.

    Parameters
    ----------
    field : str
        Name used in errors.
    v : array_like, shape (n,) or (n, n)
        Diagonal or full matrix.
    n : int
        Dimension.
    definite : bool
        Require positive definiteness (else semi-definiteness).

    Returns
    -------
    ndarray, shape (n, n)

    Raises
    ------
    InputError
        For a wrong shape.
    ConfigError
        For a non-finite, negative, asymmetric or indefinite covariance.
    """
    a = np.asarray(v, dtype=np.float64)
    if a.shape == (n,):
        for i, d in enumerate(a):
            if not math.isfinite(d) or d < 0.0 or (definite and d == 0.0):
                need = "> 0" if definite else ">= 0"
                raise _refuse(f"{field}[{i}]", d, f"must be finite and {need}")
        return np.diag(a)
    if a.shape == (n, n):
        if not np.all(np.isfinite(a)):
            raise _refuse(field, "matrix", "must be finite")
        scale = float(np.max(np.abs(a)))
        for i in range(n):
            for j in range(i + 1, n):
                if abs(a[i, j] - a[j, i]) > 1e-12 * scale:
                    raise _refuse(f"{field}[{i},{j}]", a[i, j], "must be symmetric")
        # As the Rust core: Cholesky for definiteness; for semi-definiteness the smallest
        # eigenvalue may undershoot zero by rounding, n·eps·max|a_ij|.
        if definite:
            try:
                np.linalg.cholesky(a)
            except np.linalg.LinAlgError:
                raise _refuse(field, "matrix", "must be positive definite") from None
        else:
            eig_min = float(np.linalg.eigvalsh(a).min())
            if eig_min < -n * np.finfo(np.float64).eps * float(np.max(np.abs(a))):
                raise _refuse(field, "matrix", "must be positive semi-definite")
        return np.array(a, dtype=np.float64)
    raise InputError(f"{field} must have shape ({n},) or ({n}, {n}), got {a.shape}", field=field)
