"""The daemon's tk3 link: one :class:`FcLink` shared by the ``fc_rx``, ``fc_tx`` and ``fc_ack``
tasks (:mod:`flightstack.tasks.fc_link`).

It opens the port and waits for the board's identification (keeping the frames that arrive
meanwhile), hands each tick what arrived (:meth:`FcLink.take`) and, in lockstep SITL, is the
clock: :meth:`FcLink.wait_for_tick` blocks until the simulator's next clock frame ``K`` and
gives that tick its frames. Pipelined lockstep (``links.tk3.lockstep_pipelined``) holds this
tick's writes until :meth:`FcLink.ack` (the ``fc_ack`` task) releases them in the next tick.
The timing of the lockstep hand-shake: docs/links.md.
"""

from __future__ import annotations

import select
import time
from collections import deque

from ...config.links import Tk3Section
from . import protocol as tk3
from .judge import JudgeLimits
from .link import Tk3Batch, Tk3Link, Tk3LinkConfig
from .sequencer import SequencerConfig

N_MOTORS = 6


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
