"""From timed parts to the trajectory file's knots (pure numpy).

Two things happen here besides concatenation:

- **Servo-side joints.** The plan's configurations are the arm as it must be (link side,
  deflected). The servos only hold the motor side, and the elastic joints sag under gravity
  and the contact push (up to ~5 deg per joint with the arm horizontal): uncorrected, the
  probe would tilt by up to ~9 deg. So ``q_arm`` in the file is what the servos must hold,
  ``q_link - K^-1 tau(q_link)`` with ``tau`` the joint torques of gravity and of the expected
  steady contact force (:func:`flightstack.model.elastic.motor_side_joints`), and ``dq_arm``
  its rate. The desired end-effector pose ``p_W_E``, ``q_W_E`` is the link-side forward
  kinematics: the nominal robot's, elasticity included (docs/trajectory_format.md: "the
  nominal robot's forward kinematics of the nominal DoFs").
- **Interaction frame.** In contact ``z_I`` is the inward normal, ``x_I`` the pipe axis made
  orthogonal to it; elsewhere the identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.elastic import motor_side_joints
from ..model.planar import ArmPlane, arm_gravity_torque
from ..model.robot_model import RobotModel
from ..model.so3 import rot_to_quat
from ..reference.trajectory import Trajectory
from .timing import Part


@dataclass(frozen=True, eq=False)
class Knots:
    """All knots of the plan, link side, plus what the file does not carry."""

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    domega: np.ndarray
    q_link: np.ndarray
    dq_link: np.ndarray
    tip: np.ndarray
    z_E: np.ndarray
    n_in: np.ndarray
    t_W: np.ndarray
    depth: np.ndarray
    in_contact: np.ndarray
    segment: np.ndarray
    piece: np.ndarray
    u: np.ndarray


def concatenate_parts(parts: list[Part]) -> Knots:
    """One knot sequence: each part shifted to start where the previous ended, its first knot
    (equal to the previous part's last) dropped."""
    names = ("p", "v", "a", "R", "omega", "domega", "q", "dq", "tip", "z_E", "n_in", "t_W")
    names += ("depth", "in_contact", "piece", "u")
    cols = {n: [getattr(parts[0], n)] for n in names}
    t = [parts[0].t - parts[0].t[0]]
    seg = [np.full(parts[0].t.shape, parts[0].segment)]
    t_end = float(t[0][-1])
    for pt in parts[1:]:
        t.append(pt.t[1:] - pt.t[0] + t_end)
        for n in names:
            cols[n].append(getattr(pt, n)[1:])
        seg.append(np.full(pt.t.shape[0] - 1, pt.segment))
        t_end = float(t[-1][-1])
    c = {n: np.concatenate(v) for n, v in cols.items()}
    return Knots(
        t=np.concatenate(t),
        p=c["p"],
        v=c["v"],
        a=c["a"],
        R=c["R"],
        omega=c["omega"],
        domega=c["domega"],
        q_link=c["q"],
        dq_link=c["dq"],
        tip=c["tip"],
        z_E=c["z_E"],
        n_in=c["n_in"],
        t_W=c["t_W"],
        depth=c["depth"],
        in_contact=c["in_contact"].astype(bool),
        segment=np.concatenate(seg),
        piece=c["piece"].astype(int),
        u=c["u"],
    )


def servo_side(
    model: RobotModel, ap: ArmPlane, k: Knots, f_tip_W: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(q_arm, dq_arm)`` the servos must hold for the link-side knots (see the module);
    ``f_tip_W`` (N, 3) the expected force of the surface on the tip."""
    tau = arm_gravity_torque(ap, k.R, k.q_link, f_tip_W)
    q = motor_side_joints(model, k.q_link, tau)
    corr = q - k.q_link  # smooth and small: its rate by finite differences on the knots
    dcorr = np.gradient(corr, k.t, axis=0) if k.t.shape[0] > 2 else np.zeros_like(corr)
    return q, k.dq_link + dcorr


def interaction_frames(k: Knots, axis_W: np.ndarray) -> np.ndarray:
    """``q_W_I`` (N, 4): z along the inward normal in contact, identity elsewhere."""
    n = k.t.shape[0]
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    idx = np.flatnonzero(k.in_contact)
    if idx.size:
        z = k.n_in[idx]
        x = axis_W - (z @ axis_W)[:, None] * z
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        y = np.cross(z, x)
        q[idx] = rot_to_quat(np.stack([x, y, z], axis=-1))
    return q


def ee_frames(ap: ArmPlane, k: Knots) -> np.ndarray:
    """``R_W_E`` (N, 3, 3) of the link-side arm: ``z_E`` the probe, ``y_E`` the joint axis."""
    z_B = ap.z_B
    z_R = np.einsum("nji,nj->ni", k.R, k.z_E)  # probe axis in R
    x_R = np.cross(z_B, z_R)
    R_R_E = np.stack([x_R, np.broadcast_to(z_B, x_R.shape), z_R], axis=-1)
    return k.R @ R_R_E


def to_trajectory(
    model: RobotModel, ap: ArmPlane, k: Knots, f_tip_W: np.ndarray, axis_W: np.ndarray
) -> Trajectory:
    q_arm, dq_arm = servo_side(model, ap, k, f_tip_W)
    return Trajectory(
        t_s=k.t,
        p_W_R=k.p,
        v_W_R=k.v,
        a_W_R=k.a,
        q_W_R=rot_to_quat(k.R),
        omega_R=k.omega,
        domega_R=k.domega,
        q_arm=q_arm,
        dq_arm=dq_arm,
        p_W_E=k.tip,
        q_W_E=rot_to_quat(ee_frames(ap, k)),
        q_W_I=interaction_frames(k, axis_W),
        in_contact=k.in_contact,
        segment=k.segment,
    )
