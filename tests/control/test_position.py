"""Displaced position PID: hover is the weight, errors are opposed, the dead zone, anti-windup."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from flightstack.control.allocator import Allocator
from flightstack.control.attitude import AttitudeLaw
from flightstack.control.integral import dead_zone_rate
from flightstack.control.position import PositionLaw
from flightstack.model.allocation import wrench_from_speeds
from flightstack.model.arm_terms import arm_terms
from flightstack.model.dynamics import static_wrench
from flightstack.model.robot_model import GRAVITY_M_S2
from flightstack.model.so3 import exp_so3, rot_from_rpy

Z3 = np.zeros(3)
EPS_I = 0.02  # config/stack.yaml control. position.epsilon_i_m


def _law(params, model, variant=None):
    p = params.position
    if variant is not None:
        p = replace(p, derivative=variant)
    m = model.total_mass_kg
    return PositionLaw(p, m, np.array([0.0, 0.0, m * GRAVITY_M_S2]))


def test_hover_wrench_is_the_weight_and_the_propellers_carry_it(params, model):
    q_arm = np.zeros(2)  # nominal configuration: arm stretched down
    pos, att = _law(params, model), AttitudeLaw(params.attitude)
    t = arm_terms(model, q_arm)
    p_E = np.array([0.3, -0.2, 1.0])
    f_R = pos.force(np.eye(3), p_E, p_E, Z3, Z3, Z3)
    tau_R = att.torque(np.eye(3), Z3, np.eye(3), Z3, Z3, t.g2_R(np.eye(3)), t.M22_R)
    weight = model.total_mass_kg * GRAVITY_M_S2
    np.testing.assert_allclose(f_R, [0.0, 0.0, weight], atol=1e-12)
    wrench = np.concatenate((f_R, tau_R))
    np.testing.assert_allclose(wrench, static_wrench(model, np.eye(3), q_arm), atol=1e-12)
    out = Allocator(model).allocate(wrench)
    assert not out.saturated
    thrusts = model.c_f_n_per_hz2 * out.w_hz**2
    assert thrusts @ model.z_R_rotor[:, 2] == pytest.approx(weight, rel=1e-12)
    np.testing.assert_allclose(wrench_from_speeds(model, out.w_hz), wrench, atol=1e-9)


def test_force_is_expressed_in_the_measured_body_frame(params, model):
    law = _law(params, model)
    R = rot_from_rpy(np.array([0.2, -0.1, 1.0]))
    p_E = np.ones(3)
    f_R = law.force(R, p_E, p_E, Z3, Z3, Z3)
    np.testing.assert_allclose(R @ f_R, [0.0, 0.0, model.weight_n], atol=1e-12)


@pytest.mark.parametrize("axis", range(3))
def test_proportional_term_pulls_the_end_effector_to_its_target(params, model, axis):
    law = _law(params, model)
    e = np.zeros(3)
    e[axis] = 0.01
    f = law.force(np.eye(3), e, Z3, Z3, Z3, Z3) - np.array([0, 0, model.weight_n])
    np.testing.assert_allclose(f, params.position.kp_n_per_m * e, atol=1e-12)


def test_displaced_derivative_feels_the_vehicle_not_the_end_effector(params, model):
    v_R, v_E = np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.3, 0.0])  # arm swinging
    g = np.array([0, 0, model.weight_n])
    law = _law(params, model)
    f = law.force(np.eye(3), Z3, Z3, Z3, v_R, Z3, Z3, v_E) - g
    np.testing.assert_allclose(f, -params.position.kd_n_s_per_m * v_R, atol=1e-12)
    ee = _law(params, model, "end_effector")
    f = ee.force(np.eye(3), Z3, Z3, Z3, v_R, Z3, Z3, v_E) - g
    np.testing.assert_allclose(f, -params.position.kd_n_s_per_m * v_E, atol=1e-12)


def test_errors_are_clamped_before_the_gains(params, model):
    law = _law(params, model)
    f = law.force(np.eye(3), np.array([5.0, 0, 0]), Z3, Z3, Z3, Z3)
    assert f[0] == pytest.approx(params.position.kp_n_per_m[0] * params.position.e_max_m[0])


# ---- the dead zone ----------------------------------------------------------------------------

R_W_I = exp_so3(np.array([0.4, -0.3, 0.2]))  # a surface normal not along any axis of W
Z_I = R_W_I[:, 2]
TANGENT = R_W_I[:, 0] * 0.004 - R_W_I[:, 1] * 0.003


def _paper_projection(e):
    """The paper's R_I^T P R_I e with R_I = R_W_I^T (W to I), P = diag(1, 1, 0)."""
    R_I = R_W_I.T
    return R_I.T @ np.diag([1.0, 1.0, 0.0]) @ R_I @ e


@pytest.mark.parametrize("e_n", [1e-4, 0.005, 0.0199])
def test_inside_the_band_the_normal_component_stops(e_n):
    e = TANGENT + e_n * Z_I
    rate = dead_zone_rate(e, R_W_I, True, EPS_I)
    assert rate @ Z_I == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(rate, TANGENT, atol=1e-15)  # the tangential part still integrates
    np.testing.assert_allclose(rate, _paper_projection(e), atol=1e-15)


# Just below zero, not at it: at e_n = 0 the computed z_I . e is +-1e-19 with the rounding of
# the BLAS at hand, on one side of the edge or the other.
@pytest.mark.parametrize("e_n", [-0.01, -1e-9, 0.02, 0.05])
def test_outside_the_band_everything_integrates(e_n):
    e = TANGENT + e_n * Z_I
    # to rounding: at e_n = 0 the computed e_n is ~1e-20 either side of the edge
    np.testing.assert_allclose(dead_zone_rate(e, R_W_I, True, EPS_I), e, rtol=0, atol=1e-15)


@pytest.mark.parametrize(("e_n", "stops"), [(-0.0199, True), (0.0, True), (-0.02, False)])
def test_the_zone_below_zero_extends_the_band_downwards(e_n, stops):
    """``epsilon_i_below_m`` (not in the paper): ``-below < e_n < eps_I`` stops the normal."""
    e = TANGENT + e_n * Z_I
    rate = dead_zone_rate(e, R_W_I, True, EPS_I, 0.02)
    np.testing.assert_allclose(rate, TANGENT if stops else e, atol=1e-15)
    if e_n < 0.0:  # the paper's one-sided zone integrates all of it
        np.testing.assert_array_equal(dead_zone_rate(e, R_W_I, True, EPS_I), e)


def test_out_of_contact_there_is_no_interaction_frame():
    e = TANGENT + 0.01 * Z_I
    np.testing.assert_array_equal(dead_zone_rate(e, R_W_I, False, EPS_I), e)


def test_pushing_into_the_surface_does_not_wind_the_normal_integral(params, model):
    law = _law(params, model)
    p_des = np.array([0.5, 0.0, 1.0])
    p_E = p_des - 0.01 * Z_I  # held 1 cm off the planned point by the surface
    for _ in range(2500):
        law.force(np.eye(3), p_des, p_E, Z3, Z3, Z3)
        law.integrate(0.002, R_W_I, in_contact=True, unwind_only=False)
    assert law.state.sigma_W @ Z_I == pytest.approx(0.0, abs=1e-15)
    law.integrate(0.002, R_W_I, in_contact=False, unwind_only=False)  # contact lost: it does
    assert law.state.sigma_W @ Z_I > 0.0


def test_integral_is_bounded_by_the_configured_force(params, model):
    law = _law(params, model)
    for _ in range(20000):  # 40 s of a 0.3 m error: far past the bound
        law.force(np.eye(3), np.array([0.3, -0.3, 0.3]), Z3, Z3, Z3, Z3)
        law.integrate(0.002, np.eye(3), False, unwind_only=False)
    i_force = params.position.ki_n_per_m_s * law.state.sigma_W
    np.testing.assert_allclose(np.abs(i_force), [6.0, 6.0, 8.0], rtol=1e-12)


def test_integral_does_not_wind_up_while_saturated(params, model):
    law = _law(params, model)
    law.force(np.eye(3), np.array([0.3, 0.0, 0.0]), Z3, Z3, Z3, Z3)
    for _ in range(100):
        law.integrate(0.002, np.eye(3), False, unwind_only=True)
    np.testing.assert_array_equal(law.state.sigma_W, Z3)


def _contact_law(params, model, kv):
    p = replace(params.position, observer_rad_s=0.0, contact_kp_extra_n_per_m=0.0,
                contact_vehicle_kp_n_per_m=kv, contact_vehicle_hold_s=2.0)  # fmt: skip
    m = model.total_mass_kg
    return PositionLaw(p, m, np.array([0.0, 0.0, m * GRAVITY_M_S2]))


def _contact_cycles(pos, seconds, v_R, z_I=(1.0, 0.0, 0.0), dt=0.002):
    """Cycles in contact with the tip on its reference (e_E = 0, as a tip held by friction)
    and the vehicle moving at ``v_R`` against a still reference; the last force."""
    p_E = [0.5, 0.0, 1.0]
    for _ in range(round(seconds / dt)):
        f = pos.force_f(np.eye(3).tolist(), p_E, p_E, _ZERO, v_R, _ZERO, None, None, z_I, 1.0)
        pos.integrate_f(dt, z_I, False)
    return np.array(f) - pos._g1


_ZERO = (0.0, 0.0, 0.0)


def test_in_contact_the_vehicle_excursion_is_opposed(params, model):
    """With the tip still on its reference, the vehicle drifting up at 1 cm/s for 0.5 s
    (5 mm) meets the stiffness on its excursion: K_D's damping plus K_V x ~4.4 mm down
    (the held offset has taken ~12 % of it over 2 s); without the stiffness only K_D."""
    v = (0.0, 0.0, 0.01)
    f_on = _contact_cycles(_contact_law(params, model, 40.0), 0.5, v)
    f_off = _contact_cycles(_contact_law(params, model, 0.0), 0.5, v)
    kd_z = params.position.kd_n_s_per_m[2]
    assert f_off[2] == pytest.approx(-kd_z * 0.01, abs=1e-9)
    excursion = -0.005  # m: the integral of v_ref - v_R
    held = f_on[2] - f_off[2]
    assert 40.0 * excursion * 0.95 < held < 40.0 * excursion * 0.8


def test_the_vehicle_stiffness_leaves_a_steady_offset(params, model):
    """A vehicle that settled 1 cm off its planned path (the arm's deflection the plan does
    not know) is not pulled back: the held offset follows it with contact_vehicle_hold_s."""
    pos = _contact_law(params, model, 40.0)
    _contact_cycles(pos, 1.0, (0.0, 0.0, 0.01))  # 1 cm up in 1 s
    f = _contact_cycles(pos, 12.0, _ZERO)  # then still for 6 time constants
    assert abs(f[2]) < 40.0 * 0.01 * 0.01  # < 1 % of the first pull


def test_out_of_contact_the_vehicle_stiffness_is_off(params, model):
    pos = _contact_law(params, model, 40.0)
    _contact_cycles(pos, 0.5, (0.0, 0.0, 0.01))
    f = _contact_cycles(pos, 0.01, (0.0, 0.0, 0.01), z_I=None)
    assert f[2] == pytest.approx(-params.position.kd_n_s_per_m[2] * 0.01, abs=1e-9)
