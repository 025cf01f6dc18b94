"""The plant: one stepping API over the MuJoCo model, the actuators, the sensors and the faults.

One :meth:`Plant.step` is one physics step (``physics.timestep_s``, 1 ms = one 1 kHz tick of
the motor board). Per step, in order: due fault events, the propeller speed loop (thrusts into
MuJoCo controls), the servo command shaping, the elastic elements' hardening torque, the wind
(every 10 ms), ``mj_step``, then the sensors that are due. Sensor values are the state at the start
of the step (MuJoCo evaluates before it integrates) and carry that time stamp; samples with a
latency are queued and handed out by the ``pop_*`` methods once available. Telemetry that a
device reads when asked (motor speeds and currents, servo registers) is sampled at the call.

Device emulators drive the plant only through the public methods below; ``truth()`` is for
metrics and tests. Everything random comes from per-consumer streams of the scenario's seed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from ..config import load_robot, load_scenario
from . import elastic
from .ec import EcSample, EddyCurrent
from .faults import Fault, FaultSchedule
from .imu import Imu
from .mjcf import build_mjcf
from .mocap import Mocap, MocapFrame
from .motors import Battery, PropellerMotors
from .pipe import PipeGeometry
from .servos import ArmServos, ServoState
from .streams import stream
from .truth import Truth, compute_truth
from .wind import Wind

SLOW_PERIOD_S = 0.1  # servo thermal model and battery
_SETTLE_ITERATIONS = 30


class ImuSample(NamedTuple):
    """One IMU sample (named tuples throughout: cheap to make at sensor rates)."""

    seq: int
    t_sample_s: float
    acc_R_m_s2: np.ndarray  # specific force in R
    gyro_R_rad_s: np.ndarray  # angular rate of R in R


class MotorState(NamedTuple):
    """The motor board's telemetry; ``status`` per motor in the tk3 bits (0x10 starting,
    0x20 spinning, 0x80 emergency; the motor id bits are the board's business)."""

    w_hz: np.ndarray  # (6,) measured signed speeds, rev/s
    status: tuple[int, ...]
    current_a: np.ndarray  # (6,)
    battery_v: float


class _Ids:
    """Indices into the MuJoCo model, looked up once by name."""

    def __init__(self, m: mujoco.MjModel) -> None:
        def obj(kind, name):
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                raise KeyError(f"MJCF has no {kind.name} {name!r}")
            return i

        J, B, G, S = (
            mujoco.mjtObj.mjOBJ_JOINT,
            mujoco.mjtObj.mjOBJ_BODY,
            mujoco.mjtObj.mjOBJ_GEOM,
            mujoco.mjtObj.mjOBJ_SITE,
        )
        self.othex = obj(B, "othex")
        free = mujoco.mj_name2id(m, J, "othex")
        self.free_qpos = int(m.jnt_qposadr[free]) if free >= 0 else -1
        self.free_dof = int(m.jnt_dofadr[free]) if free >= 0 else -1
        joints = {n: obj(J, n) for n in ("q1", "q2", "m1", "m2", "spring")}
        qadr = {n: int(m.jnt_qposadr[j]) for n, j in joints.items()}
        dadr = {n: int(m.jnt_dofadr[j]) for n, j in joints.items()}
        self.q_arm_qpos = [qadr["q1"], qadr["q2"]]
        self.q_arm_dof = [dadr["q1"], dadr["q2"]]
        self.q_motor_qpos = [qadr["m1"], qadr["m2"]]
        self.q_motor_dof = [dadr["m1"], dadr["m2"]]
        self.spring_qpos = qadr["spring"]
        self.servo_act = [obj(mujoco.mjtObj.mjOBJ_ACTUATOR, f"servo{j}") for j in (1, 2)]
        self.rotors = [obj(S, f"rotor{i}") for i in range(6)]
        self.ee_site, self.tip_site = obj(S, "ee"), obj(S, "tip")
        self.tip_geom = obj(G, "tip")
        self.ground = obj(G, "ground")
        self.tip_pipe = {self.tip_geom, obj(G, "pipe")}
        self.feet = {obj(G, f"foot{k}") for k in range(4)}
        self.calibration = dict(
            q1=dadr["q1"],
            q2=dadr["q2"],
            q1_qpos=qadr["q1"],
            q2_qpos=qadr["q2"],
            free=self.free_qpos,
            holder=obj(B, "holder"),
            link2=obj(B, "link2"),
            servo1_rotor=obj(B, "servo1_rotor"),
        )


class Plant:
    """The true robot in its world. See the module docstring and README.md."""

    def __init__(self, robot, scenario, *, seed: int | None = None, fixed_base: bool = False):
        self.robot, self.scenario = robot, scenario
        self.seed = scenario.seed if seed is None else seed
        pert = scenario.perturbations
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(robot, scenario, fixed_base))
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        self.dt_s = float(m.opt.timestep)
        self.ids = ids = _Ids(m)
        self.J_AM = np.array(robot.arm.j_am, dtype=float)
        self.J_AM_inv = np.linalg.inv(self.J_AM)

        # Elasticity: calibrate on Table II, linear part and damping into the tendons.
        self.elastic = elastic.calibrate(m, ids.calibration, self.J_AM, pert.arm_stiffness_scale)
        m.tendon_stiffness[:] = self.elastic.k_nm_per_rad
        m.tendon_damping[:] = self.elastic.damping_nm_s_per_rad
        self._cubic_rows = [
            (float(self.elastic.c_nm_per_rad3[i]), *map(float, self.J_AM_inv[i])) for i in range(2)
        ]
        self._hardening = any(row[0] > 0.0 for row in self._cubic_rows)

        self.spring_k_n_per_m = robot.holder.spring_stiffness_n_per_m * pert.holder_stiffness_scale
        self.spring_preload_n = robot.holder.preload_n
        self.tip_radius_m = robot.probe.tip_radius_m
        self.prop_radius_m = robot.propeller.radius_m
        self.pipe = PipeGeometry(scenario.pipe, scenario.weld)

        seed_ = self.seed
        self.motors = PropellerMotors(
            robot, pert, self.dt_s, d.ctrl[0:6], stream(seed_, "motors"), scenario.motors
        )
        self.servos = ArmServos(robot, m, d, ids.servo_act, ids.q_motor_qpos, ids.q_motor_dof)
        self.battery = Battery(scenario.battery.charge_used_ah)
        self.imu = Imu(
            scenario.imu,
            self.dt_s,
            stream(seed_, "imu"),
            d.sensordata,
            self.motors,
            robot.propeller.speed_max_hz,
        )
        self.mocap = Mocap(
            scenario.mocap,
            self.dt_s,
            stream(seed_, "mocap"),
            d,
            ids.othex,
            ids.ee_site,
            stream(seed_, "mocap_occlusion"),
        )
        self.ec = EddyCurrent(scenario.ec, self.dt_s, stream(seed_, "ec"), scenario.weld.width_m)
        self.wind = Wind(
            scenario.wind, self.dt_s, stream(seed_, "wind"), d, ids.othex, ids.free_dof
        )
        self.faults = FaultSchedule(scenario.faults, self.dt_s)

        # Per-step work is bound once; the rarer work runs when its tick is due.
        self._mj_step = mujoco.mj_step
        self._motors_step = self.motors.step
        self._servos_step = self.servos.step
        self._imu_update = self.imu.update
        self._imu_every_step = self.imu.stride == 1
        self._slow_stride = max(1, round(SLOW_PERIOD_S / self.dt_s))
        self._slow_next_k = self._slow_stride
        self._wind_next_k = 0 if self.wind.enabled else math.inf
        self._pre_due = 0
        self._post_due = 0
        self._ext: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._scratch = mujoco.MjData(m)
        self.k = 0  # ticks done
        self.t_s = 0.0
        self._set_initial_state(scenario.initial)

    @classmethod
    def from_files(cls, robot_path: str | Path, scenario_path: str | Path, **kwargs) -> Plant:
        return cls(load_robot(robot_path), load_scenario(scenario_path), **kwargs)

    # --- initial state ----------------------------------------------------------------------
    def _set_initial_state(self, initial) -> None:
        """Arm at the scenario's joints, servos holding there, links settled under gravity."""
        m, d, ids = self.model, self.data, self.ids
        q_arm = np.asarray(initial.q_arm_rad, dtype=float)
        lo, hi = self.robot.arm.joint_min_rad, self.robot.arm.joint_max_rad
        if np.any(q_arm < lo) or np.any(q_arm > hi):
            raise ValueError(f"initial.q_arm_rad {q_arm.tolist()} outside the joint limits")
        q_motor = np.linalg.solve(self.J_AM, q_arm)
        d.qpos[ids.q_motor_qpos] = q_motor
        for j in range(2):
            d.act[m.actuator_actadr[ids.servo_act[j]]] = q_motor[j]
        law = self.elastic
        e = np.zeros(2)  # transmission-element deflections
        for _ in range(_SETTLE_ITERATIONS):  # Newton on the links' static equilibrium
            d.qpos[ids.q_arm_qpos] = self.J_AM @ (q_motor + e)
            mujoco.mj_forward(m, d)
            residual = -self.J_AM.T @ d.qfrc_bias[ids.q_arm_dof] - law.torque_nm(e)
            e += residual / (law.k_nm_per_rad + 3.0 * law.c_nm_per_rad3 * e**2)
        d.qpos[ids.q_arm_qpos] = self.J_AM @ (q_motor + e)
        mujoco.mj_forward(m, d)

    # --- propellers (the motor board's side) ------------------------------------------------
    def set_prop_speed_cmd(self, w_hz) -> None:
        """Desired signed propeller speeds, rev/s (sign = spin direction, robot-file convention)."""
        self.motors.command(w_hz)

    def start_motor(self, i: int) -> None:
        self.motors.start(i)

    def stop_motors(self, i: int | None = None) -> None:
        self.motors.stop(i)

    def emergency_stop(self, i: int | None = None) -> None:
        self.motors.emergency_stop(i)

    def motor_state(self) -> MotorState:
        w, current = self.motors.measured(self.battery.voltage_v)
        return MotorState(w, self.motors.status_bits(), current, self.battery.voltage_v)

    # --- arm servos -------------------------------------------------------------------------
    def set_arm_motor_velocity_cmd(self, v_rad_s) -> None:
        """Goal velocities of the two servo shafts, rad/s (clamped to their limits)."""
        self.servos.command(v_rad_s)

    def set_servo_torque_enable(self, j: int, on: bool) -> None:
        self.servos.set_torque_enable(j, on)

    def reboot_servo(self, j: int) -> None:
        self.servos.reboot(j)

    def servo_state(self) -> ServoState:
        return self.servos.state()

    def servo_registers(self) -> list[tuple[float, float, float, float, int]]:
        """Per servo ``(position_rad, velocity_rad_s, voltage_v, temperature_c,
        hardware_error)``, as :meth:`servo_state` gives them (cheaper: what a bus reads)."""
        return self.servos.registers()

    # --- sensors ----------------------------------------------------------------------------
    def imu_sample(self) -> ImuSample:
        """The latest IMU sample (a new one every ``1 / imu.rate_hz``)."""
        s = self.imu.sample
        return ImuSample(self.imu.seq, self.imu.t_sample_s, s[:3].copy(), s[3:].copy())

    def imu_values(self) -> list[float]:
        """The latest IMU sample's values, ``[acc_R (3), gyro_R (3)]`` as floats (the per-tick
        path of :meth:`imu_sample`)."""
        return self.imu.sample.tolist()

    def pop_mocap_frames(self) -> list[MocapFrame]:
        """MoCap frames that became available since the last call, oldest first."""
        return self.mocap.pop(self.t_s)

    def pop_ec_samples(self) -> list[EcSample]:
        return self.ec.pop(self.t_s)

    def active_faults(self, device: str | None = None) -> tuple[Fault, ...]:
        """Faults active now (optionally of one device): the emulators apply the data faults.

        Without ``device``, the same tuple object is returned until the active set changes,
        so a caller can detect a change with one identity test.
        """
        active = self.faults.active
        return active if device is None else tuple(f for f in active if f.device == device)

    @property
    def scheduled_faults(self) -> tuple[Fault, ...]:
        """Every fault of the scenario, active or not (start and end times included)."""
        return self.faults.faults

    def truth(self) -> Truth:
        """Ground truth at the current time (computed on a scratch copy: never perturbs)."""
        return compute_truth(self, self._scratch)

    # --- test and bench hooks ---------------------------------------------------------------
    def set_prop_speeds_now(self, w_hz) -> None:
        """All motors running at ``w_hz`` immediately (skips start-up and the speed response)."""
        self.motors.set_speeds_now(w_hz)

    def set_external_force(self, body: str, f_W_n, point_body_m=(0.0, 0.0, 0.0)) -> None:
        """A constant force in W on ``body`` at a point fixed in it (replaces that body's)."""
        b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        if b < 0:
            raise KeyError(f"no body {body!r}")
        self._ext = [e for e in self._ext if e[0] != b]
        self.data.qfrc_applied[:] = 0.0  # rebuilt at the next step
        f = np.asarray(f_W_n, dtype=float)
        if np.any(f):
            self._ext.append((b, f, np.asarray(point_body_m, dtype=float)))

    # --- stepping ---------------------------------------------------------------------------
    def step(self) -> None:
        k = self.k
        if k >= self._pre_due:
            self._pre_events(k)
        self._motors_step()
        self._servos_step(self.dt_s)
        if self._hardening or self._ext:
            self._joint_forces()
        self._mj_step(self.model, self.data)
        t_k = k * self.dt_s
        self.k = k + 1
        self.t_s = self.k * self.dt_s
        if self._imu_every_step or k % self.imu.stride == 0:
            self._imu_update(t_k)
        if k >= self._post_due:
            self._post_events(k, t_k)

    def _pre_events(self, k: int) -> None:
        """Due fault events and the wind refresh, before the physics step."""
        if k >= self.faults.next_k:
            self._apply_fault_events(k)
        if self.wind.enabled and k >= self._wind_next_k:
            self.wind.update()
            self.data.xfrc_applied[self.ids.othex, :3] = self.wind.f_W_n
            self._wind_next_k = k + self.wind.stride
        self._pre_due = min(self.faults.next_k, self._wind_next_k)

    def _post_events(self, k: int, t_k: float) -> None:
        """Sensors and slow models due after the physics step of tick k."""
        if k >= self.mocap.next_k:
            self.mocap.capture(t_k)
        if k >= self.ec.next_k:
            self._capture_ec(t_k)
        if k >= self._slow_next_k:
            self._slow_update()
            self._slow_next_k = k + self._slow_stride
        self._post_due = min(self.mocap.next_k, self.ec.next_k, self._slow_next_k)

    def run(self, n_steps: int) -> None:
        for _ in range(n_steps):
            self.step()

    def _joint_forces(self) -> None:
        """The elements' hardening term (and any external test force) as generalized forces.

        Element i's deflection is e_i = sum_j Jinv_ij q_j - m_i; its cubic torque c e^3 pushes
        the links by -Jinv_ij c e^3 and its servo shaft by +c e^3 (virtual work).
        """
        d, ids = self.data, self.ids
        qfrc = d.qfrc_applied
        if self._ext:
            qfrc[:] = 0.0
            for b, f, p in self._ext:
                point = d.xpos[b] + d.xmat[b].reshape(3, 3) @ p
                mujoco.mj_applyFT(self.model, d, f, np.zeros(3), point, b, qfrc)
        if not self._hardening:
            return
        q = d.qpos
        q1, q2 = q[ids.q_arm_qpos[0]], q[ids.q_arm_qpos[1]]
        f_q1 = f_q2 = 0.0
        f_m = [0.0, 0.0]
        for i, (c, a1, a2) in enumerate(self._cubic_rows):
            if c != 0.0:
                e = a1 * q1 + a2 * q2 - q[ids.q_motor_qpos[i]]
                tau = c * e * e * e
                f_q1 -= a1 * tau
                f_q2 -= a2 * tau
                f_m[i] = tau
        (dq1, dq2), (dm1, dm2) = ids.q_arm_dof, ids.q_motor_dof
        if self._ext:  # on top of the external forces just written
            qfrc[dq1] += f_q1
            qfrc[dq2] += f_q2
            qfrc[dm1] += f_m[0]
            qfrc[dm2] += f_m[1]
        else:
            qfrc[dq1], qfrc[dq2], qfrc[dm1], qfrc[dm2] = f_q1, f_q2, f_m[0], f_m[1]

    def _capture_ec(self, t_k: float) -> None:
        d, tip = self.data, self.ids.tip_geom
        mat = d.geom_xmat[tip].tolist()
        gap, tilt, weld_d = self.pipe.probe_state(
            d.geom_xpos[tip].tolist(), (mat[2], mat[5], mat[8]), self.tip_radius_m
        )
        self.ec.capture(t_k, gap, tilt, weld_d)

    def _slow_update(self) -> None:
        dt = self._slow_stride * self.dt_s
        self.servos.slow_update(dt)
        servo_a = float(np.sum(np.abs(self.servo_state().current_a)))
        total = float(np.sum(self.motors.currents_a(self.battery.voltage_v))) + servo_a
        self.battery.update(total, dt)

    def _apply_fault_events(self, k: int) -> None:
        for fault, started in self.faults.advance(k):
            if fault.device == "motors" and fault.kind == "stall" and started:
                self.motors.emergency_stop(fault.index)
            elif fault.device == "motors" and fault.kind == "thrust_loss":
                self.motors.set_thrust_scale(fault.index, 1.0 - fault.magnitude if started else 1.0)
            elif fault.device == "servos" and fault.kind == "stall" and started:
                self.servos.fault_stall(fault.index)
