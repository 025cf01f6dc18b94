"""The elastic-arm terms: the planar link chain's mass matrix and gravity torques are the
point masses and rods of the model's dynamics; the servo side holds the sagging links."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.model import elastic
from flightstack.model.arm import arm_transforms, com_points_R
from flightstack.model.dynamics import arm_gravity_torques, inertia_blocks, spatial_inertia
from flightstack.model.planar import arm_plane
from flightstack.model.robot_model import GRAVITY_M_S2
from flightstack.model.so3 import cross, hat, rot_from_rpy

QS = [(0.0, 0.0), (1.2, 0.6), (-0.3, 2.2), (2.3, -2.3), (1.5708, 0.0)]


def _mass_matrix_of_bodies(model, q):
    """``sum_b m_b Jv_b^T Jv_b + Jw_b^T I_b Jw_b`` over link 1, link 2 and the tool (rods),
    with the Jacobians of their CoM from the model's frames: the general formula."""
    m, p = com_points_R(model, q)
    T_R_B, T_R_J1, T_R_J2, _ = arm_transforms(model, q)
    axes = [(T_R_B[:3, 2], T_R_B[:3, 3]), (T_R_J1[:3, 2], T_R_J1[:3, 3])]
    bodies = [  # (mass, CoM, joints that move it, rod length, rod axis)
        (m[2], p[2], 1, model.dh[0, 0], T_R_J1[:3, 0]),
        (m[3], p[3], 2, model.dh[1, 0], T_R_J2[:3, 0]),
        (m[4], p[4], 2, model.tool_length_m, T_R_J2[:3, 0]),
    ]
    M = np.zeros((2, 2))
    for mass, c, n, length, x in bodies:
        Jv = np.zeros((3, 2))
        Jw = np.zeros((3, 2))
        for i in range(n):
            z, o = axes[i]
            Jv[:, i] = cross(z, c - o)
            Jw[:, i] = z
        I_own = mass * length**2 / 12.0 * (np.eye(3) - np.outer(x, x))
        M += mass * Jv.T @ Jv + Jw.T @ I_own @ Jw
    return M


@pytest.mark.parametrize("q", QS)
def test_the_link_mass_matrix_is_the_bodies(model, q):
    links = elastic.planar_links(model, 0.04)
    M = np.array(links.mass_matrix(q[1]))
    np.testing.assert_allclose(M, _mass_matrix_of_bodies(model, np.array(q)), rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(M) > 0)


@pytest.mark.parametrize("q", QS)
def test_the_link_gravity_torques_are_the_models(model, q):
    links = elastic.planar_links(model, 0.04)
    ap = arm_plane(model)
    R_W_R = rot_from_rpy(np.array([0.2, -0.4, 0.9]))
    g_R = R_W_R.T @ np.array([0.0, 0.0, -GRAVITY_M_S2])
    tau = links.gravity_torques(float(g_R @ ap.x_B), float(g_R @ ap.y_B), *q)
    ref = arm_gravity_torques(model, R_W_R, np.array(q))
    np.testing.assert_allclose(tau, ref, rtol=1e-12, atol=1e-14)
    assert abs(ref).max() > 0.05  # not a trivially zero case


def test_the_damping_follows_the_ratio_and_the_stiffness(model):
    a, b = elastic.planar_links(model, 0.04), elastic.planar_links(model, 0.08)
    np.testing.assert_allclose(np.array(b.d) / np.array(a.d), 2.0, rtol=1e-15)
    assert a.k == tuple(model.k_joint_nm_per_rad)


def test_the_nominal_plant_takes_its_links_from_the_model(model):
    from flightstack.planning.nominal_plant import ELASTIC_DAMPING_RATIO, NominalPlant
    from flightstack.planning.pipe import Pipe

    pipe = Pipe.from_survey([1.8, 0.0, 1.2], 0.0, 0.1, 0.4, 0.5)
    plant = NominalPlant(model, pipe, 0.3, np.zeros(3), np.eye(3), np.array([0.5, 0.2]))
    links = elastic.planar_links(model, ELASTIC_DAMPING_RATIO)
    got = (plant.m1, plant.lc1, plant.I1, plant.M2, plant.lc2, plant.I2, *plant.k, *plant.d)
    assert got == (links.m1, links.lc1, links.I1, links.M2, links.lc2, links.I2, *links.k, *links.d)


def test_the_servo_side_holds_the_sagging_links(model):
    q_l = np.array([1.6, -0.3])
    tau = arm_gravity_torques(model, np.eye(3), q_l)
    q_m = elastic.motor_side_joints(model, q_l, tau)
    np.testing.assert_allclose(model.k_joint_nm_per_rad * (q_l - q_m), tau, rtol=1e-14)


@pytest.mark.parametrize("q", QS)
def test_the_spatial_inertia_is_the_sum_of_the_bodies(model, q):
    """``[[m I, -m hat(c)], [m hat(c), I_O]]``: the momentum of the point masses (and the rods'
    own spin) for a body twist ``[v_O; omega]``."""
    q = np.array(q)
    m, p = com_points_R(model, q)
    c = m @ p / m.sum()
    I_O = inertia_blocks(model, q)[1]
    M6 = spatial_inertia(model.total_mass_kg, c, I_O)
    rng = np.random.default_rng(3)
    for _ in range(5):
        v, w = rng.normal(size=3), rng.normal(size=3)
        vel = v + cross(w, p)  # velocity of every point mass
        lin = (m[:, None] * vel).sum(axis=0)
        np.testing.assert_allclose(M6[:3] @ np.concatenate([v, w]), lin, rtol=1e-12)
        ang = (m[:, None] * cross(p, vel)).sum(axis=0) + (
            I_O - (m * (p * p).sum(1)).sum() * np.eye(3) + (p.T * m) @ p
        ) @ w
        np.testing.assert_allclose(M6[3:] @ np.concatenate([v, w]), ang, rtol=1e-12)
    np.testing.assert_allclose(M6, M6.T, atol=0)
    np.testing.assert_allclose(M6[3:, :3], model.total_mass_kg * hat(c), atol=0)
