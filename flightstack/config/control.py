# ruff: noqa: RUF009  (param() is this project's dataclasses.field wrapper, see core/validate.py)
"""Schema of the ``control`` section of ``config/stack.yaml``: gains, limits, safety, references.

The laws are the paper's (ARCHITECTURE.md, "Controller"); every gain is the diagonal of one
of its positive definite ``K`` matrices, in SI units named in the key. Position gains act on
the axes of W (``x, y, z``), attitude gains on the axes of the body frame R, arm gains per
servo (motor side). Integral limits are the largest force/torque the integral may add, which
is what one reasons about (model error, contact push, wind); the laws turn them into bounds
on the integral states.

Cross-field checks (``__post_init__``) raise ``ValueError``; the loader reports them with the
file and the key.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from ..core.validate import from_mapping, load_section, param, positive

Vec = tuple[float, ...]


def _nonneg(unit: str, hi: float, doc: str, n: int):
    return param(unit, 0.0, hi, doc, shape=(n,))


@dataclass(frozen=True)
class PositionControlConfig:
    """Displaced position PID (paper eq. 4), gains on the axes of W."""

    kp_n_per_m: Vec = _nonneg("N/m", 200.0, "K_P^P on the end-effector error e_E", 3)
    kd_n_s_per_m: Vec = _nonneg("N s/m", 200.0, "K_P^D on the velocity error", 3)
    ki_n_per_m_s: Vec = _nonneg("N/(m s)", 200.0, "K_P^I on the dead-zone integral sigma", 3)
    derivative_feedback: Literal["vehicle", "end_effector"] = param(
        "-",
        doc="vehicle: the paper's displaced PD (e_pR_dot = v_R^n - v_R); end_effector: the "
        "comparison variant (e_E_dot = v_E^d - v_E), unstable on the elastic arm",
    )
    epsilon_i_m: float = positive(
        "m", 0.1, "dead zone: no integration along z_I while 0 < e_n < this"
    )
    epsilon_i_below_m: float = param(
        "m",
        0.0,
        0.1,
        "dead zone below: no integration along z_I while -this < e_n <= 0 either (0: the "
        "paper's one-sided zone)",
    )
    contact_force_n: float = param(
        "N",
        0.0,
        20.0,
        "in contact: push this hard along z_I on top of the PID (0: the paper's law)",
    )
    contact_force_ramp_s: float = positive("s", 10.0, "the push ramps in over this once in contact")
    contact_observer_rad_s: float = param(
        "rad/s",
        0.0,
        10.0,
        "in contact: bandwidth of the external-force observer on the vehicle's momentum whose "
        "change since the contact began is fed forward (0: off, the paper's law)",
    )
    contact_observer_fraction: float = param(
        "-", 0.0, 1.0, "share of the change of the normal external force that is cancelled"
    )
    contact_observer_limit_n: float = param(
        "N", 0.0, 20.0, "largest |normal feed-forward| of the contact observer"
    )
    contact_observer_tangent_fraction: float = param(
        "-",
        0.0,
        1.0,
        "in flight with the observer: share of the change of the external force along the "
        "surface that is cancelled in contact",
    )
    contact_kp_extra_n_per_m: float = param(
        "N/m", 0.0, 200.0, "in contact: added to K_P along the surface normal z_I"
    )
    contact_friction_coeff: float = param(
        "-",
        0.0,
        1.0,
        "with the observer: Coulomb coefficient of the friction feed-forward along the "
        "planned sliding (0: none)",
    )
    contact_vehicle_kp_n_per_m: float = param(
        "N/m",
        0.0,
        200.0,
        "in contact: stiffness on the vehicle's excursion from its planned path, less the "
        "offset it settles at (0: off)",
    )
    contact_vehicle_hold_s: float = param(
        "s", 0.1, 30.0, "in contact: time constant of the vehicle offset the stiffness leaves"
    )
    error_limit_m: Vec = positive("m", 5.0, "per-axis clamp of e_E before the gains", 3)
    velocity_error_limit_m_s: Vec = positive("m/s", 10.0, "per-axis clamp of the velocity error", 3)
    integral_limit_n: Vec = _nonneg("N", 50.0, "largest |K_P^I sigma| per axis (anti-windup)", 3)


@dataclass(frozen=True)
class AttitudeControlConfig:
    """Attitude PID on SO(3) (paper eq. 3), gains on the axes of R."""

    kp_nm_per_rad: Vec = _nonneg("N m/rad", 100.0, "K_R^P on e_R", 3)
    kd_nm_s_per_rad: Vec = _nonneg("N m s/rad", 100.0, "K_R^D on the rate error", 3)
    ki_nm_per_rad_s: Vec = _nonneg("N m/(rad s)", 100.0, "K_R^I on the integral of e_R", 3)
    rate_error_limit_rad_s: Vec = positive("rad/s", 20.0, "per-axis clamp of the rate error", 3)
    integral_limit_nm: Vec = _nonneg("N m", 20.0, "largest |K_R^I int e_R| per axis", 3)


@dataclass(frozen=True)
class ArmControlConfig:
    """Joint-space arm law (paper eq. 2) on the servo (motor) side."""

    kp_per_s: Vec = _nonneg("1/s", 50.0, "K_M^P on the motor position error e_M", 2)
    error_limit_rad: Vec = positive("rad", 3.2, "per-motor clamp of e_M before the gain", 2)
    tilt_ki_per_s: float = param(
        "1/s",
        0.0,
        2.0,
        "in contact: integral gain of joint 2's correction on the measured probe tilt about "
        "the joint axis (0: off, the plan's sag compensation flown open loop)",
    )
    tilt_rate_max_rad_s: float = positive(
        "rad/s", 0.2, "largest rate of the tilt correction, integrating and returning to zero"
    )
    tilt_limit_rad: float = param("rad", 0.0, 0.35, "largest |tilt correction| of joint 2")
    tilt_still_rad_s: float = positive(
        "rad/s",
        1.0,
        "the tilt correction integrates only while every nominal joint rate is below this "
        "(the static sag, not the arm's response to the plan's joint motion)",
    )


@dataclass(frozen=True)
class AntiWindupConfig:
    conditional_integration: bool = param(
        "-", doc="while the allocation saturates, integrals may only unwind (shrink)"
    )


@dataclass(frozen=True)
class FeedforwardConfig:
    rigid_body: bool = param(
        "-",
        doc="add the nominal translation-rotation coupling and gyroscopic terms (not in the "
        "paper, which keeps only M11 and M22; false reproduces eqs. 3-4 exactly)",
    )


@dataclass(frozen=True)
class SafetyConfig:
    stale_s: float = positive("s", 5.0, "an input sampled longer ago than this is stale")
    emergency_descent_m_s2: float = param(
        "m/s^2", 0.0, 2.0, "open-loop descent acceleration when the state is stale or unhealthy"
    )
    inertial_sink_m_s: float = param(
        "m/s", 0.0, 1.0, "position lost, attitude kept: sink at least this fast (never climb)"
    )
    inertial_velocity_std_max_m_s: float = positive(
        "m/s", 5.0, "position lost: the velocity estimate is used while its 1-sigma is below this"
    )
    inertial_attitude_std_max_rad: float = positive(
        "rad", 1.0, "... and the attitude estimate while its 1-sigma is below this"
    )
    mocap_only_attitude_bandwidth: float = param(
        "-",
        0.1,
        1.0,
        "attitude loop's natural frequency scale while the state is the IMU-free estimate "
        "(K_R^P x s^2, K_R^D x s: the same damping); its rate is the MoCap's, differentiated",
    )
    motor_accel_max_hz_s: float = positive(
        "rev/s^2",
        10000.0,
        "no propeller command leads its motor by more than this times its time constant: "
        "the acceleration, and so the current, the ESCs are asked stays below their limit",
    )


@dataclass(frozen=True)
class ReferenceConfig:
    """Limits of the take-off, go-to and landing generators (straight lines, S-curves)."""

    sample_hz: float = param("Hz", 10.0, 1000.0, "sample rate of generated trajectories")
    v_max_m_s: Vec = positive("m/s", 5.0, "per-axis (W) speed limit", 3)
    a_max_m_s2: Vec = positive("m/s^2", 10.0, "per-axis (W) acceleration limit", 3)
    j_max_m_s3: Vec = positive("m/s^3", 100.0, "per-axis (W) jerk limit", 3)
    omega_max_rad_s: float = positive("rad/s", 5.0, "angular speed limit (norm)")
    alpha_max_rad_s2: float = positive("rad/s^2", 20.0, "angular acceleration limit (norm)")
    jerk_ang_max_rad_s3: float = positive("rad/s^3", 200.0, "angular jerk limit (norm)")
    dq_max_rad_s: Vec = positive("rad/s", 5.0, "joint speed limits", 2)
    ddq_max_rad_s2: Vec = positive("rad/s^2", 20.0, "joint acceleration limits", 2)
    dddq_max_rad_s3: Vec = positive("rad/s^3", 200.0, "joint jerk limits", 2)
    landing_speed_m_s: float = positive("m/s", 1.0, "vertical speed limit of the landing")
    touchdown_depth_m: float = param(
        "m", 0.0, 0.5, "landing target below the ground, so that the legs are pressed down"
    )


@dataclass(frozen=True)
class ControlConfig:
    position: PositionControlConfig
    attitude: AttitudeControlConfig
    arm: ArmControlConfig
    anti_windup: AntiWindupConfig
    feedforward: FeedforwardConfig
    safety: SafetyConfig
    reference: ReferenceConfig

    def __post_init__(self) -> None:
        if self.reference.landing_speed_m_s > self.reference.v_max_m_s[2]:
            raise ValueError("reference.landing_speed_m_s must not exceed reference.v_max_m_s[2]")


def control_from_mapping(data: Any, file: str = "<mapping>") -> ControlConfig:
    """Validate the mapping of the ``control`` section."""
    return from_mapping(ControlConfig, data, file)


def load_control(path: str | Path) -> ControlConfig:
    """The ``control`` section of a YAML file (``config/stack.yaml``)."""
    return load_section(ControlConfig, path, "control")
