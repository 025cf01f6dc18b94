"""The batched planar kinematics and statics equal the model's reference functions."""

from __future__ import annotations

import numpy as np

from flightstack.model import planar as K
from flightstack.model.arm import ee_pose_R
from flightstack.model.dynamics import arm_gravity_torques, com_R, inertia_blocks, static_wrench
from flightstack.model.elastic import motor_side_joints
from flightstack.model.so3 import rot_from_rpy


def test_batched_terms_equal_the_models(model):
    ap = K.arm_plane(model)
    rng = np.random.default_rng(7)
    q = rng.uniform(-2.0, 2.0, (20, 2))
    R = rot_from_rpy(rng.uniform(-0.3, 0.3, (20, 3)))
    f = rng.normal(size=(20, 3))
    tip = K.arm_points_R(ap, q)["tip"]
    w = K.static_wrench_batch(model, ap, R, q, f)
    tau = K.arm_gravity_torque(ap, R, q)
    I = K.inertia_R(model, ap, q)
    for i in range(20):
        assert np.allclose(tip[i], ee_pose_R(model, q[i])[0], atol=1e-12)
        assert np.allclose(K.com_R(ap, q[i]), com_R(model, q[i]), atol=1e-12)
        assert np.allclose(w[i], static_wrench(model, R[i], q[i], f[i]), atol=1e-10)
        assert np.allclose(tau[i], arm_gravity_torques(model, R[i], q[i]), atol=1e-12)
        assert np.allclose(I[i], inertia_blocks(model, q[i])[1], atol=1e-12)


def test_servo_side_holds_the_sagging_arm(model):
    """q_m = q_l - tau/k: with the servos there, the elastic joints settle at q_l."""
    ap = K.arm_plane(model)
    q_l = np.array([1.6, -0.3])  # arm stretched forward: the largest sag
    tau = K.arm_gravity_torque(ap, np.eye(3), q_l)
    q_m = motor_side_joints(model, q_l, tau)
    assert np.allclose(model.k_joint_nm_per_rad * (q_l - q_m), tau)
    sag_deg = np.degrees(q_l - q_m)
    assert sag_deg[0] < -2.0 and sag_deg[1] < -3.0  # several degrees: worth compensating
