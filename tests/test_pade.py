"""The Padé delay model (16)-(18): Rust core vs. python-control, SciPy and the NumPy twin.

Comparisons of matrices and vectors are norm-relative, ``|x - y| <= rtol * max(|x|, |y|)``
in the Frobenius / 2-norm, because many entries are exactly zero and an entry-wise
relative tolerance is meaningless there. Transfer functions are compared by their
frequency responses at 200 log-spaced frequencies over ``[1e-2, 1e2] / tau``; since a Padé
approximant is all-pass (``|H| = 1``), the absolute error of ``H`` is also its relative
error.
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np
import numpy.typing as npt
import pytest
import scipy.signal
from hypothesis import assume, given
from hypothesis import strategies as st

import teleop_asp
from teleop_asp import ConfigError, TeleopError, pade_ss, pade_ss_dtau
from teleop_asp.reference import pade as ref

ORDERS = range(1, 11)
TAUS = (1e-3, 0.02, 0.12, 0.5, 2.0)
REALIZATIONS = ("paper", "scaled")
RTOL = 1e-9


def rel_err(x: Any, y: Any) -> float:
    """Norm-relative difference of two arrays (0 when both are zero)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    scale = max(float(np.linalg.norm(x)), float(np.linalg.norm(y)))
    return 0.0 if scale == 0.0 else float(np.linalg.norm(x - y)) / scale


def freqs(tau: float) -> npt.NDArray[np.float64]:
    return np.logspace(-2, 2, 200) / tau


def ss_freq_resp(
    A: npt.NDArray[np.float64],
    B: npt.NDArray[np.float64],
    C: npt.NDArray[np.float64],
    D: float,
    w: npt.NDArray[np.float64],
) -> npt.NDArray[np.complex128]:
    """``C (j w I - A)^-1 B + D`` at each frequency."""
    n = A.shape[0]
    eye = np.eye(n)
    return np.array([C @ np.linalg.solve(1j * wk * eye - A, B) + D for wk in w])


def tf_freq_resp(num: Any, den: Any, w: npt.NDArray[np.float64]) -> npt.NDArray[np.complex128]:
    s = 1j * w
    return np.polyval(num, s) / np.polyval(den, s)


# ---------------------------------------------------------------------------------------
# Coefficients (16) and transfer function against python-control


def test_coefficients_match_published_table() -> None:
    # Orders 1-3 of the classic table: 1, 1/2 | 1, 1/2, 1/12 | 1, 1/2, 1/10, 1/120.
    np.testing.assert_allclose(ref.pade_coefficients(1), [1, 1 / 2], rtol=1e-15)
    np.testing.assert_allclose(ref.pade_coefficients(2), [1, 1 / 2, 1 / 12], rtol=1e-15)
    np.testing.assert_allclose(ref.pade_coefficients(3), [1, 1 / 2, 1 / 10, 1 / 120], rtol=1e-15)


@pytest.mark.parametrize("order", ORDERS)
def test_coefficients_match_factorial_formula(order: int) -> None:
    n = order
    f = math.factorial
    exact = [f(2 * n - k) * f(n) / (f(2 * n) * f(k) * f(n - k)) for k in range(n + 1)]
    np.testing.assert_allclose(ref.pade_coefficients(n), exact, rtol=1e-14, atol=0)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("tau", TAUS)
def test_polynomials_match_control_pade(order: int, tau: float) -> None:
    num, den = control.pade(tau, order)
    c = ref.pade_coefficients(order)
    k = np.arange(order + 1)
    # (16), highest power first, normalised to a monic denominator as control.pade is.
    ours_num = ((-1.0) ** k * c * tau**k)[::-1] / (c[order] * tau**order)
    ours_den = (c * tau**k)[::-1] / (c[order] * tau**order)
    assert rel_err(np.asarray(num) / den[0], ours_num) < RTOL
    assert rel_err(np.asarray(den) / den[0], ours_den) < RTOL


@pytest.mark.parametrize("realization", REALIZATIONS)
@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("tau", TAUS)
def test_transfer_function_matches_control_pade(realization: str, order: int, tau: float) -> None:
    num, den = control.pade(tau, order)
    w = freqs(tau)
    A, B, C, D = pade_ss(tau, order, realization=realization)
    err = np.max(np.abs(ss_freq_resp(A, B, C, D, w) - tf_freq_resp(num, den, w)))
    assert err < RTOL


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("tau", TAUS)
def test_both_realizations_have_one_transfer_function(order: int, tau: float) -> None:
    w = freqs(tau)
    hp = ss_freq_resp(*pade_ss(tau, order, realization="paper"), w)
    hs = ss_freq_resp(*pade_ss(tau, order, realization="scaled"), w)
    assert np.max(np.abs(hp - hs)) < RTOL


@pytest.mark.parametrize("realization", REALIZATIONS)
@pytest.mark.parametrize("order", ORDERS)
def test_all_pass_with_unit_dc_gain(realization: str, order: int) -> None:
    tau = 0.12
    A, B, C, D = pade_ss(tau, order, realization=realization)
    dc = D - C @ np.linalg.solve(A, B)
    assert abs(dc - 1.0) < 1e-12
    h = ss_freq_resp(A, B, C, D, freqs(tau))
    assert np.max(np.abs(np.abs(h) - 1.0)) < RTOL
    assert (-1.0) ** order == D


def test_shapes_and_dtypes() -> None:
    for dt in (None, 1e-3):
        A, B, C, D = pade_ss(0.1, 3, dt=dt)
        assert A.shape == (3, 3) and B.shape == (3,) and C.shape == (3,)
        assert A.dtype == B.dtype == C.dtype == np.float64
        assert isinstance(D, float)
    assert teleop_asp._core.PADE_MAX_ORDER == 10


def test_scaled_states_have_the_units_of_u() -> None:
    # DESIGN 3.6: driven by u at the delay's own frequency 1/tau, every scaled state has a
    # gain of order one, while the paper's states are orders of magnitude below u.
    tau = 0.12
    for order in ORDERS:
        A, B, _, _ = pade_ss(tau, order, realization="scaled")
        gain = np.abs(np.linalg.solve(1j / tau * np.eye(order) - A, B))
        assert np.all((gain > 0.1) & (gain < 10.0)), gain
    A, B, _, _ = pade_ss(tau, 2, realization="paper")
    gain = np.abs(np.linalg.solve(1j / tau * np.eye(2) - A, B))
    assert gain[0] < 2e-3


# ---------------------------------------------------------------------------------------
# Zero-order hold against SciPy


def zoh_cases() -> list[tuple[int, float, float]]:
    # dt <= tau: the paper requires the smallest delay to exceed the sample time; beyond
    # it the exponential is ill-conditioned (docs/pade.md).
    return [(n, tau, dt) for n in ORDERS for tau in TAUS for dt in (1e-4, 1e-3, 1e-2) if dt <= tau]


@pytest.mark.parametrize("realization", REALIZATIONS)
@pytest.mark.parametrize(("order", "tau", "dt"), zoh_cases())
def test_zoh_matches_scipy(realization: str, order: int, tau: float, dt: float) -> None:
    A, B, C, D = pade_ss(tau, order, realization=realization)
    Ad, Bd, Cd, Dd = pade_ss(tau, order, dt=dt, realization=realization)
    sAd, sBd, sCd, sDd, _ = scipy.signal.cont2discrete(
        (A, B[:, None], C[None, :], np.array([[D]])), dt, method="zoh"
    )
    assert rel_err(Ad, sAd) < RTOL
    assert rel_err(Bd, sBd[:, 0]) < RTOL
    np.testing.assert_array_equal(Cd, sCd[0])
    assert Dd == sDd[0, 0]


def test_zoh_first_order_is_analytic() -> None:
    tau, dt = 0.1, 1e-3
    Ad, Bd, C, D = pade_ss(tau, 1, dt=dt, realization="scaled")
    e = math.exp(-2 * dt / tau)
    assert abs(Ad[0, 0] - e) < 1e-15 and abs(Bd[0] - (1 - e)) < 1e-15
    np.testing.assert_array_equal(C, [2.0])
    assert D == -1.0


def test_expm_matches_known_values() -> None:
    th = 1.3
    E = ref.expm(np.array([[0.0, -th], [th, 0.0]]))
    np.testing.assert_allclose(
        E, [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]], rtol=1e-14
    )
    np.testing.assert_allclose(ref.expm(np.zeros((3, 3))), np.eye(3), rtol=0, atol=1e-15)


def test_balance_is_an_exact_similarity() -> None:
    A, _, _, _ = ref.pade_ss(1e-3, 8, realization="paper")
    Bal, d = ref.balance(A)
    np.testing.assert_array_equal(np.log2(d), np.round(np.log2(d)))  # powers of two
    np.testing.assert_array_equal(Bal, A / d[:, None] * d[None, :])
    assert np.abs(Bal).sum(axis=0).max() < 1e-6 * np.abs(A).sum(axis=0).max()


# ---------------------------------------------------------------------------------------
# Rust against the NumPy twin

taus = st.floats(1e-3, 2.0, allow_nan=False, allow_infinity=False)
dts = st.floats(1e-4, 1e-2, allow_nan=False, allow_infinity=False)
orders = st.integers(1, 10)
realizations = st.sampled_from(REALIZATIONS)


@given(tau=taus, order=orders, realization=realizations)
def test_rust_matches_twin_continuous(tau: float, order: int, realization: str) -> None:
    for rust, twin in zip(
        pade_ss(tau, order, realization=realization),
        ref.pade_ss(tau, order, realization=realization),
        strict=True,
    ):
        assert rel_err(rust, twin) < RTOL
    for rust, twin in zip(
        pade_ss_dtau(tau, order, realization=realization),
        ref.pade_ss_dtau(tau, order, realization=realization),
        strict=True,
    ):
        assert rel_err(rust, twin) < RTOL


@given(tau=taus, order=orders, dt=dts, realization=realizations)
def test_rust_matches_twin_zoh(tau: float, order: int, dt: float, realization: str) -> None:
    assume(dt <= tau)  # see zoh_cases
    for rust, twin in zip(
        pade_ss(tau, order, dt=dt, realization=realization),
        ref.pade_ss(tau, order, dt=dt, realization=realization),
        strict=True,
    ):
        assert rel_err(rust, twin) < RTOL


# ---------------------------------------------------------------------------------------
# Derivatives


@pytest.mark.parametrize("realization", REALIZATIONS)
@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("tau", (0.01, 0.12, 1.5))
def test_dtau_matches_central_differences(realization: str, order: int, tau: float) -> None:
    h = 1e-6 * tau
    hi = pade_ss(tau + h, order, realization=realization)
    lo = pade_ss(tau - h, order, realization=realization)
    exact = pade_ss_dtau(tau, order, realization=realization)
    for p, m, d in zip(hi[:3], lo[:3], exact[:3], strict=True):
        fd = (p - m) / (2 * h)
        assert rel_err(fd, d) < 1e-6
    assert exact[3] == 0.0


def test_scaled_dtau_closed_forms() -> None:
    tau = 0.3
    A, B, _, _ = pade_ss(tau, 4, realization="scaled")
    dA, dB, dC, _ = pade_ss_dtau(tau, 4, realization="scaled")
    np.testing.assert_allclose(dA, -A / tau, rtol=1e-15)
    np.testing.assert_allclose(dB, -B / tau, rtol=1e-15)
    np.testing.assert_array_equal(dC, np.zeros(4))


# ---------------------------------------------------------------------------------------
# Errors

BAD_CALLS = [
    ("order", "0", lambda f: f(0.1, 0)),
    ("order", "11", lambda f: f(0.1, 11)),
    ("order", "-1", lambda f: f(0.1, -1)),
    ("tau", "0", lambda f: f(0.0, 2)),
    ("tau", "-0.1", lambda f: f(-0.1, 2)),
    ("tau", "NaN", lambda f: f(float("nan"), 2)),
    ("tau", "inf", lambda f: f(float("inf"), 2)),
    ("realization", '"Paper"', lambda f: f(0.1, 2, realization="Paper")),
    ("realization", '""', lambda f: f(0.1, 2, realization="")),
]
BAD_DT = [0.0, -1e-3, float("nan"), float("inf")]


@pytest.mark.parametrize("func", [pade_ss, pade_ss_dtau], ids=["pade_ss", "pade_ss_dtau"])
@pytest.mark.parametrize(
    ("field", "value", "call"), BAD_CALLS, ids=[b[0] + b[1] for b in BAD_CALLS]
)
def test_invalid_settings_raise_config_error(func: Any, field: str, value: str, call: Any) -> None:
    with pytest.raises(ConfigError) as info:
        call(func)
    err = info.value
    assert isinstance(err, ValueError) and isinstance(err, TeleopError)
    assert err.field == field
    assert err.value == value
    assert field in str(err)


@pytest.mark.parametrize("dt", BAD_DT)
def test_invalid_dt_raises_config_error(dt: float) -> None:
    with pytest.raises(ConfigError) as info:
        pade_ss(0.1, 2, dt=dt)
    assert info.value.field == "dt"


@pytest.mark.parametrize(
    ("args", "field"),
    [((0.1, 2.5), "order"), ((0.1, True), "order"), ((0.1, "2"), "order"),
     ((0.1, None), "order"), ((0.1, [2]), "order"), ((0.1, np.array([2])), "order"),
     (("0.1", 2), "tau"), ((True, 2), "tau"), ((None, 2), "tau"), (([0.1], 2), "tau"),
     ((np.array([0.1]), 2), "tau")],
)  # fmt: skip
def test_wrong_argument_types_are_config_errors(args: tuple[Any, Any], field: str) -> None:
    """A value of the wrong type (a bool is no integer here) is refused as a wrong value
    is, naming the setting."""
    for func in (pade_ss, pade_ss_dtau):
        with pytest.raises(ConfigError) as info:
            func(*args)
        assert info.value.field == field, func


def test_numpy_numbers_are_numbers() -> None:
    want = pade_ss(0.1, 2)
    for tau, order in ((np.float64(0.1), np.int64(2)), (np.array(0.1), np.array(2)),
                       (np.float32(0.1), np.uint8(2))):  # fmt: skip
        got = pade_ss(tau, order)  # type: ignore[arg-type]
        np.testing.assert_allclose(got[0], want[0], rtol=1e-6)
