"""The Kalman measurement update shared by the observers' twins
(``crates/teleop-core/src/estimation/kalman.rs``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ._checks import FloatArray

__all__ = ["joseph_update", "symmetrize"]


def symmetrize(P: FloatArray) -> FloatArray:
    """The symmetric part ``(P + Pᵀ)/2`` of a square matrix, shape ``(n, n)``."""
    return np.asarray(0.5 * (P + P.T), dtype=np.float64)


def joseph_update(
    x: FloatArray,
    P: FloatArray,
    nu: FloatArray,
    H: FloatArray,
    R: FloatArray,
    update: NDArray[np.bool_] | None = None,
) -> tuple[FloatArray, FloatArray, float]:
    """Fuse one measurement with the gain from a Cholesky factor and the Joseph form.

    ``S = H P Hᵀ + R = L Lᵀ`` (factored, never inverted), ``K = P Hᵀ S⁻¹``,
    ``x⁺ = x + K ν``, ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ`` symmetrised, and the
    normalised innovation squared ``νᵀ S⁻¹ ν = |L⁻¹ ν|²``.

    With ``update``, the rows of ``K`` where it is false are zero (a Schmidt, or
    "consider", update): those states keep their estimate and variance while their
    correlations with the others are carried. The Joseph form holds for any gain, so
    ``P⁺`` stays positive semi-definite.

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
    update : ndarray of bool, shape (s,), optional
        The states updated (default: all).

    Returns
    -------
    x : ndarray, shape (s,)
    P : ndarray, shape (s, s)
    nis : float

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``S`` is not positive definite.
    """
    L = np.linalg.cholesky(H @ P @ H.T + R)
    PHt = P @ H.T
    K = np.linalg.solve(L.T, np.linalg.solve(L, PHt.T)).T.copy()
    if update is not None:
        K[~np.asarray(update, dtype=bool), :] = 0.0
    z = np.linalg.solve(L, nu)
    IKH = np.eye(x.shape[0]) - K @ H
    P_new = IKH @ P @ IKH.T + K @ R @ K.T
    return x + K @ nu, symmetrize(P_new), float(z @ z)
