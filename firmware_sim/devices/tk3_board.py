"""Motor-controller / IMU board: the device side of the telekyb3 ("tk3") serial link.

Wire format (see ``docs/links.md``): ``^`` starts a frame, ``$`` ends it, ``!`` aborts it;
the bytes ``^ $ \\ !`` inside a frame are sent as ``\\`` followed by the byte inverted
(``~c``). No checksum; the first payload byte is the message type; integers are big-endian.

This module is a protocol machine only. The physical state the board reports is *set* by a
caller (the plant): :meth:`Tk3Board.set_imu`, :meth:`set_mag`, :meth:`set_battery`,
:meth:`set_motor_measurement`, :meth:`set_emergency`. What the host asked for is *read* by the
caller: :attr:`target_velocity_hz` (signed rev/s the firmware's speed loop tracks),
:attr:`target_throttle` (open-loop, -1..1), :meth:`motor_flags`.

Emulated firmware behaviour:

* ``g id`` starts a motor: it reports *starting* (0x10), then *spinning* (0x20) after
  ``start_delay_s``; ``x`` stops all motors, ``x id`` one.
* ``w`` sets signed half rotation periods (µs) for motors 1..n; ``±32767`` (and 0) mean "as
  slow as possible"; magnitudes are clamped to ``[min_velocity_hz, max_velocity_hz]``. A ``w``
  for stopped motors (e.g. all zeros, as a lockstep host sends one per IMU frame while the
  motors are off) is accepted and starts nothing; it only feeds the watchdog.
* Command watchdog: ``watchdog_s`` without ``w``/``q`` drops every spinning motor to the slowest
  speed; ``watchdog_stop_s`` without a command stops them.
* Emergency (0x80): set by the plant (stall) or by an over-current; the motor stops and keeps the
  flag until ``x`` for that motor.
* Streams ``I`` ``C`` ``M`` ``B`` at the periods set by ``i`` ``c`` ``m`` ``b`` (u32 µs, 0 = off).
  Within one :meth:`poll`, frames come out in the order C, B, M (one per motor), I: the IMU
  sample closes a tick, so a host that uses the IMU as its clock has already read the rest.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass

STARTING = 0x10
SPINNING = 0x20
EMERGENCY = 0x80

_SPECIAL = (0x5E, 0x24, 0x5C, 0x21)  # ^ $ \ !
_NEEDS_ESCAPE = re.compile(rb"[\^\$\\!]")
_MAX_BODY = 64
_MAX_RAW = 2 * _MAX_BODY  # an escaped body can at most double
_SLOWEST = 32767
_MIN_ENCODABLE_HZ = 1e6 / 65535.0  # below this the half period saturates

_I = struct.Struct(">cB6h")
_I_VALUES = struct.Struct(">6h")
_C = struct.Struct(">cB3h")
_M = struct.Struct(">cBBhhH")
_B = struct.Struct(">cBH")
_U32 = struct.Struct(">I")
_U16 = struct.Struct(">H")
_SEQ = [bytes((i,)) for i in range(256)]
_MILLI_INV = (1e3).__mul__  # SI value -> the frame's milli-units, before rounding


@dataclass(frozen=True)
class Tk3BoardConfig:
    """Firmware constants of the emulated board (not gains: properties of the device)."""

    n_motors: int = 6
    version: str = "flymu1.8"  # answered to ``?``
    start_delay_s: float = 0.25  # starting -> spinning
    min_velocity_hz: float = 20.0  # slowest closed-loop speed, rev/s
    max_velocity_hz: float = 150.0  # fastest, rev/s
    watchdog_s: float = 0.5  # no command -> slowest speed
    watchdog_stop_s: float = 1.0  # no command -> motors stopped
    max_current_a: float = 30.0  # over-current -> emergency
    # First frame of a stream: at the first poll after the request (False), or one period
    # after it (True: a lockstep simulator with an IMU period of P µs then makes exactly
    # P / timestep plant steps per IMU frame, the first one included).
    first_frame_after_one_period: bool = False


def escape_frame(body: bytes) -> bytes:
    """``^`` + body with ``^ $ \\ !`` escaped + ``$``."""
    if _NEEDS_ESCAPE.search(body) is None:
        return b"^" + body + b"$"
    out = bytearray(b"^")
    for c in body:
        if c in _SPECIAL:
            out.append(0x5C)
            out.append(c ^ 0xFF)
        else:
            out.append(c)
    out.append(0x24)
    return bytes(out)


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x)))


def _u16(x: float) -> int:
    return max(0, min(65535, round(x)))


class _Deframer:
    """Host commands out of the byte stream (device side: small, counts what it drops)."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.dropped = 0

    def feed(self, data: bytes) -> list[bytes]:
        if (
            not self._buf
            and data[:1] == b"^"
            and data.find(b"$") == len(data) - 1
            and data.find(b"^", 1) < 0
        ):  # exactly one frame (a lockstep host's tick): what the general path below gives
            body = data[1:-1]
            if b"!" in body:
                self.dropped += 1
                return []
            if b"\\" in body:
                body = self._unescape(body)
            if body and len(body) <= _MAX_BODY:
                return [body]
            self.dropped += 1
            return []
        buf = self._buf
        buf += data
        out: list[bytes] = []
        pos = 0
        while True:
            start = buf.find(b"^", pos)
            if start < 0:
                pos = len(buf)
                break
            end = buf.find(b"$", start + 1)
            if end < 0:
                restart = buf.find(b"^", start + 1)
                if restart >= 0 or len(buf) - start > _MAX_RAW + 1:
                    self.dropped += 1
                    pos = restart if restart >= 0 else len(buf)
                    continue
                pos = start
                break
            restart = buf.rfind(b"^", start + 1, end)
            if restart >= 0:
                self.dropped += 1
                start = restart
            body = bytes(buf[start + 1 : end])
            pos = end + 1
            if b"!" in body:
                self.dropped += 1
                continue
            if b"\\" in body:
                body = self._unescape(body)
            if body and len(body) <= _MAX_BODY:
                out.append(body)
            else:
                self.dropped += 1
        del buf[:pos]
        return out

    @staticmethod
    def _unescape(body: bytes) -> bytes:
        parts = body.split(b"\\")
        out = bytearray(parts[0])
        for p in parts[1:]:
            if not p:
                return b""  # dangling or doubled escape: malformed
            out.append(p[0] ^ 0xFF)
            out += p[1:]
        return bytes(out)


class _Motor:
    __slots__ = (
        "current_a",
        "emergency",
        "half_period_us",
        "measured_hz",
        "mode",
        "started_at_s",
        "throttle",
        "throttle_cmd",
    )

    def __init__(self) -> None:
        self.mode = "off"  # off | starting | spinning
        self.started_at_s = 0.0
        self.emergency = False
        self.half_period_us = _SLOWEST  # last ``w`` value
        self.throttle_cmd: float | None = None  # last ``q`` value (-1..1), None: closed loop
        self.measured_hz = 0.0
        self.current_a = 0.0
        self.throttle = 0.0


class Tk3Board:
    """The board's protocol machine. Times are the caller's clock, in seconds."""

    def __init__(self, config: Tk3BoardConfig | None = None) -> None:
        self.config = config or Tk3BoardConfig()
        self._deframer = _Deframer()
        self._motors = [_Motor() for _ in range(self.config.n_motors)]
        self._period_us = {"I": 0, "C": 0, "M": 0, "B": 0}
        self._next_us = {"I": 0, "C": 0, "M": 0, "B": 0}
        self._seq = {"I": 0, "C": 0, "B": 0}
        # I frames emitted since start: frame n carries seq n & 0xFF (truth.csv's imu_frames,
        # which maps the plant's time onto a wall-clock stack's, README "truth")
        self.imu_frames = 0
        self._motor_seq = [0] * self.config.n_motors
        self._last_cmd_s = -math.inf
        self._imu_values = bytes(12)  # acc and gyro as packed in the I frame
        self._starting = False  # some motor may be starting (cleared by _advance_motors)
        self._watchdog_first_s = min(self.config.watchdog_s, self.config.watchdog_stop_s)
        n = self.config.n_motors
        self._w_full = struct.Struct(f">{n}h")
        self._w_full_len = 1 + 2 * n
        # The half periods of the last full ``w`` while they are every motor's (and no ``q``
        # throttle is in force): a repeated ``w`` then changes nothing. None: unknown.
        self._w_values: tuple[int, ...] | None = None
        self._mag = (0, 0, 0)
        self._battery_mv = 0
        self.rx_commands = 0
        self.rx_rejected = 0  # unknown type or wrong length
        self.watchdog_slow_events = 0  # motors dropped to the slowest speed by the watchdog
        self.watchdog_stop_events = 0  # motors stopped by the watchdog
        self.velocity_commands = 0  # accepted ``w``/``q`` frames (a lockstep host's tick ack)
        self.revision = 0  # bumped whenever a motor's mode or target changes

    # --- physical state, set by the caller -------------------------------------------------

    def set_imu(self, acc_mps2: tuple[float, float, float], gyro_rad_s: tuple[float, ...]) -> None:
        """Specific force (m/s²) and angular velocity (rad/s) in the board frame."""
        self.set_imu_values((*acc_mps2, *gyro_rad_s))

    def set_imu_values(self, values) -> None:
        """:meth:`set_imu` from one sequence ``(ax, ay, az, gx, gy, gz)`` (once per tick)."""
        try:  # (C-level maps: 1e3 * x is x * 1e3, bit for bit)
            v = list(map(round, map(_MILLI_INV, values)))
        except TypeError:  # a value float.__mul__ does not take (NotImplemented)
            v = [round(x * 1e3) for x in values]
        if min(v) < -32768 or max(v) > 32767:
            v = [max(-32768, min(32767, x)) for x in v]
        self._imu_values = _I_VALUES.pack(*v)

    def set_mag(self, mag_T: tuple[float, float, float]) -> None:
        self._mag = tuple(_i16(b * 1e8) for b in mag_T)

    def set_battery(self, voltage_v: float) -> None:
        self._battery_mv = _u16(voltage_v * 1e3)

    def set_motor_measurement(
        self, index: int, velocity_hz: float, current_a: float, throttle: float = 0.0
    ) -> None:
        """Measured signed speed (rev/s), current (A) and applied throttle (-1..1) of motor
        ``index`` (0-based). An over-current trips the emergency flag."""
        m = self._motors[index]
        m.measured_hz, m.current_a, m.throttle = velocity_hz, current_a, throttle
        if current_a > self.config.max_current_a:
            self.set_emergency(index)

    def set_motor_measurements(self, velocity_hz, current_a, throttle) -> None:
        """:meth:`set_motor_measurement` for every motor at once (sequences of n values)."""
        limit = self.config.max_current_a
        for i, (m, v, c, t) in enumerate(
            zip(self._motors, velocity_hz, current_a, throttle, strict=True)
        ):
            m.measured_hz, m.current_a, m.throttle = v, c, t
            if c > limit:
                self.set_emergency(i)

    def set_emergency(self, index: int) -> None:
        """Stall or over-current detected on motor ``index``: it stops and reports 0x80."""
        m = self._motors[index]
        if not m.emergency or m.mode != "off":
            self.revision += 1
        m.emergency = True
        m.mode = "off"

    # --- commands, read by the caller --------------------------------------------------------

    @property
    def target_velocity_hz(self) -> list[float]:
        """Signed speed each motor's closed loop tracks now (0 when stopped)."""
        return [self._target_hz(m) for m in self._motors]

    @property
    def any_throttle(self) -> bool:
        """Whether some motor is driven by a ``q`` throttle (else :attr:`target_throttle` is
        all None)."""
        return any(m.throttle_cmd is not None for m in self._motors)

    @property
    def target_throttle(self) -> list[float | None]:
        """Open-loop throttle (-1..1) per motor when driven by ``q``, else None."""
        return [m.throttle_cmd if m.mode == "spinning" else None for m in self._motors]

    def speed_targets_hz(self) -> list[float]:
        """Like :attr:`target_velocity_hz`, for a plant that picks the direction of the slowest
        speed itself: 0.0 for a stopped motor *and* for "as slow as possible" (a starting
        motor, a half period of 0 or ``±32767``), whose sign is not a direction."""
        cfg = self.config
        lo, hi = cfg.min_velocity_hz, cfg.max_velocity_hz
        out = []
        for m in self._motors:  # (_plant_target_hz inlined: this runs at every new command)
            p = m.half_period_us
            if m.mode != "spinning" or m.throttle_cmd is not None or p == 0 or abs(p) >= _SLOWEST:
                out.append(0.0)
            else:
                v = 1e6 / (2.0 * p)
                out.append(math.copysign(min(max(abs(v), lo), hi), v))
        return out

    def motor_flags(self, index: int) -> int:
        """Status bits reported for motor ``index``: 0x10 starting, 0x20 spinning, 0x80 emerg."""
        m = self._motors[index]
        flags = STARTING if m.mode == "starting" else SPINNING if m.mode == "spinning" else 0
        return flags | (EMERGENCY if m.emergency else 0)

    def motor_flags_all(self) -> list[int]:
        """:meth:`motor_flags` of every motor."""
        return [
            (STARTING if m.mode == "starting" else SPINNING if m.mode == "spinning" else 0)
            | (EMERGENCY if m.emergency else 0)
            for m in self._motors
        ]

    def stream_period_us(self, kind: str) -> int:
        """Current period of stream ``I``, ``C``, ``M`` or ``B`` (0 = off)."""
        return self._period_us[kind]

    def due(self, kind: str, now_s: float) -> bool:
        """Whether :meth:`poll` at ``now_s`` will emit stream ``kind`` (does not consume it): a
        caller refreshes a measurement only when it is about to be sent."""
        period = self._period_us[kind]
        return bool(period) and round(now_s * 1e6) >= self._next_us[kind]

    def _target_hz(self, m: _Motor) -> float:
        cfg = self.config
        if m.mode == "starting":
            return cfg.min_velocity_hz
        if m.mode != "spinning":
            return 0.0
        p = m.half_period_us
        if abs(p) >= _SLOWEST or p == 0:
            return math.copysign(cfg.min_velocity_hz, p)
        v = 1e6 / (2.0 * p)
        return math.copysign(min(max(abs(v), cfg.min_velocity_hz), cfg.max_velocity_hz), v)

    # --- protocol -----------------------------------------------------------------------------

    def feed(self, data: bytes, now_s: float) -> bytes:
        """Handle host bytes; returns the immediate replies (the ``?`` answer)."""
        replies = b""
        for body in self._deframer.feed(data):
            self.rx_commands += 1
            reply = self._command(body, now_s)
            if reply is None:
                self.rx_rejected += 1
            else:
                replies += reply
        return replies

    @property
    def rx_dropped_frames(self) -> int:
        return self._deframer.dropped

    def _command(self, body: bytes, now_s: float) -> bytes | None:
        if body[0] == 0x77 and len(body) == self._w_full_len:  # ``w`` for every motor
            values = self._w_full.unpack_from(body, 1)
            if values != self._w_values:  # (most repeat the last command: nothing changes)
                changed = False
                for m, v in zip(self._motors, values, strict=True):
                    changed |= m.half_period_us != v or m.throttle_cmd is not None
                    m.half_period_us, m.throttle_cmd = v, None
                self._w_values = values
                if changed:
                    self.revision += 1
            self._last_cmd_s = now_s
            self.velocity_commands += 1
            return b""
        self._w_values = None  # (any other command may change the motors' half periods)
        kind, arg = body[:1], body[1:]
        n = len(arg)
        if kind == b"?" and n == 0:
            return escape_frame(b"?" + self.config.version.encode())
        if kind in (b"i", b"c", b"m", b"b") and n == 4:
            stream = kind.decode().upper()
            period = _U32.unpack(arg)[0]
            self._period_us[stream] = period
            delay = period if self.config.first_frame_after_one_period else 0
            self._next_us[stream] = round(now_s * 1e6) + delay
            return b""
        if kind == b"g" and n <= 1:
            for i in self._selected(arg):
                m = self._motors[i]
                if m.mode == "off" and not m.emergency:
                    m.mode, m.started_at_s, m.half_period_us = "starting", now_s, _SLOWEST
                    m.throttle_cmd = None
                    self._starting = True
            self._last_cmd_s = now_s
            self.revision += 1
            return b""
        if kind == b"x" and n <= 1:
            for i in self._selected(arg):
                m = self._motors[i]
                m.mode, m.emergency, m.throttle_cmd = "off", False, None
            self.revision += 1
            return b""
        if kind in (b"w", b"q") and n % 2 == 0 and 0 < n // 2 <= len(self._motors):
            values = struct.unpack(f">{n // 2}h", arg)
            changed = False
            for m, v in zip(self._motors, values, strict=False):
                if kind == b"w":
                    changed |= m.half_period_us != v or m.throttle_cmd is not None
                    m.half_period_us, m.throttle_cmd = v, None
                else:
                    thr = max(-1023, min(1023, v)) / 1023.0
                    changed |= m.throttle_cmd != thr
                    m.throttle_cmd = thr
            self._last_cmd_s = now_s
            self.velocity_commands += 1
            if changed:  # a host repeats its command every tick: most change nothing
                self.revision += 1
            return b""
        if kind == b"~" and n == 2:
            return b""  # buzzer: nothing to emulate
        return None

    def _selected(self, arg: bytes) -> range:
        if not arg:
            return range(len(self._motors))
        i = arg[0] - 1
        return range(i, i + 1) if 0 <= i < len(self._motors) else range(0)

    def poll(self, now_s: float) -> bytes:
        """Advance the firmware to ``now_s``; returns the stream frames due by then."""
        if self._starting or now_s - self._last_cmd_s >= self._watchdog_first_s:
            self._advance_motors(now_s)  # (else it would change nothing)
        now_us = round(now_s * 1e6)
        period, nxt = self._period_us, self._next_us
        out = b""
        if period["C"] and now_us >= nxt["C"]:
            self._schedule("C", now_us)
            out = self._frame_c()
        if period["B"] and now_us >= nxt["B"]:
            self._schedule("B", now_us)
            out += escape_frame(_B.pack(b"B", self._next_seq("B"), self._battery_mv))
        if period["M"] and now_us >= nxt["M"]:
            self._schedule("M", now_us)
            out += b"".join([self._frame_m(i) for i in range(len(self._motors))])
        if period["I"] and now_us >= nxt["I"]:
            self._schedule("I", now_us)
            seq = self._seq["I"]
            self._seq["I"] = (seq + 1) & 0xFF
            self.imu_frames += 1
            body = b"I" + _SEQ[seq] + self._imu_values
            if _NEEDS_ESCAPE.search(body) is None:
                out += b"^" + body + b"$"
            else:
                out += escape_frame(body)
        return out

    def due_streams(self, now_s: float) -> str:
        """The streams :meth:`poll` at ``now_s`` will emit, as a string of their letters in
        the order ``CBMI`` (:meth:`due` for all four at once)."""
        now_us = round(now_s * 1e6)
        period, nxt = self._period_us, self._next_us
        due = ""
        if period["C"] and now_us >= nxt["C"]:
            due = "C"
        if period["B"] and now_us >= nxt["B"]:
            due += "B"
        if period["M"] and now_us >= nxt["M"]:
            due += "M"
        if period["I"] and now_us >= nxt["I"]:
            due += "I"
        return due

    def _due(self, stream: str, now_us: int) -> bool:
        period = self._period_us[stream]
        if not period or now_us < self._next_us[stream]:
            return False
        self._schedule(stream, now_us)
        return True

    def _schedule(self, stream: str, now_us: int) -> None:
        """Stream ``stream`` emitted at ``now_us``: its next frame."""
        period = self._period_us[stream]
        nxt = self._next_us[stream] + period
        # after a stall of the caller, restart the schedule instead of bursting
        self._next_us[stream] = nxt if nxt > now_us else now_us + period

    def _next_seq(self, stream: str) -> int:
        s = self._seq[stream]
        self._seq[stream] = (s + 1) & 0xFF
        return s

    def _frame_c(self) -> bytes:
        return escape_frame(_C.pack(b"C", self._next_seq("C"), *self._mag))

    def _frame_m(self, i: int) -> bytes:
        # (inlined: with the motor stream at 1 kHz this runs 6000 times per second)
        m = self._motors[i]
        seq = self._motor_seq[i]
        self._motor_seq[i] = (seq + 1) & 0xFF
        v = m.measured_hz
        mode = m.mode
        if mode == "off" or abs(v) < _MIN_ENCODABLE_HZ:
            half_period = _SLOWEST
        else:
            half_period = max(-32768, min(32767, round(500000.0 / v)))
        status = (i + 1) | (
            STARTING if mode == "starting" else SPINNING if mode == "spinning" else 0
        )
        if m.emergency:
            status |= EMERGENCY
        throttle = max(-32768, min(32767, round(m.throttle * 1023.0)))
        current = max(0, min(65535, round(m.current_a * 1e3)))
        body = _M.pack(b"M", seq, status, half_period, throttle, current)
        if _NEEDS_ESCAPE.search(body) is None:
            return b"^" + body + b"$"
        return escape_frame(body)

    def _advance_motors(self, now_s: float) -> None:
        cfg = self.config
        silent_s = now_s - self._last_cmd_s
        starting = False
        for m in self._motors:
            if m.mode == "starting":
                if now_s - m.started_at_s >= cfg.start_delay_s:
                    m.mode = "spinning"
                    self.revision += 1
                else:
                    starting = True
            if m.mode != "spinning":
                continue
            if silent_s >= cfg.watchdog_stop_s:
                m.mode = "off"
                self.watchdog_stop_events += 1
                self.revision += 1
            elif silent_s >= cfg.watchdog_s and (
                abs(m.half_period_us) != _SLOWEST or m.throttle_cmd is not None
            ):
                m.half_period_us = _SLOWEST if m.half_period_us >= 0 else -_SLOWEST
                m.throttle_cmd = None
                self._w_values = None
                self.watchdog_slow_events += 1
                self.revision += 1
        self._starting = starting
