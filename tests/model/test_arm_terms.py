"""The cached arm terms are the model's, computed in one pass."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.model.arm import arm_jacobian_R, ee_pose_R
from flightstack.model.arm_terms import (
    Q_TOL_RAD,
    ArmTermsCache,
    arm_mass_terms_batch,
    arm_terms,
)
from flightstack.model.dynamics import com_R, gravity_terms, inertia_blocks
from flightstack.model.so3 import rot_from_rpy


@pytest.mark.parametrize("q", [(0.0, 0.0), (1.2, 0.6), (-0.3, 2.2), (2.3, -2.3)])
def test_terms_equal_the_model_functions(model, q):
    q = np.array(q)
    t = arm_terms(model, q)
    np.testing.assert_allclose(t.com_R_m, com_R(model, q), atol=1e-14)
    np.testing.assert_allclose(t.M22_R, inertia_blocks(model, q)[1], atol=1e-14)
    p, R = ee_pose_R(model, q)
    np.testing.assert_allclose(t.p_R_E, p, atol=1e-14)
    np.testing.assert_allclose(t.R_R_E, R, atol=1e-14)
    np.testing.assert_allclose(t.J_A_R, arm_jacobian_R(model, q), atol=1e-14)
    R_W_R = rot_from_rpy(np.array([0.3, -0.2, 1.1]))
    np.testing.assert_allclose(t.g2_R(R_W_R), gravity_terms(model, R_W_R, q)[1], atol=1e-13)


def test_cache_recomputes_only_when_the_arm_moved(model):
    c = ArmTermsCache(model)
    q = np.array([0.5, 0.5])
    c.get(q)
    n = c.recomputed
    c.get(q + 0.5 * Q_TOL_RAD)
    assert c.recomputed == n
    c.get(q + 2.0 * Q_TOL_RAD)
    assert c.recomputed == n + 1


def test_the_batched_mass_terms_equal_the_terms_of_each_configuration(model):
    rng = np.random.default_rng(3)
    q = rng.uniform(model.q_min_rad, model.q_max_rad, size=(50, 2))
    com, M22 = arm_mass_terms_batch(model, q)
    for i in range(len(q)):
        t = arm_terms(model, q[i])
        np.testing.assert_allclose(com[i], t.com_R_m, rtol=0, atol=1e-14)
        np.testing.assert_allclose(M22[i], t.M22_R, rtol=0, atol=1e-14)


def test_the_rigid_tip_is_the_whole_body_kinematics(model):
    from flightstack.model.arm import ee_jacobian_W, ee_pose_W
    from flightstack.model.arm_terms import kinematic_ee

    rng = np.random.default_rng(4)
    for _ in range(10):
        q, dq = rng.uniform(-2, 2, 2), rng.normal(size=2)
        R = rot_from_rpy(rng.uniform(-0.5, 0.5, 3))
        p, v, w = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        p_E, v_E = kinematic_ee(arm_terms(model, q), p, R, v, w, dq)
        np.testing.assert_allclose(p_E, ee_pose_W(model, p, R, q)[0], atol=1e-14)
        twist = ee_jacobian_W(model, R, q) @ np.concatenate([v, w, dq])
        np.testing.assert_allclose(v_E, twist[:3], atol=1e-13)
