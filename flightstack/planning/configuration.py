"""Whole-robot configurations that put the probe on a surface point, along the normal.

The task fixes 5 of the 8 DoFs (tip position, probe axis); three are free. They are
parametrised so that every candidate is *exactly* perpendicular:

- ``rho``: rotation of the whole robot about the probe axis (the paper's free roll);
- ``pitch``: the vehicle's rotation about the arm-plane normal ``y_R``, which trades vehicle
  tilt against arm angle;
- ``q1``: the shoulder joint (the elbow's place), which trades reach against clearance.

The vehicle attitude is ``R_W_R = Rot(n, rho) R0 Ry(pitch)``, with ``R0`` the level frame
whose arm plane is perpendicular to the pipe axis (so it contains every normal of the pipe:
``y_R0 = +-x_P``), facing the side the robot comes from. The probe angle in the arm plane
then follows (``beta`` of ``R^T n``, independent of ``rho``), ``q2 = beta - q1 - offsets``,
and the vehicle position ``p_W_R = tip - R_W_R p_R_E(q)``.
"""

from __future__ import annotations

import numpy as np

from ..model.planar import ArmPlane, arm_points_R, probe_angle
from ..model.so3 import hat
from .pipe import Pipe


def level_frame(pipe: Pipe, yaw_rad: float) -> np.ndarray:
    """``R0``: arm-plane normal along the pipe axis, z as close to up as the axis allows, the
    arm pointing to the side of a vehicle at ``yaw_rad`` (which fixes the sign of ``y_R0``)."""
    y0 = pipe.axis_W.copy()
    y_yaw = np.array([-np.sin(yaw_rad), np.cos(yaw_rad), 0.0])
    if y0 @ y_yaw < 0.0:
        y0 = -y0
    z = np.array([0.0, 0.0, 1.0])
    z0 = z - (z @ y0) * y0
    z0 /= np.linalg.norm(z0)
    return np.column_stack([np.cross(y0, z0), y0, z0])


def rot_about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation about unit ``axis`` (..., 3) by ``angle`` (...)."""
    K = hat(axis)
    a = np.asarray(angle, dtype=float)[..., None, None]
    return np.eye(3) + np.sin(a) * K + (1.0 - np.cos(a)) * (K @ K)


def rot_y(angle: np.ndarray) -> np.ndarray:
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*a.shape, 3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 1, 1], R[..., 2, 0], R[..., 2, 2] = c, s, 1.0, -s, c
    return R


def wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def configurations(
    ap: ArmPlane,
    R0: np.ndarray,
    tip_W: np.ndarray,
    n_in_W: np.ndarray,
    rho: np.ndarray,
    pitch: np.ndarray,
    q1: np.ndarray,
) -> dict[str, np.ndarray]:
    """Candidates for S samples on a grid: ``tip_W``, ``n_in_W`` (S, 3); ``rho`` (S, A) or
    (A,), ``pitch`` (S, B) or (B,), ``q1`` (S, C) or (C,). Returns ``R`` (S, A, B, 3, 3),
    ``q`` (S, A, B, C, 2), ``p`` (S, A, B, C, 3) (link-side joints, exactly perpendicular)."""
    S = tip_W.shape[0]
    rho = np.broadcast_to(rho, (S, np.shape(rho)[-1]))
    pitch = np.broadcast_to(pitch, (S, np.shape(pitch)[-1]))
    q1 = np.broadcast_to(q1, (S, np.shape(q1)[-1]))
    Rn = rot_about(n_in_W[:, None, :], rho)  # (S, A, 3, 3)
    Rp = R0 @ rot_y(pitch)  # (S, B, 3, 3)
    R = Rn[:, :, None] @ Rp[:, None, :]  # (S, A, B, 3, 3)
    d_R = np.einsum("sbji,sj->sbi", Rp, n_in_W)  # R^T n, independent of rho
    beta = probe_angle(ap, d_R)  # (S, B)
    q2 = wrap(beta[:, :, None] - ap.off_rad.sum() - q1[:, None, :])  # (S, B, C)
    q = np.stack(np.broadcast_arrays(q1[:, None, :], q2), axis=-1)  # (S, B, C, 2)
    tip_R = arm_points_R(ap, q)["tip"]  # (S, B, C, 3)
    p = tip_W[:, None, None, None, :] - np.einsum("sabij,sbcj->sabci", R, tip_R)
    q = np.broadcast_to(q[:, None], (S, rho.shape[1], *q.shape[1:]))
    return {"R": R, "q": q, "p": p}


def pitch_for_frozen_arm(ap: ArmPlane, R0: np.ndarray, n_in_W: np.ndarray, q_arm) -> np.ndarray:
    """Vehicle pitch (S,) that points a frozen arm's probe along ``n_in_W`` (no redundancy in
    the arm plane is left: ``Ry(-pitch)`` turns the probe angle by ``+pitch``)."""
    beta_f = float(np.sum(q_arm) + ap.off_rad.sum())
    beta0 = probe_angle(ap, n_in_W @ R0)
    return wrap(beta_f - beta0)
