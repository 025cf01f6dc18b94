"""The vehicle controller task: position + attitude + allocation, one 500 Hz cycle.

Reads ``state`` (UKF), ``ee`` (end-effector estimate), ``ref`` (nominal sample) and
``arm/state`` (for ``q_arm`` in ``g2``, ``M22`` and the rigid tip); publishes ``wrench``
(demanded and achieved) and ``motors/cmd`` (signed propeller speeds); ``events`` on changes.

**Why one task for position, attitude and allocation.** The position and attitude laws
together make the one body wrench the allocation consumes, and the ``wrench`` topic carries
both the demand and what allocation achieved: as separate tasks, either two tasks publish
``wrench`` or the allocation reads its own output. In one task the order is fixed and
visible (attitude -> position -> allocation -> integrals), the anti-windup sees *this* cycle's
saturation, and no tick of latency separates the demand from the propellers. The executive
still times the whole cycle against its budget.

**Stale and unhealthy inputs** (older than ``control.safety.stale_s``, 0.5 s), checked in this
fixed order each cycle, each a bit of :attr:`ControllerTask.flags`:

1. ``state`` stale, missing or not ``healthy``: a safe output, the law the supervisor's
   estimator rules allow on what is left of the estimate (:meth:`ControllerTask.safe_mode`,
   :func:`flightstack.safety.supervisor.control_law`; the vehicle's safe mode, retreat or
   landing, is the supervisor task's decision, flown by the mission):

   - INERTIAL_VELOCITY: the state is fresh, the IMU flows (no IMU, NaN or initialisation
     flag) and the attitude and velocity 1-sigma are within ``control.safety``'s inertial
     limits — the position is lost (MoCap lost), the inertial prediction is not: the
     reference is flown as a velocity profile at a closed-loop attitude, never climbing
     (:meth:`~flightstack.control.controller.VehicleController.inertial`);
   - INERTIAL_ATTITUDE: the same, the velocity too uncertain: the emergency descent at a
     closed-loop attitude;
   - EMERGENCY: otherwise, no feedback is possible: LAAS nhfc's emergency descent, open loop
     at the reference attitude (:meth:`~flightstack.control.controller.VehicleController.
     open_loop`).

   Integrals frozen in all three. Before the first healthy state nothing is published (the
   motors were never commanded).
2. ``ref`` stale or missing: HOLD. The last reference pose is held with zero rates and
   accelerations; with no reference yet, the pose of the first healthy state (and the
   measured arm) is held.
3. ``ee`` stale (message, or its MoCap older than the limit): the end-effector position and
   velocity come from the rigid kinematics of the state and the arm (the deflection is lost,
   the loop stays closed).
4. ``arm/state`` stale, not ``ok`` or with a servo hardware error: ``q_arm`` and its rate are
   taken from the reference, and the end-effector from the rigid kinematics as in 3 (a
   faulty arm's measured tip swings with its link: the law holds the vehicle instead).

``dt`` comes from the tick times, clamped to [0.5, 2] periods.

**Requests**, taken at the start of a cycle: ``control/cmd`` RESET_INTEGRALS (the flight
task, when the climb starts) zeroes the integral terms; ``params/set`` under
``control.position``, ``control.attitude`` and ``control.arm`` (the ground station, checked
there) gives new gains, all of a run's at once, the integrals keeping the force or torque they
contribute (:mod:`flightstack.tasks.live_params`). Published at tick k, both are in force in
the first cycle after k.

**The propeller commands never lead the motors by more than their current allows**
(:class:`~flightstack.control.motor_slew.MotorSlew`, ``control.safety.motor_accel_max_hz_s``):
every command published, closed-loop or safe, is held within that acceleration times the
propellers' time constant of a first-order model of the motors. In nominal flight the band is
never reached and the commands pass unchanged; a command that jumps (a switch to a safe
output, a cycle after a stall of tens of milliseconds) would otherwise have the motor board
cut a motor for over-current. ``events`` say when the limit starts and stops holding the
commands back.

**Kernels.** By default the laws run as one compiled kernel per cycle
(:class:`~flightstack.control.kernel_controller.KernelController`, warmed up when the task is
built, before arming); the inputs are copied from the messages into its input array and the
messages are built from its output array. ``kernels=False`` runs the Python laws
(:class:`~flightstack.control.controller.VehicleController`), the reference the kernel path is
tested against (tests/control/test_kernels.py: the same outputs to rounding, stale inputs
included).
"""

from __future__ import annotations

import numpy as np

from ..control.controller import VehicleController, VehicleRef
from ..control.kernel_controller import KernelController
from ..control.kernels import layout as K
from ..control.motor_slew import MotorSlew
from ..control.params import ControlParams, control_params, mocap_only_params
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import (
    ArmState,
    ControlCommand,
    EePose,
    Event,
    MotorCmd,
    ParameterUpdate,
    Reference,
    State,
    Wrench,
)
from ..estimation.health import Flag
from ..model.arm_terms import kinematic_ee
from ..model.quat_floats import rot_from_quat
from ..model.robot_model import RobotModel
from ..safety.supervisor import Law, StateReport, control_law
from .live_params import SectionUpdates

STATE_STALE, REF_STALE, EE_STALE, ARM_STALE = 1, 2, 4, 8
NORMAL, INERTIAL_VELOCITY, INERTIAL_ATTITUDE, EMERGENCY = (
    Law.NORMAL.value,
    Law.INERTIAL_VELOCITY.value,
    Law.INERTIAL_ATTITUDE.value,
    Law.EMERGENCY.value,
)
# State flags that leave no usable attitude (estimation/health.py)
# no inertial prediction to fall back on (MOCAP_ONLY: the state already is the MoCap's alone)
_MOCAP_ONLY = int(Flag.MOCAP_ONLY)
_NO_ATTITUDE = int(
    Flag.NOT_INITIALISED | Flag.NAN_RESET | Flag.IMU_STALE | Flag.IMU_GAP | Flag.MOCAP_ONLY
)
AIRBORNE_FROM_M, AIRBORNE_FULL_M = 0.2, 0.5  # reference height above the ground (m)
_EYE3 = np.eye(3)
_EYE3.flags.writeable = False
_SLEW_QUIET_S = 0.5  # the slew limit's "free" event after this long without holding back
_FLAG_TEXT = {STATE_STALE: "state", REF_STALE: "ref", EE_STALE: "ee", ARM_STALE: "arm/state"}
CONTROL_SECTIONS = ("control.position", "control.attitude", "control.arm")  # live (params/set)


def is_fresh(msg, t_s: float, stale_s: float) -> bool:
    return msg is not None and t_s - msg.t_sample_s <= stale_s


class ControllerTask(Task):
    name = "controller"
    inputs = ("state", "ee", "ref", "arm/state")
    requests = ("control/cmd", "params/set")
    outputs = ("wrench", "motors/cmd", "events")

    def __init__(
        self,
        timing: TaskTiming,
        model: RobotModel,
        cfg,
        name: str | None = None,
        kernels: bool = True,
    ):
        super().__init__(timing, name)
        self.model = model
        self.params = control_params(cfg)
        self.live = SectionUpdates("control", cfg, CONTROL_SECTIONS)
        self.kernels = kernels
        if kernels:
            self.ctl = KernelController(model, self.params)  # warms the kernels up
            O = self.ctl.O
            self._f_R, self._tau_R = O[K.O_WRENCH : K.O_WRENCH + 3], O[K.O_WRENCH + 3 : K.O_W_HZ]
            self._f_ach = O[K.O_ACHIEVED : K.O_ACHIEVED + 3]
            self._tau_ach = O[K.O_ACHIEVED + 3 : K.O_ACHIEVED + 6]
        else:
            self.ctl = VehicleController(model, self.params)
        self.spin = np.array(model.spin, dtype=float)
        self._spin = self.spin.tolist()
        self.slew = MotorSlew(len(self._spin), model.motor_time_constant_s,
                              cfg.safety.motor_accel_max_hz_s)  # fmt: skip
        self._slewing = False  # a command was held back by the slew limit lately
        self._slew_t = -np.inf  # ... last at this time
        self._J_AM = model.J_AM.tolist()  # v_arm = J_AM v_motor (model.arm)
        self.period_s = 1.0 / timing.rate_hz
        self.flags = STATE_STALE | REF_STALE | EE_STALE | ARM_STALE
        self._t_last: float | None = None
        self._hold: VehicleRef | None = None  # the reference held while ref is stale
        self._hold_q_arm = np.zeros(2)
        self._last_ref: Reference | None = None
        self._had_state = False
        self._ground_z_m: float | None = None  # height of the vehicle on the ground
        self.mode = NORMAL  # the safe output in use (module docstring)
        self._state_why = "stale"  # why the state is not usable (the event's text)
        self._new_params: ControlParams | None = None  # from the ground station
        self._full_params: ControlParams | None = None  # kept while on the IMU-free state

    def setup(self, bus: TaskBus) -> None:
        self.sub_state = bus.latest("state", State)
        self.sub_ee = bus.latest("ee", EePose)
        self.sub_ref = bus.latest("ref", Reference)
        self.sub_arm = bus.latest("arm/state", ArmState)
        self.pub_wrench = bus.publisher("wrench", Wrench)
        self.pub_motors = bus.publisher("motors/cmd", MotorCmd)
        self.pub_event = bus.publisher("events", Event)
        self.q_cmd = bus.queue("control/cmd", 8, ControlCommand)
        self.q_params = bus.queue("params/set", 64, ParameterUpdate)

    def _take_requests(self, t_s: float) -> None:
        for c in self.q_cmd.drain():
            if c.action == ControlCommand.RESET_INTEGRALS:
                self.reset_integrals()
            else:
                self._event(t_s, Event.WARNING, f"control/cmd action {c.action}: no such request")
        ups = self.q_params.drain()
        if ups:
            params, errors = self.live.take(ups, control_params)
            for e in errors:
                self._event(t_s, Event.WARNING, e)
            if params is not None:
                self.set_params(params)

    def _event(self, t_s: float, severity: int, text: str) -> None:
        self.pub_event.publish(Event(t_s, t_s, severity=severity, source=self.name, text=text[:96]))

    def reset_integrals(self) -> None:
        """Zero the integral terms (for the mission: on the ground, before a take-off)."""
        self.ctl.reset()

    def set_params(self, params: ControlParams) -> None:
        """New gains (ground station): in force from the next cycle, all of them at once.
        The integrals keep the force or torque they contribute (bumpless for a new K_I)."""
        self._new_params = params

    def _apply_params(self, p: ControlParams) -> None:
        old, ctl = self.params, self.ctl
        _keep_integral(
            ctl.position.state.sigma_W, old.position.ki_n_per_m_s, p.position.ki_n_per_m_s
        )
        _keep_integral(
            ctl.attitude.state.int_e_R, old.attitude.ki_nm_per_rad_s, p.attitude.ki_nm_per_rad_s
        )
        if self.kernels:
            self.params = p
            ctl.set_params(p)
            return
        self.params = ctl.params = p
        ctl.position.p, ctl.attitude.p = p.position, p.attitude

    def _follow_state_source(self, t_s: float, mocap_only: bool) -> None:
        """A slower attitude loop while the state is the IMU-free estimate (its rate is the
        MoCap's, differentiated; ``control.safety.mocap_only_attitude_bandwidth``), the
        gains back when the UKF's state returns."""
        if mocap_only and self._full_params is None:
            self._full_params = self.params
            self._apply_params(mocap_only_params(self.params))
            text = "attitude gains for the IMU-free state"
        elif not mocap_only and self._full_params is not None:
            self._apply_params(self._full_params)
            self._full_params = None
            text = "attitude gains restored"
        else:
            return
        self.pub_event.publish(Event(t_s, t_s, severity=Event.INFO, source=self.name, text=text))

    def select_derivative(self, derivative: str) -> None:
        """Switch the position law's derivative term (``"vehicle"``, ``"end_effector"``, as
        ``control.position.derivative_feedback``) in flight: for the controller comparison."""
        self.ctl.position.select_derivative(derivative)

    # ---- one cycle --------------------------------------------------------------------------

    def step(self, t_s: float) -> None:
        self._take_requests(t_s)
        if self._new_params is not None:
            p, self._new_params = self._new_params, None
            self._apply_params(p)
        stale_s = self.params.stale_s
        st, ee, ref, arm = (
            self.sub_state.get(),
            self.sub_ee.get(),
            self.sub_ref.get(),
            self.sub_arm.get(),
        )
        if st is not None:
            self._follow_state_source(t_s, bool(st.flags & _MOCAP_ONLY))
        flags = 0
        if not (is_fresh(st, t_s, stale_s) and st.healthy):
            flags |= STATE_STALE
            # the event says which: an unhealthy state is fresh (IMU_GAP after a hole in the
            # IMU stream, a reset, a covariance that grew), a stale one is not
            fresh = is_fresh(st, t_s, stale_s)
            self._state_why = f"unhealthy (flags {st.flags:#x})" if fresh else "stale"
        if not is_fresh(ref, t_s, stale_s):
            flags |= REF_STALE
        if not (is_fresh(ee, t_s, stale_s) and ee.mocap_age_s <= stale_s):
            flags |= EE_STALE
        if not (is_fresh(arm, t_s, stale_s) and arm.ok and not arm.hw_error.any()):
            # a servo that errs (overload: torque off) leaves its link hanging: the measured
            # tip swings with it, and a law on it chases the swing with the vehicle (into the
            # pipe, in the fault matrix): the tip of the reference's joints on the vehicle's
            # rigid kinematics, which is a position law on the vehicle
            flags |= ARM_STALE | EE_STALE
        self._report(t_s, flags)
        dt = self._dt(t_s)

        if not flags & REF_STALE:
            self._last_ref = ref
        if flags & ARM_STALE:
            src = ref if ref is not None else self._last_ref
            q_arm = src.q_arm if src is not None else self._hold_q_arm
            dq_arm = src.dq_arm if src is not None else np.zeros(2)
        else:  # joint_pos_from_motor, joint_vel_from_motor on floats (2x2)
            (a, b), (c, d) = self._J_AM
            x, y = arm.q_motor.tolist()
            q_arm = np.array((a * x + b * y, c * x + d * y))
            x, y = arm.v_motor.tolist()
            dq_arm = np.array((a * x + b * y, c * x + d * y))

        if flags & STATE_STALE:
            if not self._had_state:
                return  # never flown: nothing to command
            self._safe_output(t_s, st, ref, flags, q_arm)
            return
        self._had_state = True
        self._set_mode(t_s, NORMAL)

        if self._ground_z_m is None:
            self._ground_z_m = float(st.p_W_R[2])  # the first healthy state: on the ground
        if self.kernels:
            self._step_kernel(t_s, dt, st, ee, ref, flags, q_arm, dq_arm)
            return
        R_W_R = rot_from_quat(st.q_W_R)
        if flags & REF_STALE:
            vref = self._hold_ref(st, R_W_R, q_arm)
        else:
            vref = _vehicle_ref(ref, self._airborne(ref))
            self._hold = None
        if flags & EE_STALE:
            terms = self.ctl.arm.get(q_arm)
            p_W_E, v_W_E = kinematic_ee(terms, st.p_W_R, R_W_R, st.v_W_R, st.omega_R, dq_arm)
        else:
            p_W_E, v_W_E = ee.p_W_E, ee.v_W_E
        out = self.ctl.step(dt, R_W_R, st.omega_R, st.v_W_R, p_W_E, v_W_E, q_arm, vref)
        self._publish(t_s, st.t_sample_s, out)

    def _step_kernel(self, t_s: float, dt: float, st, ee, ref, flags: int, q_arm, dq_arm) -> None:
        """The closed-loop cycle on the kernel: the inputs into its array, one call, the
        messages from its outputs; the same steps as :meth:`step`'s Python path below it
        (the tests compare them)."""
        ctl = self.ctl
        X = ctl.X
        X[K.X_DT] = dt
        X[K.X_ATT : K.X_ATT + 4] = st.q_W_R
        X[K.X_ATT_QUAT] = 1.0
        X[K.X_OMEGA : K.X_OMEGA + 3] = st.omega_R
        X[K.X_V : K.X_V + 3] = st.v_W_R
        X[K.X_Q_ARM : K.X_Q_ARM + 2] = q_arm
        if flags & EE_STALE:
            X[K.X_EE_KIN] = 1.0
            X[K.X_P_R : K.X_P_R + 3] = st.p_W_R
            X[K.X_DQ_ARM : K.X_DQ_ARM + 2] = dq_arm
        else:
            X[K.X_EE_KIN] = 0.0
            X[K.X_P_E : K.X_P_E + 3] = ee.p_W_E
            X[K.X_V_E : K.X_V_E + 3] = ee.v_W_E
        if flags & REF_STALE:
            ctl._put_ref(self._hold_ref(st, rot_from_quat(st.q_W_R), q_arm))
        else:
            self._hold = None
            X[K.X_REF_ATT : K.X_REF_ATT + 4] = ref.q_W_R
            X[K.X_REF_ATT_QUAT] = 1.0
            X[K.X_REF_V : K.X_REF_V + 3] = ref.v_W_R
            X[K.X_REF_A : K.X_REF_A + 3] = ref.a_W_R
            X[K.X_REF_W : K.X_REF_W + 3] = ref.omega_R
            X[K.X_REF_DW : K.X_REF_DW + 3] = ref.domega_R
            X[K.X_REF_P_E : K.X_REF_P_E + 3] = ref.p_W_E
            if ref.in_contact:
                X[K.X_REF_I : K.X_REF_I + 4] = ref.q_W_I
                X[K.X_REF_I_QUAT] = 1.0
                X[K.X_CONTACT] = 1.0
            else:
                X[K.X_CONTACT] = 0.0
            X[K.X_REF_Q_ARM : K.X_REF_Q_ARM + 2] = ref.q_arm
            X[K.X_REF_DQ_ARM : K.X_REF_DQ_ARM + 2] = ref.dq_arm
            X[K.X_AIRBORNE] = self._airborne(ref)
        ctl.cycle(K.MODE_STEP)
        ts, O = st.t_sample_s, ctl.O
        self.pub_wrench.publish(
            Wrench(
                t_s,
                ts,
                f_R=self._f_R,
                tau_R=self._tau_R,
                f_R_achieved=self._f_ach,
                tau_R_achieved=self._tau_ach,
                saturated=int(O[K.O_N_LIMIT]),
            )
        )
        self._publish_motors(t_s, ts, O[K.O_W_HZ : K.O_W_HZ + 6].tolist())

    # ---- safe outputs -----------------------------------------------------------------------

    def safe_mode(self, st: State | None, t_s: float) -> str:
        """Which safe output what is left of an unusable state allows: the supervisor's
        law rules on this cycle's report of it."""
        p = self.params
        if st is None:
            report = StateReport(False, False, True, False, False)
        else:
            cov = st.cov_diag
            att_var, vel_var = max(cov[6], cov[7], cov[8]), max(cov[3], cov[4], cov[5])
            report = StateReport(
                usable=False,
                fresh=not t_s - st.t_sample_s > p.stale_s,
                attitude_lost=bool(st.flags & _NO_ATTITUDE),
                attitude_std_ok=not att_var > p.inertial_attitude_std_max_rad**2,
                velocity_std_ok=not vel_var > p.inertial_velocity_std_max_m_s**2,
            )
        return control_law(report)[0].value

    def _safe_output(self, t_s: float, st, ref, flags: int, q_arm) -> None:
        mode = self.safe_mode(st, t_s)
        self._set_mode(t_s, mode)
        if mode == EMERGENCY:
            src = self._last_ref
            R_ref = rot_from_quat(src.q_W_R) if src is not None else self._hold.R_W_R
            out = self.ctl.open_loop(R_ref, q_arm)
            self._publish(t_s, t_s, out)
            return
        R_W_R = rot_from_quat(st.q_W_R)
        vref = self._hold_ref(st, R_W_R, q_arm) if flags & REF_STALE else _vehicle_ref(ref)
        v = st.v_W_R if mode == INERTIAL_VELOCITY else None
        out = self.ctl.inertial(R_W_R, st.omega_R, v, vref, q_arm, self.params.inertial_sink_m_s)
        self._publish(t_s, st.t_sample_s, out)

    def _set_mode(self, t_s: float, mode: str) -> None:
        if mode != self.mode:
            sev = Event.INFO if mode == NORMAL else Event.WARNING
            self.pub_event.publish(
                Event(t_s, t_s, severity=sev, source=self.name, text=f"mode: {mode}")
            )
            self.mode = mode

    # ---- helpers ----------------------------------------------------------------------------

    def _airborne(self, ref: Reference) -> float:
        """Weight (0..1) of the observer's free-flight feed-forward: 0 while the reference is
        within AIRBORNE_FROM_M of the ground (take-off and landing: the ground's reaction is
        an external force too), 1 from AIRBORNE_FULL_M up, smooth in between."""
        h = float(ref.p_W_R[2]) - self._ground_z_m
        x = min(1.0, max(0.0, (h - AIRBORNE_FROM_M) / (AIRBORNE_FULL_M - AIRBORNE_FROM_M)))
        return x * x * (3.0 - 2.0 * x)

    def _dt(self, t_s: float) -> float:
        dt = self.period_s if self._t_last is None else t_s - self._t_last
        self._t_last = t_s
        return min(max(dt, 0.5 * self.period_s), 2.0 * self.period_s)

    def _hold_ref(self, st: State, R_W_R: np.ndarray, q_arm: np.ndarray) -> VehicleRef:
        """The reference held while ``ref`` is stale, captured once at the transition."""
        if self._hold is None:
            z3, z2 = np.zeros(3), np.zeros(2)
            src = self._last_ref
            if src is not None:
                self._hold = VehicleRef(
                    rot_from_quat(src.q_W_R),
                    z3,
                    z3,
                    z3,
                    z3,
                    src.p_W_E.copy(),
                    np.eye(3),
                    False,
                    src.q_arm.copy(),
                    z2,
                )
            else:
                if self.kernels:
                    p_R_E = self.ctl.tip_offset_R(q_arm)
                else:
                    p_R_E = self.ctl.arm.get(q_arm).p_R_E
                p_W_E = st.p_W_R + R_W_R @ p_R_E
                self._hold = VehicleRef(
                    R_W_R.copy(), z3, z3, z3, z3, p_W_E, np.eye(3), False, q_arm.copy(), z2
                )
            self._hold_q_arm = self._hold.q_arm
        return self._hold

    def _publish(self, t_s: float, t_sample_s: float, out) -> None:
        a = out.alloc
        w = Wrench(
            t_s,
            t_sample_s,
            f_R=out.wrench[:3],
            tau_R=out.wrench[3:],
            f_R_achieved=a.achieved[:3],
            tau_R_achieved=a.achieved[3:],
            saturated=a.n_at_limit,
        )
        self.pub_wrench.publish(w)
        self._publish_motors(t_s, t_sample_s, a.w_hz.tolist())

    def _publish_motors(self, t_s: float, t_sample_s: float, w_hz: list[float]) -> None:
        """``motors/cmd`` for the unsigned speeds ``w_hz``, through the slew limit."""
        w, held = self.slew.limit(t_s, w_hz)
        if held:
            self._slew_t = t_s
        if held != self._slewing and (held or t_s - self._slew_t >= _SLEW_QUIET_S):
            self._slewing = held
            text = "motor commands slew-limited" if held else "motor commands free"
            sev = Event.WARNING if held else Event.INFO
            self.pub_event.publish(Event(t_s, t_s, severity=sev, source=self.name, text=text))
        signed = [s * x for s, x in zip(self._spin, w, strict=True)]
        self.pub_motors.publish(MotorCmd(t_s, t_sample_s, prop_speed_hz=signed))

    def _report(self, t_s: float, flags: int) -> None:
        changed = flags ^ self.flags
        if not changed:
            return
        self.flags = flags
        for bit, what in _FLAG_TEXT.items():
            if changed & bit:
                lost = bool(flags & bit)
                sev = Event.WARNING if lost else Event.INFO
                why = self._state_why if bit == STATE_STALE else "stale"
                text = f"{what} {why + ': safe behaviour' if lost else 'fresh'}"
                self.pub_event.publish(Event(t_s, t_s, severity=sev, source=self.name, text=text))


def _keep_integral(state: np.ndarray, k_old: np.ndarray, k_new: np.ndarray) -> None:
    """Rescale an integral state so that ``K_I state`` is unchanged (0 where K_I is 0)."""
    state *= np.divide(k_old, k_new, out=np.zeros(3), where=k_new > 0.0)


def _vehicle_ref(ref: Reference, airborne: float = 0.0) -> VehicleRef:
    return VehicleRef(
        R_W_R=rot_from_quat(ref.q_W_R),
        v_W_R=ref.v_W_R,
        a_W_R=ref.a_W_R,
        omega_R=ref.omega_R,
        domega_R=ref.domega_R,
        p_W_E=ref.p_W_E,
        R_W_I=rot_from_quat(ref.q_W_I) if ref.in_contact else _EYE3,  # used only in contact
        in_contact=bool(ref.in_contact),
        q_arm=ref.q_arm,
        dq_arm=ref.dq_arm,
        airborne=airborne,
    )
