"""The information limit of the observers' parameter estimates: a Bayesian Cramér–Rao bound
on ``M``, ``v_v``, ``v_c`` (docs/identifiability.md).

:func:`crb` takes a run of A1 (or a scenario, which it runs) and bounds, for the slave's
IEAOB or for the VIM's IEAOB_v, the error of any estimate of the three parameters at the
end of the run:

* the model is the IEAOB's own augmented one, ``X = [q, q̇, M, v_v, v_c, T_ext]`` (3),
  its drift (22a) with the friction (23) smoothed as the observer smooths it, its
  discretisation over a tick the observer's own (one RK4 step of ``Ẋ = f`` and of
  ``Φ̇ = FΦ``, ``Q_d = ½dt(ΦQ_cΦᵀ + Q_c)``: (13b) without its measurement term), its
  process noise ``Q`` but none on the parameters (the true ones are constant), its ``P₀``
  as the prior, and ``R = Δ²/12`` (the encoder's quantisation);
* the Jacobians are taken along the **true** trajectory the run recorded (the slave's
  ``q``, ``q̇`` and ``T_e``, the plant's ``M``, ``v_v``, ``v_c``), with the torques the
  observer is told;
* the information is accumulated by the posterior-information recursion of Tichavský,
  Muravchik and Nehorai (IEEE Trans. Signal Process. 46(5), 1998) for additive Gaussian
  noise, ``J⁺ = (Q_d + Φ J⁻¹ Φᵀ)⁻¹ + Hᵀ R⁻¹ H``, computed in its covariance form
  (:func:`pcrb`);
* a reading at a tick where the learning gate holds the parameters is counted as the
  Bayesian limit of a reading preceded by an unmodelled torque of unbounded variance
  (constant since the reading before): it tells the position and nothing about the
  parameters (:func:`pcrb`, ``held``);
* for the VIM the readings are what the master receives: the slave's estimate ``q̂_s`` at
  the tick of each packet the VIM takes in, and between two of them the mean torque that
  the impulses give (``control/vim.rs``).

The bound with the prior, the bound of the data alone (infinite in a direction the data do
not see: unidentifiable), the bound with every reading of free motion admitted and the
bound with every reading counted (no gate) are returned beside the observer's own estimate
and standard deviation (:class:`Bound`).
:func:`identifiability_table` runs it over seeds; ``python -m teleop_asp.identifiability``
writes the table (:func:`command`).
"""

from __future__ import annotations

import argparse
import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import InputError
from .metrics import BoolArray, FloatArray
from .reference import ieaob as _ref
from .run import Run, Teleop
from .scenario import Observer, Scenario

__all__ = [
    "PARAMETERS",
    "SIDES",
    "Bound",
    "add_parser",
    "command",
    "crb",
    "data_information",
    "identifiability_table",
    "pcrb",
    "tick_transitions",
    "write_table",
]

#: The parameters bounded, in the order of the state (3): ``X[2:5]``.
PARAMETERS: tuple[str, ...] = ("M", "v_v", "v_c")
#: The observers bounded: the slave's IEAOB and the VIM's IEAOB_v.
SIDES: tuple[str, ...] = ("slave", "vim")

_THETA = slice(2, 5)
_TEXT = 5
_N = 6
# A data information below this fraction of the prior's (per direction) is none at all:
# the rounding of a covariance accumulated over 10⁴ updates is far below it.
_NULL_INFORMATION = 1e-9
# The replayed observer must match the run's logged estimates to this, relative to the
# prior standard deviation of each parameter.
_REPLAY_TOL = 1e-4


# --------------------------------------------------------------------------- the model


def _f_and_jacobian(
    x: FloatArray, u: FloatArray, sign: float, eps: float
) -> tuple[FloatArray, FloatArray]:
    """``f`` of (22a) and ``F`` of (22b) for the joint (37) at many states at once.

    Parameters
    ----------
    x : ndarray, shape (T, 6)
    u : ndarray, shape (T,)
    sign, eps : float
        As :func:`teleop_asp.reference.ieaob.phantom_joint_f`.

    Returns
    -------
    f : ndarray, shape (T, 6)
    F : ndarray, shape (T, 6, 6)
    """
    qd, m, vv, vc, t = x[:, 1], x[:, 2], x[:, 3], x[:, 4], x[:, 5]
    th = np.tanh(qd / eps)
    qdd = (u + sign * t - (vc * th + vv * qd)) / m
    f = np.zeros_like(x)
    f[:, 0] = qd
    f[:, 1] = qdd
    F = np.zeros((x.shape[0], _N, _N))
    F[:, 0, 1] = 1.0
    F[:, 1, 1] = -(vv + vc * (1.0 - th * th) / eps) / m
    F[:, 1, 2] = -qdd / m
    F[:, 1, 3] = -qd / m
    F[:, 1, 4] = -th / m
    F[:, 1, 5] = sign / m
    return f, F


def _congruence(A: FloatArray, B: FloatArray) -> FloatArray:
    """``A B Aᵀ`` for stacks of matrices, shapes (T, n, n)."""
    return np.asarray(A @ B @ np.swapaxes(A, -1, -2), dtype=np.float64)


def tick_transitions(
    x: npt.ArrayLike,
    u: npt.ArrayLike,
    dt: float,
    sign: float,
    eps: float,
    qc: npt.ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """The IEAOB's discrete model of one tick, linearised at each of the states ``x``.

    Per tick, the observer's propagation (:func:`teleop_asp.reference.ieaob.ieaob_predict`,
    the discretisation of (13b) in docs/ieaob.md) started from ``x[k]`` with ``u[k]``
    held: per RK4 substep the transition ``Φ_i = I + h/6 (D₁ + 2D₂ + 2D₃ + D₄)`` of
    ``Φ̇ = F Φ`` (``F`` of (22b) at each stage) and the noise
    ``½h(Φ_i Q_c Φ_iᵀ + Q_c)``; over the tick ``Φ = Φ_n ⋯ Φ_1`` and the ``Q_d`` such that
    ``ieaob_predict`` maps ``P`` to ``Φ P Φᵀ + Q_d``. The substeps follow the observer's
    rule (:func:`teleop_asp.reference.ieaob.rk4_substeps`).

    Parameters
    ----------
    x : array_like, shape (T, 6)
        States ``[q, q̇, M, v_v, v_c, T_ext]`` at the start of each tick.
    u : array_like, shape (T,)
        Torque held over each tick, N·m.
    dt : float
        Tick, s (> 0).
    sign : float
        ``−1`` (slave, VIM: ``−T_e``) or ``+1`` (master: ``+T_h``).
    eps : float
        Smoothing velocity of the Coulomb sign, rad/s (> 0).
    qc : array_like, shape (6, 6) or (T, 6, 6)
        Continuous process-noise intensity ``Q / dt``, one for all ticks or one per tick.

    Returns
    -------
    Phi : ndarray, shape (T, 6, 6)
        ``∂X(k+1)/∂X(k)``.
    Qd : ndarray, shape (T, 6, 6)
        Process noise over the tick, symmetric positive semi-definite.

    Raises
    ------
    InputError
        On shapes that do not fit, a non-finite entry, ``dt`` or ``eps`` not positive, an
        inertia not positive.
    """
    xs = _finite_array(x, "x", 2)
    us = _finite_array(u, "u", 1)
    if xs.shape[1] != _N or us.shape[0] != xs.shape[0]:
        raise InputError(f"x must be (T, 6) and u (T,), got {xs.shape} and {us.shape}", field="x")
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt must be positive, got {dt}", field="dt")
    if not (eps > 0 and math.isfinite(eps)):
        raise InputError(f"eps must be positive, got {eps}", field="eps")
    if np.any(xs[:, 2] <= 0):
        raise InputError("the inertia x[:, 2] must be positive", field="x")
    qcs = np.asarray(qc, dtype=np.float64)
    if qcs.shape == (_N, _N):
        qcs = np.broadcast_to(qcs, (xs.shape[0], _N, _N))
    if qcs.shape != (xs.shape[0], _N, _N) or not np.all(np.isfinite(qcs)):
        raise InputError(f"qc must be finite, (6, 6) or (T, 6, 6), got {qcs.shape}", field="qc")
    T = xs.shape[0]
    _, F0 = _f_and_jacobian(xs, us, sign, eps)
    lam = np.maximum(np.abs(F0[:, 0, 0]) + np.abs(F0[:, 0, 1]),
                     np.abs(F0[:, 1, 0]) + np.abs(F0[:, 1, 1]))  # fmt: skip
    n_sub = np.clip(np.ceil(dt * lam / _ref.RK4_STEP), 1, _ref.MAX_SUBSTEPS).astype(int)
    Phi = np.empty((T, _N, _N))
    Qd = np.empty((T, _N, _N))
    eye = np.eye(_N)
    for n in np.unique(n_sub):
        idx = np.flatnonzero(n_sub == n)
        xk, uk, qk = xs[idx].copy(), us[idx], qcs[idx]
        hs = dt / n
        h, w = 0.5 * hs, hs / 6.0
        phi = np.broadcast_to(eye, (idx.size, _N, _N)).copy()
        qd = np.zeros((idx.size, _N, _N))
        for _ in range(n):
            k1, D1 = _f_and_jacobian(xk, uk, sign, eps)
            k2, F2 = _f_and_jacobian(xk + h * k1, uk, sign, eps)
            D2 = F2 @ (eye + h * D1)
            k3, F3 = _f_and_jacobian(xk + h * k2, uk, sign, eps)
            D3 = F3 @ (eye + h * D2)
            k4, F4 = _f_and_jacobian(xk + hs * k3, uk, sign, eps)
            D4 = F4 @ (eye + hs * D3)
            xk = xk + w * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            step = eye + w * (D1 + 2.0 * D2 + 2.0 * D3 + D4)
            phi = step @ phi
            qd = _congruence(step, qd) + h * (_congruence(step, qk) + qk)
        Phi[idx] = phi
        Qd[idx] = 0.5 * (qd + np.swapaxes(qd, -1, -2))
    return Phi, Qd


# ----------------------------------------------------------------------- the recursion


def pcrb(
    P0: npt.ArrayLike,
    Phi: npt.ArrayLike,
    Qd: npt.ArrayLike,
    h: npt.ArrayLike,
    r: float,
    measured: npt.ArrayLike,
    held: npt.ArrayLike | None = None,
    g: npt.ArrayLike | None = None,
) -> FloatArray:
    """The posterior Cramér–Rao bound of a state-space model after its last reading.

    For ``x(k+1) = φ_k(x(k)) + w_k``, ``w_k ~ N(0, Q_d[k])``, and scalar readings
    ``y(k) = hᵀx(k) + η``, ``η ~ N(0, r)``, with ``Φ[k] = ∂φ_k/∂x`` along one
    trajectory, Tichavský, Muravchik and Nehorai's recursion of the information matrix is
    ``J(k+1) = (Q_d[k] + Φ[k] J(k)⁻¹ Φ[k]ᵀ)⁻¹ + h r⁻¹ hᵀ`` (the last term at a reading),
    from ``J(0) = P0⁻¹`` (the prior). It is run here on ``P = J⁻¹``: the Kalman filter's
    covariance recursion, a Joseph update at each reading, ``P ← Φ P Φᵀ + Q_d`` between
    ticks, which allows a singular ``Q_d`` (constant parameters). For a linear model it is
    the Kalman filter's covariance exactly (tested).

    A reading at a ``held`` tick is one before which an input of unbounded variance
    entered along ``g[k]`` (an unmodelled torque since the reading before): the reading
    then only tells where that input took the state. The update is the limit of the
    Kalman update as the input's variance grows without bound, with ``c = hᵀg``:
    ``A = I − g hᵀ / c``, ``P ← A P Aᵀ + g gᵀ r / c²``. The states that ``g`` does not
    move (the parameters) keep their variance: the reading adds nothing about them.

    Parameters
    ----------
    P0 : array_like, shape (n, n)
        Prior covariance, symmetric positive definite.
    Phi : array_like, shape (T - 1, n, n)
        Transitions from tick ``k`` to ``k + 1``.
    Qd : array_like, shape (T - 1, n, n)
        Process noise over each transition, positive semi-definite.
    h : array_like, shape (n,)
        The reading's row.
    r : float
        Variance of a reading (> 0).
    measured : array_like of bool, shape (T,)
        Ticks with a reading.
    held : array_like of bool, shape (T,), optional
        Readings counted as preceded by an unbounded input (default: none).
    g : array_like, shape (T, n), optional
        The direction of that input before each held reading; ``hᵀg[k] ≠ 0`` where held.

    Returns
    -------
    ndarray, shape (n, n)
        The bound on the error covariance of any estimator of ``x(T − 1)`` from the
        readings, symmetric.

    Raises
    ------
    InputError
        On shapes that do not fit, non-finite values, ``r ≤ 0``, a held tick whose
        ``hᵀg`` is zero.
    """
    P = _finite_array(P0, "P0", 2).copy()
    n = P.shape[0]
    phi = _finite_array(Phi, "Phi", 3)
    qd = _finite_array(Qd, "Qd", 3)
    hv = _finite_array(h, "h", 1)
    meas = np.asarray(measured, dtype=bool)
    T = meas.shape[0] if meas.ndim == 1 else -1
    if (P.shape != (n, n) or phi.shape != (T - 1, n, n) or qd.shape != phi.shape
            or hv.shape != (n,)):  # fmt: skip
        raise InputError(
            f"P0 (n, n), Phi and Qd (T - 1, n, n), h (n,) and measured (T,) do not fit: "
            f"{P.shape}, {phi.shape}, {qd.shape}, {hv.shape}, {meas.shape}",
            field="Phi",
        )
    if not (r > 0 and math.isfinite(r)):
        raise InputError(f"r must be positive, got {r}", field="r")
    hold = np.zeros(T, dtype=bool) if held is None else np.asarray(held, dtype=bool)
    if hold.shape != (T,):
        raise InputError(f"held must be (T,) = ({T},), got {hold.shape}", field="held")
    hold = hold & meas
    gs = np.zeros((T, n)) if g is None else _finite_array(g, "g", 2)
    if gs.shape != (T, n):
        raise InputError(f"g must be (T, n) = ({T}, {n}), got {gs.shape}", field="g")
    c = gs @ hv
    if np.any(hold & (np.abs(c) <= 0)):
        raise InputError("a held reading needs an input that moves it: hᵀg = 0", field="g")
    eye = np.eye(n)
    for k in range(T):
        if hold[k]:
            gk = gs[k]
            A = eye - np.outer(gk / c[k], hv)
            P = A @ P @ A.T + np.outer(gk, gk) * (r / (c[k] * c[k]))
        elif meas[k]:
            ph = P @ hv
            K = ph / (hv @ ph + r)
            A = eye - np.outer(K, hv)
            P = A @ P @ A.T + np.outer(K, K) * r
        if k < T - 1:
            P = phi[k] @ P @ phi[k].T + qd[k]
    return np.asarray(0.5 * (P + P.T), dtype=np.float64)


def data_information(
    P_theta: npt.ArrayLike, P0_theta: npt.ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """What the readings alone say about constant parameters, and each one's bound.

    With parameters that have no process noise and a prior independent of the other
    states' (a diagonal ``P₀``), the model along a fixed trajectory is linear and Gaussian,
    and the posterior information on the parameters is the prior's plus the Fisher
    information of the readings' likelihood, ``I = P_θ⁻¹ − P₀,θ⁻¹``. Each parameter's bound
    with the others unknown is ``√(I⁻¹)_ii``; a direction in which ``I`` is below
    ``10⁻⁹`` of the prior's information is one the data do not see, and every parameter
    with a share of it is unidentifiable: its bound is ``inf``.

    Parameters
    ----------
    P_theta : array_like, shape (p, p)
        The bound's covariance of the parameters (the prior included).
    P0_theta : array_like, shape (p, p)
        Their prior covariance.

    Returns
    -------
    information : ndarray, shape (p, p)
        ``I``, symmetric (its eigenvalues in the null directions set to 0).
    sd : ndarray, shape (p,)
        The data-only bound of each parameter, ``inf`` where unidentifiable; never NaN.
    """
    Pt = _finite_array(P_theta, "P_theta", 2)
    P0 = _finite_array(P0_theta, "P0_theta", 2)
    if Pt.shape != P0.shape or Pt.shape[0] != Pt.shape[1]:
        raise InputError(f"P_theta and P0_theta must be (p, p), got {Pt.shape}, {P0.shape}",
                         field="P_theta")  # fmt: skip
    info = np.linalg.inv(Pt) - np.linalg.inv(P0)
    info = 0.5 * (info + info.T)
    prior = np.linalg.eigvalsh(np.linalg.inv(P0))
    lam, V = np.linalg.eigh(info)
    null = lam <= _NULL_INFORMATION * float(np.max(prior))
    lam = np.where(null, 0.0, lam)
    info = (V * lam) @ V.T
    var = np.zeros(Pt.shape[0])
    for j in np.flatnonzero(~null):
        var += V[:, j] ** 2 / lam[j]
    # Any share of a null direction (beyond rounding) leaves the parameter unbounded.
    blind = (V[:, null] ** 2).sum(axis=1) > 1e-12
    sd = np.where(blind, np.inf, np.sqrt(var))
    return np.asarray(info, dtype=np.float64), np.asarray(sd, dtype=np.float64)


# ------------------------------------------------------------------------- on a run


@dataclass(frozen=True)
class Bound:
    """The bound on one observer's parameters at the end of a run, beside its estimate.

    Every array is over :data:`PARAMETERS` (``M`` kg·m², ``v_v`` N·m·s/rad, ``v_c`` N·m).

    Attributes
    ----------
    side : str
        ``"slave"`` or ``"vim"``.
    seed : int
        The run's seed.
    truth : ndarray, shape (3,)
        The plant's values.
    estimate, estimate_sd : ndarray, shape (3,)
        The observer's final estimate and its own standard deviation (from its ``P``).
    prior_sd : ndarray, shape (3,)
        ``√P₀``: the bound before any reading.
    bound_sd : ndarray, shape (3,)
        The Bayesian bound with ``P₀`` as the prior, readings admitted by the learning gate.
    data_sd : ndarray, shape (3,)
        The bound of the admitted readings alone (no prior); ``inf``: unidentifiable.
    free_sd : ndarray, shape (3,)
        The Bayesian bound with every reading of free motion admitted and every one in
        contact held (a gate that knew the true contact).
    ungated_sd : ndarray, shape (3,)
        The Bayesian bound with every reading counted under the IEAOB's model (no gate).
    information : ndarray, shape (3, 3)
        The admitted readings' Fisher information on the parameters.
    readings, admitted, free : int
        Readings the observer fused, those its gate let the parameters learn from, and
        those at ticks of free motion.
    duration : float
        Seconds of the run covered.
    """

    side: str
    seed: int
    truth: FloatArray
    estimate: FloatArray
    estimate_sd: FloatArray
    prior_sd: FloatArray
    bound_sd: FloatArray
    data_sd: FloatArray
    free_sd: FloatArray
    ungated_sd: FloatArray
    information: FloatArray
    readings: int
    admitted: int
    free: int
    duration: float

    @property
    def error(self) -> FloatArray:
        """``estimate − truth``, shape (3,)."""
        return np.asarray(self.estimate - self.truth, dtype=np.float64)

    @property
    def z(self) -> FloatArray:
        """``|error| / bound_sd``, shape (3,): the error in units of the bound."""
        return np.asarray(np.abs(self.error) / self.bound_sd, dtype=np.float64)

    @property
    def z_free(self) -> FloatArray:
        """``|error| / free_sd``, shape (3,)."""
        return np.asarray(np.abs(self.error) / self.free_sd, dtype=np.float64)

    @property
    def identifiable(self) -> BoolArray:
        """Whether the admitted readings alone bound each parameter, shape (3,)."""
        return np.asarray(np.isfinite(self.data_sd), dtype=bool)

    def rows(self) -> list[dict[str, Any]]:
        """One row per parameter, the values of the table (``docs/identifiability.md``).

        Returns
        -------
        list of dict
            Keys ``seed, side, parameter, truth, estimate, estimate_sd, prior_sd,
            bound_sd, data_sd, free_sd, ungated_sd, error, z, z_free, exceeds_2sd,
            identifiable, readings, admitted, free``.
        """
        return [
            {
                "seed": self.seed,
                "side": self.side,
                "parameter": p,
                "truth": float(self.truth[i]),
                "estimate": float(self.estimate[i]),
                "estimate_sd": float(self.estimate_sd[i]),
                "prior_sd": float(self.prior_sd[i]),
                "bound_sd": float(self.bound_sd[i]),
                "data_sd": float(self.data_sd[i]),
                "free_sd": float(self.free_sd[i]),
                "ungated_sd": float(self.ungated_sd[i]),
                "error": float(self.error[i]),
                "z": float(self.z[i]),
                "z_free": float(self.z_free[i]),
                "exceeds_2sd": bool(self.z[i] > 2.0),
                "identifiable": bool(self.identifiable[i]),
                "readings": self.readings,
                "admitted": self.admitted,
                "free": self.free,
            }
            for i, p in enumerate(PARAMETERS)
        ]


def crb(
    run_or_scenario: Run | Scenario,
    side: str = "slave",
    *,
    r: float | None = None,
    q: npt.ArrayLike | None = None,
) -> Bound:
    """The Bayesian Cramér–Rao bound on ``M``, ``v_v``, ``v_c`` at the end of a run of A1.

    Parameters
    ----------
    run_or_scenario : Run or Scenario
        A run of controller ``a1`` (a scenario is run first).
    side : {"slave", "vim"}
        The slave's IEAOB (readings: its encoder every tick; torque: its own command) or
        the VIM's IEAOB_v (readings: ``q̂_s`` of each packet it takes in, at the packet's
        slave tick; torque: each gap's mean from the impulses).
    r : float, optional
        Variance of a reading, rad²; default ``Δ²/12`` plus the encoder noise's variance
        of the slave's encoder.
    q : array_like, shape (6,), optional
        Per-tick process-noise variances of ``[q, q̇, M, v_v, v_c, T_ext]``; default the
        observer's, with 0 on the three parameters (the plant's are constant).

    Returns
    -------
    Bound

    Raises
    ------
    InputError
        If the run is not of ``a1``, ``side`` is unknown, ``r`` or ``q`` is invalid, the
        run is too short, or the observer's learning gate cannot be reconstructed from the
        run (the replayed observer does not reproduce the logged estimates, as after
        readings that its measurement guard refused).
    ConfigError
        If a scenario given does not validate.
    """
    if side not in SIDES:
        raise InputError(f"side must be one of {SIDES}, not {side!r}", field="side")
    run = run_or_scenario if isinstance(run_or_scenario, Run) else None
    if run is None:
        if not isinstance(run_or_scenario, Scenario):
            raise InputError(
                f"give a Run or a Scenario, not {type(run_or_scenario).__name__}",
                field="run_or_scenario",
            )
        run = Teleop(run_or_scenario).run()
    s = run.scenario
    if s.controller != "a1":
        raise InputError(
            f"the bound is of A1's observers; this run's controller is {s.controller!r}",
            field="controller",
        )
    obs = s.ieaob_s if side == "slave" else s.ieaob_v
    dev = s.slave_device
    rr = dev.encoder_resolution**2 / 12.0 + dev.noise_sigma**2 if r is None else float(r)
    if not (rr > 0 and math.isfinite(rr)):
        raise InputError(
            f"r must be a positive variance, got {rr} (an exact encoder needs an r)", field="r"
        )
    qv = _process_noise(obs, q)
    end = _end_tick(run)
    data = _slave_data(run, obs, end) if side == "slave" else _vim_data(run, obs, end)
    truth = np.array([dev.m, dev.v_v, dev.v_c])
    T = data["q"].shape[0]
    x = np.column_stack([data["q"], data["qd"], np.tile(truth, (T, 1)), data["t_ext"]])
    dt = s.dt
    qc = np.broadcast_to(np.diag(qv) / dt, (T, _N, _N)).copy()
    if obs.contact_q_t is not None:
        # The observer's regime: after a held update, T_ext's own contact variance.
        qc[data["propagate_held"], _TEXT, _TEXT] = obs.contact_q_t / dt
    Phi, Qd = tick_transitions(x, data["u"], dt, -1.0, obs.eps, qc)
    meas, held = data["measured"], data["held"].copy()
    g = _unmodelled_input(Phi, meas)
    # A held reading that no torque could have moved (the first one) tells nothing.
    meas = meas & ~(held & (g[:, 0] == 0))
    held &= meas
    P0 = np.diag(np.asarray(obs.p0, dtype=np.float64))
    h = np.eye(_N)[0]
    P = pcrb(P0, Phi[:-1], Qd[:-1], h, rr, meas, held, g)
    free = meas & ~(data["contact"] & (g[:, 0] != 0))
    P_free = pcrb(P0, Phi[:-1], Qd[:-1], h, rr, meas, ~free, g)
    P_all = pcrb(P0, Phi[:-1], Qd[:-1], h, rr, meas)
    info, data_sd = data_information(P[_THETA, _THETA], P0[_THETA, _THETA])
    if not np.all(np.isfinite(data["estimate"]) & np.isfinite(data["estimate_sd"])):
        raise InputError(f"the run's {side} estimates are not finite at its end", field="run")
    return Bound(
        side=side,
        seed=int(s.seed),
        truth=truth,
        estimate=data["estimate"],
        estimate_sd=data["estimate_sd"],
        prior_sd=np.sqrt(np.diag(P0)[_THETA]),
        bound_sd=np.sqrt(np.diag(P)[_THETA]),
        data_sd=data_sd,
        free_sd=np.sqrt(np.diag(P_free)[_THETA]),
        ungated_sd=np.sqrt(np.diag(P_all)[_THETA]),
        information=info,
        readings=int(meas.sum()),
        admitted=int((meas & ~held).sum()),
        free=int(free.sum()),
        duration=end * dt,
    )


def _unmodelled_input(Phi: FloatArray, measured: BoolArray) -> FloatArray:
    """Where a torque constant since the previous reading takes each reading's state.

    A unit torque over tick ``j`` moves ``(q, q̇)`` as ``T_ext`` does over a tick,
    ``b_j = Φ_j[:2, 5]``; held from the previous reading to tick ``k`` it adds up to
    ``g(k) = Σ_j Φ_{k−1}⋯Φ_{j+1} b_j``, zero in every other state.

    Parameters
    ----------
    Phi : ndarray, shape (T, 6, 6)
    measured : ndarray of bool, shape (T,)

    Returns
    -------
    ndarray, shape (T, 6)
        ``g`` at each reading (0 elsewhere, and at a reading with none before it).
    """
    T = measured.shape[0]
    g = np.zeros((T, _N))
    acc = np.zeros(_N)
    b = np.zeros((T, _N))
    b[:, :2] = Phi[:, :2, _TEXT]
    for k in range(T):
        if measured[k]:
            g[k] = acc
            acc = np.zeros(_N)
        if k < T - 1:
            acc = Phi[k] @ acc + b[k]
    return g


def _process_noise(obs: Observer, q: npt.ArrayLike | None) -> FloatArray:
    if q is None:
        qv = np.array(obs.q, dtype=np.float64)
        qv[_THETA] = 0.0
        return qv
    qv = np.asarray(q, dtype=np.float64)
    if qv.shape != (_N,) or not np.all(np.isfinite(qv)) or np.any(qv < 0):
        raise InputError(f"q must be 6 finite variances >= 0, got {qv!r}", field="q")
    return qv


def _end_tick(run: Run) -> int:
    """The ticks of the run the observers ran: up to a controller fault, if any."""
    tick = int(run.counters.get("fault_tick", -1.0))
    end = len(run) if tick < 0 else min(tick, len(run))
    if end < 2:
        raise InputError(f"the run is too short for a bound: {end} tick(s)", field="run")
    return end


def _rust_observer(obs: Observer, dt: float) -> Any:
    from ._core import Ieaob

    x0 = Ieaob("slave").x if obs.x0 is None else obs.x0
    return Ieaob(
        "slave", dt, x0, obs.q, obs.r, obs.p0, eps=obs.eps, detect=obs.detect,
        cusum_drift=obs.cusum_drift, cusum_threshold=obs.cusum_threshold,
        jump_var_q=obs.jump_var_q, jump_var_qd=obs.jump_var_qd, jump_var_t=obs.jump_var_t,
        refractory=obs.refractory, learn_gate=obs.learn_gate, contact_q_t=obs.contact_q_t,
    )  # fmt: skip


def _check_replay(got: FloatArray, logged: FloatArray, obs: Observer, side: str) -> None:
    """Refuse a replay of the observer that does not reproduce the run's estimates."""
    scale = np.sqrt(np.asarray(obs.p0, dtype=np.float64)[_THETA])
    bad = np.abs(got - logged) > _REPLAY_TOL * scale
    if np.any(bad | ~np.isfinite(logged)):
        raise InputError(
            f"the {side} observer replayed from the run does not reproduce its logged "
            "estimates (readings refused by its measurement guard, a recovery or a safe "
            "state): its learning gate cannot be reconstructed",
            field="run",
        )


def _slave_data(run: Run, obs: Observer, end: int) -> dict[str, Any]:
    """The slave's readings, torques, truth and gate, replaying IEAOB_s on the run."""
    y = run.q_s_meas[:end]
    u = run.t_s_cmd[:end]
    if not np.all(np.isfinite(u)):
        raise InputError("the slave's commanded torque is not finite in the run", field="run")
    o = _rust_observer(obs, run.scenario.dt)
    held = np.zeros(end, dtype=bool)
    meas = np.zeros(end, dtype=bool)
    theta = np.empty((end, 3))
    for k in range(end):
        h0, s0 = o.held, o.skipped
        o.step(np.array([y[k]]), np.array([u[k]]))
        held[k] = o.held > h0
        meas[k] = o.skipped == s0
        theta[k] = o.x[_THETA]
    logged = np.column_stack([run.m_hat_s[:end], run.vv_hat_s[:end], run.vc_hat_s[:end]])
    _check_replay(theta, logged, obs, "slave")
    last = end - 1
    return {
        "q": run.q_s[:end], "qd": run.qd_s[:end], "t_ext": run.t_e[:end], "u": u,
        "measured": meas, "held": held, "propagate_held": held,
        "contact": run.contact[:end] > 0, "estimate": logged[last].copy(),
        "estimate_sd": np.array([run.m_sd_s[last], run.vv_sd_s[last], run.vc_sd_s[last]]),
    }  # fmt: skip


def _vim_data(run: Run, obs: Observer, end: int) -> dict[str, Any]:
    """What the VIM took in (``Vim::observe``), on the slave's time base, replaying IEAOB_v
    (the NumPy twin) on it for its gate."""
    s = run.scenario
    dt = s.dt
    age = run.t2_eff[:end]
    k = np.arange(end)
    ok = np.isfinite(age)
    seq_at = np.full(end, -1, dtype=np.int64)
    seq_at[ok] = np.rint(k[ok] - age[ok] / dt).astype(np.int64)
    # Each tick at which the held packet is newer than every one before: a packet taken in.
    best = np.maximum.accumulate(seq_at)
    new = (seq_at >= 0) & (seq_at == best)
    new[1:] &= best[1:] > best[:-1]
    arrive = np.flatnonzero(new)
    if arrive.size == 0:
        raise InputError("no slave packet reached the master in the run", field="run")
    seqs = seq_at[arrive]
    torque = run.t_s_cmd
    if not np.all(np.isfinite(torque[: seqs[-1] + 1])):
        raise InputError("the slave's commanded torque is not finite in the run", field="run")
    # The impulse a packet of tick j carries: Σ_{i<j} T_s(i)·dt, summed in order as the
    # slave sums it.
    impulse = np.concatenate([[0.0], np.cumsum(torque[: seqs[-1]] * dt)])
    from ._core import Ieaob

    default = Ieaob("slave")
    x0 = default.x if obs.x0 is None else np.asarray(obs.x0, dtype=np.float64)
    jump = (
        _ref.Jump(obs.cusum_drift, obs.cusum_threshold, obs.jump_var_q, obs.jump_var_qd,
                  obs.jump_var_t, obs.refractory)
        if obs.detect else None
    )  # fmt: skip
    twin = _ref.Ieaob(
        -1.0, dt, x0, np.diag(obs.p0), np.diag(obs.q), obs.r, obs.eps, default.m_min, jump,
        obs.learn_gate, obs.contact_q_t,
    )  # fmt: skip
    S = int(seqs[-1]) + 1
    u = np.zeros(S)
    meas = np.zeros(S, dtype=bool)
    held = np.zeros(S, dtype=bool)
    propagate_held = np.zeros(S, dtype=bool)
    theta = np.empty((arrive.size, 3))
    last, impulse_then = 0, 0.0
    for i, sq in enumerate(seqs):
        gap = int(sq) - last
        mean = (impulse[sq] - impulse_then) / (gap * dt) if gap > 0 else float(torque[sq])
        if not math.isfinite(mean):
            mean = float(torque[sq])
        n = min(gap, s.vim.max_catchup)
        left = n
        while left > 0:
            span = min(left, 10)  # vim.rs CATCHUP_SPAN
            twin.propagate(mean, span)
            left -= span
        u[last:sq] = mean
        propagate_held[last:sq] = twin.holding
        contact = abs(float(run.t_e_hat[sq])) > s.vim.contact_threshold
        twin.update(float(run.q_s_hat[sq]), contact)
        meas[sq] = True
        held[sq] = twin.holding
        theta[i] = twin.x[_THETA]
        last, impulse_then = int(sq), float(impulse[sq])
    propagate_held[last:] = twin.holding
    logged = np.column_stack([run.m_hat_v[arrive], run.vv_hat_v[arrive], run.vc_hat_v[arrive]])
    _check_replay(theta, logged, obs, "VIM")
    u[last] = float(torque[last])
    tail = end - 1
    return {
        "q": run.q_s[:S], "qd": run.qd_s[:S], "t_ext": run.t_e[:S], "u": u,
        "measured": meas, "held": held, "propagate_held": propagate_held,
        "contact": run.contact[:S] > 0,
        "estimate": np.array([run.m_hat_v[tail], run.vv_hat_v[tail], run.vc_hat_v[tail]]),
        "estimate_sd": np.array([run.m_sd_v[tail], run.vv_sd_v[tail], run.vc_sd_v[tail]]),
    }  # fmt: skip


def _finite_array(a: npt.ArrayLike, name: str, ndim: int) -> FloatArray:
    try:
        x = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not numeric: {exc}", field=name) from exc
    if x.ndim != ndim:
        raise InputError(f"{name} must have {ndim} dimension(s), got shape {x.shape}",
                         field=name)  # fmt: skip
    if not np.all(np.isfinite(x)):
        raise InputError(f"{name} must be finite", field=name)
    return x


# ------------------------------------------------------------------------- the table


def identifiability_table(
    scenario: Scenario, seeds: Iterable[int] = range(10), sides: Sequence[str] = SIDES
) -> list[dict[str, Any]]:
    """:meth:`Bound.rows` of :func:`crb` for each seed and side.

    Parameters
    ----------
    scenario : Scenario
        Run with each seed (``scenario.replace(seed=...)``).
    seeds : iterable of int
    sides : sequence of str
        Of :data:`SIDES`.

    Returns
    -------
    list of dict
        One row per seed, side and parameter.
    """
    rows: list[dict[str, Any]] = []
    for seed in seeds:
        run = Teleop(scenario.replace(seed=int(seed))).run()
        for side in sides:
            rows += crb(run, side).rows()
    return rows


_UNITS = {"M": "kg·m²", "v_v": "N·m·s/rad", "v_c": "N·m"}


def _pct(v: float, truth: float) -> str:
    return "inf" if not math.isfinite(v) else f"{100.0 * v / abs(truth):.3g} %"


def _summary(rows: Sequence[dict[str, Any]]) -> list[str]:
    out = [
        "| side | parameter | true | error, median (worst) | IEAOB σ | bound σ | error / "
        "bound σ, median (worst) | seeds > 2σ | data-only σ | bound σ, every free reading | "
        "seeds > 2σ of it | bound σ, no gate | readings admitted / free |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for side in SIDES:
        for p in PARAMETERS:
            rs = [r for r in rows if r["side"] == side and r["parameter"] == p]
            if not rs:
                continue
            tr = rs[0]["truth"]
            err = np.abs([r["error"] for r in rs])
            z = np.array([r["z"] for r in rs])
            zf = np.array([r["z_free"] for r in rs])

            def med(key: str, rs: list[dict[str, Any]] = rs, tr: float = tr) -> str:
                return _pct(float(np.median([r[key] for r in rs])), tr)

            adm = int(np.median([r["admitted"] for r in rs]))
            free = int(np.median([r["free"] for r in rs]))
            out.append(
                f"| {side} | `{p}` | {tr:.4g} {_UNITS[p]} | "
                f"{_pct(float(np.median(err)), tr)} ({_pct(float(err.max()), tr)}) | "
                f"{med('estimate_sd')} | {med('bound_sd')} | "
                f"{np.median(z):.2f} ({z.max():.2f}) | {int((z > 2).sum())} / {len(rs)} | "
                f"{med('data_sd')} | {med('free_sd')} | {int((zf > 2).sum())} / {len(rs)} | "
                f"{med('ungated_sd')} | {adm} / {free} |"
            )
    return out


def _per_seed(rows: Sequence[dict[str, Any]]) -> list[str]:
    out = [
        "| seed | side | parameter | estimate | error | IEAOB σ | bound σ | error / bound σ | "
        "data-only σ | bound σ, every free reading | error / it | readings (admitted, free) |",
        "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        tr = r["truth"]
        out.append(
            f"| {r['seed']} | {r['side']} | `{r['parameter']}` | {r['estimate']:.4g} | "
            f"{_pct(r['error'], tr)} | {_pct(r['estimate_sd'], tr)} | "
            f"{_pct(r['bound_sd'], tr)} | {r['z']:.2f} | {_pct(r['data_sd'], tr)} | "
            f"{_pct(r['free_sd'], tr)} | {r['z_free']:.2f} | "
            f"{r['readings']} ({r['admitted']}, {r['free']}) |"
        )
    return out


def write_table(
    rows: Sequence[dict[str, Any]], out: str | Path, title: str = "paper_tuned"
) -> tuple[Path, Path]:
    """Write ``identifiability.md`` (the summary and the per-seed table) and
    ``identifiability.csv`` (every row, floats by ``repr``, ``inf`` as ``inf``) in ``out``.

    Parameters
    ----------
    rows : sequence of dict
        :func:`identifiability_table`'s.
    out : str or Path
        Directory (created).
    title : str
        The scenario's name, for the heading.

    Returns
    -------
    (Path, Path)
        The Markdown and the CSV file.
    """
    if not rows:
        raise InputError("no rows to write", field="rows")
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    seeds = sorted({int(r["seed"]) for r in rows})
    seed_text = f"{seeds[0]}–{seeds[-1]}" if len(seeds) > 1 else f"{seeds[0]}"
    text = [
        f"# Identifiability of the observers' parameters, {title}, seeds {seed_text}",
        "",
        "Written by `python -m teleop_asp.identifiability`; what each column means is in "
        "`docs/identifiability.md`. Errors and standard deviations in % of the true value.",
        "",
        *_summary(rows),
        "",
        "## Per seed",
        "",
        *_per_seed(rows),
        "",
    ]
    md = d / "identifiability.md"
    md.write_text("\n".join(text))
    path = d / "identifiability.csv"
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in r.items()})
    return md, path


# ---------------------------------------------------------------------- the command


def _arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    from .experiment import _scenario_argument, _seeds_option

    _scenario_argument(p)
    _seeds_option(p, "10")
    p.add_argument("--out", default="docs/results", help="output directory")
    return p


_ABOUT = (
    "the Cramér–Rao bound on the observers' parameters against their estimates",
    "Bound M, v_v, v_c of the slave's IEAOB and of the VIM's (a Bayesian Cramér–Rao bound "
    "along each run's true trajectory, docs/identifiability.md) and set the observers' final "
    "estimates beside it; write OUT/identifiability.md and OUT/identifiability.csv.",
)


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``identifiability`` to an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction

    Returns
    -------
    argparse.ArgumentParser
        The subcommand's parser.
    """
    p: argparse.ArgumentParser = sub.add_parser(
        "identifiability", help=_ABOUT[0], description=_ABOUT[1]
    )
    return _arguments(p)


def command(args: argparse.Namespace) -> int:
    """``teleop-asp identifiability`` (or ``python -m teleop_asp.identifiability``).

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario``, ``seeds`` and ``out``.

    Returns
    -------
    int
        0.
    """
    from .experiment import _inputs

    out, s = _inputs(args)
    md, _ = write_table(identifiability_table(s, args.seeds), out, s.name)
    print(md.read_text(), end="")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m teleop_asp.identifiability [scenario] [--seeds N|A:B] [--out DIR]``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default: the command line's).

    Returns
    -------
    int
        0, or 2 for an error of the user's (one line on standard error).
    """
    import sys

    from .cli import EXIT_ERROR, Parser
    from .errors import TeleopError

    parser = _arguments(Parser(prog="python -m teleop_asp.identifiability",
                               description=_ABOUT[1]))  # fmt: skip
    args = parser.parse_args(argv)
    try:
        return command(args)
    except (TeleopError, OSError) as exc:
        print(f"{parser.prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    raise SystemExit(main())
