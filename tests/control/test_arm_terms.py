"""The cached arm terms are the model's, computed in one pass."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.control.arm_terms import (
    Q_TOL_RAD,
    ArmTermsCache,
    arm_mass_terms_batch,
    arm_terms,
)
from flightstack.model.arm import arm_jacobian_R, ee_pose_R
from flightstack.model.dynamics import com_R, gravity_terms, inertia_blocks
from flightstack.model.so3 import rot_from_rpy
from flightstack.reference.trajectory import FIELDS, Trajectory

TRAJ_FIELDS = (*(n for n, _ in FIELDS), "in_contact", "segment")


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


def test_the_trajectory_check_finds_what_the_knot_by_knot_rules_find(model, cfg):
    """The batched check against its rules applied knot by knot: limits and input margin."""
    from flightstack.model.feasibility import input_margin
    from flightstack.model.robot_model import GRAVITY_M_S2
    from flightstack.model.so3 import quat_exp, quat_to_rot
    from flightstack.reference import generators as gen
    from flightstack.reference.check import check_trajectory

    lim = gen.MotionLimits.from_config(cfg.reference)
    a = gen.Waypoint.of([0, 0, 1], q_arm=[0.3, 0.3])
    b = gen.Waypoint.of([0.6, 0.2, 1.3], quat_exp(np.array([0.1, 0.2, 0.6])), [1.0, 0.5])
    tr = gen.goto(model, a, b, lim, 50.0, 1)
    m = model.total_mass_kg
    worst = np.inf
    for i in range(tr.n):
        t = arm_terms(model, tr.q_arm[i])
        R = quat_to_rot(tr.q_W_R[i])
        f = R.T @ (m * GRAVITY_M_S2 * np.array([0.0, 0.0, 1.0]) + m * tr.a_W_R[i])
        tau = t.g2_R(R) + t.M22_R @ tr.domega_R[i]
        worst = min(worst, float(input_margin(model, np.concatenate([f, tau]))))
    assert check_trajectory(model, tr, margin=worst - 1e-9) == []
    assert "input margin" in check_trajectory(model, tr, margin=worst + 1e-9)[0]
    q = tr.q_arm.copy()
    q[7, 1] = model.q_max_rad[1] + 0.01
    bad = Trajectory(**{**{n: getattr(tr, n) for n in ("t_s", *TRAJ_FIELDS)}, "q_arm": q})
    assert check_trajectory(model, bad)[0].startswith("knot 7 ")
