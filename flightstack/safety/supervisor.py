"""The supervisor: the one safe-mode policy of the stack, as a table of rules in a fixed order.

The tasks report what they see; this module decides what the vehicle does about it. It has no
bus, no clock and no I/O, and imports nothing else of the stack: :func:`decide` takes a
:class:`Report` (plain values) and returns one :class:`Decision` (the mode, the stage and the
rule that fired, the reason). :class:`Supervisor` adds the one piece of memory a policy needs:
the first failsafe stays (a failsafe does not undo itself, and its reason is the first).

**The order** is :data:`ORDER`, and :data:`RULES` lists the rules in it; the first rule that
fires decides. Estimator first (it decides whether the retreat can be flown on a position at
all), then the links, then the mission's own requests (the operator's, the daemon's stop, the
contact supervision, the battery, the log), then the setpoint, then whether the motors may run.

**The mode** of a failsafe follows from where the vehicle is (:class:`Where`,
:data:`MODE_WHERE`): before the take-off the mission ends (ABORT), during the motor start the
motors stop, during the climb the sequence lands, near the pipe the vehicle retreats and then
lands, on the way down it goes on down; a plain flight (no mission) lands, or stops motors
that turn on the ground. HOLD (the reference is stale: the controller holds its
last pose) is not a failsafe: it ends when the reference returns.

**The control law** the controller may fly with the state it has (:func:`control_law`,
:data:`LAW_RULES`) is decided here too, per cycle, from the same estimator stage: closed
loop on a healthy state; on a state that lost its position but not its inertial prediction,
the inertial laws; otherwise the open-loop emergency descent.

Who obeys: the supervisor task (``flightstack/tasks/supervisor.py``) publishes the decision on
``safety``; the mission flies its mode (the retreat, the landing, the motor stop), the
controller its law. How each of them is done stays theirs.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field


class Stage(enum.Enum):
    ESTIMATOR = "estimator"
    LINKS = "links"
    MISSION = "mission"
    SETPOINT = "setpoint"
    MOTORS = "motors-allowed"


ORDER = (Stage.ESTIMATOR, Stage.LINKS, Stage.MISSION, Stage.SETPOINT, Stage.MOTORS)


class Mode(enum.Enum):
    """The safe modes: the behaviours the stack has (nothing here invents one)."""

    NOMINAL = "nominal"
    HOLD = "hold"  # the controller holds the last reference pose (the reference is stale)
    RETREAT = "retreat"  # the mission's retreat from the pipe, then the safe landing
    LAND = "land"  # the flight sequence's landing from where the vehicle is
    MOTOR_STOP = "motor stop"  # on the ground, the motors starting: stop them
    ABORT = "abort"  # nothing turns yet: the mission ends at once


FAILSAFES = (Mode.RETREAT, Mode.LAND, Mode.MOTOR_STOP, Mode.ABORT)  # latched once decided


class Where(enum.Enum):
    """Where the vehicle is, from the mission's and the flight sequence's reports."""

    GROUND = "ground"  # before the take-off command: nothing turns
    MOTOR_START = "motor start"  # the take-off commanded, the motors starting
    CLIMB = "climb"  # the take-off's climb
    FLYING = "flying"  # transfer to departure: maybe at the pipe
    DESCENDING = "descending"  # a landing, a retreat, a safe landing under way
    PLAIN_AIRBORNE = "plain airborne"  # in the air, no mission flying (a plain flight)
    PLAIN_MOTORS = "plain motors"  # the motors on the ground, no mission flying
    OVER = "over"  # nothing turns and no mission is under way: nothing to decide


MODE_WHERE = {
    Where.GROUND: Mode.ABORT,
    Where.MOTOR_START: Mode.MOTOR_STOP,
    Where.CLIMB: Mode.LAND,
    Where.FLYING: Mode.RETREAT,
    Where.DESCENDING: Mode.LAND,
    Where.PLAIN_AIRBORNE: Mode.LAND,
    Where.PLAIN_MOTORS: Mode.MOTOR_STOP,
}
# Where the watch's conditions count: a mission's flight, from its take-off command on (a plain
# flight, without a mission, has only the requests: the daemon's stop, the operator's).
WATCHED = (Where.MOTOR_START, Where.CLIMB, Where.FLYING, Where.DESCENDING)


@dataclass(frozen=True)
class Report:
    """What the tasks report, one cycle.

    ``faults``: the conditions the watch has raised (the names of :data:`RULES`' fault rules;
    each already held for its persistence, :mod:`flightstack.mission.monitor`). The operator's
    and the daemon's requests are those since the last cycle; ``mission_abort`` is the
    mission's own abort request (its contact supervision: "no contact", "contact lost")."""

    where: Where
    faults: frozenset[str] = frozenset()
    stop: bool = False  # the daemon's SIGTERM/SIGINT
    operator_abort: bool = False  # the ground station
    operator_land: bool = False
    mission_abort: str = ""
    ref_fresh: bool = True  # the reference the controller follows is fresh


@dataclass(frozen=True)
class Rule:
    stage: Stage
    label: str  # "<stage>.<what>", in events and on ``safety``
    reason: str  # the failsafe's reason (the mission's outcome: "aborted: <reason>")
    fires: Callable[[Report], bool]
    mode: Mode | None = None  # None: the failsafe mode for where the vehicle is
    descend: bool = False  # RETREAT: the position is lost, go down at once
    fold_arm: bool = True  # RETREAT: fold the arm (not when the arm itself failed)
    watched: bool = True  # fires only from the take-off command on (else the preflight judges)
    fact: bool = False  # fires on the watch's condition named ``reason`` (Report.faults)


@dataclass(frozen=True)
class Decision:
    mode: Mode
    stage: Stage | None = None
    rule: str = ""
    reason: str = ""
    descend: bool = False
    fold_arm: bool = True

    @property
    def failsafe(self) -> bool:
        return self.mode in FAILSAFES


NOMINAL = Decision(Mode.NOMINAL)


def _fault(name: str) -> Callable[[Report], bool]:
    return lambda r: name in r.faults


def _rule(stage: Stage, what: str, reason: str, **kw) -> Rule:
    fires = kw.pop("fires", None)
    if fires is None:
        return Rule(stage, f"{stage.value}.{what}", reason, _fault(reason), fact=True, **kw)
    return Rule(stage, f"{stage.value}.{what}", reason, fires, **kw)


E, L, M, S, A = ORDER
RULES: tuple[Rule, ...] = (
    # estimator: what the retreat can be flown on
    _rule(E, "imu_fault", "imu fault"),  # the IMU-free estimate flies the retreat
    _rule(E, "unhealthy", "estimator unhealthy", descend=True),
    # links: the devices the loop needs
    _rule(L, "tk3", "tk3 link lost"),
    _rule(L, "mocap", "mocap lost", descend=True),  # the inertial prediction drifts: go down
    _rule(L, "mocap_ee", "end-effector mocap lost"),
    _rule(L, "arm", "arm fault", fold_arm=False),  # a faulty arm does not follow a fold
    _rule(L, "ec", "EC instrument lost"),
    _rule(L, "motor_telemetry", "motor telemetry lost"),
    _rule(L, "executive", "executive overruns"),  # the loop itself cannot hold its rates
    # mission: its own requests and the operator's
    _rule(M, "stop", "stop requested", fires=lambda r: r.stop, watched=False),
    _rule(M, "operator_abort", "operator abort", fires=lambda r: r.operator_abort, watched=False),
    _rule(M, "operator_land", "operator land", fires=lambda r: r.operator_land, watched=False),
    _rule(M, "contact", "", fires=lambda r: bool(r.mission_abort)),  # reason: the mission's
    _rule(M, "battery", "battery low"),
    _rule(M, "log", "log write failed"),
    # setpoint: the reference the controller follows
    _rule(S, "stale", "reference stale", fires=lambda r: not r.ref_fresh, mode=Mode.HOLD),
    # motors-allowed: a motor lost in the air (the board cut it): land on the others
    _rule(A, "motor_lost", "motor lost", descend=True),  # five rotors cannot hover: go down
)
FAULTS = frozenset(r.reason for r in RULES if r.fact)  # the watch's conditions, by name


def decide(r: Report) -> Decision:
    """The first rule of :data:`RULES` that fires, as a decision (NOMINAL if none)."""
    if r.where is Where.OVER:
        return NOMINAL
    for rule in RULES:
        if rule.watched and r.where not in WATCHED:
            continue
        if not rule.fires(r):
            continue
        mode = rule.mode if rule.mode is not None else MODE_WHERE[r.where]
        reason = rule.reason or r.mission_abort
        return Decision(mode, rule.stage, rule.label, reason, rule.descend, rule.fold_arm)
    return NOMINAL


@dataclass
class Supervisor:
    """:func:`decide` with the first failsafe kept: once one is decided, every later cycle
    returns it (what fires later is in :attr:`last`, for the record), until :meth:`reset`."""

    latched: Decision | None = None
    last: Decision = field(default=NOMINAL)

    def step(self, r: Report) -> Decision:
        self.last = decide(r)
        if self.latched is not None:
            return self.latched
        if self.last.failsafe:
            self.latched = self.last
        return self.last

    def reset(self) -> None:
        self.latched, self.last = None, NOMINAL


# ---- the control law, per cycle (the estimator and setpoint stages, for the controller) -----


class Law(enum.Enum):
    NORMAL = "normal"  # closed loop on the state
    INERTIAL_VELOCITY = "inertial velocity"  # position lost: the reference as a velocity profile
    INERTIAL_ATTITUDE = "inertial attitude"  # ... and the velocity: the descent, attitude closed
    EMERGENCY = "emergency"  # no feedback possible: the open-loop emergency descent


@dataclass(frozen=True)
class StateReport:
    """The controller's view of the state, one cycle."""

    usable: bool  # fresh and healthy
    fresh: bool  # not older than the stale limit
    attitude_lost: bool  # flags that leave no attitude (no IMU, NaN, not initialised, ...)
    attitude_std_ok: bool  # attitude 1-sigma within the inertial limit
    velocity_std_ok: bool  # velocity 1-sigma within the inertial limit


LAW_RULES: tuple[tuple[str, Callable[[StateReport], bool], Law], ...] = (
    ("estimator.usable", lambda s: s.usable, Law.NORMAL),
    ("estimator.stale", lambda s: not s.fresh, Law.EMERGENCY),
    ("estimator.no_attitude", lambda s: s.attitude_lost, Law.EMERGENCY),
    ("estimator.attitude_uncertain", lambda s: not s.attitude_std_ok, Law.EMERGENCY),
    ("estimator.velocity_uncertain", lambda s: not s.velocity_std_ok, Law.INERTIAL_ATTITUDE),
    ("estimator.position_lost", lambda s: True, Law.INERTIAL_VELOCITY),
)


def control_law(s: StateReport) -> tuple[Law, str]:
    """The law the controller may fly on this state, and the rule that chose it."""
    for label, fires, law in LAW_RULES:
        if fires(s):
            return law, label
    raise AssertionError("LAW_RULES ends with a rule that always fires")
