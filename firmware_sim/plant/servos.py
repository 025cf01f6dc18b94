"""The two Dynamixel servos in velocity mode: command shaping, torque enable, telemetry.

The servo's inner loop is a MuJoCo integrator actuator on the shaft hinge ``m{j}`` (see
mjcf.py). Here, per step and only while needed, the goal velocity is clamped to the servo's
speed limit and slewed at its profile acceleration, as the firmware does. Torque disable
zeroes the actuator (the shaft is then back-drivable through the gear's friction); enable
re-arms it holding the present position. Every 0.1 s the winding temperature and the
overload timer advance: the servo shuts its torque off with an overload error after
``SERVO_OVERLOAD_TIME_S`` at its torque limit, or an overheating error, as Dynamixels do.

The plant starts with both servos holding (torque on), as if powered and parked; an emulator
that wants the real boot state (torque off) disables them first.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import hardware as hw


class ServoState(NamedTuple):
    """What the two servos' control tables report."""

    position_rad: np.ndarray  # (2,) shaft angles (zero: arm stretched down)
    velocity_rad_s: np.ndarray  # (2,)
    current_a: np.ndarray  # (2,) signed, from the shaft torque
    voltage_v: np.ndarray  # (2,)
    temperature_c: np.ndarray  # (2,)
    hardware_error: tuple[int, int]  # Dynamixel hardware error status bits
    torque_enabled: tuple[bool, bool]


class ArmServos:
    def __init__(
        self, robot, model, data, act_ids: list[int], qpos_ids: list[int], dof_ids: list[int]
    ) -> None:
        arm = robot.arm
        self._model, self._data = model, data
        self._act, self._qpos, self._dof = act_ids, qpos_ids, dof_ids
        self._act_state = [model.actuator_actadr[a] for a in act_ids]
        self._v_max = [float(v) for v in arm.motor_speed_max_rad_s]
        self._a_max = [float(a) for a in arm.motor_accel_max_rad_s2]
        self._gain = [model.actuator_gainprm[a, 0] for a in act_ids]
        # Integrator clamp: the largest position error the stall torque answers.
        self._windup = [hw.SERVO_STALL_TORQUE_NM[j] / self._gain[j] for j in range(2)]
        self._kv_over_kp = [
            -model.actuator_biasprm[a, 2] / self._gain[j] for j, a in enumerate(act_ids)
        ]
        self._damping_on = [float(model.dof_damping[i]) for i in dof_ids]
        self._damping_off = [float(g) for g in hw.SERVO_GEAR_DAMPING_NM_S_PER_RAD]
        self._bias = [model.actuator_biasprm[a, :3].copy() for a in act_ids]
        self.cmd = [0.0, 0.0]
        self.v_ref = [0.0, 0.0]
        self.slewing = False
        self.torque_enabled = [True, True]
        self.error = [0, 0]
        self.temperature_c = [hw.SERVO_AMBIENT_C] * 2
        self._overload_s = [0.0, 0.0]

    def command(self, v_rad_s) -> None:
        for j in range(2):
            self.cmd[j] = min(max(float(v_rad_s[j]), -self._v_max[j]), self._v_max[j])
        self.slewing = True

    def set_torque_enable(self, j: int, on: bool) -> None:
        if on and self.error[j]:
            return  # a Dynamixel refuses torque while a hardware error is latched
        a = self._act[j]
        if on and not self.torque_enabled[j]:
            self._data.act[self._act_state[j]] = self._data.qpos[self._qpos[j]]
            self._model.actuator_gainprm[a, 0] = self._gain[j]
            self._model.actuator_biasprm[a, :3] = self._bias[j]
            self._model.dof_damping[self._dof[j]] = self._damping_on[j]
            self._data.ctrl[a] = self.v_ref[j]
        elif not on:
            # No torque, and no integration of the goal while off (the actuator's state is
            # the integrated goal velocity).
            self._model.actuator_gainprm[a, 0] = 0.0
            self._model.actuator_biasprm[a, :3] = 0.0
            self._model.dof_damping[self._dof[j]] = self._damping_off[j]  # driver off: no EMF
            self._data.ctrl[a] = 0.0
        self.torque_enabled[j] = on

    def reboot(self, j: int) -> None:
        """Clear the hardware error (Dynamixel reboot instruction); torque stays off."""
        self.error[j] = 0
        self.set_torque_enable(j, False)

    def fault_stall(self, j: int) -> None:
        """Physical fault: the servo overloads and shuts its torque off."""
        self.error[j] |= hw.SERVO_ERROR_OVERLOAD
        self.set_torque_enable(j, False)

    def step(self, dt_s: float) -> None:
        """Per physics step: the integrator clamp, and the goal's slew while it is slewing."""
        d = self._data
        act, qpos, qvel = d.act, d.qpos, d.qvel
        for j in range(2):
            # Anti-windup: keep the integrator where the unclamped output kp (act - m) -
            # kv m_dot stays within the stall torque, so the servo recovers at once.
            i = self._act_state[j]
            center = qpos[self._qpos[j]] + self._kv_over_kp[j] * qvel[self._dof[j]]
            lim = self._windup[j]
            if act[i] > center + lim:
                act[i] = center + lim
            elif act[i] < center - lim:
                act[i] = center - lim
        if not self.slewing:
            return
        done = True
        ctrl = d.ctrl
        for j in range(2):
            dv = self.cmd[j] - self.v_ref[j]
            lim = self._a_max[j] * dt_s
            if dv > lim:
                dv, done = lim, False
            elif dv < -lim:
                dv, done = -lim, False
            self.v_ref[j] += dv
            ctrl[self._act[j]] = self.v_ref[j] if self.torque_enabled[j] else 0.0
        self.slewing = not done

    def slow_update(self, dt_s: float) -> None:
        """Temperature and overload protection (called every 0.1 s)."""
        tau = self._data.actuator_force
        for j in range(2):
            if not self.torque_enabled[j]:
                self._overload_s[j] = 0.0
                current = 0.0
            else:
                t = abs(tau[self._act[j]])
                current = t / hw.SERVO_STALL_TORQUE_NM[j] * hw.SERVO_STALL_CURRENT_A[j]
                saturated = t >= 0.98 * hw.SERVO_STALL_TORQUE_NM[j]
                self._overload_s[j] = self._overload_s[j] + dt_s if saturated else 0.0
            target = hw.SERVO_AMBIENT_C + hw.SERVO_THERMAL_RISE_C_PER_A2[j] * current**2
            self.temperature_c[j] += (target - self.temperature_c[j]) * (
                dt_s / hw.SERVO_THERMAL_TIME_CONSTANT_S
            )
            if self._overload_s[j] > hw.SERVO_OVERLOAD_TIME_S:
                self.fault_stall(j)
            if self.temperature_c[j] > hw.SERVO_OVERHEAT_C:
                self.error[j] |= hw.SERVO_ERROR_OVERHEAT
                self.set_torque_enable(j, False)

    def registers(self) -> list[tuple[float, float, float, float, int]]:
        """Per servo ``(position_rad, velocity_rad_s, voltage_v, temperature_c,
        hardware_error)``: the values of :meth:`state` a control table shows, as Python
        numbers (the path of every bus request)."""
        d = self._data
        qpos, qvel = d.qpos, d.qvel
        v = float(hw.SERVO_SUPPLY_V)
        return [
            (
                float(qpos[self._qpos[j]]),
                float(qvel[self._dof[j]]),
                v,
                float(self.temperature_c[j]),
                self.error[j],
            )
            for j in range(2)
        ]

    def state(self) -> ServoState:
        d = self._data
        tau = np.array([d.actuator_force[a] for a in self._act])
        current = tau / hw.SERVO_STALL_TORQUE_NM * hw.SERVO_STALL_CURRENT_A
        return ServoState(
            position_rad=np.array([d.qpos[i] for i in self._qpos]),
            velocity_rad_s=np.array([d.qvel[i] for i in self._dof]),
            current_a=current,
            voltage_v=np.full(2, hw.SERVO_SUPPLY_V),
            temperature_c=np.array(self.temperature_c),
            hardware_error=(self.error[0], self.error[1]),
            torque_enabled=(self.torque_enabled[0], self.torque_enabled[1]),
        )
