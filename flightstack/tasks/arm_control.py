"""The arm control task: joint-space law (paper eq. 2) at the arm rate (100-200 Hz).

Reads ``arm/state`` (servo positions) and ``ref`` (nominal joints and rates); publishes
``arm/cmd`` (servo velocities, torque on); ``events`` on changes.

**Stale inputs** (older than ``control.safety.stale_s``):

- ``arm/state`` stale or not ``ok``: zero velocity. Without the motor positions there is no
  feedback, and a servo in velocity mode commanded to zero holds its position against
  gravity; torque stays on, since dropping the arm in flight is worse than holding it.
- ``ref`` stale or missing: the last reference joints are held (zero nominal rate, the P term
  keeps the servos there); before any reference, zero velocity.

``params/set`` under ``control.*`` (the ground station) is taken at the start of a run
(:mod:`flightstack.tasks.live_params`); a ``control.arm`` one gives a new law (stateless,
replaced between two runs).
"""

from __future__ import annotations

import numpy as np

from ..control.arm import ArmJointLaw
from ..control.params import control_params
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ArmCmd, ArmState, Event, ParameterUpdate, Reference
from ..model.robot_model import RobotModel
from .controller import CONTROL_SECTIONS, is_fresh
from .live_params import SectionUpdates

ARM_STALE, REF_STALE = 1, 2


class ArmControlTask(Task):
    name = "arm_control"
    inputs = ("arm/state", "ref")
    requests = ("params/set",)
    outputs = ("arm/cmd", "events")

    def __init__(self, timing: TaskTiming, model: RobotModel, cfg, name: str | None = None):
        super().__init__(timing, name)
        params = control_params(cfg)
        self.stale_s = params.stale_s
        self.law = ArmJointLaw.from_model(params.arm, model)
        self.model = model
        self.live = SectionUpdates("control", cfg, CONTROL_SECTIONS)
        self.flags = ARM_STALE | REF_STALE
        self._held_q: np.ndarray | None = None  # last reference joints
        self._zero2 = np.zeros(2)

    def setup(self, bus: TaskBus) -> None:
        self.sub_arm = bus.latest("arm/state", ArmState)
        self.sub_ref = bus.latest("ref", Reference)
        self.pub_cmd = bus.publisher("arm/cmd", ArmCmd)
        self.pub_event = bus.publisher("events", Event)
        self.q_params = bus.queue("params/set", 64, ParameterUpdate)

    def _take_params(self, t_s: float) -> None:
        ups = [u for u in self.q_params.drain() if self.live.wants(u.path)]
        if not ups:
            return
        params, errors = self.live.take(ups, control_params)
        for e in errors:
            self.pub_event.publish(
                Event(t_s, t_s, severity=Event.WARNING, source=self.name, text=e[:96])
            )
        if params is not None and any(u.path.startswith("control.arm") for u in ups):
            self.law = ArmJointLaw.from_model(params.arm, self.model)

    def step(self, t_s: float) -> None:
        self._take_params(t_s)
        arm, ref = self.sub_arm.get(), self.sub_ref.get()
        flags = 0
        if not (is_fresh(arm, t_s, self.stale_s) and arm.ok):
            flags |= ARM_STALE
        if not is_fresh(ref, t_s, self.stale_s):
            flags |= REF_STALE
        self._report(t_s, flags)
        if not flags & REF_STALE:
            self._held_q = ref.q_arm
        if flags & ARM_STALE or self._held_q is None:
            v = self._zero2
        elif flags & REF_STALE:
            v = self.law.command(self._held_q, self._zero2, arm.q_motor)
        else:
            v = self.law.command(ref.q_arm, ref.dq_arm, arm.q_motor)
        self.pub_cmd.publish(ArmCmd(t_s, t_s, v_motor=v, enable=True))

    def _report(self, t_s: float, flags: int) -> None:
        changed, self.flags = flags ^ self.flags, flags
        for bit, what in ((ARM_STALE, "arm/state"), (REF_STALE, "ref")):
            if changed & bit:
                lost = bool(flags & bit)
                self.pub_event.publish(
                    Event(
                        t_s,
                        t_s,
                        severity=Event.WARNING if lost else Event.INFO,
                        source=self.name,
                        text=f"{what} {'stale: safe behaviour' if lost else 'fresh'}",
                    )
                )
