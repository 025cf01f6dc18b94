"""The supervisor task (the mission's rate, just before it): the tasks' reports in, ``safety`` out.

It measures what the policy needs from the bus (the ages of the links' streams, the hole in
the IMU's sequence numbers, the executive's slips and stalls, the tk3 link's and the logger's
``health``, the battery), turns them into the watch's conditions with their persistence
(:class:`~flightstack.mission.monitor.FaultMonitor`, from the take-off command on), takes the
requests (``mission/cmd``: the ground station's ABORT and LAND, the daemon's STOP) and the
mission's own abort request (``mission.abort_request``), and asks the one policy
(:mod:`flightstack.safety.supervisor`) for its decision, which it publishes on ``safety`` at
once when it changes and every ``STATUS_PERIOD_S`` otherwise (with an event on a change).

Where the vehicle is comes from the ``mission`` and ``flight`` status. A mission under way
flies the decision itself (the mission task runs right after this one in the same tick:
``config/stack.yaml``, ``tasks.supervisor``, so a condition seen here is flown from that tick,
as when the mission watched the links itself). Without one (a plain flight, or the motors on
the ground) only the requests count, and this task asks the flight sequence for the mode on
``flight/cmd`` (LAND, STOP), once.
"""

from __future__ import annotations

import math

from ..config.mission_run import FailsafeConfig
from ..control.flight_sequence import AIRBORNE, Command, Phase
from ..core.bus import Bus
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import (
    ArmState,
    Battery,
    ComponentHealth,
    EcRaw,
    Event,
    ExecutiveStats,
    FlightCommand,
    FlightStatus,
    Imu,
    MissionCommand,
    MissionStatus,
    MocapPose,
    Reference,
    SafetyStatus,
    State,
)
from ..estimation.health import Flag
from ..mission.machine import FINAL, FLYING, MissionPhase
from ..mission.monitor import TK3_MOTOR_STREAM_LOW, FaultMonitor, LogReport, Measured, log_failed
from ..safety.supervisor import ORDER, WATCHED, Decision, Mode, Report, Supervisor, Where

IMU_FAULT = int(Flag.IMU_FAULT)  # the state is the IMU-free estimate (estimation/imu_fault.py)
INF = math.inf
STATUS_PERIOD_S = 0.1  # s, ``safety`` between changes
_DESCENDING = (MissionPhase.LANDING, MissionPhase.RETREAT, MissionPhase.SAFE_LANDING)
_STAGES = {s.value: s for s in ORDER}


def where(mission: MissionStatus | None, flight: FlightStatus | None) -> Where:
    """Where the vehicle is, from the mission's phase and the flight sequence's."""
    phase = MissionPhase(mission.phase) if mission is not None else None
    fphase = Phase(flight.phase) if flight is not None else Phase.IDLE
    if phase is MissionPhase.TAKEOFF:
        return Where.MOTOR_START if fphase is Phase.MOTOR_START else Where.CLIMB
    if phase in FLYING:
        return Where.FLYING
    if phase in _DESCENDING:
        return Where.DESCENDING
    # no mission under way: a plain flight, or nothing
    if fphase in AIRBORNE:
        return Where.PLAIN_AIRBORNE
    if fphase is Phase.MOTOR_START:
        return Where.PLAIN_MOTORS
    if phase in (MissionPhase.WAITING, MissionPhase.PREFLIGHT):
        return Where.GROUND
    assert phase is None or phase in FINAL
    return Where.OVER


_PLAIN = {Where.PLAIN_AIRBORNE: Command.LAND, Where.PLAIN_MOTORS: Command.STOP}


def decision_of(msg: SafetyStatus | None) -> Decision:
    """The decision a ``safety`` message carries (NOMINAL without one)."""
    if msg is None:
        return Decision(Mode.NOMINAL)
    stage = _STAGES.get(msg.rule.partition(".")[0])
    return Decision(Mode(msg.mode), stage, msg.rule, msg.reason, msg.descend, msg.fold_arm)


class SupervisorTask(Task):
    name = "supervisor"
    inputs = ("state", "ref", "imu", "mocap/othex", "mocap/ee", "arm/state", "ec/raw", "battery")
    requests = ("mission", "flight", "mission/cmd", "health", "health/executive")
    outputs = ("safety", "events", "flight/cmd")

    def __init__(
        self,
        timing: TaskTiming,
        cfg: FailsafeConfig,
        bus: Bus,
        imu_rate_hz: float,
        stale_s: float,
        name: str | None = None,
    ):
        super().__init__(timing, name)
        self.bus = bus  # for the IMU's counter (the hole in its sequence numbers)
        self.imu_rate_hz = imu_rate_hz
        self.stale_s = stale_s
        self.monitor = FaultMonitor(cfg)
        self.policy = Supervisor()
        self.decision = Decision(Mode.NOMINAL)
        self._mocap_t = -INF  # capture time of the last tracked vehicle MoCap
        self._mocap_ee_t = -INF  # ... and of the end-effector's
        self._exec_last: tuple[int, int] | None = None
        self._imu_last: tuple[int, int] | None = None  # (seq, messages published)
        self._overrun_ratio = 0.0
        self._stall_s = 0.0  # the longest tick lateness of the executive's last report
        self._exec_report_t: float | None = None  # ... and the report's time
        self._log: LogReport | None = None
        self._motor_stream_low = False
        self._key: tuple | None = None
        self._next_status_s = -INF
        self._seq = 0  # flight/cmd sent

    def setup(self, bus: TaskBus) -> None:
        self.sub = {
            "state": bus.latest("state", State),
            "ref": bus.latest("ref", Reference),
            "arm": bus.latest("arm/state", ArmState),
            "imu": bus.latest("imu", Imu),
            "mocap": bus.latest("mocap/othex", MocapPose),
            "mocap_ee": bus.latest("mocap/ee", MocapPose),
            "ec_raw": bus.latest("ec/raw", EcRaw),
            "battery": bus.latest("battery", Battery),
        }
        self.sub_mission = bus.latest("mission", MissionStatus)
        self.sub_flight = bus.latest("flight", FlightStatus)
        self.sub_exec = bus.latest("health/executive", ExecutiveStats)
        self.q_health = bus.queue("health", 64, ComponentHealth)
        self.q_cmd = bus.queue("mission/cmd", 8, MissionCommand)
        self.pub = bus.publisher("safety", SafetyStatus)
        self.pub_flight = bus.publisher("flight/cmd", FlightCommand)
        self.pub_event = bus.publisher("events", Event)

    def step(self, t_s: float) -> None:
        measured = self._measure(t_s)
        mission, flight = self.sub_mission.get(), self.sub_flight.get()
        at = where(mission, flight)
        # watched from the take-off command on (before it, the preflight judges the same)
        faults = self.monitor.update(measured) if at in WATCHED else ()
        actions = {c.action for c in self.q_cmd.drain()}
        ref = self.sub["ref"].get()
        was_latched = self.policy.latched is not None
        d = self.policy.step(
            Report(
                where=at,
                faults=frozenset(faults),
                stop=MissionCommand.STOP in actions,
                operator_abort=MissionCommand.ABORT in actions,
                operator_land=MissionCommand.LAND in actions,
                mission_abort=mission.abort_request if mission is not None else "",
                # (no reference yet: the controller holds the first healthy state, on the
                # ground; a reference that stops is the setpoint rule's)
                ref_fresh=ref is None or t_s - ref.t_sample_s <= self.stale_s,
            )
        )
        self.decision = d
        if d.failsafe and not was_latched and at in _PLAIN:  # no mission to fly it
            self._seq += 1
            self.pub_flight.publish(
                FlightCommand(t_s, t_s, action=int(_PLAIN[at]), seq=self._seq, source=self.name)
            )
        self._publish(t_s, d)

    def _publish(self, t_s: float, d: Decision) -> None:
        key = (d, self.policy.last.rule)
        changed = key != self._key
        if not changed and t_s < self._next_status_s:
            return
        if changed and (self._key is None or d != self._key[0]):
            text = f"{d.mode.value}" + (f": {d.reason} ({d.rule})" if d.rule else "")
            sev = Event.INFO if d.mode is Mode.NOMINAL else Event.WARNING
            self.pub_event.publish(Event(t_s, t_s, severity=sev, source=self.name, text=text))
        self._key, self._next_status_s = key, t_s + STATUS_PERIOD_S
        self.pub.publish(
            SafetyStatus(
                t_s,
                t_s,
                mode=d.mode.value,
                rule=d.rule,
                reason=d.reason[:32],
                descend=d.descend,
                fold_arm=d.fold_arm,
                latched=self.policy.latched is not None,
                last_rule=self.policy.last.rule,
            )
        )

    # ---- what the watch is told -------------------------------------------------------------

    def _measure(self, t_s: float) -> Measured:
        s = self.sub
        mc = s["mocap"].get()
        if mc is not None and mc.tracked:
            self._mocap_t = max(self._mocap_t, mc.t_sample_s)
        me = s["mocap_ee"].get()
        if me is not None and me.tracked:
            self._mocap_ee_t = max(self._mocap_ee_t, me.t_sample_s)
        st, arm, imu, raw = s["state"].get(), s["arm"].get(), s["imu"].get(), s["ec_raw"].get()
        bat = s["battery"].get()
        ex = self.sub_exec.get()
        if ex is not None:
            # Late ticks (slips: the executive fell behind its clock) are what endangers the
            # control; a task over its budget within an on-time tick does not. In lockstep
            # the clock waits for the stack: no slip.
            if self._exec_last is not None and ex.ticks > self._exec_last[0]:
                d_missed = ex.slips - self._exec_last[1]  # base periods missed
                d_periods = ex.ticks - self._exec_last[0] + d_missed
                self._overrun_ratio = d_missed / d_periods
                self._stall_s = ex.stall_max_us * 1e-6
                self._exec_report_t = ex.t_sample_s
            self._exec_last = (ex.ticks, ex.slips)
        for h in self.q_health.drain():
            if h.component == "logger":
                self._log = LogReport(h.level, h.flags, h.text)
            elif h.component == "tk3":
                self._motor_stream_low = bool(h.flags & TK3_MOTOR_STREAM_LOW)
        f = self.sub_flight.get()
        fresh = st is not None and t_s - st.t_sample_s <= self.stale_s
        return Measured(
            t_s=t_s,
            mocap_age_s=t_s - self._mocap_t,
            mocap_ee_age_s=t_s - self._mocap_ee_t,
            state_healthy=bool(fresh and st.healthy),
            imu_age_s=self._imu_gap_s(t_s, imu, self.bus.topic_stats("imu").published),
            arm_age_s=t_s - arm.t_sample_s if arm is not None else INF,
            arm_bad=arm is not None and not (arm.ok and not arm.hw_error.any()),
            ec_age_s=t_s - raw.t_sample_s if raw is not None else INF,
            battery_v=bat.voltage_v if bat is not None else 0.0,
            overrun_ratio=self._overrun_ratio,
            stall_s=self._stall_s,
            exec_report_t_s=self._exec_report_t,
            log_failed=log_failed(self._log),
            motor_fault=f.motor_fault if f is not None else "",
            motor_stream_low=self._motor_stream_low,
            imu_fault=st is not None and bool(st.flags & IMU_FAULT),
        )

    def _imu_gap_s(self, t_s: float, imu: Imu | None, published: int) -> float:
        """How long the IMU stream has been missing: its age on the wall clock, and, since in
        lockstep the IMU *is* the clock (a gap does not age anything), the frames the board's
        sequence numbers say were lost since the last cycle, at the IMU rate."""
        if imu is None:
            return INF
        gap_s = t_s - imu.t_sample_s
        if self._imu_last is not None:
            missing = (imu.seq - self._imu_last[0]) - (published - self._imu_last[1])
            gap_s = max(gap_s, missing / self.imu_rate_hz)
        self._imu_last = (imu.seq, published)
        return gap_s


def make_supervisor_task(ctx, timing: TaskTiming) -> SupervisorTask:
    cfg = ctx.cfg.mission
    if cfg is None:
        raise ValueError("config tasks.supervisor: the stack config has no mission section")
    return SupervisorTask(
        timing,
        cfg.failsafe,
        ctx.bus,
        float(ctx.cfg.links.tk3.imu_rate_hz),
        stale_s=ctx.cfg.flight.stale_s,
    )
