"""Estimator status bits (``State.flags``, ``ComponentHealth.flags`` of component "ukf") and
the rules that make the state healthy.

A set bit is a problem or a transient condition (the table: docs/estimation.md). The state is
healthy when none of ``UNHEALTHY`` is set (a rejected or late pose alone is not unhealthy; the
end-effector bits concern ``ee`` only); the report level is FAILED on ``FATAL``, DEGRADED on
any other bit, OK otherwise.
"""

from __future__ import annotations

from enum import IntFlag


class Flag(IntFlag):
    NOT_INITIALISED = 1 << 0  # no state yet: waiting for the first (or next) pose
    CONVERGING = 1 << 1  # fewer than init.min_updates poses fused since initialised
    MOCAP_STALE = 1 << 2  # no vehicle pose fused for mocap.stale_s
    IMU_STALE = 1 << 3  # no IMU sample for imu.stale_s
    IMU_GAP = 1 << 4  # an IMU interval exceeded imu.gap_s; cleared by the next pose
    COVARIANCE_HIGH = 1 << 5  # a 1-sigma above its health limit
    NAN_RESET = 1 << 6  # a NaN/Inf or broken covariance reset the filter
    MOCAP_REJECTED = 1 << 7  # the last vehicle pose was gated out
    MOCAP_TOO_LATE = 1 << 8  # the last vehicle pose was older than the history
    BIAS_LIMIT = 1 << 9  # a bias estimate exceeds its maximum
    EE_NOT_INITIALISED = 1 << 10  # no end-effector pose fused yet
    EE_STALE = 1 << 11  # no end-effector pose for end_effector.stale_s
    EE_REJECTED = 1 << 12  # the last end-effector pose was gated out
    ARM_STALE = 1 << 13  # no arm state for end_effector.arm_stale_s
    MOCAP_NOISE_ADAPTED = 1 << 14  # MoCap variances scaled up to the noise seen
    IMU_FAULT = 1 << 15  # the IMU judged faulty (imu_fault), latched
    MOCAP_ONLY = 1 << 16  # the state is the IMU-free estimate (mocap_only)


UNHEALTHY = (
    Flag.NOT_INITIALISED
    | Flag.CONVERGING
    | Flag.MOCAP_STALE
    | Flag.IMU_STALE
    | Flag.IMU_GAP
    | Flag.COVARIANCE_HIGH
    | Flag.NAN_RESET
    | Flag.BIAS_LIMIT
)
FATAL = Flag.NOT_INITIALISED | Flag.NAN_RESET

LEVEL_OK, LEVEL_DEGRADED, LEVEL_FAILED = 0, 1, 2  # as ComponentHealth.OK/DEGRADED/FAILED


_UNHEALTHY_BITS, _FATAL_BITS = int(UNHEALTHY), int(FATAL)  # plain ints: cheap at 1 kHz


def is_healthy(flags: int) -> bool:
    return not (flags & _UNHEALTHY_BITS)


def level(flags: int) -> int:
    if flags & _FATAL_BITS:
        return LEVEL_FAILED
    return LEVEL_DEGRADED if flags else LEVEL_OK


def describe(flags: int) -> str:
    """Short text for the report: the names of the set bits, or "ok"."""
    if not flags:
        return "ok"
    names = [f.name.lower() for f in Flag if flags & f and f.name]
    return " ".join(names)
