"""Gains and limits of the control laws as read-only float64 arrays (pure numpy).

Built once from the validated ``control`` section of ``config/stack.yaml`` (the schema is
:mod:`flightstack.config.control`; duck typing keeps this layer free of the config code, as
:func:`flightstack.model.build_model` does for the robot). Gains are the diagonals of the
paper's positive definite ``K`` matrices: position gains act on the axes of W, attitude gains
on the axes of R, arm gains per motor.

The integral limits are given in config as the largest wrench the integral may contribute
(N, N m): that is the quantity one can reason about (the expected model error, a contact
push, the wind). Here they become the bound on the integral state itself, ``limit / K_I``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .probe_tilt import TILT_OFF, TiltParams


def _ro(a: Any) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


def _state_bound(wrench_limit: Any, k_i: np.ndarray) -> np.ndarray:
    """Bound on an integral state whose gain is ``k_i``; unbounded (0 gain) stays at 0."""
    lim = np.asarray(wrench_limit, dtype=float)
    return _ro(np.where(k_i > 0.0, lim / np.where(k_i > 0.0, k_i, 1.0), 0.0))


@dataclass(frozen=True, eq=False)
class PositionParams:
    kp_n_per_m: np.ndarray  # (3,) K_P^P, W axes
    kd_n_s_per_m: np.ndarray  # (3,) K_P^D
    ki_n_per_m_s: np.ndarray  # (3,) K_P^I
    e_max_m: np.ndarray  # (3,) per-axis clamp of e_E before the gains
    ev_max_m_s: np.ndarray  # (3,) per-axis clamp of the velocity error
    sigma_max_m_s: np.ndarray  # (3,) per-axis bound of the integral state sigma
    epsilon_i_m: float  # dead-zone threshold along z_I
    derivative: str  # "vehicle" (displaced PD, the paper) or "end_effector" (comparison)
    epsilon_i_below_m: float = 0.0  # ... and below zero (0: the paper's one-sided zone)
    contact_force_n: float = 0.0  # push along z_I in contact, on top of the PID
    contact_force_ramp_s: float = 1.0  # ... ramped in over this
    observer_rad_s: float = 0.0  # in contact: external-force observer bandwidth (0: off)
    observer_fraction: float = 1.0  # ... share of the normal force change cancelled
    observer_limit_n: float = 0.0  # ... bound of the normal feed-forward
    observer_tangent_fraction: float = 0.0  # ... share of the tangential change cancelled
    contact_kp_extra_n_per_m: float = 0.0  # in contact: more K_P along z_I
    friction_coeff: float = 0.0  # ... Coulomb coefficient of the friction feed-forward
    contact_vehicle_kp_n_per_m: float = 0.0  # in contact: stiffness on the vehicle's excursion
    contact_vehicle_hold_s: float = 2.0  # ... from its own offset low-passed over this


@dataclass(frozen=True, eq=False)
class AttitudeParams:
    kp_nm_per_rad: np.ndarray  # (3,) K_R^P, R axes
    kd_nm_s_per_rad: np.ndarray  # (3,) K_R^D
    ki_nm_per_rad_s: np.ndarray  # (3,) K_R^I
    ew_max_rad_s: np.ndarray  # (3,) per-axis clamp of the rate error
    int_max_rad_s: np.ndarray  # (3,) per-axis bound of the integral of e_R


@dataclass(frozen=True, eq=False)
class ArmParams:
    kp_per_s: np.ndarray  # (2,) K_M^P on the motor-side position error
    e_max_rad: np.ndarray  # (2,) clamp of e_M before the gain
    tilt: TiltParams = TILT_OFF  # the probe-tilt correction (off unless configured)


@dataclass(frozen=True, eq=False)
class ControlParams:
    position: PositionParams
    attitude: AttitudeParams
    arm: ArmParams
    conditional_integration: bool  # freeze winding-up integrals while allocation saturates
    rigid_body_feedforward: bool  # add the nominal coupling terms (see control.controller)
    stale_s: float  # an input older than this is stale
    emergency_descent_m_s2: float  # open-loop descent acceleration when the state is lost
    inertial_sink_m_s: float  # position lost, attitude kept: sink at least this fast
    inertial_velocity_std_max_m_s: float  # ... using the velocity estimate below this 1-sigma
    inertial_attitude_std_max_rad: float  # ... and the attitude estimate below this 1-sigma
    mocap_only_attitude_bandwidth: float  # attitude w_n scale on the IMU-free estimate


def control_params(cfg: Any) -> ControlParams:
    """Arrays of a validated ``ControlConfig`` (or any object shaped like it)."""
    p, a, m = cfg.position, cfg.attitude, cfg.arm
    ki_p = _ro(p.ki_n_per_m_s)
    ki_a = _ro(a.ki_nm_per_rad_s)
    return ControlParams(
        position=PositionParams(
            kp_n_per_m=_ro(p.kp_n_per_m),
            kd_n_s_per_m=_ro(p.kd_n_s_per_m),
            ki_n_per_m_s=ki_p,
            e_max_m=_ro(p.error_limit_m),
            ev_max_m_s=_ro(p.velocity_error_limit_m_s),
            sigma_max_m_s=_state_bound(p.integral_limit_n, ki_p),
            epsilon_i_m=float(p.epsilon_i_m),
            epsilon_i_below_m=float(p.epsilon_i_below_m),
            derivative=str(p.derivative_feedback),
            contact_force_n=float(p.contact_force_n),
            contact_force_ramp_s=float(p.contact_force_ramp_s),
            observer_rad_s=float(p.contact_observer_rad_s),
            observer_fraction=float(p.contact_observer_fraction),
            observer_limit_n=float(p.contact_observer_limit_n),
            observer_tangent_fraction=float(p.contact_observer_tangent_fraction),
            contact_kp_extra_n_per_m=float(p.contact_kp_extra_n_per_m),
            friction_coeff=float(p.contact_friction_coeff),
            contact_vehicle_kp_n_per_m=float(p.contact_vehicle_kp_n_per_m),
            contact_vehicle_hold_s=float(p.contact_vehicle_hold_s),
        ),
        attitude=AttitudeParams(
            kp_nm_per_rad=_ro(a.kp_nm_per_rad),
            kd_nm_s_per_rad=_ro(a.kd_nm_s_per_rad),
            ki_nm_per_rad_s=ki_a,
            ew_max_rad_s=_ro(a.rate_error_limit_rad_s),
            int_max_rad_s=_state_bound(a.integral_limit_nm, ki_a),
        ),
        arm=ArmParams(
            kp_per_s=_ro(m.kp_per_s),
            e_max_rad=_ro(m.error_limit_rad),
            tilt=TiltParams(
                float(m.tilt_ki_per_s),
                float(m.tilt_rate_max_rad_s),
                float(m.tilt_limit_rad),
                float(m.tilt_still_rad_s),
            ),
        ),
        conditional_integration=bool(cfg.anti_windup.conditional_integration),
        rigid_body_feedforward=bool(cfg.feedforward.rigid_body),
        stale_s=float(cfg.safety.stale_s),
        emergency_descent_m_s2=float(cfg.safety.emergency_descent_m_s2),
        inertial_sink_m_s=float(cfg.safety.inertial_sink_m_s),
        inertial_velocity_std_max_m_s=float(cfg.safety.inertial_velocity_std_max_m_s),
        inertial_attitude_std_max_rad=float(cfg.safety.inertial_attitude_std_max_rad),
        mocap_only_attitude_bandwidth=float(cfg.safety.mocap_only_attitude_bandwidth),
    )


def mocap_only_params(p: ControlParams) -> ControlParams:
    """``p`` with the attitude loop slowed for the IMU-free estimate: K_R^P x s^2, K_R^D x s
    (natural frequency x s, the same damping), the rest unchanged."""
    s = p.mocap_only_attitude_bandwidth
    a = p.attitude
    att = replace(
        a, kp_nm_per_rad=_ro(a.kp_nm_per_rad * s * s), kd_nm_s_per_rad=_ro(a.kd_nm_s_per_rad * s)
    )
    return replace(p, attitude=att)
