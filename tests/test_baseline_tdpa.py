"""The TDPA laws (``teleop_asp.reference.baselines.tdpa``): the passivity observers and
controllers against known answers (the cases of ``crates/teleop-core/tests/baselines/tdpa.rs``)
and the slave's reference through its PC."""

from __future__ import annotations

import numpy as np
import pytest

from teleop_asp.reference.baselines import tdpa

DT = 1e-3


def test_the_observer_splits_power_into_input_and_output() -> None:
    e, f, alpha = tdpa.impedance_pc(np.zeros(3), 0.0, 0.1, 0.5, DT, True)
    assert (f, alpha) == (0.1, 0.0)
    assert e[0] == pytest.approx(0.05 * DT, abs=1e-18)
    assert e[1] == 0.0
    e, f, alpha = tdpa.impedance_pc(e, 1e-3, 0.1, -0.5, DT, True)
    assert (f, alpha) == (0.1, 0.0)
    assert e[1] == pytest.approx(0.05 * DT, abs=1e-18)
    assert tdpa.passivity_observer(e, 1e-3) == pytest.approx(1e-3 - 5e-5, abs=1e-18)


def test_the_impedance_pc_dissipates_exactly_the_deficit() -> None:
    f, v, e_remote = 0.1, -0.5, 2e-5
    e, f_pc, alpha = tdpa.impedance_pc(np.zeros(3), e_remote, f, v, DT, True)
    assert alpha == pytest.approx(3e-5 / (0.25 * DT), abs=1e-12)
    assert -f_pc * v * DT == pytest.approx(2e-5, abs=1e-18)
    assert 0.0 < f_pc < f
    assert e[2] == pytest.approx(3e-5, abs=1e-18)
    assert abs(tdpa.passivity_observer(e, e_remote)) < 1e-18
    # Nothing left to put out: the force is damped to nothing.
    _, f_pc, _ = tdpa.impedance_pc(e, e_remote, f, v, DT, True)
    assert abs(f_pc) < 1e-12
    # Without the PC the observer goes negative.
    e, f_off, _ = tdpa.impedance_pc(e, e_remote, f, v, DT, False)
    assert f_off == f
    assert tdpa.passivity_observer(e, e_remote) < -4e-5


def test_the_admittance_pc_dissipates_exactly_the_deficit() -> None:
    f, v, e_remote = 0.2, 0.3, 1e-5
    e, v_pc, beta = tdpa.admittance_pc(np.zeros(3), e_remote, f, v, DT, True)
    assert beta == pytest.approx(-5e-5 / (0.04 * DT), abs=1e-9)
    assert f * v_pc * DT == pytest.approx(1e-5, abs=1e-18)
    assert 0.0 < v_pc < v
    assert e[2] == pytest.approx(5e-5, abs=1e-18)
    assert abs(tdpa.passivity_observer(e, e_remote)) < 1e-18
    e, v_in, beta = tdpa.admittance_pc(e, e_remote, f, -v, DT, True)
    assert (v_in, beta) == (-v, 0.0)
    assert e[0] == pytest.approx(6e-5, abs=1e-18)


def test_the_slave_reference_is_the_master_sample_until_the_pc_acts() -> None:
    # Energy to spare: the reference is the sample, no offset.
    e, delta, q_ref, qd_ref, beta = tdpa.slave_reference(
        np.zeros(3), 0.0, 1.0, 0.01, 0.02, 0.05, 1.0, DT, True
    )
    assert (delta, q_ref, qd_ref, beta) == (0.0, 0.01, 0.02, 0.0)
    # No energy received: the PC holds the velocity back; the offset is what it withheld,
    # and the pull λ δ brings the next velocity command back towards the master.
    e, delta, q_ref, qd_ref, beta = tdpa.slave_reference(
        np.zeros(3), 0.0, 0.0, 0.01, 0.02, 0.05, 1.0, DT, True
    )
    assert beta < 0.0 and abs(qd_ref) < 1e-15
    assert delta == pytest.approx(-0.02 * DT, abs=1e-18)
    assert q_ref == pytest.approx(0.01 + delta, abs=1e-18)
    e, delta2, _, qd_ref, _ = tdpa.slave_reference(e, delta, 1.0, 0.01, 0.0, 0.0, 3.0, DT, True)
    assert qd_ref == pytest.approx(-3.0 * delta, abs=1e-18)
    assert delta2 == pytest.approx(delta + qd_ref * DT, abs=1e-18)
