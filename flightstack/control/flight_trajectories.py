"""The references of the flight sequence: take-off, hover, landing, and the reference tip of
the nominal elastic arm (pure numpy).

**The reference tip.** The arm is elastic: it hangs 4-8 cm below its rigid kinematics
depending on its configuration (0.5-0.7 m reach). The displaced controller regulates the
*measured* tip to the reference tip, so a reference tip from the rigid kinematics moves the
whole vehicle by that sag, and a sag that changes along a trajectory (the arm moving) is a
moving target the ~2 rad/s position loop lags behind. The reference tip is therefore the
nominal *elastic* arm's (:class:`TipModel`): rigid kinematics, plus the static gravity sag
of the nominal joint stiffness (:func:`~flightstack.model.elastic.
gravity_tip_deflection_R`), plus a residual measured on the ground (``ee.deflection``, the
UKF's estimate of the tip's offset from the rigid kinematics, at the motor start) for the
true arm's stiffness. The sequence's own trajectories use it; :meth:`TipModel.apply` gives
a mission's trajectory the same tip. A trajectory handed to the sequence is played as it is;
the landing after it keeps the tip offset that its last knot had.

**On the ground** the reference is the pose measured there lowered by ``touchdown_depth_m``
(:meth:`FlightTrajectories.pressed`); the take-off climbs from it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..model.arm import ee_pose_R, ee_pose_W
from ..model.elastic import gravity_tip_deflection_R
from ..model.robot_model import RobotModel
from ..model.so3 import quat_to_rot, rot_from_rpy, rot_to_quat, rpy_from_rot
from ..reference.generators import MotionLimits, Waypoint, goto, hover, landing
from ..reference.trajectory import RefPoint, Trajectory


class TipModel:
    """The tip of the nominal elastic arm (see the module): ``p_W_E = p_W_R + R_W_R (p_R_E(q)
    + sag_R(R_W_R, q) + residual_R)``; ``residual_R`` from :meth:`calibrate`."""

    Q_TOL_RAD = 1e-4  # the sag is recomputed only when the arm or the attitude moved this much

    def __init__(self, model: RobotModel):
        self.model = model
        self.residual_R = np.zeros(3)

    def offset_R(self, R_W_R: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
        """The tip minus the rigid kinematics, in R (m)."""
        return gravity_tip_deflection_R(self.model, R_W_R, q_arm) + self.residual_R

    def calibrate(self, R_W_R: np.ndarray, q_arm: np.ndarray, measured_W: np.ndarray) -> None:
        """Take ``measured_W`` (the tip's offset from the rigid kinematics, W) as the truth at
        this attitude and arm configuration."""
        self.residual_R = R_W_R.T @ measured_W - gravity_tip_deflection_R(self.model, R_W_R, q_arm)

    def apply(self, traj: Trajectory) -> Trajectory:
        """``traj`` with the reference tip of this model at every knot."""
        R = quat_to_rot(traj.q_W_R)
        p_E = np.empty((traj.n, 3))
        last_R, last_q, off = None, None, np.zeros(3)
        for k in range(traj.n):
            q = traj.q_arm[k]
            if (
                last_q is None
                or np.abs(q - last_q).max() > self.Q_TOL_RAD
                or np.abs(R[k] - last_R).max() > self.Q_TOL_RAD
            ):
                last_R, last_q = R[k], q
                p_R_E, _ = ee_pose_R(self.model, q)
                off = p_R_E + self.offset_R(R[k], q)
            p_E[k] = traj.p_W_R[k] + R[k] @ off
        return replace(traj, p_W_E=p_E)

    def vehicle_for_tip(self, p_W_E: np.ndarray, R_W_R: np.ndarray, q_arm: np.ndarray):
        """The vehicle position that puts this model's tip at ``p_W_E``."""
        p_R_E, _ = ee_pose_R(self.model, q_arm)
        return p_W_E - R_W_R @ (p_R_E + self.offset_R(R_W_R, q_arm))


class FlightTrajectories:
    """Take-off, hover and landing references of the sequence (the generators, plus the tip
    offset of the module's docstring)."""

    def __init__(
        self,
        model: RobotModel,
        limits: MotionLimits,
        sample_hz: float,
        landing_speed_m_s: float,
        touchdown_depth_m: float,
    ):
        self.model = model
        self.tip = TipModel(model)
        self.limits = limits
        self.sample_hz = sample_hz
        self.landing_speed_m_s = landing_speed_m_s
        self.touchdown_depth_m = touchdown_depth_m

    def pressed(self, ground: Waypoint) -> Waypoint:
        """The ground pose lowered by the touchdown depth (legs pressed down)."""
        return replace(ground, p_W_R=ground.p_W_R - np.array([0.0, 0.0, self.touchdown_depth_m]))

    def ground_hold(self, ground: Waypoint) -> Trajectory:
        return self.tip.apply(hover(self.model, self.pressed(ground), 0.0, self.sample_hz))

    def takeoff(self, ground: Waypoint, height_m: float) -> Trajectory:
        """From the pressed ground pose up to ``height_m`` above the ground pose, level, at
        the ground's heading, arm kept."""
        yaw = rpy_from_rot(quat_to_rot(ground.q_W_R))[2]
        top = Waypoint(
            ground.p_W_R + np.array([0.0, 0.0, height_m]),
            rot_to_quat(rot_from_rpy(np.array([0.0, 0.0, yaw]))),
            ground.q_arm,
        )
        return self.tip.apply(
            goto(self.model, self.pressed(ground), top, self.limits, self.sample_hz)
        )

    def landing(self, above: Waypoint, ground_z_m: float, tip_offset_W: np.ndarray) -> Trajectory:
        tr = landing(
            self.model,
            above,
            ground_z_m,
            self.limits,
            self.landing_speed_m_s,
            self.touchdown_depth_m,
            self.sample_hz,
        )
        return with_tip_offset(tr, tip_offset_W)

    def tip_offset(self, p: RefPoint) -> np.ndarray:
        return tip_offset(self.model, p)


def tip_offset(model: RobotModel, p: RefPoint) -> np.ndarray:
    """The reference tip of ``p`` minus the rigid kinematics of its vehicle and arm."""
    p_E, _ = ee_pose_W(model, p.p_W_R, quat_to_rot(p.q_W_R), p.q_arm)
    return p.p_W_E - p_E


def with_tip_offset(traj: Trajectory, offset_W: np.ndarray) -> Trajectory:
    """``traj`` with its reference tip moved by ``offset_W`` (W) at every knot."""
    return replace(traj, p_W_E=traj.p_W_E + np.asarray(offset_W, dtype=float))


def waypoint_of(p: RefPoint) -> Waypoint:
    return Waypoint(p.p_W_R.copy(), p.q_W_R.copy(), p.q_arm.copy())
