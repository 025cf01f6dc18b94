"""Schema of ``config/missions/*.yaml`` (``kind: mission``): one contact inspection of a pipe.

A mission says *what* to inspect and with which tolerances: the pipe as the site survey knows
it, the region of its surface to scan and the raster pattern, how the probe is put on and
slid over the surface, where the robot hovers before and after, and how the planner
(``flightstack plan``) resolves the robot's redundancy. It never holds what the inspection
must find (the weld's position).

**The site is described here only** (``pipe``, ``site``): the planner, the mission task, the
inspection's weld map and report read it from this file, and the flight log keeps it as
``meta['survey']`` (:func:`survey_record`, read back by :func:`survey_from_mapping`), so that
``flightstack analyze`` takes the weld map's coordinates from the survey the run flew.

Pipe coordinates (as in ``flightstack/inspection/pipe.py``): frame P with ``x_P`` along the
axis, ``R_W_P = Rz(axis_yaw) Ry(axis_pitch)``; **axial position** along ``x_P`` from the
pipe's centre, **angle** ``atan2(y_P, z_P)``: 0 deg on the top of a horizontal pipe, +90 deg
on the side of ``+y_P``. Degrees are used (and named ``_deg``) only in this file: the planner
works in radians.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

from ..core.validate import from_mapping, load_yaml, param, positive

Vec = tuple[float, ...]


@dataclass(frozen=True)
class PipeSurveyConfig:
    """The pipe as surveyed: its centre on the axis, the axis direction, size."""

    center_W_m: Vec = param("m", -100.0, 100.0, "pipe centre on its axis, in W", shape=(3,))
    axis_yaw_rad: float = param("rad", -math.pi, math.pi, "x_P = Rz(yaw) Ry(pitch) x_W")
    axis_pitch_rad: float = param(
        "rad",
        -1.0,
        1.0,
        "axis slope (the planner keeps the arm plane across the axis, so a "
        "near-vertical pipe is out of scope)",
    )
    diameter_m: float = positive("m", 3.0, "outer diameter")
    length_m: float = positive("m", 20.0, "length of the accessible section")


@dataclass(frozen=True)
class RegionConfig:
    """The part of the surface to scan, in pipe coordinates."""

    axial_range_m: Vec = param("m", -10.0, 10.0, "[min, max] axial position", shape=(2,))
    angular_range_deg: Vec = param("deg", -360.0, 360.0, "[min, max] angle", shape=(2,))

    def __post_init__(self) -> None:
        a, t = self.axial_range_m, self.angular_range_deg
        if not a[0] < a[1]:
            raise ValueError("axial_range_m: min must be below max")
        if not t[0] <= t[1] or t[1] - t[0] > 360.0:
            raise ValueError("angular_range_deg: expected min <= max within one turn")


@dataclass(frozen=True)
class PatternConfig:
    """The raster: parallel passes, alternating direction, ``spacing_m`` apart on the surface."""

    passes: int = param("-", 1, 50, "number of passes")
    spacing_m: float = positive("m", 1.0, "distance between passes on the surface")
    direction: Literal["axial", "circumferential"] = param(
        "-",
        doc="axial: passes along the axis (they cross a girth weld); circumferential: "
        "around it (they cross a longitudinal seam)",
    )
    start_axial: Literal["min", "max"] = param("-", doc="end of the axial range to start at")
    start_angular: Literal["min", "max"] = param("-", doc="end of the angular range to start at")


@dataclass(frozen=True)
class ContactConfig:
    """How the probe is put on, slid over and taken off the surface."""

    sliding_speed_m_s: float = positive("m/s", 0.2, "speed of the contact point on the surface")
    preload_depth_m: float = positive(
        "m",
        0.05,
        "the desired tip is planned this far inside the surface (the holder spring "
        "absorbs it; at most the spring stroke)",
    )
    standoff_m: float = positive(
        "m", 0.5, "pre-contact pose: the tip this far out along the normal"
    )
    approach_speed_m_s: float = positive("m/s", 0.1, "speed along the normal to and from contact")
    standoff_hold_s: float = param(
        "s", 0.0, 60.0, "hover at the pre-contact pose before pushing, and after taking off"
    )
    dwell_s: float = param("s", 0.0, 60.0, "hold at the first contact before sliding")
    friction_coeff: float = param(
        "-", 0.0, 1.5, "Coulomb coefficient of the tip on the pipe assumed for the wrench"
    )


@dataclass(frozen=True)
class HoverPoseConfig:
    """A hover pose before the approach or after the departure (arm folded, body level)."""

    p_W_R_m: Vec = param("m", -100.0, 100.0, "vehicle position", shape=(3,))
    yaw_rad: float = param("rad", -math.pi, math.pi, "vehicle heading (x_R towards the pipe)")
    q_arm_rad: Vec = param(
        "rad",
        -3.2,
        3.2,
        "arm joints, folded, link side (the arm as it hangs; the plan's "
        "q_arm is what the servos hold for it, the sag compensated)",
        shape=(2,),
    )
    hold_s: float = param("s", 0.0, 60.0, "hover this long at the pose")


@dataclass(frozen=True)
class SiteConfig:
    ground_z_m: float = param("m", -100.0, 100.0, "height of the floor in W")


@dataclass(frozen=True)
class TolerancesConfig:
    """Task tolerances and planning margins (checked on every sample of the plan, and on the
    closed loop the control-aware check simulates)."""

    perpendicularity_max_deg: float = positive("deg", 30.0, "probe axis to the surface normal")
    gap_max_m: float = positive("m", 0.01, "largest predicted air gap while in contact")
    tracking_max_m: float = positive("m", 0.1, "largest predicted tip error along the surface")
    free_space_tracking_max_m: float = positive(
        "m", 0.5, "largest predicted tip error away from the pipe (well inside the clearance)"
    )
    min_input_margin: float = param(
        "-", 0.0, 0.5, "propeller margin (fraction of the w^2 range) of the quasi-static wrench"
    )
    min_clearance_m: float = param("m", 0.0, 1.0, "vehicle (frame, propellers) to pipe/ground")
    min_link_clearance_m: float = param("m", 0.0, 1.0, "arm links to the pipe (probe excluded)")
    joint_margin_rad: float = param("rad", 0.0, 0.5, "distance kept from the joint limits")


@dataclass(frozen=True)
class StageSpacingConfig:
    pass_m: float = positive("m", 0.2, "redundancy stages along a pass at most this far apart")
    transition_m: float = positive("m", 0.2, "... along a transition")
    smoothing_m: float = param(
        "m", 0.0, 0.5, "the stages' free DoFs are smoothed by a Gaussian this wide along the path"
    )


@dataclass(frozen=True)
class GridConfig:
    """The discretised free DoFs of the global search (coarse grid; refined ``refine`` x)."""

    roll_about_probe_max_deg: float = param("deg", 0.0, 45.0, "|rho| range")
    roll_about_probe_step_deg: float = positive("deg", 45.0, "rho step")
    vehicle_pitch_max_deg: float = param("deg", 0.0, 45.0, "|pitch| range")
    vehicle_pitch_step_deg: float = positive("deg", 45.0, "pitch step")
    shoulder_step_deg: float = positive("deg", 45.0, "q1 step over its whole range")
    refine: int = param("-", 1, 8, "fine grid: the coarse steps divided by this")


@dataclass(frozen=True)
class WeightsConfig:
    """Cost of a configuration (per centimetre of path): what the redundancy is used for."""

    input_margin: float = param("-", 0.0, 1e3, "reward per unit of input margin")
    manipulability: float = param("-", 0.0, 1e3, "reward per unit of |sin q2|")
    energy: float = param("-", 0.0, 1e3, "cost per unit of sum w^3 / hover's")
    clearance: float = param("-", 0.0, 1e3, "cost of clearance below clearance_soft_m")
    clearance_soft_m: float = positive("m", 1.0, "clearance below which the cost grows")
    smoothness: float = param("-", 0.0, 1e3, "cost of one coarse grid step per centimetre")
    wake: float = param(
        "-", 0.0, 1e3, "cost of the pipe in a propeller's wake, per (depth / prop radius)^2"
    )
    wake_length_m: float = param("m", 0.0, 5.0, "length of the wake kept off the pipe")


@dataclass(frozen=True)
class FreeSpaceConfig:
    """RRT-Connect for the motions away from the pipe (arm folded <-> pre-contact)."""

    seed: int = param("-", 0, 2**31 - 1, "seed of the sampler (a plan is reproducible)")
    max_iterations: int = param("-", 1, 100000, "RRT-Connect extension rounds")
    step_m: float = positive("m", 2.0, "largest extension in the weighted configuration metric")
    resolution_m: float = positive("m", 0.5, "collision checks along an edge this far apart")
    shortcut_rounds: int = param("-", 0, 1000, "random shortcut attempts")
    joint_weight_m_per_rad: float = positive("m/rad", 2.0, "metric: a joint radian counts as this")
    box_margin_m: float = param("m", 0.0, 10.0, "sampling box: the poses' hull grown by this")


@dataclass(frozen=True)
class CheckConfig:
    """The control-aware check: the stack's controller on the nominal elastic model."""

    control_rate_hz: float = param("Hz", 50.0, 1000.0, "rate the controller is simulated at")
    physics_rate_hz: float = param("Hz", 100.0, 5000.0, "plant integration rate")
    fast_forward: bool = param(
        "-",
        doc="skip the steady middle of rigid translations once the loop has settled (the "
        "closed loop is then translation-invariant: the skipped part repeats the settled state)",
    )
    repair_attempts: int = param("-", 0, 10, "re-timings of failing segments before rejecting")
    slow_down: float = param("-", 0.05, 0.95, "speed factor of a failing segment per repair")


@dataclass(frozen=True)
class PlannerConfig:
    sample_hz: float = param("Hz", 100.0, 1000.0, "knots of the written trajectory")
    stages: StageSpacingConfig
    grid: GridConfig
    weights: WeightsConfig
    free_space: FreeSpaceConfig
    check: CheckConfig


@dataclass(frozen=True)
class MissionConfig:
    name: str = param("-", doc="mission name (written into the plan)")
    pipe: PipeSurveyConfig
    region: RegionConfig
    pattern: PatternConfig
    contact: ContactConfig
    approach: HoverPoseConfig
    departure: HoverPoseConfig
    site: SiteConfig
    tolerances: TolerancesConfig
    planner: PlannerConfig

    def __post_init__(self) -> None:
        half = 0.5 * self.pipe.length_m
        a0, a1 = self.region.axial_range_m
        if a0 < -half or a1 > half:
            raise ValueError(
                f"region.axial_range_m [{a0:g}, {a1:g}] leaves the pipe (axial +-{half:g} m)"
            )
        radius = 0.5 * self.pipe.diameter_m
        pat = self.pattern
        if pat.direction == "axial":
            extent = radius * math.radians(
                self.region.angular_range_deg[1] - self.region.angular_range_deg[0]
            )
            what = "angular range (as arc length)"
        else:
            extent = a1 - a0
            what = "axial range"
        span = (pat.passes - 1) * pat.spacing_m
        if span > extent + 1e-9:
            raise ValueError(
                f"pattern: {pat.passes} passes {pat.spacing_m:g} m apart span {span:.4f} m, more "
                f"than the region's {what} {extent:.4f} m"
            )
        if pat.passes > 1 and extent - span > pat.spacing_m + 1e-9:
            raise ValueError(
                f"pattern: {pat.passes} passes {pat.spacing_m:g} m apart leave "
                f"{extent - span:.4f} m "
                f"of the region's {what} unscanned, more than one spacing"
            )
        if self.planner.check.physics_rate_hz < self.planner.check.control_rate_hz:
            raise ValueError("planner.check: physics_rate_hz must be at least control_rate_hz")
        ratio = self.planner.check.physics_rate_hz / self.planner.check.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError("planner.check: physics_rate_hz must be a multiple of control_rate_hz")


def load_mission(path: str | Path) -> MissionConfig:
    """Load and validate a mission file; raise ConfigError naming the file and every bad key."""
    return load_yaml(MissionConfig, path, strip=("kind",))


# ---- the survey a run used, as its flight log keeps it ------------------------------------


@dataclass(frozen=True)
class SurveyRecord:
    """The site of a run (``meta['survey']`` of its flight log): the mission file's."""

    mission_file: str = param("-", doc="the mission file the site was read from")
    mission: str = param("-", doc="the mission's name")
    pipe: PipeSurveyConfig
    site: SiteConfig


def survey_record(mission: MissionConfig, mission_file: str | Path) -> dict[str, Any]:
    """The JSON-able record of the site of ``mission`` (read from ``mission_file``)."""
    pipe = asdict(mission.pipe)
    pipe["center_W_m"] = list(pipe["center_W_m"])
    return {
        "mission_file": str(mission_file),
        "mission": mission.name,
        "pipe": pipe,
        "site": asdict(mission.site),
    }


def pipe_text(pipe: PipeSurveyConfig) -> str:
    """The pipe on one line (a plan file's ``pipe`` metadata: the survey it was planned for)."""
    d = asdict(pipe)
    return " ".join(
        f"{k}={list(v) if isinstance(v, tuple) else v!r}".replace(" ", "") for k, v in d.items()
    )


def survey_from_mapping(data: Any, file: str = "<mapping>") -> SurveyRecord:
    """A survey record checked like a config file (errors name ``file`` and the key)."""
    return from_mapping(SurveyRecord, data, file)
