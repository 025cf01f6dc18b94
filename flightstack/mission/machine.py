"""The inspection mission as a pure state machine: time and flags in, requests out.

::

    waiting --start (operator, or auto)--> preflight --checks pass for hold_s--> takeoff
    takeoff (the flight sequence: motor start, ramp, climb) --hover--> transfer
    transfer --played--> the plan: approach -> contact -> scan -> detach -> departure
    departure --plan played--> landing --motors stopped--> completed

The phases inside the plan follow the segment being played (the planner names its segments;
:func:`plan_phase`). **Contact** is supervised from the EC decision: after the planned push
along the normal the EC must say contact within ``contact.timeout_s``; during the scan, no
contact for ``contact.lost_s`` triggers a re-approach (back off to the stand-off along the
normal, push again, resume the scan ``resume_back_s`` before the loss), at most
``contact.reapproaches`` times, then an abort.

**Failsafes** are the supervisor's (:mod:`flightstack.safety.supervisor`): the machine is
given its decision (``MissionInputs.safe``) and flies its mode: RETREAT (the probe off the
surface along the normal, hold, back off from the pipe with the arm folded unless the decision
says not: :mod:`.maneuvers`) then the *safe landing*; LAND (the climb: the sequence lands; a
landing under way goes on); MOTOR_STOP (the motor start: the motors stop); ABORT (before the
take-off: ``aborted`` at once). It ends in ``aborted`` with the decision's reason. Its own
contact supervision only *requests* an abort (:attr:`MissionMachine.abort_request`, on the
``mission`` status), which the supervisor decides on. A failure of the flight sequence itself
(a motor emergency on the ground) ends the mission in ``aborted``: the sequence has acted.

No bus, no clock: :meth:`MissionMachine.step` takes :class:`MissionInputs` and returns
:class:`MissionOutput`; the task (``flightstack/tasks/mission.py``) measures and acts.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from ..control.flight_sequence import Command, Phase
from ..safety.supervisor import NOMINAL, Decision, Mode

INFO, WARNING, ERROR = 0, 1, 2  # event severities (as core.msgs.Event)


class MissionPhase(enum.Enum):
    WAITING = "waiting"
    PREFLIGHT = "preflight"
    TAKEOFF = "takeoff"
    TRANSFER = "transfer"
    APPROACH = "approach"
    CONTACT = "contact"
    SCAN = "scan"
    REAPPROACH = "reapproach"
    DETACH = "detach"
    DEPARTURE = "departure"
    LANDING = "landing"
    RETREAT = "retreat"
    SAFE_LANDING = "safe_landing"
    COMPLETED = "completed"
    ABORTED = "aborted"


# Phases flown from the plan (or the mission's own maneuvers within it).
FLYING = (
    MissionPhase.TRANSFER,
    MissionPhase.APPROACH,
    MissionPhase.CONTACT,
    MissionPhase.SCAN,
    MissionPhase.REAPPROACH,
    MissionPhase.DETACH,
    MissionPhase.DEPARTURE,
)
FINAL = (MissionPhase.COMPLETED, MissionPhase.ABORTED)

# The mission's own segments (ids above any plan's): see maneuvers.py.
TRANSFER_SEGMENT, REAPPROACH_SEGMENT, RETREAT_SEGMENT = 1000, 1001, 1002
OWN_SEGMENTS = {
    TRANSFER_SEGMENT: "transfer",
    REAPPROACH_SEGMENT: "reapproach",
    RETREAT_SEGMENT: "retreat",
}


def plan_phase(segment_name: str) -> MissionPhase:
    """The mission phase of a plan segment (names of flightstack/planning/planner.py)."""
    if segment_name in ("approach hover", "approach", "pre-contact"):
        return MissionPhase.APPROACH
    if segment_name == "contact":
        return MissionPhase.CONTACT
    if segment_name == "dwell" or segment_name.startswith(("pass", "transition")):
        return MissionPhase.SCAN
    if segment_name == "take-off":
        return MissionPhase.DETACH
    if segment_name in ("post-contact", "departure", "departure hover"):
        return MissionPhase.DEPARTURE
    if segment_name == "transfer":
        return MissionPhase.TRANSFER
    if segment_name == "reapproach":
        return MissionPhase.REAPPROACH
    raise ValueError(f"unknown plan segment '{segment_name}'")


class Operator(enum.IntEnum):
    """Operator requests the mission takes itself (abort and land are the supervisor's)."""

    START = 5


class Maneuver(enum.Enum):
    TRANSFER = "transfer"  # hover -> the plan's first pose
    PLAN = "plan"  # the whole plan
    REAPPROACH = "reapproach"  # off to the stand-off, push again, the plan from resume_at_s
    RETREAT = "retreat"  # the failsafe's retreat, hold, back-off


@dataclass(frozen=True)
class MissionParams:
    auto_start: bool
    preflight_hold_s: float
    preflight_timeout_s: float
    contact_timeout_s: float
    contact_lost_s: float
    reapproaches: int
    resume_back_s: float


@dataclass
class MissionInputs:
    t_s: float
    flight: Phase  # the flight sequence's phase
    flight_failure: str  # its failure text when FAILED
    played: bool  # the trajectory last requested has been played to its end
    segment: str | None  # name of the segment being played; None: nothing of the mission
    plan_time_s: float | None  # time in the plan of the sample being played (plan segments)
    preflight_failures: tuple[str, ...]  # checks failing now (empty: all pass)
    ec_contact: bool  # the EC says contact
    operator: tuple[Operator, ...] = ()
    safe: Decision = NOMINAL  # the supervisor's decision (a failsafe is flown once)


@dataclass
class MissionOutput:
    flight: Command | None = None
    maneuver: Maneuver | None = None
    resume_at_s: float = 0.0  # REAPPROACH: plan time to resume at
    descend: bool = False  # RETREAT: the position is lost, go down at once
    fold_arm: bool = True  # RETREAT: fold the arm (not when the arm itself failed)
    events: list[tuple[int, str]] = field(default_factory=list)


class MissionMachine:
    def __init__(self, params: MissionParams):
        self.p = params
        self.phase = MissionPhase.WAITING
        self.since_s = 0.0
        self.outcome = ""  # "completed" or the abort reason, once final
        self.abort_reason = ""
        self.abort_request = ""  # the contact supervision's request to the supervisor
        self.reapproaches_done = 0
        self._started = False
        self._checks_ok_since: float | None = None
        self._contact_seen = False
        self._contact_due_s: float | None = None  # EC contact expected by then
        self._lost_since: float | None = None
        self._lost_plan_s: float | None = None

    # ---- one cycle --------------------------------------------------------------------------

    def step(self, i: MissionInputs) -> MissionOutput:
        out = MissionOutput()
        if self.phase in FINAL:
            return out
        if i.flight is Phase.FAILED and self.phase not in (
            MissionPhase.WAITING,
            MissionPhase.PREFLIGHT,
        ):
            self._final(i.t_s, f"flight failed: {i.flight_failure}", out)
            return out
        for op in i.operator:
            self._on_operator(op, i, out)
        if i.safe.failsafe and not self.abort_reason:
            self._failsafe(i, i.safe, out)
            return out  # the new phase runs from the next cycle
        {
            MissionPhase.WAITING: self._waiting,
            MissionPhase.PREFLIGHT: self._preflight,
            MissionPhase.TAKEOFF: self._takeoff,
            MissionPhase.LANDING: self._landing,
            MissionPhase.RETREAT: self._retreat,
            MissionPhase.SAFE_LANDING: self._safe_landing,
        }.get(self.phase, self._flying)(i, out)
        return out

    # ---- phases -----------------------------------------------------------------------------

    def _waiting(self, i: MissionInputs, out: MissionOutput) -> None:
        if self.p.auto_start and not self._started:
            self._begin(i, out)

    def _begin(self, i: MissionInputs, out: MissionOutput) -> None:
        self._started = True
        self._checks_ok_since = None
        self._enter(MissionPhase.PREFLIGHT, i.t_s, out)

    def _preflight(self, i: MissionInputs, out: MissionOutput) -> None:
        if i.preflight_failures:
            self._checks_ok_since = None
            if i.t_s - self.since_s > self.p.preflight_timeout_s:
                self._final(i.t_s, "preflight failed: " + "; ".join(i.preflight_failures), out)
            return
        if self._checks_ok_since is None:
            self._checks_ok_since = i.t_s
        if i.t_s - self._checks_ok_since >= self.p.preflight_hold_s:
            if i.flight not in (Phase.IDLE, Phase.FAILED):
                self._final(i.t_s, f"preflight failed: flight sequence in {i.flight.value}", out)
                return
            out.flight = Command.TAKEOFF
            self._enter(MissionPhase.TAKEOFF, i.t_s, out)

    def _takeoff(self, i: MissionInputs, out: MissionOutput) -> None:
        if i.flight is Phase.HOVER:
            out.maneuver = Maneuver.TRANSFER
            self._enter(MissionPhase.TRANSFER, i.t_s, out)
        elif i.flight is Phase.IDLE and i.t_s - self.since_s > 1.0:
            self._final(i.t_s, "take-off refused by the flight sequence", out)

    def _flying(self, i: MissionInputs, out: MissionOutput) -> None:
        if i.flight is Phase.HOVER and i.played:  # a trajectory of the mission has ended
            if self.phase is MissionPhase.TRANSFER:
                out.maneuver = Maneuver.PLAN
                self._enter(MissionPhase.APPROACH, i.t_s, out)
            else:
                out.flight = Command.LAND
                self._enter(MissionPhase.LANDING, i.t_s, out)
            return
        if i.segment is None:
            return
        phase = plan_phase(i.segment)
        if phase is not self.phase:
            self._on_segment_change(phase, i, out)
        self._supervise_contact(i, out)

    def _on_segment_change(self, phase: MissionPhase, i: MissionInputs, out) -> None:
        prev = self.phase
        self._enter(phase, i.t_s, out)
        if phase is MissionPhase.CONTACT:
            self._contact_seen = False
        elif phase is MissionPhase.SCAN and prev in (MissionPhase.CONTACT, MissionPhase.REAPPROACH):
            self._contact_due_s = None if self._contact_seen else i.t_s + self.p.contact_timeout_s
            self._lost_since = None
        elif phase is MissionPhase.REAPPROACH:
            self._contact_seen = False

    def _supervise_contact(self, i: MissionInputs, out: MissionOutput) -> None:
        if self.phase is MissionPhase.CONTACT:
            self._contact_seen |= i.ec_contact
            return
        if self.phase is not MissionPhase.SCAN:
            return
        if not self._contact_seen:
            if i.ec_contact:
                self._contact_seen = True
                self._contact_due_s = None
                out.events.append((INFO, "contact"))
            elif self._contact_due_s is not None and i.t_s > self._contact_due_s:
                self._request_abort("no contact", out)
            return
        if i.ec_contact:
            self._lost_since = None
            return
        if self._lost_since is None:
            self._lost_since, self._lost_plan_s = i.t_s, i.plan_time_s
        elif i.t_s - self._lost_since > self.p.contact_lost_s:
            if self.reapproaches_done < self.p.reapproaches and self._lost_plan_s is not None:
                self.reapproaches_done += 1
                out.maneuver = Maneuver.REAPPROACH
                out.resume_at_s = max(0.0, self._lost_plan_s - self.p.resume_back_s)
                n, most = self.reapproaches_done, self.p.reapproaches
                lost = self.p.contact_lost_s
                out.events.append((WARNING, f"contact lost for {lost:g} s: re-approach {n}/{most}"))
                self._lost_since = None
                self._contact_seen = False
                self._enter(MissionPhase.REAPPROACH, i.t_s, out)
            else:
                self._request_abort("contact lost", out)

    def _landing(self, i: MissionInputs, out: MissionOutput) -> None:
        if i.flight is Phase.IDLE:
            self.outcome = "completed"
            self._enter(MissionPhase.COMPLETED, i.t_s, out)

    def _retreat(self, i: MissionInputs, out: MissionOutput) -> None:
        if i.flight is Phase.HOVER and i.played:
            out.flight = Command.LAND
            self._enter(MissionPhase.SAFE_LANDING, i.t_s, out)

    def _safe_landing(self, i: MissionInputs, out: MissionOutput) -> None:
        if i.flight is Phase.IDLE:
            self._final(i.t_s, self.abort_reason, out)
        elif i.flight is Phase.HOVER:  # a land refused or not yet taken: ask again
            out.flight = Command.LAND

    # ---- failsafes and operator -------------------------------------------------------------

    def _request_abort(self, reason: str, out: MissionOutput) -> None:
        """The contact supervision gives up: the supervisor decides (``mission.contact``)."""
        if not self.abort_request:
            self.abort_request = reason
            out.events.append((WARNING, f"abort requested: {reason}"))

    def _failsafe(self, i: MissionInputs, d: Decision, out: MissionOutput) -> None:
        """Fly the supervisor's decision from this phase (how, not whether)."""
        self.abort_reason = d.reason
        out.events.append((ERROR, f"failsafe: {d.reason}"))
        ph = self.phase
        if ph in (MissionPhase.WAITING, MissionPhase.PREFLIGHT):
            self._final(i.t_s, d.reason, out)
        elif ph is MissionPhase.TAKEOFF:
            if i.flight is Phase.MOTOR_START or d.mode is Mode.MOTOR_STOP:
                out.flight = Command.STOP
            elif i.flight is not Phase.IDLE:
                out.flight = Command.LAND
            self._enter(MissionPhase.SAFE_LANDING, i.t_s, out)
        elif ph in FLYING:
            out.maneuver = Maneuver.RETREAT
            out.descend = d.descend
            out.fold_arm = d.fold_arm
            self._enter(MissionPhase.RETREAT, i.t_s, out)
        # landing, retreat, safe landing: already on the way down

    def _on_operator(self, op: Operator, i: MissionInputs, out: MissionOutput) -> None:
        if op is Operator.START:
            if self.phase is MissionPhase.WAITING:
                self._begin(i, out)
            else:
                out.events.append((WARNING, f"start refused in {self.phase.value}"))

    def _final(self, t_s: float, reason: str, out: MissionOutput) -> None:
        self.outcome = reason
        if not self.abort_reason:
            self.abort_reason = reason
        out.events.append((ERROR, f"mission aborted: {reason}"))
        self._enter(MissionPhase.ABORTED, t_s, out)

    def _enter(self, phase: MissionPhase, t_s: float, out: MissionOutput) -> None:
        out.events.append((INFO, f"{self.phase.value} -> {phase.value}"))
        self.phase = phase
        self.since_s = t_s
