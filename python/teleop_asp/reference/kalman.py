"""Kalman-filter building blocks shared by the NumPy reference observers.

These are the readable statements of what ``crates/teleop-core/src/estimation/kalman.rs``
computes; the Rust core and these functions are checked against each other.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def symmetrize(P: FloatArray) -> FloatArray:
    """Return the symmetric part ``(P + Pᵀ) / 2`` of a square matrix.

    Parameters
    ----------
    P : ndarray, shape (n, n)

    Returns
    -------
    ndarray, shape (n, n)
    """
    return np.asarray(0.5 * (P + P.T), dtype=np.float64)


def joseph_update(
    x: FloatArray, P: FloatArray, nu: FloatArray, H: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray, float]:
    """Fuse one measurement: Kalman gain from a Cholesky factor, Joseph-form covariance.

    ``S = H P Hᵀ + R`` is factored (never inverted), ``K = P Hᵀ S⁻¹``,
    ``x⁺ = x + K ν`` and ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ``, symmetrised.

    Parameters
    ----------
    x : ndarray, shape (s,)
        Prior state.
    P : ndarray, shape (s, s)
        Prior covariance.
    nu : ndarray, shape (m,)
        Innovation ``y − h(x)``.
    H : ndarray, shape (m, s)
        Measurement Jacobian.
    R : ndarray, shape (m, m)
        Measurement covariance.

    Returns
    -------
    x : ndarray, shape (s,)
        Posterior state.
    P : ndarray, shape (s, s)
        Posterior covariance.
    nis : float
        Normalised innovation squared ``νᵀ S⁻¹ ν``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``S`` is not positive definite.
    """
    return joseph_update_partial(x, P, nu, H, R, np.ones(len(x), dtype=bool))


def joseph_update_partial(
    x: FloatArray,
    P: FloatArray,
    nu: FloatArray,
    H: FloatArray,
    R: FloatArray,
    update: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray, float]:
    """:func:`joseph_update` with some states held (a Schmidt, or "consider", update).

    The gain's rows where ``update`` is false are set to zero: those states keep their
    estimate and variance, while their correlations with the updated states are carried
    correctly. The Joseph form is exact for any gain, so ``P`` stays symmetric positive
    semi-definite.

    Parameters
    ----------
    x : ndarray, shape (s,)
        Prior state.
    P : ndarray, shape (s, s)
        Prior covariance.
    nu : ndarray, shape (m,)
        Innovation ``y − h(x)``.
    H : ndarray, shape (m, s)
        Measurement Jacobian.
    R : ndarray, shape (m, m)
        Measurement covariance.
    update : ndarray of bool, shape (s,)
        ``True`` where the state is updated, ``False`` where it is held.

    Returns
    -------
    x : ndarray, shape (s,)
        Posterior state.
    P : ndarray, shape (s, s)
        Posterior covariance.
    nis : float
        Normalised innovation squared ``νᵀ S⁻¹ ν``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``S`` is not positive definite.
    """
    S = H @ P @ H.T + R
    L = np.linalg.cholesky(S)
    PHt = P @ H.T
    Kt = np.linalg.solve(L.T, np.linalg.solve(L, PHt.T))
    K = Kt.T.copy()
    K[~np.asarray(update, dtype=bool), :] = 0.0
    z = np.linalg.solve(L, nu)
    nis = float(z @ z)
    x_new = x + K @ nu
    IKH = np.eye(x.shape[0]) - K @ H
    P_new = IKH @ P @ IKH.T + K @ R @ K.T
    return x_new, symmetrize(P_new), nis


def symmetric_definite_fault(P: FloatArray, asymmetry: float) -> str | None:
    """The tail of every estimator's health check (``estimation/health.rs``): ``"asymmetric"``
    when ``max|P − Pᵀ|`` exceeds ``asymmetry`` times the largest variance, ``"indefinite"``
    when ``P`` has no Cholesky factor, else ``None``.

    Parameters
    ----------
    P : ndarray, shape (n, n)
        A covariance, finite.
    asymmetry : float
        The relative asymmetry accepted.

    Returns
    -------
    str or None
    """
    scale = float(np.max(np.abs(np.diagonal(P))))
    if float(np.max(np.abs(P - P.T))) > asymmetry * scale:
        return "asymmetric"
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return "indefinite"
    return None
