"""The planner: a mission in, a checked nominal trajectory of every DoF out (pure).

1. **Path** (:mod:`.path`): the raster on the surface, probe along the inward normal, the
   desired tip ``preload_depth`` inside it.
2. **Redundancy, globally** (:mod:`.redundancy`): a dynamic program over the path's stages
   chooses the free DoFs (roll about the probe, vehicle pitch, shoulder) for the whole scan.
3. **Continuous path**: the stage values smoothed and splined along the path; every
   configuration is rebuilt exactly perpendicular from them (:mod:`.configuration`).
4. **Segments**: approach hover -> free-space motion (arm folded -> pre-contact pose at the
   stand-off; RRT-Connect, :mod:`.freespace`) -> push along the normal to the preload depth ->
   dwell -> passes and transitions -> take-off along the normal -> free space -> departure
   hover; each timed under every DoF's limits (:mod:`.timing`, the generators' ``goto``).
5. **Knots** (:mod:`.assemble`): servo-side joints compensating the elastic sag, frames.
6. **Validation** of every knot (:mod:`.validate`).
7. **Control-aware check** (:mod:`.check`): the stack's controller on the nominal elastic
   robot; segments whose predicted errors break the task tolerances are slowed down and
   checked again, up to ``repair_attempts``, else the plan is rejected.

Every failure is a :class:`.errors.PlanningError` naming the constraint and where.
Progress is reported through an optional ``progress(stage: str)`` callable (no I/O here).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..control.params import control_params
from ..model.planar import ArmPlane, arm_plane
from ..model.robot_model import RobotModel
from ..model.so3 import rot_from_rpy
from ..reference.generators import MotionLimits
from ..reference.trajectory import Trajectory
from . import check as chk
from .assemble import Knots, concatenate_parts, to_trajectory
from .collision import vehicle_spheres
from .configuration import level_frame
from .errors import PlanningError, Where
from .freespace import Config, FreeSpace, FreeSpaceLimits, RrtSettings, plan_free, why_blocked
from .parallel import Background
from .path import PathSamples, raster, sample_path
from .pipe import Pipe
from .redundancy import (
    Grid,
    Preferences,
    Requirements,
    Resolution,
    Scene,
    StageLoads,
    resolve,
    tip_forces_W,
)
from .segments import ContactPath, free_knot, goto_chain
from .summary import check_text, plan_summary
from .timing import Part, hold, last_knot, time_segment
from .validate import KnotFigures, first_violation, knot_figures

JOINT_HEADROOM = 0.9
CONTACT_SEGMENTS = ("contact", "take-off")  # the pushes along the normal
BUFFER = {"margin": 0.01, "clearance_m": 0.005, "joint_rad": 0.01}
MAX_SLOWDOWNS = 5
FREE_SPACE_SEGMENTS = ("approach", "departure")  # timed motions whose poses keep the margin


@dataclass(frozen=True, eq=False)
class Plan:
    trajectory: Trajectory  # what the reference player plays (servo-side joints)
    knots: Knots  # the same knots, link side, with the contact-path data
    segment_names: tuple[str, ...]  # by segment id
    figures: KnotFigures  # per-knot constraint figures
    stages: PathSamples  # the redundancy stages
    resolution: Resolution  # the free DoFs chosen at the stages
    check: chk.CheckResult | None
    repairs: tuple[str, ...]  # what the control-aware check changed
    summary: dict[str, Any]
    free_space: dict[str, dict]  # RRT statistics per free-space motion
    pipe: Pipe
    arm: ArmPlane
    rotors_R: np.ndarray  # (6, 3) propeller centres in R (for figures)
    requirements: Requirements


def _limits_scaled(lim: MotionLimits, f: float) -> MotionLimits:
    """Limits of the same motion played ``f`` times slower (time scaled by ``1/f``)."""
    return replace(
        lim,
        v_max_m_s=lim.v_max_m_s * f,
        a_max_m_s2=lim.a_max_m_s2 * f * f,
        j_max_m_s3=lim.j_max_m_s3 * f**3,
        omega_max_rad_s=lim.omega_max_rad_s * f,
        alpha_max_rad_s2=lim.alpha_max_rad_s2 * f * f,
        jerk_ang_max_rad_s3=lim.jerk_ang_max_rad_s3 * f**3,
        dq_max_rad_s=lim.dq_max_rad_s * f,
        ddq_max_rad_s2=lim.ddq_max_rad_s2 * f * f,
        dddq_max_rad_s3=lim.dddq_max_rad_s3 * f**3,
    )


class Planner:
    """One mission on one robot with one controller configuration."""

    def __init__(
        self,
        model: RobotModel,
        robot_cfg: Any,
        control_cfg: Any,
        mission: Any,
        progress: Callable[[str], None] | None = None,
        parallel: bool = False,
    ):
        self.model, self.mission = model, mission
        self.control_cfg = control_cfg
        self.params = control_params(control_cfg)
        self.limits = MotionLimits.from_config(control_cfg.reference)
        # The servo-side joints add the rate of the elastic compensation (a few % of the
        # link-side rates): the link side is timed with headroom for it.
        self.timing_limits = replace(
            self.limits,
            dq_max_rad_s=self.limits.dq_max_rad_s * JOINT_HEADROOM,
            ddq_max_rad_s2=self.limits.ddq_max_rad_s2 * JOINT_HEADROOM,
            dddq_max_rad_s3=self.limits.dddq_max_rad_s3 * JOINT_HEADROOM,
        )
        self.progress = progress or (lambda _msg: None)
        # ``parallel``: the control-aware check runs beside the validation in a forked child
        # (.parallel). Off by default: the fork and its copy-on-write faults cost more than
        # the overlap saves unless a core is idle, and a daemon's process has threads.
        self.parallel = parallel
        ms = mission
        self.pipe = Pipe.from_survey(
            ms.pipe.center_W_m,
            ms.pipe.axis_yaw_rad,
            ms.pipe.axis_pitch_rad,
            ms.pipe.diameter_m,
            ms.pipe.length_m,
        )
        self.ap = arm_plane(model)
        self.scene = Scene(
            model=model,
            ap=self.ap,
            pipe=self.pipe,
            R0=level_frame(self.pipe, ms.approach.yaw_rad),
            spheres=vehicle_spheres(model, robot_cfg.propeller.radius_m),
            ground_z_m=ms.site.ground_z_m,
            probe_length_m=robot_cfg.probe.length_m,
            friction=ms.contact.friction_coeff,
            prop_radius_m=robot_cfg.propeller.radius_m,
            wake_length_m=ms.planner.weights.wake_length_m,
        )
        self.probe_radius_m = 0.5 * robot_cfg.probe.diameter_m
        t = ms.tolerances
        self.req = Requirements(
            t.min_input_margin, t.min_clearance_m, t.min_link_clearance_m, t.joint_margin_rad
        )
        w = ms.planner.weights
        self.pref = Preferences(
            w.input_margin, w.manipulability, w.energy, w.clearance, w.clearance_soft_m,
            w.smoothness, w.wake,
        )  # fmt: skip
        g = ms.planner.grid
        self.grid = Grid(
            math.radians(g.roll_about_probe_max_deg),
            math.radians(g.roll_about_probe_step_deg),
            math.radians(g.vehicle_pitch_max_deg),
            math.radians(g.vehicle_pitch_step_deg),
            math.radians(g.shoulder_step_deg),
            g.refine,
        )
        self.tol = chk.Tolerances(
            math.radians(t.perpendicularity_max_deg), t.gap_max_m, t.tracking_max_m,
            t.free_space_tracking_max_m,
        )  # fmt: skip
        c = ms.contact
        self.depth = c.preload_depth_m
        if self.depth > model.spring_stroke_m:
            raise PlanningError(
                "preload",
                Where("contact"),
                f"preload depth {self.depth:.3f} m exceeds the holder's stroke "
                f"{model.spring_stroke_m:.3f} m: the probe would sit on its end stop",
            )

    # -- contact forces -------------------------------------------------------------------
    def spring_force(self, depth: np.ndarray) -> np.ndarray:
        """The holder's force if the tip sat at the planned depth (the margin's, conservative)."""
        m = self.model
        d = np.clip(depth, 0.0, m.spring_stroke_m)
        return np.where(depth > 0.0, m.spring_preload_n + m.spring_stiffness_n_per_m * d, 0.0)

    def expected_force(self, depth: np.ndarray, n_in: np.ndarray) -> np.ndarray:
        """The steady push of the displaced PID: ``K_P`` along the normal on the depth error
        (the dead zone stops the normal integral) plus the controller's contact force
        feed-forward (ramped in over the planned depth, as the controller ramps it over the
        push), against the preloaded spring; with the contact observer both are amplified
        (see :mod:`flightstack.control.position`)."""
        pos = self.params.position
        kp = np.asarray(pos.kp_n_per_m)
        k_n = (n_in * n_in) @ kp + pos.contact_kp_extra_n_per_m
        m = self.model
        # the feed-forward ramps in over the push (the controller's ramp at the push's speed)
        x = np.clip(depth / self.depth, 0.0, 1.0) if self.depth > 0.0 else (depth > 0.0) * 1.0
        ramp = x * x * (3.0 - 2.0 * x)  # smoothstep, as the controller's
        push = np.where(depth > 0.0, k_n * depth + pos.contact_force_n * ramp, 0.0)
        if pos.observer_rad_s > 0.0:
            # The contact observer cancels a share a of the normal force change: the vehicle
            # is in balance when the remaining (1 - a) of the contact force equals the PID's
            # push, i.e. push and normal stiffness act 1 / (1 - a) times larger. That steady
            # force is ramped in whole along the push (smootherstep): the elastic compensation
            # of the joints follows the expected force, and the kinks of K_P x depth at the
            # surface and of the spring at its preload, 10 times larger, would be jerk steps.
            # With b = 1 - a: the spring compresses by c where K_P (depth - c) + F_c =
            # b (preload + k c), and at a = 1 (b = 0) the holder is regulated at the planned
            # depth (plus F_c / K_P): the spring's own force there is the push.
            b = 1.0 - pos.observer_fraction
            drive = k_n * self.depth + pos.contact_force_n  # the PID's push at zero compression
            pre, k_s = m.spring_preload_n, m.spring_stiffness_n_per_m
            den = k_n + b * k_s  # 0 only off the surface (no normal there)
            c = np.divide(
                np.maximum(drive - b * pre, 0.0), den, out=np.zeros_like(den), where=den > 0
            )
            f_full = np.where(drive > b * pre, pre + k_s * c, drive / b if b > 0.0 else pre)
            ramp2 = x * x * x * (10.0 + x * (6.0 * x - 15.0))
            return np.where(depth > 0.0, f_full * ramp2, 0.0)
        c = np.maximum(push - m.spring_preload_n, 0.0) / (k_n + m.spring_stiffness_n_per_m)
        return np.where(
            push > m.spring_preload_n, m.spring_preload_n + m.spring_stiffness_n_per_m * c, push
        )

    # -- the steps ----------------------------------------------------------------------
    def plan(self, frozen_arm: np.ndarray | None = None, run_check: bool = True) -> Plan:
        ms = self.mission
        frozen = None if frozen_arm is None else np.asarray(frozen_arm, dtype=float)
        self.progress("path")
        pieces = raster(
            self.pipe,
            ms.region.axial_range_m,
            tuple(math.radians(a) for a in ms.region.angular_range_deg),
            ms.pattern.passes,
            ms.pattern.spacing_m,
            ms.pattern.direction,
            ms.pattern.start_axial,
            ms.pattern.start_angular,
        )
        self.pieces = pieces
        self.path = path = ContactPath(
            self.ap, self.scene.R0, self.pipe, pieces, self.depth, ms.contact.standoff_m,
            ms.pattern.direction == "axial", frozen,
        )  # fmt: skip
        st = ms.planner.stages
        stages = sample_path(
            self.pipe, pieces, self.depth, {"pass": st.pass_m, "transition": st.transition_m}
        )
        self.progress(f"redundancy: {stages.n} stages")
        d = np.full(stages.n, self.depth)
        # the push lies between none (touching lightly; also the pre- and post-contact poses)
        # and the spring's at the planned depth: both ends are checked (the margin is concave
        # in the force, so they bound it)
        both = np.ones(stages.n, dtype=bool)
        loads = StageLoads(self.spring_force(d), self.expected_force(d, stages.n_in_W), both)
        rigid = np.array([path.rigid_piece(int(i)) for i in stages.piece]) & (
            np.arange(stages.n) > 0
        )
        try:
            res = resolve(
                self.scene, self._buffered(self.req), self.pref, self.grid, stages, loads,
                self._stage_where(stages), frozen, rigid,
            )  # fmt: skip
        except PlanningError as e:
            raise PlanningError(
                e.constraint,
                e.where,
                e.detail + f" [stage requirements include the planner's buffer {BUFFER}]",
            ) from None
        self.stages, self.res = stages, res
        path.set_stages(stages, res, st.smoothing_m)  # the ends do not depend on it
        self.progress("free space")
        push_L = ms.contact.standoff_m + self.depth
        pre = path.push_recon(0.0)(np.array([0.0]))
        post = path.takeoff_recon(path.length_m)(np.array([push_L]))
        fs = self._free_space()
        approach = self._hover_config(ms.approach)
        departure = self._hover_config(ms.departure)
        path_in, stats_in = self._rrt(fs, approach, _config(pre), "approach")
        path_out, stats_out = self._rrt(fs, _config(post), departure, "departure")
        factors: dict[str, float] = {}
        repairs: list[str] = []
        attempts = ms.planner.check.repair_attempts
        cc = ms.planner.check

        def start_check(knots, traj, names) -> Background:
            """The check of this trajectory, started beside its validation (.parallel)."""
            scan = [
                i
                for i, n in enumerate(names)
                if n == "dwell" or n.startswith(("pass", "transition"))
            ]
            free = [i for i, n in enumerate(names) if n not in CONTACT_SEGMENTS and i not in scan]

            def run() -> chk.CheckResult:
                return chk.simulate(
                    self.model, self.params, self.pipe, ms.contact.friction_coeff, traj,
                    knots.q_link[0], cc.control_rate_hz, cc.physics_rate_hz, cc.fast_forward,
                    np.array(scan), np.array(free),
                )  # fmt: skip

            return Background(run, parallel=self.parallel)

        for attempt in range(attempts + 1):
            self.progress("timing" if attempt == 0 else f"timing (repair {attempt})")
            knots, traj, fig, names, pending = self._build(
                path_in, path_out, factors, st.smoothing_m, start_check if run_check else None
            )
            if pending is None:
                result = None
                break
            self.progress("control-aware check")
            result = pending.result()
            bad = result.violations(self.tol)
            if not bad:
                break
            culprits = sorted({names[int(result.segment[i])] for _, i, _, _ in bad})
            fixable = [n for n in culprits if self._retimable(n)]
            if attempt == attempts or not fixable:
                what, i, value, limit = bad[0]
                raise PlanningError(
                    "control_check",
                    self._time_where(knots, names, float(result.t_s[i])),
                    check_text(what, value, limit, attempt),
                )
            for n in fixable:
                factors[n] = factors.get(n, 1.0) * cc.slow_down
            repairs.append(
                f"slowed {', '.join(fixable)} to "
                f"{', '.join(f'{factors[n]:.2f}' for n in fixable)}x: "
                + "; ".join(f"{w} {v:.4g} > {lim:.4g}" for w, _, v, lim in bad)
            )
        summary = plan_summary(knots, fig, res, result)
        return Plan(
            traj, knots, tuple(names), fig, stages, res, result, tuple(repairs), summary,
            {"approach": stats_in, "departure": stats_out}, self.pipe, self.ap,
            np.array(self.model.p_R_rotor_m), self.req,
        )  # fmt: skip

    def _build(self, path_in, path_out, factors, width: float, start_check=None):
        """Timed, assembled and validated knots, and the check of their trajectory started by
        ``start_check(knots, traj, names)`` before the validation (None without one; cancelled
        if the validation rejects the knots). If smoothing the stages' free DoFs makes a knot
        break a constraint the stages kept, the smoothing is halved (down to none: the
        spline through the stages' values) before the error is raised. A segment whose
        servo-side joint rates end up above their limits is slowed by 10 % (a few times)."""
        slowdowns = 0
        while True:
            self.path.set_stages(self.stages, self.res, width)
            parts, names = self._parts(path_in, path_out, factors)
            knots = concatenate_parts(parts)
            # the compensated sag: gravity and the normal push (friction, ~0.1 deg here and
            # switching direction at every corner, is left to the loop)
            f_n = self.expected_force(np.nan_to_num(knots.depth, nan=-1.0), knots.n_in)
            f_exp = np.where(knots.in_contact[:, None], -f_n[:, None] * knots.n_in, 0.0)
            traj = to_trajectory(self.model, self.ap, knots, f_exp, self.pipe.axis_W)
            pending = None if start_check is None else start_check(knots, traj, names)
            self.progress(f"validation: {knots.t.shape[0]} knots")
            try:
                fig = self._validate(knots, traj, names)
            except BaseException as e:
                if pending is not None:
                    pending.cancel()
                if not isinstance(e, PlanningError):
                    raise
                slower = e.constraint == "velocity_limits" or (
                    e.constraint == "input_margin" and e.where.piece in FREE_SPACE_SEGMENTS
                )
                if slower and slowdowns < MAX_SLOWDOWNS:
                    # the servo side's elastic compensation adds to the timed link-side rates;
                    # in free space the accelerations eat into the input margin (the poses
                    # keep it): this segment is played a little slower
                    slowdowns += 1
                    factors[e.where.piece] = factors.get(e.where.piece, 1.0) * 0.9
                    self.progress(f"validation: {e.detail} in {e.where.piece}; slower")
                    continue
                if width < 1e-4 or e.constraint == "velocity_limits":
                    raise
                width = 0.5 * width if width > 1e-3 else 0.0
                self.progress(f"validation: {e.constraint} at {e.where}; smoothing {width:.4f} m")
                continue
            return knots, traj, fig, names, pending

    # -- redundancy on a continuous path ---------------------------------------------------
    def _stage_where(self, s: PathSamples):
        def where(k: int) -> Where:
            return Where(
                self.pieces[int(s.piece[k])].name,
                sample=k,
                axial_m=float(s.s_m[k]),
                angle_deg=math.degrees(float(s.theta_rad[k])),
            )

        return where

    @staticmethod
    def _buffered(req: Requirements) -> Requirements:
        """The stages are planned with the requirements tightened by :data:`BUFFER`: the
        smoothing and the spline between stages must not cross the true ones (which the
        validation of every knot enforces)."""
        return Requirements(
            req.min_input_margin + BUFFER["margin"],
            req.min_clearance_m + BUFFER["clearance_m"],
            req.min_link_clearance_m + BUFFER["clearance_m"],
            req.joint_margin_rad + BUFFER["joint_rad"],
        )

    # -- free space ---------------------------------------------------------------------
    def _free_space(self) -> FreeSpace:
        ms = self.mission
        lim = FreeSpaceLimits(
            self.req.min_clearance_m,
            self.req.min_link_clearance_m,
            0.5 * ms.contact.standoff_m,
            self.req.joint_margin_rad,
            self.req.min_input_margin,
        )
        return FreeSpace(
            self.model, self.ap, self.pipe, self.scene.spheres, self.scene.ground_z_m,
            self.scene.probe_length_m, self.probe_radius_m, lim,
            ms.planner.free_space.joint_weight_m_per_rad, ms.planner.free_space.resolution_m,
        )  # fmt: skip

    def _hover_config(self, h) -> Config:
        R = rot_from_rpy(np.array([0.0, 0.0, h.yaw_rad]))
        return Config(np.array(h.p_W_R_m, dtype=float), R, np.array(h.q_arm_rad, dtype=float))

    def _rrt(self, fs: FreeSpace, a: Config, b: Config, name: str):
        poses = {
            "approach": ("approach hover pose", "pre-contact pose"),
            "departure": ("post-contact pose", "departure hover pose"),
        }[name]
        for cfg, pose in zip((a, b), poses, strict=True):
            bad = why_blocked(fs, cfg)
            if bad:
                # "probe" (the probe touching before the push) has no constraint name of its
                # own: it is free-space clearance
                constraint = "free_space" if bad[0] == "probe" else bad[0]
                raise PlanningError(
                    constraint, Where(name), f"the {pose} itself violates {', '.join(bad)}"
                )
        fsc = self.mission.planner.free_space
        rrt = RrtSettings(
            fsc.seed, fsc.max_iterations, fsc.step_m, fsc.shortcut_rounds, fsc.box_margin_m
        )
        path, stats = plan_free(fs, a, b, rrt)
        if not path:
            raise PlanningError(
                "free_space",
                Where(name),
                f"RRT-Connect found no collision-free motion in {stats['iterations']} "
                f"iterations ({stats['nodes']} nodes, {fs.checked} configurations checked)",
            )
        stats["waypoints"] = len(path)
        return path, stats

    # -- timing ------------------------------------------------------------------------------
    def _parts(self, path_in, path_out, factors: dict[str, float]) -> tuple[list[Part], list[str]]:
        ms, lim, hz = self.mission, self.timing_limits, self.mission.planner.sample_hz
        names: list[str] = []
        parts: list[Part] = []

        def add(name: str, build) -> Part:
            names.append(name)
            part = build(len(names) - 1)
            parts.append(part)
            return part

        def lim_of(name):
            return _limits_scaled(lim, factors.get(name, 1.0))

        def cap_of(name, v):
            return v * factors.get(name, 1.0)

        add(
            "approach hover",
            lambda sid: hold(free_knot(self.model, path_in[0]), ms.approach.hold_s, hz, sid),
        )
        add("approach", lambda sid: goto_chain(self.model, path_in, lim_of("approach"), hz, sid))
        add(
            "pre-contact",
            lambda sid: hold(last_knot(parts[-1]), ms.contact.standoff_hold_s, hz, sid),
        )
        push = self.path.push_recon(0.0)
        add("contact", lambda sid: time_segment(
            push, push.length, cap_of("contact", ms.contact.approach_speed_m_s), lim_of("contact"),
            hz, sid, lambda c: c["depth"] >= 0.0))  # fmt: skip
        add("dwell", lambda sid: hold(last_knot(parts[-1]), ms.contact.dwell_s, hz, sid))
        for i, pc in enumerate(self.pieces):
            L = pc.length_m(self.pipe)
            add(pc.name, lambda sid, i=i, L=L, n=pc.name: time_segment(
                self.path.piece_recon(i), L, cap_of(n, ms.contact.sliding_speed_m_s), lim_of(n),
                hz, sid, lambda c: np.ones(c["depth"].shape, dtype=bool)))  # fmt: skip
        off = self.path.takeoff_recon(self.path.length_m)
        add("take-off", lambda sid: time_segment(
            off, off.length, cap_of("take-off", ms.contact.approach_speed_m_s),
            lim_of("take-off"), hz, sid, lambda c: c["depth"] >= 0.0))  # fmt: skip
        add(
            "post-contact",
            lambda sid: hold(last_knot(parts[-1]), ms.contact.standoff_hold_s, hz, sid),
        )
        add("departure", lambda sid: goto_chain(self.model, path_out, lim_of("departure"), hz, sid))
        add(
            "departure hover",
            lambda sid: hold(free_knot(self.model, path_out[-1]), ms.departure.hold_s, hz, sid),
        )
        return parts, names

    @staticmethod
    def _retimable(name: str) -> bool:
        return not name.endswith(("hover", "-contact")) and name != "dwell"

    # -- validation and summary ---------------------------------------------------------
    def _validate(self, k: Knots, traj: Trajectory, names: list[str]) -> KnotFigures:
        f_marg = tip_forces_W(
            self.scene, _as_samples(k), self.spring_force(np.nan_to_num(k.depth, nan=-1.0))
        )
        f_marg = np.where(k.in_contact[:, None], f_marg, 0.0)
        fig = knot_figures(self.scene, k, traj, f_marg, self.limits, self.probe_radius_m)
        bad = first_violation(
            fig, self.req, 0.5 * self.mission.contact.standoff_m, self.tol.perpendicularity_max_rad
        )
        if bad is not None:
            constraint, i, text = bad
            raise PlanningError(constraint, self._knot_where(k, names, i), text)
        return fig

    def _knot_where(self, k: Knots, names, i: int) -> Where:
        name = names[int(k.segment[i])]
        if k.piece[i] >= 0 or not np.isnan(k.u[i]):
            s, th, _ = self.pipe.coordinates(k.tip[i] + self.depth * k.n_in[i])
            return Where(
                name, t_s=float(k.t[i]), axial_m=float(s), angle_deg=math.degrees(float(th))
            )
        return Where(name, t_s=float(k.t[i]))

    def _time_where(self, k: Knots, names, t: float) -> Where:
        i = int(np.clip(np.searchsorted(k.t, t), 0, k.t.shape[0] - 1))
        return self._knot_where(k, names, i)


def _config(c: dict) -> Config:
    return Config(c["p"][0], c["R"][0], c["q"][0])


def _as_samples(k: Knots) -> PathSamples:
    n = k.t.shape[0]
    z = np.zeros(n)
    return PathSamples(k.piece, k.u, z, z, k.tip, k.n_in, k.t_W)
