"""Schema of the ``mission`` section of ``config/stack.yaml``: how the daemon flies a mission.

The mission *file* (``config/missions/*.yaml``, :mod:`.mission`) says what to inspect; this
section says how the onboard mission task runs it: where the plan comes from, the preflight
checks, the contact supervision and the failsafes' thresholds (``flightstack/mission/``,
``docs/mission.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..core.validate import param, positive


@dataclass(frozen=True)
class PreflightConfig:
    window_s: float = positive("s", 10.0, "link rates are measured over this window")
    min_rate_ratio: float = param(
        "-", 0.0, 1.0, "a link is alive at this fraction of its rate or more", lo_open=True
    )
    mocap_rate_hz: float = positive(
        "Hz", 1000.0, "MoCap rate the check expects (the slowest the stack is tuned for)"
    )
    position_std_max_m: float = positive("m", 1.0, "estimator converged: position std below this")
    attitude_std_max_rad: float = positive("rad", 1.0, "... and attitude std below this")
    hold_s: float = param("s", 0.0, 60.0, "every check passes for this long before the start")
    timeout_s: float = positive("s", 600.0, "checks still failing after this: the mission aborts")


@dataclass(frozen=True)
class ContactConfig:
    timeout_s: float = positive(
        "s", 60.0, "the EC must say contact within this after the planned push has ended"
    )
    lost_s: float = positive("s", 10.0, "no EC contact for this long during the scan: contact lost")
    reapproaches: int = param("-", 0, 5, "re-approaches after a contact loss before an abort")
    resume_back_s: float = param(
        "s", 0.0, 30.0, "a re-approach resumes the scan this long before the loss"
    )


@dataclass(frozen=True)
class FailsafeConfig:
    mocap_lost_s: float = positive("s", 5.0, "no MoCap of the vehicle for this long: failsafe")
    estimator_unhealthy_s: float = positive("s", 5.0, "state not healthy for this long: failsafe")
    tk3_lost_s: float = positive("s", 5.0, "IMU frames missing for this long: the tk3 link is lost")
    arm_lost_s: float = positive("s", 5.0, "arm state stale, not ok or in error for this long")
    ec_lost_s: float = positive("s", 5.0, "no EC sample for this long: the instrument is lost")
    battery_low_v: float = param("V", 0.0, 60.0, "battery below this (for battery_low_s): land")
    battery_low_s: float = positive("s", 60.0, "see battery_low_v (load transients are shorter)")
    motor_telemetry_s: float = positive(
        "s", 60.0, "a motor's telemetry below its rate this long: land (it may have stopped)"
    )
    overrun_ratio_max: float = param(
        "-", 0.0, 1.0, "executive ticks late (slips) above this fraction ...", lo_open=True
    )
    overrun_stall_max_s: float = positive(
        "s", 10.0, "... or a tick started this late (the loop away from its schedule) ..."
    )
    overrun_sustained_s: float = positive(
        "s", 600.0, "... in every executive report over this long (report times): failsafe"
    )
    log_failure: Literal["land", "continue"] = param(
        "-", doc="a flight-log write failure in flight: land (failsafe) or continue (warning)"
    )
    retreat_m: float = positive(
        "m", 1.0, "failsafe: the probe backs off the surface this far first"
    )
    retreat_hold_s: float = param("s", 0.0, 60.0, "then the vehicle holds this long")
    backoff_m: float = param(
        "m", 0.0, 3.0, "then moves this much further from the pipe, arm folded, and lands"
    )
    near_surface_m: float = positive("m", 1.0, "a tip closer than this to the pipe retreats first")
    landing_clearance_m: float = param(
        "m", 0.0, 1.0, "the back-off ends with the landing's cylinder this far from the pipe"
    )


@dataclass(frozen=True)
class MissionRunConfig:
    mission_file: str = param("-", doc="the mission (kind: mission), from the cwd")
    plan_file: str = param(
        "-", doc="trajectory from `flightstack plan`; empty: planned at start-up"
    )
    auto_start: bool = param(
        "-", doc="true: start by itself once the daemon runs (SITL); false: wait for a command"
    )
    start_tolerance_m: float = positive(
        "m", 1.0, "the plan's first pose closer than this to the hover: no transfer flown"
    )
    preflight: PreflightConfig
    contact: ContactConfig
    failsafe: FailsafeConfig
