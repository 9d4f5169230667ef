"""NumPy twin of ``crates/teleop-core/src/estimation/ieaob.rs``: the IEAOB, eqs. (3), (13),
(21)–(23), for the 1-DOF Phantom joint of eq. (37).

State ``x = [q, q̇, M, v_v, v_c, T_ext]`` (DESIGN §2), measurement ``y = q + η``. A
continuous–discrete extended Kalman filter:

* propagation over the tick, the torque held (zero-order hold): one classical Runge–Kutta
  (RK4) step of ``ẋ = f(x, u)`` and of the transition matrix ``Φ̇ = F Φ``, then
  ``P ← Φ P Φᵀ + ½ dt (Φ Q_c Φᵀ + Q_c)``, ``Q_c = Q / dt``: the Riccati equation (13b)
  without its measurement term, solved over the tick;
* measurement update in Joseph form (:func:`teleop_asp.reference.kalman.joseph_update`);
* the Coulomb term's ``sgn(q̇)`` is ``tanh(q̇ / eps)`` in ``f`` and in its Jacobian ``F``;
* the inertia is floored at ``m_min`` after each update;
* beyond the paper, a CUSUM test on the normalised innovation detects an unexplained force
  and re-opens the covariance of ``(q, q̇, T_ext)`` (see ``docs/ieaob.md``);
* the fault handling of ``docs/faults.md``: :meth:`Ieaob.check_health` (``X̂``, ``P``
  finite, ``P`` symmetric, positive definite and bounded by :data:`HEALTH_GROWTH` ``·P₀``),
  :meth:`Ieaob.recover` and :meth:`Ieaob.reacquire`.

Every function here is the readable statement of what the Rust core computes; the two are
checked against each other to 1e-9 relative by ``tests/test_ieaob_twin.py``.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ..errors import ConfigError, InputError, NumericalError
from ._checks import SIGNAL_MAX, covariance, nonnegative, positive
from .kalman import joseph_update_partial, symmetric_definite_fault, symmetrize

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "HEALTH_ASYMMETRY",
    "HEALTH_GROWTH",
    "MAX_SUBSTEPS",
    "N_STATES",
    "RK4_STEP",
    "SIGNAL_MAX",
    "Ieaob",
    "cusum_step",
    "default_settings",
    "ieaob_predict",
    "ieaob_update",
    "ieaob_update_held",
    "paper_settings",
    "phantom_joint_f",
    "phantom_joint_jacobian",
    "rk4_substeps",
    "side_sign",
    "smooth_sign",
]

N_STATES = 6
"""State size of the 1-DOF IEAOB: ``[q, q̇, M, v_v, v_c, T_ext]``."""

_X0 = {
    # Section IV.A: the master's model is exact, the slave's is 20 % low.
    "master": (0.0, 0.0, 5.0e-3, -1.5e-3, 1.0e-3, 0.0),
    "slave": (0.0, 0.0, 4.0e-3, -1.2e-3, 0.8e-3, 0.0),
}
# Tuned defaults (docs/ieaob.md): variances added per tick, and of one measurement.
_Q_DEFAULT = (1e-14, 1e-10, 1e-20, 1e-20, 1e-20, 1e-12)
_R_DEFAULT = 1e-8
_P0_DEFAULT = (1e-8, 1e-6, 1e-6, 1e-6, 1e-6, 1e-4)
# Section IV.A as printed.
_Q_PAPER = (1e-7, 1e-7, 1e-7, 1e-7, 1e-7, 1e-6)
_R_PAPER = 1e-4
_P0_PAPER = (1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-4)


def side_sign(side: str) -> float:
    """Sign with which the external torque enters (1a)/(1b).

    Parameters
    ----------
    side : {"master", "slave"}
        ``"master"``: ``+T_h``; ``"slave"`` (and the VIM's virtual slave): ``−T_e``.

    Returns
    -------
    float
        ``+1.0`` or ``-1.0``.

    Raises
    ------
    ConfigError
        For any other ``side`` (field ``"side"``).
    """
    if side == "master":
        return 1.0
    if side == "slave":
        return -1.0
    raise ConfigError(
        f"invalid setting side = {side}: must be 'master' or 'slave'",
        field="side",
        value=str(side),
    )


def default_settings(side: str) -> dict[str, FloatArray]:
    """The tuned defaults: ``x0`` of section IV.A for ``side``, ``q``, ``r``, ``p0``.

    Returns
    -------
    dict
        ``x0`` (6,), ``q`` (6,) per-tick variances, ``r`` (1, 1), ``p0`` (6,).
    """
    side_sign(side)
    return {
        "x0": np.array(_X0[side]),
        "q": np.array(_Q_DEFAULT),
        "r": np.array([[_R_DEFAULT]]),
        "p0": np.array(_P0_DEFAULT),
    }


def paper_settings(side: str) -> dict[str, FloatArray]:
    """Section IV.A as printed: ``x0`` for ``side``, ``Q``, ``R`` and ``P0``.

    Returns
    -------
    dict
        ``x0`` (6,), ``q`` (6,), ``r`` (1, 1), ``p0`` (6,).
    """
    side_sign(side)
    return {
        "x0": np.array(_X0[side]),
        "q": np.array(_Q_PAPER),
        "r": np.array([[_R_PAPER]]),
        "p0": np.array(_P0_PAPER),
    }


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
        Motor torque.
    sign : float
        ``+1`` (master) or ``−1`` (slave), see :func:`side_sign`.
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


RK4_STEP = 0.5
"""Largest ``dt·λ`` of one RK4 step of the propagation (see :func:`rk4_substeps`)."""
MAX_SUBSTEPS = 50
"""Most RK4 substeps in one tick."""


def rk4_substeps(x: FloatArray, u: float, dt: float, sign: float, eps: float) -> int:
    """RK4 substeps of a tick: ``⌈dt·λ / RK4_STEP⌉`` clamped to ``1..=MAX_SUBSTEPS``.

    ``λ`` is the largest absolute row sum of the ``(q, q̇)`` block of ``F`` at ``(x, u)``,
    a bound on its eigenvalues; with the Phantom's values ``dt·λ ≈ 0.2`` (one step).

    Raises
    ------
    NumericalError
        If the Jacobian is not finite.
    """
    F = phantom_joint_jacobian(x, u, sign, eps)
    lam = 0.0
    for i in range(2):
        lam = max(lam, abs(F[i, 0]) + abs(F[i, 1]))
    if not math.isfinite(lam):
        raise NumericalError("Jacobian is not finite")
    n = math.ceil(dt * lam / RK4_STEP)
    return int(min(max(n, 1), MAX_SUBSTEPS))


def ieaob_predict(
    x: FloatArray, P: FloatArray, u: float, dt: float, Qc: FloatArray, sign: float, eps: float
) -> tuple[FloatArray, FloatArray]:
    """Propagate ``(x, P)`` over one tick with ``u`` held: (13b) without its measurement term.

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
        Torque held over the tick.
    dt : float
        Tick, s.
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


_H = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])


def ieaob_update(
    x: FloatArray, P: FloatArray, y: float, R: FloatArray, hold_parameters: bool = False
) -> tuple[FloatArray, FloatArray, float]:
    """Fuse the position measurement ``y = q + η`` (3b), Joseph form.

    Parameters
    ----------
    x : ndarray, shape (6,)
    P : ndarray, shape (6, 6)
    y : float
        Measured position, rad.
    R : ndarray, shape (1, 1)
        Measurement variance, rad².
    hold_parameters : bool, optional
        Hold ``M``, ``v_v``, ``v_c`` (a Schmidt update, the learning gate's).

    Returns
    -------
    x : ndarray, shape (6,)
    P : ndarray, shape (6, 6)
    nis : float
        Normalised innovation squared.

    Raises
    ------
    NumericalError
        If the innovation covariance is not positive definite.
    """
    nu = np.array([y - x[0]])
    try:
        return joseph_update_partial(x, P, nu, _H, R, _LEARN if hold_parameters else _ALL)
    except np.linalg.LinAlgError as e:
        raise NumericalError("innovation covariance is not positive definite") from e


# The Schmidt update of the learning gate holds θ = M, v_v and v_c (indices 2, 3, 4).
_LEARN = np.array([True, True, False, False, False, True])
_ALL = np.ones(6, dtype=bool)


def ieaob_update_held(
    x: FloatArray, P: FloatArray, y: float, R: FloatArray
) -> tuple[FloatArray, FloatArray, float]:
    """:func:`ieaob_update` with ``M``, ``v_v`` and ``v_c`` held (``docs/ieaob.md``).

    Parameters
    ----------
    x : ndarray, shape (6,)
    P : ndarray, shape (6, 6)
    y : float
        Measured position, rad.
    R : ndarray, shape (1, 1)
        Measurement variance, rad².

    Returns
    -------
    x : ndarray, shape (6,)
    P : ndarray, shape (6, 6)
    nis : float
    """
    return ieaob_update(x, P, y, R, hold_parameters=True)


def cusum_step(g_pos: float, g_neg: float, e: float, drift: float) -> tuple[float, float]:
    """One step of the two-sided CUSUM on a normalised innovation ``e``.

    ``g⁺ ← max(0, g⁺ + e − drift)``, ``g⁻ ← max(0, g⁻ − e − drift)``.

    Returns
    -------
    g_pos, g_neg : float
    """
    return max(0.0, g_pos + e - drift), max(0.0, g_neg - e - drift)


def _scalar(name: str, v: npt.ArrayLike) -> float:
    a = np.asarray(v, dtype=np.float64)
    if a.shape not in ((), (1,)):
        raise InputError(f"{name} must be a float or have shape (1,), got {a.shape}", field=name)
    return float(a.reshape(()))


# Overflow and NaN as the Rust arithmetic has them, without warnings: the results are
# checked for finiteness afterwards (and the failure raised as NumericalError).
def _ieee() -> np.errstate:
    return np.errstate(over="ignore", invalid="ignore", divide="ignore")


HEALTH_GROWTH = 1e8
"""Each variance may grow to this multiple of its initial value before
:meth:`Ieaob.check_health` calls the covariance unbounded (``ieaob::HEALTH_GROWTH``)."""

HEALTH_ASYMMETRY = 1e-9
"""Largest relative asymmetry ``max|P − Pᵀ| / max P_ii`` :meth:`Ieaob.check_health` accepts."""


_Fused = tuple[FloatArray, FloatArray, FloatArray, int, int, float, int, int, bool]


class Ieaob:
    """The IEAOB of one 1-DOF Phantom joint, same constructor and methods as
    :class:`teleop_asp.Ieaob`.

    Parameters
    ----------
    side : {"master", "slave"}
        Sign of the external torque (``+T_h`` / ``−T_e``) and that side's defaults.
    dt : float
        Tick, s.
    x0 : array_like, shape (6,), optional
        Initial estimate; default section IV.A for ``side``.
    q : array_like, shape (6,) or (6, 6), optional
        Process-noise variance added per tick (``Q_c = q / dt``); PSD.
    r : float or array_like, shape (1, 1), optional
        Variance of one position measurement, rad²; > 0.
    p0 : array_like, shape (6,) or (6, 6), optional
        Initial covariance; SPD.
    eps : float
        Smoothing velocity of the Coulomb sign, rad/s.
    m_min : float
        Floor of the inertia estimate, kg·m².
    detect : bool
        Run the CUSUM force-jump detector.
    cusum_drift, cusum_threshold : float
        CUSUM drift ``k`` and threshold ``h`` on the normalised innovation.
    jump_var_q, jump_var_qd, jump_var_t : float
        Variances added to ``P`` for ``q`` (rad²), ``q̇`` ((rad/s)²) and ``T_ext`` ((N·m)²)
        when the detector fires.
    refractory : int
        Ticks after a detection during which the CUSUM is held at zero.
    learn_gate : float or None
        Beyond the paper: learn ``M``, ``v_v``, ``v_c`` only while ``|T̂_ext|`` (of the
        prior) is at most this, N·m, and the detector is not resting after a detection;
        otherwise the update holds them (a Schmidt update, :func:`ieaob_update_held`).
        ``None``: always learn (the paper's filter).
    contact_q_t : float or None
        Beyond the paper: the per-tick variance of ``T_ext`` while the parameters are held
        (by the gate or by :meth:`update_holding`), in place of ``q[5]``: against a wall
        the external torque moves with the joint and needs a larger one. ``None``: ``q``
        throughout.
    """

    def __init__(
        self,
        side: str,
        dt: float = 1e-3,
        x0: npt.ArrayLike | None = None,
        q: npt.ArrayLike | None = None,
        r: npt.ArrayLike | None = None,
        p0: npt.ArrayLike | None = None,
        *,
        eps: float = 1e-3,
        m_min: float = 1e-5,
        detect: bool = True,
        cusum_drift: float = 0.5,
        cusum_threshold: float = 10.0,
        jump_var_q: float = 1e-6,
        jump_var_qd: float = 1e-2,
        jump_var_t: float = 1e-4,
        refractory: int = 200,
        learn_gate: float | None = None,
        contact_q_t: float | None = None,
    ) -> None:
        self._sign = side_sign(side)
        self.side = side
        self.dt = positive("dt", dt)
        self.eps = positive("eps", eps)
        self.m_min = positive("m_min", m_min)
        d = default_settings(side)
        x0a = np.asarray(d["x0"] if x0 is None else x0, dtype=np.float64)
        if x0a.shape != (N_STATES,):
            raise InputError(f"x0 must have shape ({N_STATES},), got {x0a.shape}", field="x0")
        for i, v in enumerate(x0a):
            if not math.isfinite(v):
                raise ConfigError(
                    f"invalid setting x0[{i}] = {v}: must be finite", field=f"x0[{i}]", value=str(v)
                )
        if not x0a[2] >= self.m_min:
            raise ConfigError(
                f"invalid setting x0[2] = {x0a[2]}: inertia must be >= m_min = {self.m_min}",
                field="x0[2]",
                value=str(x0a[2]),
            )
        self.n_states = N_STATES
        Q = covariance("q", d["q"] if q is None else q, N_STATES, definite=False)
        self._Qc = Q / self.dt
        if r is None:
            self._R = d["r"].copy()
        else:
            ra = np.asarray(r, dtype=np.float64)
            if ra.shape not in ((), (1,), (1, 1)):
                raise InputError(
                    f"r must be a float or have shape (1, 1), got {ra.shape}", field="r"
                )
            self._R = np.array([[positive("r", float(ra.reshape(())))]])
        P0 = covariance("p0", d["p0"] if p0 is None else p0, N_STATES, definite=True)
        self.detect = bool(detect)
        self.cusum_drift = nonnegative("cusum_drift", cusum_drift)
        self.cusum_threshold = positive("cusum_threshold", cusum_threshold)
        self.jump_var_q = nonnegative("jump_var_q", jump_var_q)
        self.jump_var_qd = nonnegative("jump_var_qd", jump_var_qd)
        self.jump_var_t = nonnegative("jump_var_t", jump_var_t)
        if (
            isinstance(refractory, bool)
            or not isinstance(refractory, (int, np.integer))
            or not (0 <= int(refractory) <= 2**32 - 1)
        ):
            raise ConfigError(
                f"invalid setting refractory = {refractory}: must be an integer in 0..=4294967295",
                field="refractory",
                value=str(refractory),
            )
        self.refractory = int(refractory)
        self.learn_gate = None if learn_gate is None else nonnegative("learn_gate", learn_gate)
        Q_contact = Q.copy()
        if contact_q_t is not None:
            Q_contact[5, 5] = nonnegative("contact_q_t", contact_q_t)
            Q_contact = covariance("contact_q_t", Q_contact, N_STATES, definite=False)
        self.contact_q_t = None if contact_q_t is None else float(contact_q_t)
        self._Qc_contact = Q_contact / self.dt
        self.held = 0
        self.holding = False
        self._x0: FloatArray = x0a.copy()
        self._P0: FloatArray = P0.copy()
        self._x: FloatArray = x0a.copy()
        self._P: FloatArray = P0
        self.recoveries = 0
        """Recoveries and re-acquisitions so far (:meth:`recover`, :meth:`reacquire`)."""
        self.skipped = 0
        self.detections = 0
        self.nis = 0.0
        self._g: FloatArray = np.zeros(2)
        self._hold = 0

    @classmethod
    def paper(cls, side: str, dt: float = 1e-3) -> Ieaob:
        """Section IV.A's printed ``x0``, ``Q``, ``R``, ``P0`` for ``side``, detector off."""
        s = paper_settings(side)
        return cls(side, dt, s["x0"], s["q"], s["r"], s["p0"], detect=False)

    @property
    def x(self) -> FloatArray:
        """State estimate ``[q, q̇, M, v_v, v_c, T_ext]``, shape (6,) (a copy)."""
        out: FloatArray = self._x.copy()
        return out

    @property
    def P(self) -> FloatArray:
        """Its covariance, shape (6, 6) (a copy)."""
        out: FloatArray = self._P.copy()
        return out

    @property
    def cusum(self) -> FloatArray:
        """The detector's statistics ``[g⁺, g⁻]``, shape (2,)."""
        out: FloatArray = self._g.copy()
        return out

    def step(self, y: npt.ArrayLike, u: npt.ArrayLike) -> FloatArray:
        """Fuse the measurement ``y`` of this tick, then propagate over the tick with ``u``,
        then :meth:`check_health` (a fault is recovered from, counted in ``recoveries``).

        Parameters
        ----------
        y : float or array_like, shape (1,)
            Measured position; NaN, ±∞ or beyond :data:`SIGNAL_MAX` skips the update
            (counted in ``skipped``).
        u : float or array_like, shape (1,)
            Torque held over the tick; must be finite and within :data:`SIGNAL_MAX`.

        Returns
        -------
        ndarray, shape (6,)
            The estimate for the next tick (a copy of ``x``).

        Raises
        ------
        InputError
            ``u`` not finite or beyond :data:`SIGNAL_MAX`, or a wrong shape (the state is
            left untouched).
        NumericalError
            A non-finite result (the state is left untouched).
        """
        yv = _scalar("y", y)
        uv = _scalar("u", u)
        if not math.isfinite(uv):
            raise InputError(f"invalid input u: must be finite, got {uv}", field="u")
        if abs(uv) > SIGNAL_MAX:
            raise InputError(f"invalid input u: beyond {SIGNAL_MAX:g}, got {uv}", field="u")
        if not abs(yv) <= SIGNAL_MAX:  # NaN too
            yv = math.nan
        fused = self._fuse(yv)
        Qc = self._Qc_contact if fused[8] else self._Qc
        with _ieee():
            x, P = ieaob_predict(fused[0], fused[1], uv, self.dt, Qc, self._sign, self.eps)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise NumericalError("propagation produced a non-finite value")
        self._commit(fused)
        self._x, self._P = x, P
        self.check_health()
        out: FloatArray = self._x.copy()
        return out

    def _fuse(self, yv: float, hold_parameters: bool = False) -> _Fused:
        """The measurement update and the detector, uncommitted: ``(x, P, g, hold,
        detections, nis, skipped, held, holding)``."""
        x, P = self._x, self._P
        g = self._g.copy()
        hold, detections, nis = self._hold, self.detections, self.nis
        skipped, held = self.skipped, self.held
        # A skipped measurement keeps the regime it was in.
        holding = self.holding or hold_parameters
        e: float | None = None
        if math.isfinite(yv):
            e = (yv - x[0]) / math.sqrt(P[0, 0] + self._R[0, 0])
            # Hold while an external torque is estimated, and while the detector fires or
            # rests after firing (the onset of a contact, before T̂ has risen).
            fires = False
            if self.detect and hold == 0:
                gp, gn = cusum_step(g[0], g[1], e, self.cusum_drift)
                fires = gp > self.cusum_threshold or gn > self.cusum_threshold
            holding = hold_parameters or (
                self.learn_gate is not None
                and (abs(x[5]) > self.learn_gate or hold > 0 or fires)
            )
            with _ieee():
                if holding:
                    held += 1
                    x, P, nis = ieaob_update_held(x, P, yv, self._R)
                else:
                    x, P, nis = ieaob_update(x, P, yv, self._R)
            if not (math.isfinite(nis) and np.isfinite(x).all() and np.isfinite(P).all()):
                # As Rust's joseph_update: nothing is committed.
                raise NumericalError("measurement update produced a non-finite value")
            x[2] = max(x[2], self.m_min)  # keep the inertia positive
        else:
            skipped += 1
        if self.detect:
            if hold > 0:
                hold -= 1
            elif e is not None:
                g[0], g[1] = cusum_step(g[0], g[1], e, self.cusum_drift)
                if g[0] > self.cusum_threshold or g[1] > self.cusum_threshold:
                    # An unexplained force: a jump of T_ext at an unknown recent tick, which
                    # has already moved q̇ and q. Re-open the three.
                    P = P.copy()
                    P[0, 0] += self.jump_var_q
                    P[1, 1] += self.jump_var_qd
                    P[5, 5] += self.jump_var_t
                    g[:] = 0.0
                    hold = self.refractory
                    detections += 1
        return x, P, g, hold, detections, nis, skipped, held, holding

    def _commit(self, fused: _Fused) -> None:
        x, P, g, hold, detections, nis, skipped, held, holding = fused
        self._x, self._P, self._g = x, P, g
        self._hold, self.detections, self.nis = hold, detections, nis
        self.skipped, self.held, self.holding = skipped, held, holding

    def update(self, y: npt.ArrayLike) -> FloatArray:
        """The first half of :meth:`step`: fuse the measurement ``y`` (and run the detector),
        leaving the posterior in ``x``.

        A controller calls this, computes its torque from the posterior, then
        :meth:`propagate` s with that torque.

        Parameters
        ----------
        y : float or array_like, shape (1,)
            Measured position; NaN or ±∞ skips the update (counted in ``skipped``).

        Returns
        -------
        ndarray, shape (6,)
            The posterior estimate (a copy of ``x``).
        """
        return self.update_holding(y, False)

    def update_holding(self, y: npt.ArrayLike, hold_parameters: bool) -> FloatArray:
        """:meth:`update`, holding ``M``, ``v_v``, ``v_c`` this time if ``hold_parameters``
        (as the learning gate does; counted in ``held``): for a caller that knows when the
        external torque is not a random walk (the VIM, told by the slave it is in contact).

        Parameters
        ----------
        y : float or array_like, shape (1,)
            Measured position; NaN or ±∞ skips the update (counted in ``skipped``).
        hold_parameters : bool
            Hold the parameters in this update whatever the gate says.

        Returns
        -------
        ndarray, shape (6,)
            The posterior estimate (a copy of ``x``).
        """
        self._commit(self._fuse(_scalar("y", y), bool(hold_parameters)))
        out: FloatArray = self._x.copy()
        return out

    def propagate(self, u: npt.ArrayLike, ticks: int = 1) -> FloatArray:
        """The second half of :meth:`step`: propagate ``(x, P)`` over one tick, ``u`` held,
        with ``contact_q_t`` for ``T_ext`` if the last update held the parameters.

        Parameters
        ----------
        u : float or array_like, shape (1,)
            Torque held over the tick; must be finite.
        ticks : int, optional
            Propagate over this many ticks at once (``Ieaob::propagate_ticks``; >= 1).

        Returns
        -------
        ndarray, shape (6,)
            The estimate for the next tick (a copy of ``x``).

        Raises
        ------
        InputError
            Non-finite ``u`` (the state is left untouched).
        NumericalError
            A non-finite result (the state is left untouched).
        """
        uv = _scalar("u", u)
        if not math.isfinite(uv):
            raise InputError(f"invalid input u: must be finite, got {uv}", field="u")
        if isinstance(ticks, bool) or not isinstance(ticks, int) or ticks < 1:
            raise InputError(f"invalid input ticks: must be >= 1, got {ticks}", field="ticks")
        Qc = self._Qc_contact if self.holding else self._Qc
        with _ieee():
            x, P = ieaob_predict(self._x, self._P, uv, self.dt * ticks, Qc, self._sign, self.eps)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise NumericalError("propagation produced a non-finite value")
        self._x, self._P = x, P
        out: FloatArray = self._x.copy()
        return out

    @property
    def R(self) -> FloatArray:
        """The measurement covariance, shape (1, 1) (a copy; ``Ieaob::r``)."""
        out: FloatArray = self._R.copy()
        return out

    def check_health(self) -> str | None:
        """Check ``x`` and ``P`` (``Ieaob::check_health``): finite, ``P`` symmetric (to
        :data:`HEALTH_ASYMMETRY`), positive definite and no variance above
        :data:`HEALTH_GROWTH` times its initial value. On a fault :meth:`recover` and
        return it.

        Returns
        -------
        str or None
            ``"non_finite"``, ``"asymmetric"``, ``"indefinite"``, ``"unbounded"``, or
            ``None`` when healthy.
        """
        fault = self._health()
        if fault is not None:
            self.recover()
        return fault

    def _health(self) -> str | None:
        x, P = self._x, self._P
        if not (np.isfinite(x).all() and np.isfinite(P).all()):
            return "non_finite"
        # Rust checks the rows in turn for an unbounded variance before it compares the
        # asymmetry with the largest variance: the same verdicts.
        if np.any(np.diagonal(P) > HEALTH_GROWTH * np.diagonal(self._P0)):
            return "unbounded"
        return symmetric_definite_fault(P, HEALTH_ASYMMETRY)

    def recover(self) -> None:
        """The recovery from a health fault or a failed update (``Ieaob::recover``):
        ``P ← P₀``, any non-finite entry of ``x`` reset to ``x0``'s, the inertia floored
        at ``m_min``, the detector's statistics cleared; counted in ``recoveries``."""
        self._P = self._P0.copy()
        x = self._x.copy()
        bad = ~np.isfinite(x)
        x[bad] = self._x0[bad]
        x[2] = max(x[2], self.m_min)
        self._x = x
        self._g = np.zeros(2)
        self.recoveries += 1

    def reacquire(self, nu: float) -> None:
        """Re-acquire after the measurement guard judged the observer lost
        (``Ieaob::reacquire``): the position and velocity rows and columns of ``P``
        cleared, their variances ``P₀``'s plus ``ν²`` and ``(ν/dt)²``, each at most
        ``1e-2·HEALTH_GROWTH`` times its ``P₀``; counted in ``recoveries``.

        Parameters
        ----------
        nu : float
            The innovation of the reading, rad.
        """
        P = self._P.copy()
        for i in (0, 1):
            d = P[i, i]
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = d
        nu2 = float(nu) * float(nu)
        # each capped at a hundredth of the health bound
        P[0, 0] = min(self._P0[0, 0] + nu2, 1e-2 * HEALTH_GROWTH * self._P0[0, 0])
        P[1, 1] = min(
            self._P0[1, 1] + nu2 / (self.dt * self.dt), 1e-2 * HEALTH_GROWTH * self._P0[1, 1]
        )
        self._P = P
        self.recoveries += 1

    def acceleration(self, u: float) -> float:
        """The model's acceleration ``q̈`` (row 2 of (22a)) at the current estimate, torque
        ``u``: what Theorem 1's ``F23`` is evaluated with.

        Parameters
        ----------
        u : float
            Torque, N·m.

        Returns
        -------
        float
            ``q̈``, rad/s².
        """
        return float(phantom_joint_f(self._x, float(u), self._sign, self.eps)[1])

    def run(self, y: npt.ArrayLike, u: npt.ArrayLike) -> FloatArray:
        """:meth:`step` over whole arrays.

        Parameters
        ----------
        y, u : array_like, shape (T,) or (T, 1)

        Returns
        -------
        ndarray, shape (T, 6)
            Row ``k`` is the value :meth:`step` returned at tick ``k``.
        """
        ya = np.asarray(y, dtype=np.float64)
        ua = np.asarray(u, dtype=np.float64)
        if ya.ndim == 2 and ya.shape[1] == 1:
            ya = ya[:, 0]
        if ua.ndim == 2 and ua.shape[1] == 1:
            ua = ua[:, 0]
        if ya.ndim != 1:
            raise InputError(f"y must have shape (T,) or (T, 1), got {ya.shape}", field="y")
        if ua.shape != ya.shape:
            raise InputError(f"u must have shape {ya.shape} like y, got {ua.shape}", field="u")
        if not np.all(np.abs(ua) <= SIGNAL_MAX):
            raise InputError(
                f"invalid input u: must be finite and within {SIGNAL_MAX:g}", field="u"
            )
        out = np.empty((ya.shape[0], N_STATES))
        for k in range(ya.shape[0]):
            out[k] = self.step(ya[k], ua[k])
        return out
