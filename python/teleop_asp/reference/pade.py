"""NumPy twin of ``crates/teleop-core/src/estimation/pade.rs``: the Padé delay model.

Eqs. (16)-(18) of the paper in state space, its exact derivative with respect to the
delay ``tau``, the zero-order-hold discretisation and the matrix exponential it uses
(scaling and squaring with the degree-13 Padé approximant, Higham 2005). Plain NumPy, no
SciPy, written to be read; every function mirrors the Rust one of the same name.
"""

from __future__ import annotations

import numbers

import numpy as np
import numpy.typing as npt

from ..errors import ConfigError, InputError, NumericalError

__all__ = [
    "MAX_ORDER",
    "REALIZATIONS",
    "balance",
    "c2d_zoh",
    "expm",
    "pade_coefficients",
    "pade_ss",
    "pade_ss_dtau",
]

FloatArray = npt.NDArray[np.float64]
Ss = tuple[FloatArray, FloatArray, FloatArray, float]

#: Highest Padé order accepted.
MAX_ORDER = 10
#: Accepted names of realisations.
REALIZATIONS = ("paper", "scaled")

_PADE13 = np.array(
    [
        64764752532480000.0,
        32382376266240000.0,
        7771770303897600.0,
        1187353796428800.0,
        129060195264000.0,
        10559470521600.0,
        670442572800.0,
        33522128640.0,
        1323241920.0,
        40840800.0,
        960960.0,
        16380.0,
        182.0,
        1.0,
    ]
)
_THETA13 = 5.371920351148152


def _is_integer(v: object) -> bool:
    """An int or a NumPy integer (or a 0-d array of one), not a bool: as the Rust
    binding reads an integer."""
    if isinstance(v, np.ndarray):
        return v.ndim == 0 and v.dtype.kind in "iu"
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _is_real(v: object) -> bool:
    """A real number (an int, a float, a NumPy number, a 0-d array of one), not a bool."""
    if isinstance(v, np.ndarray):
        return v.ndim == 0 and v.dtype.kind in "iuf"
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _check_order(order: int) -> int:
    if not _is_integer(order):
        raise ConfigError(
            f"invalid setting order = {order!r}: expected an integer, got "
            f"{type(order).__name__}",
            field="order",
            value=repr(order),
        )
    order = int(order)
    if not 1 <= order <= MAX_ORDER:
        raise ConfigError(
            f"invalid setting order = {order}: must be an integer in 1..={MAX_ORDER}",
            field="order",
            value=str(order),
        )
    return int(order)


def _check_positive(field: str, v: float) -> float:
    if not _is_real(v):
        raise ConfigError(
            f"invalid setting {field} = {v!r}: expected a real number, got {type(v).__name__}",
            field=field,
            value=repr(v),
        )
    v = float(v)
    if not (np.isfinite(v) and v > 0.0):
        raise ConfigError(
            f"invalid setting {field} = {v}: must be finite and > 0", field=field, value=str(v)
        )
    return v


def _check_realization(realization: str) -> str:
    if realization not in REALIZATIONS:
        raise ConfigError(
            f'invalid setting realization = {realization!r}: must be "paper" or "scaled"',
            field="realization",
            value=repr(realization),
        )
    return realization


def pade_coefficients(order: int) -> FloatArray:
    """Coefficients of the Padé approximation (16).

    ``c_k = (2n-k)! n! / ((2n)! k! (n-k)!)``, computed by the ratio
    ``c_{k+1}/c_k = (n-k) / ((2n-k)(k+1))`` from ``c_0 = 1``.

    Parameters
    ----------
    order : int
        Padé order ``n``, in ``1..=MAX_ORDER``.

    Returns
    -------
    c : ndarray, shape (n + 1,)
        ``c_0, ..., c_n``.

    Raises
    ------
    ConfigError
        If ``order`` is out of range (field ``"order"``).
    """
    n = _check_order(order)
    c = np.empty(n + 1)
    c[0] = 1.0
    for k in range(n):
        c[k + 1] = c[k] * ((n - k) / ((2 * n - k) * (k + 1)))  # (16)
    return c


def _sign(k: int) -> float:
    return 1.0 if k % 2 == 0 else -1.0


def pade_ss(tau: float, order: int, dt: float | None = None, realization: str = "paper") -> Ss:
    """State-space model of the Padé approximation of ``exp(-tau s)``, eqs. (16)-(18).

    Parameters
    ----------
    tau : float
        Delay in seconds, finite and > 0.
    order : int
        Padé order ``n``, in ``1..=MAX_ORDER``.
    dt : float or None, optional
        If given, return the zero-order-hold discretisation with this period (s).
    realization : {"paper", "scaled"}, optional
        ``"paper"``: eq. (18), controllable canonical form. ``"scaled"``: the same transfer
        function in states ``w_i = (c_0/c_n) tau^(i-1-n) x_i`` with the units of ``u``.

    Returns
    -------
    A : ndarray, shape (n, n)
        State matrix (``Ad`` if ``dt`` is given).
    B : ndarray, shape (n,)
        Input vector (``Bd`` if ``dt`` is given).
    C : ndarray, shape (n,)
        Output vector.
    D : float
        Feedthrough, ``(-1)^n``.

    Raises
    ------
    ConfigError
        For an invalid ``tau``, ``order``, ``dt`` or ``realization``.
    """
    c = pade_coefficients(order)
    realization = _check_realization(realization)
    tau = _check_positive("tau", tau)
    n = order
    cn = c[n]
    D = _sign(n)
    A = np.zeros((n, n))
    B = np.zeros(n)
    C = np.zeros(n)
    if realization == "paper":
        A[np.arange(n - 1), np.arange(1, n)] = 1.0
        for k in range(n):
            ak = c[k] / (cn * tau ** (n - k))
            A[n - 1, k] = -ak  # (18) last row of A
            C[k] = (_sign(k) - D) * ak  # (18) C
        B[n - 1] = 1.0  # (18) B = e_n
    else:
        A[np.arange(n - 1), np.arange(1, n)] = 1.0 / tau
        for k in range(n):
            A[n - 1, k] = -c[k] / (cn * tau)
            C[k] = (_sign(k) - D) * c[k] / c[0]
        B[n - 1] = c[0] / (cn * tau)
    if dt is None:
        return A, B, C, D
    Ad, Bd = c2d_zoh(A, B, dt)
    return Ad, Bd, C, D


def pade_ss_dtau(tau: float, order: int, realization: str = "paper") -> Ss:
    """Exact derivatives of :func:`pade_ss` with respect to ``tau``.

    Paper: ``dA[n-1, k] = (n-k) c_k / (c_n tau^(n-k+1))``, ``dB = 0``,
    ``dC_k = -(n-k) C_k / tau``. Scaled: ``dA = -A / tau``, ``dB = -B / tau``, ``dC = 0``.

    Parameters
    ----------
    tau : float
        Delay in seconds, finite and > 0.
    order : int
        Padé order ``n``, in ``1..=MAX_ORDER``.
    realization : {"paper", "scaled"}, optional
        As in :func:`pade_ss`.

    Returns
    -------
    dA : ndarray, shape (n, n)
    dB : ndarray, shape (n,)
    dC : ndarray, shape (n,)
    dD : float
        Always ``0.0``.

    Raises
    ------
    ConfigError
        For an invalid ``tau``, ``order`` or ``realization``.
    """
    c = pade_coefficients(order)
    realization = _check_realization(realization)
    tau = _check_positive("tau", tau)
    n = order
    cn = c[n]
    D = _sign(n)
    dA = np.zeros((n, n))
    dB = np.zeros(n)
    dC = np.zeros(n)
    if realization == "paper":
        for k in range(n):
            dak = -(n - k) * c[k] / (cn * tau ** (n - k + 1))
            dA[n - 1, k] = -dak
            dC[k] = (_sign(k) - D) * dak
    else:
        tau2 = tau * tau
        dA[np.arange(n - 1), np.arange(1, n)] = -1.0 / tau2
        for k in range(n):
            dA[n - 1, k] = c[k] / (cn * tau2)
        dB[n - 1] = -c[0] / (cn * tau2)
    return dA, dB, dC, 0.0


def c2d_zoh(A: npt.ArrayLike, B: npt.ArrayLike, dt: float) -> tuple[FloatArray, FloatArray]:
    """Zero-order-hold discretisation of ``x' = A x + B u``.

    ``[[Ad, Bd], [0, 1]] = expm([[A, B], [0, 0]] dt)``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Continuous state matrix.
    B : array_like, shape (n,)
        Continuous input vector.
    dt : float
        Sampling period in seconds, finite and > 0.

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n,)

    Raises
    ------
    ConfigError
        For an invalid ``dt``.
    InputError
        If the shapes do not match.
    """
    dt = _check_positive("dt", dt)
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    n = A.shape[0] if A.ndim == 2 else -1
    if A.shape != (n, n) or B.shape != (n,):
        raise InputError(
            f"invalid input ss: expected A (n, n), B (n,); got A {A.shape}, B {B.shape}",
            field="ss",
        )
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * dt
    M[:n, n] = B * dt
    E = expm(M)
    return E[:n, :n].copy(), E[:n, n].copy()


def balance(M: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Diagonal balancing by powers of two (the scaling step of LAPACK's ``dgebal``).

    No permutations. Exact in floating point: the scales are powers of two.

    Parameters
    ----------
    M : array_like, shape (n, n)
        Square matrix.

    Returns
    -------
    B : ndarray, shape (n, n)
        ``D^-1 M D`` with ``D = diag(d)``; off the diagonal, row ``i`` and column ``i`` of
        ``B`` have comparable 1-norms.
    d : ndarray, shape (n,)
        The scales, powers of two.
    """
    radix, factor = 2.0, 0.95
    f_max = 2.0**500  # keeps every scale within 2^+-500 so that no product overflows
    B = np.array(M, dtype=np.float64)
    n = B.shape[0]
    d = np.ones(n)
    for _ in range(200):
        converged = True
        for i in range(n):
            c = float(np.abs(B[:, i]).sum() - abs(B[i, i]))
            r = float(np.abs(B[i, :]).sum() - abs(B[i, i]))
            if c == 0.0 or r == 0.0:
                continue
            s = c + r
            f = 1.0
            g = r / radix
            while c < g and f < f_max and d[i] * f < f_max:
                f *= radix
                c *= radix * radix
            g = r * radix
            while c >= g and f > 1.0 / f_max and d[i] * f > 1.0 / f_max:
                f /= radix
                c /= radix * radix
            if (c + r) / f < factor * s:
                converged = False
                d[i] *= f
                B[i, :] /= f
                B[:, i] *= f
        if converged:
            break
    return B, d


def expm(M: npt.ArrayLike) -> FloatArray:
    """Matrix exponential by scaling and squaring with the degree-13 Padé approximant.

    Higham (2005), always degree 13, after :func:`balance`: with ``B = D^-1 M D``,
    ``exp(M) = D exp(B) D^-1`` and ``exp(B)`` is ``s = max(0, ceil(log2(|B|_1 /
    theta_13)))`` squarings of ``r_13(B / 2^s)``.

    Parameters
    ----------
    M : array_like, shape (n, n)
        Finite square matrix.

    Returns
    -------
    E : ndarray, shape (n, n)
        ``exp(M)``.

    Raises
    ------
    InputError
        If ``M`` is not square or not finite.
    NumericalError
        If the Padé denominator is singular or the result overflows.
    """
    A = np.asarray(M, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise InputError(f"invalid input m: expected a square matrix, got {A.shape}", field="m")
    if not np.all(np.isfinite(A)):
        raise InputError("invalid input m: must be finite", field="m")
    A, d = balance(A)
    n = A.shape[0]
    norm1 = float(np.abs(A).sum(axis=0).max()) if n else 0.0
    s = max(0, int(np.ceil(np.log2(norm1 / _THETA13)))) if norm1 > _THETA13 else 0
    A = A * 2.0**-s
    b = _PADE13
    ident = np.eye(n)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A2 @ A4
    U = A @ (
        A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2)
        + b[7] * A6
        + b[5] * A4
        + b[3] * A2
        + b[1] * ident
    )
    V = (
        A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2)
        + b[6] * A6
        + b[4] * A4
        + b[2] * A2
        + b[0] * ident
    )
    try:
        R = np.linalg.solve(V - U, V + U)
    except np.linalg.LinAlgError as exc:
        raise NumericalError(
            "numerical failure: expm: the Padé denominator V - U is singular"
        ) from exc
    for _ in range(s):
        R = R @ R
    R = R * (d[:, None] / d[None, :])
    if not np.all(np.isfinite(R)):
        raise NumericalError("numerical failure: expm: the result overflowed")
    return R
