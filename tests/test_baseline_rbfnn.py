"""The NumPy twin of A3 (``teleop_asp.reference.baselines.rbfnn``) against known answers:
the same cases as the Rust unit tests of ``control/baselines/rbfnn.rs`` where they apply,
and a short closed loop showing what the printed ``G_d`` does.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from teleop_asp import ConfigError
from teleop_asp.reference.baselines import rbfnn as a3

DT = 1e-3


def fb(seq: int, t_e: float) -> a3.FeedbackPacket:
    return a3.FeedbackPacket(
        seq=seq, sent=seq * DT, q=0.0, qd=0.0, t_e=t_e, torque=0.0, impulse=0.0
    )


def fwd(seq: int, q: float) -> a3.ForwardPacket:
    return a3.ForwardPacket(seq=seq, sent=seq * DT, q=q, qd=0.0)


def structure_only() -> a3.RbfnnSettings:
    """A plain low-gain filtered-error PD (tests of the structure only)."""
    return replace(a3.RbfnnSettings.paper(), k_v=0.5, gamma_n=0.0, d_d=0.0, c_d=0.0, g_d=0.0)


# --- settings ---------------------------------------------------------------------------


def test_paper_settings_are_the_printed_values() -> None:
    s = a3.RbfnnSettings.paper()
    assert (s.lambda_, s.k_v, s.gamma_n, s.gamma, s.kappa, s.width) == (
        5.0,
        50.0,
        0.3,
        2.5,
        0.01,
        0.2,
    )
    assert (s.d_d, s.c_d, s.g_d) == (1.8, 0.0, 19.6)
    assert len(s.centres) == a3.INPUTS
    for row in s.centres:
        assert row == pytest.approx([0.1 * v for v in (-1.5, -1, -0.5, 0, 0.5, 1, 1.5)], abs=1e-16)
    s.validate("rbfnn")


@pytest.mark.parametrize(
    ("change", "name"),
    [
        ({"lambda_": 0.0}, "a3.lambda_"),
        ({"k_v": -1.0}, "a3.k_v"),
        ({"gamma_n": math.nan}, "a3.gamma_n"),
        ({"gamma": -2.5}, "a3.gamma"),
        ({"kappa": math.inf}, "a3.kappa"),
        ({"width": 0.0}, "a3.width"),
        ({"g_d": math.inf}, "a3.g_d"),
        ({"velocity_cutoff": 0.0}, "a3.velocity_cutoff"),
        ({"reference_cutoff": -1.0}, "a3.reference_cutoff"),
        ({"observer_cutoff": 0.0}, "a3.observer_cutoff"),
        ({"friction_eps": 0.0}, "a3.friction_eps"),
        ({"admittance_damping": -0.1}, "a3.admittance_damping"),
    ],
)
def test_validation_names_the_field(change: dict[str, float], name: str) -> None:
    with pytest.raises(ConfigError) as e:
        replace(a3.RbfnnSettings.paper(), **change).validate("a3")
    assert e.value.field == name


def test_validation_names_a_centre_and_the_sides_use_their_prefixes() -> None:
    rows = [list(r) for r in a3.paper_centres()]
    rows[2][3] = math.nan
    bad = replace(a3.RbfnnSettings.paper(), centres=tuple(tuple(r) for r in rows))
    with pytest.raises(ConfigError) as e:
        bad.validate("a3")
    assert e.value.field == "a3.centres[2][3]"
    with pytest.raises(ConfigError) as e:
        a3.RbfnnMaster(replace(a3.RbfnnSettings.paper(), width=-0.2), a3.Common())
    assert e.value.field == "rbfnn.width"
    with pytest.raises(ConfigError) as e:
        a3.RbfnnMaster(a3.RbfnnSettings.paper(), a3.Common(dt=0.0))
    assert e.value.field == "common.dt"
    with pytest.raises(ConfigError) as e:
        a3.RbfnnSlave(a3.RbfnnSettings.paper(), a3.Common(slave_torque_limit=0.0))
    assert e.value.field == "common.slave_torque_limit"


# --- pieces -----------------------------------------------------------------------------


def test_sign_is_zero_at_zero() -> None:
    assert a3.sgn(0.0) == 0.0
    assert a3.sgn(-0.0) == 0.0
    assert a3.sgn(math.nan) == 0.0
    assert a3.sgn(1e-300) == 1.0
    assert a3.sgn(-3.0) == -1.0


def test_gaussians_match_known_values() -> None:
    c = a3.paper_centres()
    # At z = 0: ‖c_j‖² = 5 c_j², h_j = exp(−125 c_j²).
    h = a3.gaussians((0.0,) * 5, c, 0.2)
    want = [math.exp(-x) for x in (2.8125, 1.25, 0.3125, 0.0, 0.3125, 1.25, 2.8125)]
    assert h == pytest.approx(want, abs=1e-15)
    h = a3.gaussians((0.15,) * 5, c, 0.2)
    assert h[6] == pytest.approx(1.0, abs=1e-15)
    assert h[5] == pytest.approx(math.exp(-0.3125), abs=1e-15)
    h = a3.gaussians((0.0, 0.5, 0.0, 0.0, 0.0), c, 0.2)
    assert max(h) <= math.exp(-((0.35 / 0.2) ** 2)) + 1e-15


def test_filtered_difference_has_the_first_order_step_and_ramp_responses() -> None:
    tau = 1.0 / 200.0
    a = tau / (tau + DT)
    d = a3.DirtyDerivative(200.0, DT)
    d.reset(0.0)
    for k in range(1, 201):
        v = d.update(2.0 * DT * k)
        assert v == pytest.approx(2.0 * (1.0 - a**k), abs=1e-12)
    d = a3.DirtyDerivative(200.0, DT)
    d.reset(0.0)
    v0 = d.update(1.0)
    assert v0 == pytest.approx(1.0 / (tau + DT), abs=1e-12)
    assert d.update(1.0) == pytest.approx(a * v0, abs=1e-12)


def test_observer_recovers_a_constant_disturbance_exactly_in_steady_state() -> None:
    m, vv, vc = 5e-3, -1.5e-3, 1e-3
    v, t = 0.3, 0.02
    d = a3.friction(vv, vc, v, 1e-3) - t
    o = a3.ExternalTorqueObserver(200.0, m, vv, vc, 1e-3, DT)
    est = 0.0
    for _ in range(2000):
        est = o.update(v, t)
    assert est == pytest.approx(d, abs=1e-14)
    acc, t = 4.0, -0.01
    o = a3.ExternalTorqueObserver(200.0, m, 0.0, 0.0, 1e-3, DT)
    for k in range(2000):
        est = o.update(acc * DT * k, t)
    assert est == pytest.approx(m * acc - t, abs=1e-12)
    o = a3.ExternalTorqueObserver(200.0, m, 0.0, 0.0, 1e-3, DT)
    for _ in range(5):
        est = o.update(0.0, -1.0)
    assert est == pytest.approx(1.0 - 1.2**-5, abs=1e-12)


def test_law_matches_a_hand_computation() -> None:
    s = a3.RbfnnSettings.paper()
    law = a3.LewisLaw(s, DT)
    q, qd, q_d, qd_d, qdd_d = 0.1, 0.2, 0.13, 0.1, 0.3
    t = law.step(q, qd, q_d, qd_d, qdd_d)
    e, ed = 0.03, -0.1
    r = ed + 5.0 * e
    assert (t.e, t.ed, t.r) == pytest.approx((e, ed, r), abs=1e-15)
    assert t.network == 0.0
    nominal = 1.8 * (qdd_d + 5.0 * ed) + 19.6 * math.cos(q)
    assert t.nominal == pytest.approx(nominal, abs=1e-14)
    assert t.feedback == pytest.approx(50.0 * r, abs=1e-14)
    assert t.robust == 0.3
    assert t.raw == pytest.approx(nominal + 50.0 * r + 0.3, abs=1e-13)
    h = a3.gaussians((e, ed, q_d, qd_d, qdd_d), s.centres, 0.2)
    assert law.weights == pytest.approx([DT * 2.5 * hj * r for hj in h], abs=1e-18)
    want = sum(w * hj for w, hj in zip(law.weights, h, strict=True))
    assert law.step(q, qd, q_d, qd_d, qdd_d).network == pytest.approx(want, abs=1e-18)


def test_e_modification_converges_to_h_sgn_r_over_kappa() -> None:
    s = replace(a3.RbfnnSettings.paper(), gamma=100.0, kappa=1.0)
    law = a3.LewisLaw(s, DT)
    q, q_d = 0.0, -0.01
    r = 5.0 * (q_d - q)
    rho = DT * 100.0 * 1.0 * abs(r)
    h = a3.gaussians((q_d - q, 0.0, q_d, 0.0, 0.0), s.centres, s.width)
    for k in range(1, 3001):
        law.step(q, 0.0, q_d, 0.0, 0.0)
        if k in (10, 100, 3000):
            for w, hj in zip(law.weights, h, strict=True):
                want = -hj * (1.0 - (1.0 - rho) ** k)
                assert w == pytest.approx(want, abs=1e-12 * max(hj, 1e-3))
    law = a3.LewisLaw(a3.RbfnnSettings.paper(), DT)
    hn = math.sqrt(sum(x * x for x in h))
    for _ in range(20_000):
        law.step(q, 0.0, q_d, 0.0, 0.0)
        assert law.weight_norm() <= hn / 0.01


def test_feedback_and_robust_terms_are_dissipative_in_r() -> None:
    s = replace(a3.RbfnnSettings.paper(), d_d=0.0, c_d=0.0, g_d=0.0, gamma=0.0)
    law = a3.LewisLaw(s, DT)
    for i in range(-20, 21):
        t = law.step(0.0, 0.0, 0.01 * i, 0.0, 0.0)
        assert t.raw * t.r >= 50.0 * t.r * t.r
        assert t.raw * t.r == pytest.approx(50.0 * t.r**2 + 0.3 * abs(t.r), abs=1e-12)


def test_printed_nominal_model_and_gain_saturate_the_torque() -> None:
    s = a3.RbfnnSlave(a3.RbfnnSettings.paper(), a3.Common())
    t, _ = s.step(0.0, None)
    assert s.terms is not None
    assert s.terms.nominal == 19.6
    assert t == 0.5
    assert s.step(0.0, fwd(0, 0.0))[0] == 0.5
    law = a3.LewisLaw(replace(a3.RbfnnSettings.paper(), d_d=0.0, g_d=0.0), DT)
    assert law.step(0.0, -0.004, 0.0, 0.0, 0.0).raw == pytest.approx(0.5, abs=1e-12)
    law = a3.LewisLaw(replace(a3.RbfnnSettings.paper(), g_d=0.0), DT)
    assert law.step(0.0, 0.0, 0.0, 0.0, 1.0).nominal == pytest.approx(1.8, abs=1e-15)


# --- the sides --------------------------------------------------------------------------


def test_master_fills_its_packet_and_outputs_and_ignores_stale_packets() -> None:
    m = a3.RbfnnMaster(structure_only(), a3.Common())
    assert math.isnan(m.outputs()["q_hat"])
    t0, p0 = m.step(0.01, fb(3, 0.05))
    assert (p0.seq, p0.sent, p0.q, p0.qd) == (0, 0.0, 0.01, 0.0)
    o = m.outputs()
    assert (o["t_e_recv"], o["t_fb"]) == (0.05, 0.05)
    assert m.qd_d == pytest.approx(-8.0 * DT, abs=1e-15)
    assert m.q_d == pytest.approx(0.01 - 8.0 * DT * DT, abs=1e-15)
    assert m.terms is not None
    assert p0.aux == (m.q_d, m.terms.r, 0.0, m.law.weight_norm())
    assert t0 < 0.0
    _, p1 = m.step(0.01, fb(2, 0.4))
    assert m.outputs()["t_e_recv"] == 0.05
    assert (p1.seq, p1.sent) == (1, DT)
    m.step(0.01, fb(4, 0.0))
    assert m.outputs()["t_e_recv"] == 0.0
    assert m.tick == 3


def test_slave_echoes_sums_its_impulse_and_holds_before_the_first_packet() -> None:
    s = a3.RbfnnSlave(structure_only(), a3.Common())
    t0, p0 = s.step(0.02, None)
    assert p0.echo is None
    assert math.isnan(s.outputs()["q_ref"])
    assert t0 == 0.0
    t1, p1 = s.step(0.02, fwd(5, 0.03))
    assert p1.echo is not None
    assert (p1.echo.seq, p1.echo.q) == (5, 0.03)
    assert s.outputs()["qd_ref"] == 0.0
    assert t1 == pytest.approx(0.5 * 5.0 * 0.01, abs=1e-12)
    _, p2 = s.step(0.02, fwd(4, 0.5))
    assert p2.echo is not None
    assert p2.echo.seq == 5
    assert s.outputs()["q_ref"] == 0.03
    assert p2.impulse == pytest.approx((t0 + t1) * DT, abs=1e-18)
    assert p2.aux[0] == 0.03
    assert (p2.seq, p2.sent) == (2, 2 * DT)


def test_a_missing_reading_holds_the_estimates() -> None:
    s = a3.RbfnnSlave(a3.RbfnnSettings.paper(), a3.Common())
    s.step(0.0, fwd(0, 0.01))
    s.step(4.2e-4, None)
    o = s.outputs()
    t, p = s.step(math.nan, None)
    assert math.isfinite(t)
    assert abs(t) <= 0.5
    assert (p.q, p.qd, p.t_e) == (o["q_hat"], o["qd_hat"], o["t_e_hat"])
    m = a3.RbfnnMaster(a3.RbfnnSettings.paper(), a3.Common())
    t, pf = m.step(math.nan, None)
    assert math.isfinite(t)
    assert (pf.q, pf.qd) == (0.0, 0.0)


def test_bad_packets_are_dropped_as_if_lost() -> None:
    s = a3.RbfnnSlave(a3.RbfnnSettings.paper(), a3.Common())
    s.step(0.0, fwd(0, math.nan))
    s.step(0.0, a3.ForwardPacket(seq=0, sent=math.inf, q=0.0, qd=0.0))
    assert (s.tick, s.rejected) == (2, 2)
    assert s.held is None
    m = a3.RbfnnMaster(a3.RbfnnSettings.paper(), a3.Common())
    m.step(0.0, fb(0, math.nan))
    bad_echo = replace(fb(0, 0.0), echo=a3.Echo(seq=0, sent=0.0, q=math.nan))
    m.step(0.0, bad_echo)
    assert (m.tick, m.rejected) == (2, 2)
    assert m.held is None


# --- a short closed loop ----------------------------------------------------------------


def _slave_lead(settings: a3.RbfnnSettings) -> float:
    """Mean ``q_s − q_d`` over [0.5, 1.0] s of a slave following a 0.2 rad/s ramp sent
    without delay, on a frictionless 5e-3 kg·m² joint with a 0.5 N·m motor."""
    s = a3.RbfnnSlave(settings, a3.Common())
    q = qd = 0.0
    lead = []
    for k in range(1000):
        torque, _ = s.step(q, fwd(k, 0.2 * k * DT))
        if k >= 500:
            lead.append(q - 0.2 * k * DT)
        for _ in range(10):
            qd += 1e-4 * torque / 5e-3
            q += 1e-4 * qd
    return sum(lead) / len(lead)


def test_printed_gravity_term_puts_the_slave_ahead_by_g_d_over_k_v_lambda() -> None:
    # G_d cos q is balanced only by K_v Λ e: the slave runs about G_d/(K_v Λ) = 0.078 rad
    # ahead (measured 0.072: cos q and the robust term's −0.3 N·m take a little off).
    lead = _slave_lead(a3.RbfnnSettings.paper())
    assert lead == pytest.approx(19.6 / 250.0, abs=0.01)
    assert abs(_slave_lead(replace(a3.RbfnnSettings.paper(), g_d=0.0))) < 0.005
