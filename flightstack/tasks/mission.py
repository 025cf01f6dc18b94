"""The mission task (50 Hz): runs the inspection mission and its failsafes.

Binds :mod:`flightstack.mission` to the bus. It reads ``state``, ``ref`` (the hand-off and
segment being played, its time), ``flight`` (the flight sequence's phase, failure, motor
fault, busy, ground height and reference tip), ``ec/features`` (contact), ``arm/state``,
``imu``, ``mocap/othex``, ``ec/raw`` and ``battery`` (ages and link rates); its requests are
the operator's ``mission/cmd`` (the ground station; STOP is the daemon's safe stop: the
abort "stop requested"), ``health/executive`` (overruns) and the logger's reports on
``health`` (the flight log: preflight refuses a start while it cannot be written, and a
write failure in flight is the failsafe "log write failed" or, with
``mission.failsafe.log_failure: continue``, a warning). It publishes ``mission`` (phase,
active failsafe) and ``events``.

It acts through the flight task by the bus, like the flight task acts through the player:
``flight/cmd`` (take-off, land) and ``traj/fly`` (the transfer, the plan, a re-approach, a
failsafe's retreat; trajectories built by :mod:`flightstack.mission.maneuvers`, handed over
as :mod:`flightstack.reference.handoff` files). A maneuver's trajectory is made (and its file
written) on the daemon's worker (:mod:`flightstack.core.worker`), never inside a tick, and
published at a later cycle (the next one in lockstep); the flight task takes it at its next
run. Nothing counts as played meanwhile: *played* is the ``ref`` samples' ``traj_id`` being
the hand-off's and ``finished``, with the flight task not ``busy``. A hand-off the flight
task refuses (``flight.fly_result``) is reported at the next run and the trajectory before
it stays the mission's; a retreat is sent ``land_if_refused``: the flight task lands at once.

**The plan** is read from ``mission.plan_file`` (written by ``flightstack plan``) or, when
that is empty, planned at start-up from ``mission.mission_file`` (about 1.5 s, before the
executive starts). A plan that does not load or fails the nominal-model check stops the
start-up with the reason (:class:`MissionSetupError`).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from ..config.mission import MissionConfig, pipe_text
from ..config.mission_run import MissionRunConfig
from ..control.flight_sequence import MOTORS_ON, Command, Phase
from ..control.flight_trajectories import TipModel
from ..core.bus import Bus
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import (
    ArmState,
    Battery,
    ComponentHealth,
    EcFeatures,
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
    State,
    TrajectoryHandoff,
)
from ..core.worker import Job, Worker
from ..estimation.health import Flag
from ..mission.machine import (
    FINAL,
    OWN_SEGMENTS,
    Maneuver,
    MissionInputs,
    MissionMachine,
    MissionParams,
    MissionPhase,
    Operator,
)
from ..mission.maneuvers import Generators, reapproach, retreat, transfer
from ..mission.monitor import (
    TK3_MOTOR_STREAM_LOW,
    FaultMonitor,
    LinkRates,
    LogReport,
    Measured,
    log_failed,
    log_failures,
    rate_failures,
)
from ..planning.pipe import Pipe
from ..reference.check import check_trajectory
from ..reference.generators import MotionLimits
from ..reference.handoff import HandoffWriter, stamped
from ..reference.trajectory import Trajectory, TrajectoryError
from .controller import is_fresh
from .reference_player import ref_point

IMU_FAULT = int(Flag.IMU_FAULT)  # the state is the IMU-free estimate (estimation/imu_fault.py)

INF = math.inf
STATUS_PERIOD_S = 0.1  # s, ``mission`` between changes
JOB_TIMEOUT_S = 30.0  # lockstep: making a maneuver longer than this is a fault, not a wait
OPERATOR = {
    MissionCommand.START: Operator.START,
    MissionCommand.ABORT: Operator.ABORT,
    MissionCommand.LAND: Operator.LAND,
}


class MissionSetupError(RuntimeError):
    """The mission or its plan cannot be flown (named file, reason)."""


@dataclass(frozen=True)
class LoadedPlan:
    trajectory: Trajectory
    segment_names: dict[int, str]
    source: str  # file, or "planned at start-up"


class MissionTask(Task):
    name = "mission"
    inputs = (
        "state",
        "ref",
        "ec/features",
        "arm/state",
        "imu",
        "mocap/othex",
        "mocap/ee",
        "ec/raw",
        "battery",
        "flight",
    )
    requests = ("mission/cmd", "health", "health/executive")
    outputs = ("mission", "events", "flight/cmd", "traj/fly")

    def __init__(
        self,
        timing: TaskTiming,
        model,
        cfg: MissionRunConfig,
        mission: MissionConfig,
        plan: LoadedPlan,
        bus: Bus,
        limits: MotionLimits,
        sample_hz: float,
        expected_hz: dict[str, float],
        calibration_loaded: bool,
        stale_s: float,
        touchdown_depth_m: float = 0.05,
        worker: Worker | None = None,
        lockstep: bool = True,
        name: str | None = None,
        log_expected: bool = False,
        handoff_dir: str = "",
    ):
        """``log_expected``: the daemon runs a logger, whose reports the preflight requires."""
        super().__init__(timing, name)
        self.log_expected = log_expected
        self._log: LogReport | None = None  # the logger's last report
        self._motor_stream_low = False  # the tk3 link's last report: a motor's M stream low
        self._log_warned = False
        self.worker = worker if worker is not None else Worker("mission")
        self.lockstep = lockstep
        self._job: tuple[Maneuver, Job] | None = None  # a maneuver being made
        self.cfg = cfg
        self.mission = mission
        self.plan = plan
        self.model = model
        self.bus = bus  # for the topics' counters (link rates)
        self.handoffs = HandoffWriter(TrajectoryHandoff.MISSION, handoff_dir)
        self.handoffs.prepare(plan.trajectory)  # at start-up: its hand-offs write nothing
        self._cmd_seq = 0
        self.gen = Generators(model, limits, sample_hz)
        self.expected_hz = expected_hz
        self.calibration_loaded = calibration_loaded
        self.stale_s = stale_s
        self.touchdown_depth_m = touchdown_depth_m
        pipe = mission.pipe
        self.pipe = Pipe.from_survey(
            pipe.center_W_m, pipe.axis_yaw_rad, pipe.axis_pitch_rad, pipe.diameter_m,
            pipe.length_m,
        )  # fmt: skip
        self.machine = MissionMachine(
            MissionParams(
                auto_start=cfg.auto_start,
                preflight_hold_s=cfg.preflight.hold_s,
                preflight_timeout_s=cfg.preflight.timeout_s,
                contact_timeout_s=cfg.contact.timeout_s,
                contact_lost_s=cfg.contact.lost_s,
                reapproaches=cfg.contact.reapproaches,
                resume_back_s=cfg.contact.resume_back_s,
            )
        )
        self.monitor = FaultMonitor(cfg.failsafe)
        self.rates = LinkRates(cfg.preflight.window_s)
        self._status_key: tuple | None = None  # (phase, failsafe, armed) last published
        self._next_status_s = -INF
        self._flying = 0  # traj_id of the trajectory last handed to the flight task
        self._plan_offset: float | None = None  # t in _flying - t in the plan, plan parts only
        # the hand-off sent and not yet taken up: (traj_id, maneuver, _flying and offset before)
        self._sent: tuple[int, Maneuver, int, float | None] | None = None
        self._flight: FlightStatus | None = None  # the flight task's last status
        self._mocap_t = -INF  # capture time of the last tracked vehicle MoCap
        self._mocap_ee_t = -INF  # ... and of the end-effector's
        self._exec_last: tuple[int, int] | None = None
        self._imu_last: tuple[int, int] | None = None  # (seq, messages published)
        self._requests: list[Operator] = []
        self._stop = ""  # abort() asked, with this reason
        self._announced = False
        self._overrun_ratio = 0.0
        self._stall_s = 0.0  # the longest tick lateness of the executive's last report
        self._exec_report_t: float | None = None  # ... and the report's time

    def setup(self, bus: TaskBus) -> None:
        self.sub = {
            "state": bus.latest("state", State),
            "ref": bus.latest("ref", Reference),
            "ec": bus.latest("ec/features", EcFeatures),
            "arm": bus.latest("arm/state", ArmState),
            "imu": bus.latest("imu", Imu),
            "mocap": bus.latest("mocap/othex", MocapPose),
            "mocap_ee": bus.latest("mocap/ee", MocapPose),
            "ec_raw": bus.latest("ec/raw", EcRaw),
            "battery": bus.latest("battery", Battery),
        }
        self.sub_flight = bus.latest("flight", FlightStatus)
        self.sub_exec = bus.latest("health/executive", ExecutiveStats)
        self.q_health = bus.queue("health", 64, ComponentHealth)
        self.q_cmd = bus.queue("mission/cmd", 8, MissionCommand)
        self.pub_status = bus.publisher("mission", MissionStatus)
        self.pub_event = bus.publisher("events", Event)
        self.pub_flight = bus.publisher("flight/cmd", FlightCommand)
        self.pub_fly = bus.publisher("traj/fly", TrajectoryHandoff)

    # ---- the flight task, as its status says ------------------------------------------------

    @property
    def flight_phase(self) -> Phase:
        """The flight sequence's phase (idle before its first status)."""
        f = self._flight
        return Phase(f.phase) if f is not None else Phase.IDLE

    def _flight_command(self, t_s: float, cmd: Command) -> None:
        self._cmd_seq += 1
        self.pub_flight.publish(
            FlightCommand(t_s, t_s, action=int(cmd), seq=self._cmd_seq, source=self.name)
        )

    def _tip(self) -> TipModel:
        """The flight sequence's reference tip, as calibrated on the ground."""
        tip = TipModel(self.model)
        if self._flight is not None:
            tip.residual_R = self._flight.tip_residual_R.copy()
        return tip

    def _check_handoff(self, t_s: float) -> None:
        """The hand-off sent, taken up or refused by the flight task since."""
        f, sent = self._flight, self._sent
        if sent is None or f is None or f.fly_id != sent[0]:
            return
        self._sent = None
        if f.fly_result == FlightStatus.FLY_REFUSED:
            _, maneuver, self._flying, self._plan_offset = sent
            self._event(t_s, Event.ERROR, f"{maneuver.value} refused by the flight task")

    # ---- one cycle --------------------------------------------------------------------------

    @property
    def phase(self) -> MissionPhase:
        return self.machine.phase

    @property
    def flying(self) -> bool:
        """The mission has commanded the take-off and is not over."""
        return self.machine.phase not in (MissionPhase.WAITING, MissionPhase.PREFLIGHT, *FINAL)

    def step(self, t_s: float) -> None:
        m = self.machine
        self._flight = self.sub_flight.get()
        self._check_handoff(t_s)
        if not self._announced:  # the log says what was planned (metrics: passes expected)
            self._announced = True
            self._event(t_s, Event.INFO, self._plan_text())
        measured = self._measure(t_s)
        # Failsafes watch the flight, from the take-off command on (before it, the preflight
        # checks judge the same quantities and the vehicle is on the ground).
        watching = m.phase not in (MissionPhase.WAITING, MissionPhase.PREFLIGHT, *FINAL)
        faults = self.monitor.update(measured) if watching else ()
        if watching and measured.log_failed and not self._log_warned:
            self._log_warned = True
            if self.cfg.failsafe.log_failure == "continue":
                text = "flight log lost: flying on (log_failure: continue)"
                self._event(t_s, Event.WARNING, text)
        ec = self.sub["ec"].get()
        ec_contact = bool(ec is not None and t_s - ec.t_sample_s <= self.stale_s and ec.contact)
        self._take_maneuver(t_s)
        segment, plan_t = self._segment(t_s)
        preflight = m.phase is MissionPhase.PREFLIGHT
        cmds = self.q_cmd.drain()
        if any(c.action == MissionCommand.STOP for c in cmds):
            self._stop = "stop requested"  # the daemon's safe stop
        ops = tuple(OPERATOR[c.action] for c in cmds if c.action in OPERATOR)
        ops, self._requests = ops + tuple(self._requests), []
        f, ref = self._flight, self.sub["ref"].get()
        out = m.step(
            MissionInputs(
                t_s=t_s,
                flight=self.flight_phase,
                flight_failure=f.failure if f is not None else "",
                played=self._job is None
                and not (f is not None and f.busy)
                and self._flying != 0
                and ref is not None
                and ref.traj_id == self._flying
                and ref.finished,
                segment=segment,
                plan_time_s=plan_t,
                preflight_failures=self._preflight(t_s) if preflight else (),
                faults=faults,
                ec_contact=ec_contact,
                operator=ops,
                stop=self._stop,
            )
        )
        self._stop = ""
        if out.maneuver is not None:
            self._fly(t_s, out.maneuver, out.resume_at_s, out.descend, out.fold_arm)
        if out.flight is not None:
            self._flight_command(t_s, out.flight)
        for severity, text in out.events:
            self._event(t_s, severity, text)
        self._publish_status(t_s)

    def _publish_status(self, t_s: float) -> None:
        """``mission`` at once on a change of phase, failsafe or arming, else at
        STATUS_PERIOD_S: the phase times in the log stay exact, and a watcher in another
        process (``flightstack sitl``'s progress line) costs the loop a Zenoh put 10 times a
        second, not 50 (a put costs ~100 us of the daemon's CPU)."""
        m = self.machine
        key = (m.phase, m.abort_reason, self.flight_phase in MOTORS_ON)
        if key == self._status_key and t_s < self._next_status_s:
            return
        self._status_key, self._next_status_s = key, t_s + STATUS_PERIOD_S
        self.pub_status.publish(
            MissionStatus(
                t_s,
                t_s,
                phase=m.phase.value,
                failsafe=m.abort_reason[:24],
                phase_time_s=t_s - m.since_s,
                armed=key[2],
            )
        )

    def _plan_text(self) -> str:
        names = self.plan.segment_names.values()
        passes = sum(1 for n in names if n.startswith("pass"))
        tr = self.plan.trajectory
        contact = float(np.sum(np.diff(tr.t_s)[tr.in_contact[:-1]]))
        return (
            f"plan: {passes} passes, {tr.duration_s:.1f} s, {contact:.1f} s of contact "
            f"({self.plan.source})"
        )

    # ---- what the machine is told -----------------------------------------------------------

    def _counts(self) -> dict[str, int]:
        bus = self.bus
        return {
            name: bus.topic_stats(topic).published
            for name, topic in (
                ("imu", "imu"),
                ("mocap", "mocap/othex"),
                ("arm", "arm/state"),
                ("ec", "ec/raw"),
            )
        }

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
        counts = self._counts()
        self.rates.update(t_s, counts)
        for h in self.q_health.drain():
            if h.component == "logger":
                self._log = LogReport(h.level, h.flags, h.text)
            elif h.component == "tk3":
                self._motor_stream_low = bool(h.flags & TK3_MOTOR_STREAM_LOW)
        return Measured(
            t_s=t_s,
            mocap_age_s=t_s - self._mocap_t,
            mocap_ee_age_s=t_s - self._mocap_ee_t,
            state_healthy=bool(is_fresh(st, t_s, self.stale_s) and st.healthy),
            imu_age_s=self._imu_gap_s(t_s, imu, counts["imu"]),
            arm_age_s=t_s - arm.t_sample_s if arm is not None else INF,
            arm_bad=arm is not None and not (arm.ok and not arm.hw_error.any()),
            ec_age_s=t_s - raw.t_sample_s if raw is not None else INF,
            battery_v=bat.voltage_v if bat is not None else 0.0,
            overrun_ratio=self._overrun_ratio,
            stall_s=self._stall_s,
            exec_report_t_s=self._exec_report_t,
            log_failed=log_failed(self._log),
            motor_fault=self._flight.motor_fault if self._flight is not None else "",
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
            gap_s = max(gap_s, missing / self.expected_hz["imu"])
        self._imu_last = (imu.seq, published)
        return gap_s

    def _preflight(self, t_s: float) -> tuple[str, ...]:
        pf = self.cfg.preflight
        fails = rate_failures(self.rates.rates(), self.expected_hz, pf.min_rate_ratio)
        st = self.sub["state"].get()
        if not (is_fresh(st, t_s, self.stale_s) and st.healthy):
            fails.append("estimator not healthy")
        else:
            pos_std = math.sqrt(float(st.cov_diag[:3].max()))
            att_std = math.sqrt(float(st.cov_diag[6:9].max()))
            if pos_std > pf.position_std_max_m or att_std > pf.attitude_std_max_rad:
                fails.append(
                    f"estimator not converged (std {pos_std * 1e3:.1f} mm, "
                    f"{math.degrees(att_std):.2f} deg)"
                )
        if not self.calibration_loaded:
            fails.append("no EC calibration")
        fails += log_failures(self._log, self.log_expected)
        bat = self.sub["battery"].get()
        if bat is not None and 0.0 < bat.voltage_v < self.cfg.failsafe.battery_low_v:
            fails.append(f"battery {bat.voltage_v:.1f} V low")
        return tuple(fails)

    def _segment(self, t_s: float) -> tuple[str | None, float | None]:
        """The segment being played and its plan time, if it is the mission's trajectory."""
        ref = self.sub["ref"].get()
        if self._flying == 0 or ref is None or ref.traj_id != self._flying:
            return None, None
        name = OWN_SEGMENTS.get(ref.segment) or self.plan.segment_names.get(ref.segment)
        if name is None:
            return None, None
        plan_t = None
        if self._plan_offset is not None and ref.segment not in OWN_SEGMENTS:
            plan_t = ref.t_traj_s - self._plan_offset
        return name, plan_t

    # ---- what the machine asks --------------------------------------------------------------

    def _fly(
        self, t_s: float, maneuver: Maneuver, resume_at_s: float, descend: bool, fold: bool
    ) -> None:
        """Start making the maneuver's trajectory on the worker (a newer one replaces it)."""
        held = ref_point(self.sub["ref"].get())
        if held is None:
            self._event(t_s, Event.ERROR, f"{maneuver.value}: no reference held")
            return
        touchdown = self._touchdown_z() if descend else None
        traj_id = self.handoffs.next_id()
        job = self.worker.submit(
            maneuver.value, self._make, maneuver, held, resume_at_s, touchdown, fold,
            self._tip(), traj_id,
        )  # fmt: skip
        self._job = (maneuver, job)

    def _take_maneuver(self, t_s: float) -> None:
        """Hand the maneuver made on the worker to the flight task: at the first cycle that
        finds it done (wall clock), at the cycle after the request (lockstep, waiting)."""
        if self._job is None:
            return
        maneuver, job = self._job
        if self.lockstep:  # a wait the wall clock does not have: not this task's cost
            t0 = time.perf_counter()
            if not job.wait(JOB_TIMEOUT_S):
                raise RuntimeError(
                    f"mission: making {maneuver.value} took over {JOB_TIMEOUT_S:g} s"
                )
            self.wait_s += time.perf_counter() - t0
        if not job.done:
            return
        self._job = None
        try:
            msg, offset = job.result()
        except TrajectoryError as e:
            self._event(t_s, Event.ERROR, f"{maneuver.value} refused: {e}")
            if maneuver is Maneuver.RETREAT:  # the vehicle lands from where it is
                self._flight_command(t_s, Command.LAND)
            return
        self.pub_fly.publish(stamped(msg, t_s))
        self._sent = (msg.traj_id, maneuver, self._flying, self._plan_offset)
        self._flying, self._plan_offset = msg.traj_id, offset

    def _make(
        self,
        maneuver: Maneuver,
        held,
        resume_at_s: float,
        touchdown_z: float | None,
        fold: bool,
        tip: TipModel,
        traj_id: int,
    ) -> tuple[TrajectoryHandoff, float | None]:
        """On the worker: the maneuver's trajectory (its hand-off written) and its offset in
        the plan."""
        traj, offset = self._trajectory(maneuver, held, resume_at_s, touchdown_z, fold, tip)
        retreat_ = maneuver is Maneuver.RETREAT  # refused: the vehicle lands from where it is
        return self.handoffs.write(traj, traj_id, land_if_refused=retreat_), offset

    def _trajectory(
        self,
        maneuver: Maneuver,
        held,
        resume_at_s: float,
        touchdown_z: float | None,
        fold: bool,
        tip: TipModel,
    ) -> tuple[Trajectory, float | None]:
        """The maneuver's trajectory and its offset in the plan (pure)."""
        g, plan = self.gen, self.plan.trajectory
        offset: float | None = None
        if maneuver is Maneuver.TRANSFER:
            traj = transfer(g, tip, held, plan)
        elif maneuver is Maneuver.PLAN:
            traj, offset = plan, 0.0
        elif maneuver is Maneuver.REAPPROACH:
            c = self.mission.contact
            traj, offset = reapproach(g, held, plan, resume_at_s, c.standoff_m + c.preload_depth_m)
        else:
            fs = self.cfg.failsafe
            traj = retreat(
                g,
                tip,
                held,
                self.pipe,
                np.array(self.mission.departure.q_arm_rad) if fold else held.q_arm.copy(),
                fs.retreat_m,
                fs.retreat_hold_s,
                fs.backoff_m,
                fs.near_surface_m,
                touchdown_z,
            )
        return traj, offset

    def _touchdown_z(self) -> float | None:
        """The vehicle's height pressed on the ground it took off from (as its landing)."""
        f = self._flight
        if f is None or math.isnan(f.ground_z_m):
            return None
        return f.ground_z_m - self.touchdown_depth_m

    def _event(self, t_s: float, severity: int, text: str) -> None:
        self.pub_event.publish(Event(t_s, t_s, severity=severity, source=self.name, text=text[:96]))


# ---- factory ---------------------------------------------------------------------------------


def load_plan(cfg: MissionRunConfig, mission: MissionConfig, ctx) -> LoadedPlan:
    """The plan of the mission: from ``plan_file``, or planned now."""
    if cfg.plan_file:
        from ..reference.io import read_trajectory

        try:
            traj, meta = read_trajectory(cfg.plan_file)
        except (OSError, TrajectoryError) as e:
            raise MissionSetupError(f"mission.plan_file {cfg.plan_file}: {e}") from e
        if meta.get("mission") != mission.name:
            raise MissionSetupError(
                f"mission.plan_file {cfg.plan_file}: planned for mission "
                f"'{meta.get('mission')}', not '{mission.name}' ({cfg.mission_file})"
            )
        if "pipe" in meta and meta["pipe"] != pipe_text(mission.pipe):
            raise MissionSetupError(
                f"mission.plan_file {cfg.plan_file}: planned for the pipe {meta['pipe']}, not "
                f"the one of {cfg.mission_file} ({pipe_text(mission.pipe)}): plan it again"
            )
        names = {}
        for item in meta.get("segments", "").split(";"):
            k, sep, v = item.partition("=")
            if sep:
                names[int(k)] = v
        plan = LoadedPlan(traj, names, cfg.plan_file)
    else:
        from ..config.robot import load_robot
        from ..planning.errors import PlanningError
        from ..planning.planner import Planner

        print(f"mission: planning {mission.name} ({cfg.mission_file})", file=sys.stderr)
        try:
            p = Planner(ctx.model(), load_robot(ctx.robot_path), ctx.cfg.control, mission).plan()
        except PlanningError as e:
            raise MissionSetupError(f"mission {cfg.mission_file}: cannot be planned: {e}") from e
        plan = LoadedPlan(p.trajectory, dict(enumerate(p.segment_names)), "planned at start-up")
        print(
            f"mission: planned {p.trajectory.duration_s:.1f} s, "
            f"{p.summary['contact_s']:.1f} s of contact",
            file=sys.stderr,
        )
    problems = check_trajectory(ctx.model(), plan.trajectory)
    if problems:
        raise MissionSetupError(f"mission plan ({plan.source}): " + "; ".join(problems[:3]))
    return plan


def make_mission_task(ctx, timing: TaskTiming) -> MissionTask:
    cfg = ctx.cfg.mission
    if cfg is None:
        raise MissionSetupError("config tasks.mission: the stack config has no mission section")
    mission = ctx.mission()  # the one site description, as the logger keeps it
    plan = load_plan(cfg, mission, ctx)
    links = ctx.cfg.links
    expected = {
        "imu": float(links.tk3.imu_rate_hz),
        "mocap": float(cfg.preflight.mocap_rate_hz),
        "arm": float(links.arm.cycle_hz) if "arm_link" in ctx.cfg.tasks else 0.0,
        "ec": float(links.ec.rate_hz),
    }
    ref = ctx.cfg.control.reference
    return MissionTask(
        timing,
        ctx.model(),
        cfg,
        mission,
        plan,
        ctx.bus,
        MotionLimits.from_config(ref),
        float(ref.sample_hz),
        expected,
        calibration_loaded="ec" in ctx.cfg.tasks,  # (the ec task's start-up loads it)
        stale_s=ctx.cfg.flight.stale_s,
        touchdown_depth_m=float(ref.touchdown_depth_m),
        worker=ctx.worker(),
        lockstep=ctx.lockstep,
        log_expected="logger" in ctx.cfg.tasks,
        handoff_dir=ctx.cfg.bus.handoff_dir,
    )
