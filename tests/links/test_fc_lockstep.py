"""The daemon's tk3 link as the lockstep clock, over a real pseudo-terminal: one ``I`` frame
per tick however the frames are read, and (pipelined) the tick's writes held until
``fc_ack`` releases them."""

from __future__ import annotations

import contextlib
import select
import struct
import time
from dataclasses import replace
from pathlib import Path

from firmware_sim.devices.ports import PtyPort
from flightstack.config.stack import load_stack
from flightstack.drivers.tk3 import protocol as tk3
from flightstack.drivers.tk3.fc_link import FcLink

ROOT = Path(__file__).resolve().parents[2]


class _Identifies:
    """Answers ``?`` as a flymu board; everything else is the test's to write."""

    def feed(self, data: bytes, now_s: float) -> bytes:
        return tk3.frame(b"?flymu1.8") if b"^?$" in data else b""

    def poll(self, now_s: float) -> bytes:
        return b""


def _imu(seq: int) -> bytes:
    """A tick as the lockstep simulator sends it: the I frame, then the clock frame."""
    return tk3.frame(struct.pack(">cB6h", b"I", seq, 0, 0, 9807, seq, 0, 0)) + b"^K$"


def _motor(seq: int, motor_id: int) -> bytes:
    return tk3.frame(struct.pack(">cBBhhH", b"M", seq, 0x20 | motor_id, 0, 0, 0))


@contextlib.contextmanager
def _board(serve, pipelined: bool):
    """The link, identified, and the board's side of its pty for the test alone (the
    emulator thread that answered the identification stands by); the link closed after."""
    server, port = serve(_Identifies())
    section = replace(load_stack(ROOT / "config/stack.yaml").links.tk3, device=port.path,
                      lockstep_pipelined=pipelined)  # fmt: skip
    fc = FcLink(section, lockstep=True, speed_max_hz=75.0)
    fc.open(0.0)
    with server.lock:
        port.read()  # the identification request and the stream periods
        try:
            yield fc, port
        finally:
            fc.link.close()


def _readable(port: PtyPort, timeout_s: float) -> bytes:
    """What the host wrote, once it is there (or b"" after ``timeout_s``)."""
    if select.select([port.fileno()], [], [], timeout_s)[0]:
        time.sleep(0.01)  # the rest of it
        return port.read()
    return b""


def test_two_ticks_read_at_once_are_two_ticks(serve) -> None:
    with _board(serve, pipelined=True) as (fc, port):
        # a pipelined simulator: tick k+1 behind tick k, read in one go
        port.write(_motor(0, 1) + _imu(0) + _motor(1, 2) + _imu(1))
        time.sleep(0.05)
        assert fc.wait_for_tick(0) == 0.0
        b0 = fc.take(0.0)
        assert [s.seq for s in b0.imu] == [0] and [m.motor_id for m in b0.motors] == [1]
        t1 = fc.wait_for_tick(1)  # already there: no waiting
        b1 = fc.take(t1)
        assert t1 == fc.imu_period_s
        assert [s.seq for s in b1.imu] == [1] and [m.motor_id for m in b1.motors] == [2]
        assert b1.imu[0].t_s == t1  # stamped at its own tick's time, not the read's


def test_a_pipelined_tick_writes_only_when_acknowledged(serve) -> None:
    with _board(serve, pipelined=True) as (fc, port):
        w1, w2 = tk3.encode_velocity([10.0] * 6), tk3.encode_velocity([20.0] * 6)
        fc.link.port.write(w1)
        fc.link.port.write(w2)
        assert _readable(port, 0.1) == b""  # held
        fc.ack()
        assert _readable(port, 2.0) == w1 + w2  # in order, at the acknowledgement
        fc.link.port.write(w1)
        fc.link.close()  # the held bytes leave first, then the stop frame
        assert _readable(port, 2.0) == w1 + tk3.encode_stop()


def test_serial_lockstep_writes_at_once(serve) -> None:
    with _board(serve, pipelined=False) as (fc, port):
        w = tk3.encode_velocity([10.0] * 6)
        fc.link.port.write(w)
        assert _readable(port, 2.0) == w
