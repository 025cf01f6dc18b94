"""The flight-controller board link (tk3): IMU and propeller state in, propeller commands out.

Two tasks share one :class:`FcLink`: ``fc_rx`` runs first in the tick (parse, stamp, publish
``imu``, ``motors/state``, ``battery``) and ``fc_tx`` runs last (the ``w`` command from this
tick's ``motors/cmd``, and the start/ramp/stop sequencer), so a command leaves in the tick it
was computed in. In lockstep SITL the link is also the clock: :meth:`FcLink.wait_for_tick`
blocks until the simulator's next lockstep clock frame ``K`` (and takes the frames before it:
one tick, its ``I`` frame among them unless a fault withheld it), and ``fc_tx`` writes exactly
one ``w`` per tick (all zero while the motors are stopped, which the board ignores) as the
acknowledgement that lets the simulator step.

Pipelined lockstep (``links.tk3.lockstep_pipelined``, the simulator's default): the simulator
sends tick k+1 once tick k-1 is acknowledged, and steps while the stack computes tick k. So
that the stack never reads a later tick's device data early, what ``fc_tx`` writes in tick k
is held and leaves in tick k+1, from the third task of this file, ``fc_ack``, which runs
after the links that read devices (``fc_rx``, ``mocap_link``, ``ec_link``) and before the one
that makes requests (``arm_link``, whose answers come from the step the acknowledgement
lets the simulator make). The command still takes effect at the same step as before (two
after the tick it answers: firmware_sim/runner/lockstep.py).
"""

from __future__ import annotations

import math
import select
import time
from collections import deque

from ..config.links import LinksConfig, Tk3Section
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import Battery, ComponentHealth, Imu, MotorCmd, MotorControl, MotorState
from ..drivers.tk3 import protocol as tk3
from ..drivers.tk3.judge import JudgeLimits
from ..drivers.tk3.link import Tk3Batch, Tk3Link, Tk3LinkConfig
from ..drivers.tk3.sequencer import Phase, SequencerConfig

N_MOTORS = 6
HEALTH_PERIOD_S = 0.1


class LockstepTimeout(RuntimeError):
    """The simulator stopped sending its lockstep ticks (it ended, or died)."""


class FcLink:
    """The tk3 link of the daemon, shared by ``fc_rx``, ``fc_tx`` and the lockstep clock."""

    def __init__(self, section: Tk3Section, lockstep: bool, speed_max_hz: float):
        self.section = section
        self.lockstep = lockstep
        self.link = Tk3Link(
            Tk3LinkConfig(
                path=section.device,
                baud=section.baud,
                n_motors=N_MOTORS,
                imu_rate_hz=section.imu_rate_hz,
                motor_rate_hz=section.motor_rate_hz,
                battery_rate_hz=section.battery_rate_hz,
                mag_rate_hz=0.0,
                sequencer=SequencerConfig(
                    n_motors=N_MOTORS,
                    start_timeout_s=section.start_timeout_s,
                    ramp_up_s=section.ramp_up_s,
                    ramp_down_s=section.ramp_down_s,
                    command_timeout_s=section.command_timeout_s,
                    imu_timeout_s=section.imu_timeout_s,
                    min_rate_ratio=section.min_rate_ratio,
                    rate_fail_s=section.rate_fail_s,
                    imu_rate_hz=section.imu_rate_hz,
                    motor_rate_hz=section.motor_rate_hz,
                ),
                judge=JudgeLimits(
                    imu_period_s=1.0 / (section.imu_rate_hz or 1.0),
                    motor_period_s=1.0 / (section.motor_rate_hz or 1.0),
                    speed_max_hz=speed_max_hz,
                    gyro_step_rad_s=section.gyro_step_rad_s,
                    acc_step_m_s2=section.acc_step_m_s2,
                    gyro_floor_rad_s=section.gyro_floor_rad_s,
                    acc_floor_m_s2=section.acc_floor_m_s2,
                    gate_factor=section.gate_factor,
                    gate_window=section.gate_window,
                    speed_step_hz=section.speed_step_hz,
                    status_confirm=section.status_confirm,
                    believe_after=section.believe_after,
                ),
            )
        )
        self.imu_period_s = 1.0 / section.imu_rate_hz
        self.pipelined = lockstep and section.lockstep_pipelined
        self._pending: Tk3Batch | None = None  # what arrived and was not taken yet
        self._frames: deque[bytes] = deque()  # lockstep: read, not yet given to a tick
        self._n_imu = 0
        self.opened = False

    def open(self, now_s: float) -> str:
        """Open the port (which asks for identification and the streams) and wait for the
        board's answer. Returns the board version.

        Frames that arrive meanwhile are kept, not dropped: in lockstep the simulator starts
        stepping as soon as the IMU stream is requested, and its first ``I`` frame, if lost,
        would never be acknowledged.
        """
        self.link.open(now_s)
        deadline = time.monotonic() + self.section.identify_timeout_s
        ask_again = time.monotonic() + self.section.identify_timeout_s / 4
        while not self.link.device:
            if time.monotonic() > ask_again:  # a board still booting may miss the first '?'
                self.link.port.write(tk3.encode_identify())
                ask_again += self.section.identify_timeout_s / 4
            left = deadline - time.monotonic()
            if left <= 0:
                raise tk3.Tk3DeviceError(
                    f"no identification from {self.section.device} in "
                    f"{self.section.identify_timeout_s} s"
                )
            fd = self.link.port.fileno()
            if fd >= 0:
                select.select([fd], [], [], min(left, 0.05))
            if self.lockstep:
                self._read_frames(now_s)
            else:
                self._merge(self.link.poll(now_s))
        version, _ = tk3.check_identification(self.link.device)
        self.opened = True
        if self.pipelined:
            self.link.port.hold_writes()
        return version

    def _read_frames(self, now_s: float) -> None:
        """Lockstep: keep the stream frames for the ticks they belong to; the board's text
        answers (its identification) are taken at once."""
        for body in self.link.read_frames(now_s):
            if body[0] in _STREAM_KINDS:
                self._frames.append(body)
            else:
                self._merge(self.link.dispatch([body], now_s))

    def ack(self) -> None:
        """Pipelined lockstep: send what ``fc_tx`` wrote in the previous tick (``fc_ack``)."""
        self.link.port.release_writes()

    # ---- lockstep clock ---------------------------------------------------------------------

    def wait_for_tick(self, k: int) -> float:
        """Block until the next tick's clock frame has arrived (lockstep SITL sends ``K`` after
        each tick's device frames, the ``I`` frame among them unless a fault withheld it);
        the tick's time is its count times the IMU period."""
        t_expected = self._n_imu * self.imu_period_s
        deadline = time.monotonic() + self.section.lockstep_timeout_s
        # select, then read: in serial lockstep the frame of the next tick is usually still
        # on its way when the tick ends, and a read that finds nothing costs as much as the
        # select (a pty system call is ~15 us of CPU here), so the select comes first.
        frames = self._frames
        if self.pipelined and not _through_first_clock(frames):
            # pipelined, the simulator usually sent this tick during the last one: read first
            self._read_frames(t_expected)
        while (n := _through_first_clock(frames)) == 0:
            if not self.link.port.is_open:  # in lockstep a hang-up is the simulator's end
                raise LockstepTimeout(f"the simulator closed {self.section.device}")
            left = deadline - time.monotonic()
            if left <= 0:
                hint = (
                    " (links.tk3.lockstep_pipelined is true: is the simulator serial, "
                    "--actuation-delay-ticks 0?)"
                    if self.pipelined
                    else ""
                )
                raise LockstepTimeout(
                    f"no lockstep tick (K frame) from {self.section.device} "
                    f"for {self.section.lockstep_timeout_s} s{hint}"
                )
            try:
                select.select([self.link.port.fileno()], [], [], min(left, 0.5))
            except (OSError, ValueError):  # closed under us: the next read tells
                time.sleep(0.001)
            self._read_frames(t_expected)
        # the frames of this tick: those before its clock frame (a pipelined simulator may
        # already have sent the next tick's behind it); the clock frame itself is lockstep's
        bodies = [frames.popleft() for _ in range(n)]
        self._merge(self.link.dispatch(bodies[:-1], t_expected))
        self._n_imu += 1
        return t_expected

    def _merge(self, b: Tk3Batch) -> None:
        p = self._pending
        if p is None:  # nothing pending: take the batch as it is
            self._pending = b
            return
        p.imu += b.imu
        p.motors += b.motors
        p.battery += b.battery
        p.mag += b.mag
        p.text += b.text

    def take(self, now_s: float) -> Tk3Batch:
        """What arrived since the last call (in lockstep, gathered by the clock)."""
        if not self.lockstep:
            self._merge(self.link.poll(now_s))
        out, self._pending = self._pending, None
        return out if out is not None else Tk3Batch()


_STREAM_KINDS = frozenset(b"IMBCK")  # the board's stream frames and lockstep's clock (K)
_CLOCK = tk3.LOCKSTEP_CLOCK


def _through_first_clock(frames: deque[bytes]) -> int:
    """How many frames up to and including the first lockstep clock frame (0: none yet)."""
    for i, body in enumerate(frames):
        if body == _CLOCK:
            return i + 1
    return 0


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
