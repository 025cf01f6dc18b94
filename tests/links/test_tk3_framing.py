"""tk3 host framing: round trips, conversions, and fuzzing of the stream parser."""

from __future__ import annotations

import math
import struct
import timeit

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.devices.tk3_board import escape_frame
from flightstack.drivers.tk3 import protocol as tk3

SPECIALS = b"^$\\!"


def body_of(kind: bytes, seq: int, rest: bytes) -> bytes:
    return kind + bytes((seq,)) + rest


@st.composite
def board_bodies(draw) -> bytes:
    """A valid board message body; payload bytes often include the framing characters."""
    payload_byte = st.one_of(st.sampled_from(list(SPECIALS)), st.integers(0, 255))
    kind = draw(st.sampled_from([b"I", b"C", b"M", b"B"]))
    seq = draw(st.integers(0, 255))
    n = {b"I": 12, b"C": 6, b"M": 7, b"B": 2}[kind]
    rest = bytes(draw(st.lists(payload_byte, min_size=n, max_size=n)))
    if kind == b"M":
        rest = bytes((draw(st.integers(1, 6)) | draw(st.sampled_from([0, 0x10, 0x20, 0xA0])),))
        rest += bytes(draw(st.lists(payload_byte, min_size=6, max_size=6)))
    return body_of(kind, seq, rest)


@given(board_bodies())
def test_round_trip_host_and_board_encoders(body: bytes) -> None:
    assert tk3.frame(body) == escape_frame(body)  # both sides escape identically
    p = tk3.Tk3Parser()
    assert p.feed(tk3.frame(body)) == [body]
    assert p.dropped == 0 and p.garbage_bytes == 0


def test_escape_is_bitwise_inversion() -> None:
    assert tk3.frame(b"B\x5e\x24") == b"^B\\\xa1\\\xdb$"
    assert tk3.Tk3Parser().feed(b"^B\\\xa1\\\xdb$") == []  # B needs 4 bytes: bad length
    body = b"B\x00\x5c\x21"
    assert tk3.Tk3Parser().feed(tk3.frame(body)) == [body]


@settings(max_examples=300)
@given(
    garbage=st.binary(max_size=300),
    frames=st.lists(board_bodies(), min_size=1, max_size=5),
    chunk=st.integers(1, 64),
)
def test_resynchronises_within_one_frame_after_any_garbage(garbage, frames, chunk) -> None:
    """Whatever precedes it (truncated frames, aborts, oversize, escapes, noise), every clean
    frame after the garbage is decoded, in order, however the bytes are chunked."""
    stream = garbage + b"".join(tk3.frame(f) for f in frames)
    p = tk3.Tk3Parser(filter_sequences=False)
    out: list[bytes] = []
    for i in range(0, len(stream), chunk):
        out += p.feed(stream[i : i + chunk])
    assert out[-len(frames) :] == frames


@settings(max_examples=200)
@given(frames=st.lists(board_bodies(), min_size=1, max_size=8), data=st.data())
def test_corruptions_are_dropped_and_counted_never_raised(frames, data) -> None:
    stream = bytearray(b"".join(tk3.frame(f) for f in frames))
    for _ in range(data.draw(st.integers(1, 4))):
        op = data.draw(st.sampled_from(["flip", "cut", "insert", "dup"]))
        i = data.draw(st.integers(0, len(stream) - 1))
        if op == "flip":
            stream[i] ^= 1 << data.draw(st.integers(0, 7))
        elif op == "cut":
            del stream[i : i + data.draw(st.integers(1, 10))]
        elif op == "insert":
            stream[i:i] = data.draw(st.binary(min_size=1, max_size=80))
        else:
            stream += tk3.frame(frames[0])
        if not stream:
            stream += b"x"
    p = tk3.Tk3Parser()
    for body in p.feed(bytes(stream)):  # what passes is text, or has its type's exact length
        assert body[0] in tk3.TEXT_TYPES or len(body) == tk3.LENGTHS[body[0]]
    assert p.frames_ok + p.dropped <= len(frames) + 8 + len(stream) // 2
    p.reset_sequences()
    clean = b"I\x07" + bytes(12)
    assert p.feed(tk3.frame(clean)) == [clean]  # back in step at the very next frame


def test_each_drop_cause_is_counted() -> None:
    p = tk3.Tk3Parser()
    imu = tk3.frame(b"I\x03" + bytes(12))
    cases = [
        (b"noise", "garbage_bytes", 5),
        (b"^I\x01\x02" + b"^", "truncated", 1),  # cut by a new frame start
        (b"I\x02" + bytes(12) + b"$", "frames_ok", 1),  # ...which completes here
        (b"^I\x03" + bytes(5) + b"!" + bytes(7) + b"$", "aborted", 1),
        (b"^" + b"N" * 70 + b"$", "oversize", 1),
        (b"^I\x04\\$", "bad_escape", 1),
        (b"^I\x05" + bytes(3) + b"$", "bad_length", 1),
        (b"^Z\x06$", "unknown_type", 1),
        (imu + imu, "duplicates", 1),
        (tk3.frame(b"I\x01" + bytes(12)), "reordered", 1),
        (tk3.frame(b"I\x07" + bytes(12)), "lost", 3),  # 4, 5, 6 missing after 3
    ]
    for data, counter, expected in cases:
        before = getattr(p, counter)
        p.feed(data)
        assert getattr(p, counter) - before == expected, counter


def test_oversize_tail_without_end_is_dropped() -> None:
    p = tk3.Tk3Parser()
    assert p.feed(b"^" + b"A" * 200) == []
    assert p.oversize == 1
    body = b"B\x01\x30\x39"
    assert p.feed(tk3.frame(body)) == [body]


def test_motor_sequences_are_filtered_per_motor() -> None:
    p = tk3.Tk3Parser()
    m1 = tk3.frame(b"M\x05\x21" + bytes(6))
    m2 = tk3.frame(b"M\x05\x22" + bytes(6))
    assert len(p.feed(m1 + m2)) == 2  # same seq, different motors: both kept
    assert p.feed(m1) == [] and p.duplicates == 1


@pytest.mark.parametrize("v", [0.0, 15.0, 15.3, 16.0, 50.0, 123.4, 400.0, -80.0, -15.0])
def test_velocity_half_period_conversion(v: float) -> None:
    p = tk3.velocity_hz_to_half_period_us(v)
    assert -32768 < p < 32768
    if abs(v) < tk3.MIN_ENCODABLE_HZ:
        assert abs(p) == 32767 and tk3.half_period_us_to_velocity_hz(p) == 0.0
        assert math.copysign(1, p) == math.copysign(1, v)
    else:
        back = tk3.half_period_us_to_velocity_hz(p)
        assert back == pytest.approx(v, rel=2e-4)  # 1 µs resolution
        assert (back > 0) == (v > 0)


def test_velocity_command_encoding() -> None:
    f = tk3.encode_velocity([100.0, -100.0, 0.0, 50.0, 60.0, 70.0])
    body = tk3.Tk3Parser(filter_sequences=False)._unescape(f[1:-1]) if b"\\" in f else f[1:-1]
    assert body[:1] == b"w"
    assert struct.unpack(">6h", body[1:]) == (5000, -5000, 32767, 10000, 8333, 7143)
    with pytest.raises(tk3.Tk3EncodeError):
        tk3.encode_velocity([])
    with pytest.raises(tk3.Tk3EncodeError):
        tk3.encode_start(0)


def test_decoders_scale_to_si() -> None:
    imu = tk3.decode_imu(b"I\x09" + struct.pack(">6h", 100, -200, 9810, 10, -20, 30), 1.5)
    assert imu.acc_mps2 == pytest.approx((0.1, -0.2, 9.81))
    assert imu.gyro_rad_s == pytest.approx((0.01, -0.02, 0.03))
    assert imu.t_s == 1.5 and imu.seq == 9
    m = tk3.decode_motor(b"M\x01" + struct.pack(">BhhH", 0x23, 5000, 512, 2500), 0.0)
    assert (m.motor_id, m.spinning, m.starting, m.emergency) == (3, True, False, False)
    assert m.velocity_hz == pytest.approx(100.0) and m.current_a == pytest.approx(2.5)
    stopped = tk3.decode_motor(b"M\x01" + struct.pack(">BhhH", 0x13, 5000, 0, 0), 0.0)
    assert stopped.starting and stopped.velocity_hz == 0.0  # only spinning motors report speed
    assert tk3.decode_battery(b"B\x00" + struct.pack(">H", 15200), 0.0).voltage_v == 15.2


def test_identification_strings() -> None:
    assert tk3.check_identification("flymu1.8") == ("flymu", 1.8)
    assert tk3.check_identification("+mkbl2.0") == ("mkbl", 2.0)
    with pytest.raises(tk3.Tk3DeviceError):
        tk3.check_identification("mkbl1.2")
    with pytest.raises(tk3.Tk3DeviceError):
        tk3.check_identification("toaster3")


def test_parse_cost_of_one_imu_and_one_motor_frame() -> None:
    """Parsing + decoding one I and one M frame costs a few µs (bound generous for CI)."""
    p = tk3.Tk3Parser()
    frames = [
        tk3.frame(b"M" + bytes((s, 0x21)) + bytes(6)) + tk3.frame(b"I" + bytes((s,)) + bytes(12))
        for s in range(256)
    ]
    state = {"i": 0}

    def one() -> None:
        data = frames[state["i"] & 0xFF]
        state["i"] += 1
        for body in p.feed(data):
            if body[0] == 0x49:
                tk3.decode_imu(body, 0.0)
            else:
                tk3.decode_motor(body, 0.0)

    n = 2000
    best_us = min(timeit.repeat(one, number=n, repeat=3)) / n * 1e6
    assert p.dropped == 0
    assert best_us < 60.0, f"{best_us:.1f} µs per I+M frame"
