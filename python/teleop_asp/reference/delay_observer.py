"""NumPy twin of ``crates/teleop-core/src/estimation/delay_observer.rs``: the round-trip
delay observer, eqs. (16)-(20) read as DESIGN §3.6 reads them.

The master sends its position ``u`` forward; the slave echoes the last sample it received,
so the echo ``y(t) = u(t - tau)`` is ``u`` through a pure round-trip delay. The delay is
modelled by the Padé approximant of ``exp(-tau s)`` in the *scaled* realisation (states
with the units of ``u``: ``A = A1/tau``, ``B = B1/tau``, ``C = C1``), and an extended
Kalman filter estimates ``[w; tau]``, ``tau`` a random walk (eq. 19, ``S = 1``).

Beyond the paper: a fixed-gain filter cannot be both precise on a constant delay and quick
after a jump. A change detector watches the filter's normalised innovations; when they are
too large for too long it re-acquires ``tau`` from a bank of fixed-delay Padé models that
run beside the filter on the same input (the best one, refined by a parabola through its
neighbours' costs), resets the covariance and lets the filter refine from there.

Around it, as the Rust core (``docs/faults.md``): a ``u`` beyond the plausibility bound
:data:`SIGNAL_MAX` is refused, a ``y`` beyond it skipped; each tick ends with a health
check (:meth:`DelayObserver.check_health`) whose fault is recovered from
(:meth:`DelayObserver.recover`).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ..errors import InputError
from . import _checks
from ._checks import SIGNAL_MAX
from .ieaob import HEALTH_ASYMMETRY, HEALTH_GROWTH
from .kalman import joseph_update, symmetric_definite_fault, symmetrize
from .pade import MAX_ORDER, pade_ss

__all__ = [
    "MAX_TAU",
    "SIGNAL_MAX",
    "TAYLOR_DEGREE",
    "TAYLOR_THETA",
    "DelayObserver",
    "delay_predict",
    "delay_update",
    "expm_taylor",
    "scaled_pade",
]

FloatArray = npt.NDArray[np.float64]

#: Degree of the truncated Taylor series of the per-tick matrix exponential.
TAYLOR_DEGREE = 12
#: The argument is halved until its 1-norm is at most this, then squared back.
TAYLOR_THETA = 0.25
#: Largest ``tau_max`` (s), ``delay_observer::MAX_TAU``: ``tau`` is a round trip.
MAX_TAU = 60.0


def scaled_pade(order: int) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """The scaled Padé realisation at ``tau = 1``: ``(A1, B1, C1, D)``.

    For any ``tau``, ``A = A1 / tau``, ``B = B1 / tau``, ``C = C1`` and ``D`` realise the
    Padé approximant of ``exp(-tau s)`` of this order (see ``docs/pade.md``).

    Parameters
    ----------
    order : int
        Padé order ``n`` in ``1..=10``.

    Returns
    -------
    A1 : ndarray, shape (n, n)
    B1 : ndarray, shape (n,)
    C1 : ndarray, shape (n,)
    D : float
    """
    return pade_ss(1.0, order, realization="scaled")


def expm_taylor(M: FloatArray) -> FloatArray:
    """Matrix exponential by a degree-12 Taylor series with scaling and squaring.

    The per-tick exponential of the delay observer: ``M`` is halved ``s`` times until
    ``‖M‖₁ / 2^s <= 0.25`` (truncation error below ``0.25^13/13! ≈ 2e-18`` relative), the
    series is evaluated in Horner form, and the result squared ``s`` times.

    Parameters
    ----------
    M : ndarray, shape (k, k)

    Returns
    -------
    ndarray, shape (k, k)
    """
    nrm = 0.0
    for j in range(M.shape[1]):
        col = 0.0
        for i in range(M.shape[0]):
            col += abs(M[i, j])
        nrm = max(nrm, col)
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


def _discretize(
    A1: FloatArray, B1: FloatArray, tau: float, dt: float
) -> tuple[FloatArray, FloatArray]:
    n = B1.shape[0]
    h = dt / tau
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A1 * h
    M[:n, n] = B1 * h
    E = expm_taylor(M)
    return E[:n, :n].copy(), E[:n, n].copy()


def delay_predict(
    x: FloatArray, P: FloatArray, u: float, A1: FloatArray, B1: FloatArray, dt: float, Q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Propagate ``[w; tau]`` over one tick with the input ``u`` held (zero-order hold).

    ``w⁺ = Ad(tau) w + Bd(tau) u`` with ``Ad = exp(A1 dt/tau)`` and
    ``Bd = ∫₀^dt exp(A s) ds B``, both read off one exponential of
    ``[[A1, B1], [0, 0]] dt/tau``; ``tau⁺ = tau``. The Jacobian's last column uses the exact
    derivatives ``∂Ad/∂tau = −(h/tau) A1 Ad`` and ``∂Bd/∂tau = −(h/tau) Ad B1``
    (``h = dt/tau``); ``P⁺ = F P Fᵀ + Q``, symmetrised.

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
    Ad, Bd = _discretize(A1, B1, tau, dt)
    w = x[:n]
    F = np.eye(n + 1)
    F[:n, :n] = Ad
    F[:n, n] = -(h / tau) * (A1 @ (Ad @ w) + Ad @ (B1 * u))
    x_new = x.copy()
    x_new[:n] = Ad @ w + Bd * u
    P_new = symmetrize(F @ P @ F.T + Q)
    return x_new, P_new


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


class DelayObserver:
    """Round-trip delay observer: Padé model + extended Kalman filter + re-acquisition.

    Parameters
    ----------
    order : int, optional
        Padé order ``n`` in ``1..=10``.
    dt : float, optional
        Tick (s).
    tau0 : float, optional
        Initial delay estimate (s), within ``[tau_min, tau_max]``.
    tau_min, tau_max : float, optional
        Bounds of the estimate (Assumption 1), ``0 < tau_min < tau_max <= MAX_TAU``.
    q : array_like, shape (n + 1,) or (n + 1, n + 1), optional
        Process-noise covariance added per tick on ``[w; tau]`` (``w`` in units of ``u``).
    r : float, optional
        Variance of one echo measurement.
    p0 : array_like, shape (n + 1,) or (n + 1, n + 1), optional
        Initial covariance.
    reacquire : bool, optional
        Enable the change detector and the model bank.
    bank_size : int, optional
        Number of fixed-delay models, evenly spaced on ``[tau_min, tau_max]`` (>= 3).
    bank_window : float, optional
        Time constant (s) of the bank's exponentially weighted squared output errors.
    detect_window : float, optional
        Time constant (s) of the averaged normalised innovation squared, >= ``dt``.
    detect_threshold : float, optional
        Re-acquire when that average exceeds this (its mean is 1 when the model fits).
    holdoff : float, optional
        Time (s) after a re-acquisition during which no other is made.
    """

    def __init__(
        self,
        order: int = 2,
        dt: float = 1e-3,
        tau0: float = 0.1,
        tau_min: float = 0.01,
        tau_max: float = 0.5,
        q: npt.ArrayLike | None = None,
        r: float = 1e-6,
        p0: npt.ArrayLike | None = None,
        *,
        reacquire: bool = True,
        bank_size: int = 50,
        bank_window: float = 0.02,
        detect_window: float = 0.02,
        detect_threshold: float = 4.0,
        holdoff: float = 0.03,
    ) -> None:
        n = _checks.integer_in("order", order, 1, MAX_ORDER)
        self.order = n
        self.dt = _checks.positive("dt", dt)
        self.tau_min = _checks.positive("tau_min", tau_min)
        self.tau_max = _checks.positive("tau_max", tau_max)
        if self.tau_max > MAX_TAU:
            raise _checks._refuse("tau_max", tau_max, f"must be <= {MAX_TAU} s (MAX_TAU)")
        if not self.tau_min < self.tau_max:
            raise _checks._refuse("tau_min", tau_min, f"must be < tau_max = {tau_max}")
        tau0 = _checks.finite("tau0", tau0)
        if not self.tau_min <= tau0 <= self.tau_max:
            raise _checks._refuse(
                "tau0", tau0, f"must lie in [tau_min, tau_max] = [{tau_min}, {tau_max}]"
            )
        self.r = _checks.positive("r", r)
        q = np.full(n + 1, 1e-10) if q is None else q
        p0 = np.full(n + 1, 1e-2) if p0 is None else p0
        self.Q = _checks.covariance("q", q, n + 1, definite=False)
        self.P0 = _checks.covariance("p0", p0, n + 1, definite=True)
        self.reacquire = bool(reacquire)
        self.bank_size = _checks.integer_in("bank_size", bank_size, 3, 10_000)
        self.bank_window = _checks.positive("bank_window", bank_window)
        if self.bank_window < self.dt:
            raise _checks._refuse("bank_window", bank_window, f"must be >= dt = {dt}")
        self.detect_window = _checks.positive("detect_window", detect_window)
        if self.detect_window < self.dt:
            raise _checks._refuse("detect_window", detect_window, f"must be >= dt = {dt}")
        self.detect_threshold = _checks.positive("detect_threshold", detect_threshold)
        self.holdoff = _checks.nonnegative("holdoff", holdoff)

        self.A1, self.B1, self.C1, self.D = scaled_pade(n)
        self.x = np.zeros(n + 1)
        self.x[n] = tau0
        self.P = self.P0.copy()
        self._tau0 = tau0
        self.skipped = 0
        self.reacquisitions = 0
        self.nis_avg = 1.0
        self._alpha = self.dt / self.detect_window
        self._beta = self.dt / self.bank_window
        self._holdoff_ticks = round(self.holdoff / self.dt)
        self._cool = 0
        self.grid = np.linspace(self.tau_min, self.tau_max, self.bank_size)
        self._spacing = (self.tau_max - self.tau_min) / (self.bank_size - 1)
        self._bank_E = [self._bank_matrix(t) for t in self.grid]
        self._bank_w = np.zeros((self.bank_size, n))
        self._bank_J = np.zeros(self.bank_size)
        self.recoveries = 0
        # The Padé states in steady state for a unit input held (their echo is the input).
        self._w_ss = -np.linalg.solve(self.A1, self.B1)
        # The health check's bounds: the variance of tau and of the predicted echo C1'w.
        rng = self.tau_max - self.tau_min
        self._tau_var_max = HEALTH_GROWTH * max(float(self.P0[n, n]), rng * rng)
        echo0 = float(self.C1 @ self.P0[:n, :n] @ self.C1)
        self._echo_var_max = HEALTH_GROWTH * max(echo0, self.r)

    @classmethod
    def paper(cls, dt: float = 1e-3) -> DelayObserver:
        """The settings printed in section IV.A: order 2, ``R_t = 1e-4``,
        ``Q_t = diag(1e-7, 1e-7, 1e-6)``, ``P_t0 = diag(1e-6, 1e-6, 1e-4)``, no
        re-acquisition. The printed initial delay 0 lies outside any valid range; it is
        read as ``tau_min``.

        Parameters
        ----------
        dt : float, optional
            Tick (s).

        Returns
        -------
        DelayObserver
        """
        return cls(
            order=2,
            dt=dt,
            tau0=0.01,
            tau_min=0.01,
            tau_max=0.5,
            q=[1e-7, 1e-7, 1e-6],
            r=1e-4,
            p0=[1e-6, 1e-6, 1e-4],
            reacquire=False,
        )

    def _bank_matrix(self, tau: float) -> FloatArray:
        n = self.order
        h = self.dt / tau
        M = np.zeros((n + 1, n + 1))
        M[:n, :n] = self.A1 * h
        M[:n, n] = self.B1 * h
        return expm_taylor(M)[:n, :]

    @property
    def tau(self) -> float:
        """Current delay estimate (s), within ``[tau_min, tau_max]``."""
        return float(self.x[self.order])

    def _reacquire_now(self) -> None:
        n = self.order
        J = self._bank_J
        j = 0
        for i in range(1, self.bank_size):
            if J[i] < J[j]:
                j = i
        tau = float(self.grid[j])
        if 0 < j < self.bank_size - 1:
            a, b, c = float(J[j - 1]), float(J[j]), float(J[j + 1])
            den = a - 2.0 * b + c
            if den > 0.0:
                tau += 0.5 * (a - c) / den * self._spacing
        self.x[:n] = self._bank_w[j]
        self.x[n] = tau
        self.P = np.diag(np.concatenate([np.full(n, self.r), [self._spacing**2]]))
        self.nis_avg = 1.0
        self._cool = self._holdoff_ticks
        self.reacquisitions += 1

    def check_health(self, u: float) -> str | None:
        """Check ``x`` and ``P`` (``DelayObserver::check_health``): finite, ``P`` symmetric
        (to ``HEALTH_ASYMMETRY``) and positive definite, the variance of ``tau`` at most
        ``HEALTH_GROWTH`` times the larger of its ``P0`` and ``(tau_max - tau_min)²``, that
        of the predicted echo ``C1ᵀ P C1`` at most ``HEALTH_GROWTH`` times the larger of its
        value under ``P0`` and ``r``. On a fault :meth:`recover` with ``u`` and return it.

        Parameters
        ----------
        u : float
            The input held now.

        Returns
        -------
        str or None
            ``"non_finite"``, ``"unbounded"``, ``"asymmetric"``, ``"indefinite"``, or
            ``None`` when healthy.
        """
        fault = self._health()
        if fault is not None:
            self.recover(u)
        return fault

    def _health(self) -> str | None:
        n = self.order
        x, P = self.x, self.P
        if not (np.isfinite(x).all() and np.isfinite(P).all()):
            return "non_finite"
        with np.errstate(over="ignore", invalid="ignore"):
            echo = float(self.C1 @ P[:n, :n] @ self.C1)
        if P[n, n] > self._tau_var_max or echo > self._echo_var_max:
            return "unbounded"
        return symmetric_definite_fault(P, HEALTH_ASYMMETRY)

    def recover(self, u: float) -> None:
        """The recovery from a health fault (``DelayObserver::recover``): ``P ← P0``,
        ``tau`` kept (clamped; ``tau0`` if not finite), the Padé states those of the bank's
        model nearest ``tau`` when the bank runs, else the steady state ``-A1⁻¹ B1 u``;
        counted in ``recoveries``.

        Parameters
        ----------
        u : float
            The input held now.
        """
        n = self.order
        tau = float(self.x[n])
        tau = min(max(tau, self.tau_min), self.tau_max) if math.isfinite(tau) else self._tau0
        j = min(math.floor((tau - self.tau_min) / self._spacing + 0.5), self.bank_size - 1)
        x = self.x.copy()
        if self.reacquire and np.isfinite(self._bank_w[j]).all():
            x[:n] = self._bank_w[j]
        else:
            x[:n] = self._w_ss * (u if math.isfinite(u) else 0.0)
        x[n] = tau
        self.x = x
        self.P = self.P0.copy()
        self.nis_avg = 1.0
        if not np.isfinite(self._bank_J).all():
            self._bank_J = np.zeros(self.bank_size)
        self.recoveries += 1

    def step(self, u: float, y: float) -> float:
        """One tick: fuse the echo ``y``, then propagate with the sent position ``u``, then
        :meth:`check_health`.

        Parameters
        ----------
        u : float
            Position sent forward at this tick (finite, within :data:`SIGNAL_MAX`).
        y : float
            Echo received at this tick; NaN, infinite or beyond :data:`SIGNAL_MAX` skips
            the update (counted).

        Returns
        -------
        float
            The delay estimate (s), clamped to ``[tau_min, tau_max]``.
        """
        u = float(u)
        y = float(y)
        if not math.isfinite(u):
            raise InputError(f"u must be finite, got {u}", field="u")
        if abs(u) > SIGNAL_MAX:
            raise InputError(f"u must be within {SIGNAL_MAX:g}, got {u}", field="u")
        n = self.order
        if abs(y) <= SIGNAL_MAX:
            if self.reacquire:
                e = y - (self._bank_w @ self.C1 + self.D * u)
                self._bank_J = (1.0 - self._beta) * self._bank_J + self._beta * (e * e)
            try:
                self.x, self.P, nis = delay_update(self.x, self.P, u, y, self.C1, self.D, self.r)
            except np.linalg.LinAlgError:
                # As the Rust core: cannot happen with r > 0 and P kept PSD; if it does,
                # the measurement is dropped like a non-finite one.
                self.skipped += 1
            else:
                self.nis_avg = (1.0 - self._alpha) * self.nis_avg + self._alpha * nis
                if self._cool > 0:
                    self._cool -= 1
                elif self.reacquire and self.nis_avg > self.detect_threshold:
                    self._reacquire_now()
        else:
            self.skipped += 1
        self.x[n] = min(max(self.x[n], self.tau_min), self.tau_max)
        if self.reacquire:
            z = np.concatenate([self._bank_w, np.full((self.bank_size, 1), u)], axis=1)
            for j in range(self.bank_size):
                self._bank_w[j] = self._bank_E[j] @ z[j]
        self.x, self.P = delay_predict(self.x, self.P, u, self.A1, self.B1, self.dt, self.Q)
        self.check_health(u)
        return self.tau

    def run(self, u: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Step over whole arrays.

        Parameters
        ----------
        u : array_like, shape (T,)
        y : array_like, shape (T,)

        Returns
        -------
        ndarray, shape (T,)
            The estimate after each tick.
        """
        ua = np.asarray(u, dtype=np.float64)
        ya = np.asarray(y, dtype=np.float64)
        if ua.ndim != 1 or ya.shape != ua.shape:
            raise InputError(
                f"u and y must be 1-D of equal length, got {ua.shape} and {ya.shape}", field="y"
            )
        return np.array([self.step(a, b) for a, b in zip(ua, ya, strict=False)], dtype=np.float64)
