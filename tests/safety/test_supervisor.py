"""The supervisor's policy as a table: situations in, the decision (mode, rule, reason) out."""

from __future__ import annotations

import pytest

from flightstack.mission.monitor import FaultMonitor, Measured
from flightstack.safety.supervisor import (
    FAULTS,
    LAW_RULES,
    ORDER,
    RULES,
    Law,
    Mode,
    Report,
    StateReport,
    Supervisor,
    Where,
    control_law,
    decide,
)

F, G, S, C, D = Where.FLYING, Where.GROUND, Where.MOTOR_START, Where.CLIMB, Where.DESCENDING


def rep(where=F, *faults, **kw) -> Report:
    return Report(where, frozenset(faults), **kw)


# (situation, report, mode, rule, reason)
TABLE = [
    ("nothing wrong, flying", rep(), Mode.NOMINAL, "", ""),
    ("nothing wrong, on the ground", rep(G), Mode.NOMINAL, "", ""),
    # one condition each, near the pipe
    ("imu fault", rep(F, "imu fault"), Mode.RETREAT, "estimator.imu_fault", "imu fault"),
    ("estimator", rep(F, "estimator unhealthy"), Mode.RETREAT, "estimator.unhealthy",
     "estimator unhealthy"),
    ("tk3", rep(F, "tk3 link lost"), Mode.RETREAT, "links.tk3", "tk3 link lost"),
    ("mocap", rep(F, "mocap lost"), Mode.RETREAT, "links.mocap", "mocap lost"),
    ("ee mocap", rep(F, "end-effector mocap lost"), Mode.RETREAT, "links.mocap_ee",
     "end-effector mocap lost"),
    ("arm", rep(F, "arm fault"), Mode.RETREAT, "links.arm", "arm fault"),
    ("ec", rep(F, "EC instrument lost"), Mode.RETREAT, "links.ec", "EC instrument lost"),
    ("telemetry", rep(F, "motor telemetry lost"), Mode.RETREAT, "links.motor_telemetry",
     "motor telemetry lost"),
    ("overruns", rep(F, "executive overruns"), Mode.RETREAT, "links.executive",
     "executive overruns"),
    ("stop", rep(F, stop=True), Mode.RETREAT, "mission.stop", "stop requested"),
    ("gcs abort", rep(F, operator_abort=True), Mode.RETREAT, "mission.operator_abort",
     "operator abort"),
    ("gcs land", rep(F, operator_land=True), Mode.RETREAT, "mission.operator_land",
     "operator land"),
    ("no contact", rep(F, mission_abort="no contact"), Mode.RETREAT, "mission.contact",
     "no contact"),
    ("contact lost", rep(F, mission_abort="contact lost"), Mode.RETREAT, "mission.contact",
     "contact lost"),
    ("battery", rep(F, "battery low"), Mode.RETREAT, "mission.battery", "battery low"),
    ("log", rep(F, "log write failed"), Mode.RETREAT, "mission.log", "log write failed"),
    ("reference stale", rep(F, ref_fresh=False), Mode.HOLD, "setpoint.stale", "reference stale"),
    ("motor lost", rep(F, "motor lost"), Mode.RETREAT, "motors-allowed.motor_lost", "motor lost"),
    # precedence: the earlier stage wins, whatever else fires in the same cycle
    ("estimator + gcs abort", rep(F, "estimator unhealthy", operator_abort=True), Mode.RETREAT,
     "estimator.unhealthy", "estimator unhealthy"),
    ("imu fault + tk3 lost", rep(F, "tk3 link lost", "imu fault"), Mode.RETREAT,
     "estimator.imu_fault", "imu fault"),
    ("mocap lost + estimator", rep(F, "mocap lost", "estimator unhealthy"), Mode.RETREAT,
     "estimator.unhealthy", "estimator unhealthy"),
    ("arm + stop", rep(F, "arm fault", stop=True), Mode.RETREAT, "links.arm", "arm fault"),
    ("stop + gcs abort", rep(F, stop=True, operator_abort=True), Mode.RETREAT, "mission.stop",
     "stop requested"),
    ("battery + motor lost", rep(F, "motor lost", "battery low"), Mode.RETREAT,
     "mission.battery", "battery low"),
    ("reference stale + contact lost", rep(F, ref_fresh=False, mission_abort="contact lost"),
     Mode.RETREAT, "mission.contact", "contact lost"),
    ("motor lost + reference stale", rep(F, "motor lost", ref_fresh=False), Mode.HOLD,
     "setpoint.stale", "reference stale"),
    # where the vehicle is sets the mode
    ("fault in the motor start", rep(S, "tk3 link lost"), Mode.MOTOR_STOP, "links.tk3",
     "tk3 link lost"),
    ("fault in the climb", rep(C, "executive overruns"), Mode.LAND, "links.executive",
     "executive overruns"),
    ("fault while landing", rep(D, "mocap lost"), Mode.LAND, "links.mocap", "mocap lost"),
    ("gcs abort on the ground", rep(G, operator_abort=True), Mode.ABORT,
     "mission.operator_abort", "operator abort"),
    ("stop on the ground", rep(G, stop=True), Mode.ABORT, "mission.stop", "stop requested"),
    # before the take-off command the preflight judges the links, not the supervisor
    ("link fault on the ground", rep(G, "mocap lost", "battery low"), Mode.NOMINAL, "", ""),
    ("link fault + gcs abort on the ground", rep(G, "mocap lost", operator_abort=True),
     Mode.ABORT, "mission.operator_abort", "operator abort"),
    # the mission is over: nothing to decide
    ("over", rep(Where.OVER, "mocap lost", operator_abort=True), Mode.NOMINAL, "", ""),
]  # fmt: skip


@pytest.mark.parametrize(
    ("report", "mode", "rule", "reason"), [t[1:] for t in TABLE], ids=[t[0] for t in TABLE]
)
def test_the_table(report, mode, rule, reason):
    d = decide(report)
    assert (d.mode, d.rule, d.reason) == (mode, rule, reason)
    if rule:
        assert d.stage.value == rule.split(".")[0]


def test_the_variants_of_the_retreat():
    assert decide(rep(F, "mocap lost")).descend
    assert decide(rep(F, "estimator unhealthy")).descend
    assert not decide(rep(F, "imu fault")).descend  # the IMU-free estimate has a position
    assert not decide(rep(F, "tk3 link lost")).descend
    assert not decide(rep(F, "arm fault")).fold_arm
    both = decide(rep(F, "arm fault", "mocap lost"))  # the mocap's rule: first in the links
    assert (both.rule, both.descend, both.fold_arm) == ("links.mocap", True, True)
    assert decide(rep(F, "EC instrument lost")).fold_arm
    # five rotors cannot hover: no hold before the landing (held, the position loop swung the
    # vehicle onto the pipe from the approach in the fault matrix)
    assert decide(rep(F, "motor lost")).descend


def test_the_rules_are_in_the_labelled_order_and_every_stage_has_one():
    ranks = [ORDER.index(r.stage) for r in RULES]
    assert ranks == sorted(ranks)
    assert {r.stage for r in RULES} == set(ORDER)
    assert all(r.label.startswith(r.stage.value + ".") for r in RULES)
    assert len({r.label for r in RULES}) == len(RULES)


def test_every_condition_the_watch_raises_has_its_rule():
    """Each name FaultMonitor can raise (all conditions at once) is a rule's fact."""
    m = FaultMonitor(_failsafe_cfg())
    inf = float("inf")
    bad = Measured(
        t_s=0.0, mocap_age_s=inf, state_healthy=False, imu_age_s=inf, arm_age_s=inf,
        arm_bad=True, ec_age_s=inf, battery_v=1.0, overrun_ratio=1.0, log_failed=True,
        motor_fault="motor 1 emergency", mocap_ee_age_s=inf, motor_stream_low=True,
        imu_fault=True, stall_s=1.0,
    )  # fmt: skip
    m.update(bad)
    raised = m.update(Measured(**{**bad.__dict__, "t_s": 100.0}))
    assert set(raised) == FAULTS


def _failsafe_cfg():
    from pathlib import Path

    from flightstack.config.stack import load_stack

    root = Path(__file__).resolve().parents[2]
    return load_stack(root / "config" / "stack.yaml").mission.failsafe


def test_the_first_failsafe_stays():
    sup = Supervisor()
    assert sup.step(rep(F, ref_fresh=False)).mode is Mode.HOLD  # not a failsafe: not kept
    assert sup.step(rep(F)).mode is Mode.NOMINAL
    first = sup.step(rep(F, operator_abort=True))
    assert (first.mode, first.reason) == (Mode.RETREAT, "operator abort")
    # a higher-precedence condition later changes nothing (the retreat is under way) ...
    later = sup.step(rep(D, "estimator unhealthy"))
    assert later == first
    # ... and is kept for the record
    assert sup.last.rule == "estimator.unhealthy"
    sup.reset()
    assert sup.step(rep(F)).mode is Mode.NOMINAL


def srep(**kw) -> StateReport:
    base = dict(usable=False, fresh=True, attitude_lost=False, attitude_std_ok=True,
                velocity_std_ok=True)  # fmt: skip
    return StateReport(**{**base, **kw})


LAW_TABLE = [
    ("healthy", srep(usable=True), Law.NORMAL, "estimator.usable"),
    ("stale", srep(fresh=False), Law.EMERGENCY, "estimator.stale"),
    ("no attitude", srep(attitude_lost=True), Law.EMERGENCY, "estimator.no_attitude"),
    ("attitude uncertain", srep(attitude_std_ok=False), Law.EMERGENCY,
     "estimator.attitude_uncertain"),
    ("velocity uncertain", srep(velocity_std_ok=False), Law.INERTIAL_ATTITUDE,
     "estimator.velocity_uncertain"),
    ("position lost only", srep(), Law.INERTIAL_VELOCITY, "estimator.position_lost"),
    # precedence: a stale state is an emergency whatever its covariance says
    ("stale and uncertain", srep(fresh=False, velocity_std_ok=False), Law.EMERGENCY,
     "estimator.stale"),
    ("no attitude and velocity uncertain", srep(attitude_lost=True, velocity_std_ok=False),
     Law.EMERGENCY, "estimator.no_attitude"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("state", "law", "rule"), [t[1:] for t in LAW_TABLE], ids=[t[0] for t in LAW_TABLE]
)
def test_the_control_law_table(state, law, rule):
    assert control_law(state) == (law, rule)


def test_the_law_rules_end_with_a_catch_all():
    assert LAW_RULES[-1][1](srep(usable=False, fresh=False))
