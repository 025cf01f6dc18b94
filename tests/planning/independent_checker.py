"""An independent checker of planned trajectories (shares no code with flightstack.planning).

It reads what the reference player reads, a :class:`~flightstack.reference.Trajectory` (from
the file), and verifies every knot against every constraint of the mission with its own
geometry and arithmetic. The only shared code is the nominal model (``flightstack.model``:
forward kinematics, gravity terms, allocation), which both the planner and the stack treat as
the truth about the robot.

Constraints (each a key of the report):

- ``sample_rate``: knots at most ``1 / min_rate_hz`` apart;
- ``joint_limits``: servo-side joints (the file's ``q_arm``) and the link side (the arm as it
  sags, solved here by a fixed point on the model's gravity torques) inside their limits with
  the mission's margin;
- ``deflection``: the file's desired tip ``p_W_E`` is where the elastic arm puts it when the
  servos hold ``q_arm`` (the sag compensation is right);
- ``perpendicularity``: the desired probe axis ``z_E`` against the inward normal of the pipe
  at the desired tip, while in contact;
- ``preload``: the desired tip inside the surface by the preload depth on the scan, outside
  the surface when not in contact, and ``in_contact`` set exactly when it is inside;
- ``interaction_frame``: ``z_I`` along the inward normal in contact;
- ``input_margin``: quasi-static wrench (gravity at the sagged configuration, ``m a``,
  ``M22 domega``, a contact force anywhere between none and the holder spring's at the
  planned depth, with friction against the tip's motion) inside the propellers' range with
  the mission's margin;
- ``clearance``, ``link_clearance``, ``ground_clearance``: the vehicle (propeller discs
  sampled densely, frame arms, hub, legs and feet) and the arm's links (the probe excluded)
  against the pipe (a solid finite cylinder) and the floor;
- ``rates``: velocity, acceleration and jerk of every DoF from finite differences of the
  positions (not the file's rates), against the stack's reference limits; and the file's
  rates consistent with its positions.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from flightstack.model.arm import arm_transforms, ee_pose_W
from flightstack.model.dynamics import arm_gravity_torques, inertia_blocks, static_wrench
from flightstack.model.feasibility import input_margin
from flightstack.model.so3 import quat_to_rot, rot_from_rpy

# Parts the robot file does not give, as the SITL plant's collision shapes (firmware_sim mjcf).
HUB_RADIUS_M, HUB_HALF_HEIGHT_M = 0.12, 0.05
FOOT_RADIUS_M, FOOT_RING_FRACTION = 0.02, 0.6
LINK_RADIUS_M = 0.02
TOL = {"clearance_m": 2e-3, "margin": 2e-3, "angle_rad": math.radians(0.05), "rate": 1.05}


@dataclass
class Report:
    figures: dict[str, float] = field(default_factory=dict)
    violations: list[str] = field(default_factory=list)

    def fail(self, constraint: str, i: int, t: float, text: str) -> None:
        self.violations.append(f"{constraint} at knot {i} (t = {t:.2f} s): {text}")


class PipeGeom:
    """The surveyed pipe, from the mission (own arithmetic)."""

    def __init__(self, mission):
        p = mission.pipe
        self.c = np.array(p.center_W_m, dtype=float)
        self.R = rot_from_rpy(np.array([0.0, p.axis_pitch_rad, p.axis_yaw_rad]))
        self.r, self.h = 0.5 * p.diameter_m, 0.5 * p.length_m

    def local(self, x):
        return (np.asarray(x) - self.c) @ self.R

    def distance(self, x) -> np.ndarray:
        """Signed distance to the solid finite cylinder (negative inside)."""
        q = self.local(x)
        rho = np.hypot(q[..., 1], q[..., 2])
        dr, da = rho - self.r, np.abs(q[..., 0]) - self.h
        out = np.hypot(np.maximum(dr, 0.0), np.maximum(da, 0.0))
        return out + np.minimum(np.maximum(dr, da), 0.0)

    def inward_normal(self, x) -> np.ndarray:
        q = self.local(x)
        rho = np.hypot(q[..., 1], q[..., 2])[..., None]
        n_P = np.concatenate([np.zeros_like(rho), q[..., 1:] / rho], axis=-1)
        return -(n_P @ self.R.T)


def vehicle_points_R(model, prop_radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Dense points (K, 3) on the vehicle's parts in R, with the radius each stands for."""
    pts, rad = [], []
    hub_c = model.p_R_rotor_m.mean(axis=0)
    for p, z in zip(model.p_R_rotor_m, model.z_R_rotor, strict=True):
        e1 = np.cross(z, [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(z, e1)
        for r in (0.0, 0.35, 0.7, 1.0):
            n = 1 if r == 0.0 else int(8 + 32 * r)
            for a in np.linspace(0, 2 * np.pi, n, endpoint=False):
                pts.append(p + r * prop_radius_m * (np.cos(a) * e1 + np.sin(a) * e2))
                rad.append(0.0)
        for f in np.linspace(0.0, 1.0, 12):  # frame arm, 1.5 cm tube
            pts.append(hub_c + f * (p - hub_c))
            rad.append(0.015)
    for zc in (-HUB_HALF_HEIGHT_M, 0.0, HUB_HALF_HEIGHT_M):  # hub cylinder surface
        for a in np.linspace(0, 2 * np.pi, 24, endpoint=False):
            pts.append(hub_c + np.array([HUB_RADIUS_M * np.cos(a), HUB_RADIUS_M * np.sin(a), zc]))
            rad.append(0.0)
    bottom = model.body_center_R_m[2] - 0.5 * model.body_height_m + FOOT_RADIUS_M
    c = model.body_center_R_m
    for k in range(4):
        a = np.pi / 4 + k * np.pi / 2
        foot = np.array(
            [c[0] + FOOT_RING_FRACTION * model.frame_radius_m * np.cos(a),
             c[1] + FOOT_RING_FRACTION * model.frame_radius_m * np.sin(a), bottom]
        )  # fmt: skip
        for f in np.linspace(0.0, 1.0, 10):  # leg from the hub to the foot
            pts.append(hub_c + f * (foot - hub_c))
            rad.append(FOOT_RADIUS_M)
    return np.array(pts), np.array(rad)


def unique_rows(*arrays) -> tuple[np.ndarray, np.ndarray]:
    """``(first index of each distinct row, inverse)`` of the knots' stacked ``arrays``: a
    rigid translation repeats the same attitude and joints for thousands of knots."""
    key = np.concatenate([np.asarray(a).reshape(a.shape[0], -1) for a in arrays], axis=1)
    _, first, inverse = np.unique(np.round(key, 12), axis=0, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def link_configuration(
    model, R_W_R, q_servo, f_tip_W=None, sag0=None, iters: int = 60
) -> np.ndarray:
    """The arm's link-side joints when the servos hold ``q_servo``: ``q = q_s + tau(q)/k``,
    ``tau`` the model's gravity torques (plus a tip force's), by fixed-point iteration from
    the sag ``sag0`` (e.g. the previous knot's)."""
    q = np.array(q_servo, dtype=float) + (0.0 if sag0 is None else sag0)
    for _ in range(iters):
        q_prev = q
        tau = arm_gravity_torques(model, R_W_R, q)
        if f_tip_W is not None:
            T = arm_transforms(model, q)
            f_R = R_W_R.T @ f_tip_W
            tip = T[-1][:3, 3]
            for j, Tj in enumerate(T[:2]):
                tau[j] += np.cross(tip - Tj[:3, 3], f_R) @ Tj[:3, 2]
        q = q_servo + tau / model.k_joint_nm_per_rad
        if np.abs(q - q_prev).max() < 1e-11:  # 1e-11 m at the tip
            break
    return q


def steady_push(model, position, n_in, depth, depth_plan):
    """The steady contact force (N) with the desired tip ``depth`` inside the surface.

    Without the disturbance observer: ``K_P`` (plus the contact's extra normal gain) on the
    depth, the dead zone stopping the normal integral; below the holder's preload the spring
    does not move, so that is the force. With it cancelling a share ``a`` of the normal
    reaction, the vehicle balances when ``(1 - a)`` of the spring's force equals that push
    with the spring compressed by ``c``: ``K_n (depth_plan - c) = (1 - a)(F_0 + k c)``; at
    ``a = 1`` the holder sits at the planned depth (``c = depth_plan``). That force is ramped
    in along the push by the smootherstep of ``depth / depth_plan`` (the planner's model of
    the transition, which the joints' jerk limit needs).
    """
    k_n = (n_in * n_in) @ np.asarray(position.kp_n_per_m, dtype=float)
    k_n = k_n + position.contact_kp_extra_n_per_m
    f0, k = model.spring_preload_n, model.spring_stiffness_n_per_m
    if position.contact_observer_rad_s <= 0.0:
        return np.minimum(k_n * depth + position.contact_force_n, f0)
    b = 1.0 - position.contact_observer_fraction
    c = np.where(
        b > 0.0,
        (k_n * depth_plan + position.contact_force_n - b * f0) / (k_n + b * k),
        depth_plan + position.contact_force_n / k_n,
    )
    full = f0 + k * np.maximum(c, 0.0)
    x = np.clip(depth / depth_plan, 0.0, 1.0)
    return full * x**3 * (10.0 + x * (6.0 * x - 15.0))


def check_trajectory(
    traj, model, robot_cfg, mission, ref_limits, position, min_rate_hz=100.0
) -> Report:
    """Every knot of ``traj`` against the mission's constraints; ``position`` the position
    control config, for the steady push in contact (:func:`steady_push`)."""
    rep = Report()
    tol = mission.tolerances
    pipe = PipeGeom(mission)
    t = traj.t_s
    R = quat_to_rot(traj.q_W_R)
    R_E = quat_to_rot(traj.q_W_E)
    R_I = quat_to_rot(traj.q_W_I)
    c = traj.in_contact
    depth_plan = mission.contact.preload_depth_m

    # sample rate
    dt_max = float(np.diff(t).max())
    rep.figures["max_knot_interval_s"] = dt_max
    if dt_max > 1.0 / min_rate_hz + 1e-9:
        i = int(np.argmax(np.diff(t)))
        rep.fail("sample_rate", i, t[i], f"{dt_max * 1e3:.2f} ms between knots")

    # link side from the servo side: gravity, and in contact the steady push
    d = pipe.distance(traj.p_W_E)  # of the desired tip: -depth in contact
    n_in = pipe.inward_normal(traj.p_W_E)
    push = np.where(c, steady_push(model, position, n_in, np.maximum(-d, 0.0), depth_plan), 0.0)
    first, inv = unique_rows(R, traj.q_arm, push[:, None] * n_in)
    order = np.argsort(first)  # in time order: each knot starts from the previous one's sag
    q_u = np.empty((first.shape[0], 2))
    sag = None
    for u in order:
        i = first[u]
        q_u[u] = link_configuration(
            model, R[i], traj.q_arm[i], -push[i] * n_in[i] if c[i] else None, sag
        )
        sag = q_u[u] - traj.q_arm[i]
    q_link = q_u[inv]
    lo = model.q_min_rad + tol.joint_margin_rad - 1e-4
    hi = model.q_max_rad - tol.joint_margin_rad + 1e-4
    for name, q in (("servo", traj.q_arm), ("link", q_link)):
        bad = np.flatnonzero(np.any((q < lo) | (q > hi), axis=1))
        if bad.size:
            i = int(bad[0])
            rep.fail("joint_limits", i, t[i], f"{name} side {np.round(q[i], 3).tolist()}")
    # deflection: the desired tip is the sagged arm's
    first, inv = unique_rows(R, q_link)
    tip_R = np.array([ee_pose_W(model, np.zeros(3), R[i], q_link[i])[0] for i in first])[inv]
    tip_fk = traj.p_W_R + tip_R
    err = np.linalg.norm(tip_fk - traj.p_W_E, axis=1)
    rep.figures["max_deflection_error_m"] = float(err.max())
    bad = np.flatnonzero(err > 0.5e-3)
    if bad.size:
        i = int(bad[0])
        rep.fail("deflection", i, t[i], f"desired tip {err[i] * 1e3:.2f} mm from the sagged arm's")

    # contact geometry
    cosang = np.clip((R_E[:, :, 2] * n_in).sum(axis=1), -1.0, 1.0)
    perp = np.where(c, np.arccos(cosang), 0.0)
    rep.figures["worst_perpendicularity_deg"] = math.degrees(float(perp.max()))
    bad = np.flatnonzero(perp > math.radians(tol.perpendicularity_max_deg))
    if bad.size:
        i = int(bad[0])
        rep.fail("perpendicularity", i, t[i], f"{math.degrees(perp[i]):.2f} deg")
    flag_bad = np.flatnonzero(c != (d <= 1e-9))
    if flag_bad.size:
        i = int(flag_bad[0])
        rep.fail(
            "preload",
            i,
            t[i],
            f"in_contact {bool(c[i])} with the desired tip {d[i] * 1e3:.2f} mm out",
        )
    deepest = float(-d.min())
    rep.figures["deepest_desired_tip_m"] = deepest
    if deepest > depth_plan + 1e-6:
        i = int(np.argmin(d))
        rep.fail("preload", i, t[i], f"desired tip {deepest * 1e3:.2f} mm inside")
    zi = np.where(c, (R_I[:, :, 2] * n_in).sum(axis=1), 1.0)
    bad = np.flatnonzero(zi < math.cos(TOL["angle_rad"]))
    if bad.size:
        i = int(bad[0])
        rep.fail("interaction_frame", i, t[i], "z_I is not the inward normal")

    # input margin with the contact force between none and the spring's at the planned depth
    f_max = model.spring_preload_n + model.spring_stiffness_n_per_m * depth_plan
    tip_v = np.gradient(traj.p_W_E, t, axis=0)
    v_t = tip_v - (tip_v * n_in).sum(1, keepdims=True) * n_in
    sp = np.linalg.norm(v_t, axis=1, keepdims=True)
    dirn = np.where(sp > 1e-6, v_t / np.maximum(sp, 1e-12), 0.0)
    first, inv = unique_rows(R, q_link, traj.a_W_R, traj.domega_R, c, np.round(dirn, 6), n_in)
    margins = np.empty(first.shape[0])
    for u, i in enumerate(first):
        M11, M22 = inertia_blocks(model, q_link[i])
        dyn = np.concatenate([R[i].T @ (M11 @ traj.a_W_R[i]), M22 @ traj.domega_R[i]])
        forces = [None]
        if c[i]:
            friction = -mission.contact.friction_coeff * f_max * dirn[i]
            forces.append(-f_max * n_in[i] + friction)
        margins[u] = min(
            float(input_margin(model, static_wrench(model, R[i], q_link[i], f) + dyn))
            for f in forces
        )
    per_knot = margins[inv]
    i_worst = int(np.argmin(per_knot))
    worst = float(per_knot[i_worst])
    rep.figures["min_input_margin"] = worst
    if worst < tol.min_input_margin - TOL["margin"]:
        rep.fail("input_margin", i_worst, t[i_worst], f"{worst:.3f} < {tol.min_input_margin}")

    # clearances
    pts, rad = vehicle_points_R(model, robot_cfg.propeller.radius_m)
    pts_W = traj.p_W_R[:, None, :] + np.matmul(pts[None], np.swapaxes(R, 1, 2))
    clear = (pipe.distance(pts_W) - rad).min(axis=1)
    ground = (pts_W[..., 2] - rad).min(axis=1) - mission.site.ground_z_m
    first, inv = unique_rows(R, q_link)
    srt = np.argsort(inv, kind="stable")
    members = np.split(srt, np.cumsum(np.bincount(inv, minlength=first.shape[0]))[:-1])
    link_u = np.empty(first.shape[0])
    for u, i in enumerate(first):
        T = arm_transforms(model, q_link[i])
        chain = [T[0][:3, 3], T[1][:3, 3], T[2][:3, 3]]
        end = T[3][:3, 3] - robot_cfg.probe.length_m * T[3][:3, 2]
        chain.append(end)
        seg = []
        for a, b in itertools.pairwise(chain):
            m_ = max(2, int(np.linalg.norm(b - a) / 0.005))
            seg.append(a + np.linspace(0, 1, m_)[:, None] * (b - a))
        local = np.concatenate(seg) @ R[i].T
        # the same configuration at every knot that has it: all their positions at once
        P = traj.p_W_R[members[u]][:, None, :] + local[None]
        link_u[u] = pipe.distance(P).min() - LINK_RADIUS_M
    link = link_u[inv]
    for name, arr, need in (
        ("clearance", clear, tol.min_clearance_m),
        ("ground_clearance", ground, tol.min_clearance_m),
        ("link_clearance", link, tol.min_link_clearance_m),
    ):
        rep.figures[f"min_{name}_m"] = float(arr.min())
        bad = np.flatnonzero(arr < need - TOL["clearance_m"])
        if bad.size:
            i = int(bad[0])
            rep.fail(name, i, t[i], f"{arr[i] * 1e3:.1f} mm < {need * 1e3:.0f} mm")

    # rates from the positions
    _rates(rep, traj, R, ref_limits)
    return rep


def _rates(rep: Report, traj, R, lim) -> None:
    t = traj.t_s

    def d(x):
        return np.gradient(x, t, axis=0)

    v = d(traj.p_W_R)
    a = d(v)
    j = d(a)
    dq = d(traj.q_arm)
    ddq = d(dq)
    dddq = d(ddq)
    # body rates from the attitude: vee(R^T dR/dt)
    dR = d(R)
    W = np.einsum("nji,njk->nik", R, dR)
    w = 0.5 * np.stack(
        [W[:, 2, 1] - W[:, 1, 2], W[:, 0, 2] - W[:, 2, 0], W[:, 1, 0] - W[:, 0, 1]], 1
    )
    dw = d(w)
    jw = d(dw)
    checks = (
        ("velocity", np.abs(v) / lim.v_max_m_s),
        ("acceleration", np.abs(a) / lim.a_max_m_s2),
        ("jerk", np.abs(j) / lim.j_max_m_s3),
        ("body rate", np.linalg.norm(w, axis=1)[:, None] / lim.omega_max_rad_s),
        ("angular acceleration", np.linalg.norm(dw, axis=1)[:, None] / lim.alpha_max_rad_s2),
        ("angular jerk", np.linalg.norm(jw, axis=1)[:, None] / lim.jerk_ang_max_rad_s3),
        ("joint rate", np.abs(dq) / lim.dq_max_rad_s),
        ("joint acceleration", np.abs(ddq) / lim.ddq_max_rad_s2),
        ("joint jerk", np.abs(dddq) / lim.dddq_max_rad_s3),
    )
    for name, ratio in checks:
        r = ratio.max(axis=1)
        rep.figures[f"max_{name.replace(' ', '_')}_ratio"] = float(r.max())
        bad = np.flatnonzero(r > TOL["rate"])
        if bad.size:
            i = int(bad[0])
            rep.fail("rates", i, t[i], f"{name} {r[i]:.2f} x its limit")
    # the file's rates agree with its positions (the player interpolates with them)
    for name, given, est, scale in (
        ("v_W_R", traj.v_W_R, v, lim.v_max_m_s.max()),
        ("dq_arm", traj.dq_arm, dq, lim.dq_max_rad_s.max()),
        ("omega_R", traj.omega_R, w, lim.omega_max_rad_s),
    ):
        e = np.abs(given - est).max(axis=1) / scale
        rep.figures[f"{name}_consistency"] = float(e.max())
        bad = np.flatnonzero(e > 0.05)
        if bad.size:
            i = int(bad[0])
            rep.fail("rates", i, t[i], f"{name} differs from the positions' derivative")
