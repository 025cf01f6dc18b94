"""Schema of the ``flight`` section of ``config/stack.yaml``: the flight sequence.

Motor start, take-off, hover, landing and motor stop (``flightstack/control/flight_sequence.py``,
``docs/flight.md``). The motion limits of the generated take-off and landing are the
``control.reference`` ones; the motor start ramp is the tk3 link's (``links.tk3``).

``auto_takeoff`` flies the whole sequence by itself once the stack is ready: for SITL and the
closed-loop tests, never for the robot (there a ``flight/command`` starts it).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..core.validate import param, positive


@dataclass(frozen=True)
class FlightConfig:
    auto_takeoff: bool = param(
        "-",
        doc="true: start the motors and take off by itself once ready, hover hover_time_s, "
        "land (SITL and tests only); false: wait for a command",
    )
    ready_time_s: float = positive(
        "s", 60.0, "state healthy, end-effector and arm fresh for this long before a start"
    )
    hover_height_m: float = positive("m", 10.0, "take-off climb above the pose on the ground")
    hover_time_s: float = param(
        "s", 0.0, 86400.0, "automatic sequence: time in hover before the landing"
    )
    motor_start_timeout_s: float = positive(
        "s", 120.0, "all six motors spinning and the input ramp done within this, else abort"
    )
    motor_stop_timeout_s: float = positive(
        "s", 60.0, "every motor stopped within this after STOP, else an emergency stop"
    )
    landed_speed_m_s: float = positive(
        "m/s", 1.0, "landed: speed below this for landed_time_s at the end of the descent"
    )
    landed_time_s: float = positive("s", 10.0, "see landed_speed_m_s")
    landed_timeout_s: float = positive(
        "s",
        60.0,
        "descent played and still not still after this: landed anyway (the legs are pressed "
        "down; a drifting velocity estimate must not keep the motors on)",
    )
    stale_s: float = positive("s", 5.0, "state, end-effector, arm or motor state older: not ready")
    start_tolerance_m: float = positive(
        "m", 1.0, "a trajectory handed to the sequence must start this close to the hover pose"
    )
    start_tolerance_rad: float = positive(
        "rad", 1.0, "... and its attitude and arm joints this close to those held"
    )
    propeller_loss_current_ratio: float = param(
        "-",
        0.01,
        0.9,
        "a spinning motor drawing less than this share of the others' current per speed^3 has "
        "lost its propeller (control/propeller_loss.py)",
    )
    propeller_loss_s: float = positive("s", 10.0, "... for this long")
    propeller_loss_speed_min_hz: float = positive(
        "rev/s", 1000.0, "motors slower than this are not judged (idle current dominates)"
    )
    stop_timeout_s: float = positive(
        "s", 600.0, "SIGTERM in the air: not on the ground this long after it, the motors stop"
    )
