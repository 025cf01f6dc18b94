"""MoCap client: NatNet 3.x frames of data over UDP unicast, on a loopback (or given) address.

The socket is bound to ``host:port`` (127.0.0.1 in SITL), non-blocking; :meth:`poll` drains it
and returns the poses of the known rigid bodies. Layout of a frame of data (message id 7) in
NatNet 3.0, after the ``u16 id, u16 size`` header: frame number; marker sets; unlabeled
markers; rigid bodies (id, position, quaternion ``qx qy qz qw``, mean marker error, params with
bit 0 = tracking valid); skeletons; labeled markers; force plates; devices; timecode; f64
timestamp; u64 mid-exposure, data-received and transmit stamps; params; an optional end tag.

Capture time on the host clock = arrival − (transmit − mid-exposure) / ``clock_hz`` − the
transport delay: the server's own latency figure, plus what the network (or a stalled link)
added on top of the smallest delay seen. The latter comes from a passive clock on the
transmit stamps, as for the tk3 board: ``arrival − transmit`` is the clocks' offset plus the
transport delay, its running minimum (relaxed by ``DRIFT_ALLOWANCE`` per second for the
clocks' drift) the offset plus the smallest delay; a jump above it is a delay the stamps alone
would hide (the poses would look fresh while they are 0.2 s old). A server restart, or a
jump beyond ``TRANSPORT_RESET_S`` (a clock step, not a delay), starts the minimum afresh.

Drops, counted by cause: ``malformed`` (anything that does not parse to the exact size),
``other_messages`` (not a frame of data), ``duplicates`` and ``reordered`` (frame number not
after the last one; more than 100 behind is taken as a server restart, ``restarts``),
``unknown_bodies`` (ids not configured), ``bad_poses`` (non-finite values or a quaternion far
from unit norm). Untracked bodies are returned with ``tracking_valid``
False, never silently reused.
"""

from __future__ import annotations

import ipaddress
import math
import select
import socket
import struct
from dataclasses import dataclass, field

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_FRAMEOFDATA = 7

_U32 = struct.Struct("<I")
_HEADER = struct.Struct("<HH")
_BODY = struct.Struct("<i3f4ffh")
_SUFFIX = struct.Struct("<IIdQQQh")
_MAX_COUNT = 10000
REORDER_WINDOW = 100  # frames further behind mean the server restarted


DRIFT_ALLOWANCE = 1e-3  # s per s the transport minimum relaxes (the two clocks' drift)
TRANSPORT_RESET_S = 10.0  # a transport delay above this is a clock step: start afresh


class NatNetError(Exception):
    """Base of the MoCap client's errors."""


class NatNetFormatError(NatNetError, ValueError):
    """A datagram that is not a well-formed NatNet 3.x frame of data."""


@dataclass(frozen=True)
class NatNetClientConfig:
    port: int  # where the server sends frames (0: any free port, see ``address``)
    host: str = "127.0.0.1"
    bodies: tuple[tuple[int, str], ...] = ((1, "othex"), (2, "ee"))  # streaming id → name
    clock_hz: float = 1e6  # tick rate of the server's high-resolution stamps
    allow_non_loopback: bool = False  # the robot's MoCap PC is on the LAN; SITL never is


@dataclass(slots=True)
class MocapPose:
    name: str
    body_id: int
    frame_number: int
    t_capture_s: float  # capture (mid-exposure) time on the host clock
    p_W_m: tuple[float, float, float]
    q_wxyz: tuple[float, float, float, float]
    tracking_valid: bool
    mean_error_m: float


@dataclass(slots=True)
class RawFrame:
    frame_number: int
    bodies: list[tuple[int, tuple, tuple, float, bool]] = field(default_factory=list)
    timestamp_s: float = 0.0
    stamp_exposure: int = 0
    stamp_transmit: int = 0


def _skip_string(data: memoryview, off: int) -> int:
    end = bytes(data[off : off + 256]).find(b"\0")
    if end < 0:
        raise NatNetFormatError("unterminated name")
    return off + end + 1


def _count(data: memoryview, off: int) -> tuple[int, int]:
    (n,) = _U32.unpack_from(data, off)
    if n > _MAX_COUNT:
        raise NatNetFormatError(f"implausible count {n}")
    return n, off + 4


def parse_frame(payload: bytes | memoryview) -> RawFrame:
    """Parse a NatNet 3.x frame-of-data payload (after the 4-byte header)."""
    data = memoryview(payload)
    try:
        frame = RawFrame(_U32.unpack_from(data, 0)[0])
        n, off = _count(data, 4)
        for _ in range(n):  # marker sets: name, count, positions
            off = _skip_string(data, off)
            m, off = _count(data, off)
            off += 12 * m
        m, off = _count(data, off)  # unlabeled markers
        off += 12 * m
        n, off = _count(data, off)
        for _ in range(n):
            body_id, x, y, z, qx, qy, qz, qw, err, params = _BODY.unpack_from(data, off)
            off += _BODY.size
            frame.bodies.append((body_id, (x, y, z), (qw, qx, qy, qz), err, bool(params & 1)))
        n, off = _count(data, off)  # skeletons: id, rigid bodies
        for _ in range(n):
            m, off = _count(data, off + 4)
            off += _BODY.size * m
        m, off = _count(data, off)  # labeled markers: id, pos, size, params, residual
        off += 26 * m
        for _ in range(2):  # force plates, then devices: id, channels of frames
            n, off = _count(data, off)
            for _ in range(n):
                channels, off = _count(data, off + 4)
                for _ in range(channels):
                    frames, off = _count(data, off)
                    off += 4 * frames
        _tc, _sub, ts, exposure, _received, transmit, _params = _SUFFIX.unpack_from(data, off)
        off += _SUFFIX.size
    except struct.error as e:
        raise NatNetFormatError(f"truncated frame: {e}") from e
    if len(data) - off not in (0, 4):  # 4: the end-of-data tag
        raise NatNetFormatError(f"{len(data) - off} unexpected trailing bytes")
    frame.timestamp_s, frame.stamp_exposure, frame.stamp_transmit = ts, exposure, transmit
    return frame


def _finite(values: tuple) -> bool:
    return all(math.isfinite(v) for v in values)


class NatNetClient:
    def __init__(self, config: NatNetClientConfig) -> None:
        addr = ipaddress.ip_address(config.host)
        if addr.is_multicast or not (addr.is_loopback or config.allow_non_loopback):
            raise NatNetError(f"NatNet client refuses to bind {config.host} (loopback only)")
        self.config = config
        self._names = dict(config.bodies)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((config.host, config.port))
        self._sock.setblocking(False)
        # poll(0) before each recv: at 1 kHz nearly every call finds nothing, and a recv that
        # finds nothing costs a 64 KiB buffer and an exception (~3x the poll)
        self._poller = select.poll()
        self._poller.register(self._sock, select.POLLIN)
        self._last_frame: int | None = None
        self._transit_min_s = math.inf  # running min of arrival - transmit stamp
        self._transit_t_s = 0.0  # when it was last updated
        self.transport_s = 0.0  # the last frame's delay above the smallest seen
        self.datagrams = 0
        self.frames = 0
        self.malformed = 0
        self.other_messages = 0
        self.duplicates = 0
        self.reordered = 0
        self.unknown_bodies = 0
        self.bad_poses = 0
        self.restarts = 0
        self.server_info: bytes = b""

    def _transport(self, now_s: float, transmit_s: float) -> float:
        transit = now_s - transmit_s
        relaxed = self._transit_min_s + DRIFT_ALLOWANCE * max(0.0, now_s - self._transit_t_s)
        if transit - relaxed > TRANSPORT_RESET_S:
            relaxed = math.inf  # a clock step
        self._transit_min_s = min(transit, relaxed)
        self._transit_t_s = now_s
        return transit - self._transit_min_s

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def connect(self, server: tuple[str, int]) -> None:
        """Send a connect request (the server answers with its info, and streams to us)."""
        self._sock.sendto(_HEADER.pack(NAT_CONNECT, 5) + b"Ping\0", server)

    def poll(self, now_s: float) -> list[MocapPose]:
        """Every pose in the datagrams waiting now; ``now_s`` is their arrival time."""
        poses: list[MocapPose] = []
        ready = self._poller.poll
        while ready(0):  # readable, or an error pending (POLLERR: recv raises it)
            try:
                data = self._sock.recv(65536)
            except (BlockingIOError, ConnectionRefusedError):
                return poses
            self.datagrams += 1
            self._handle(data, now_s, poses)
        return poses

    def _handle(self, data: bytes, now_s: float, poses: list[MocapPose]) -> None:
        if len(data) < 4:
            self.malformed += 1
            return
        msg_id, size = _HEADER.unpack_from(data)
        if size != len(data) - 4:
            self.malformed += 1
            return
        if msg_id == NAT_SERVERINFO:
            self.server_info = data[4:]
            return
        if msg_id != NAT_FRAMEOFDATA:
            self.other_messages += 1
            return
        try:
            frame = parse_frame(memoryview(data)[4:])
        except NatNetFormatError:
            self.malformed += 1
            return
        if self._last_frame is not None:
            if frame.frame_number == self._last_frame:
                self.duplicates += 1
                return
            behind = self._last_frame - frame.frame_number
            if 0 < behind <= REORDER_WINDOW:
                self.reordered += 1
                return
            if behind > REORDER_WINDOW:
                self.restarts += 1  # the server restarted its frame count
                self._transit_min_s = math.inf
        self._last_frame = frame.frame_number
        self.frames += 1
        latency_s = (frame.stamp_transmit - frame.stamp_exposure) / self.config.clock_hz
        self.transport_s = self._transport(now_s, frame.stamp_transmit / self.config.clock_hz)
        t_capture_s = now_s - max(0.0, latency_s) - self.transport_s
        for body_id, p, q, err, valid in frame.bodies:
            name = self._names.get(body_id)
            if name is None:
                self.unknown_bodies += 1
                continue
            if valid and not (
                _finite(p) and _finite(q) and abs(math.fsum(c * c for c in q) - 1.0) < 1e-2
            ):
                self.bad_poses += 1
                continue
            poses.append(
                MocapPose(name, body_id, frame.frame_number, t_capture_s, p, q, valid, err)
            )

    def counters(self) -> dict[str, int]:
        return {
            k: getattr(self, k)
            for k in (
                "datagrams",
                "frames",
                "malformed",
                "other_messages",
                "duplicates",
                "reordered",
                "unknown_bodies",
                "bad_poses",
                "restarts",
            )
        }

    def close(self) -> None:
        if self._sock.fileno() >= 0:
            self._poller.unregister(self._sock)
        self._sock.close()
