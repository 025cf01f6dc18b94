"""A minimal host for the simulator's links, written from docs/links.md only (no flightstack):
raw tk3 framing over pyserial, the EC frame format, NatNet frames over a bound UDP socket, and a
process wrapper that starts ``python -m firmware_sim run`` on a link directory."""

from __future__ import annotations

import binascii
import contextlib
import json
import os
import select
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import serial

ROOT = Path(__file__).resolve().parents[2]
PYTHON = sys.executable

_SPECIAL = b"^$\\!"


def tk3_frame(body: bytes) -> bytes:
    out = bytearray(b"^")
    for c in body:
        if c in _SPECIAL:
            out += bytes((0x5C, c ^ 0xFF))
        else:
            out.append(c)
    return bytes(out + b"$")


def tk3_unescape(body: bytes) -> bytes | None:
    out = bytearray()
    it = iter(body)
    for c in it:
        if c == 0x5C:
            nxt = next(it, None)
            if nxt is None:
                return None
            out.append(nxt ^ 0xFF)
        else:
            out.append(c)
    return bytes(out)


class Tk3Deframer:
    """Frames ``^...$`` (a new ``^`` cuts an unfinished frame; ``!`` aborts one); bodies
    unescaped. Drops what is malformed and counts it."""

    def __init__(self) -> None:
        self.buf = b""
        self.dropped = 0

    def feed(self, data: bytes) -> list[bytes]:
        self.buf += data
        out = []
        while True:
            s = self.buf.find(b"^")
            if s < 0:
                self.buf = b""
                return out
            e = self.buf.find(b"$", s)
            if e < 0:
                self.buf = self.buf[s:]
                return out
            r = self.buf.rfind(b"^", s, e)
            if r > s:
                self.dropped += 1
            body = self.buf[r + 1 : e]
            self.buf = self.buf[e + 1 :]
            body = None if b"!" in body else tk3_unescape(body)
            if body:
                out.append(body)
            else:
                self.dropped += 1


def period(kind: bytes, period_us: int) -> bytes:
    return tk3_frame(kind + struct.pack(">I", period_us))


W_ZERO = tk3_frame(b"w" + bytes(12))


def ec_frame(kind: bytes, seq: int, payload: bytes = b"") -> bytes:
    body = bytes((len(payload) + 2,)) + kind + bytes((seq,)) + payload
    return b"\xa5\x5a" + body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))


def ec_parse(buf: bytes) -> tuple[list[tuple[bytes, int, bytes]], bytes]:
    out = []
    while True:
        s = buf.find(b"\xa5\x5a")
        if s < 0 or len(buf) - s < 3:
            return out, buf[s:] if s >= 0 else b""
        n = buf[s + 2]
        end = s + 3 + n + 2
        if len(buf) < end:
            return out, buf[s:]
        body = buf[s + 2 : end - 2]
        assert binascii.crc_hqx(body, 0xFFFF) == struct.unpack_from("<H", buf, end - 2)[0]
        out.append((body[1:2], body[2], body[3:]))
        buf = buf[end:]


def natnet_frame(datagram: bytes) -> dict:
    """Frame number, bodies (id, xyz, tracked) and the capture timestamp of a frame of data."""
    msg_id, size = struct.unpack_from("<HH", datagram)
    assert msg_id == 7 and size == len(datagram) - 4
    frame_number, _, _, n = struct.unpack_from("<IIII", datagram, 4)
    off = 20
    bodies = []
    for _ in range(n):
        bid, x, y, z, _qx, _qy, _qz, _qw, _err, params = struct.unpack_from(
            "<i3f4ffh", datagram, off
        )
        bodies.append((bid, (x, y, z), bool(params & 1)))
        off += 38
    stamp = struct.unpack_from("<d", datagram, off + 24)[0]
    return {"frame": frame_number, "bodies": bodies, "stamp": stamp}


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Sim:
    """``python -m firmware_sim run`` in a subprocess, with its link dir and ready.json."""

    link_dir: Path
    args: list[str]
    proc: subprocess.Popen | None = None
    ready: dict = field(default_factory=dict)
    _stderr: str | None = None

    def start(self, timeout_s: float = 20.0) -> dict:
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.proc = subprocess.Popen(
            [PYTHON, "-m", "firmware_sim", "run", "--link-dir", str(self.link_dir), *self.args],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        path = self.link_dir / "ready.json"
        t_end = time.monotonic() + timeout_s
        while not path.exists():
            if self.proc.poll() is not None:
                raise RuntimeError(f"simulator exited {self.proc.returncode}: {self.stderr()}")
            if time.monotonic() > t_end:
                raise TimeoutError("no ready.json")
            time.sleep(0.01)
        self.ready = json.loads(path.read_text())
        return self.ready

    def wait(self, timeout_s: float = 10.0) -> int:
        return self.proc.wait(timeout_s)

    def stderr(self) -> str:
        """Everything the simulator wrote on stderr (once it has exited)."""
        if self.proc.poll() is None:
            return ""
        if self._stderr is None:
            self._stderr = self.proc.stderr.read()
        return self._stderr

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)


class Tk3Host:
    """pyserial on DIR/tk3: sends periods and one ``w`` per ``I`` frame."""

    def __init__(self, path: str) -> None:
        self.ser = serial.Serial(path, 500000, timeout=5.0)
        self.deframer = Tk3Deframer()
        self.frames: list[bytes] = []
        self.held: list[bytes] | None = None  # pipelined lockstep: sends kept for later

    def send(self, data: bytes) -> None:
        if self.held is not None:
            self.held.append(data)
        else:
            self.ser.write(data)

    def release(self) -> None:
        """Write what was held (the previous tick's sends, its ``w`` last)."""
        if self.held:
            self.ser.write(b"".join(self.held))
            self.held.clear()

    def peek(self) -> list[bytes]:
        """Read what is waiting into the frame queue (for a later read) and return it."""
        if self.ser.in_waiting:
            self.frames += self.deframer.feed(self.ser.read(self.ser.in_waiting))
        return list(self.frames)

    def read_tick(self) -> list[bytes]:
        """Lockstep: the frames of the next tick, those up to the clock frame ``K`` (not
        returned); the tick's ``I`` frame, when a fault lets it out, is the last of them."""
        return self._read_until(lambda f: f == b"K", keep=False)

    def read_until_imu(self) -> list[bytes]:
        """Real time (no clock frames): the frames up to and including the next I frame."""
        return self._read_until(lambda f: f[:1] == b"I" and len(f) == 14, keep=True)

    def _read_until(self, last, keep: bool) -> list[bytes]:
        got = []
        while True:
            frames = self.frames
            while frames:
                f = frames.pop(0)
                if last(f):
                    return [*got, f] if keep else got
                got.append(f)
            data = self.ser.read(max(1, self.ser.in_waiting))
            if not data:
                raise TimeoutError(f"no end of tick; got {got!r}")
            self.frames = self.deframer.feed(data)

    def close(self) -> None:
        with contextlib.suppress(serial.SerialException, OSError):  # the simulator may be gone
            self.release()
        self.ser.close()


class Host:
    """Every link of a running simulator, driven tick by tick like a lockstep host.

    ``tick()`` reads tk3 up to the next clock frame ``K``, then whatever the EC and MoCap links
    hold (all of it was sent before that ``K`` frame); ``ack()`` sends the tick's ``w``.
    Against a pipelined simulator (the default, firmware_sim/runner/lockstep.py) the host
    keeps to its contract as the daemon does: from the first ``tick()`` on, what it sends on
    tk3 in a tick (its ``w`` included) leaves in the next ``tick()``, once that tick's device
    data are read."""

    def __init__(self, ready: dict, mocap_sock: socket.socket) -> None:
        import tty

        self.ready = ready
        self.tk3 = Tk3Host(ready["tk3"])
        self.ec_fd = os.open(ready["ec"], os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.ec_fd)
        self.mocap = mocap_sock
        self._ec_buf = b""
        self.ec_seq = 0
        self.pipelined = ready["mode"] == "lockstep" and ready["actuation_delay_ticks"] == 1

    def start_streams(self, imu_us: int = 1000, motor_us: int = 10000, bat_us: int = 100000):
        self.tk3.send(period(b"m", motor_us) + period(b"b", bat_us) + period(b"i", imu_us))

    def ec_command(self, kind: bytes, payload: bytes = b"") -> None:
        os.write(self.ec_fd, ec_frame(kind, self.ec_seq, payload))
        self.ec_seq = (self.ec_seq + 1) & 0xFF

    def ec_read(self) -> list[tuple[bytes, int, bytes]]:
        with contextlib.suppress(BlockingIOError):
            self._ec_buf += os.read(self.ec_fd, 65536)
        frames, self._ec_buf = ec_parse(self._ec_buf)
        return frames

    def ec_wait(self, kind: bytes, timeout_s: float = 5.0) -> tuple[bytes, int, bytes]:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            for f in self.ec_read():
                if f[0] == kind:
                    return f
            time.sleep(0.001)
        raise TimeoutError(f"no EC {kind!r} frame")

    def mocap_read(self) -> list[bytes]:
        out = []
        while True:
            try:
                out.append(self.mocap.recv(4096))
            except BlockingIOError:
                return out

    def tick(self) -> tuple[list[bytes], list, list[bytes]]:
        frames = self.tk3.read_tick()
        got = frames, self.ec_read(), self.mocap_read()
        if self.pipelined:
            self.tk3.release()
            if self.tk3.held is None:  # the first tick: hold from now on
                self.tk3.held = []
        return got

    def ack(self) -> None:
        self.tk3.send(W_ZERO)

    def close(self) -> None:
        self.tk3.close()
        os.close(self.ec_fd)


def mocap_socket(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    s.setblocking(False)
    return s


class Arm:
    """The real dynamixel-sdk on DIR/arm."""

    def __init__(self, path: str, latency_timer_ms: int = 16) -> None:
        import dynamixel_sdk as dxl
        from dynamixel_sdk import port_handler

        port_handler.LATENCY_TIMER = latency_timer_ms
        self.dxl = dxl
        self.port = dxl.PortHandler(path)
        assert self.port.openPort() and self.port.setBaudRate(1000000)
        self.packet = dxl.PacketHandler(2.0)

    def ping(self, servo_id: int) -> int:
        model, result, _error = self.packet.ping(self.port, servo_id)
        assert result == self.dxl.COMM_SUCCESS, self.packet.getTxRxResult(result)
        return model

    def try_ping(self, servo_id: int) -> int | None:
        """The model number, or None when the servo does not answer."""
        model, result, _error = self.packet.ping(self.port, servo_id)
        return model if result == self.dxl.COMM_SUCCESS else None

    def write1(self, servo_id: int, addr: int, value: int) -> None:
        result, error = self.packet.write1ByteTxRx(self.port, servo_id, addr, value)
        assert result == self.dxl.COMM_SUCCESS and error == 0, (result, error)

    def velocity_mode(self) -> None:
        for sid in (1, 2):
            self.write1(sid, 64, 0)
            self.write1(sid, 11, 1)
            self.write1(sid, 64, 1)

    def set_velocities(self, units: tuple[int, int]) -> None:
        w = self.dxl.GroupSyncWrite(self.port, self.packet, 104, 4)
        for sid, u in zip((1, 2), units, strict=True):
            w.addParam(sid, list(struct.pack("<i", u)))
        assert w.txPacket() == self.dxl.COMM_SUCCESS

    def positions(self) -> tuple[int, int]:
        r = self.dxl.GroupSyncRead(self.port, self.packet, 132, 4)
        for sid in (1, 2):
            r.addParam(sid)
        # as the stack's driver does (flightstack/drivers/arm/dynamixel.py): send, sleep in
        # select() until the answer starts, then let the SDK read it. txRxPacket would spin on
        # the port meanwhile and, on a loaded 2-core machine, starve the simulator it waits for.
        assert r.txPacket() == self.dxl.COMM_SUCCESS
        timeout_s = self.port.packet_timeout / 1000.0  # the SDK's own, set by txPacket
        select.select([self.port.ser.fileno()], [], [], timeout_s)
        assert r.rxPacket() == self.dxl.COMM_SUCCESS
        out = []
        for sid in (1, 2):
            v = r.getData(sid, 132, 4)
            out.append(v - (1 << 32) if v >= 1 << 31 else v)
        return out[0], out[1]

    def close(self) -> None:
        self.port.closePort()
