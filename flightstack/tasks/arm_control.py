"""The arm control task: joint-space law (paper eq. 2) at the arm rate (100-200 Hz).

Reads ``arm/state`` (servo positions) and ``ref`` (nominal joints and rates); publishes
``arm/cmd`` (servo velocities, torque on); ``events`` on changes.

**The probe-tilt correction** (:mod:`~flightstack.control.probe_tilt`,
``control.arm.tilt_*``): in contact, joint 2's nominal reference is corrected by the integral
of the measured probe tilt about the joint axis, from ``ee`` (the probe's orientation, fused
from the end-effector MoCap body, and the tip), ``state`` (the vehicle's attitude, which turns
the joint axis into W) and the surface normal at the measured tip: from the mission's pipe
(``pipe``), or without one the reference's interaction frame. With ``ee`` or ``state`` stale or
unhealthy, or while the reference moves the joints, the correction is held; out of contact
it returns to zero at its rate limit.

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
from ..control.probe_tilt import ProbeTiltCorrection, pipe_inward_normal, tilt_error_rad
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ArmCmd, ArmState, EePose, Event, ParameterUpdate, Reference, State
from ..model.quat_floats import qrot, qz_axis
from ..model.robot_model import RobotModel
from ..planning.pipe import Pipe
from .controller import CONTROL_SECTIONS, is_fresh
from .live_params import SectionUpdates

ARM_STALE, REF_STALE = 1, 2


class ArmControlTask(Task):
    name = "arm_control"
    inputs = ("arm/state", "ref", "ee", "state")
    requests = ("params/set",)
    outputs = ("arm/cmd", "events")

    def __init__(
        self, timing: TaskTiming, model: RobotModel, cfg, name: str | None = None, pipe=None
    ):
        super().__init__(timing, name)
        params = control_params(cfg)
        self.stale_s = params.stale_s
        self.law = ArmJointLaw.from_model(params.arm, model)
        self.model = model
        self.live = SectionUpdates("control", cfg, CONTROL_SECTIONS)
        self.flags = ARM_STALE | REF_STALE
        self._held_q: np.ndarray | None = None  # last reference joints
        self._zero2 = np.zeros(2)
        self.tilt = ProbeTiltCorrection(params.arm.tilt)
        # every joint turns about z of the arm's base frame (planar arm: alpha = 0), in R
        self._axis_R = tuple(float(x) for x in model.T_R_B[:3, 2])
        self.period_s = 1.0 / timing.rate_hz
        # the pipe (a survey: centre on the axis, yaw, pitch) whose normal the probe must hold
        self._pipe = None
        if pipe is not None:
            p = Pipe.from_survey(pipe.center_W_m, pipe.axis_yaw_rad, pipe.axis_pitch_rad, 1, 1)
            self._pipe = (tuple(p.center_W_m.tolist()), tuple(p.axis_W.tolist()))
        self._t_last: float | None = None

    def setup(self, bus: TaskBus) -> None:
        self.sub_arm = bus.latest("arm/state", ArmState)
        self.sub_ref = bus.latest("ref", Reference)
        self.sub_ee = bus.latest("ee", EePose)
        self.sub_state = bus.latest("state", State)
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
        dt = self._dt(t_s)
        if flags & ARM_STALE or self._held_q is None:
            self._correct(dt, t_s, flags, ref, None)
            v = self._zero2
        elif flags & REF_STALE:
            q, dq = self._correct(dt, t_s, flags, ref, self._held_q)
            v = self.law.command(q, dq, arm.q_motor)
        else:
            q, dq = self._correct(dt, t_s, flags, ref, ref.q_arm, ref.dq_arm)
            v = self.law.command(q, dq, arm.q_motor)
        self.pub_cmd.publish(ArmCmd(t_s, t_s, v_motor=v, enable=True))

    def _dt(self, t_s: float) -> float:
        dt = self.period_s if self._t_last is None else t_s - self._t_last
        self._t_last = t_s
        return min(max(dt, 0.5 * self.period_s), 2.0 * self.period_s)

    def measured_tilt(self, t_s: float, ref: Reference) -> float | None:
        """The probe's tilt about the joint axis (rad, :func:`~flightstack.control.
        probe_tilt.tilt_error_rad`) to the inward normal at the tip, or None without a fresh
        end-effector estimate and healthy vehicle state."""
        ee, st = self.sub_ee.get(), self.sub_state.get()
        if not (is_fresh(ee, t_s, self.stale_s) and ee.mocap_age_s <= self.stale_s):
            return None
        if not (is_fresh(st, t_s, self.stale_s) and st.healthy):
            return None
        a_W = qrot(st.q_W_R.tolist(), self._axis_R)
        n = None if self._pipe is None else pipe_inward_normal(*self._pipe, ee.p_W_E.tolist())
        if n is None:
            n = qz_axis(ref.q_W_I.tolist())
        return tilt_error_rad(qz_axis(ee.q_W_E.tolist()), n, a_W)

    def _correct(self, dt: float, t_s: float, flags: int, ref, q_arm, dq_arm=None):
        """Advance the tilt correction; the corrected ``(q_arm, dq_arm)`` of the reference
        (``dq_arm`` None: a held reference, zero nominal rate)."""
        tilt = self.tilt
        tilt.p = self.law.p.tilt  # new gains (ground station) come with a new law
        in_contact = not flags & REF_STALE and bool(ref.in_contact)
        if not tilt.enabled and tilt.c_rad == 0.0:
            return q_arm, self._zero2 if dq_arm is None else dq_arm
        e = self.measured_tilt(t_s, ref) if in_contact and not flags & ARM_STALE else None
        blocked = 0
        if q_arm is not None:
            q2 = float(q_arm[1]) + tilt.c_rad
            blocked = 1 if q2 >= self.law.q_max[1] else -1 if q2 <= self.law.q_min[1] else 0
        rate = 0.0 if dq_arm is None else max(abs(x) for x in dq_arm.tolist())
        c = tilt.step(dt, in_contact, e, blocked, rate)
        if q_arm is None:
            return None, None
        q = np.array((float(q_arm[0]), float(q_arm[1]) + c))
        dq0, dq1 = (0.0, 0.0) if dq_arm is None else dq_arm.tolist()
        return q, np.array((dq0, dq1 + tilt.rate_rad_s))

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
