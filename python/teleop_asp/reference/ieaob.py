"""NumPy twin of ``crates/teleop-core/src/estimation/ieaob.rs``: the IEAOB, eqs. (3), (13),
(21)–(23), for the 1-DOF Phantom joint of eq. (37).

State ``x = [q, q̇, M, v_v, v_c, T_ext]`` (DESIGN §2), measurement ``y = q + η``. A
continuous–discrete extended Kalman filter:

* propagation over the tick, the torque held (zero-order hold): one classical Runge–Kutta
  (RK4) step of ``ẋ = f(x, u)`` and of the transition matrix ``Φ̇ = F Φ``, then
  ``P ← Φ P Φᵀ + ½ dt (Φ Q_c Φᵀ + Q_c)``, ``Q_c = Q / dt`` (:func:`ieaob_predict`): the
  Riccati equation (13b) without its measurement term, solved over the tick;
* measurement update in Joseph form (:func:`ieaob_update`), the inertia floored after it;
* the Coulomb term's ``sgn(q̇)`` is ``tanh(q̇ / eps)`` in ``f`` and in its Jacobian ``F``;
* beyond the paper (``docs/ieaob.md``): a CUSUM test on the normalised innovation
  (:func:`cusum_step`) that re-opens the covariance of ``(q, q̇, T_ext)`` on an
  unexplained force, and a learning gate that holds ``M``, ``v_v``, ``v_c`` (a Schmidt
  update) while an external torque is estimated.

The settings are explicit and taken as given (the core validates them). The fault
handling around the filter (its health check, recovery and re-acquisition,
``docs/faults.md``) is not twinned: it does nothing on a healthy run and is tested in Rust
(``estimation::ieaob::tests``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ._checks import FloatArray
from .kalman import joseph_update, symmetrize

__all__ = [
    "HELD",
    "MAX_SUBSTEPS",
    "RK4_STEP",
    "Ieaob",
    "Jump",
    "cusum_step",
    "ieaob_predict",
    "ieaob_update",
    "phantom_joint_f",
    "phantom_joint_jacobian",
    "rk4_substeps",
    "smooth_sign",
]

RK4_STEP = 0.5
"""Largest ``dt·λ`` of one RK4 step of the propagation (see :func:`rk4_substeps`)."""
MAX_SUBSTEPS = 50
"""Most RK4 substeps in one tick."""

HELD = np.array([False, False, True, True, True, False])
"""The states a Schmidt update holds: the parameters ``M``, ``v_v``, ``v_c``."""

_H = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])


def smooth_sign(v: float, eps: float) -> float:
    """The smooth sign ``tanh(v / eps)`` that replaces ``sgn`` in (2) and (23)."""
    return math.tanh(v / eps)


def phantom_joint_f(x: FloatArray, u: float, sign: float, eps: float) -> FloatArray:
    """Drift ``f(x, u)`` of (3a)/(22a) for the joint (37), acceleration in row 2 (DESIGN §3.1).

    ``q̈ = (u ± T_ext − v_c tanh(q̇/eps) − v_v q̇) / M``.

    Parameters
    ----------
    x : ndarray, shape (6,)
        ``[q, q̇, M, v_v, v_c, T_ext]``.
    u : float
        Motor torque, N·m.
    sign : float
        ``+1`` (master: ``+T_h``) or ``−1`` (slave and the VIM's virtual slave: ``−T_e``).
    eps : float
        Smoothing velocity of the sign, rad/s.

    Returns
    -------
    ndarray, shape (6,)
    """
    _, qd, M, vv, vc, T = x
    qdd = (u + sign * T - (vc * smooth_sign(qd, eps) + vv * qd)) / M
    return np.array([qd, qdd, 0.0, 0.0, 0.0, 0.0])


def phantom_joint_jacobian(x: FloatArray, u: float, sign: float, eps: float) -> FloatArray:
    """Jacobian ``F = ∂f/∂x`` of :func:`phantom_joint_f`, eq. (22b).

    Row 2: ``F22 = −(v_v + v_c sech²(q̇/eps)/eps)/M``, ``F23 = −q̈/M``, ``F24 = −q̇/M``,
    ``F25 = −tanh(q̇/eps)/M``, ``F26 = ±1/M``; ``F21 = 0`` (nothing depends on ``q``).

    Parameters
    ----------
    x, u, sign, eps
        As :func:`phantom_joint_f`.

    Returns
    -------
    ndarray, shape (6, 6)
    """
    _, qd, M, vv, vc, T = x
    th = smooth_sign(qd, eps)
    qdd = (u + sign * T - (vc * th + vv * qd)) / M
    F = np.zeros((6, 6))
    F[0, 1] = 1.0
    F[1, 1] = -(vv + vc * (1.0 - th * th) / eps) / M
    F[1, 2] = -qdd / M
    F[1, 3] = -qd / M
    F[1, 4] = -th / M
    F[1, 5] = sign / M
    return F


def rk4_substeps(x: FloatArray, u: float, dt: float, sign: float, eps: float) -> int:
    """RK4 substeps of a tick: ``⌈dt·λ / RK4_STEP⌉`` clamped to ``1..=MAX_SUBSTEPS``.

    ``λ`` is the largest absolute row sum of the ``(q, q̇)`` block of ``F`` at ``(x, u)``,
    a bound on its eigenvalues; with the Phantom's values ``dt·λ ≈ 0.2`` (one step).
    """
    F = phantom_joint_jacobian(x, u, sign, eps)
    lam = max(abs(F[0, 0]) + abs(F[0, 1]), abs(F[1, 0]) + abs(F[1, 1]))
    return int(min(max(math.ceil(dt * lam / RK4_STEP), 1), MAX_SUBSTEPS))


def ieaob_predict(
    x: FloatArray, P: FloatArray, u: float, dt: float, Qc: FloatArray, sign: float, eps: float
) -> tuple[FloatArray, FloatArray]:
    """Propagate ``(x, P)`` over ``dt`` with ``u`` held: (13b) without its measurement term.

    Per (sub)step of length ``h``: one classical RK4 step of ``ẋ = f(x, u)`` together with
    the transition matrix ``Φ̇ = F(x) Φ``, ``Φ(0) = I`` (``F`` re-evaluated at every stage),
    then ``P ← Φ P Φᵀ + ½ h (Φ Qc Φᵀ + Qc)``: the exact solution
    ``P(h) = Φ P Φᵀ + ∫ Φ Qc Φᵀ`` of ``Ṗ = F P + P Fᵀ + Qc`` with the integral by the
    trapezoid rule, which keeps ``P`` positive semi-definite. One step per tick unless the
    dynamics are stiff, then :func:`rk4_substeps` equal substeps.

    Parameters
    ----------
    x : ndarray, shape (6,)
    P : ndarray, shape (6, 6)
    u : float
        Torque held, N·m.
    dt : float
        Time propagated over, s.
    Qc : ndarray, shape (6, 6)
        Continuous process-noise intensity, ``Q / dt`` for ``Q`` given per tick.
    sign, eps
        As :func:`phantom_joint_f`.

    Returns
    -------
    x : ndarray, shape (6,)
    P : ndarray, shape (6, 6)
        Symmetrised.
    """

    def fj(xs: FloatArray) -> tuple[FloatArray, FloatArray]:
        return phantom_joint_f(xs, u, sign, eps), phantom_joint_jacobian(xs, u, sign, eps)

    n = rk4_substeps(x, u, dt, sign, eps)
    hs = dt / n
    h = 0.5 * hs
    w = hs / 6.0
    eye = np.eye(6)
    for _ in range(n):
        # Stages of Φ̇ = FΦ from Φ = I: D1 = F1, D2 = F2 (I + h D1), ...
        k1, D1 = fj(x)
        k2, F2 = fj(x + h * k1)
        D2 = F2 @ (eye + h * D1)
        k3, F3 = fj(x + h * k2)
        D3 = F3 @ (eye + h * D2)
        k4, F4 = fj(x + hs * k3)
        D4 = F4 @ (eye + hs * D3)
        x = x + w * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        Phi = eye + w * (D1 + 2.0 * D2 + 2.0 * D3 + D4)
        P = Phi @ P @ Phi.T + h * (Phi @ Qc @ Phi.T + Qc)
    return x, symmetrize(P)


def ieaob_update(
    x: FloatArray, P: FloatArray, y: float, r: float, hold_parameters: bool = False
) -> tuple[FloatArray, FloatArray, float]:
    """Fuse the position measurement ``y = q + η`` (3b), Joseph form
    (:func:`teleop_asp.reference.kalman.joseph_update`).

    Parameters
    ----------
    x : ndarray, shape (6,)
    P : ndarray, shape (6, 6)
    y : float
        Measured position, rad.
    r : float
        Its variance, rad².
    hold_parameters : bool, optional
        Hold ``M``, ``v_v``, ``v_c`` (:data:`HELD`; a Schmidt update, the learning gate's).

    Returns
    -------
    x : ndarray, shape (6,)
    P : ndarray, shape (6, 6)
    nis : float
        Normalised innovation squared.
    """
    nu = np.array([y - x[0]])
    return joseph_update(x, P, nu, _H, np.array([[r]]), ~HELD if hold_parameters else None)


def cusum_step(g_pos: float, g_neg: float, e: float, drift: float) -> tuple[float, float]:
    """One step of the two-sided CUSUM on a normalised innovation ``e``:
    ``g⁺ ← max(0, g⁺ + e − drift)``, ``g⁻ ← max(0, g⁻ − e − drift)``."""
    return max(0.0, g_pos + e - drift), max(0.0, g_neg - e - drift)


@dataclass(frozen=True)
class Jump:
    """The force-jump detector's settings (``ieaob::JumpSettings``).

    Parameters
    ----------
    drift, threshold : float
        CUSUM drift ``k`` and threshold ``h`` on the normalised innovation.
    var_q, var_qd, var_t : float
        Variances added to ``P`` for ``q`` (rad²), ``q̇`` ((rad/s)²) and ``T_ext`` ((N·m)²)
        when it fires.
    refractory : int
        Ticks after a detection during which the CUSUM rests at zero.
    """

    drift: float
    threshold: float
    var_q: float
    var_qd: float
    var_t: float
    refractory: int


class Ieaob:
    """The IEAOB of one 1-DOF Phantom joint: :func:`ieaob_update` then
    :func:`ieaob_predict` each tick, with the detector and the learning gate.

    Parameters
    ----------
    sign : float
        ``+1`` (master) or ``−1`` (slave, VIM), see :func:`phantom_joint_f`.
    dt : float
        Tick, s.
    x0 : array_like, shape (6,)
        Initial estimate.
    P0 : array_like, shape (6, 6)
        Initial covariance.
    Q : array_like, shape (6, 6)
        Process-noise covariance added per tick (``Q_c = Q / dt``).
    r : float
        Variance of one position measurement, rad².
    eps : float
        Smoothing velocity of the Coulomb sign, rad/s.
    m_min : float
        Floor of the inertia estimate, kg·m².
    jump : Jump or None
        The force-jump detector, or none.
    learn_gate : float or None
        Learn ``M``, ``v_v``, ``v_c`` only while ``|T̂_ext|`` of the prior is at most this
        (N·m) and the detector neither fires nor rests; ``None``: always (the paper's).
    q_contact : float or None
        The per-tick variance of ``T_ext`` in place of ``Q[5, 5]`` while the parameters
        are held; ``None``: ``Q`` throughout.

    Attributes
    ----------
    x : ndarray, shape (6,)
    P : ndarray, shape (6, 6)
    g : ndarray, shape (2,)
        The CUSUM statistics ``[g⁺, g⁻]``.
    holding : bool
        The last update held the parameters.
    skipped, held, detections : int
        Measurements skipped (not finite), updates that held the parameters, detections.
    """

    def __init__(
        self,
        sign: float,
        dt: float,
        x0: npt.ArrayLike,
        P0: npt.ArrayLike,
        Q: npt.ArrayLike,
        r: float,
        eps: float,
        m_min: float,
        jump: Jump | None,
        learn_gate: float | None,
        q_contact: float | None,
    ) -> None:
        self.sign, self.dt, self.r, self.eps, self.m_min = sign, dt, r, eps, m_min
        self.jump, self.learn_gate = jump, learn_gate
        self.x: FloatArray = np.array(x0, dtype=np.float64)
        self.P: FloatArray = np.array(P0, dtype=np.float64)
        Qa = np.array(Q, dtype=np.float64)
        self.Qc = Qa / dt
        if q_contact is not None:
            Qa[5, 5] = q_contact
        self.Qc_contact = Qa / dt
        self.g: FloatArray = np.zeros(2)
        self.rest = 0
        self.holding = False
        self.skipped = self.held = self.detections = 0
        self.nis = 0.0

    def update(self, y: float, hold_parameters: bool = False) -> FloatArray:
        """Fuse ``y`` (skipped if not finite) and run the detector; the posterior ``x``.

        The parameters are held if ``hold_parameters`` (a caller that knows of a contact:
        the VIM) or the gate says so; a skipped measurement keeps the regime it was in.
        """
        x, P, g, jump = self.x, self.P, self.g, self.jump
        self.holding = self.holding or hold_parameters
        e = None
        if math.isfinite(y):
            e = (y - x[0]) / math.sqrt(P[0, 0] + self.r)
            fires = False
            if jump is not None and self.rest == 0:
                gp, gn = cusum_step(g[0], g[1], e, jump.drift)
                fires = gp > jump.threshold or gn > jump.threshold
            gate = self.learn_gate
            self.holding = hold_parameters or (
                gate is not None and (abs(x[5]) >= gate or self.rest > 0 or fires)
            )
            self.held += self.holding
            x, P, self.nis = ieaob_update(x, P, y, self.r, self.holding)
            x[2] = max(x[2], self.m_min)
        else:
            self.skipped += 1
        if jump is not None:
            if self.rest > 0:
                self.rest -= 1
            elif e is not None:
                g = np.array(cusum_step(g[0], g[1], e, jump.drift))
                if g[0] > jump.threshold or g[1] > jump.threshold:
                    # A jump of T_ext at an unknown recent tick has already moved q̇ and
                    # q: re-open the three.
                    P = P + np.diag([jump.var_q, jump.var_qd, 0.0, 0.0, 0.0, jump.var_t])
                    g = np.zeros(2)
                    self.rest = jump.refractory
                    self.detections += 1
        self.x, self.P, self.g = x, P, g
        return self.x

    def propagate(self, u: float, ticks: int = 1) -> FloatArray:
        """:func:`ieaob_predict` over ``ticks`` ticks with ``u`` held, the contact
        variance of ``T_ext`` if the last update held the parameters; the prior ``x``."""
        Qc = self.Qc_contact if self.holding else self.Qc
        self.x, self.P = ieaob_predict(self.x, self.P, u, self.dt * ticks, Qc, self.sign, self.eps)
        return self.x

    def step(self, y: float, u: float) -> FloatArray:
        """:meth:`update` with ``y``, then :meth:`propagate` with ``u``."""
        self.update(y)
        return self.propagate(u)

    def acceleration(self, u: float) -> float:
        """The model's ``q̈`` (row 2 of (22a)) at ``x`` under torque ``u``, rad/s²."""
        return float(phantom_joint_f(self.x, u, self.sign, self.eps)[1])
