"""The mission task (50 Hz): runs the inspection mission and its failsafes.

Binds :mod:`flightstack.mission` to the bus. It reads ``state``, ``ref`` (the hand-off and
segment being played, its time), ``flight`` (the flight sequence's phase, failure, busy,
ground height and reference tip), ``ec/features`` (contact), ``imu``, ``mocap/othex``,
``arm/state`` and ``ec/raw`` (link rates, preflight), ``battery`` (preflight) and ``safety``
(the supervisor's decision: a failsafe is flown from it, :mod:`flightstack.safety.supervisor`;
the supervisor task watches the links); its requests are the operator's START on
``mission/cmd`` (ABORT, LAND and the daemon's STOP are the supervisor's) and the logger's
reports on ``health`` (preflight refuses a start while the flight log cannot be written; with
``mission.failsafe.log_failure: continue`` a write failure in flight is a warning). It
publishes ``mission`` (phase, active failsafe, its own abort request) and ``events``.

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
from dataclasses import dataclass

import numpy as np

from ..config.mission import MissionConfig, pipe_text
from ..config.mission_run import MissionRunConfig
from ..control.flight_sequence import MOTORS_ON, Command, Phase
from ..control.flight_trajectories import TipModel
from ..core.bus import Bus
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import (
    Battery,
    ComponentHealth,
    EcFeatures,
    Event,
    FlightCommand,
    FlightStatus,
    MissionCommand,
    MissionStatus,
    Reference,
    SafetyStatus,
    State,
    TrajectoryHandoff,
)
from ..core.worker import Job, Worker, WorkerDied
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
from ..mission.monitor import LinkRates, LogReport, log_failed, log_failures, rate_failures
from ..planning.pipe import Pipe
from ..reference.check import check_trajectory
from ..reference.generators import MotionLimits
from ..reference.handoff import HandoffWriter, stamped
from ..reference.trajectory import Trajectory, TrajectoryError
from .controller import is_fresh
from .reference_player import ref_point
from .supervisor import decision_of

INF = math.inf
STATUS_PERIOD_S = 0.1  # s, ``mission`` between changes
JOB_TIMEOUT_S = 30.0  # lockstep: making a maneuver longer than this is a fault, not a wait
OPERATOR = {MissionCommand.START: Operator.START}  # abort, land, stop: the supervisor's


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
        "ec/raw",
        "battery",
        "flight",
        "safety",
    )
    requests = ("mission/cmd", "health")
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
        self.expected_hz = expected_hz
        self.calibration_loaded = calibration_loaded
        self.stale_s = stale_s
        self.touchdown_depth_m = touchdown_depth_m
        pipe = mission.pipe
        self.pipe = Pipe.from_survey(
            pipe.center_W_m, pipe.axis_yaw_rad, pipe.axis_pitch_rad, pipe.diameter_m,
            pipe.length_m,
        )  # fmt: skip
        # what the worker makes the maneuvers with, sent to it once (the plan with it)
        self._maker = self.worker.share(
            ManeuverMaker(
                Generators(model, limits, sample_hz), plan.trajectory, self.pipe, mission,
                cfg.failsafe, self.handoffs,
            )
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
        self.rates = LinkRates(cfg.preflight.window_s)
        self._status_key: tuple | None = None  # (phase, failsafe, armed, request) published
        self._next_status_s = -INF
        self._flying = 0  # traj_id of the trajectory last handed to the flight task
        self._plan_offset: float | None = None  # t in _flying - t in the plan, plan parts only
        # the hand-off sent and not yet taken up: (traj_id, maneuver, _flying and offset before)
        self._sent: tuple[int, Maneuver, int, float | None] | None = None
        self._flight: FlightStatus | None = None  # the flight task's last status
        self._announced = False

    def setup(self, bus: TaskBus) -> None:
        self.sub = {
            "state": bus.latest("state", State),
            "ref": bus.latest("ref", Reference),
            "ec": bus.latest("ec/features", EcFeatures),
            "battery": bus.latest("battery", Battery),
        }
        self.sub_flight = bus.latest("flight", FlightStatus)
        self.sub_safety = bus.latest("safety", SafetyStatus)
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
        self._measure(t_s)
        watching = m.phase not in (MissionPhase.WAITING, MissionPhase.PREFLIGHT, *FINAL)
        if watching and log_failed(self._log) and not self._log_warned:
            self._log_warned = True
            if self.cfg.failsafe.log_failure == "continue":
                text = "flight log lost: flying on (log_failure: continue)"
                self._event(t_s, Event.WARNING, text)
        ec = self.sub["ec"].get()
        ec_contact = bool(ec is not None and t_s - ec.t_sample_s <= self.stale_s and ec.contact)
        self._take_maneuver(t_s)
        segment, plan_t = self._segment(t_s)
        preflight = m.phase is MissionPhase.PREFLIGHT
        ops = tuple(OPERATOR[c.action] for c in self.q_cmd.drain() if c.action in OPERATOR)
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
                ec_contact=ec_contact,
                operator=ops,
                safe=decision_of(self.sub_safety.get()),
            )
        )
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
        key = (m.phase, m.abort_reason, self.flight_phase in MOTORS_ON, m.abort_request)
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
                abort_request=m.abort_request[:24],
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

    def _measure(self, t_s: float) -> None:
        """The preflight's view: the link rates and the logger's last report."""
        self.rates.update(t_s, self._counts())
        for h in self.q_health.drain():
            if h.component == "logger":
                self._log = LogReport(h.level, h.flags, h.text)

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
        tip = self._flight.tip_residual_R.copy() if self._flight is not None else np.zeros(3)
        job = self.worker.submit(
            maneuver.value, ManeuverMaker.make, self._maker, maneuver, held, resume_at_s,
            touchdown, fold, tip, traj_id,
        )  # fmt: skip
        self._job = (maneuver, job)

    def _take_maneuver(self, t_s: float) -> None:
        """Hand the maneuver made on the worker to the flight task: at the first cycle that
        finds it done (wall clock), at the cycle after the request (lockstep, waiting)."""
        if self._job is None:
            return
        maneuver, job = self._job
        if self.lockstep:
            self.wait_s += job.wait_lockstep(JOB_TIMEOUT_S, f"mission: making {maneuver.value}")
        if not job.done:
            return
        self._job = None
        try:
            msg, offset = job.result()
        except (TrajectoryError, WorkerDied) as e:  # a dead worker: as refused
            self._event(t_s, Event.ERROR, f"{maneuver.value} refused: {e}")
            if maneuver is Maneuver.RETREAT:  # the vehicle lands from where it is
                self._flight_command(t_s, Command.LAND)
            return
        self.pub_fly.publish(stamped(msg, t_s))
        self._sent = (msg.traj_id, maneuver, self._flying, self._plan_offset)
        self._flying, self._plan_offset = msg.traj_id, offset

    def _touchdown_z(self) -> float | None:
        """The vehicle's height pressed on the ground it took off from (as its landing)."""
        f = self._flight
        if f is None or math.isnan(f.ground_z_m):
            return None
        return f.ground_z_m - self.touchdown_depth_m

    def _event(self, t_s: float, severity: int, text: str) -> None:
        self.pub_event.publish(Event(t_s, t_s, severity=severity, source=self.name, text=text[:96]))


# ---- factory ---------------------------------------------------------------------------------


class ManeuverMaker:
    """The mission's maneuvers, made on the worker (pure; sent to it once, the plan with it):
    :meth:`make` gives the hand-off (its file written) and the offset in the plan."""

    def __init__(self, gen: Generators, plan: Trajectory, pipe: Pipe, mission, failsafe,
                 handoffs: HandoffWriter):  # fmt: skip
        self.gen, self.plan, self.pipe, self.handoffs = gen, plan, pipe, handoffs
        c = mission.contact
        self.reach_m = c.standoff_m + c.preload_depth_m
        self.q_arm_departure = np.array(mission.departure.q_arm_rad)
        fs = failsafe
        self.retreat = (fs.retreat_m, fs.retreat_hold_s, fs.backoff_m, fs.near_surface_m)
        self.landing_clearance_m = fs.landing_clearance_m

    def make(
        self,
        maneuver: Maneuver,
        held,
        resume_at_s: float,
        touchdown_z: float | None,
        fold: bool,
        tip_residual_R: np.ndarray,
        traj_id: int,
    ) -> tuple[TrajectoryHandoff, float | None]:
        tip = TipModel(self.gen.model)
        tip.residual_R = tip_residual_R
        traj, offset = self.trajectory(maneuver, held, resume_at_s, touchdown_z, fold, tip)
        retreat_ = maneuver is Maneuver.RETREAT  # refused: the vehicle lands from where it is
        return self.handoffs.write(traj, traj_id, land_if_refused=retreat_), offset

    def trajectory(
        self,
        maneuver: Maneuver,
        held,
        resume_at_s: float,
        touchdown_z: float | None,
        fold: bool,
        tip: TipModel,
    ) -> tuple[Trajectory, float | None]:
        """The maneuver's trajectory and its offset in the plan."""
        g, plan = self.gen, self.plan
        offset: float | None = None
        if maneuver is Maneuver.TRANSFER:
            traj = transfer(g, tip, held, plan)
        elif maneuver is Maneuver.PLAN:
            traj, offset = plan, 0.0
        elif maneuver is Maneuver.REAPPROACH:
            traj, offset = reapproach(g, held, plan, resume_at_s, self.reach_m)
        else:
            q_arm = self.q_arm_departure if fold else held.q_arm.copy()
            traj = retreat(
                g, tip, held, self.pipe, q_arm, *self.retreat, touchdown_z,
                landing_clearance_m=self.landing_clearance_m,
            )  # fmt: skip
        return traj, offset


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
