"""Estimator status bits (``State.flags``, ``ComponentHealth.flags`` of component "ukf") and
the rules that make the state healthy.

Bit meanings (a set bit is a problem or a transient condition):

====  =====================  ====================================================================
bit   name                   set when
====  =====================  ====================================================================
0     NOT_INITIALISED        no state yet: waiting for the first (or next, after a reset) pose
1     CONVERGING             initialised, fewer than ``init.min_updates`` poses fused since
2     MOCAP_STALE            no vehicle pose fused for ``mocap.stale_s`` (capture time)
3     IMU_STALE              no IMU sample for ``imu.stale_s`` at the tick
4     IMU_GAP                an IMU interval exceeded ``imu.gap_s``; cleared by the next pose
5     COVARIANCE_HIGH        a position, velocity or attitude 1-sigma above its health limit
6     NAN_RESET              a NaN/Inf sample or state, or a broken covariance, reset the filter;
                             held until the re-initialised filter has converged
7     MOCAP_REJECTED         the last vehicle pose was gated out (Mahalanobis)
8     MOCAP_TOO_LATE         the last vehicle pose was older than the history (dropped)
9     BIAS_LIMIT             a bias estimate exceeds its configured maximum
10    EE_NOT_INITIALISED     no end-effector pose fused yet: the tip is rigid kinematics only
11    EE_STALE               no end-effector pose fused for ``end_effector.stale_s``
12    EE_REJECTED            the last end-effector pose was gated out
13    ARM_STALE              no arm state for ``end_effector.arm_stale_s`` (or none yet)
14    MOCAP_NOISE_ADAPTED    the MoCap noise seen in the innovations exceeds the configured
                             one: its variances are scaled up (see noise_scale)
15    IMU_FAULT              the IMU was judged faulty (imu_fault), latched for the flight
16    MOCAP_ONLY             the state is the IMU-free estimate (mocap_only): an IMU fault, or
                             a bridge while the UKF recovers from an IMU gap or reset
====  =====================  ====================================================================

``State.healthy`` is true when none of the vehicle bits 0-6 and 9 is set: the state is
initialised, converged, fresh and within its uncertainty limits. A rejected or too-late pose
alone does not make it unhealthy (staleness and covariance catch a lasting problem); the
end-effector bits (10-13) concern the ``ee`` topic only. With MOCAP_ONLY the vehicle bits are
the IMU-free estimate's: CONVERGING until it has converged, MOCAP_STALE when it has no fresh
pose, COVARIANCE_HIGH above the health limits.

Report level on ``health``: FAILED when NOT_INITIALISED or NAN_RESET, DEGRADED for any other
bit, OK otherwise.
"""

from __future__ import annotations

from enum import IntFlag


class Flag(IntFlag):
    NOT_INITIALISED = 1 << 0
    CONVERGING = 1 << 1
    MOCAP_STALE = 1 << 2
    IMU_STALE = 1 << 3
    IMU_GAP = 1 << 4
    COVARIANCE_HIGH = 1 << 5
    NAN_RESET = 1 << 6
    MOCAP_REJECTED = 1 << 7
    MOCAP_TOO_LATE = 1 << 8
    BIAS_LIMIT = 1 << 9
    EE_NOT_INITIALISED = 1 << 10
    EE_STALE = 1 << 11
    EE_REJECTED = 1 << 12
    ARM_STALE = 1 << 13
    MOCAP_NOISE_ADAPTED = 1 << 14
    IMU_FAULT = 1 << 15
    MOCAP_ONLY = 1 << 16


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
