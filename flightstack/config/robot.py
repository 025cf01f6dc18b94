"""Schema of ``config/robot/*.yaml``: the nominal physical model of the aerial manipulator.

Frames: ``R`` is the vehicle body frame at the airframe CoM (x forward through the frontal
aperture, z up); the arm's base frame ``B`` is given by its position and roll-pitch-yaw in R.
Propeller speeds are in rev/s (``_hz``), as the motor controllers count them.

Cross-field checks (six rotors, unit axes, consistent speed limits, invertible ``J_AM``...)
run in ``__post_init__`` and raise ``ValueError``; the loader turns them into a
:class:`~flightstack.core.validate.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from ..core.validate import load_yaml, param, positive

Vec = tuple[float, ...]
Mat = tuple[tuple[float, ...], ...]

# Dynamixel model numbers answered by a Protocol 2.0 ping with the 2.0 firmware (e-Manual).
SERVO_MODEL_NUMBERS = {"MX-64": 311, "MX-28": 30}


@dataclass(frozen=True)
class VehicleConfig:
    mass_kg: float = positive("kg", 20.0, "airframe mass without arm, holder and probe")
    inertia_kg_m2: Mat = param(
        "kg m^2", -5.0, 5.0, "airframe inertia about its CoM, in R", shape=(3, 3)
    )
    diameter_m: float = positive("m", 3.0, "tip to tip, propellers included")
    height_m: float = positive("m", 2.0, "overall height, landing gear included")
    frame_radius_m: float = positive("m", 1.5, "centre to rotor axis")
    body_radius_m: float = positive("m", 2.0, "clearance cylinder radius, propellers included")
    body_height_m: float = positive("m", 2.0, "clearance cylinder height")
    body_center_R_m: Vec = param("m", -1.0, 1.0, "clearance cylinder centre in R", shape=(3,))

    def __post_init__(self) -> None:
        J = self.inertia_kg_m2
        if any(abs(J[i][j] - J[j][i]) > 1e-9 for i in range(3) for j in range(3)):
            raise ValueError("inertia_kg_m2 must be symmetric")
        if not _positive_definite_3x3(J):
            raise ValueError("inertia_kg_m2 must be positive definite")
        a, b, c = J[0][0], J[1][1], J[2][2]
        if a + b < c or b + c < a or a + c < b:  # holds for any real body
            raise ValueError("inertia_kg_m2 violates the triangle inequality of principal moments")
        if self.frame_radius_m >= self.diameter_m / 2:
            raise ValueError("frame_radius_m must be less than diameter_m / 2")


@dataclass(frozen=True)
class RotorConfig:
    position_R_m: Vec = param("m", -2.0, 2.0, "propeller centre in R", shape=(3,))
    axis_R: Vec = param("-", -1.0, 1.0, "unit thrust direction in R", shape=(3,))
    spin: Literal[1, -1] = param(
        "-", doc="+1: counter-clockwise seen from above (drag torque -spin*c_d*w^2*axis_R)"
    )

    def __post_init__(self) -> None:
        n = math.sqrt(sum(x * x for x in self.axis_R))
        if abs(n - 1.0) > 1e-6:
            raise ValueError(f"axis_R must be a unit vector (norm {n:.9f})")
        if self.axis_R[2] <= 0.0:
            raise ValueError("axis_R must point upwards (positive z component)")


@dataclass(frozen=True)
class PropellerConfig:
    thrust_coeff_n_per_hz2: float = positive("N/(rev/s)^2", 1.0, "thrust = c_f * w^2")
    drag_coeff_nm_per_hz2: float = positive("N m/(rev/s)^2", 0.1, "drag torque = c_d * w^2")
    speed_min_hz: float = param("rev/s", 0.0, 1000.0, "lowest commanded speed in flight")
    speed_max_hz: float = positive("rev/s", 1000.0, "highest commanded speed")
    time_constant_s: float = positive("s", 1.0, "first-order response of the speed loop")
    radius_m: float = positive("m", 1.0, "propeller radius")

    def __post_init__(self) -> None:
        if self.speed_min_hz >= self.speed_max_hz:
            raise ValueError("speed_min_hz must be less than speed_max_hz")


@dataclass(frozen=True)
class DHConfig:
    """Standard Denavit-Hartenberg: Rz(theta + offset) Tz(d) Tx(a) Rx(alpha)."""

    a_m: float = param("m", 0.0, 2.0, "link length along x_Ji")
    alpha_rad: float = param("rad", -math.pi, math.pi, "link twist about x_Ji")
    d_m: float = param("m", -2.0, 2.0, "offset along z_J(i-1)")
    theta_offset_rad: float = param("rad", -math.pi, math.pi, "joint angle at zero reading")


@dataclass(frozen=True)
class ServoConfig:
    model: Literal["MX-64", "MX-28"] = param("-", doc="Dynamixel model")
    model_number: int = param("-", 0, 65535, "model number answered to a ping")

    def __post_init__(self) -> None:
        if SERVO_MODEL_NUMBERS[self.model] != self.model_number:
            want = SERVO_MODEL_NUMBERS[self.model]
            raise ValueError(f"model_number of {self.model} (Protocol 2.0) is {want}")


@dataclass(frozen=True)
class ArmConfig:
    base_mass_kg: float = positive("kg", 5.0, "servos and bracket fixed at the arm base")
    base_position_R_m: Vec = param("m", -1.0, 1.0, "arm base frame origin in R", shape=(3,))
    base_rpy_R_rad: Vec = param("rad", -math.pi, math.pi, "R_R_B = Rz(y) Ry(p) Rx(r)", shape=(3,))
    dh: tuple[DHConfig, ...] = param("-", doc="one entry per joint")
    link_masses_kg: Vec = positive("kg", 5.0, "moving link masses", shape=(2,))
    link_com_ratio: Vec = param("-", 0.0, 1.0, "CoM fraction from joint i to link end", shape=(2,))
    joint_min_rad: Vec = param("rad", -math.pi, math.pi, "lower joint limits", shape=(2,))
    joint_max_rad: Vec = param("rad", -math.pi, math.pi, "upper joint limits", shape=(2,))
    j_am: Mat = param("-", -10.0, 10.0, "v_joint = J_AM v_motor", shape=(2, 2))
    motor_speed_max_rad_s: Vec = positive("rad/s", 50.0, "servo speed limits", shape=(2,))
    motor_accel_max_rad_s2: Vec = positive("rad/s^2", 1000.0, "servo accel limits", shape=(2,))
    servo_models: tuple[ServoConfig, ...] = param("-", doc="servo of joint 1, then joint 2")
    joint_stiffness_nm_per_rad: Vec = positive("N m/rad", 1e4, "nominal elasticity", shape=(2,))

    def __post_init__(self) -> None:
        if len(self.dh) != 2:
            raise ValueError(f"dh must list exactly 2 joints, got {len(self.dh)}")
        if len(self.servo_models) != 2:
            raise ValueError(
                f"servo_models must list exactly 2 servos, got {len(self.servo_models)}"
            )
        for i, (lo, hi) in enumerate(zip(self.joint_min_rad, self.joint_max_rad, strict=True)):
            if lo >= hi:
                raise ValueError(f"joint {i + 1}: joint_min_rad must be less than joint_max_rad")
        (a, b), (c, d) = self.j_am
        scale = max(abs(a), abs(b), abs(c), abs(d))
        if abs(a * d - b * c) <= 1e-6 * scale * scale:
            raise ValueError("j_am must be invertible")


@dataclass(frozen=True)
class HolderConfig:
    mass_kg: float = positive("kg", 2.0, "compliant slider and its spring")
    length_m: float = positive("m", 1.0, "end of the last link to the probe tip at preload")
    spring_stiffness_n_per_m: float = positive("N/m", 1e5, "compression spring rate")
    stroke_m: float = positive("m", 0.1, "travel between the end stops")
    preload_n: float = param("N", 0.0, 100.0, "spring force at zero compression")

    def __post_init__(self) -> None:
        if self.stroke_m >= self.length_m:
            raise ValueError("stroke_m must be less than length_m")


@dataclass(frozen=True)
class ProbeConfig:
    length_m: float = positive("m", 1.0, "pen probe body length")
    diameter_m: float = positive("m", 0.1, "pen probe body diameter")
    tip_radius_m: float = positive("m", 0.05, "contact sphere radius at the tip")
    mass_kg: float = positive("kg", 1.0, "probe mass")


@dataclass(frozen=True)
class RobotConfig:
    name: str = param("-", doc="robot name")
    vehicle: VehicleConfig = param("-")
    rotors: tuple[RotorConfig, ...] = param("-", doc="exactly six rotors")
    propeller: PropellerConfig = param("-")
    arm: ArmConfig = param("-")
    holder: HolderConfig = param("-")
    probe: ProbeConfig = param("-")

    def __post_init__(self) -> None:
        if len(self.rotors) != 6:
            raise ValueError(f"rotors must list exactly 6 rotors, got {len(self.rotors)}")
        # frame_radius_m is measured from the centre of the rotors' circle, which need not be
        # the CoM (the airframe may be balanced for the arm's working poses).
        cx, cy = _circumcentre(*(self.rotors[i].position_R_m for i in (0, 2, 4)))
        for i, r in enumerate(self.rotors):
            rad = math.hypot(r.position_R_m[0] - cx, r.position_R_m[1] - cy)
            if abs(rad - self.vehicle.frame_radius_m) > 0.01:
                raise ValueError(
                    f"rotors[{i}] is {rad:.3f} m from the centre of the rotors' circle, "
                    f"not vehicle.frame_radius_m = {self.vehicle.frame_radius_m} m"
                )
        reach = self.vehicle.frame_radius_m + self.propeller.radius_m
        if reach > self.vehicle.body_radius_m + 1e-9:
            raise ValueError("vehicle.body_radius_m must enclose the propellers")
        if sum(r.spin for r in self.rotors) != 0:
            raise ValueError("rotors must have as many +1 as -1 spins (yaw balance)")

    @property
    def total_mass_kg(self) -> float:
        a = self.arm
        return (
            self.vehicle.mass_kg
            + a.base_mass_kg
            + sum(a.link_masses_kg)
            + self.holder.mass_kg
            + self.probe.mass_kg
        )


def _circumcentre(a: Vec, b: Vec, c: Vec) -> tuple[float, float]:
    """Centre of the circle through three points, in the x-y plane (inf if collinear)."""
    d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    if d == 0.0:
        return math.inf, math.inf
    na, nb, nc = (p[0] ** 2 + p[1] ** 2 for p in (a, b, c))
    ux = (na * (b[1] - c[1]) + nb * (c[1] - a[1]) + nc * (a[1] - b[1])) / d
    uy = (na * (c[0] - b[0]) + nb * (a[0] - c[0]) + nc * (b[0] - a[0])) / d
    return ux, uy


def _positive_definite_3x3(J: Mat) -> bool:
    # Sylvester's criterion: leading principal minors all positive.
    m1 = J[0][0]
    m2 = J[0][0] * J[1][1] - J[0][1] * J[1][0]
    m3 = (
        J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1])
        - J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0])
        + J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0])
    )
    return m1 > 0 and m2 > 0 and m3 > 0


def load_robot(path: str | Path) -> RobotConfig:
    """Load and validate a robot file; raise ConfigError naming the file and every bad key."""
    return load_yaml(RobotConfig, path, strip=("kind",))
