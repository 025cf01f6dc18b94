"""One controller cycle: the anti-windup sees this cycle's saturation, the rigid-body
feed-forward is the coupling of a body about a point that is not its CoM, the open loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from flightstack.control.controller import VehicleController, VehicleRef
from flightstack.model.arm import ee_pose_W
from flightstack.model.arm_terms import arm_terms
from flightstack.model.robot_model import GRAVITY_M_S2

Z3 = np.zeros(3)
Q_ARM = np.array([1.2, 0.6])  # arm forward: the CoM ~8 cm ahead of O_R


def _ref(model, p_W_E, a_W_R=Z3, in_contact=False):
    return VehicleRef(
        np.eye(3), Z3, a_W_R, Z3, Z3, p_W_E, np.eye(3), in_contact, Q_ARM, np.zeros(2)
    )


def _tip(model):
    return ee_pose_W(model, np.array([0.0, 0.0, 1.0]), np.eye(3), Q_ARM)[0]


def _step(ctl, model, ref, p_E):
    return ctl.step(0.002, np.eye(3), Z3, Z3, p_E, Z3, Q_ARM, ref)


@pytest.mark.parametrize("conditional", [True, False])
def test_integrals_do_not_wind_up_while_the_allocation_saturates(model, params, conditional):
    ctl = VehicleController(model, replace(params, conditional_integration=conditional))
    p_E = _tip(model)
    ref = _ref(model, p_E + np.array([0.5, 0.0, 0.0]))  # 0.5 m ahead: more than can be pushed
    ref = replace(ref, a_W_R=np.array([3.0, 0.0, 0.0]))
    for _ in range(50):
        out = _step(ctl, model, ref, p_E)
    assert out.alloc.saturated and out.alloc.n_at_limit >= 1
    sigma_x = ctl.position.state.sigma_W[0]
    if conditional:
        assert sigma_x == 0.0
    else:
        assert sigma_x == pytest.approx(50 * 0.002 * 0.5)


def test_rigid_body_feedforward_is_the_coupling_of_the_offset_com(model, params):
    a = np.array([0.5, -0.3, 0.2])
    on = VehicleController(model, replace(params, rigid_body_feedforward=True))
    off = VehicleController(model, replace(params, rigid_body_feedforward=False))
    p_E = _tip(model)
    w_on = _step(on, model, _ref(model, p_E, a), p_E).wrench
    w_off = _step(off, model, _ref(model, p_E, a), p_E).wrench
    c = arm_terms(model, Q_ARM).com_R_m
    m = model.total_mass_kg
    np.testing.assert_allclose(w_on[3:] - w_off[3:], m * np.cross(c, a), atol=1e-12)
    np.testing.assert_allclose(w_on[:3], w_off[:3], atol=1e-12)  # no rotation: no force term
    np.testing.assert_allclose(w_off[:3], [m * a[0], m * a[1], m * (GRAVITY_M_S2 + a[2])])


def test_open_loop_descends_at_the_configured_rate_with_the_integrals_it_learnt(model, params):
    ctl = VehicleController(model, params)
    ctl.position.state.sigma_W[:] = [0.0, 0.0, 0.5]  # e.g. a heavier robot than modelled
    out = ctl.open_loop(np.eye(3), Q_ARM)
    m = model.total_mass_kg
    f_z = m * (GRAVITY_M_S2 - params.emergency_descent_m_s2) + 0.5 * params.position.ki_n_per_m_s[2]
    assert out.wrench[2] == pytest.approx(f_z)
    np.testing.assert_allclose(out.wrench[3:], arm_terms(model, Q_ARM).g2_R(np.eye(3)))
    np.testing.assert_array_equal(ctl.position.state.sigma_W, [0.0, 0.0, 0.5])  # frozen


def test_end_effector_variant_uses_the_nominal_tip_velocity(model, params):
    ctl = VehicleController(
        model, replace(params, position=replace(params.position, derivative="end_effector"))
    )
    assert ctl.position.use_ee_derivative
    ref = replace(_ref(model, _tip(model)), dq_arm=np.array([0.2, 0.0]))
    v_des = ctl.nominal_ee_velocity(ref)
    t = arm_terms(model, Q_ARM)
    np.testing.assert_allclose(v_des, t.J_A_R[:3] @ np.array([0.2, 0.0]), atol=1e-12)
    w = _step(ctl, model, ref, _tip(model)).wrench  # the tip at rest lags the nominal
    np.testing.assert_allclose(
        w[:3] - [0, 0, model.weight_n], params.position.kd_n_s_per_m * v_des, atol=1e-9
    )


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def test_inertial_output_sinks_and_never_climbs(model, params):
    """Position lost (velocity kept): the reference velocity is tracked, but its climb is
    replaced by the sink rate; at the sink rate the vertical force is the weight."""
    ctl = VehicleController(model, params)
    sink = params.inertial_sink_m_s
    climb = replace(_ref(model, Z3), v_W_R=np.array([0.1, 0.0, 0.3]))
    out = ctl.inertial(np.eye(3), Z3, Z3, climb, Q_ARM, sink)
    kd = params.position.kd_n_s_per_m
    weight = ctl.g1_W[2]
    assert out.wrench[2] == pytest.approx(weight - kd[2] * sink, rel=1e-9)
    assert out.wrench[0] == pytest.approx(kd[0] * 0.1, rel=1e-9)  # the retreat's velocity
    sinking = ctl.inertial(np.eye(3), Z3, np.array([0.0, 0.0, -sink]), climb, Q_ARM, sink)
    assert sinking.wrench[2] == pytest.approx(weight, rel=1e-9)


def test_inertial_output_keeps_the_attitude_closed_loop(model, params):
    """Unlike the open loop, a pitch error gives a restoring torque, with or without a
    velocity estimate."""
    ctl = VehicleController(model, params)
    ref = _ref(model, Z3)
    level = ctl.inertial(np.eye(3), Z3, None, ref, Q_ARM, 0.05).wrench[4]
    for v in (None, Z3):
        tilted = ctl.inertial(_rot_y(0.1), Z3, v, ref, Q_ARM, 0.05).wrench[4]
        # K_R^P e_R restores (the arm's gravity torque g2 also changes with the tilt)
        assert tilted - level < -0.5 * params.attitude.kp_nm_per_rad[1] * 0.1
    open_loop = ctl.open_loop(np.eye(3), Q_ARM).wrench[4]
    assert ctl.open_loop(np.eye(3), Q_ARM).wrench[4] == open_loop  # no attitude input at all
    # without a velocity estimate: the emergency descent's force
    f = ctl.inertial(np.eye(3), Z3, None, ref, Q_ARM, 0.05).wrench[2]
    assert f == pytest.approx(ctl.g1_W[2] - ctl.mass_kg * params.emergency_descent_m_s2)


def test_the_contact_push_ramps_in_along_the_normal_and_is_off_by_default(model, params):
    """``control.position.contact_force_n``: along z_I in contact, smoothstep over the ramp,
    nothing out of contact; 0 (the paper's law) as shipped."""
    assert params.position.contact_force_n == 0.0
    p = replace(params, position=replace(params.position, contact_force_n=1.5,
                                         contact_force_ramp_s=1.0, observer_rad_s=0.0,
                                         contact_kp_extra_n_per_m=0.0))  # fmt: skip
    ctl = VehicleController(model, p)
    p_E = _tip(model)
    z_in = np.array([1.0, 0.0, 0.0])  # the normal into the surface along +x
    R_W_I = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # z_I = +x_W
    assert R_W_I[:, 2] == pytest.approx(z_in)
    free = _ref(model, p_E)
    touch = replace(free, in_contact=True, R_W_I=R_W_I)
    f_free = _step(ctl, model, free, p_E).wrench[0]
    pushes = []  # (each step also advances the integral and the time in contact by 2 ms)
    for _ in range(600):  # 1.2 s in contact
        pushes.append(_step(ctl, model, touch, p_E).wrench[0] - f_free)
    assert pushes[0] == pytest.approx(0.0, abs=1e-9)
    assert pushes[250] == pytest.approx(1.5 * 0.5, rel=0.02)  # at 0.5 s: smoothstep(0.5)
    assert pushes[-1] == pytest.approx(1.5, rel=1e-6)
    assert np.all(np.diff(pushes) >= -1e-12)
    out = _step(ctl, model, free, p_E).wrench[0] - f_free  # out of contact: gone, ramp restarts
    assert out == pytest.approx(0.0, abs=1e-6)
    assert ctl.position.contact_s == 0.0


def test_the_contact_observer_cancels_a_share_of_the_normal_change_in_contact(model, params):
    """``control.position.contact_observer_*``: the observer follows a constant external
    force on the vehicle; in contact, the share ``fraction`` of its change along ``z_I`` since
    the first cycle in contact is cancelled (ramped in), nothing out of contact."""
    p = replace(params, position=replace(params.position, observer_rad_s=6.0,
                                         observer_fraction=0.9, observer_limit_n=6.0,
                                         friction_coeff=0.0, observer_tangent_fraction=0.0,
                                         contact_kp_extra_n_per_m=0.0))  # fmt: skip
    ctl = VehicleController(model, p)
    law = ctl.position
    dt, m = 0.002, ctl.mass_kg
    # a free mass at rest with the weight achieved and 1 N external along -x: v grows
    v = np.zeros(3)
    d_true = np.array([-1.0, 0.0, 0.0])
    for _ in range(1500):  # 3 s, 18 time constants
        law.observe(dt, v, ctl.g1_W)
        v = v + dt * d_true / m
    np.testing.assert_allclose(law.obs_d_W, d_true, atol=1e-3)
    assert 0.9 < law.obs_d_lp_W[0] / d_true[0] < 0.97  # the 1 s low-pass after 3 s: 1 - e^-3
    # in contact from here: the change since the first cycle in contact is cancelled
    p_E = _tip(model)
    R_W_I = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # z_I = +x_W
    touch = replace(_ref(model, p_E), in_contact=True, R_W_I=R_W_I)
    before = law.obs_d_lp_W.copy()
    _step(ctl, model, touch, p_E)  # latches the low-passed estimate, then observes this cycle
    np.testing.assert_allclose(law.obs_d0_W, before, atol=1e-12)
    law.contact_s = 10.0  # past the ramp
    law.obs_d_W = law.obs_d0_W + np.array([-2.0, 0.5, 0.0])  # the surface pushes back 2 N
    law.force(np.eye(3), p_E, p_E, Z3, Z3, Z3, z_W_I=R_W_I[:, 2])
    np.testing.assert_allclose(law.obs_ff_W, [-1.8, 0.0, 0.0], atol=1e-12)  # normal only


def test_in_free_flight_the_observer_cancels_the_whole_external_force_only_off_the_ground(
    model, params
):
    """With the observer on, out of contact: ``airborne`` 1 cancels the estimate (bounded by
    ``observer_limit_n``), 0 (on the ground: its reaction is an external force) nothing; in
    contact with share 1 the normal follows the estimate and the tangent keeps what was
    cancelled when the contact began."""
    p = replace(params, position=replace(params.position, observer_rad_s=6.0,
                                         observer_fraction=1.0, observer_limit_n=2.0,
                                         friction_coeff=0.0, observer_tangent_fraction=0.0,
                                         contact_kp_extra_n_per_m=0.0))  # fmt: skip
    law = VehicleController(model, p).position
    p_E = _tip(model)
    law.obs_d_W = np.array([-1.2, 0.4, 0.3])  # the wind, say
    f_ground = law.force(np.eye(3), p_E, p_E, Z3, Z3, Z3, airborne=0.0)
    f_air = law.force(np.eye(3), p_E, p_E, Z3, Z3, Z3, airborne=1.0)
    np.testing.assert_allclose(f_ground - f_air, law.obs_d_W, atol=1e-12)
    law.obs_d_W = np.array([-3.0, 0.0, 0.0])  # bounded by the limit (2 N)
    f_big = law.force(np.eye(3), p_E, p_E, Z3, Z3, Z3, airborne=1.0)
    np.testing.assert_allclose(f_ground - f_big, [-2.0, 0.0, 0.0], atol=1e-12)
    # contact: at its start the (low-passed) estimate is latched; later the normal follows,
    # the tangent not
    z_I = np.array([1.0, 0.0, 0.0])
    law.obs_d_W = law.obs_d_lp_W = np.array([-1.2, 0.4, 0.3])
    law.contact_s = 0.0
    law.force(np.eye(3), p_E, p_E, Z3, Z3, Z3, z_W_I=z_I, airborne=1.0)
    np.testing.assert_allclose(law.obs_ff_W, [-1.2, 0.4, 0.3], atol=1e-12)
    law.contact_s = 10.0
    law.obs_d_W = np.array([-2.5, 0.9, 0.3])  # the surface pushes back, a gust along y
    law.force(np.eye(3), p_E, p_E, Z3, Z3, Z3, z_W_I=z_I, airborne=1.0)
    np.testing.assert_allclose(law.obs_ff_W, [-2.5, 0.4, 0.3], atol=1e-12)
    np.testing.assert_allclose(law.obs_ff_tip_W, [-1.3, 0.0, 0.0], atol=1e-12)


def test_in_contact_the_extra_normal_gain_acts_along_the_normal_only(model, params):
    """``contact_kp_extra_n_per_m`` adds ``k e_n z_I`` in contact, nothing out of contact."""
    kx = 40.0
    base = replace(params.position, observer_rad_s=0.0, contact_kp_extra_n_per_m=0.0)
    stiff = VehicleController(
        model, replace(params, position=replace(base, contact_kp_extra_n_per_m=kx))
    ).position
    plain = VehicleController(model, replace(params, position=base)).position
    p_E = _tip(model)
    e = np.array([0.004, -0.002, 0.001])
    z_I = np.array([0.6, 0.0, -0.8])
    for law in (stiff, plain):
        law.contact_s = 10.0
    f = [law.force(np.eye(3), p_E + e, p_E, Z3, Z3, Z3, z_W_I=z_I) for law in (stiff, plain)]
    np.testing.assert_allclose(f[0] - f[1], kx * float(e @ z_I) * z_I, atol=1e-12)
    free = [law.force(np.eye(3), p_E + e, p_E, Z3, Z3, Z3) for law in (stiff, plain)]
    np.testing.assert_allclose(free[0], free[1], atol=1e-12)
