"""The trajectories the mission flies besides the plan (pure: the generators and the pipe).

- :func:`transfer`: from the hover after take-off to the plan's first pose.
- :func:`reapproach`: after a contact loss, off the surface to the stand-off along the normal,
  along the stand-off to where the scan resumes, push again, then the rest of the plan.
- :func:`retreat`: the failsafe's motion away from the pipe: the probe off the surface along
  the pipe's outward normal (``retreat_m`` out), a hold, then further away by ``backoff_m``
  (horizontally), then level, with the arm folded into its take-off pose, for the landing.

Every piece is a rest-to-rest ``goto`` of the generators at the ``control.reference``
limits. The reference tip: where the vehicle and arm move together (off and on the surface)
the tip keeps the offset from the rigid kinematics that the reference had (the planner's
elastic deflection); where the arm moves, the flight sequence's calibrated elastic tip
(:class:`~flightstack.control.flight_trajectories.TipModel`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..control.flight_trajectories import TipModel, tip_offset, waypoint_of, with_tip_offset
from ..model.robot_model import RobotModel
from ..model.so3 import quat_to_rot, rot_from_rpy, rot_to_quat, rpy_from_rot
from ..planning.pipe import Pipe
from ..reference.generators import MotionLimits, Waypoint, concatenate, goto, hover
from ..reference.trajectory import FIELDS, RefPoint, Trajectory
from .machine import REAPPROACH_SEGMENT, RETREAT_SEGMENT, TRANSFER_SEGMENT


@dataclass(frozen=True)
class Generators:
    model: RobotModel
    limits: MotionLimits
    sample_hz: float

    def goto(self, a: Waypoint, b: Waypoint, segment: int) -> Trajectory:
        return goto(self.model, a, b, self.limits, self.sample_hz, segment)

    def hold(self, a: Waypoint, duration_s: float, segment: int) -> Trajectory:
        return hover(self.model, a, duration_s, self.sample_hz, segment)

    def tip_offset(self, p: RefPoint) -> np.ndarray:
        return tip_offset(self.model, p)


def transfer(g: Generators, tip: TipModel, held: RefPoint, plan: Trajectory) -> Trajectory:
    """From the pose held to the plan's first knot."""
    tr = g.goto(waypoint_of(held), waypoint_of(plan.knot(0)), TRANSFER_SEGMENT)
    return tip.apply(tr)


def slice_from(traj: Trajectory, t_s: float) -> Trajectory:
    """``traj`` from its time ``t_s`` on (the sample at ``t_s``, then the later knots)."""
    t_s = min(max(t_s, traj.t0_s), float(traj.t_s[-2]))
    first = traj.sample(t_s)
    k = int(np.searchsorted(traj.t_s, t_s, side="right"))
    if traj.t_s[k] - t_s < 1e-6:
        k += 1
    cols = {}
    for name, _ in FIELDS:
        cols[name] = np.vstack([getattr(first, name)[None, :], getattr(traj, name)[k:]])
    return Trajectory(
        t_s=np.concatenate([[t_s], traj.t_s[k:]]),
        in_contact=np.concatenate([[first.in_contact], traj.in_contact[k:]]),
        segment=np.concatenate([[first.segment], traj.segment[k:]]),
        **cols,
    )


def _shifted(w: Waypoint, d_W: np.ndarray) -> Waypoint:
    return replace(w, p_W_R=w.p_W_R + d_W)


def _normal_in(p: RefPoint) -> np.ndarray:
    """The surface normal into the pipe at a contact reference (z of its interaction frame)."""
    return quat_to_rot(p.q_W_I)[:, 2]


def reapproach(
    g: Generators, held: RefPoint, plan: Trajectory, resume_at_s: float, off_m: float
) -> tuple[Trajectory, float]:
    """The re-approach trajectory and the offset ``t_traj - t_plan`` of its plan part.

    ``off_m`` is how far the vehicle backs off along the normal (the stand-off plus the
    planned depth)."""
    back = plan.sample(resume_at_s)
    a, b = waypoint_of(held), waypoint_of(back)
    a_off = _shifted(a, -off_m * _normal_in(held)) if held.in_contact else a
    b_off = _shifted(b, -off_m * _normal_in(back))
    off_held, off_back = g.tip_offset(held), g.tip_offset(back)
    parts = [
        with_tip_offset(g.goto(a, a_off, REAPPROACH_SEGMENT), off_held),
        with_tip_offset(g.goto(a_off, b_off, REAPPROACH_SEGMENT), off_back),
        with_tip_offset(g.goto(b_off, b, REAPPROACH_SEGMENT), off_back),
    ]
    rest = slice_from(plan, resume_at_s)
    prefix = concatenate(parts)
    traj = concatenate([prefix, rest])
    return traj, prefix.duration_s - resume_at_s


def retreat(
    g: Generators,
    tip: TipModel,
    held: RefPoint,
    pipe: Pipe,
    folded_q_arm: np.ndarray,
    retreat_m: float,
    hold_s: float,
    backoff_m: float,
    near_surface_m: float,
    descend_to_z_m: float | None = None,
    *,
    landing_clearance_m: float,
) -> Trajectory:
    """Away from the pipe from the pose held (see the module). With ``descend_to_z_m`` (the
    position is lost: every second on the inertial prediction counts), the fold and the
    descent to that height after the back-off are one motion, and the landing follows at
    once. The back-off is ``backoff_m``, or longer where the vertical landing after it would
    pass the vehicle's clearance cylinder (``model.body_radius_m``) closer than
    ``landing_clearance_m`` to the pipe (a probe on the top of the pipe: the vehicle is near
    above it); then it goes across the pipe's axis, away from it."""
    p_E = held.p_W_E
    to_axis = pipe.to_pipe(p_E)
    radial_P = np.array([0.0, to_axis[1], to_axis[2]])
    rho = float(np.linalg.norm(radial_P))
    n_out = pipe.R_W_P @ (radial_P / rho) if rho > 1e-6 else np.array([0.0, 0.0, 1.0])
    a = waypoint_of(held)
    off = g.tip_offset(held)
    parts = []
    gap = rho - pipe.radius_m
    if gap < near_surface_m:
        a_out = _shifted(a, (retreat_m - gap) * n_out)
        parts.append(with_tip_offset(g.goto(a, a_out, RETREAT_SEGMENT), off))
        a = a_out
    if descend_to_z_m is None:  # (position lost: the controller sinks during a hold, and
        # beside the pipe that passes the propellers along its side: 2 cm in the fault matrix)
        parts.append(with_tip_offset(g.hold(a, hold_s, RETREAT_SEGMENT), off))
    horiz = np.array([n_out[0], n_out[1], 0.0])
    if np.linalg.norm(horiz) < 1e-3:  # over the top: back off the way the vehicle looks from
        horiz = -quat_to_rot(a.q_W_R)[:, 0] * np.array([1.0, 1.0, 0.0])
    horiz /= np.linalg.norm(horiz)
    clear = pipe.radius_m + g.model.body_radius_m + landing_clearance_m
    horiz, backoff = _landing_backoff(pipe, a.p_W_R, horiz, backoff_m, clear)
    # Back off first, arm and attitude kept (the tip moves away with the vehicle), then level
    # and fold the arm where the probe is far from the pipe (folding first would swing the
    # tip back towards it).
    b = _shifted(a, backoff * horiz)
    yaw = rpy_from_rot(quat_to_rot(b.q_W_R))[2]
    level = rot_to_quat(rot_from_rpy(np.array([0.0, 0.0, yaw])))
    parts.append(with_tip_offset(g.goto(a, b, RETREAT_SEGMENT), off))
    if descend_to_z_m is None:
        away = Waypoint(b.p_W_R, level, np.asarray(folded_q_arm, float))
    else:
        # Position lost: the back-off still comes first (a descent started beside the pipe
        # passes the propellers along its side), then the fold and the descent in one motion.
        down = np.array([*b.p_W_R[:2], descend_to_z_m])
        away = Waypoint(down, level, np.asarray(folded_q_arm, float))
    fold = tip.apply(g.goto(b, away, RETREAT_SEGMENT))
    # The fold's tip is the calibrated elastic arm's; the parts before kept the reference's own
    # offset (the planner's deflection): fade the difference out along the fold, so that the
    # reference tip does not jump where the two meet.
    jump = parts[-1].p_W_E[-1] - fold.p_W_E[0]
    fade = 1.0 - (fold.t_s - fold.t0_s) / fold.duration_s
    parts.append(replace(fold, p_W_E=fold.p_W_E + fade[:, None] * jump))
    return concatenate(parts)


def _landing_backoff(
    pipe: Pipe, p_W_R: np.ndarray, horiz: np.ndarray, backoff_m: float, clear_m: float
) -> tuple[np.ndarray, float]:
    """The back-off's horizontal direction and length from ``p_W_R``: ``horiz`` and
    ``backoff_m`` if the vertical line through the end is ``clear_m`` from the pipe's axis
    (conservatively the whole line, not its ends), else across the axis, away from it, as
    far as needed."""
    n = np.cross([0.0, 0.0, 1.0], pipe.axis_W)  # horizontal, across the axis
    norm = float(np.linalg.norm(n))
    if norm < 1e-6:  # a vertical axis: any horizontal way is across it
        return horiz, backoff_m
    n /= norm
    d0 = float((p_W_R - pipe.center_W_m) @ n)
    if d0 < 0.0:
        n, d0 = -n, -d0  # n from the axis to the vehicle
    k = float(horiz @ n)
    if k >= 0.0 and d0 + backoff_m * k >= clear_m:
        return horiz, backoff_m
    if k < 0.5:  # mostly along the axis (or towards it): go across it
        horiz, k = n, 1.0
    return horiz, max(backoff_m, (clear_m - d0) / k)
