"""The mission state machine with injected times and flags (no bus, no clock); its failsafes
are the supervisor's decisions (flightstack.safety.supervisor), made here by the policy itself."""

from __future__ import annotations

from dataclasses import replace

import pytest

from flightstack.control.flight_sequence import Command, Phase
from flightstack.mission.machine import (
    Maneuver,
    MissionInputs,
    MissionMachine,
    MissionParams,
    MissionPhase,
    Operator,
)
from flightstack.safety.supervisor import Report, Where, decide

P = MissionParams(
    auto_start=True,
    preflight_hold_s=1.0,
    preflight_timeout_s=10.0,
    contact_timeout_s=3.0,
    contact_lost_s=1.0,
    reapproaches=1,
    resume_back_s=2.0,
)


def inputs(t, flight=Phase.IDLE, **kw) -> MissionInputs:
    base = dict(
        t_s=t,
        flight=flight,
        flight_failure="",
        played=False,
        segment=None,
        plan_time_s=None,
        preflight_failures=(),
        ec_contact=False,
    )
    base.update(kw)
    return MissionInputs(**base)


def safe(where=Where.FLYING, *faults, **kw):
    """The supervisor's decision for these reports."""
    return decide(Report(where, frozenset(faults), **kw))


def requested(m: MissionMachine):
    """The supervisor's decision on the machine's own abort request."""
    return safe(Where.FLYING, mission_abort=m.abort_request)


def to_takeoff(m: MissionMachine) -> float:
    m.step(inputs(0.0))
    assert m.phase is MissionPhase.PREFLIGHT
    out = m.step(inputs(0.5))
    assert out.flight is None  # checks pass, but not yet for hold_s
    out = m.step(inputs(1.6))
    assert out.flight is Command.TAKEOFF and m.phase is MissionPhase.TAKEOFF
    return 1.6


def to_plan(m: MissionMachine) -> float:
    to_takeoff(m)
    m.step(inputs(2.0, Phase.MOTOR_START))
    out = m.step(inputs(8.0, Phase.HOVER))
    assert out.maneuver is Maneuver.TRANSFER and m.phase is MissionPhase.TRANSFER
    m.step(inputs(8.02, Phase.MANEUVER, segment="transfer"))
    out = m.step(inputs(11.0, Phase.HOVER, played=True))
    assert out.maneuver is Maneuver.PLAN
    return 11.0


def scan(t, contact=True, plan_t=None, **kw):
    return inputs(t, Phase.MANEUVER, segment="pass 1", ec_contact=contact, plan_time_s=plan_t, **kw)


def test_nominal_mission_runs_every_phase_and_completes():
    m = MissionMachine(P)
    to_plan(m)
    seen = []
    for t, seg, contact in [
        (12.0, "approach hover", False),
        (14.0, "approach", False),
        (16.0, "pre-contact", False),
        (17.0, "contact", False),
        (19.0, "contact", True),
        (20.0, "dwell", True),
        (22.0, "pass 1", True),
        (40.0, "transition 1", True),
        (60.0, "pass 4", True),
        (80.0, "take-off", False),
        (85.0, "departure", False),
    ]:
        out = m.step(inputs(t, Phase.MANEUVER, segment=seg, ec_contact=contact, plan_time_s=t))
        assert out.maneuver is None and out.flight is None
        seen.append(m.phase)
    assert seen == [
        MissionPhase.APPROACH, MissionPhase.APPROACH, MissionPhase.APPROACH,
        MissionPhase.CONTACT, MissionPhase.CONTACT, MissionPhase.SCAN, MissionPhase.SCAN,
        MissionPhase.SCAN, MissionPhase.SCAN, MissionPhase.DETACH, MissionPhase.DEPARTURE,
    ]  # fmt: skip
    out = m.step(inputs(90.0, Phase.HOVER, played=True))
    assert out.flight is Command.LAND and m.phase is MissionPhase.LANDING
    m.step(inputs(95.0, Phase.LANDING))
    assert m.phase is MissionPhase.LANDING
    m.step(inputs(100.0, Phase.IDLE))
    assert m.phase is MissionPhase.COMPLETED and m.outcome == "completed"


def test_without_auto_start_the_operator_starts_it():
    m = MissionMachine(replace(P, auto_start=False))
    m.step(inputs(0.0))
    m.step(inputs(5.0))
    assert m.phase is MissionPhase.WAITING
    m.step(inputs(6.0, operator=(Operator.START,)))
    assert m.phase is MissionPhase.PREFLIGHT


def test_preflight_waits_for_the_checks_then_times_out_naming_them():
    m = MissionMachine(P)
    m.step(inputs(0.0))
    out = m.step(inputs(5.0, preflight_failures=("ec at 0 Hz < 80% of 200 Hz",)))
    assert out.flight is None and m.phase is MissionPhase.PREFLIGHT
    # a pass shorter than hold_s does not start
    m.step(inputs(6.0))
    m.step(inputs(6.5, preflight_failures=("estimator not healthy",)))
    m.step(inputs(7.2))
    assert m.phase is MissionPhase.PREFLIGHT
    m.step(inputs(10.5, preflight_failures=("ec at 0 Hz < 80% of 200 Hz",)))
    assert m.phase is MissionPhase.ABORTED
    assert m.outcome == "preflight failed: ec at 0 Hz < 80% of 200 Hz"


def test_no_contact_after_the_push_retreats_then_lands_aborted():
    m = MissionMachine(P)
    to_plan(m)
    m.step(inputs(17.0, Phase.MANEUVER, segment="contact"))
    m.step(inputs(20.0, Phase.MANEUVER, segment="dwell", plan_time_s=9.0))
    out = m.step(inputs(22.9, Phase.MANEUVER, segment="dwell", plan_time_s=11.9))
    assert out.maneuver is None  # 2.9 s < contact timeout
    out = m.step(inputs(23.1, Phase.MANEUVER, segment="pass 1", plan_time_s=12.1))
    assert out.maneuver is None and m.abort_request == "no contact"  # the supervisor decides
    out = m.step(inputs(23.12, Phase.MANEUVER, segment="pass 1", safe=requested(m)))
    assert out.maneuver is Maneuver.RETREAT and m.phase is MissionPhase.RETREAT
    assert m.abort_reason == "no contact"
    out = m.step(inputs(30.0, Phase.HOVER, played=True))
    assert out.flight is Command.LAND and m.phase is MissionPhase.SAFE_LANDING
    m.step(inputs(40.0, Phase.IDLE))
    assert m.phase is MissionPhase.ABORTED and m.outcome == "no contact"


def test_contact_late_within_the_timeout_is_accepted():
    m = MissionMachine(P)
    to_plan(m)
    m.step(inputs(17.0, Phase.MANEUVER, segment="contact"))
    m.step(inputs(20.0, Phase.MANEUVER, segment="dwell"))
    out = m.step(inputs(22.0, Phase.MANEUVER, segment="dwell", ec_contact=True))
    assert ("contact" in [e[1] for e in out.events]) and m.phase is MissionPhase.SCAN
    out = m.step(scan(40.0))
    assert out.maneuver is None and m.phase is MissionPhase.SCAN


def in_scan() -> MissionMachine:
    m = MissionMachine(P)
    to_plan(m)
    m.step(inputs(17.0, Phase.MANEUVER, segment="contact", ec_contact=True))
    m.step(inputs(20.0, Phase.MANEUVER, segment="dwell", ec_contact=True))
    return m


def test_a_short_contact_loss_is_tolerated():
    m = in_scan()
    m.step(scan(30.0, contact=False, plan_t=19.0))
    out = m.step(scan(30.9, contact=False, plan_t=19.9))
    m.step(scan(31.0, contact=True))
    out = m.step(scan(31.9, contact=False, plan_t=20.9))
    assert out.maneuver is None and m.phase is MissionPhase.SCAN


def test_contact_loss_reapproaches_once_then_aborts():
    m = in_scan()
    m.step(scan(30.0, contact=False, plan_t=19.0))
    out = m.step(scan(31.1, contact=False, plan_t=20.1))
    assert out.maneuver is Maneuver.REAPPROACH and m.phase is MissionPhase.REAPPROACH
    assert out.resume_at_s == pytest.approx(19.0 - P.resume_back_s)
    # the re-approach is flown: contact is not watched until the scan resumes
    out = m.step(inputs(33.0, Phase.MANEUVER, segment="reapproach"))
    assert out.maneuver is None
    m.step(scan(40.0, contact=False, plan_t=17.0))
    out = m.step(scan(42.0, contact=True, plan_t=19.0))
    assert m.phase is MissionPhase.SCAN and out.maneuver is None
    m.step(scan(50.0, contact=False, plan_t=27.0))
    m.step(scan(51.2, contact=False, plan_t=28.2))
    assert m.abort_request == "contact lost"
    out = m.step(scan(51.22, contact=False, plan_t=28.22, safe=requested(m)))
    assert out.maneuver is Maneuver.RETREAT and m.abort_reason == "contact lost"


def test_no_contact_after_a_reapproach_aborts():
    m = in_scan()
    m.step(scan(30.0, contact=False, plan_t=19.0))
    m.step(scan(31.1, contact=False, plan_t=20.1))
    m.step(inputs(33.0, Phase.MANEUVER, segment="reapproach"))
    m.step(scan(40.0, contact=False, plan_t=17.0))
    m.step(scan(43.1, contact=False, plan_t=20.1))
    out = m.step(scan(43.12, contact=False, plan_t=20.12, safe=requested(m)))
    assert out.maneuver is Maneuver.RETREAT and m.abort_reason == "no contact"


@pytest.mark.parametrize(
    "fault", ["mocap lost", "EC instrument lost", "battery low", "log write failed"]
)
def test_a_fault_in_the_air_retreats_and_lands(fault):
    m = in_scan()
    d = safe(Where.FLYING, fault)
    out = m.step(scan(30.0, safe=d))
    assert out.maneuver is Maneuver.RETREAT and m.phase is MissionPhase.RETREAT
    assert out.descend == (fault == "mocap lost") and out.fold_arm
    assert any(fault in text for _, text in out.events)
    # a decision again (or another one) while retreating changes nothing: the first is flown
    arm = safe(Where.DESCENDING, "arm fault")
    out = m.step(inputs(31.0, Phase.MANEUVER, segment="retreat", safe=arm))
    assert out.maneuver is None and out.flight is None
    m.step(inputs(35.0, Phase.HOVER, played=True, safe=d))
    m.step(inputs(45.0, Phase.IDLE, safe=d))
    assert m.phase is MissionPhase.ABORTED and m.outcome == fault


def test_an_arm_fault_retreats_without_folding_the_arm():
    m = in_scan()
    out = m.step(scan(30.0, safe=safe(Where.FLYING, "arm fault")))
    assert out.maneuver is Maneuver.RETREAT and not out.fold_arm and not out.descend


def test_a_fault_during_the_motor_start_stops_the_motors():
    m = MissionMachine(P)
    to_takeoff(m)
    out = m.step(inputs(3.0, Phase.MOTOR_START, safe=safe(Where.MOTOR_START, "tk3 link lost")))
    assert out.flight is Command.STOP and m.phase is MissionPhase.SAFE_LANDING
    m.step(inputs(4.0, Phase.IDLE))
    assert m.phase is MissionPhase.ABORTED and m.outcome == "tk3 link lost"


def test_a_fault_during_the_climb_lands():
    m = MissionMachine(P)
    to_takeoff(m)
    out = m.step(inputs(7.0, Phase.TAKEOFF, safe=safe(Where.CLIMB, "executive overruns")))
    assert out.flight is Command.LAND and m.phase is MissionPhase.SAFE_LANDING


def test_operator_abort_and_land():
    m = in_scan()
    out = m.step(scan(30.0, safe=safe(operator_abort=True)))
    assert out.maneuver is Maneuver.RETREAT and m.abort_reason == "operator abort"
    m = in_scan()
    out = m.step(scan(30.0, safe=safe(operator_land=True)))
    assert out.maneuver is Maneuver.RETREAT and m.abort_reason == "operator land"
    m = MissionMachine(P)
    m.step(inputs(0.0))
    m.step(inputs(0.5, safe=safe(Where.GROUND, operator_abort=True)))
    assert m.phase is MissionPhase.ABORTED and m.outcome == "operator abort"


def test_a_flight_failure_ends_the_mission():
    m = in_scan()
    m.step(inputs(30.0, Phase.FAILED, flight_failure="motor emergency", segment="pass 1"))
    assert m.phase is MissionPhase.ABORTED and m.outcome == "flight failed: motor emergency"


def test_takeoff_refused_by_the_sequence_aborts():
    m = MissionMachine(P)
    t = to_takeoff(m)
    m.step(inputs(t + 0.5, Phase.IDLE))
    assert m.phase is MissionPhase.TAKEOFF
    m.step(inputs(t + 1.5, Phase.IDLE))
    assert m.phase is MissionPhase.ABORTED


def test_a_final_mission_does_nothing_more():
    m = MissionMachine(P)
    m.step(inputs(0.0))
    m.step(inputs(0.5, safe=safe(Where.GROUND, operator_abort=True)))
    mocap = safe(Where.FLYING, "mocap lost")
    out = m.step(inputs(1.0, operator=(Operator.START,), safe=mocap))
    assert out.flight is None and out.maneuver is None and m.phase is MissionPhase.ABORTED


def test_the_daemons_stop_aborts_with_its_reason():
    m = in_scan()
    out = m.step(scan(30.0, safe=safe(stop=True)))
    assert out.maneuver is Maneuver.RETREAT and m.abort_reason == "stop requested"
    m.step(inputs(35.0, Phase.HOVER, played=True))
    m.step(inputs(45.0, Phase.IDLE))
    assert m.phase is MissionPhase.ABORTED and m.outcome == "stop requested"
