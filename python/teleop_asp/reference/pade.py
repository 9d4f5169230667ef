"""NumPy twin of ``crates/teleop-core/src/estimation/pade.rs``: the Padé delay model.

Eqs. (16)-(18) in state space, the exact derivative with respect to the delay ``tau``, the
zero-order-hold discretisation and the matrix exponential it uses (scaling and squaring
with the degree-13 Padé approximant, Higham 2005). The arguments are taken as given: the
core validates them (``tests/test_pade.py`` checks its refusals).
"""

from __future__ import annotations

import numpy as np

from ._checks import FloatArray

__all__ = [
    "balance",
    "c2d_zoh",
    "expm",
    "pade_coefficients",
    "pade_ss",
    "pade_ss_dtau",
]

Ss = tuple[FloatArray, FloatArray, FloatArray, float]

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


def pade_coefficients(order: int) -> FloatArray:
    """Coefficients of the Padé approximation (16).

    ``c_k = (2n-k)! n! / ((2n)! k! (n-k)!)``, computed by the ratio
    ``c_{k+1}/c_k = (n-k) / ((2n-k)(k+1))`` from ``c_0 = 1``.

    Parameters
    ----------
    order : int
        Padé order ``n >= 1``.

    Returns
    -------
    c : ndarray, shape (n + 1,)
        ``c_0, ..., c_n``.
    """
    n = int(order)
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
        Delay, s (> 0).
    order : int
        Padé order ``n``.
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
    """
    n = int(order)
    c = pade_coefficients(n)
    D = _sign(n)
    A = np.zeros((n, n))
    B = np.zeros(n)
    C = np.zeros(n)
    if realization == "paper":
        A[np.arange(n - 1), np.arange(1, n)] = 1.0
        for k in range(n):
            ak = c[k] / (c[n] * tau ** (n - k))
            A[n - 1, k] = -ak  # (18) last row of A
            C[k] = (_sign(k) - D) * ak  # (18) C
        B[n - 1] = 1.0  # (18) B = e_n
    else:
        A[np.arange(n - 1), np.arange(1, n)] = 1.0 / tau
        for k in range(n):
            A[n - 1, k] = -c[k] / (c[n] * tau)
            C[k] = (_sign(k) - D) * c[k] / c[0]
        B[n - 1] = c[0] / (c[n] * tau)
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
    tau, order, realization
        As :func:`pade_ss`.

    Returns
    -------
    dA : ndarray, shape (n, n)
    dB : ndarray, shape (n,)
    dC : ndarray, shape (n,)
    dD : float
        Always ``0.0``.
    """
    A, B, C, _ = pade_ss(tau, order, realization=realization)
    if realization == "paper":
        n = int(order)
        powers = np.arange(n, 0, -1)  # n - k
        dA = np.zeros_like(A)
        dA[n - 1] = -A[n - 1] * powers / tau
        return dA, np.zeros_like(B), -C * powers / tau, 0.0
    return -A / tau, -B / tau, np.zeros_like(C), 0.0


def c2d_zoh(A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """Zero-order-hold discretisation of ``x' = A x + B u``:
    ``[[Ad, Bd], [0, 1]] = expm([[A, B], [0, 0]] dt)``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n,)
    dt : float
        Sampling period, s.

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n,)
    """
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * dt
    M[:n, n] = B * dt
    E = expm(M)
    return E[:n, :n].copy(), E[:n, n].copy()


def balance(M: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Diagonal balancing by powers of two (the scaling step of LAPACK's ``dgebal``).

    No permutations. Exact in floating point: the scales are powers of two.

    Parameters
    ----------
    M : ndarray, shape (n, n)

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


def expm(M: FloatArray) -> FloatArray:
    """Matrix exponential by scaling and squaring with the degree-13 Padé approximant.

    Higham (2005), always degree 13, after :func:`balance`: with ``B = D^-1 M D``,
    ``exp(M) = D exp(B) D^-1`` and ``exp(B)`` is ``s = max(0, ceil(log2(|B|_1 /
    theta_13)))`` squarings of ``r_13(B / 2^s)``.

    Parameters
    ----------
    M : ndarray, shape (n, n)
        Finite.

    Returns
    -------
    E : ndarray, shape (n, n)
        ``exp(M)``.

    """
    A, d = balance(M)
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
    R = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        R = R @ R
    return np.asarray(R * (d[:, None] / d[None, :]), dtype=np.float64)
