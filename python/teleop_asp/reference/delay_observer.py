"""NumPy twin of ``crates/teleop-core/src/estimation/delay_observer.rs``: the round-trip
delay observer, eqs. (16)-(20) read as DESIGN §3.6 reads them.

The master sends its position ``u`` forward; the slave echoes the last sample it received,
so the echo ``y(t) = u(t - tau)`` is ``u`` through a pure round-trip delay. The delay is
modelled by the Padé approximant of ``exp(-tau s)`` in the *scaled* realisation (states
with the units of ``u``: ``A = A1/tau``, ``B = B1/tau``, ``C = C1``), and an extended
Kalman filter estimates ``[w; tau]``, ``tau`` a random walk (eq. 19, ``S = 1``):
:func:`delay_update` fuses the echo, :func:`delay_predict` propagates over the tick.

Beyond the paper (``docs/delay_observer.md``): a fixed-gain filter cannot be both precise
on a constant delay and quick after a jump. A change detector watches the filter's
averaged normalised innovation squared; past a threshold it re-acquires ``tau`` from a
:class:`ModelBank` of fixed-delay Padé models run beside the filter on the same input (the
best one, refined by a parabola through its neighbours' costs) and resets the covariance.

The settings are explicit and taken as given (the core validates them). The observer's
health check and recovery (``docs/faults.md``) are not twinned: they do nothing on a
healthy run and are tested in Rust (``estimation::delay_observer::tests``).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ._checks import FloatArray
from .kalman import joseph_update, symmetrize
from .pade import pade_ss

__all__ = [
    "TAYLOR_DEGREE",
    "TAYLOR_THETA",
    "DelayObserver",
    "ModelBank",
    "delay_predict",
    "delay_update",
    "expm_taylor",
    "scaled_pade",
    "zoh_exponential",
]


#: Degree of the truncated Taylor series of the per-tick matrix exponential.
TAYLOR_DEGREE = 12
#: The argument is halved until its 1-norm is at most this, then squared back.
TAYLOR_THETA = 0.25


def scaled_pade(order: int) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """The scaled Padé realisation at ``tau = 1``, ``(A1 (n, n), B1 (n,), C1 (n,), D)``:
    for any ``tau``, ``(A1/tau, B1/tau, C1, D)`` realises the order-``n`` Padé approximant
    of ``exp(-tau s)`` (``docs/pade.md``)."""
    return pade_ss(1.0, order, realization="scaled")


def expm_taylor(M: FloatArray) -> FloatArray:
    """Matrix exponential by a degree-12 Taylor series with scaling and squaring.

    ``M`` is halved ``s`` times until ``‖M‖₁ / 2^s <= 0.25`` (truncation error below
    ``0.25^13/13! ≈ 2e-18`` relative), the series is evaluated in Horner form, and the
    result squared ``s`` times.

    Parameters
    ----------
    M : ndarray, shape (k, k)

    Returns
    -------
    ndarray, shape (k, k)
    """
    nrm = float(np.abs(M).sum(axis=0).max())
    s = 0
    while nrm > TAYLOR_THETA and s < 64:
        nrm *= 0.5
        s += 1
    Ms = M * (0.5**s)
    eye = np.eye(M.shape[0])
    E = eye.copy()
    for k in range(TAYLOR_DEGREE, 0, -1):
        E = eye + (Ms @ E) / k
    for _ in range(s):
        E = E @ E
    return np.asarray(E, dtype=np.float64)


def zoh_exponential(A1: FloatArray, B1: FloatArray, tau: float, dt: float) -> FloatArray:
    """The top ``n`` rows ``[Ad | Bd]`` of ``exp([[A1, B1], [0, 0]]·dt/tau)``: the
    zero-order-hold discretisation of the Padé model at delay ``tau``, shape (n, n + 1)."""
    n = B1.shape[0]
    h = dt / tau
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A1 * h
    M[:n, n] = B1 * h
    return expm_taylor(M)[:n, :]


def delay_predict(
    x: FloatArray, P: FloatArray, u: float, A1: FloatArray, B1: FloatArray, dt: float, Q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Propagate ``[w; tau]`` over one tick with the input ``u`` held.

    ``w⁺ = Ad(tau) w + Bd(tau) u`` (:func:`zoh_exponential`), ``tau⁺ = tau``. The
    Jacobian's last column uses the exact derivatives ``∂Ad/∂tau = −(h/tau) A1 Ad`` and
    ``∂Bd/∂tau = −(h/tau) Ad B1`` (``h = dt/tau``); ``P⁺ = F P Fᵀ + Q``, symmetrised.

    Parameters
    ----------
    x : ndarray, shape (n + 1,)
        ``[w; tau]``.
    P : ndarray, shape (n + 1, n + 1)
    u : float
        Input over the tick.
    A1 : ndarray, shape (n, n)
    B1 : ndarray, shape (n,)
    dt : float
    Q : ndarray, shape (n + 1, n + 1)
        Process-noise covariance added per tick.

    Returns
    -------
    x : ndarray, shape (n + 1,)
    P : ndarray, shape (n + 1, n + 1)
    """
    n = B1.shape[0]
    tau = float(x[n])
    h = dt / tau
    E = zoh_exponential(A1, B1, tau, dt)
    Ad, Bd = E[:, :n], E[:, n]
    w = x[:n]
    F = np.eye(n + 1)
    F[:n, :n] = Ad
    F[:n, n] = -(h / tau) * (A1 @ (Ad @ w) + Ad @ (B1 * u))
    x_new = x.copy()
    x_new[:n] = Ad @ w + Bd * u
    return x_new, symmetrize(F @ P @ F.T + Q)


def delay_update(
    x: FloatArray, P: FloatArray, u: float, y: float, C1: FloatArray, D: float, r: float
) -> tuple[FloatArray, FloatArray, float]:
    """Fuse the echo ``y = C1 w + D u + noise`` (Joseph form).

    Parameters
    ----------
    x : ndarray, shape (n + 1,)
    P : ndarray, shape (n + 1, n + 1)
    u : float
        Input at this tick (the feedthrough ``D u``).
    y : float
        Echo received at this tick.
    C1 : ndarray, shape (n,)
    D : float
    r : float
        Measurement variance.

    Returns
    -------
    x : ndarray, shape (n + 1,)
    P : ndarray, shape (n + 1, n + 1)
    nis : float
        Normalised innovation squared.
    """
    n = C1.shape[0]
    H = np.zeros((1, n + 1))
    H[0, :n] = C1
    nu = np.array([y - (C1 @ x[:n] + D * u)])
    return joseph_update(x, P, nu, H, np.array([[r]]))


class ModelBank:
    """Fixed-delay Padé models on a grid of delays, run on the observer's input, each
    scored by its exponentially weighted squared output error
    ``J_j ← (1 − β) J_j + β (y − C1 w_j − D u)²``, ``β = dt / window``.

    Parameters
    ----------
    order : int
        The models' Padé order ``n``.
    dt : float
        The tick they are discretised with, s.
    grid : array_like, shape (k,)
        The delays, s, evenly spaced, ``k >= 3``.
    window : float
        Time constant of the scores, s.
    """

    def __init__(self, order: int, dt: float, grid: npt.ArrayLike, window: float) -> None:
        A1, B1, self.C1, self.D = scaled_pade(order)
        self.grid: FloatArray = np.asarray(grid, dtype=np.float64)
        k = self.grid.shape[0]
        self.spacing = float(self.grid[-1] - self.grid[0]) / (k - 1)
        self.E = [zoh_exponential(A1, B1, float(t), dt) for t in self.grid]
        self.w: FloatArray = np.zeros((k, order))
        self.J: FloatArray = np.zeros(k)
        self.beta = dt / window

    def score(self, u: float, y: float) -> None:
        """Score every model on the echo ``y`` of the input ``u``."""
        e = y - (self.w @ self.C1 + self.D * u)
        self.J = (1.0 - self.beta) * self.J + self.beta * (e * e)

    def propagate(self, u: float) -> None:
        """Propagate every model over the tick with ``u`` held."""
        for j, E in enumerate(self.E):
            self.w[j] = E @ np.append(self.w[j], u)

    def best(self) -> tuple[int, float]:
        """The best model ``j`` (the first of the least ``J``) and its delay refined by the
        vertex of the parabola through ``J_{j−1}, J_j, J_{j+1}``, s."""
        J = self.J
        j = int(np.argmin(J))
        tau = float(self.grid[j])
        if 0 < j < len(J) - 1:
            a, b, c = float(J[j - 1]), float(J[j]), float(J[j + 1])
            den = a - 2.0 * b + c
            if den > 0.0:
                tau += 0.5 * (a - c) / den * self.spacing
        return j, tau


class DelayObserver:
    """The round-trip delay observer: Padé model, extended Kalman filter, and the change
    detector that re-acquires from a :class:`ModelBank`.

    Parameters
    ----------
    order : int
        Padé order ``n``.
    dt : float
        Tick, s.
    tau0 : float
        Initial delay estimate, s.
    tau_min, tau_max : float
        The clamp of the estimate (Assumption 1), s.
    Q : array_like, shape (n + 1, n + 1)
        Process-noise covariance added per tick on ``[w; tau]``.
    r : float
        Variance of one echo.
    P0 : array_like, shape (n + 1, n + 1)
        Initial covariance.
    bank : ModelBank or None
        The bank to re-acquire from; ``None``: the filter alone (the paper's).
    detect_window : float
        Time constant of the averaged normalised innovation squared, s.
    detect_threshold : float
        Re-acquire when that average exceeds this (it averages 1 when the model fits).
    holdoff : float
        Time after a re-acquisition during which no other is made, s.
    """

    def __init__(
        self,
        order: int,
        dt: float,
        tau0: float,
        tau_min: float,
        tau_max: float,
        Q: npt.ArrayLike,
        r: float,
        P0: npt.ArrayLike,
        bank: ModelBank | None,
        detect_window: float,
        detect_threshold: float,
        holdoff: float,
    ) -> None:
        self.order, self.dt, self.r = order, dt, r
        self.tau_min, self.tau_max = tau_min, tau_max
        self.A1, self.B1, self.C1, self.D = scaled_pade(order)
        self.Q: FloatArray = np.asarray(Q, dtype=np.float64)
        self.x: FloatArray = np.append(np.zeros(order), tau0)
        self.P: FloatArray = np.array(P0, dtype=np.float64)
        self.bank = bank
        self.alpha = dt / detect_window
        self.threshold = detect_threshold
        self.holdoff_ticks = math.floor(holdoff / dt + 0.5)  # Rust's round, x >= 0
        self.cool = 0
        self.nis_avg = 1.0
        self.skipped = self.reacquisitions = 0

    @property
    def tau(self) -> float:
        """The delay estimate, s."""
        return float(self.x[self.order])

    def step(self, u: float, y: float) -> float:
        """One tick: fuse the echo ``y`` (skipped if not finite) and watch the detector,
        clamp ``tau`` to ``[tau_min, tau_max]``, propagate with the sent position ``u``.

        Returns
        -------
        float
            The delay estimate, s.
        """
        n, bank = self.order, self.bank
        if math.isfinite(y):
            if bank is not None:
                bank.score(u, y)
            self.x, self.P, nis = delay_update(self.x, self.P, u, y, self.C1, self.D, self.r)
            self.nis_avg = (1.0 - self.alpha) * self.nis_avg + self.alpha * nis
            if self.cool > 0:
                self.cool -= 1
            elif bank is not None and self.nis_avg > self.threshold:
                # The model no longer fits: the delay jumped. Start again from the bank.
                j, tau = bank.best()
                self.x = np.append(bank.w[j], tau)
                self.P = np.diag(np.append(np.full(n, self.r), bank.spacing**2))
                self.nis_avg = 1.0
                self.cool = self.holdoff_ticks
                self.reacquisitions += 1
        else:
            self.skipped += 1
        self.x[n] = min(max(self.x[n], self.tau_min), self.tau_max)
        if bank is not None:
            bank.propagate(u)
        self.x, self.P = delay_predict(self.x, self.P, u, self.A1, self.B1, self.dt, self.Q)
        return self.tau
