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
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ArmState, EePose, Event, MotorControl, MotorState, State
from ..model.arm import joint_pos_from_motor
from ..model.robot_model import RobotModel
from ..reference.generators import MotionLimits
from ..reference.trajectory import Trajectory, TrajectoryError
from .controller import ControllerTask, is_fresh
from .reference_player import ReferencePlayerTask

SPINNING, EMERGENCY = 0x20, 0x80  # MotorState.status bits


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
        name: str | None = None,
    ):
        super().__init__(timing, name)
        self.model = model
        self.cfg = cfg
        self.player = player
        self.controller = controller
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
            FlightTrajectories(
                model,
                MotionLimits.from_config(ref),
                float(ref.sample_hz),
                float(ref.landing_speed_m_s),
                float(ref.touchdown_depth_m),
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
        TrajectoryError (wrong phase, wrong start; the player's checks come at the next
        cycle and, if they fail, the hover is kept)."""
        self.seq.fly(traj, self.player.last)

    # ---- one cycle --------------------------------------------------------------------------

    def step(self, t_s: float) -> None:
        out = self.seq.step(self._inputs(t_s))
        if out.play is not None:
            try:
                self.player.play(out.play)
                self._given = out.play
            except TrajectoryError as e:
                self._emit(t_s, out.events)
                out = self.seq.refused(t_s, str(e))
        if out.reset_integrals and self.controller is not None:
            self.controller.reset_integrals()
        if out.motor is not Motor.NONE:
            self.pub_control.publish(MotorControl(t_s, t_s, action=int(out.motor)))
        self._emit(t_s, out.events)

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
        played = self._given is not None and p.has_played(self._given)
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
            played=played,
            last_ref=p.last,
        )

    def _emit(self, t_s: float, events: list[tuple[int, str]]) -> None:
        for severity, text in events:
            self.pub_event.publish(
                Event(t_s, t_s, severity=severity, source=self.name, text=text[:96])
            )
        events.clear()


__all__ = ["Command", "FlightOutput", "FlightTask", "Phase"]
