"""Host side of the telekyb3 ("tk3") serial protocol: frame encoder, stream parser, decoders.

Framing: ``^`` starts a frame, ``$`` ends it, ``!`` aborts it; inside a frame the bytes
``^ $ \\ !`` are sent as ``\\`` + the byte bitwise-inverted. There is no checksum: integrity
comes from the exact length of each message type and from 8-bit sequence numbers. Payload
(type byte included) ≤ 64 bytes; integers big-endian. Since an escaped byte is never a framing
byte, frames are found with ``bytes.find`` over the buffer, not byte by byte; a read of whole
frames back to back (the usual one) is recognised by one regular expression and split at once.

Units on Mikrokopter-based boards (what the emulator speaks): IMU acceleration in 1e-3 m/s²
and angular velocity in 1e-3 rad/s (int16), magnetic field in 1e-8 T, motor current in mA,
battery in mV. Velocities travel as signed half rotation periods in µs:
``p = 1e6 / (2 ω)``, ω in rev/s; ``±32767`` for ``|ω| < 1e6 / 65535 ≈ 15.26 rev/s``.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass

MAX_BODY = 64
_MAX_RAW = 2 * MAX_BODY + 1  # '^' + a fully escaped body
SLOWEST_HALF_PERIOD_US = 32767
MIN_ENCODABLE_HZ = 1e6 / 65535.0  # below this |ω| the half period saturates

STARTING = 0x10
SPINNING = 0x20
EMERGENCY = 0x80

# exact body lengths (type byte included) of the fixed-size board messages
LENGTHS = {0x49: 14, 0x43: 8, 0x4D: 9, 0x42: 4}  # I C M B
TEXT_TYPES = frozenset(b"?NAE")
LOCKSTEP_CLOCK = b"K"  # lockstep SITL's tick, after each tick's frames; no real board sends it

_IMU = struct.Struct(">xB6h")
_MAG = struct.Struct(">xB3h")
_MOTOR = struct.Struct(">xBBhhH")
_BATTERY = struct.Struct(">xBH")
_U32 = struct.Struct(">I")

# one or more whole frames, back to back, without an abort (escapes are checked per body)
_WHOLE_FRAMES = re.compile(rb"(?:\^[^^$!]*\$)+").fullmatch

# sequence numbers this far behind the last one are out-of-order frames (dropped); anything
# further ahead is a loss, which the passive clock handles (reset after a large one)
REORDER_WINDOW = 16


class Tk3Error(Exception):
    """Base of the tk3 driver's errors."""


class Tk3EncodeError(Tk3Error, ValueError):
    """A command that cannot be encoded (bad motor id, too many values, bad period)."""


class Tk3DeviceError(Tk3Error):
    """The board answered, but is not a supported device (or too old)."""


# --- encoding --------------------------------------------------------------------------------


def frame(body: bytes) -> bytes:
    """Wrap and escape one message body (type byte first)."""
    if len(body) > MAX_BODY:
        raise Tk3EncodeError(f"tk3 body of {len(body)} bytes exceeds {MAX_BODY}")
    if b"^" not in body and b"$" not in body and b"\\" not in body and b"!" not in body:
        return b"^" + body + b"$"
    return b"^" + b"".join([_ESCAPED[c] for c in body]) + b"$"


# each byte as it travels inside a frame: itself, or ``\`` + its inversion for ``^ $ \ !``
_ESCAPED = tuple(
    bytes((0x5C, c ^ 0xFF)) if c in (0x5E, 0x24, 0x5C, 0x21) else bytes((c,)) for c in range(256)
)


def encode_identify() -> bytes:
    return b"^?$"


def encode_period(stream: str, period_us: int) -> bytes:
    """Stream period request: ``stream`` one of ``i`` (IMU), ``c`` (magnetometer), ``m``
    (motors), ``b`` (battery); ``period_us`` 0 switches it off."""
    if stream not in ("i", "c", "m", "b"):
        raise Tk3EncodeError(f"unknown tk3 stream {stream!r}")
    if not 0 <= period_us <= 0xFFFFFFFF:
        raise Tk3EncodeError(f"tk3 period {period_us} µs out of u32 range")
    return frame(stream.encode() + _U32.pack(period_us))


def period_us_for(rate_hz: float) -> int:
    return 0 if rate_hz <= 0.0 else round(1e6 / rate_hz)


def encode_start(motor_id: int) -> bytes:
    """Start one motor (1-based id)."""
    if not 1 <= motor_id <= 15:
        raise Tk3EncodeError(f"tk3 motor id {motor_id} out of 1..15")
    return frame(bytes((0x67, motor_id)))


def encode_stop(motor_id: int | None = None) -> bytes:
    """Stop every motor, or one (1-based id)."""
    if motor_id is None:
        return b"^x$"
    if not 1 <= motor_id <= 15:
        raise Tk3EncodeError(f"tk3 motor id {motor_id} out of 1..15")
    return frame(bytes((0x78, motor_id)))


def velocity_hz_to_half_period_us(velocity_hz: float) -> int:
    """Signed rev/s → signed half rotation period (µs), ``±32767`` below ≈ 15.26 rev/s."""
    if math.isnan(velocity_hz):
        velocity_hz = 0.0
    if abs(velocity_hz) < MIN_ENCODABLE_HZ:
        return int(math.copysign(SLOWEST_HALF_PERIOD_US, velocity_hz))
    p = round(1e6 / (2.0 * velocity_hz))
    return p if p != 0 else (1 if velocity_hz > 0 else -1)  # faster than 500 krev/s: clamp


def half_period_us_to_velocity_hz(half_period_us: int) -> float:
    """Signed half period (µs) → signed rev/s; a saturated (``±32767``) or zero period reads
    as 0 (the motor is slower than the protocol can express, or stopped)."""
    if half_period_us == 0 or abs(half_period_us) >= SLOWEST_HALF_PERIOD_US:
        return 0.0
    return 1e6 / (2.0 * half_period_us)


def encode_velocity(velocities_hz: Sequence[float]) -> bytes:
    """``w`` command: one signed speed (rev/s) per motor, motor 1 first.

    The same bytes as framing ``b"w"`` + the big-endian int16 of
    :func:`velocity_hz_to_half_period_us` of each speed; written out in one function with a
    precompiled :class:`struct.Struct` per motor count (it runs at the link's rate)."""
    n = len(velocities_hz)
    if not 0 < n <= 15:
        raise Tk3EncodeError(f"tk3 velocity command for {n} motors")
    p = []
    for v in velocities_hz:
        if v != v:  # nan
            v = 0.0
        if -MIN_ENCODABLE_HZ < v < MIN_ENCODABLE_HZ:
            p.append(int(math.copysign(SLOWEST_HALF_PERIOD_US, v)))
        else:
            h = round(1e6 / (2.0 * v))
            p.append(h if h != 0 else (1 if v > 0 else -1))
    return frame(_W_STRUCTS[n].pack(b"w", *p))


_W_STRUCTS = (None, *(struct.Struct(f">c{n}h") for n in range(1, 16)))


def encode_throttle(throttles: Sequence[float]) -> bytes:
    """``q`` command: open-loop throttle per motor, -1..1 (sent as -1023..1023)."""
    n = len(throttles)
    if not 0 < n <= 15:
        raise Tk3EncodeError(f"tk3 throttle command for {n} motors")
    q = [0 if math.isnan(x) else max(-1023, min(1023, round(x * 1023.0))) for x in throttles]
    return frame(b"q" + struct.pack(f">{n}h", *q))


# --- decoded messages ------------------------------------------------------------------------


@dataclass(slots=True)
class ImuSample:
    seq: int
    t_s: float  # sample time on the host clock (passive clock synchronisation)
    acc_mps2: tuple[float, float, float]  # specific force, board frame
    gyro_rad_s: tuple[float, float, float]  # angular velocity, board frame


@dataclass(slots=True)
class MagSample:
    seq: int
    t_s: float
    mag_T: tuple[float, float, float]


@dataclass(slots=True)
class MotorSample:
    motor_id: int  # 1-based
    seq: int
    t_s: float
    starting: bool
    spinning: bool
    emergency: bool
    velocity_hz: float  # signed rev/s; 0 unless spinning
    throttle: float  # applied throttle, -1..1
    current_a: float


@dataclass(slots=True)
class BatterySample:
    seq: int
    t_s: float
    voltage_v: float


@dataclass(slots=True)
class TextMessage:
    kind: str  # '?' identification, 'N' info, 'A' warning, 'E' error
    text: str


def decode_imu(body: bytes, t_s: float) -> ImuSample:
    seq, ax, ay, az, wx, wy, wz = _IMU.unpack(body)
    return ImuSample(seq, t_s, (ax / 1e3, ay / 1e3, az / 1e3), (wx / 1e3, wy / 1e3, wz / 1e3))


def decode_mag(body: bytes, t_s: float) -> MagSample:
    seq, x, y, z = _MAG.unpack(body)
    return MagSample(seq, t_s, (x / 1e8, y / 1e8, z / 1e8))


def decode_motor(body: bytes, t_s: float) -> MotorSample:
    seq, status, half_period, throttle, current_ma = _MOTOR.unpack(body)
    spinning = bool(status & SPINNING)
    velocity = half_period_us_to_velocity_hz(half_period) if spinning else 0.0
    return MotorSample(
        status & 0x0F,
        seq,
        t_s,
        bool(status & STARTING),
        spinning,
        bool(status & EMERGENCY),
        velocity,
        throttle / 1023.0,
        current_ma / 1e3,
    )


def decode_battery(body: bytes, t_s: float) -> BatterySample:
    seq, mv = _BATTERY.unpack(body)
    return BatterySample(seq, t_s, mv / 1e3)


def decode_text(body: bytes) -> TextMessage:
    return TextMessage(chr(body[0]), body[1:].decode("ascii", "replace"))


# boards the driver accepts, with their minimum firmware version
SUPPORTED_DEVICES = {"mkbl": 1.8, "mkfl": 1.8, "flymu": 1.8, "chimera": 1.0, "teensy": 1.0}
_VERSION_RE = re.compile(r"(mkbl|mkfl|flymu|chimera|teensy)(\d+(?:\.\d+)?)")


def check_identification(version: str) -> tuple[str, float]:
    """Parse an identification string (``flymu1.8``, ``+mkbl1.9`` ...) → (device, version);
    raises :class:`Tk3DeviceError` for an unknown or too old device."""
    m = _VERSION_RE.search(version)
    if not m:
        raise Tk3DeviceError(f"unsupported tk3 device {version!r}")
    device, rev = m.group(1), float(m.group(2))
    if rev < SUPPORTED_DEVICES[device]:
        raise Tk3DeviceError(
            f"tk3 device {device} version {rev:g} too old, {SUPPORTED_DEVICES[device]:g} needed"
        )
    return device, rev


# --- stream parser ---------------------------------------------------------------------------


class Tk3Parser:
    """Incremental parser of the board's stream: bytes in, validated message bodies out.

    Drops, each counted by cause: ``garbage_bytes`` (outside any frame), ``truncated`` (a
    frame cut by a new ``^``), ``aborted`` (``!``), ``oversize`` (> 64 bytes), ``bad_escape``,
    ``bad_length`` (wrong length for its type: truncation or a bit flip), ``unknown_type``,
    ``duplicates`` (same sequence number as the last one of that stream) and ``reordered``
    (behind the last one). ``lost`` counts frames missing from the sequence (small gaps only).
    A new ``^`` always restarts a frame, so the parser is back in step at the next frame.
    """

    def __init__(self, filter_sequences: bool = True) -> None:
        self._buf = bytearray()
        self._filter = filter_sequences  # off only to test the framing alone
        self._last_seq: dict[int, int] = {}
        self.frames_ok = 0
        self.garbage_bytes = 0
        self.truncated = 0
        self.aborted = 0
        self.oversize = 0
        self.bad_escape = 0
        self.bad_length = 0
        self.unknown_type = 0
        self.duplicates = 0
        self.reordered = 0
        self.lost = 0

    def counters(self) -> dict[str, int]:
        return {
            k: getattr(self, k)
            for k in (
                "frames_ok",
                "garbage_bytes",
                "truncated",
                "aborted",
                "oversize",
                "bad_escape",
                "bad_length",
                "unknown_type",
                "duplicates",
                "reordered",
                "lost",
            )
        }

    @property
    def dropped(self) -> int:
        return (
            self.truncated
            + self.aborted
            + self.oversize
            + self.bad_escape
            + self.bad_length
            + self.unknown_type
            + self.duplicates
            + self.reordered
        )

    def reset_sequences(self) -> None:
        """Forget the last sequence numbers (after a reconnection or a period change)."""
        self._last_seq.clear()

    def feed(self, data: bytes) -> list[bytes]:
        """The valid bodies among ``data`` and what was kept from the last call, in order."""
        buf = self._buf
        if not buf and type(data) is bytes and _WHOLE_FRAMES(data) is not None:
            # the usual read: whole frames back to back, no abort. Their bodies hold no ``^``
            # or ``$``, so the general loop below would find exactly these frames, with
            # nothing else to count, at the cost of a few calls per frame.
            bodies = data[1:-1].split(b"$^")
            if b"\\" in data:
                unescaped = []
                for body in bodies:
                    if b"\\" in body:
                        body = self._unescape(body)
                        if body is None:
                            self.bad_escape += 1
                            continue
                    unescaped.append(body)
                bodies = unescaped
            accept = self._accept
            return [body for body in bodies if accept(body)]
        buf += data
        out: list[bytes] = []
        pos = 0
        n = len(buf)
        while pos < n:
            start = buf.find(b"^", pos)
            if start < 0:
                self.garbage_bytes += n - pos
                pos = n
                break
            self.garbage_bytes += start - pos
            end = buf.find(b"$", start + 1)
            if end < 0:
                restart = buf.find(b"^", start + 1)
                if restart >= 0:
                    self.truncated += 1
                    pos = restart
                    continue
                if n - start > _MAX_RAW:
                    self.oversize += 1
                    pos = n
                    continue
                pos = start  # incomplete: wait for more
                break
            pos = end + 1
            restart = buf.rfind(b"^", start + 1, end)
            if restart >= 0:
                self.truncated += 1
                start = restart
            body = bytes(buf[start + 1 : end])
            if b"!" in body:
                self.aborted += 1
                continue
            if b"\\" in body:
                body = self._unescape(body)
                if body is None:
                    self.bad_escape += 1
                    continue
            if self._accept(body):
                out.append(body)
        del buf[:pos]
        return out

    def _unescape(self, body: bytes) -> bytes | None:
        parts = body.split(b"\\")
        out = bytearray(parts[0])
        for p in parts[1:]:
            if not p:
                return None  # dangling or doubled escape
            out.append(p[0] ^ 0xFF)
            out += p[1:]
        return bytes(out)

    def _accept(self, body: bytes) -> bool:
        if body == LOCKSTEP_CLOCK:
            return True  # lockstep's, not the board's: drivers/tk3/fc_link.py takes it
        size = len(body)
        kind = body[0] if size else -1
        if LENGTHS.get(kind) != size:  # not a stream frame of its exact length
            if size == 0:
                self.bad_length += 1
            elif size > MAX_BODY:
                self.oversize += 1
            elif kind not in LENGTHS:
                if kind not in TEXT_TYPES:
                    self.unknown_type += 1
                    return False
                self.frames_ok += 1
                return True
            else:
                self.bad_length += 1
            return False
        if not self._filter:
            self.frames_ok += 1
            return True
        key = kind if kind != 0x4D else 0x100 | (body[2] & 0x0F)  # per motor for 'M'
        seq = body[1]
        last_seq = self._last_seq
        last = last_seq.get(key)
        if last is not None:
            ds = (seq - last) & 0xFF
            if ds == 0:
                self.duplicates += 1
                return False
            if ds > 256 - REORDER_WINDOW:
                self.reordered += 1
                return False
            if ds <= REORDER_WINDOW:
                self.lost += ds - 1
        last_seq[key] = seq
        self.frames_ok += 1
        return True
