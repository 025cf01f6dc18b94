"""The arm driver's side of the servo bus, fuzzed: the real ``dynamixel-sdk`` client behind
:class:`DynamixelArm` reads corrupted, truncated, random and well-formed-but-wrong status
packets from a real pseudo-terminal. The driver never raises out of a cycle: it returns None
and counts the failure, accepts no corrupted value, and the next clean cycle reads again.

The servos are the simulator's bus emulator; a responder thread answers each instruction
with the emulator's status packet, or with the next fuzzed bytes queued in its place.
"""

from __future__ import annotations

import os
import select
import struct
import threading
import time
from collections import deque

import pytest
from fuzz_helpers import bit_flip, fuzz_settings, mutated_bytes
from hypothesis import example, given
from hypothesis import strategies as st

from firmware_sim.devices.dynamixel_bus import DynamixelBus, status_packet
from firmware_sim.devices.ports import PtyPort
from flightstack.drivers.arm.dynamixel import (
    POSITION_UNIT_RAD,
    VELOCITY_UNIT_RAD_S,
    ArmConfig,
    ArmError,
    DynamixelArm,
    units_to_rad_s,
)

# A 6 ms latency timer: the SDK gives up on a status packet after 2 x 6 + 2 ms, which a
# descheduled responder thread on a shared machine still meets.
LATENCY_TIMER_MS = 6.0
MEASURED = {1: (3.0, 1.19, 12.0, 40.0), 2: (-25.5, -0.69, 11.6, 52.0)}  # pos, vel, V, degC


class Responder(threading.Thread):
    """Answers every instruction on the pty: the emulator's status packet, or, while
    ``fuzzed`` holds some, the next fuzzed bytes instead (the emulator still acts on it)."""

    def __init__(self, bus: DynamixelBus, port: PtyPort) -> None:
        super().__init__(daemon=True)
        self.bus, self.port = bus, port
        self.fuzzed: deque[bytes] = deque()
        self.valid: list[bytes] = []  # what the emulator answered, in order
        self._wake_r, self._wake_w = os.pipe()
        self._stopping = False

    def run(self) -> None:
        while not self._stopping:
            ready, _, _ = select.select([self._wake_r, self.port.fileno()], [], [], 0.5)
            if self.port.fileno() not in ready:
                continue
            data = self.port.read()
            reply = self.bus.feed(data, time.monotonic()) if data else b""
            if not reply:  # a broadcast write, or half a packet so far
                continue
            self.valid.append(reply)
            self.port.write(self.fuzzed.popleft() if self.fuzzed else reply)

    def stop(self) -> None:
        self._stopping = True
        os.write(self._wake_w, b"x")
        self.join(timeout=2.0)
        os.close(self._wake_r)
        os.close(self._wake_w)


class Rig:
    def __init__(self) -> None:
        self.bus = DynamixelBus()
        for servo_id, m in MEASURED.items():
            self.bus.servo(servo_id).set_measurement(*m)
        self.port = PtyPort()
        self.responder = Responder(self.bus, self.port)
        self.responder.start()
        self.arm = DynamixelArm(ArmConfig(path=self.port.path, latency_timer_ms=LATENCY_TIMER_MS))
        self.arm.open()

    def valid_reply(self, cycle) -> bytes:
        """The emulator's answer to one clean cycle (``cycle(arm)``), checked."""
        n = len(self.responder.valid)
        assert cycle(self.arm) is not None
        return b"".join(self.responder.valid[n:])

    def close(self) -> None:
        self.arm.close()
        self.responder.stop()
        self.port.close()


@pytest.fixture(scope="module")
def rig():
    r = Rig()
    yield r
    r.close()


def _expected_reading():
    pos = tuple(round(MEASURED[i][0] / POSITION_UNIT_RAD) * POSITION_UNIT_RAD for i in (1, 2))
    vel = tuple(units_to_rad_s(round(MEASURED[i][1] / VELOCITY_UNIT_RAD_S)) for i in (1, 2))
    return pos, vel


def _reads_cleanly(rig: Rig) -> None:
    """After whatever came before, a clean cycle reads the servos exactly."""
    rig.responder.fuzzed.clear()
    reading = rig.arm.read_state()
    assert reading is not None, rig.arm.last_comm_result
    assert (reading.position_rad, reading.velocity_rad_s) == _expected_reading()


def _state_with(rig: Rig, reply: bytes):
    """One read_state answered with ``reply``; the reading and whether it was counted."""
    arm = rig.arm
    before = arm.counters()
    rig.responder.fuzzed.append(reply)
    reading = arm.read_state()  # must not raise, whatever the bytes
    after = arm.counters()
    assert after["cycles"] == before["cycles"] + 1
    failed = after["read_failures"] - before["read_failures"]
    assert failed == (reading is None), "a failed cycle is counted once, a good one not"
    return reading


@pytest.fixture(scope="module")
def sync_reply(rig) -> bytes:
    return rig.valid_reply(lambda arm: arm.read_state())


# ---- corrupted status packets -------------------------------------------------------------------


@fuzz_settings(80)
@given(data=st.data())
def test_a_bit_flip_in_a_status_packet_is_a_counted_failure(rig, sync_reply, data):
    """Every single-bit error is caught (the CRC, the header or the id no longer match)."""
    reply = data.draw(bit_flip(sync_reply), label="reply")
    assert _state_with(rig, reply) is None
    _reads_cleanly(rig)


@fuzz_settings(80)
@given(data=st.data())
def test_mutated_and_random_status_bytes_never_pass_a_wrong_value(rig, sync_reply, data):
    reply = data.draw(
        mutated_bytes(sync_reply) | st.binary(max_size=64) | st.just(b""), label="reply"
    )
    reading = _state_with(rig, reply)
    if reading is not None:  # only the two packets as sent can give a reading
        half = len(sync_reply) // 2  # the two servos' packets, each kept whole
        assert sync_reply[:half] in reply and sync_reply[half:] in reply
        assert (reading.position_rad, reading.velocity_rad_s) == _expected_reading()
    _reads_cleanly(rig)


# ---- well-formed packets (right CRC) with the wrong content ---------------------------------


def _fields(params: bytes) -> tuple[float, float]:
    vel, pos = struct.unpack_from("<ii", params)
    return pos * POSITION_UNIT_RAD, units_to_rad_s(vel)


packets = st.tuples(st.integers(0, 255), st.binary(max_size=12))  # (error byte, parameters)


@fuzz_settings(60)
@given(p1=packets, p2=packets)
@example(p1=(0, b"\x01\x02"), p2=(0, bytes(8)))  # a short answer: the SDK indexes past it
def test_well_formed_status_packets_of_any_length(rig, p1, p2):
    """The SDK takes the first 8 parameter bytes of each servo's packet; a packet with fewer
    is a counted failure, never an exception."""
    reply = status_packet(1, *p1) + status_packet(2, *p2)
    reading = _state_with(rig, reply)
    if len(p1[1]) < 8 or len(p2[1]) < 8:
        assert reading is None
    else:
        (pos1, vel1), (pos2, vel2) = _fields(p1[1]), _fields(p2[1])
        assert reading.position_rad == (pos1, pos2)
        assert reading.velocity_rad_s == (vel1, vel2)
    _reads_cleanly(rig)


@fuzz_settings(60)
@given(error=packets, voltage=packets, servo_id=st.sampled_from((1, 2)))
@example(error=(0, b""), voltage=(0, b"\x78\x00\x28"), servo_id=1)  # no error byte at all
def test_health_reads_of_any_length(rig, error, voltage, servo_id):
    arm = rig.arm
    before = arm.health_failures
    rig.responder.fuzzed.extend(
        [status_packet(servo_id, *error), status_packet(servo_id, *voltage)]
    )
    health = arm.read_health(servo_id)
    ok = len(error[1]) >= 1 and len(voltage[1]) >= 3
    assert (health is not None) == ok and arm.health_failures == before + (not ok)
    if ok:
        v = voltage[1]
        assert (health.hardware_error, health.voltage_v, health.temperature_c) == (
            error[1][0],
            (v[0] | v[1] << 8) / 10.0,
            float(v[2]),
        )
    _reads_cleanly(rig)


# ---- opening the bus ---------------------------------------------------------------------------


@fuzz_settings(25)
@given(first_ping=packets | st.binary(max_size=20).map(lambda b: (None, b)))
@example(first_ping=(0, b"\x37"))  # one byte of model number
def test_a_corrupted_first_ping_answer_is_retried(rig, first_ping):
    """``open`` pings each servo up to three times: a bad first answer (of any shape) is
    retried, and the bus opens with the right models; it never raises anything but ArmError."""
    error, params = first_ping
    reply = params if error is None else status_packet(1, error, params)
    bus = DynamixelBus()
    port = PtyPort()
    responder = Responder(bus, port)
    responder.fuzzed.append(reply)
    responder.start()
    arm = DynamixelArm(ArmConfig(path=port.path, latency_timer_ms=LATENCY_TIMER_MS))
    try:
        arm.open()  # the model check: a wrong model number in the first answer is refused
    except ArmError as e:
        assert error is not None and len(params) >= 2, e  # a well-formed wrong model number
        assert struct.unpack_from("<H", params)[0] != 311
    else:
        assert arm.read_state() is not None
    finally:
        arm.close()
        responder.stop()
        port.close()
