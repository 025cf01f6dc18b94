"""The flight task: runs the flight sequence (motor start, take-off, hover, landing, stop).

Reads ``state`` (healthy, pose, velocity), ``ee`` (the tip's offset from the rigid
kinematics), ``arm/state`` (the joints held on the ground) and ``motors/state`` (spinning and
emergency bits); publishes ``motors/control`` (START, STOP, EMERGENCY_STOP for the tk3 link)
and ``events``. The state machine is :mod:`flightstack.control.flight_sequence`.

**One publisher of ``ref``.** The flight task does not publish references: it hands the
trajectories it generates (ground hold, take-off, landing) and the ones it is given
(:meth:`FlightTask.fly`, a mission's) to the reference player (:meth:`ReferencePlayerTask.play
<flightstack.tasks.reference_player.ReferencePlayerTask.play>`), which it must run before in
the tick; and it resets the controller's integrals when the climb starts
(:meth:`ControllerTask.reset_integrals`). Those two are method calls on the tasks it is built
with, like a mission's calls to the player.

**No trajectory is made in a tick.** Generating one (take-off, landing: the tip model over
hundreds of knots) and the player's check of it take milliseconds to tens of them. The
sequence's generators are wrapped (:class:`_DeferredTrajectories`) so that each generation is
a job on the daemon's worker (:mod:`flightstack.core.worker`), and every trajectory to play —
made here or given — is checked there too; the player keeps playing the old reference
meanwhile, and the sequence sees nothing as *played* while a job is pending. The result is
handed to the player at the first cycle after the request that finds it done (on the wall
clock), or at exactly the next cycle, waiting for it if need be (lockstep: reproducible).

**Commands.** :meth:`FlightTask.command` (TAKEOFF, LAND, STOP, EMERGENCY_STOP) until a
``flight/command`` topic exists; with ``flight.auto_takeoff`` the sequence flies once by
itself when ready (``flight.ready_time_s`` of healthy, fresh inputs).

**Stale inputs** (older than ``flight.stale_s``): the stack is not *ready*: no start; during
the motor start, the start is aborted (STOP). In the air the controller's own stale-state
behaviour applies; the sequence keeps its phase. A stale ``motors/state`` is not a motor
failure (the tk3 link's watchdog judges its own stream); it keeps the motor stop waiting (then
an emergency stop after ``flight.motor_stop_timeout_s``).
"""

from __future__ import annotations

import math
import time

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
from ..core.msgs import ArmState, EePose, Event, MotorControl, MotorState, State
from ..core.worker import Job, Worker
from ..model.arm import joint_pos_from_motor
from ..model.robot_model import RobotModel
from ..reference.generators import MotionLimits
from ..reference.trajectory import Trajectory, TrajectoryError
from .controller import ControllerTask, is_fresh
from .reference_player import ReferencePlayerTask

SPINNING, EMERGENCY = 0x20, 0x80  # MotorState.status bits
JOB_TIMEOUT_S = 30.0  # lockstep: a job that takes longer is a fault, not a wait


class _Generation:
    """A trajectory the sequence asked for, not made yet: the call that makes it."""

    __slots__ = ("args", "fn")

    def __init__(self, fn, args):
        self.fn, self.args = fn, args

    def make(self) -> Trajectory:
        return self.fn(*self.args)


class _DeferredTrajectories:
    """The sequence's :class:`FlightTrajectories` whose generators return a
    :class:`_Generation` (the sequence passes trajectories through untouched); everything
    else (the tip model, offsets) is the generator's own."""

    def __init__(self, inner: FlightTrajectories):
        self._inner = inner

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def ground_hold(self, *args) -> _Generation:
        return _Generation(self._inner.ground_hold, args)

    def takeoff(self, *args) -> _Generation:
        return _Generation(self._inner.takeoff, args)

    def landing(self, *args) -> _Generation:
        return _Generation(self._inner.landing, args)


class FlightTask(Task):
    name = "flight"
    inputs = ("state", "ee", "arm/state", "motors/state")
    outputs = ("motors/control", "events")

    def __init__(
        self,
        timing: TaskTiming,
        model: RobotModel,
        cfg: FlightConfig,
        control_cfg,
        ramp_up_s: float,
        player: ReferencePlayerTask,
        controller: ControllerTask | None,
        worker: Worker,
        lockstep: bool,
        name: str | None = None,
    ):
        super().__init__(timing, name)
        self.model = model
        self.cfg = cfg
        self.propeller_judge = PropellerLossJudge(
            cfg.propeller_loss_current_ratio, cfg.propeller_loss_s, cfg.propeller_loss_speed_min_hz
        )
        self._t_motors = math.nan
        self.player = player
        self.controller = controller
        self.worker = worker
        self.lockstep = lockstep
        self._job: Job | None = None  # the trajectory being made or checked
        self.jobs_late = 0  # wall clock: cycles that found the job not done yet
        ref = control_cfg.reference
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
            _DeferredTrajectories(
                FlightTrajectories(
                    model,
                    MotionLimits.from_config(ref),
                    float(ref.sample_hz),
                    float(ref.landing_speed_m_s),
                    float(ref.touchdown_depth_m),
                )
            ),
        )
        self._given: Trajectory | None = None  # the trajectory last handed to the player
        self._zero3 = np.zeros(3)

    def setup(self, bus: TaskBus) -> None:
        self.sub_state = bus.latest("state", State)
        self.sub_ee = bus.latest("ee", EePose)
        self.sub_arm = bus.latest("arm/state", ArmState)
        self.sub_motors = bus.latest("motors/state", MotorState)
        self.pub_control = bus.publisher("motors/control", MotorControl)
        self.pub_event = bus.publisher("events", Event)

    # ---- requests (the flight/command topic, later) -----------------------------------------

    @property
    def phase(self) -> Phase:
        return self.seq.phase

    @property
    def tip_offset_W(self) -> np.ndarray:
        """The tip's offset from the rigid kinematics measured on the ground (W, m)."""
        return self.seq.tip_offset_W

    @property
    def tip(self) -> TipModel:
        """The reference tip of the nominal elastic arm, calibrated on the ground: a mission's
        trajectory gets the sequence's own tip with ``tip.apply(trajectory)``."""
        return self.seq.traj.tip

    def command(self, cmd: Command) -> None:
        self.seq.command(cmd)

    def fly(self, traj: Trajectory) -> None:
        """Play ``traj`` from the hover; it must start at the pose held. Raises
        TrajectoryError (wrong phase, wrong start; the player's checks come after the next
        cycle and, if they fail, the hover is kept)."""
        self.seq.fly(traj, self.player.last)

    @property
    def busy(self) -> bool:
        """A trajectory is being made or checked (nothing counts as played meanwhile)."""
        return self._job is not None

    # ---- one cycle --------------------------------------------------------------------------

    def step(self, t_s: float) -> None:
        inputs = self._inputs(t_s)  # nothing is played while a job is pending
        job, self._job = self._job, None
        out = self.seq.step(inputs)
        if job is not None and out.play is None:  # a newer request replaces an older one
            out = self._hand_over(t_s, job, out)
        if out.play is not None:
            self._job = self.worker.submit("flight trajectory", self._prepare, out.play)
        if out.reset_integrals and self.controller is not None:
            self.controller.reset_integrals()
        if out.motor is not Motor.NONE:
            self.pub_control.publish(MotorControl(t_s, t_s, action=int(out.motor)))
        self._emit(t_s, out.events)

    def _prepare(self, play: Trajectory | _Generation) -> Trajectory:
        """On the worker: make the trajectory if it is a request, then check it."""
        traj = play.make() if isinstance(play, _Generation) else play
        self.player.check(traj)
        return traj

    def _hand_over(self, t_s: float, job: Job, out: FlightOutput) -> FlightOutput:
        """Give the job's trajectory to the player, if done (lockstep: wait for it)."""
        if self.lockstep:  # a wait the wall clock does not have: not this task's cost
            t0 = time.perf_counter()
            if not job.wait(JOB_TIMEOUT_S):
                raise RuntimeError(f"flight: a trajectory job took over {JOB_TIMEOUT_S:g} s")
            self.wait_s += time.perf_counter() - t0
        if not job.done:
            self.jobs_late += 1
            self._job = job
            return out
        try:
            traj = job.result()
        except TrajectoryError as e:
            self._emit(t_s, out.events)
            return self.seq.refused(t_s, str(e))
        self.player.queue(traj)
        self._given = traj
        return out

    def _inputs(self, t_s: float) -> FlightInputs:
        stale = self.cfg.stale_s
        st, ee, arm, mot = (
            self.sub_state.get(),
            self.sub_ee.get(),
            self.sub_arm.get(),
            self.sub_motors.get(),
        )
        state_ok = is_fresh(st, t_s, stale) and st.healthy
        ee_ok = is_fresh(ee, t_s, stale) and ee.mocap_age_s <= stale
        arm_ok = is_fresh(arm, t_s, stale) and arm.ok
        motors_ok = is_fresh(mot, t_s, stale)
        status = mot.status if mot is not None else np.zeros(6, dtype=np.uint8)
        p = self.player
        played = self._job is None and self._given is not None and p.has_played(self._given)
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
            last_ref=p.last,
        )

    def _propeller_lost(self, t_s: float, mot: MotorState) -> int:
        """The motor judged to spin without its propeller (0: none); each new telemetry
        sample is judged once."""
        if mot.t_sample_s != self._t_motors:
            self._t_motors = mot.t_sample_s
            self.propeller_judge.update(mot.t_sample_s, mot.prop_speed_hz, mot.current_a)
        return self.propeller_judge.lost

    def _emit(self, t_s: float, events: list[tuple[int, str]]) -> None:
        for severity, text in events:
            self.pub_event.publish(
                Event(t_s, t_s, severity=severity, source=self.name, text=text[:96])
            )
        events.clear()


__all__ = ["Command", "FlightOutput", "FlightTask", "Phase"]
