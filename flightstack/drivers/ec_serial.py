"""EC instrument, host side: parser of the project's EC serial format, commands, and the link.

Format (``docs/links.md``): ``A5 5A | len | type | seq | payload | crc16`` with ``len`` the
bytes of type + seq + payload (2..64), CRC-16/CCITT-FALSE (``binascii.crc_hqx`` with initial
value 0xFFFF, C speed) over len..payload, little-endian. Sample ``S``: u32 t_us (instrument
clock), f32 re, f32 im, u8 status. Every instrument-specific detail stays in this module; the
rest of the stack sees :class:`EcSample` (``w`` in volts, host-clock time).

Parser drops, counted by cause: ``garbage_bytes`` (before a sync), ``bad_length``,
``crc_errors``, ``unknown_type``, ``duplicates`` and ``reordered`` (sample sequence not after
the last one); ``lost`` counts samples missing from the sequence. After a bad CRC the parser
restarts its search one byte after the false sync, so it is back in step at the next frame.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass

from flightstack.drivers.passive_clock import RateMeter, RemoteClock
from flightstack.drivers.serial_port import SerialPort

SYNC = b"\xa5\x5a"
MAX_LEN = 64
OVERRANGE, DISCONNECTED, SETTLING, OVERRUN = 0x01, 0x02, 0x04, 0x80
_SAMPLE = struct.Struct("<IffB")
_CRC = struct.Struct("<H")
_REORDER_WINDOW = 16


class EcError(Exception):
    """Base of the EC instrument driver's errors."""


def encode_command(kind: bytes, seq: int, payload: bytes = b"") -> bytes:
    body = bytes((len(payload) + 2,)) + kind + bytes((seq & 0xFF,)) + payload
    return SYNC + body + _CRC.pack(binascii.crc_hqx(body, 0xFFFF))


@dataclass(slots=True)
class EcSample:
    seq: int
    t_device_s: float  # instrument clock, unwrapped
    t_s: float  # host clock (passive synchronisation of the instrument's stamps)
    re_v: float
    im_v: float
    status: int


class EcParser:
    """Bytes in, ``(type, seq, payload)`` frames out (samples de-duplicated)."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._last_seq: int | None = None
        self.frames_ok = 0
        self.garbage_bytes = 0
        self.bad_length = 0
        self.crc_errors = 0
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
                "bad_length",
                "crc_errors",
                "unknown_type",
                "duplicates",
                "reordered",
                "lost",
            )
        }

    def reset_sequence(self) -> None:
        self._last_seq = None

    def feed(self, data: bytes) -> list[tuple[int, int, bytes]]:
        buf = self._buf
        buf += data
        out: list[tuple[int, int, bytes]] = []
        pos = 0
        n = len(buf)
        while True:
            start = buf.find(SYNC, pos)
            if start < 0:
                keep = n - 1 if n > pos and buf[-1] == 0xA5 else n  # a split sync
                self.garbage_bytes += keep - pos
                pos = keep
                break
            self.garbage_bytes += start - pos
            if n - start < 3:
                pos = start
                break
            size = buf[start + 2]
            if not 2 <= size <= MAX_LEN:
                self.bad_length += 1
                self.garbage_bytes += 1
                pos = start + 1
                continue
            end = start + 5 + size
            if n < end:
                pos = start
                break
            body = bytes(buf[start + 2 : end - 2])
            if binascii.crc_hqx(body, 0xFFFF) != _CRC.unpack_from(buf, end - 2)[0]:
                self.crc_errors += 1
                pos = start + 1
                continue
            pos = end
            frame = self._accept(body)
            if frame is not None:
                out.append(frame)
        del buf[:pos]
        return out

    def _accept(self, body: bytes) -> tuple[int, int, bytes] | None:
        kind, seq, payload = body[1], body[2], body[3:]
        if kind == 0x53:  # S
            if len(payload) != _SAMPLE.size:
                self.bad_length += 1
                return None
            if self._last_seq is not None:
                ds = (seq - self._last_seq) & 0xFF
                if ds == 0:
                    self.duplicates += 1
                    return None
                if ds > 256 - _REORDER_WINDOW:
                    self.reordered += 1
                    return None
                if ds <= _REORDER_WINDOW:
                    self.lost += ds - 1
            self._last_seq = seq
        elif kind not in (0x56, 0x4B):  # V, K
            self.unknown_type += 1
            return None
        self.frames_ok += 1
        return kind, seq, payload


class EcLink:
    """The instrument on a serial port: start/stop/identify, and samples on the host clock."""

    def __init__(self, path: str, baud: int = 921600, port: SerialPort | None = None) -> None:
        self.port = port or SerialPort(path, baud)
        self.parser = EcParser()
        self.clock = RemoteClock()
        self.rate = RateMeter()
        self.ident = ""
        self.acks: list[tuple[str, bool]] = []  # (command, accepted), for the caller to consume
        self._seq = 0
        self._wrap_s = 0.0
        self._last_raw_us: int | None = None
        self._rate_hz = 0

    def _send(self, kind: bytes, payload: bytes = b"") -> None:
        self.port.write(encode_command(kind, self._seq, payload))
        self._seq = (self._seq + 1) & 0xFF

    def open(self, must_open: bool = True) -> bool:
        return self.port.open(must_open=must_open)

    def identify(self) -> None:
        self._send(b"?")

    def start(self, rate_hz: int = 0) -> None:
        self._rate_hz = rate_hz
        self._send(b"G", struct.pack("<H", rate_hz))

    def stop(self) -> None:
        self._rate_hz = 0
        self._send(b"H")

    def poll(self, now_s: float) -> list[EcSample]:
        if not self.port.is_open:
            if self.port.poll_reopen(now_s):  # came back: resynchronise and restart
                self.parser.reset_sequence()
                self.clock.reset()
                self._last_raw_us = None
                self.identify()
                if self._rate_hz:
                    self.start(self._rate_hz)
            return []
        data = self.port.read()
        if not data:
            return []
        read = []  # (seq, device time, re, im, status) of this read's samples
        for kind, seq, payload in self.parser.feed(data):
            if kind == 0x53:
                t_us, re_v, im_v, status = _SAMPLE.unpack(payload)
                read.append((seq, self._unwrap(t_us), re_v, im_v, status))
                self.rate.tick(now_s)
            elif kind == 0x56:
                self.ident = payload.decode("ascii", "replace")
            else:
                self.acks.append((chr(payload[0]) if payload else "", payload[1:2] == b"\x00"))
        if not read:
            return []
        # A sample with newer ones behind it in the same read was sent (so arrived) at least
        # their device-time difference earlier: without this bound, samples read together
        # after a stall would all be stamped at the read's time.
        t_newest = read[-1][1]
        return [
            EcSample(
                seq,
                t_dev,
                self.clock.stamp(t_dev, now_s - max(0.0, t_newest - t_dev)),
                re_v,
                im_v,
                status,
            )
            for seq, t_dev, re_v, im_v, status in read
        ]

    def _unwrap(self, t_us: int) -> float:
        if self._last_raw_us is not None and t_us < self._last_raw_us - (1 << 31):
            self._wrap_s += (1 << 32) * 1e-6
        self._last_raw_us = t_us
        return self._wrap_s + t_us * 1e-6

    def close(self) -> None:
        if self.port.is_open:
            self.stop()
        self.port.close()
