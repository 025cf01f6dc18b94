"""Attitude PID on SO(3): gravity only at zero error, restoring torques, q = -q, anti-windup."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.control.attitude import AttitudeLaw
from flightstack.model.arm_terms import arm_terms
from flightstack.model.dynamics import gravity_terms
from flightstack.model.quat_floats import rot_from_quat
from flightstack.model.so3 import exp_so3, quat_to_rot, rot_from_rpy

Z3 = np.zeros(3)


def _torque(law, R, omega, R_ref, omega_ref=Z3, domega_ref=Z3, terms=None):
    return law.torque(R, omega, R_ref, omega_ref, domega_ref, terms.g2_R(R), terms.M22_R)


@pytest.mark.parametrize("q_arm", [(0.0, 0.0), (1.2, 0.6), (2.0, -1.0)])
@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.2, -0.1, 2.5), (-0.25, 0.2, -1.0)])
def test_zero_error_gives_exactly_the_gravity_compensation(params, model, q_arm, rpy):
    law = AttitudeLaw(params.attitude)
    R = rot_from_rpy(np.array(rpy))
    t = arm_terms(model, np.array(q_arm))
    omega = np.array([0.1, -0.2, 0.3])  # tracking a rotating reference exactly
    tau = _torque(law, R, omega, R, omega_ref=omega, terms=t)
    _, g2 = gravity_terms(model, R, np.array(q_arm))
    np.testing.assert_allclose(tau, g2, atol=1e-12)


def test_reference_acceleration_is_fed_forward_through_the_inertia(params, model):
    law = AttitudeLaw(params.attitude)
    t = arm_terms(model, np.array([0.5, 0.5]))
    dw = np.array([0.3, -0.2, 0.1])
    tau = _torque(law, np.eye(3), Z3, np.eye(3), domega_ref=dw, terms=t)
    np.testing.assert_allclose(tau - t.g2_R(np.eye(3)), t.M22_R @ dw, atol=1e-12)


@pytest.mark.parametrize("axis", range(3))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_torque_opposes_attitude_and_rate_errors(params, model, axis, sign):
    law = AttitudeLaw(params.attitude)
    t = arm_terms(model, np.zeros(2))
    R_ref = rot_from_rpy(np.array([0.1, 0.05, 0.7]))
    d = np.zeros(3)
    d[axis] = sign * 0.05
    R = R_ref @ exp_so3(d)  # the body rotated by +d (body frame) away from the reference
    tau = _torque(law, R, Z3, R_ref, terms=t) - t.g2_R(R)
    assert np.sign(tau[axis]) == -sign  # turns back
    expected = -params.attitude.kp_nm_per_rad * np.sin(0.05) * sign * np.eye(3)[axis]
    np.testing.assert_allclose(tau, expected, atol=1e-12)
    w = np.zeros(3)
    w[axis] = sign * 0.2
    tau_w = _torque(law, R_ref, w, R_ref, terms=t) - t.g2_R(R_ref)
    np.testing.assert_allclose(tau_w, -params.attitude.kd_nm_s_per_rad * w, atol=1e-12)


def test_a_quaternion_and_its_negative_give_the_same_torque(params, model):
    rng = np.random.default_rng(7)
    t = arm_terms(model, np.array([0.8, 0.3]))
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q_ref = rng.normal(size=4)
        q_ref /= np.linalg.norm(q_ref)
        omega = rng.normal(size=3)
        a, b = AttitudeLaw(params.attitude), AttitudeLaw(params.attitude)
        ta = _torque(a, rot_from_quat(q), omega, rot_from_quat(q_ref), terms=t)
        tb = _torque(b, rot_from_quat(-q), omega, rot_from_quat(-q_ref), terms=t)
        np.testing.assert_allclose(ta, tb, atol=1e-12)
        np.testing.assert_allclose(rot_from_quat(q), quat_to_rot(q), atol=1e-14)


def test_integral_removes_a_constant_torque_bias_direction_and_is_bounded(params, model):
    law = AttitudeLaw(params.attitude)
    t = arm_terms(model, np.zeros(2))
    R = exp_so3(np.array([0.0, 0.1, 0.0]))  # a persistent pitch error (an unknown push)
    for _ in range(5000):  # 10 s at 500 Hz, long enough to reach the bound
        _torque(law, R, Z3, np.eye(3), terms=t)
        law.integrate(0.002, unwind_only=False)
    i_tau = params.attitude.ki_nm_per_rad_s * law.state.int_e_R
    assert i_tau[1] < 0.0  # adds to the restoring torque
    lim = np.array([2.0, 2.0, 0.5])  # config/stack.yaml control. integral_limit_nm
    assert np.all(np.abs(i_tau) <= lim + 1e-12)
    assert abs(i_tau[1]) == pytest.approx(lim[1])


def test_while_saturated_the_integral_only_unwinds(params, model):
    law = AttitudeLaw(params.attitude)
    t = arm_terms(model, np.zeros(2))
    R = exp_so3(np.array([-0.1, -0.1, 0.1]))  # body rotated by d: e_R ~ -d = (+, +, -)
    start = np.array([0.05, -0.05, 0.0])
    law.state.int_e_R[:] = start
    _torque(law, R, Z3, np.eye(3), terms=t)
    law.integrate(0.01, unwind_only=True)
    after = law.state.int_e_R
    assert after[0] == start[0]  # +0.05 with a + error would wind up: frozen
    assert start[1] < after[1] < 0.0  # -0.05 with a + error unwinds towards zero
    assert after[2] == 0.0  # from zero any step winds up: frozen
    law.integrate(0.01, unwind_only=False)  # not saturated: every axis integrates
    assert law.state.int_e_R[0] > start[0] and law.state.int_e_R[2] < 0.0
