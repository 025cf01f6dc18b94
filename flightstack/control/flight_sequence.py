"""The flight sequence as a pure state machine: motor start, take-off, hover, landing, stop.

::

    idle --TAKEOFF (or auto, once ready)--> motor_start --all six spin, ramp done--> takeoff
    takeoff --climb played--> hover --LAND (or auto, after hover_time_s)--> landing
    hover --fly(trajectory)--> maneuver --played--> hover
    maneuver --fly(trajectory)--> maneuver (the new one replaces the one playing)
    landing --descent played, vehicle still--> motor_stop --no motor spins--> idle
    motor_start, motor_stop (on the ground) --motor emergency / a motor stops--> failed
    in the air, a motor emergency / a motor that stops is reported (``motor_fault``), not
    acted upon: cutting the others would drop the vehicle; the mission lands it

No bus, no clock, no I/O: :meth:`FlightSequence.step` takes what the task measured
(:class:`FlightInputs`) and returns what to do (:class:`FlightOutput`): a motor request for the
tk3 link (``motors/control``), a trajectory to hand to the reference player, whether the
controller's integrals start afresh, and events.

**The reference on the ground.** From the motor start the sequence plays a hold of the pose
measured on the ground, lowered by ``touchdown_depth_m``: the thrust stays a little below the
weight while the motor input ramps up, so the vehicle does not hop off its legs, and the
take-off climbs from there (its first centimetres un-press the legs). The controller's
integrals are reset when the climb starts (what they learnt pressed on the ground is not a
model error).

**The reference tip** of every trajectory the sequence generates is the nominal *elastic*
arm's, calibrated on the ground (:mod:`.flight_trajectories`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from ..model.so3 import quat_error, quat_to_rot
from ..reference.generators import Waypoint
from ..reference.trajectory import RefPoint, Trajectory, TrajectoryError
from .flight_trajectories import FlightTrajectories, waypoint_of

N_MOTORS = 6


class Phase(enum.Enum):
    IDLE = "idle"
    MOTOR_START = "motor_start"
    TAKEOFF = "takeoff"
    HOVER = "hover"
    MANEUVER = "maneuver"
    LANDING = "landing"
    MOTOR_STOP = "motor_stop"
    FAILED = "failed"


AIRBORNE = (Phase.TAKEOFF, Phase.HOVER, Phase.MANEUVER, Phase.LANDING)
MOTORS_ON = (Phase.MOTOR_START, *AIRBORNE, Phase.MOTOR_STOP)


class Command(enum.IntEnum):
    """Requests to the sequence (the actions of the proposed ``flight/command`` message)."""

    TAKEOFF = 1  # idle/failed: start the motors and take off to hover_height_m
    LAND = 2  # hover: land now; take-off/maneuver: land once the trajectory is played
    STOP = 3  # on the ground (idle, motor_start): stop the motors
    EMERGENCY_STOP = 4  # any phase: cut the motors at once


class Motor(enum.IntEnum):
    """Requests to the tk3 link (the values of ``MotorControl.action``)."""

    NONE = 0
    START = 1
    STOP = 2
    EMERGENCY_STOP = 3


INFO, WARNING, ERROR = 0, 1, 2  # event severities (as core.msgs.Event)


@dataclass(frozen=True)
class SequenceParams:
    """The numbers the machine needs (from the ``flight``, ``control.reference`` and
    ``links.tk3`` config sections; see flightstack/config/flight.py for units and ranges)."""

    auto_takeoff: bool
    ready_time_s: float
    hover_height_m: float
    hover_time_s: float
    motor_start_timeout_s: float
    motor_stop_timeout_s: float
    landed_speed_m_s: float
    landed_time_s: float
    landed_timeout_s: float  # descent played this long without being still: landed anyway
    start_tolerance_m: float
    start_tolerance_rad: float
    ramp_up_s: float  # the tk3 link's input ramp once all motors spin
    ramp_margin_s: float  # waited on top of ramp_up_s (a period of the task)


@dataclass
class FlightInputs:
    """What the task measured this cycle."""

    t_s: float
    ready: bool  # state healthy, end-effector and arm estimates fresh
    p_W_R: np.ndarray  # (3,) estimated vehicle position
    v_W_R: np.ndarray  # (3,)
    q_W_R: np.ndarray  # (4,)
    q_arm: np.ndarray  # (2,) measured joints (motor side through J_AM)
    tip_offset_W: np.ndarray  # (3,) measured tip minus its rigid kinematics (ee.deflection)
    motors_fresh: bool  # motors/state recent
    n_spinning: int  # motors reporting spinning
    motor_emergency: bool  # a motor reports an emergency
    played: bool  # the player has played to its end the trajectory last handed to it
    last_ref: RefPoint | None  # the reference the player published last
    propeller_lost: int = 0  # a motor (1-based) spinning without its propeller (its current)


@dataclass
class FlightOutput:
    motor: Motor = Motor.NONE
    play: Trajectory | None = None
    reset_integrals: bool = False
    events: list[tuple[int, str]] = field(default_factory=list)


class FlightSequence:
    """The state machine; :meth:`command` and :meth:`fly` queue requests, :meth:`step` acts."""

    def __init__(self, params: SequenceParams, trajectories: FlightTrajectories):
        self.p = params
        self.traj = trajectories
        self.phase = Phase.IDLE
        self.since_s = 0.0  # entry time of the current phase
        self.failure = ""
        self.motor_fault = ""  # a motor lost in the air (reported; the mission decides)
        self.ground: Waypoint | None = None  # the pose measured on the ground at the start
        self.tip_offset_W = np.zeros(3)
        self._auto_done = False  # the automatic sequence runs once
        self._ready_since: float | None = None
        self._all_spin_s: float | None = None
        self._still_since: float | None = None
        self._played_since: float | None = None  # landing: when the descent was played
        self._commands: list[Command] = []
        self._to_fly: Trajectory | None = None
        self._land_pending = False

    # ---- requests ---------------------------------------------------------------------------

    def command(self, cmd: Command) -> None:
        self._commands.append(Command(cmd))

    def fly(self, traj: Trajectory, hold: RefPoint | None) -> None:
        """Queue ``traj`` to be played from the hover, or instead of the maneuver playing (a
        mission's trajectory, a failsafe's). It must start at the pose held (``hold``, the
        player's last reference); raises TrajectoryError."""
        if self.phase not in (Phase.HOVER, Phase.MANEUVER) or hold is None:
            raise TrajectoryError(
                f"a trajectory can only be flown from the hover or a maneuver ({self.phase})"
            )
        k0 = traj.knot(0)
        dp = float(np.linalg.norm(k0.p_W_R - hold.p_W_R))
        da = float(np.linalg.norm(quat_error(hold.q_W_R, k0.q_W_R)))
        dq = float(np.abs(k0.q_arm - hold.q_arm).max())
        if dp > self.p.start_tolerance_m or max(da, dq) > self.p.start_tolerance_rad:
            raise TrajectoryError(
                f"the trajectory starts {dp:.3f} m, {da:.3f} rad (attitude), {dq:.3f} rad (arm) "
                f"from the pose held (tolerances {self.p.start_tolerance_m} m, "
                f"{self.p.start_tolerance_rad} rad)"
            )
        self._to_fly = traj

    def refused(self, t_s: float, why: str) -> FlightOutput:
        """The player refused the trajectory of the last :meth:`step` (it keeps playing the
        previous one): on the ground the start is aborted, in the air the hover is kept."""
        out = FlightOutput()
        if self.phase in (Phase.MOTOR_START, Phase.TAKEOFF):
            self._fail(t_s, f"start aborted, trajectory refused: {why}", Motor.STOP, out)
        elif self.phase in (Phase.MANEUVER, Phase.LANDING):
            out.events.append((ERROR, f"{self.phase.value} trajectory refused: {why}"))
            self._enter(Phase.HOVER, t_s, out)
        return out

    # ---- one cycle --------------------------------------------------------------------------

    def step(self, i: FlightInputs) -> FlightOutput:
        out = FlightOutput()
        self._track_ready(i)
        if self._motor_failure(i, out):
            return out
        for cmd in self._commands:
            self._on_command(cmd, i, out)
        self._commands.clear()
        handler = {
            Phase.IDLE: self._idle,
            Phase.FAILED: self._idle,
            Phase.MOTOR_START: self._motor_start,
            Phase.TAKEOFF: self._takeoff,
            Phase.HOVER: self._hover,
            Phase.MANEUVER: self._maneuver,
            Phase.LANDING: self._landing,
            Phase.MOTOR_STOP: self._motor_stop,
        }[self.phase]
        handler(i, out)
        return out

    # ---- phases -----------------------------------------------------------------------------

    def _idle(self, i: FlightInputs, out: FlightOutput) -> None:
        ready_s = -1.0 if self._ready_since is None else i.t_s - self._ready_since
        if (
            self.p.auto_takeoff
            and not self._auto_done
            and self.phase is Phase.IDLE
            and ready_s >= self.p.ready_time_s
            and i.motors_fresh
            and i.n_spinning == 0
        ):
            self._auto_done = True
            self._start(i, out)

    def _start(self, i: FlightInputs, out: FlightOutput) -> None:
        if not (i.ready and i.motors_fresh and i.n_spinning == 0):
            out.events.append((WARNING, "take-off refused: estimate or motors not ready"))
            return
        self.motor_fault = ""
        self.ground = Waypoint(i.p_W_R.copy(), i.q_W_R.copy(), i.q_arm.copy())
        self.tip_offset_W = i.tip_offset_W.copy()
        self.traj.tip.calibrate(quat_to_rot(i.q_W_R), i.q_arm, self.tip_offset_W)
        self._play(self.traj.ground_hold(self.ground), out)
        out.motor = Motor.START
        self._all_spin_s = None
        self._enter(Phase.MOTOR_START, i.t_s, out)

    def _motor_start(self, i: FlightInputs, out: FlightOutput) -> None:
        p = self.p
        if not i.ready:
            self._fail(i.t_s, "estimate lost during the motor start", Motor.STOP, out)
            return
        if self._all_spin_s is None:
            if i.n_spinning == N_MOTORS:
                self._all_spin_s = i.t_s
        elif i.t_s - self._all_spin_s >= p.ramp_up_s + p.ramp_margin_s:
            self._play(self.traj.takeoff(self.ground, p.hover_height_m), out)
            out.reset_integrals = True
            self._enter(Phase.TAKEOFF, i.t_s, out)
            return
        if i.t_s - self.since_s > p.motor_start_timeout_s:
            self._fail(i.t_s, "motor start timed out", Motor.STOP, out)

    def _takeoff(self, i: FlightInputs, out: FlightOutput) -> None:
        if i.played:
            self._enter(Phase.HOVER, i.t_s, out)
            self._hover(i, out)

    def _hover(self, i: FlightInputs, out: FlightOutput) -> None:
        if self._to_fly is not None:
            self._play(self._to_fly, out)
            self._to_fly = None
            self._enter(Phase.MANEUVER, i.t_s, out)
            return
        auto_land = self.p.auto_takeoff and i.t_s - self.since_s >= self.p.hover_time_s
        if self._land_pending or auto_land:
            self._begin_landing(i, out)

    def _maneuver(self, i: FlightInputs, out: FlightOutput) -> None:
        if self._to_fly is not None:
            self._play(self._to_fly, out)
            self._to_fly = None
            out.events.append((INFO, "maneuver replaced"))
            return
        if i.played:
            self._enter(Phase.HOVER, i.t_s, out)
            self._hover(i, out)

    def _begin_landing(self, i: FlightInputs, out: FlightOutput) -> None:
        self._land_pending = False
        last = i.last_ref
        if last is None or self.ground is None:
            out.events.append((ERROR, "landing impossible: no reference held"))
            return
        tr = self.traj.landing(waypoint_of(last), self.ground.p_W_R[2], self.traj.tip_offset(last))
        self._play(tr, out)
        self._still_since = self._played_since = None
        self._enter(Phase.LANDING, i.t_s, out)

    def _landing(self, i: FlightInputs, out: FlightOutput) -> None:
        if not i.played:
            self._played_since = None
            return
        if self._played_since is None:
            self._played_since = i.t_s
        if i.t_s - self._played_since >= self.p.landed_timeout_s:
            out.events.append(
                (WARNING, f"not still {self.p.landed_timeout_s:g} s after the descent: landed")
            )
            out.motor = Motor.STOP
            self._enter(Phase.MOTOR_STOP, i.t_s, out)
            return
        if abs(float(i.v_W_R[2])) < self.p.landed_speed_m_s:
            if self._still_since is None:
                self._still_since = i.t_s
        else:
            self._still_since = None
        if self._still_since is not None and i.t_s - self._still_since >= self.p.landed_time_s:
            out.motor = Motor.STOP
            self._enter(Phase.MOTOR_STOP, i.t_s, out)

    def _motor_stop(self, i: FlightInputs, out: FlightOutput) -> None:
        if i.n_spinning == 0 and i.motors_fresh:
            self._enter(Phase.IDLE, i.t_s, out)
        elif i.t_s - self.since_s > self.p.motor_stop_timeout_s:
            self._fail(i.t_s, "motor stop timed out", Motor.EMERGENCY_STOP, out)

    # ---- helpers ----------------------------------------------------------------------------

    def _on_command(self, cmd: Command, i: FlightInputs, out: FlightOutput) -> None:
        ph = self.phase
        if cmd is Command.EMERGENCY_STOP:
            if ph in MOTORS_ON:
                self._fail(i.t_s, "emergency stop requested", Motor.EMERGENCY_STOP, out)
            else:
                out.motor = Motor.EMERGENCY_STOP
        elif cmd is Command.TAKEOFF and ph in (Phase.IDLE, Phase.FAILED):
            self._start(i, out)
        elif cmd is Command.STOP and ph is Phase.MOTOR_START:
            out.motor = Motor.STOP
            self._enter(Phase.MOTOR_STOP, i.t_s, out)
        elif cmd is Command.LAND and ph in (Phase.TAKEOFF, Phase.HOVER, Phase.MANEUVER):
            self._land_pending = True
        else:
            out.events.append((WARNING, f"{cmd.name.lower()} refused in {ph.value}"))

    def _motor_failure(self, i: FlightInputs, out: FlightOutput) -> bool:
        """A motor emergency, a motor that stopped while the sequence needs all six, or one
        that spins without its propeller (``propeller_lost``, from its current). A stale
        ``motors/state`` is no evidence either way (the tk3 link's own watchdog judges the
        stream): in the air, cutting the motors for a telemetry gap would be the failure.
        On the ground (motor start, motor stop) the motors are cut; in the air the fault is
        reported in :attr:`motor_fault` (once, as an error event) and the sequence flies on:
        the board has cut that motor itself, the others keep the vehicle up while the
        mission brings it down."""
        if self.phase not in MOTORS_ON or not i.motors_fresh:
            return False
        spinning_needed = self.phase in AIRBORNE or (
            self.phase is Phase.MOTOR_START and self._all_spin_s is not None
        )
        if i.motor_emergency:
            why = "motor emergency"
        elif spinning_needed and i.n_spinning < N_MOTORS:
            why = f"only {i.n_spinning} motors spinning"
        elif i.propeller_lost and self.phase in AIRBORNE:  # (on the ground: nothing to save)
            why = f"motor {i.propeller_lost} propeller lost"
        else:
            return False
        if self.phase in AIRBORNE:
            if not self.motor_fault:
                self.motor_fault = why
                out.events.append((ERROR, f"{why} in {self.phase.value}: flying on"))
            return False
        self._fail(i.t_s, why, Motor.EMERGENCY_STOP, out)
        return True

    def _track_ready(self, i: FlightInputs) -> None:
        if not i.ready:
            self._ready_since = None
        elif self._ready_since is None:
            self._ready_since = i.t_s

    def _play(self, traj: Trajectory, out: FlightOutput) -> None:
        if out.play is not None:  # one trajectory per cycle: the latest request wins
            out.events.append((WARNING, "trajectory replaced in the same cycle"))
        out.play = traj

    def _fail(self, t_s: float, why: str, motor: Motor, out: FlightOutput) -> None:
        self.failure = why
        out.motor = motor
        out.events.append((ERROR, why))
        self._land_pending = False
        self._to_fly = None
        self._enter(Phase.FAILED, t_s, out)

    def _enter(self, phase: Phase, t_s: float, out: FlightOutput) -> None:
        out.events.append((INFO, f"{self.phase.value} -> {phase.value}"))
        self.phase = phase
        self.since_s = t_s
