"""The flight task: runs the flight sequence (motor start, take-off, hover, landing, stop).

Reads ``state`` (healthy, pose, velocity), ``ee`` (the tip's offset from the rigid
kinematics), ``arm/state`` (the joints held on the ground) and ``motors/state`` (spinning and
emergency bits); publishes ``motors/control`` (START, STOP, EMERGENCY_STOP for the tk3 link)
and ``events``. The state machine is :mod:`flightstack.control.flight_sequence`.

**Bus only.** The flight task calls no other task. It hands every trajectory to play (its own:
ground hold, take-off, landing; a mission's) to the reference player as a hand-off on
``traj/play`` (:mod:`flightstack.reference.handoff`), knows what plays from the ``ref``
samples (``traj_id``, ``finished``), asks the controller to zero its integrals when the climb
starts (``control/cmd``), and publishes its state on ``flight`` (:class:`FlightStatus`: phase,
failure, motor fault, busy, the ground height and the reference tip's calibration) at the end
of every run. It takes requests on ``flight/cmd`` (TAKEOFF, LAND, STOP, EMERGENCY_STOP: the
mission, the ground station, the daemon's safe stop) and trajectories to fly from the hover
on ``traj/fly`` (a mission's), all drained at the start of its run: a request published at
tick k is acted upon at the flight task's first run after k, as the method calls it replaces
were. A ``traj/fly`` the sequence refuses (wrong phase, wrong start: checked against the
message's first knot and the last ``ref`` sample) is reported in ``flight.fly_result`` and an
event, and with ``land_if_refused`` the landing is requested in the same run.

**No trajectory is made in a tick.** Generating one (take-off, landing: the tip model over
hundreds of knots) and the player's check of it take milliseconds to tens of them. The
sequence's generators are wrapped (:class:`_DeferredTrajectories`) so that each generation is
a job on the daemon's worker (:mod:`flightstack.core.worker`), and every trajectory to play —
made here or given — is checked there too; the player keeps playing the old reference
meanwhile, and the sequence sees nothing as *played* while a job is pending. The result is
handed to the player at the first cycle after the request that finds it done (on the wall
clock), or at exactly the next cycle, waiting for it if need be (lockstep: reproducible).

With ``flight.auto_takeoff`` the sequence flies once by itself when ready
(``flight.ready_time_s`` of healthy, fresh inputs).

**Stale inputs** (older than ``flight.stale_s``): the stack is not *ready*: no start; during
the motor start, the start is aborted (STOP). In the air the controller's own stale-state
behaviour applies; the sequence keeps its phase. A stale ``motors/state`` is not a motor
failure (the tk3 link's watchdog judges its own stream); it keeps the motor stop waiting (then
an emergency stop after ``flight.motor_stop_timeout_s``).
"""

from __future__ import annotations

import math

import numpy as np

from ..config.flight import FlightConfig
from ..control.flight_sequence import (
    Command,
    FlightInputs,
    FlightOutput,
    FlightSequence,
    Motor,
    Phase,
    SequenceParams,
)
from ..control.flight_trajectories import FlightTrajectories, TipModel
from ..control.propeller_loss import PropellerLossJudge
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import (
    ArmState,
    ControlCommand,
    EePose,
    Event,
    FlightCommand,
    FlightStatus,
    MotorControl,
    MotorState,
    Reference,
    State,
    TrajectoryHandoff,
)
from ..core.worker import Job, Worker, WorkerDied
from ..model.arm import joint_pos_from_motor
from ..model.robot_model import RobotModel
from ..reference.check import check_trajectory
from ..reference.generators import MotionLimits
from ..reference.handoff import HandoffWriter, first_knot, load, relay
from ..reference.trajectory import TrajectoryError
from .controller import is_fresh
from .reference_player import ref_point

SPINNING, EMERGENCY = 0x20, 0x80  # MotorState.status bits
JOB_TIMEOUT_S = 30.0  # lockstep: a job that takes longer is a fault, not a wait
_NAN = math.nan


class _Generation:
    """A trajectory the sequence asked for, not made yet: the :class:`FlightTrajectories`
    method that makes it, its arguments, and the reference tip's calibration of that moment
    (the worker's generator is its own copy)."""

    __slots__ = ("args", "method", "tip_residual_R")

    def __init__(self, method: str, args: tuple, tip_residual_R: np.ndarray):
        self.method, self.args, self.tip_residual_R = method, args, tip_residual_R


class _Given:
    """A trajectory handed over on ``traj/fly``, not loaded yet: its first knot is the
    message's (the sequence's start check), the rest is loaded on the worker."""

    __slots__ = ("msg",)

    def __init__(self, msg: TrajectoryHandoff):
        self.msg = msg

    def knot(self, i: int):
        if i != 0:
            raise IndexError("a hand-off not loaded yet has only its first knot")
        return first_knot(self.msg)


class _DeferredTrajectories:
    """The sequence's :class:`FlightTrajectories` whose generators return a
    :class:`_Generation` (the sequence passes trajectories through untouched); everything
    else (the tip model, offsets) is the generator's own."""

    def __init__(self, inner: FlightTrajectories):
        self._inner = inner

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def _deferred(self, method: str, args: tuple) -> _Generation:
        return _Generation(method, args, self._inner.tip.residual_R.copy())

    def ground_hold(self, *args) -> _Generation:
        return self._deferred("ground_hold", args)

    def takeoff(self, *args) -> _Generation:
        return self._deferred("takeoff", args)

    def landing(self, *args) -> _Generation:
        return self._deferred("landing", args)


class TrajectoryMaker:
    """The flight task's trajectories, made (or loaded) and checked on the worker (sent to
    it once): :meth:`prepare` gives the hand-off to play."""

    def __init__(self, model: RobotModel, traj: FlightTrajectories, handoffs: HandoffWriter):
        self.model, self.traj, self.handoffs = model, traj, handoffs

    def prepare(self, play: _Generation | _Given, traj_id: int) -> TrajectoryHandoff:
        if isinstance(play, _Given):
            traj = load(play.msg)
        else:
            self.traj.tip.residual_R = play.tip_residual_R
            traj = getattr(self.traj, play.method)(*play.args)
        problems = check_trajectory(self.model, traj)
        if problems:
            raise TrajectoryError("trajectory refused: " + "; ".join(problems))
        if isinstance(play, _Given):  # the sender's file: passed on as it is
            return relay(play.msg, traj, 0.0)
        return self.handoffs.write(traj, traj_id)


class FlightTask(Task):
    name = "flight"
    inputs = ("state", "ee", "arm/state", "motors/state", "ref")
    requests = ("flight/cmd", "traj/fly")
    outputs = ("motors/control", "events", "flight", "traj/play", "control/cmd")

    def __init__(
        self,
        timing: TaskTiming,
        model: RobotModel,
        cfg: FlightConfig,
        control_cfg,
        ramp_up_s: float,
        worker: Worker,
        lockstep: bool,
        handoff_dir: str = "",
        name: str | None = None,
    ):
        super().__init__(timing, name)
        self.model = model
        self.cfg = cfg
        self.propeller_judge = PropellerLossJudge(
            cfg.propeller_loss_current_ratio, cfg.propeller_loss_s, cfg.propeller_loss_speed_min_hz
        )
        self._t_motors = math.nan
        self.worker = worker
        self.lockstep = lockstep
        self.handoffs = HandoffWriter(TrajectoryHandoff.FLIGHT, handoff_dir)
        self._job: Job | None = None  # the trajectory being made or checked
        self.jobs_late = 0  # wall clock: cycles that found the job not done yet
        ref = control_cfg.reference

        def trajectories() -> FlightTrajectories:
            return FlightTrajectories(
                model,
                MotionLimits.from_config(ref),
                float(ref.sample_hz),
                float(ref.landing_speed_m_s),
                float(ref.touchdown_depth_m),
            )

        self.seq = FlightSequence(
            SequenceParams(
                auto_takeoff=cfg.auto_takeoff,
                ready_time_s=cfg.ready_time_s,
                hover_height_m=cfg.hover_height_m,
                hover_time_s=cfg.hover_time_s,
                motor_start_timeout_s=cfg.motor_start_timeout_s,
                motor_stop_timeout_s=cfg.motor_stop_timeout_s,
                landed_speed_m_s=cfg.landed_speed_m_s,
                landed_time_s=cfg.landed_time_s,
                landed_timeout_s=cfg.landed_timeout_s,
                start_tolerance_m=cfg.start_tolerance_m,
                start_tolerance_rad=cfg.start_tolerance_rad,
                ramp_up_s=ramp_up_s,
                ramp_margin_s=1.0 / timing.rate_hz,
            ),
            _DeferredTrajectories(trajectories()),
        )
        self._maker = worker.share(TrajectoryMaker(model, trajectories(), self.handoffs))
        self._given_id = 0  # traj_id of the trajectory last handed to the player
        self._fly_id = 0  # the last traj/fly taken up, and what became of it
        self._fly_result = FlightStatus.FLY_NONE
        self._zero3 = np.zeros(3)

    def setup(self, bus: TaskBus) -> None:
        self.sub_state = bus.latest("state", State)
        self.sub_ee = bus.latest("ee", EePose)
        self.sub_arm = bus.latest("arm/state", ArmState)
        self.sub_motors = bus.latest("motors/state", MotorState)
        self.sub_ref = bus.latest("ref", Reference)
        self.q_cmd = bus.queue("flight/cmd", 16, FlightCommand)
        self.q_fly = bus.queue("traj/fly", 4, TrajectoryHandoff)
        self.pub_control = bus.publisher("motors/control", MotorControl)
        self.pub_event = bus.publisher("events", Event)
        self.pub_status = bus.publisher("flight", FlightStatus)
        self.pub_play = bus.publisher("traj/play", TrajectoryHandoff)
        self.pub_ctl = bus.publisher("control/cmd", ControlCommand)

    @property
    def phase(self) -> Phase:
        return self.seq.phase

    @property
    def tip(self) -> TipModel:
        """The reference tip of the nominal elastic arm, calibrated on the ground (its
        calibration goes out on ``flight.tip_residual_R``)."""
        return self.seq.traj.tip

    # ---- one cycle --------------------------------------------------------------------------

    def step(self, t_s: float) -> None:
        self._take_requests(t_s)
        inputs = self._inputs(t_s)  # nothing is played while a job is pending
        job, self._job = self._job, None
        out = self.seq.step(inputs)
        if job is not None and out.play is None:  # a newer request replaces an older one
            out = self._hand_over(t_s, job, out)
        if out.play is not None:
            play = out.play
            tid = play.msg.traj_id if isinstance(play, _Given) else self.handoffs.next_id()
            self._job = self.worker.submit(
                "flight trajectory", TrajectoryMaker.prepare, self._maker, play, tid
            )
        if out.reset_integrals:
            self.pub_ctl.publish(
                ControlCommand(t_s, t_s, action=ControlCommand.RESET_INTEGRALS, source=self.name)
            )
        if out.motor is not Motor.NONE:
            self.pub_control.publish(MotorControl(t_s, t_s, action=int(out.motor)))
        self._emit(t_s, out.events)
        self._publish_status(t_s)

    def _take_requests(self, t_s: float) -> None:
        """``flight/cmd`` then ``traj/fly``, in the order sent."""
        for c in self.q_cmd.drain():
            try:
                cmd = Command(c.action)
            except ValueError:
                self._event(t_s, Event.WARNING, f"flight/cmd action {c.action} from "
                            f"{c.source!r}: no such command")  # fmt: skip
                continue
            self.seq.command(cmd)
        for h in self.q_fly.drain():
            self._fly_id = h.traj_id
            try:
                self.seq.fly(_Given(h), ref_point(self.sub_ref.get()))
            except TrajectoryError as e:
                self._fly_result = FlightStatus.FLY_REFUSED
                self._event(t_s, Event.ERROR, f"trajectory {h.traj_id:#x} refused: {e}")
                if h.land_if_refused:
                    self.seq.command(Command.LAND)
                continue
            self._fly_result = FlightStatus.FLY_TAKEN

    def _hand_over(self, t_s: float, job: Job, out: FlightOutput) -> FlightOutput:
        """Hand the job's trajectory to the player, if done (lockstep: wait for it)."""
        if self.lockstep:
            self.wait_s += job.wait_lockstep(JOB_TIMEOUT_S, "flight: a trajectory job")
        if not job.done:
            self.jobs_late += 1
            self._job = job
            return out
        try:
            msg = job.result()
        except (TrajectoryError, WorkerDied) as e:  # a dead worker: as refused
            self._emit(t_s, out.events)
            return self.seq.refused(t_s, str(e))
        msg.t_pub_s = msg.t_sample_s = t_s  # made on the worker, published first here
        self.pub_play.publish(msg)
        self._given_id = msg.traj_id
        return out

    def _publish_status(self, t_s: float) -> None:
        seq = self.seq
        g = seq.ground
        self.pub_status.publish(
            FlightStatus(
                t_s,
                t_s,
                phase=seq.phase.value,
                failure=seq.failure[:96],
                motor_fault=seq.motor_fault[:32],
                busy=self._job is not None,
                ground_z_m=float(g.p_W_R[2]) if g is not None else _NAN,
                tip_residual_R=seq.traj.tip.residual_R,
                fly_id=self._fly_id,
                fly_result=self._fly_result,
            )
        )

    def _inputs(self, t_s: float) -> FlightInputs:
        stale = self.cfg.stale_s
        st, ee, arm, mot, ref = (
            self.sub_state.get(),
            self.sub_ee.get(),
            self.sub_arm.get(),
            self.sub_motors.get(),
            self.sub_ref.get(),
        )
        state_ok = is_fresh(st, t_s, stale) and st.healthy
        ee_ok = is_fresh(ee, t_s, stale) and ee.mocap_age_s <= stale
        arm_ok = is_fresh(arm, t_s, stale) and arm.ok
        motors_ok = is_fresh(mot, t_s, stale)
        status = mot.status if mot is not None else np.zeros(6, dtype=np.uint8)
        played = (
            self._job is None
            and self._given_id != 0
            and ref is not None
            and ref.traj_id == self._given_id
            and ref.finished
        )
        return FlightInputs(
            t_s=t_s,
            ready=bool(state_ok and ee_ok and arm_ok),
            p_W_R=st.p_W_R if st is not None else self._zero3,
            v_W_R=st.v_W_R if st is not None else self._zero3,
            q_W_R=st.q_W_R if st is not None else np.array([1.0, 0.0, 0.0, 0.0]),
            q_arm=joint_pos_from_motor(self.model, arm.q_motor) if arm is not None else np.zeros(2),
            tip_offset_W=ee.deflection if ee is not None else self._zero3,
            motors_fresh=motors_ok,
            n_spinning=int(np.count_nonzero(status & SPINNING)) if motors_ok else 0,
            motor_emergency=bool(np.any(status & EMERGENCY)) if motors_ok else False,
            propeller_lost=self._propeller_lost(t_s, mot) if motors_ok else 0,
            played=played,
            last_ref=ref_point(ref),
        )

    def _propeller_lost(self, t_s: float, mot: MotorState) -> int:
        """The motor judged to spin without its propeller (0: none); each new telemetry
        sample is judged once."""
        if mot.t_sample_s != self._t_motors:
            self._t_motors = mot.t_sample_s
            self.propeller_judge.update(mot.t_sample_s, mot.prop_speed_hz, mot.current_a)
        return self.propeller_judge.lost

    def _event(self, t_s: float, severity: int, text: str) -> None:
        self.pub_event.publish(Event(t_s, t_s, severity=severity, source=self.name, text=text[:96]))

    def _emit(self, t_s: float, events: list[tuple[int, str]]) -> None:
        for severity, text in events:
            self._event(t_s, severity, text)
        events.clear()


__all__ = ["Command", "FlightOutput", "FlightTask", "Phase"]
