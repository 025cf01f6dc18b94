"""The dynamic terms the controller and the planner use (pure numpy, quasi-static arm).

Sign convention, chosen for the controller law of ARCHITECTURE.md
(``f_R = R_W_R^T (g1 + M11 dv_R + ...)``, ``tau_R = g2 + M22 domega_R + ...``): ``g1`` and
``g2`` are the *compensation* of gravity, i.e. what the propellers must produce to hold the
robot still: ``g1_W = m_tot g z_W`` (N, in W) and ``g2_R`` the torque (N m, in R) that
cancels gravity's moment about the origin of R, which is the airframe CoM, not the CoM of the
whole robot (the arm moves that one).

Inertia: ``M11 = m_tot I`` for ``v_R`` in W and ``M22_R`` the inertia of the whole robot about
the origin of R, in R, for ``omega_R``. Links and tool are slender rods, servos a point mass.
"""

from __future__ import annotations

import numpy as np

from .arm import arm_transforms, com_points_R, ee_pose_R
from .robot_model import GRAVITY_M_S2, RobotModel
from .so3 import cross, hat

_Z = np.array([0.0, 0.0, 1.0])


def com_R(model: RobotModel, q_arm: np.ndarray) -> np.ndarray:
    """Position of the whole robot's CoM in R (m)."""
    m, p = com_points_R(model, q_arm)
    return m @ p / m.sum()


def gravity_force_W(model: RobotModel) -> np.ndarray:
    """``g1_W = m_tot g z_W`` (N, in W): the force that holds the whole robot's weight."""
    return model.total_mass_kg * GRAVITY_M_S2 * _Z


def gravity_terms(
    model: RobotModel, R_W_R: np.ndarray, q_arm: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(g1_W, g2_R)``: gravity compensation force in W (N) and torque in R (N m)."""
    R_W_R = np.asarray(R_W_R, dtype=float)
    g1_W = gravity_force_W(model)
    z_R = R_W_R.T @ _Z  # "up" seen from the body
    g2_R = model.total_mass_kg * GRAVITY_M_S2 * cross(com_R(model, q_arm), z_R)
    return g1_W, g2_R


def arm_gravity_torques(model: RobotModel, R_W_R: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
    """Torque (N m) gravity applies on each joint, about its axis; the servos hold ``-this``.

    With the nominal stiffness, ``this / k_joint`` is the static deflection the encoders
    cannot see.
    """
    m, p = com_points_R(model, q_arm)
    T_R_B, T_R_J1, _, _ = arm_transforms(model, q_arm)
    f_R = -GRAVITY_M_S2 * np.outer(m, np.asarray(R_W_R, dtype=float).T @ _Z)  # (5, 3)
    tau = np.zeros(2)
    for j, T in enumerate((T_R_B, T_R_J1)):
        distal = slice(2 + j, 5)  # link j+1 onwards, then the tool
        moment = cross(p[distal] - T[:3, 3], f_R[distal]).sum(axis=0)
        tau[j] = moment @ T[:3, 2]
    return tau


def inertia_blocks(model: RobotModel, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(M11, M22_R)``: translational (kg) and rotational (kg m^2, about O_R, in R) blocks."""
    m, p = com_points_R(model, q_arm)
    _, T_R_J1, T_R_J2, _ = arm_transforms(model, q_arm)
    M11 = model.total_mass_kg * np.eye(3)
    M22 = np.array(model.J_R_kg_m2, dtype=float)
    for k in range(1, 5):  # parallel-axis term of every point except the airframe (at O_R)
        S = hat(p[k])
        M22 += m[k] * (S.T @ S)
    rods = (
        (m[2], model.dh[0, 0], T_R_J1[:3, :3]),
        (m[3], model.dh[1, 0], T_R_J2[:3, :3]),
        (m[4], model.tool_length_m, T_R_J2[:3, :3]),
    )
    for mass, length, R in rods:  # slender rod along x of its frame, about its own CoM
        I_own = np.diag([0.0, 1.0, 1.0]) * mass * length**2 / 12.0
        M22 += R @ I_own @ R.T
    return M11, M22


def spatial_inertia(mass_kg: float, com_R: np.ndarray, I_R: np.ndarray) -> np.ndarray:
    """6x6 inertia of a rigid body about O_R, in R, for ``[a_O; domega]`` (``a_O`` the
    acceleration of O_R in R): ``[[m I, -m hat(c)], [m hat(c), I_R]]``, ``I_R`` about O_R."""
    C = hat(com_R)
    M6 = np.zeros((6, 6))
    M6[:3, :3] = mass_kg * np.eye(3)
    M6[:3, 3:] = -mass_kg * C
    M6[3:, :3] = mass_kg * C
    M6[3:, 3:] = I_R
    return M6


def static_wrench(
    model: RobotModel,
    R_W_R: np.ndarray,
    q_arm: np.ndarray,
    f_ext_W: np.ndarray | None = None,
) -> np.ndarray:
    """``[f_R; tau_R]`` (N, N m, in R) the propellers must produce to hold the robot still.

    ``f_ext_W`` is an external force on the probe tip (e.g. the pipe pushing back, N in W);
    the arm's joint torques are internal and do not appear.
    """
    R_W_R = np.asarray(R_W_R, dtype=float)
    g1_W, g2_R = gravity_terms(model, R_W_R, q_arm)
    f_R = R_W_R.T @ g1_W
    tau_R = g2_R
    if f_ext_W is not None:
        f_ext_R = R_W_R.T @ np.asarray(f_ext_W, dtype=float)
        p_R_E, _ = ee_pose_R(model, q_arm)
        f_R = f_R - f_ext_R
        tau_R = tau_R - cross(p_R_E, f_ext_R)
    return np.concatenate([f_R, tau_R])
