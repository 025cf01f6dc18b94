"""Kinematics of the planar 2-DoF arm and its end-effector (pure numpy).

Frames chain by name: ``T_R_B`` (arm base in the vehicle frame, from the config), then
standard DH ``T_B_J1``, ``T_J1_J2`` (J_i sits at the end of link i, z_Ji is the axis of joint
i + 1), then the rigid tool ``T_J2_E``: E at the probe tip, ``z_E = x_J2`` along the probe and
pointing out of it, ``x_E = y_J2``, ``y_E = z_J2``. The nominal model treats holder and probe as
rigid at the spring preload (the plant adds the spring and the joint elasticity).

Velocities: ``q_arm``/``v_arm`` are joint angles/rates; ``q_motor``/``v_motor`` the servo
shafts'. ``v_arm = J_AM @ v_motor`` (joint 2 is driven by a belt); the same linear map holds
for positions measured from the zero-joint configuration.
"""

from __future__ import annotations

import numpy as np

from .robot_model import RobotModel
from .so3 import cross, hat

# E from J2: z_E = x_J2, x_E = y_J2, y_E = z_J2 (a cyclic permutation, so a proper rotation).
R_J2_E = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
R_J2_E.flags.writeable = False


def dh_transform(a_m: float, alpha_rad: float, d_m: float, theta_rad: float) -> np.ndarray:
    """Standard DH step ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` as a 4x4 homogeneous transform."""
    ct, st = np.cos(theta_rad), np.sin(theta_rad)
    ca, sa = np.cos(alpha_rad), np.sin(alpha_rad)
    return np.array(
        [
            [ct, -st * ca, st * sa, a_m * ct],
            [st, ct * ca, -ct * sa, a_m * st],
            [0.0, sa, ca, d_m],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def arm_transforms(model: RobotModel, q_arm: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(T_R_B, T_R_J1, T_R_J2, T_R_E)``, the chain of frames in R at joint angles q_arm."""
    q = np.asarray(q_arm, dtype=float)
    T = [model.T_R_B]
    for i in range(2):
        a, alpha, d, off = model.dh[i]
        T.append(T[-1] @ dh_transform(a, alpha, d, q[i] + off))
    T_J2_E = np.eye(4)
    T_J2_E[:3, :3] = R_J2_E
    T_J2_E[0, 3] = model.tool_length_m
    T.append(T[-1] @ T_J2_E)
    return tuple(T)


def arm_transforms_batch(model: RobotModel, q_arm: np.ndarray) -> tuple[np.ndarray, ...]:
    """:func:`arm_transforms` of ``N`` configurations at once: ``q_arm`` (N, 2) -> four
    (N, 4, 4) stacks (the trajectory check runs it on every knot of a plan)."""
    q = np.asarray(q_arm, dtype=float).reshape(-1, 2)
    n = q.shape[0]
    T = [np.broadcast_to(model.T_R_B, (n, 4, 4))]
    for i in range(2):
        a, alpha, d, off = model.dh[i]
        th = q[:, i] + off
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(alpha), np.sin(alpha)
        A = np.zeros((n, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, a * ct
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, a * st
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, d
        A[:, 3, 3] = 1.0
        T.append(T[-1] @ A)
    T_J2_E = np.eye(4)
    T_J2_E[:3, :3] = R_J2_E
    T_J2_E[0, 3] = model.tool_length_m
    T.append(T[-1] @ T_J2_E)
    return tuple(T)


def ee_pose_R(model: RobotModel, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p_R_E, R_R_E)``: the probe tip pose in the vehicle frame."""
    T_R_E = arm_transforms(model, q_arm)[-1]
    return T_R_E[:3, 3].copy(), T_R_E[:3, :3].copy()


def ee_pose_W(
    model: RobotModel, p_W_R: np.ndarray, R_W_R: np.ndarray, q_arm: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(p_W_E, R_W_E)`` from the vehicle pose in W and the joint angles."""
    p_R_E, R_R_E = ee_pose_R(model, q_arm)
    R_W_R = np.asarray(R_W_R, dtype=float)
    return np.asarray(p_W_R, dtype=float) + R_W_R @ p_R_E, R_W_R @ R_R_E


def arm_jacobian_R(model: RobotModel, q_arm: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6x2) of E relative to R, in R: ``[v_E; omega_E] = J @ v_arm``."""
    return _jacobian_from_transforms(arm_transforms(model, q_arm))


def _jacobian_from_transforms(T: tuple[np.ndarray, ...]) -> np.ndarray:
    T_R_B, T_R_J1, _, T_R_E = T
    p_E = T_R_E[:3, 3]
    J = np.zeros((6, 2))
    for i, Ti in enumerate((T_R_B, T_R_J1)):  # joint i + 1 turns about z of the frame before it
        z = Ti[:3, 2]
        J[:3, i] = cross(z, p_E - Ti[:3, 3])
        J[3:, i] = z
    return J


def ee_jacobian_W(model: RobotModel, R_W_R: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
    """Whole-body Jacobian (6x8) of E in W.

    ``[v_W_E; omega_W_E] = J @ [v_W_R; omega_R; v_arm]`` with the vehicle's linear velocity in
    W and its angular velocity in R (the controller's state variables).
    """
    R_W_R = np.asarray(R_W_R, dtype=float)
    T = arm_transforms(model, q_arm)
    p_R_E = T[-1][:3, 3]
    J_A = _jacobian_from_transforms(T)
    J = np.zeros((6, 8))
    J[:3, :3] = np.eye(3)
    J[:3, 3:6] = -R_W_R @ hat(p_R_E)  # omega x p = -hat(p) omega
    J[3:, 3:6] = R_W_R
    J[:3, 6:] = R_W_R @ J_A[:3]
    J[3:, 6:] = R_W_R @ J_A[3:]
    return J


def com_points_R(model: RobotModel, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(m_kg (5,), p_R_c (5, 3))``: the point masses of the nominal model, in R.

    Order: airframe (at the origin of R by definition), servos at the arm base, link 1,
    link 2, tool (holder + probe, at mid length).
    """
    T_R_B, T_R_J1, T_R_J2, T_R_E = arm_transforms(model, q_arm)
    r1, r2 = model.link_com_ratio
    p = np.array(
        [
            np.zeros(3),
            T_R_B[:3, 3],
            T_R_B[:3, 3] + r1 * (T_R_J1[:3, 3] - T_R_B[:3, 3]),
            T_R_J1[:3, 3] + r2 * (T_R_J2[:3, 3] - T_R_J1[:3, 3]),
            0.5 * (T_R_J2[:3, 3] + T_R_E[:3, 3]),
        ]
    )
    m = np.array(
        [
            model.vehicle_mass_kg,
            model.arm_base_mass_kg,
            model.link_mass_kg[0],
            model.link_mass_kg[1],
            model.tool_mass_kg,
        ]
    )
    return m, p


def joint_vel_from_motor(model: RobotModel, v_motor: np.ndarray) -> np.ndarray:
    """``v_arm = J_AM @ v_motor`` (rad/s); broadcasts over leading dimensions."""
    return np.asarray(v_motor, dtype=float) @ model.J_AM.T


def motor_vel_from_joint(model: RobotModel, v_arm: np.ndarray) -> np.ndarray:
    """``v_motor = J_AM^-1 @ v_arm`` (rad/s): the servo commands for joint rates."""
    return np.asarray(v_arm, dtype=float) @ model.J_AM_inv.T


def joint_pos_from_motor(model: RobotModel, q_motor: np.ndarray) -> np.ndarray:
    """Joint angles from servo angles, both zero in the stretched-down configuration."""
    return joint_vel_from_motor(model, q_motor)


def motor_pos_from_joint(model: RobotModel, q_arm: np.ndarray) -> np.ndarray:
    """Servo angles from joint angles, both zero in the stretched-down configuration."""
    return motor_vel_from_joint(model, q_arm)


def within_joint_limits(model: RobotModel, q_arm: np.ndarray, margin_rad: float = 0.0) -> bool:
    """True if every joint is at least ``margin_rad`` inside its limits."""
    q = np.asarray(q_arm, dtype=float)
    return bool(
        np.all(q >= model.q_min_rad + margin_rad) and np.all(q <= model.q_max_rad - margin_rad)
    )
