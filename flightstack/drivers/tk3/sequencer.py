"""Start / ramp / stop sequencing and watchdogs of the tk3 link, as a pure state machine.

Behaviour (matching the LAAS rotorcraft component):

* ``start``: motors are started one by one (``g id``); each must report *spinning* within
  ``start_timeout_s`` before the next is started. Once all spin, the input scale ramps from 0
  to 1 over ``ramp_up_s``; the velocities sent are ``scale × desired``.
* command watchdog: a desired-velocity command older than ``command_timeout_s`` ramps the
  scale down to 0 over ``ramp_down_s`` and then stops the motors (``x``); so does ``stop``.
* failures (→ ``x`` at once, phase FAILED until the next ``start``), while the motors start
  (on the ground): the IMU absent (no sample for ``imu_timeout_s``), a motor emergency flag, a
  started motor that stops spinning, an IMU or motor rate below ``min_rate_ratio`` of the
  requested rate for ``rate_fail_s``. Once the motors are up those conditions are only
  reported (``health``): an emergency means the board cut that one motor itself, a low rate
  means a host stalled for tens of milliseconds (a 0.25 s window below the ratio) or loaded
  for seconds, and with the IMU absent the estimator flies on the MoCap alone
  (``estimation/imu_fault.py``); cutting every motor of a vehicle that may be in the air for
  any of them would drop it (the flight sequence and the mission land it:
  ``docs/mission.md``).

The machine does no I/O and reads no clock: :meth:`step` takes the measured state and the time,
and returns the frames to send and the scale to apply.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field

from flightstack.drivers.tk3.protocol import encode_start, encode_stop


class Phase(enum.Enum):
    IDLE = "idle"
    STARTING = "starting"
    RAMP_UP = "ramp_up"
    RUNNING = "running"
    RAMP_DOWN = "ramp_down"
    FAILED = "failed"


_TURNING = (Phase.STARTING, Phase.RAMP_UP, Phase.RUNNING, Phase.RAMP_DOWN)
_SPUN_UP = (Phase.RAMP_UP, Phase.RUNNING, Phase.RAMP_DOWN)  # every motor must spin


@dataclass(frozen=True)
class SequencerConfig:
    n_motors: int
    start_timeout_s: float = 5.0
    ramp_up_s: float = 3.0
    ramp_down_s: float = 1.0
    command_timeout_s: float = 0.5
    imu_timeout_s: float = 0.5
    min_rate_ratio: float = 0.8
    rate_fail_s: float = 1.0  # a rate below the ratio this long fails a start
    imu_rate_hz: float = 1000.0  # requested rates, against which the measured ones are judged
    motor_rate_hz: float = 1000.0


@dataclass
class LinkState:
    """What the link measured, as of ``now_s``."""

    now_s: float
    spinning: Sequence[bool]
    emergency: Sequence[bool]
    last_command_s: float  # time of the latest desired-velocity command (-inf: none)
    last_imu_s: float  # arrival of the latest IMU sample (-inf: none)
    imu_rate_hz: float  # measured (nan: not measured yet)
    motor_rate_hz: Sequence[float]  # measured, per motor (nan: not measured yet)


@dataclass(slots=True)
class StepOutput:
    frames: list[bytes] = field(default_factory=list)  # g / x frames to write now
    scale: float = 0.0  # multiply the desired velocities by this
    send_velocity: bool = False  # whether a ``w`` should go out this tick
    imu_present: bool = False
    health: str = "ok"  # "ok" or the current problem, reported but not acted upon


class Tk3Sequencer:
    def __init__(self, config: SequencerConfig) -> None:
        self.config = config
        self.phase = Phase.IDLE
        self.failure = ""  # why the last FAILED or watchdog stop happened
        self._motor = 0  # motor being started (0-based)
        self._since_s = 0.0  # when the current phase (or motor start) began
        self._scale = 0.0
        self._scale_from = 0.0
        self._pending: list[bytes] = []
        self._min_imu_hz = config.min_rate_ratio * config.imu_rate_hz  # below: a failure
        self._min_motor_hz = config.min_rate_ratio * config.motor_rate_hz
        self._low_rate_since_s: float | None = None  # when the rates fell below the ratio

    # --- requests -----------------------------------------------------------------------

    def start(self, now_s: float) -> None:
        if self.phase in (Phase.IDLE, Phase.FAILED):
            self.failure = ""
            self._enter(Phase.STARTING, now_s)
            self._motor = 0
            self._pending.append(encode_start(1))

    def stop(self, now_s: float) -> None:
        if self.phase == Phase.STARTING:
            self._pending.append(encode_stop())
            self._enter(Phase.IDLE, now_s)
        elif self.phase in (Phase.RAMP_UP, Phase.RUNNING):
            self._begin_ramp_down(now_s, "stop requested")

    # --- one tick --------------------------------------------------------------------------

    def step(self, s: LinkState) -> StepOutput:
        out = StepOutput(frames=self._pending)
        self._pending = []
        cfg = self.config
        out.imu_present = s.now_s - s.last_imu_s <= cfg.imu_timeout_s
        problem, acted = self._problem(s, out.imu_present)
        out.health = problem or "ok"
        if acted and self.phase in _TURNING:
            self._fail(s.now_s, problem, out)
            return out

        if self.phase == Phase.STARTING:
            self._step_starting(s, out)
        elif self.phase in (Phase.RAMP_UP, Phase.RUNNING):
            if s.now_s - s.last_command_s > cfg.command_timeout_s:
                self._begin_ramp_down(s.now_s, "command timeout")
            elif self.phase == Phase.RAMP_UP:
                self._scale = min(1.0, (s.now_s - self._since_s) / cfg.ramp_up_s)
                if self._scale >= 1.0:
                    self._enter(Phase.RUNNING, s.now_s)
        if self.phase == Phase.RAMP_DOWN:
            elapsed = s.now_s - self._since_s
            self._scale = max(0.0, self._scale_from * (1.0 - elapsed / cfg.ramp_down_s))
            if self._scale <= 0.0:
                out.frames.append(encode_stop())
                self._enter(Phase.IDLE, s.now_s)
        out.scale = self._scale
        out.send_velocity = self.phase in _TURNING
        return out

    def _step_starting(self, s: LinkState, out: StepOutput) -> None:
        cfg = self.config
        if s.spinning[self._motor]:
            self._motor += 1
            self._since_s = s.now_s
            if self._motor == cfg.n_motors:
                self._enter(Phase.RAMP_UP, s.now_s)
            else:
                out.frames.append(encode_start(self._motor + 1))
        elif s.now_s - self._since_s > cfg.start_timeout_s:
            self._fail(s.now_s, f"motor {self._motor + 1} did not start", out)

    def _problem(self, s: LinkState, imu_present: bool) -> tuple[str, bool]:
        """The current problem ('' if none) and whether it is a failure now. A motor's
        emergency or stop fails a start (on the ground); once the motors are up it is
        reported only: the board has cut that motor itself, and stopping the others in the
        air for it would drop the vehicle (the flight sequence and the mission decide)."""
        cfg = self.config
        if any(s.emergency):  # the loops only find which one
            for i in range(cfg.n_motors):
                if s.emergency[i]:
                    return f"motor {i + 1} emergency", self.phase is Phase.STARTING
        if self.phase in _SPUN_UP and not all(s.spinning):
            for i in range(cfg.n_motors):
                if not s.spinning[i]:
                    return f"motor {i + 1} stopped", False
        if not imu_present:
            return "imu absent", self.phase is Phase.STARTING
        low = ""
        if s.imu_rate_hz < self._min_imu_hz:  # False while nan
            low = f"imu rate {s.imu_rate_hz:.0f} Hz"
        else:
            for i, r in enumerate(s.motor_rate_hz):
                if r < self._min_motor_hz:
                    low = f"motor {i + 1} rate {r:.0f} Hz"
                    break
        if not low:
            self._low_rate_since_s = None
            return "", False
        if self._low_rate_since_s is None:
            self._low_rate_since_s = s.now_s
        lasted = s.now_s - self._low_rate_since_s >= cfg.rate_fail_s
        return low, lasted and self.phase is Phase.STARTING

    def _fail(self, now_s: float, why: str, out: StepOutput) -> None:
        out.frames.append(encode_stop())
        self.failure = why
        self._scale = 0.0
        out.scale = 0.0
        out.send_velocity = False
        self._enter(Phase.FAILED, now_s)

    def _begin_ramp_down(self, now_s: float, why: str) -> None:
        self.failure = why
        self._scale_from = self._scale
        self._enter(Phase.RAMP_DOWN, now_s)

    def _enter(self, phase: Phase, now_s: float) -> None:
        self.phase = phase
        self._since_s = now_s
        if phase in (Phase.IDLE, Phase.FAILED, Phase.STARTING):
            self._scale = 0.0
