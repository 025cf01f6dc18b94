"""The probe-tilt correction (control/probe_tilt.py): its error's geometry and sign on the
model's arm, the integral's bounds, hold and release, and the loop it closes (pure, and
through the arm task on an in-memory bus)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightstack.control.probe_tilt import (
    ProbeTiltCorrection,
    TiltParams,
    pipe_inward_normal,
    tilt_error_rad,
)
from flightstack.core.bus import InMemoryBus
from flightstack.core.clock import SimClock
from flightstack.core.executive import Executive, Task, TaskTiming
from flightstack.core.msgs import ArmCmd, ArmState, EePose, Reference, State
from flightstack.model.arm import arm_transforms, ee_pose_R, motor_pos_from_joint
from flightstack.model.quat_floats import qrot as rotate
from flightstack.model.quat_floats import qz_axis as quat_z_axis
from flightstack.model.so3 import exp_so3, quat_to_rot, rot_to_quat
from flightstack.tasks.arm_control import ArmControlTask

P = TiltParams(ki_per_s=0.3, rate_max_rad_s=0.02, limit_rad=0.15)
Y = np.array([0.0, 1.0, 0.0])


def test_the_error_is_the_signed_angle_about_the_axis_whatever_lies_along_it():
    n = np.array([1.0, 0.0, 0.0])
    for theta in (-0.3, -0.05, 0.0, 0.07, 0.4):
        z_E = exp_so3(-theta * Y) @ n  # the probe turned by -theta about y: n is +theta away
        assert tilt_error_rad(z_E, n, Y) == pytest.approx(theta, abs=1e-12)
        # a tilt out of the arm's plane (toward the axis) is not the joints' to remove
        z_out = (z_E + 0.3 * Y) / np.linalg.norm(z_E + 0.3 * Y)
        assert tilt_error_rad(z_out, n, Y) == pytest.approx(theta, abs=1e-12)
    assert tilt_error_rad(Y, n, Y) == 0.0  # the probe along the axis: no in-plane angle


def test_the_inward_normal_points_from_the_tip_to_the_axis():
    axis = np.array([0.6, 0.8, 0.0])
    center = np.array([1.0, 2.0, 1.5])
    radial = np.array([0.0, 0.0, 1.0])  # normal to the axis
    for s in (-0.3, 0.0, 0.4):
        p = center + s * axis + 0.2 * radial
        np.testing.assert_allclose(pipe_inward_normal(center, axis, p), -radial, atol=1e-12)
    assert pipe_inward_normal(center, axis, center + 0.1 * axis) is None


def test_the_quaternion_helpers_agree_with_so3():
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        R = quat_to_rot(q)
        np.testing.assert_allclose(rotate(q.tolist(), v.tolist()), R @ v, atol=1e-12)
        np.testing.assert_allclose(quat_z_axis(q.tolist()), R[:, 2], atol=1e-12)


@pytest.mark.parametrize("q_arm", [(0.4, 0.2), (1.2, -0.9), (0.0, 1.5)])
def test_a_positive_correction_of_joint_2_turns_the_probe_toward_a_positive_error(model, q_arm):
    """The sign the law relies on, on the model's arm: correcting joint 2 by c turns z_E by c
    about z of the arm's base (every joint's axis), so the error to the old axis is -c."""
    a = model.T_R_B[:3, 2]
    q = np.array(q_arm)
    z0 = ee_pose_R(model, q)[1][:, 2]
    for c in (-0.1, 0.03, 0.12):
        z1 = ee_pose_R(model, q + np.array([0.0, c]))[1][:, 2]
        assert tilt_error_rad(z1, z0, a) == pytest.approx(-c, abs=1e-12)
        # joint 1 turns it the same way (planar arm): the axis does not depend on q
        z2 = ee_pose_R(model, q + np.array([c, 0.0]))[1][:, 2]
        assert tilt_error_rad(z2, z0, a) == pytest.approx(-c, abs=1e-12)


def _fly(e0, seconds, dt=0.01, tau=0.25, delay_steps=5, params=P, contact=lambda t: True):
    """The loop on a toy plant: the probe's tilt is e0 less the servo's (first-order, tau)
    response to c, measured delay_steps cycles late."""
    law = ProbeTiltCorrection(params)
    turned, seen = 0.0, [e0] * (delay_steps + 1)
    cs, es, rates = [], [], []
    for k in range(round(seconds / dt)):
        t = k * dt
        c = law.step(dt, contact(t), seen[0])
        turned += dt / tau * (c - turned)
        seen = [*seen[1:], e0 - turned]
        cs.append(c), es.append(e0 - turned), rates.append(law.rate_rad_s)
    return np.array(cs), np.array(es), np.array(rates), law


@pytest.mark.parametrize("e0_deg", [-6.0, -2.0, 1.0, 4.5])
def test_the_loop_removes_a_constant_tilt_without_overshoot(e0_deg):
    e0 = math.radians(e0_deg)
    c, e, rate, _ = _fly(e0, 30.0)
    assert abs(e[-1]) < math.radians(0.05)
    assert np.all(np.abs(rate) <= P.rate_max_rad_s + 1e-12)
    # an integrator well below the servo's and the measurement's lags: monotonic, no overshoot
    assert np.all(np.diff(c) * np.sign(e0) >= -1e-12)
    assert np.all(c * np.sign(e0) <= abs(e0) * 1.001)


def test_the_correction_is_bounded_and_held_without_a_measurement():
    c, _, _, law = _fly(math.radians(15.0), 30.0)
    assert c.max() == pytest.approx(P.limit_rad)
    before = law.c_rad
    assert law.step(0.01, True, None) == before  # no fresh measurement: held
    assert law.step(0.01, True, math.nan) == before
    assert math.isnan(law.e_rad)


def test_out_of_contact_it_returns_to_zero_at_its_rate_limit():
    # in contact for 5 s, then out of it: back to zero at rate_max, no step, then exactly zero
    c, _, rate, law = _fly(math.radians(4.0), 15.0, contact=lambda t: t < 5.0)
    k5 = 500
    assert c[k5 - 1] > 0.05
    assert np.all(np.abs(np.diff(c)) <= P.rate_max_rad_s * 0.01 + 1e-12)
    assert np.all(rate[k5:] <= 0.0)
    assert c[-1] == 0.0 and law.c_rad == 0.0


def test_at_a_joint_limit_it_only_unwinds():
    law = ProbeTiltCorrection(P)
    for _ in range(100):
        law.step(0.01, True, 0.05)
    c = law.c_rad
    assert law.step(0.01, True, 0.05, blocked=1) == c  # would grow into the limit
    assert law.step(0.01, True, -0.05, blocked=1) < c  # unwinds


def test_off_it_never_corrects():
    law = ProbeTiltCorrection(TiltParams(0.0, 0.02, 0.15))
    for _ in range(100):
        assert law.step(0.01, True, 0.1) == 0.0


# ---- through the arm task ------------------------------------------------------------------

Q_ARM = np.array([0.6, 0.3])
SAG = -0.07  # rad: the true arm sags 4 deg more than the plan compensated, about the axis


class SoftArm(Task):
    """A level vehicle in contact; the servos follow arm/cmd exactly, the probe sags SAG more
    than the plan's kinematics say (as an arm softer than the robot file), and ``ee`` shows
    the probe as it is. The reference's normal is the plan's probe axis (perpendicular)."""

    inputs = ("arm/cmd",)
    outputs = ("state", "ee", "arm/state", "ref")

    def __init__(self, model, in_contact=True, pipe=None):
        super().__init__(TaskTiming(rate_hz=1000, budget_us=5000.0, order=0), "soft_arm")
        self.model = model
        self.q_motor = motor_pos_from_joint(model, Q_ARM)
        self.in_contact = in_contact
        a = model.T_R_B[:3, 2]
        self.sag = exp_so3(SAG * a)
        R_R_E = ee_pose_R(model, Q_ARM)[1]
        self.q_W_I = rot_to_quat(R_R_E)  # z_I: the planned probe axis
        self.tilt: list[float] = []
        self.pipe = pipe  # (center, axis): the tilt is judged on its normal at the tip

    def setup(self, bus):
        self.pub = {t: bus.publisher(t) for t in self.outputs}
        self.cmd = bus.latest("arm/cmd", ArmCmd)

    def step(self, t):
        cmd = self.cmd.get()
        if cmd is not None:
            self.q_motor = self.q_motor + 0.001 * cmd.v_motor
        q = self.model.J_AM @ self.q_motor
        p_W_E, R_W_E = ee_pose_R(self.model, q)
        R_W_E = self.sag @ R_W_E
        ident = np.array([1.0, 0.0, 0.0, 0.0])
        self.pub["state"].publish(State(t, t, q_W_R=ident, healthy=True))
        self.pub["ee"].publish(
            EePose(t, t, p_W_E=p_W_E, q_W_E=rot_to_quat(R_W_E), mocap_age_s=0.005)
        )
        self.pub["arm/state"].publish(ArmState(t, t, q_motor=self.q_motor, ok=True))
        self.pub["ref"].publish(
            Reference(t, t, q_W_R=ident, q_arm=Q_ARM, q_W_I=self.q_W_I, in_contact=self.in_contact)
        )
        z_I = quat_to_rot(self.q_W_I)[:, 2]
        if self.pipe is not None:
            z_I = np.array(pipe_inward_normal(*self.pipe, p_W_E))
        self.tilt.append(math.degrees(math.acos(min(1.0, float(R_W_E[:, 2] @ z_I)))))


def _run_task(model, cfg, seconds, in_contact=True, pipe=None):
    plant = SoftArm(model, in_contact, None if pipe is None else (pipe.center_W_m, pipe.axis))
    arm = ArmControlTask(TaskTiming(rate_hz=100, budget_us=5000.0, order=3), model, cfg, pipe=pipe)
    ex = Executive(InMemoryBus(), SimClock(), [plant, arm], base_hz=1000)
    ex.run(max_ticks=round(seconds * 1000))
    return plant, arm


def test_the_arm_task_turns_a_sagging_probe_back_to_the_normal_in_contact(model, cfg):
    assert cfg.arm.tilt_ki_per_s > 0.0  # the shipped config has the loop on
    plant, arm = _run_task(model, cfg, 25.0)
    assert plant.tilt[0] == pytest.approx(math.degrees(-SAG), abs=1e-6)
    assert plant.tilt[-1] < 0.1  # deg
    assert arm.tilt.c_rad == pytest.approx(-SAG, abs=2e-3)
    # joint 2 only: motor 1 stays where the plan put it (the belt: motor 2 = q1 + q2)
    assert plant.q_motor[0] == pytest.approx(motor_pos_from_joint(model, Q_ARM)[0], abs=1e-4)


def test_the_arm_task_flies_the_plan_as_it_is_out_of_contact(model, cfg):
    plant, arm = _run_task(model, cfg, 5.0, in_contact=False)
    assert arm.tilt.c_rad == 0.0
    np.testing.assert_allclose(plant.q_motor, motor_pos_from_joint(model, Q_ARM), atol=1e-9)


def test_while_the_plan_moves_the_joints_it_is_held():
    law = ProbeTiltCorrection(TiltParams(0.3, 0.02, 0.15, still_rad_s=0.01))
    for _ in range(100):
        law.step(0.01, True, 0.05)
    c = law.c_rad
    assert law.step(0.01, True, 0.05, joint_rate_rad_s=0.2) == c  # a transition: held
    assert law.step(0.01, True, 0.05, joint_rate_rad_s=0.005) > c  # a pass: integrating


class _Pipe:
    """A survey as the mission file gives it (centre, axis yaw and pitch), plus its axis."""

    def __init__(self, center, yaw, pitch):
        self.center_W_m, self.axis_yaw_rad, self.axis_pitch_rad = center, yaw, pitch
        self.axis = np.array(
            [math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), -math.sin(pitch)]
        )


def test_with_the_pipe_it_holds_the_normal_where_the_tip_is(model, cfg):
    """The tip 3 deg around the pipe from its plan: the normal there is turned by 3 deg about
    the joint axis, and the probe must end perpendicular to it, not to the plan's normal."""
    a = model.T_R_B[:3, 2]  # the joint axis in W (the vehicle level): the pipe's axis
    p_E, R_R_E = ee_pose_R(model, Q_ARM)
    off = math.radians(3.0)
    n = exp_so3(off * a) @ R_R_E[:, 2]  # the normal at the tip
    r = 0.2
    yaw = math.atan2(a[1], a[0])
    pipe = _Pipe(p_E + r * n, yaw, -math.asin(a[2]))
    np.testing.assert_allclose(pipe.axis, a, atol=1e-12)
    plant, arm = _run_task(model, cfg, 40.0, pipe=pipe)
    assert plant.tilt[0] == pytest.approx(math.degrees(off - SAG), abs=0.01)
    assert plant.tilt[-1] < 0.1  # deg, to the normal at the tip's final place
    # no friction holds this tip: turning the probe by c about the elbow moves it by l c
    # around the pipe, whose normal there turns by l c / r the other way, so the loop's gain
    # is 1 + l / r and the correction settles at (off - SAG) / (1 + l / r)
    l = float(np.linalg.norm(p_E - arm_transforms(model, Q_ARM)[1][:3, 3]))  # elbow: J1
    assert arm.tilt.c_rad == pytest.approx((off - SAG) / (1.0 + l / r), rel=0.05)
