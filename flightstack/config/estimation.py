"""Schema of the ``estimation:`` section of ``config/stack.yaml``: the UKF and the
end-effector estimate (noise densities, gates, history length, health thresholds).

Noise densities are continuous-time (per square root of a hertz, i.e. the standard deviation
of one sample times the square root of the sample period); the filter discretises them with
the measured ``dt``. Angles are in radians everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from ..core.validate import from_mapping, param, positive, read_yaml

Vec = tuple[float, ...]


@dataclass(frozen=True)
class ImuModelConfig:
    gyro_noise_rad_s_sqrt_hz: float = positive("rad/s/sqrt(Hz)", 0.1, "gyro white-noise density")
    acc_noise_m_s2_sqrt_hz: float = positive(
        "m/s^2/sqrt(Hz)", 1.0, "accelerometer white-noise density (vibration included)"
    )
    gyro_bias_walk_rad_s_sqrt_s: float = positive("rad/s/sqrt(s)", 0.1, "gyro bias random walk")
    acc_bias_walk_m_s2_sqrt_s: float = positive("m/s^2/sqrt(s)", 1.0, "accel bias random walk")
    gyro_bias_max_rad_s: float = positive("rad/s", 1.0, "a larger gyro bias estimate is a fault")
    acc_bias_max_m_s2: float = positive("m/s^2", 5.0, "a larger accel bias estimate is a fault")
    dt_min_s: float = positive(
        "s", 0.1, "shortest prediction step (IMU intervals clamped up to it)"
    )
    dt_max_s: float = positive(
        "s", 0.1, "longest prediction step: longer intervals are sub-stepped"
    )
    gap_s: float = positive("s", 1.0, "an IMU sample interval above this raises IMU_GAP")
    stale_s: float = positive(
        "s", 10.0, "no IMU sample for this long: IMU_STALE at a tick, restart at the next sample"
    )
    covariance_every_n: int = param(
        "-",
        1,
        20,
        "the mean is predicted at every sample, the covariance (the unscented transform) over "
        "every n samples at once: 1 = at every sample",
    )
    predicts_per_tick_max: int = param(
        "-",
        1,
        100,
        "a tick that finds more IMU samples (a burst after a late link) averages them into "
        "this many predictions, each at most dt_max_s: the tick's cost stays bounded",
        default=2,
    )

    def __post_init__(self) -> None:
        if self.dt_min_s >= self.dt_max_s:
            raise ValueError("dt_min_s must be less than dt_max_s")
        if not self.dt_max_s <= self.gap_s <= self.stale_s:
            raise ValueError("expected dt_max_s <= gap_s <= stale_s")


@dataclass(frozen=True)
class MocapConfig:
    position_std_m: float = positive("m", 1.0, "vehicle MoCap position noise, per axis")
    attitude_std_rad: float = positive("rad", 1.0, "vehicle MoCap attitude noise, per axis")
    offset_R_m: Vec = param("m", -1.0, 1.0, "origin of the MoCap body othex in R", shape=(3,))
    gate_chi2: float = positive("-", 1000.0, "Mahalanobis^2 gate of the 6-D pose innovation")
    max_consecutive_rejects: int = param(
        "-", 1, 1000, "this many gated poses in a row re-initialise the filter from the next"
    )
    reinit_consistency_m: float = positive(
        "m",
        1.0,
        "... only if they lie within this RMS of one constant-velocity motion (the filter "
        "lost the vehicle); poses that scatter more are garbage and re-initialise nothing",
    )
    stale_s: float = positive("s", 10.0, "no fused vehicle MoCap for this long raises MOCAP_STALE")
    history_s: float = positive("s", 2.0, "IMU history kept for late poses; older ones are dropped")
    future_tolerance_s: float = param(
        "s", 0.0, 0.1, "capture times up to this far after the newest IMU sample are fused at it"
    )
    noise_adapt_window: int = param(
        "-", 0, 1000, "poses per median estimate of the actual MoCap noise (0: no adaptation)"
    )
    noise_scale_max: float = param(
        "-", 1.0, 1e6, "largest factor on the configured MoCap variances"
    )
    late_fusion: Literal["linear", "replay"] = param(
        "-",
        doc="linear: correction carried to now by the UKF's regressed transitions (cheap); "
        "replay: the UKF re-runs every stored IMU step (reference, cost grows with latency)",
    )


@dataclass(frozen=True)
class SigmaPointConfig:
    """Van der Merwe's scaled sigma points (filterpy ``MerweScaledSigmaPoints``)."""

    alpha: float = positive("-", 1.0, "spread of the sigma points")
    beta: float = param("-", 0.0, 10.0, "prior knowledge of the distribution (2 for Gaussian)")
    kappa: float = param("-", -10.0, 10.0, "secondary scaling")


@dataclass(frozen=True)
class InitConfig:
    position_std_m: float = positive("m", 10.0, "initial position uncertainty, per axis")
    velocity_std_m_s: float = positive("m/s", 10.0, "initial velocity uncertainty (v starts at 0)")
    attitude_std_rad: float = positive("rad", 1.0, "initial attitude uncertainty, per axis")
    gyro_bias_std_rad_s: float = positive("rad/s", 1.0, "initial gyro bias uncertainty")
    acc_bias_std_m_s2: float = positive("m/s^2", 5.0, "initial accel bias uncertainty")
    min_updates: int = param("-", 1, 10000, "fused poses before the state can be healthy")


@dataclass(frozen=True)
class HealthLimits:
    position_std_max_m: float = positive("m", 10.0, "above this 1-sigma: COVARIANCE_HIGH")
    velocity_std_max_m_s: float = positive("m/s", 10.0, "above this 1-sigma: COVARIANCE_HIGH")
    attitude_std_max_rad: float = positive("rad", 1.0, "above this 1-sigma: COVARIANCE_HIGH")
    report_period_s: float = positive("s", 10.0, "period of the report on the health topic")


@dataclass(frozen=True)
class EndEffectorConfig:
    position_std_m: float = positive("m", 1.0, "end-effector MoCap position noise, per axis")
    attitude_std_rad: float = positive("rad", 1.0, "end-effector MoCap attitude noise, per axis")
    deflection_walk_m_sqrt_s: float = positive(
        "m/sqrt(s)", 10.0, "random walk of the tip offset (how fast the deflection may change)"
    )
    rotation_walk_rad_sqrt_s: float = positive(
        "rad/sqrt(s)", 10.0, "random walk of the probe orientation offset"
    )
    deflection_max_m: float = positive("m", 1.0, "a larger measured offset is rejected as a glitch")
    gate_chi2: float = positive("-", 1000.0, "Mahalanobis^2 gate of the 3-D tip offset innovation")
    deflection_rate_tau_s: float = positive(
        "s", 1.0, "low-pass time constant of the tip offset's rate (the elastic part of v_W_E)"
    )
    stale_s: float = positive("s", 10.0, "no fused end-effector MoCap for this long: EE_STALE")
    arm_stale_s: float = positive("s", 10.0, "no arm state for this long: ARM_STALE")
    arm_extrapolation_max_s: float = param(
        "s", 0.0, 1.0, "joint positions are extrapolated with their rates at most this long"
    )


@dataclass(frozen=True)
class MocapOnlyConfig:
    """The IMU-free estimate (estimation/mocap_only.py) and the IMU fault judge
    (estimation/imu_fault.py) that decides when it is flown."""

    acc_noise_m_s2_sqrt_hz: float = positive(
        "m/s^2/sqrt(Hz)", 100.0, "white acceleration the wrench model misses (thrust spread)"
    )
    acc_disturbance_walk_m_s3_sqrt_hz: float = positive(
        "m/s^3/sqrt(Hz)", 1000.0, "how fast the unmodelled force changes (contact, gusts)"
    )
    ang_acc_noise_rad_s2_sqrt_hz: float = positive(
        "rad/s^2/sqrt(Hz)", 1000.0, "white angular acceleration the torque model misses"
    )
    ang_acc_disturbance_walk_rad_s3_sqrt_hz: float = positive(
        "rad/s^3/sqrt(Hz)", 10000.0, "how fast the unmodelled torque changes"
    )
    gate_chi2: float = positive("-", 1e6, "6-D normalised innovation above which a pose is gated")
    window: int = param("-", 2, 1000, "poses judged for consistency; as many to converge")
    nis_mean_max: float = positive(
        "-", 1e6, "mean normalised innovation (6 dof, 6 expected) of a consistent window"
    )
    restart_gap_s: float = positive("s", 10.0, "a longer gap between poses starts over")
    horizon_s: float = positive("s", 1.0, "longest extrapolation from the last pose")
    stale_s: float = positive("s", 10.0, "no pose for this long: not fit to fly on")
    stuck_samples: int = param(
        "-", 2, 100000, "IMU samples bit for bit identical in a row: the IMU is stuck"
    )
    late_s: float = positive(
        "s", 1.0, "the newest IMU sample older than this at a tick (for confirm_s): the IMU is late"
    )
    handback_s: float = param(
        "s", 0.0, 10.0, "a bridge ends once the UKF has been healthy again this long"
    )
    confirm_s: float = param(
        "s",
        0.0,
        10.0,
        "the UKF unhealthy or gating poses the IMU-free estimate accepts, this "
        "long: the IMU is faulty",
    )
    disagree_poses: int = param(
        "-",
        1,
        1000,
        "and this many vehicle poses in a row gated by the UKF, accepted by the IMU-free "
        "estimate: the IMU disagrees with the MoCap",
    )


@dataclass(frozen=True)
class EstimationConfig:
    kernel: Literal["compiled", "numpy"] = param(
        "-",
        doc="compiled: the UKF's prediction, pose update and late carry as compiled (numba) "
        "kernels, cheap enough for the 1 kHz wall clock; numpy: the reference implementation "
        "(the same results to rounding, tests/estimation/test_compiled.py)",
    )
    imu: ImuModelConfig
    mocap: MocapConfig
    sigma_points: SigmaPointConfig
    init: InitConfig
    health: HealthLimits
    end_effector: EndEffectorConfig
    mocap_only: MocapOnlyConfig

    def __post_init__(self) -> None:
        if self.mocap.history_s < 10 * self.imu.dt_max_s:
            raise ValueError("mocap.history_s must hold at least 10 IMU steps of imu.dt_max_s")


def load_estimation(data: object, file: str = "<estimation>") -> EstimationConfig:
    """Validate the ``estimation:`` mapping (already read from YAML) into the schema."""
    return from_mapping(EstimationConfig, data, file)


def load_estimation_file(path: str | Path) -> EstimationConfig:
    """Load the section from ``config/stack.yaml`` (its ``estimation:`` key) or from a file
    that holds only the section."""
    data = read_yaml(path)
    if isinstance(data, dict) and "estimation" in data:
        data = data["estimation"]
    return from_mapping(EstimationConfig, data, str(path))
