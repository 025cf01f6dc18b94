"""Device-level faults: what the plant's schedule says, applied to what each device emits.

The plant (``plant/faults.py``) owns the schedule and applies the physical kinds (``stall``,
``thrust_loss``). The data kinds are applied here, per device, from ``plant.active_faults()``:

========  ==========================================================================
kind      effect
========  ==========================================================================
off       the device sends nothing and answers nothing. Per index where the device
          has several parts: a MoCap body (0 ``othex``, 1 ``ee``) is reported
          untracked, and with both bodies off no frame is sent at all; a motor's
          ``M`` frames are dropped; a servo's status packets are dropped. ``imu``:
          no ``I`` frames (their sequence numbers are still used up, so the host
          sees the gap). ``ec``: no samples, and commands are ignored.
stuck     the last values are repeated (fresh sequence numbers and time stamps,
          frozen measurements), per body / motor / servo.
noisy     extra white noise on the values: ``magnitude`` times the scenario's std
          (IMU ``accel_noise_m_s2``/``gyro_noise_rad_s``, MoCap ``position_noise_m``/
          ``attitude_noise_rad``, EC ``noise``, motors ``speed_noise_hz``/
          ``current_noise_a``; servos: one LSB, 1 tick and 0.229 rev/min).
delayed   every byte the device sends is held ``magnitude`` s (simulated time) more;
          order is kept, so what is queued when the fault ends follows at once.
garbage   each message is corrupted with probability ``min(1, magnitude)``: a random
          bit flipped, 1-8 random bytes inserted, the message truncated, or sent
          twice; plus random bytes between messages. IMU frames keep their framing
          and sequence number, only their values take bit flips (what a link without
          a checksum lets through: the host's plausibility judge), and junk goes
          *before* them.
========  ==========================================================================

``index`` selects the body, motor or servo for ``off``/``stuck``/``noisy``; ``delayed`` and
``garbage`` act on the device's whole stream (IMU: the ``I`` frames; motors: the ``M``
frames; servos: the bus replies). Randomness: one generator per device, from the run's seed
(stream keys 101-105, apart from the plant's own streams), drawn only while a fault is
active, so a run without faults never touches them.
"""

from __future__ import annotations

from collections import deque

import numpy as np

DEVICES = ("imu", "mocap", "ec", "motors", "servos")
_STREAM_KEYS = {d: 101 + i for i, d in enumerate(DEVICES)}
_TK3_SPECIAL = frozenset(b"^$\\!")


def fault_rng(seed: int, device: str) -> np.random.Generator:
    seq = np.random.SeedSequence(seed, spawn_key=(_STREAM_KEYS[device],))
    return np.random.Generator(np.random.PCG64(seq))


class ActiveFaults:
    """The data faults active now, looked up by device, kind and index.

    :meth:`update` is called once per step with the plant's tuple of active faults; the plant
    hands out the same tuple object until the set changes, so the common case is one identity
    test.
    """

    def __init__(self) -> None:
        self._source: tuple = ()
        self._by_key: dict[tuple[str, str], dict[int, float]] = {}
        self.any = False

    def update(self, active: tuple) -> bool:
        """Returns True when the set of active faults changed."""
        if active is self._source:
            return False
        self._source = active
        by_key: dict[tuple[str, str], dict[int, float]] = {}
        for f in active:
            by_key.setdefault((f.device, f.kind), {})[f.index] = f.magnitude
        self._by_key = by_key
        self.any = bool(by_key)
        return True

    def get(self, device: str, kind: str, index: int | None = None) -> float | None:
        """The fault's magnitude if active (for ``index``, or for any index if None)."""
        if not self.any:
            return None
        entry = self._by_key.get((device, kind))
        if entry is None:
            return None
        if index is None:
            return next(iter(entry.values()))
        return entry.get(index)

    def has(self, device: str, kind: str, index: int | None = None) -> bool:
        return self.get(device, kind, index) is not None


class DelayLine:
    """Bytes (or datagrams) held until a release time, in order."""

    def __init__(self) -> None:
        self.queue: deque[tuple[float, bytes]] = deque()  # (release time, data), in order

    def __len__(self) -> int:
        return len(self.queue)

    def push(self, t_s: float, delay_s: float, data: bytes) -> None:
        release = t_s + delay_s
        if self.queue and self.queue[-1][0] > release:
            release = self.queue[-1][0]  # a link keeps its order
        self.queue.append((release, data))

    def pop_due(self, t_s: float) -> list[bytes]:
        out = []
        q = self.queue
        while q and q[0][0] <= t_s + 1e-9:
            out.append(q.popleft()[1])
        return out

    def pass_through(self, t_s: float, delay_s: float | None, data: bytes) -> list[bytes]:
        """What goes on the wire now, given ``data`` produced now and the delay in force."""
        if delay_s is None and not self.queue:
            return [data] if data else []
        if data:
            self.push(t_s, delay_s or 0.0, data)
        return self.pop_due(t_s)


def corrupt(data: bytes, rng: np.random.Generator) -> bytes:
    """One random corruption of a message: bit flip, insertion, truncation or duplicate."""
    if not data:
        return data
    op = int(rng.integers(4))
    n = len(data)
    if op == 0:
        i = int(rng.integers(n))
        b = bytearray(data)
        b[i] ^= 1 << int(rng.integers(8))
        return bytes(b)
    if op == 1:
        i = int(rng.integers(n + 1))
        junk = rng.integers(0, 256, int(rng.integers(1, 9)), dtype=np.uint8).tobytes()
        return data[:i] + junk + data[i:]
    if op == 2:
        return data[: int(rng.integers(n))]
    return data + data


def junk(rng: np.random.Generator) -> bytes:
    return rng.integers(0, 256, int(rng.integers(1, 9)), dtype=np.uint8).tobytes()


def garble_messages(messages: list[bytes], p: float, rng: np.random.Generator) -> bytes:
    """Each message corrupted with probability ``p``, junk between messages likewise."""
    out = []
    for m in messages:
        if rng.random() < p:
            out.append(junk(rng))
        out.append(corrupt(m, rng) if rng.random() < p else m)
    return b"".join(out)


def garble_tk3_value_frame(raw: bytes, p: float, rng: np.random.Generator) -> bytes:
    """A tk3 frame whose framing, type and sequence number must survive (the IMU frame):
    junk before it, and a bit flip in one of its value bytes, each with probability ``p``."""
    prefix = junk(rng) if rng.random() < p else b""
    if rng.random() >= p:
        return prefix + raw
    body = bytearray(unescape_tk3(raw))
    if len(body) > 2:
        i = 2 + int(rng.integers(len(body) - 2))
        body[i] ^= 1 << int(rng.integers(8))
    return prefix + escape_tk3(bytes(body))


def split_tk3_frames(data: bytes) -> list[bytes]:
    """A board's output (whole frames ``^...$``) into its frames."""
    return [part + b"$" for part in data.split(b"$") if part]


def tk3_frame_type(raw: bytes) -> int:
    return raw[1] if len(raw) > 1 else -1


def tk3_motor_id(raw: bytes) -> int:
    """Motor id (1-based) of an ``M`` frame (the low nibble of its status byte)."""
    body = unescape_tk3(raw)
    return body[2] & 0x0F if len(body) > 2 else -1


def unescape_tk3(raw: bytes) -> bytes:
    body = raw[1:-1]
    if b"\\" not in body:
        return body
    out = bytearray()
    it = iter(body)
    for c in it:
        out.append(next(it, 0) ^ 0xFF if c == 0x5C else c)
    return bytes(out)


def escape_tk3(body: bytes) -> bytes:
    out = bytearray(b"^")
    for c in body:
        if c in _TK3_SPECIAL:
            out += bytes((0x5C, c ^ 0xFF))
        else:
            out.append(c)
    out.append(0x24)
    return bytes(out)


def split_dxl_status(data: bytes) -> list[bytes]:
    """A bus's replies (whole Protocol 2.0 status packets) into packets."""
    out = []
    i = 0
    while i + 7 <= len(data):
        n = data[i + 5] | (data[i + 6] << 8)
        out.append(data[i : i + 7 + n])
        i += 7 + n
    return out
