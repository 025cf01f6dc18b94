"""Batch fast path of the arm's kinematics and statics, for a planar arm (pure numpy).

The reference functions (:mod:`.arm`, :mod:`.dynamics`) work on one configuration through
4x4 transforms; the planner evaluates ~10^5 candidate configurations at once, so this module
restates the same formulas for stacks of them in the arm's plane (leading dimensions
broadcast). ``tests/model/test_planar.py`` checks equality with the reference functions.

The arm is planar (standard DH with ``alpha = d = 0``, checked by :func:`arm_plane`): in the
base frame B, link i points along ``cos(phi_i) x_B + sin(phi_i) y_B`` with the absolute angles
``phi_1 = q1 + off1``, ``phi_2 = phi_1 + q2 + off2``; the tool (holder + probe) continues link 2,
so the probe axis ``z_E`` is the direction of link 2 and its angle in the arm plane is
``beta = phi_2``. Every configuration here is **link side** (the arm as it is, deflected);
the servo-side command is :func:`motor_side_joints`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robot_model import GRAVITY_M_S2, RobotModel

_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class ArmPlane:
    """The constants of the planar arm in R (all read-only)."""

    base_R: np.ndarray  # (3,) origin of B
    x_B: np.ndarray  # (3,) arm plane axes, in R
    y_B: np.ndarray  # (3,)
    z_B: np.ndarray  # (3,) joint axes (normal of the arm plane)
    a1_m: float  # link 1
    a2_m: float  # link 2
    tool_m: float  # end of link 2 to the probe tip
    off_rad: np.ndarray  # (2,) DH theta offsets
    masses_kg: np.ndarray  # (5,) airframe, servos, link 1, link 2, tool
    com_ratio: np.ndarray  # (2,)


def arm_plane(model: RobotModel) -> ArmPlane:
    """The planar description of the model's arm; ValueError if the DH table is not planar."""
    if np.any(np.abs(model.dh[:, 1]) > 1e-12) or np.any(np.abs(model.dh[:, 2]) > 1e-12):
        raise ValueError("the planner needs a planar arm (DH alpha = d = 0)")
    T = model.T_R_B
    m = np.array(
        [
            model.vehicle_mass_kg,
            model.arm_base_mass_kg,
            model.link_mass_kg[0],
            model.link_mass_kg[1],
            model.tool_mass_kg,
        ]
    )
    return ArmPlane(
        base_R=T[:3, 3].copy(),
        x_B=T[:3, 0].copy(),
        y_B=T[:3, 1].copy(),
        z_B=T[:3, 2].copy(),
        a1_m=float(model.dh[0, 0]),
        a2_m=float(model.dh[1, 0]),
        tool_m=float(model.tool_length_m),
        off_rad=np.array(model.dh[:, 3], dtype=float),
        masses_kg=m,
        com_ratio=np.array(model.link_com_ratio, dtype=float),
    )


def _dir(ap: ArmPlane, phi: np.ndarray) -> np.ndarray:
    return np.cos(phi)[..., None] * ap.x_B + np.sin(phi)[..., None] * ap.y_B


def arm_points_R(ap: ArmPlane, q_arm: np.ndarray) -> dict[str, np.ndarray]:
    """Points (..., 3) of the arm in R: ``base``, ``elbow`` (J1), ``wrist`` (J2, end of link
    2), ``tip`` (E, the probe tip at preload) and ``z_E`` (the probe axis, unit)."""
    q = np.asarray(q_arm, dtype=float)
    phi1 = q[..., 0] + ap.off_rad[0]
    phi2 = phi1 + q[..., 1] + ap.off_rad[1]
    u1, u2 = _dir(ap, phi1), _dir(ap, phi2)
    elbow = ap.base_R + ap.a1_m * u1
    wrist = elbow + ap.a2_m * u2
    return {
        "base": np.broadcast_to(ap.base_R, elbow.shape),
        "elbow": elbow,
        "wrist": wrist,
        "tip": wrist + ap.tool_m * u2,
        "z_E": u2,
    }


def probe_angle(ap: ArmPlane, d_R: np.ndarray) -> np.ndarray:
    """Angle ``beta`` of a direction in the arm plane (its out-of-plane part is ignored)."""
    d = np.asarray(d_R, dtype=float)
    return np.arctan2(d @ ap.y_B, d @ ap.x_B)


def com_R(ap: ArmPlane, q_arm: np.ndarray, pts: dict | None = None) -> np.ndarray:
    """CoM of the whole robot in R (..., 3), as :func:`flightstack.model.dynamics.com_R`
    (``pts``: :func:`arm_points_R` of ``q_arm`` if already computed)."""
    pts = arm_points_R(ap, q_arm) if pts is None else pts
    r1, r2 = ap.com_ratio
    m = ap.masses_kg
    moment = (
        m[1] * pts["base"]
        + m[2] * (pts["base"] + r1 * (pts["elbow"] - pts["base"]))
        + m[3] * (pts["elbow"] + r2 * (pts["wrist"] - pts["elbow"]))
        + m[4] * 0.5 * (pts["wrist"] + pts["tip"])
    )
    return moment / m.sum()


def static_wrench_batch(
    model: RobotModel,
    ap: ArmPlane,
    R_W_R: np.ndarray,
    q_arm: np.ndarray,
    f_tip_W: np.ndarray | None = None,
    pts: dict | None = None,
) -> np.ndarray:
    """``[f_R; tau_R]`` (..., 6) holding the robot still, tip pushed by ``f_tip_W`` (the
    surface's reaction, N in W): :func:`flightstack.model.dynamics.static_wrench`, batched."""
    pts = arm_points_R(ap, q_arm) if pts is None else pts
    R = np.asarray(R_W_R, dtype=float)
    Rt = np.swapaxes(R, -1, -2)
    mg = model.total_mass_kg * GRAVITY_M_S2
    up_R = Rt @ _Z  # (..., 3)
    f_R = mg * up_R
    tau_R = mg * np.cross(com_R(ap, q_arm, pts), up_R)
    if f_tip_W is not None:
        f_ext_R = np.einsum("...ij,...j->...i", Rt, np.asarray(f_tip_W, dtype=float))
        p_tip = pts["tip"]
        f_R = f_R - f_ext_R
        tau_R = tau_R - np.cross(p_tip, f_ext_R)
    return np.concatenate([np.broadcast_to(f_R, tau_R.shape), tau_R], axis=-1)


def manipulability(ap: ArmPlane, q_arm: np.ndarray) -> np.ndarray:
    """Planar position manipulability of the tip, ``|det J| = a1 (a2 + tool) |sin q2|``,
    normalised by its maximum (1 at the elbow square, 0 stretched or folded)."""
    q = np.asarray(q_arm, dtype=float)
    return np.abs(np.sin(q[..., 1] + ap.off_rad[1]))


def arm_gravity_torque(
    ap: ArmPlane,
    R_W_R: np.ndarray,
    q_arm: np.ndarray,
    f_tip_W: np.ndarray | None = None,
    pts: dict | None = None,
) -> np.ndarray:
    """Torques (..., 2) gravity and a tip force apply on the joints (about ``z_B``), as
    :func:`flightstack.model.dynamics.arm_gravity_torques` plus ``J^T f_tip``."""
    R = np.asarray(R_W_R, dtype=float)
    Rt = np.swapaxes(R, -1, -2)
    g_R = -GRAVITY_M_S2 * (Rt @ _Z)  # gravity acceleration seen in R
    pts = arm_points_R(ap, q_arm) if pts is None else pts
    r1, r2 = ap.com_ratio
    m = ap.masses_kg
    b, e, w, t = pts["base"], pts["elbow"], pts["wrist"], pts["tip"]
    c1 = b + r1 * (e - b)
    c2 = e + r2 * (w - e)
    ct = 0.5 * (w + t)

    def about(p0, items):
        tot = 0.0
        for mass, c in items:
            tot = tot + np.cross(c - p0, mass * g_R) @ ap.z_B
        return tot

    tau1 = about(b, ((m[2], c1), (m[3], c2), (m[4], ct)))
    tau2 = about(e, ((m[3], c2), (m[4], ct)))
    if f_tip_W is not None:
        f_R = np.einsum("...ij,...j->...i", Rt, np.asarray(f_tip_W, dtype=float))
        tau1 = tau1 + np.cross(t - b, f_R) @ ap.z_B
        tau2 = tau2 + np.cross(t - e, f_R) @ ap.z_B
    return np.stack(np.broadcast_arrays(tau1, tau2), axis=-1)


def inertia_R(model: RobotModel, ap: ArmPlane, q_arm: np.ndarray) -> np.ndarray:
    """Inertia (..., 3, 3) of the whole robot about O_R, in R, as
    :func:`flightstack.model.dynamics.inertia_blocks` (servos a point mass, links and tool
    slender rods)."""
    pts = arm_points_R(ap, q_arm)
    r1, r2 = ap.com_ratio
    m = ap.masses_kg
    b, e, w, t = pts["base"], pts["elbow"], pts["wrist"], pts["tip"]
    points = (
        (m[1], b),
        (m[2], b + r1 * (e - b)),
        (m[3], e + r2 * (w - e)),
        (m[4], 0.5 * (w + t)),
    )
    I = np.broadcast_to(np.asarray(model.J_R_kg_m2, dtype=float), (*e.shape[:-1], 3, 3)).copy()
    eye = np.eye(3)
    for mass, p in points:
        I += mass * ((p * p).sum(-1)[..., None, None] * eye - p[..., :, None] * p[..., None, :])
    rods = ((m[2], ap.a1_m, e - b), (m[3], ap.a2_m, w - e), (m[4], ap.tool_m, t - w))
    for mass, length, d in rods:
        x = d / np.linalg.norm(d, axis=-1, keepdims=True)
        I += mass * length**2 / 12.0 * (eye - x[..., :, None] * x[..., None, :])
    return I
