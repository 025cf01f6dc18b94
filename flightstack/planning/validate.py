"""The planner's own check of every knot of its plan (pure numpy).

The redundancy resolution works on stages and the timing on bounds; this is the last word
on the knots actually written: quasi-static input margin (gravity at the configuration,
``M11 a``, ``M22 domega``, and a contact force anywhere between none and the spring's at the
planned depth with its friction: the margin is concave in the force, so the worse of the two
ends), clearances of the vehicle,
the links and (away from the contact segments) the probe, the joints link and servo side,
perpendicularity of the desired probe axis, and every DoF's velocity, acceleration and jerk
(finite differences of the knots). The tests have an independent checker; this one names the
first violation for the planner's error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.feasibility import margin_of_u, rotor_u
from ..model.planar import arm_points_R, inertia_R, static_wrench_batch
from ..reference.generators import MotionLimits
from ..reference.trajectory import Trajectory
from .assemble import Knots
from .collision import arm_spheres_R, spheres_clearance, vehicle_clearance
from .redundancy import Requirements, Scene

EXACT_BELOW_M = 0.5  # clearances are exact below this (a lower bound above: see collision)
RATE_SLACK = 1.02  # finite differences of knots against analytic limits
JOINT_SLACK_RAD = 1e-4  # the spline through the stages may overshoot their values this much


@dataclass(frozen=True, eq=False)
class KnotFigures:
    margin: np.ndarray  # (N,)
    clearance: np.ndarray
    ground_clearance: np.ndarray
    link_clearance: np.ndarray
    probe_clearance: np.ndarray  # nan on contact segments (the probe touches by design)
    perpendicularity_rad: np.ndarray  # nan out of contact
    joint_margin_rad: np.ndarray  # smallest distance to a joint limit, link or servo side
    rate_ratio: dict[str, np.ndarray]  # per DoF group and order: |value| / limit, (N,)


def knot_figures(
    scene: Scene,
    k: Knots,
    traj: Trajectory,
    f_tip_margin_W: np.ndarray,
    lim: MotionLimits,
    probe_radius_m: float,
) -> KnotFigures:
    m, ap = scene.model, scene.ap
    pts = arm_points_R(ap, k.q_link)
    dyn = np.concatenate(
        [
            m.total_mass_kg * np.einsum("nji,nj->ni", k.R, k.a),
            np.einsum("nij,nj->ni", inertia_R(m, ap, k.q_link), k.domega),
        ],
        axis=1,
    )
    # the contact force lies between none and the planned one: both ends (concave margin)
    margin = np.minimum(
        margin_of_u(
            m, rotor_u(m, static_wrench_batch(m, ap, k.R, k.q_link, f_tip_margin_W, pts) + dyn)
        ),
        margin_of_u(m, rotor_u(m, static_wrench_batch(m, ap, k.R, k.q_link, None, pts) + dyn)),
    )
    clear, _, ground = vehicle_clearance(
        scene.pipe, scene.ground_z_m, scene.spheres, k.p, k.R, exact_below_m=EXACT_BELOW_M
    )
    cen, rad = arm_spheres_R(ap, k.q_link, scene.probe_length_m, pts=pts)
    link, _ = spheres_clearance(
        scene.pipe, k.p[:, None, :] + np.matmul(cen, np.swapaxes(k.R, 1, 2)), rad
    )
    tip_W = k.p + np.einsum("nij,nj->ni", k.R, pts["tip"])
    probe = scene.pipe.signed_distance(tip_W) - probe_radius_m
    probe = np.where(np.isnan(k.depth), probe, np.nan)
    cosang = np.clip((k.z_E * k.n_in).sum(1), -1.0, 1.0)
    perp = np.where(k.in_contact, np.arccos(cosang), np.nan)
    jm = np.minimum(
        np.minimum(k.q_link - m.q_min_rad, m.q_max_rad - k.q_link),
        np.minimum(traj.q_arm - m.q_min_rad, m.q_max_rad - traj.q_arm),
    ).min(axis=1)
    return KnotFigures(margin, clear, ground, link, probe, perp, jm, rate_ratios(traj, lim))


def rate_ratios(traj: Trajectory, lim: MotionLimits) -> dict[str, np.ndarray]:
    """|derivative| / limit per knot, for position (per axis), body rate (norm), joints
    (servo side, per joint), each at orders 1 (given), 2 and 3 (finite differences)."""
    t = traj.t_s

    def d(x):
        return np.gradient(x, t, axis=0) if t.shape[0] > 2 else np.zeros_like(x)

    out = {
        "velocity": np.abs(traj.v_W_R) / lim.v_max_m_s,
        "acceleration": np.abs(traj.a_W_R) / lim.a_max_m_s2,
        "jerk": np.abs(d(traj.a_W_R)) / lim.j_max_m_s3,
        "body rate": np.linalg.norm(traj.omega_R, axis=1, keepdims=True) / lim.omega_max_rad_s,
        "angular acceleration": np.linalg.norm(traj.domega_R, axis=1, keepdims=True)
        / lim.alpha_max_rad_s2,
        "angular jerk": np.linalg.norm(d(traj.domega_R), axis=1, keepdims=True)
        / lim.jerk_ang_max_rad_s3,
        "joint rate": np.abs(traj.dq_arm) / lim.dq_max_rad_s,
        "joint acceleration": np.abs(d(traj.dq_arm)) / lim.ddq_max_rad_s2,
        "joint jerk": np.abs(d(d(traj.dq_arm))) / lim.dddq_max_rad_s3,
    }
    return {name: r.max(axis=1) for name, r in out.items()}


def first_violation(
    fig: KnotFigures, req: Requirements, probe_clearance_m: float, perp_max_rad: float
) -> tuple[str, int, str] | None:
    """``(constraint, knot, text)`` of the earliest violated constraint, or None."""
    found = []

    def low(name, arr, need, unit):
        bad = np.flatnonzero(arr < need - 1e-9)
        if bad.size:
            i = int(bad[0])
            found.append((i, name, f"{arr[i]:.3f}{unit} < {need:.3f}{unit} required"))

    low("input_margin", fig.margin, req.min_input_margin, "")
    low("clearance", fig.clearance, req.min_clearance_m, " m")
    low("ground_clearance", fig.ground_clearance, req.min_clearance_m, " m")
    low("link_clearance", fig.link_clearance, req.min_link_clearance_m, " m")
    low(
        "clearance", np.nan_to_num(fig.probe_clearance, nan=np.inf), probe_clearance_m, " m (probe)"
    )
    low(
        "joint_limits",
        fig.joint_margin_rad,
        req.joint_margin_rad - JOINT_SLACK_RAD,
        " rad to a limit",
    )
    perp = np.nan_to_num(fig.perpendicularity_rad, nan=0.0)
    bad = np.flatnonzero(perp > perp_max_rad)
    if bad.size:
        i = int(bad[0])
        found.append((i, "perpendicularity", f"{np.degrees(perp[i]):.2f} deg"))
    for name, r in fig.rate_ratio.items():
        bad = np.flatnonzero(r > RATE_SLACK)
        if bad.size:
            i = int(bad[0])
            found.append((i, "velocity_limits", f"{name} {r[i]:.2f} x its limit"))
    if not found:
        return None
    i, name, text = min(found)
    return name, i, text
