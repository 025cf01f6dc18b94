"""The tk3 link on the host: serial port + parser + passive clocks + sequencer, no bus yet.

One call per tick, in this order::

    batch = link.poll(now_s)                 # read, parse, stamp: IMU, motors, battery, text
    link.set_desired(velocities_hz, now_s)   # latest desired propeller speeds (rev/s, signed)
    out = link.tick(now_s)                   # sequencer step; writes g/x and the w command

The task that will wrap this class publishes ``batch`` on ``imu`` / ``motors/state`` and feeds
``motors/cmd`` into :meth:`set_desired`. A vanished device is reopened by :meth:`poll`, which
then resets the sequence filters and clocks and asks again for identification and streams.
"""

from __future__ import annotations

import math
import select
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from flightstack.drivers.passive_clock import PassiveClock, RateMeter
from flightstack.drivers.serial_port import SerialPort
from flightstack.drivers.tk3 import protocol as tk3
from flightstack.drivers.tk3.judge import JudgeLimits, Tk3Judge
from flightstack.drivers.tk3.sequencer import LinkState, SequencerConfig, StepOutput, Tk3Sequencer


@dataclass(frozen=True)
class Tk3LinkConfig:
    path: str
    baud: int = 500000
    n_motors: int = 6
    imu_rate_hz: float = 1000.0
    motor_rate_hz: float = 1000.0
    battery_rate_hz: float = 10.0
    mag_rate_hz: float = 0.0
    sequencer: SequencerConfig | None = None  # None: defaults for n_motors and these rates
    judge: JudgeLimits | None = None  # None: every decoded value is believed


@dataclass(slots=True)
class Tk3Batch:
    imu: list[tk3.ImuSample] = field(default_factory=list)
    motors: list[tk3.MotorSample] = field(default_factory=list)
    battery: list[tk3.BatterySample] = field(default_factory=list)
    mag: list[tk3.MagSample] = field(default_factory=list)
    text: list[tk3.TextMessage] = field(default_factory=list)


class Tk3Link:
    def __init__(self, config: Tk3LinkConfig, port: SerialPort | None = None) -> None:
        self.config = config
        n = config.n_motors
        self.port = port or SerialPort(config.path, config.baud)
        self.parser = tk3.Tk3Parser()
        self.sequencer = Tk3Sequencer(
            config.sequencer
            or SequencerConfig(
                n_motors=n, imu_rate_hz=config.imu_rate_hz, motor_rate_hz=config.motor_rate_hz
            )
        )
        self._imu_clock = PassiveClock(config.imu_rate_hz or 1.0)
        self._motor_clocks = [PassiveClock(config.motor_rate_hz or 1.0) for _ in range(n)]
        self._battery_clock = PassiveClock(config.battery_rate_hz or 1.0)
        self._mag_clock = PassiveClock(config.mag_rate_hz or 1.0)
        self.judge = Tk3Judge(config.judge, n) if config.judge is not None else None
        self.imu_rate = RateMeter()
        self.motor_rates = [RateMeter() for _ in range(n)]
        self.spinning = [False] * n
        self.emergency = [False] * n
        self.device = ""  # identification string, once answered
        self._desired_hz = [0.0] * n
        self._last_command_s = -math.inf
        self.unknown_motor_ids = 0
        self._w_scale = math.nan  # the scale of the last w frame (nan: none yet)
        self._w_stale = True  # the desired speeds changed since the last w frame
        self._w_frame = b""
        # reused every tick (the sequencer keeps nothing of it): spinning and emergency are
        # the lists above, the rates are refreshed when their windows close
        self._state = LinkState(
            now_s=0.0,
            spinning=self.spinning,
            emergency=self.emergency,
            last_command_s=-math.inf,
            last_imu_s=-math.inf,
            imu_rate_hz=math.nan,
            motor_rate_hz=[math.nan] * n if config.motor_rate_hz else [],
        )

    # --- connection ---------------------------------------------------------------------------

    def open(self, now_s: float, must_open: bool = True) -> bool:
        ok = self.port.open(must_open=must_open)
        if ok:
            self._on_connected(now_s)
        return ok

    def _on_connected(self, now_s: float) -> None:
        self.parser.reset_sequences()
        if self.judge is not None:
            self.judge.reset()
        for c in (self._imu_clock, self._battery_clock, self._mag_clock, *self._motor_clocks):
            c.reset()
        for r in (self.imu_rate, *self.motor_rates):
            r.reset(now_s)
        if self.config.motor_rate_hz:
            self._state.motor_rate_hz = [r.rate_hz for r in self.motor_rates]
        self.port.write(tk3.encode_identify())
        self.configure_streams()

    def configure_streams(self) -> None:
        cfg = self.config
        for stream, rate in (
            ("b", cfg.battery_rate_hz),
            ("c", cfg.mag_rate_hz),
            ("m", cfg.motor_rate_hz),
            ("i", cfg.imu_rate_hz),
        ):
            self.port.write(tk3.encode_period(stream, tk3.period_us_for(rate)))

    def identify(
        self, timeout_s: float = 2.0, clock: Callable[[], float] = time.monotonic
    ) -> tuple[str, float]:
        """Blocking: ask ``?`` (up to 4 times) and check the answer (connect time only).
        ``clock`` stamps what arrives meanwhile; pass the stack's clock."""
        deadline = time.monotonic() + timeout_s
        attempt_s = timeout_s / 4.0
        while time.monotonic() < deadline:
            self.port.write(tk3.encode_identify())
            until = min(deadline, time.monotonic() + attempt_s)
            while time.monotonic() < until:
                if self.port.fileno() >= 0:
                    select.select([self.port.fileno()], [], [], max(0.0, until - time.monotonic()))
                self.poll(clock())
                if self.device:
                    return tk3.check_identification(self.device)
        raise tk3.Tk3DeviceError(f"no identification from {self.config.path} in {timeout_s} s")

    # --- per tick ----------------------------------------------------------------------------

    def poll(self, now_s: float) -> Tk3Batch:
        return self.dispatch(self.read_frames(now_s), now_s)

    def read_frames(self, now_s: float) -> list[bytes]:
        """The frames (bodies) that arrived, not decoded yet (re-opens a vanished port)."""
        if not self.port.is_open:
            if self.port.poll_reopen(now_s):
                self._on_connected(now_s)
            return []
        data = self.port.read()
        return self.parser.feed(data) if data else []

    def dispatch(self, bodies: list[bytes], now_s: float) -> Tk3Batch:
        """Decode and stamp frames read together by ``now_s`` (:meth:`read_frames`)."""
        batch = Tk3Batch()
        if not bodies:
            return batch
        if len(bodies) == 1:
            self._dispatch(bodies[0], now_s, now_s, batch)
        else:
            for body, arrival_s in zip(bodies, self._arrival_bounds(bodies, now_s), strict=True):
                self._dispatch(body, arrival_s, now_s, batch)
        return batch

    def _stream_clock(self, body: bytes) -> PassiveClock | None:
        kind = body[0]
        if kind == 0x49:
            return self._imu_clock
        if kind == 0x4D:
            i = (body[2] & 0x0F) - 1
            return self._motor_clocks[i] if 0 <= i < len(self._motor_clocks) else None
        if kind == 0x42:
            return self._battery_clock
        if kind == 0x43:
            return self._mag_clock
        return None

    def _arrival_bounds(self, bodies: list[bytes], now_s: float) -> list[float]:
        """Latest possible arrival of each frame of one read.

        All the frames of a read arrived by ``now_s``, but a frame that has a newer frame of
        its stream behind it in the same read was sent (and so arrived) at least the sequence
        difference times the stream's period earlier: the passive clock's own model of the
        sensor. Without this bound, after a stall on both sides two frames of a stream read
        together both get the read's time as their stamp (the clock believes each arrived
        with no delay), and the estimator drops the second as out of order.
        """
        newest: dict[int, int] = {}  # stream clock -> newest sequence in this read
        clocks = [self._stream_clock(body) for body in bodies]
        for body, clock in zip(bodies, clocks, strict=True):
            if clock is not None:
                newest[id(clock)] = body[1]
        return [
            now_s
            if clock is None
            else now_s - ((newest[id(clock)] - body[1]) & 0xFF) * clock.period_s
            for body, clock in zip(bodies, clocks, strict=True)
        ]

    def _dispatch(self, body: bytes, arrival_s: float, now_s: float, batch: Tk3Batch) -> None:
        """One frame; ``arrival_s`` is its latest possible arrival, ``now_s`` the read's."""
        kind = body[0]
        if kind == 0x49:  # I
            s = tk3.decode_imu(body, self._imu_clock.stamp(body[1], arrival_s))
            self.imu_rate.tick(now_s)  # (the link delivered it: its rate is the link's)
            if self.judge is None or self.judge.imu(s):
                batch.imu.append(s)
        elif kind == 0x4D:  # M
            i = (body[2] & 0x0F) - 1
            if not 0 <= i < len(self._motor_clocks):
                self.unknown_motor_ids += 1
                return
            m = tk3.decode_motor(body, self._motor_clocks[i].stamp(body[1], arrival_s))
            if self.judge is not None:
                m = self.judge.motor(m)
            self.spinning[i], self.emergency[i] = m.spinning, m.emergency
            self.motor_rates[i].tick(now_s)
            batch.motors.append(m)
        elif kind == 0x42:  # B
            batch.battery.append(
                tk3.decode_battery(body, self._battery_clock.stamp(body[1], arrival_s))
            )
        elif kind == 0x43:  # C
            batch.mag.append(tk3.decode_mag(body, self._mag_clock.stamp(body[1], arrival_s)))
        else:
            msg = tk3.decode_text(body)
            if msg.kind == "?":
                self.device = msg.text
            batch.text.append(msg)

    def low_motor_streams(self) -> list[int]:
        """The motors (1-based) whose M stream measured below the sequencer's rate ratio in its
        last window (its telemetry is missing: nothing tells whether it still spins)."""
        floor = self.sequencer.config.min_rate_ratio * self.config.motor_rate_hz
        return [i + 1 for i, r in enumerate(self._state.motor_rate_hz) if r < floor]

    def set_desired(self, velocities_hz: list[float], now_s: float) -> None:
        """Latest desired propeller speeds (signed rev/s), motor 1 first."""
        self._desired_hz[: len(velocities_hz)] = velocities_hz
        self._last_command_s = now_s
        self._w_stale = True

    def start(self, now_s: float) -> None:
        self.sequencer.start(now_s)

    def stop(self, now_s: float) -> None:
        self.sequencer.stop(now_s)

    def tick(self, now_s: float) -> StepOutput:
        state = self._state
        if self.config.motor_rate_hz:
            # the motor meters are reset together and updated only here, so their windows
            # close together: the first one's tells when to update them all
            r0 = self.motor_rates[0]
            if r0._start_s == -math.inf or now_s - r0._start_s >= r0.window_s:
                state.motor_rate_hz = [r.update(now_s) for r in self.motor_rates]
        state.now_s = now_s
        state.last_command_s = self._last_command_s
        state.last_imu_s = self.imu_rate.last_s
        state.imu_rate_hz = self.imu_rate.update(now_s)
        out = self.sequencer.step(state)
        for f in out.frames:
            self.port.write(f)
        if out.send_velocity:
            # the controller runs at half the link's rate and the scale is constant but for
            # the ramps: most ticks send the frame of the tick before
            scale = out.scale
            if self._w_stale or scale != self._w_scale:
                self._w_scale, self._w_stale = scale, False
                self._w_frame = tk3.encode_velocity([scale * v for v in self._desired_hz])
            self.port.write(self._w_frame)
        return out

    def close(self) -> None:
        if self.port.is_open:
            self.port.release_writes(keep_holding=False)  # what a pipelined lockstep held
            self.port.write(tk3.encode_stop())
        self.port.close()

    def counters(self) -> dict[str, int]:
        c = {f"parser_{k}": v for k, v in self.parser.counters().items()}
        c.update({f"port_{k}": v for k, v in self.port.counters().items()})
        if self.judge is not None:
            j = self.judge.counters
            c.update(
                judge_imu_dropped=j.imu_dropped,
                judge_imu_reanchored=j.imu_reanchored,
                judge_speed_dropped=j.speed_dropped,
                judge_speed_reanchored=j.speed_reanchored,
                judge_status_held=j.status_held,
            )
        c["clock_resets"] = self._imu_clock.resets
        c["clock_stamps_held"] = self._imu_clock.held
        c["unknown_motor_ids"] = self.unknown_motor_ids
        return c
