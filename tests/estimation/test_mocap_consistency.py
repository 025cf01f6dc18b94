"""The end-effector MoCap judge: an elastic arm on a moving vehicle, seen by MoCap with the
noise it really has, is never judged inconsistent; an ee body turned to noise is, within a few
frames; the vehicle's own noise is not blamed on the ee body."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightstack.config.robot import load_robot
from flightstack.config.stack import load_stack
from flightstack.estimation.mocap_consistency import BodyPose, EeMocapJudge, _TipPosition
from flightstack.model import arm
from flightstack.model.robot_model import build_model
from flightstack.model.so3 import quat_exp, quat_mul, rot_to_quat
from flightstack.tasks.mocap_link import ee_judge_limits

from .runner import ROOT
from .synth import DT_S, trajectory

# Table II at 4.5 N (the most the arm is loaded): 4.3 and 8.6 deg at the joints
DEFLECTION_RAD = np.radians([4.3, 8.6])
ARM_HZ = 100.0


@pytest.fixture(scope="module")
def model():
    return build_model(load_robot(ROOT / "config" / "robot" / "othex.yaml"))


@pytest.fixture(scope="module")
def limits():
    return ee_judge_limits(load_stack(ROOT / "config/stack.yaml").links.mocap.ee_check, ARM_HZ)


@pytest.fixture(scope="module")
def flight(model):
    """A 20 s inspection-like flight (the synthetic vehicle motion) with the arm moving at
    its reference rates and deflecting between none and Table II's largest."""
    truth = trajectory(20.0)
    t = truth.t_s
    w1, w2 = 2 * np.pi * 0.25, 2 * np.pi * 0.3
    q_nom = np.stack([0.8 + 0.3 * np.sin(w1 * t), -0.5 + 0.25 * np.sin(w2 * t)], axis=1)
    dq_nom = np.stack([0.3 * w1 * np.cos(w1 * t), 0.25 * w2 * np.cos(w2 * t)], axis=1)
    load = 0.5 * (1.0 + np.sin(2 * np.pi * 0.2 * t))  # 0..1, a contact force coming and going
    q_true = q_nom + DEFLECTION_RAD * load[:, None]
    n = t.size
    p_E, q_E = np.zeros((n, 3)), np.zeros((n, 4))
    for k in range(n):
        p_E[k], R_W_E = arm.ee_pose_W(model, truth.p_W[k], truth.R_W_R[k], q_true[k])
        q_E[k] = rot_to_quat(R_W_E)
    q_motor = arm.motor_pos_from_joint(model, q_nom)
    v_motor = arm.motor_vel_from_joint(model, dq_nom)
    return truth, p_E, q_E, q_motor, v_motor


def fly(model, limits, flight, rate_hz, std_m, std_rad, seed, ee_fault=None, vehicle_fault=None):
    """Feeds the judge as the MoCap link does: the arm at ARM_HZ (what the servos read), the
    frames at ``rate_hz``, the vehicle's body before the ee's. ``*_fault(k, p, q, rng)`` turns
    a frame's pose into the faulty one. Returns the judge and its verdict per ee frame."""
    truth, p_E, q_E, q_motor, v_motor = flight
    rng = np.random.default_rng(seed)
    judge = EeMocapJudge(model, limits)
    n = truth.t_s.size
    arm_every = round(1.0 / (ARM_HZ * DT_S))
    frame_every = 1.0 / (rate_hz * DT_S)
    next_frame = 0.0
    verdicts = []
    for k in range(n):
        t = truth.t_s[k]
        if k % arm_every == 0:
            judge.arm(t, q_motor[k], v_motor[k])
        if k < next_frame:
            continue
        next_frame += frame_every

        def noisy(p, q):
            return p + std_m * rng.standard_normal(3), quat_mul(
                q, quat_exp(std_rad * rng.standard_normal(3))
            )

        pv, qv = noisy(truth.p_W[k], truth.q_W_R[k])
        pe, qe = noisy(p_E[k], q_E[k])
        if vehicle_fault is not None:
            pv, qv = vehicle_fault(t, pv, qv, rng)
        if ee_fault is not None:
            pe, qe = ee_fault(t, pe, qe, rng)
        judge.vehicle(BodyPose(t, pv, qv))
        verdicts.append((t, judge.ee(BodyPose(t, pe, qe))))
    return judge, verdicts


def noise_from(t0, std_m=0.3, std_rad=2.0):
    """The simulator's ``noisy`` fault at the fault matrix's magnitude (1000 x 0.3 mm, 2 mrad)."""

    def fault(t, p, q, rng):
        if t < t0:
            return p, q
        return p + std_m * rng.standard_normal(3), quat_mul(
            q, quat_exp(std_rad * rng.standard_normal(3))
        )

    return fault


@pytest.mark.parametrize("rate_hz", [100.0, 30.0])
@pytest.mark.parametrize(
    "std_m, std_rad", [(0.0003, 0.002), (0.01, np.radians(2.0))], ids=["nominal", "degraded"]
)
@pytest.mark.parametrize("seed", [1, 2])
def test_an_elastic_arm_seen_by_real_mocap_noise_is_consistent(
    model, limits, flight, rate_hz, std_m, std_rad, seed
):
    judge, verdicts = fly(model, limits, flight, rate_hz, std_m, std_rad, seed)
    assert not any(v for _, v in verdicts)
    assert judge.implausible == 0
    # the consistency test did run, on offsets up to Table II's (not skipped throughout)
    assert math.isfinite(judge.last_offset_m)


def test_the_offsets_judged_include_table_two_deflection(model, limits, flight):
    # what the consistency test measures is the deflection: several cm, below the limit
    truth, p_E, _q_E, q_motor, _v_motor = flight
    offsets = []
    for k in range(0, truth.t_s.size, 50):
        p_R_E, _ = arm.ee_pose_R(model, model.J_AM @ q_motor[k])
        y = truth.R_W_R[k].T @ (p_E[k] - truth.p_W[k]) - p_R_E
        offsets.append(np.linalg.norm(y))
    assert 0.08 < max(offsets) < limits.offset_max_m


@pytest.mark.parametrize("rate_hz", [100.0, 30.0])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_an_ee_body_turned_to_noise_is_inconsistent_within_the_window(
    model, limits, flight, rate_hz, seed
):
    t0 = 5.0
    _judge, verdicts = fly(model, limits, flight, rate_hz, 0.0003, 0.002, seed, noise_from(t0))
    before = [v for t, v in verdicts if t < t0]
    after = [(t, v) for t, v in verdicts if t >= t0]
    assert not any(before)
    first = next(t for t, v in after if v)
    # half the window: 5 frames
    assert first - t0 <= (limits.window // 2) / rate_hz + 1e-9
    assert all(v for t, v in after if t >= first)  # and stays so while the noise lasts


def test_the_noise_gone_the_body_is_consistent_again(model, limits, flight):
    def burst(t, p, q, rng):
        return noise_from(5.0)(t, p, q, rng) if t < 6.0 else (p, q)

    _, verdicts = fly(model, limits, flight, 100.0, 0.0003, 0.002, 4, burst)
    during = [v for t, v in verdicts if 5.1 <= t < 6.0]
    late = [v for t, v in verdicts if t >= 6.0 + (limits.window + 1) / 100.0]
    assert all(during) and not any(late)


def test_the_vehicle_bodys_noise_is_not_blamed_on_the_ee_body(model, limits, flight):
    _judge, verdicts = fly(
        model, limits, flight, 100.0, 0.0003, 0.002, 5, vehicle_fault=noise_from(5.0)
    )
    assert not any(v for _, v in verdicts)


def test_an_ee_body_offset_from_the_arm_is_inconsistent(model, limits, flight):
    # a steady pose 0.3 m off (another body's markers, a wrong streaming id): no step
    # betrays it, the kinematics do
    def offset(t, p, q, rng):
        return (p + np.array([0.0, 0.3, 0.0]), q) if t >= 5.0 else (p, q)

    judge, verdicts = fly(model, limits, flight, 100.0, 0.0003, 0.002, 6, offset)
    assert judge.last_offset_m > limits.offset_max_m
    assert all(v for t, v in verdicts if t >= 5.1)


def test_without_the_joints_the_offset_is_not_judged(model, limits, flight):
    # the arm state lost (a servo fault): the kinematics cannot blame the ee body
    judge = EeMocapJudge(model, limits)
    truth, p_E, q_E, q_motor, v_motor = flight
    judge.arm(0.0, q_motor[0], v_motor[0])
    judge.arm_lost()
    far = p_E[0] + np.array([0.0, 0.5, 0.0])
    for i in range(20):
        t = i * 0.01
        judge.vehicle(BodyPose(t, truth.p_W[0], truth.q_W_R[0]))
        assert not judge.ee(BodyPose(t, far, q_E[0]))


def test_the_float_kinematics_are_the_models(model):
    tip = _TipPosition(model)
    rng = np.random.default_rng(7)
    for _ in range(50):
        q_motor = rng.uniform(-2.5, 2.5, 2)
        p_R_E, _ = arm.ee_pose_R(model, model.J_AM @ q_motor)
        assert np.allclose(tip(q_motor), p_R_E, atol=1e-12)
