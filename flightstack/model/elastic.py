"""The arm's elastic terms: tip compliance, gravity sag, servo-side joints, link dynamics.

The nominal joints are springs of stiffness ``k_joint`` (``model.k_joint_nm_per_rad``) between
the servo side (what the encoders read through ``J_AM``) and the link side (the arm as it is);
the holder is a preloaded spring along the probe axis. Conventions are those of :mod:`.arm`
and :mod:`.dynamics`; :class:`PlanarLinks` is the planar 2-link chain on those joints (links
and tool as slender rods, the servos at the base), which the planner's nominal plant
integrates. ``tests/model/test_elastic.py`` checks its mass matrix and gravity torques against
the point masses and rods of :mod:`.dynamics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .arm import arm_jacobian_R, ee_pose_R
from .dynamics import arm_gravity_torques
from .planar import arm_plane
from .robot_model import RobotModel


def ee_compliance_R(model: RobotModel, q_arm: np.ndarray) -> np.ndarray:
    """Translational compliance (m/N, 3x3, in R) of the tip relative to the vehicle.

    Joint elasticity through the arm Jacobian, ``J_p K^-1 J_p^T``, in series with the holder
    spring along the probe axis (``z_E z_E^T / k_spring``; below the preload the spring is
    rigid, so this errs on the soft side).
    """
    J_p = arm_jacobian_R(model, q_arm)[:3]
    _, R_R_E = ee_pose_R(model, q_arm)
    z_E = R_R_E[:, 2]
    C = J_p @ np.diag(1.0 / model.k_joint_nm_per_rad) @ J_p.T
    return C + np.outer(z_E, z_E) / model.spring_stiffness_n_per_m


def softest_tip_stiffness(model: RobotModel, q_arm: np.ndarray) -> float:
    """Stiffness (N/m) of the tip's softest direction at ``q_arm``."""
    return 1.0 / float(np.linalg.eigvalsh(ee_compliance_R(model, q_arm)).max())


def gravity_tip_deflection_R(model: RobotModel, R_W_R: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
    """Static sag (m, in R) of the probe tip under gravity with the nominal joint stiffness.

    The joints deflect by ``tau_g / k`` (:func:`.dynamics.arm_gravity_torques`: the encoders,
    on the motor side, do not see it) and the tip moves by the kinematics of the deflected
    joints. The holder spring does not move: the probe's own weight is below its preload.
    """
    q = np.asarray(q_arm, dtype=float)
    dq = arm_gravity_torques(model, R_W_R, q) / model.k_joint_nm_per_rad
    return ee_pose_R(model, q + dq)[0] - ee_pose_R(model, q)[0]


def motor_side_joints(
    model: RobotModel, link_q: np.ndarray, joint_torque: np.ndarray
) -> np.ndarray:
    """Joint angles the servos must hold (what the encoders read, through ``J_AM``) so that the
    elastic links settle at ``link_q`` under ``joint_torque``: ``q_m = q_l - K^-1 tau``;
    broadcasts over leading dimensions."""
    return np.asarray(link_q, dtype=float) - np.asarray(joint_torque) / model.k_joint_nm_per_rad


@dataclass(frozen=True)
class PlanarLinks:
    """The planar 2-link chain on elastic joints, in plain floats (angles in the arm plane).

    Body 1 is link 1 (rod, CoM at ``lc1`` from joint 1); body 2 is link 2 and the tool lumped
    about joint 2 (mass ``M2``, CoM at ``lc2``, own inertia ``I2``). ``d`` is the joints'
    damping for a damping ratio ``zeta`` against the inertia each joint drives, arm stretched.
    """

    off: tuple[float, float]  # DH theta offsets (rad)
    a1: float  # link 1 length (m)
    a2: float  # link 2 length (m)
    tool: float  # end of link 2 to the probe tip (m)
    m1: float
    lc1: float
    I1: float  # about link 1's CoM, normal to the plane (kg m^2)
    M2: float
    lc2: float
    I2: float  # body 2 about its CoM
    k: tuple[float, float]  # joint stiffness (N m/rad)
    d: tuple[float, float]  # joint damping (N m s/rad)

    def mass_matrix(self, q2: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """The link-side mass matrix ``M(q)`` (kg m^2) of the chain on a fixed base."""
        a1, lc2, M2, I2 = self.a1, self.lc2, self.M2, self.I2
        c = math.cos(q2 + self.off[1])
        M11 = (
            self.I1
            + self.m1 * self.lc1 * self.lc1
            + I2
            + M2 * (a1 * a1 + lc2 * lc2 + 2 * a1 * lc2 * c)
        )
        M12 = I2 + M2 * (lc2 * lc2 + a1 * lc2 * c)
        return ((M11, M12), (M12, I2 + M2 * lc2 * lc2))

    def gravity_torques(self, g_X: float, g_Y: float, q1: float, q2: float) -> tuple[float, float]:
        """Torques (N m) an acceleration field ``(g_X, g_Y)`` (m/s^2, in the arm plane's
        ``x_B``, ``y_B``) applies on the joints."""
        ph1 = q1 + self.off[0]
        ph2 = ph1 + q2 + self.off[1]
        c1, s1, c2, s2 = math.cos(ph1), math.sin(ph1), math.cos(ph2), math.sin(ph2)
        eX, eY = self.a1 * c1, self.a1 * s1
        c2X, c2Y = eX + self.lc2 * c2, eY + self.lc2 * s2
        tau1 = self.m1 * self.lc1 * (c1 * g_Y - s1 * g_X) + self.M2 * (c2X * g_Y - c2Y * g_X)
        return tau1, self.M2 * self.lc2 * (c2 * g_Y - s2 * g_X)


def planar_links(model: RobotModel, zeta: float) -> PlanarLinks:
    """The :class:`PlanarLinks` of the model's arm, joints damped at ratio ``zeta``."""
    ap = arm_plane(model)
    a1, a2, lt = ap.a1_m, ap.a2_m, ap.tool_m
    m1, m2, mt = (float(x) for x in ap.masses_kg[2:])
    r1, r2 = (float(x) for x in ap.com_ratio)
    lc1 = r1 * a1
    I1 = m1 * a1**2 / 12.0
    M2 = m2 + mt
    lc2 = (m2 * r2 * a2 + mt * (a2 + 0.5 * lt)) / M2
    I2 = (
        m2 * a2**2 / 12.0
        + m2 * (r2 * a2 - lc2) ** 2
        + mt * lt**2 / 12.0
        + mt * (a2 + 0.5 * lt - lc2) ** 2
    )
    k = tuple(float(x) for x in model.k_joint_nm_per_rad)
    I_j1 = I1 + m1 * lc1**2 + I2 + M2 * (a1 + lc2) ** 2
    I_j2 = I2 + M2 * lc2**2
    d = (2.0 * zeta * math.sqrt(k[0] * I_j1), 2.0 * zeta * math.sqrt(k[1] * I_j2))
    off = (float(ap.off_rad[0]), float(ap.off_rad[1]))
    return PlanarLinks(off, a1, a2, lt, m1, lc1, I1, M2, lc2, I2, k, d)
