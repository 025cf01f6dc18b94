"""The tk3 link's tasks: ``fc_rx`` (publishes ``imu``, ``motors/state``, ``battery``),
``fc_tx`` (this tick's ``w`` command, start/stop) and ``fc_ack`` (pipelined lockstep: releases
the previous tick's writes), around one :class:`~flightstack.drivers.tk3.fc_link.FcLink`.

``fc_rx`` runs first in the tick and ``fc_tx`` last, so a command leaves in the tick it was
computed in; ``fc_ack`` runs after the links that read devices and before ``arm_link``.
"""

from __future__ import annotations

import math

from ..config.links import LinksConfig
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import Battery, ComponentHealth, Imu, MotorCmd, MotorControl, MotorState
from ..drivers.tk3 import protocol as tk3
from ..drivers.tk3.fc_link import N_MOTORS, FcLink
from ..drivers.tk3.sequencer import Phase

HEALTH_PERIOD_S = 0.1

MOTOR_STREAM_LOW = 4  # tk3 health flag: a motor's M stream below the sequencer's rate ratio


class FcRxTask(Task):
    """Publishes what the board sends: ``imu``, ``motors/state``, ``battery``, ``health``."""

    inputs = ()
    outputs = ("imu", "motors/state", "battery", "health")

    def __init__(self, timing: TaskTiming, fc: FcLink, links: LinksConfig):
        super().__init__(timing, "fc_rx")
        self.fc = fc
        self.silent_after_s = links.silent_after_s
        self._speeds = [0.0] * N_MOTORS
        self._currents = [0.0] * N_MOTORS
        self._status = [0] * N_MOTORS
        self._battery_v = 0.0
        self._imu_seq = -1
        self._last_data_s = -math.inf
        self._next_health_s = 0.0

    def setup(self, bus: TaskBus) -> None:
        self.pub_imu = bus.publisher("imu", Imu)
        self.pub_motors = bus.publisher("motors/state", MotorState)
        self.pub_battery = bus.publisher("battery", Battery)
        self.pub_health = bus.publisher("health", ComponentHealth)

    def step(self, t_s: float) -> None:
        batch = self.fc.take(t_s)
        for s in batch.imu:
            # the board counts in 8 bits; the message carries the unwrapped count
            if self._imu_seq < 0:
                self._imu_seq = s.seq
            else:
                self._imu_seq += (s.seq - self._imu_seq) & 0xFF
            self.pub_imu.publish(
                Imu(t_s, s.t_s, seq=self._imu_seq, gyro_R=s.gyro_rad_s, acc_R=s.acc_mps2)
            )
        t_motor = -math.inf
        for m in batch.motors:
            i = m.motor_id - 1
            self._speeds[i] = m.velocity_hz
            self._currents[i] = m.current_a
            self._status[i] = (0x10 * m.starting) | (0x20 * m.spinning) | (0x80 * m.emergency)
            t_motor = max(t_motor, m.t_s)
        if batch.motors:
            self.pub_motors.publish(
                MotorState(
                    t_s,
                    t_motor,
                    prop_speed_hz=self._speeds,
                    current_a=self._currents,
                    status=self._status,
                    battery_v=self._battery_v,
                )
            )
        for b in batch.battery:
            self._battery_v = b.voltage_v
            self.pub_battery.publish(
                Battery(t_s, b.t_s, voltage_v=b.voltage_v, remaining=_remaining(b.voltage_v))
            )
        if batch.imu or batch.motors or batch.battery:
            self._last_data_s = t_s
        if t_s >= self._next_health_s:
            self._next_health_s = t_s + HEALTH_PERIOD_S
            self.pub_health.publish(self._health(t_s))

    def _health(self, t_s: float) -> ComponentHealth:
        link = self.fc.link
        seq = link.sequencer
        silent = t_s - self._last_data_s > self.silent_after_s
        failed = seq.phase is Phase.FAILED or silent
        text = "silent" if silent else f"{seq.phase.value}: {seq.failure or 'ok'}"
        low = link.low_motor_streams()
        if low and not silent:
            text = f"{text}; motor stream low: {','.join(map(str, low))}"
        return ComponentHealth(
            t_s,
            t_s,
            component="tk3",
            level=ComponentHealth.FAILED if failed else ComponentHealth.OK,
            flags=int(silent)
            | (int(seq.phase is Phase.FAILED) << 1)
            | (MOTOR_STREAM_LOW * bool(low)),
            rate_hz=link.imu_rate.update(t_s) if not silent else 0.0,
            errors=link.parser.dropped + link.judge.dropped,
            text=text[:64],
        )


def _remaining(voltage_v: float) -> float:
    """Rough charge of a 4S LiPo from its voltage under load (3.5 V to 4.1 V per cell)."""
    return min(1.0, max(0.0, (voltage_v / 4.0 - 3.5) / 0.6))


class FcTxTask(Task):
    """Sends this tick's propeller command and runs the start/ramp/stop sequencer."""

    inputs = ("motors/cmd", "motors/control")
    outputs = ()

    def __init__(self, timing: TaskTiming, fc: FcLink):
        super().__init__(timing, "fc_tx")
        self.fc = fc
        self._zero_w = tk3.encode_velocity([0.0] * N_MOTORS)

    def setup(self, bus: TaskBus) -> None:
        self.sub_cmd = bus.latest("motors/cmd", MotorCmd)
        self.q_control = bus.queue("motors/control", 8, MotorControl)

    def step(self, t_s: float) -> None:
        link = self.fc.link
        for c in self.q_control.drain():
            if c.action == MotorControl.START:
                link.start(t_s)
            elif c.action in (MotorControl.STOP, MotorControl.EMERGENCY_STOP):
                link.stop(t_s)
                if c.action == MotorControl.EMERGENCY_STOP:
                    link.port.write(tk3.encode_stop())
        if self.sub_cmd.has_new():
            cmd = self.sub_cmd.get()
            link.set_desired(cmd.prop_speed_hz.tolist(), cmd.t_pub_s)
        out = link.tick(t_s)
        if self.fc.lockstep and not out.send_velocity:
            link.port.write(self._zero_w)  # the simulator's "tick done"


class FcAckTask(Task):
    """Pipelined lockstep SITL: sends what ``fc_tx`` wrote in the previous tick (its ``w``, the
    acknowledgement that lets the simulator step) once this tick's device data are read; it
    must run after the links that read devices and before ``arm_link`` (checked when the
    daemon is built). On the robot, and in serial lockstep, it does nothing."""

    inputs = ()
    outputs = ()

    def __init__(self, timing: TaskTiming, fc: FcLink):
        super().__init__(timing, "fc_ack")
        self.fc = fc

    def step(self, t_s: float) -> None:
        if self.fc.pipelined:
            self.fc.ack()
