"""EC instrument: the project's framed format, fuzzed, and the stream over a real pty."""

from __future__ import annotations

import itertools
import struct
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.devices.ec_instrument import (
    OVERRUN,
    SETTLING,
    EcInstrument,
    EcInstrumentConfig,
    ec_frame,
)
from firmware_sim.devices.ports import PtyPort
from flightstack.drivers.ec_serial import EcLink, EcParser, encode_command

ROOT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "stack.yaml"

payloads = st.builds(
    lambda t, re, im, status: struct.pack("<IffB", t, re, im, status),
    st.integers(0, 2**32 - 1),
    st.floats(width=32, allow_nan=False),
    st.floats(width=32, allow_nan=False),
    st.integers(0, 255),
)


def test_command_encoders_agree_on_both_sides() -> None:
    assert encode_command(b"G", 3, b"\xf4\x01") == ec_frame(b"G", 3, b"\xf4\x01")


@given(st.lists(payloads, min_size=1, max_size=6), st.integers(1, 40))
def test_round_trip(payloads_: list[bytes], chunk: int) -> None:
    stream = b"".join(ec_frame(b"S", k, pl) for k, pl in enumerate(payloads_))
    p = EcParser()
    out = []
    for i in range(0, len(stream), chunk):
        out += p.feed(stream[i : i + chunk])
    assert [o[2] for o in out] == payloads_ and p.garbage_bytes == 0


@settings(max_examples=300)
@given(garbage=st.binary(max_size=200))
def test_resynchronises_within_one_frame(garbage: bytes) -> None:
    """A false sync in the garbage can hold the parser for at most one maximum-size frame
    (69 bytes, until its CRC fails); then every clean frame is found again."""
    p = EcParser()
    clean = [ec_frame(b"S", k, struct.pack("<IffB", k, 1.0, -1.0, 0)) for k in range(3)]
    out = p.feed(garbage + b"".join(clean) + bytes(69))
    assert [o[1] for o in out][-3:] == [0, 1, 2]


@given(data=st.data())
def test_bit_flips_are_dropped_and_counted(data) -> None:
    stream = bytearray(b"".join(ec_frame(b"S", k, bytes(13)) for k in range(6)))
    i = data.draw(st.integers(0, len(stream) - 1))
    stream[i] ^= 1 << data.draw(st.integers(0, 7))
    p = EcParser()
    out = p.feed(bytes(stream) + bytes(69))  # padding: a flipped length waits for its bytes
    assert len(out) >= 4  # one frame lost to the flip, possibly its neighbour
    assert p.crc_errors + p.bad_length + p.garbage_bytes > 0 or len(out) == 6


def test_duplicates_reordering_and_losses() -> None:
    f = [ec_frame(b"S", k, bytes(13)) for k in range(6)]
    p = EcParser()
    out = p.feed(f[0] + f[1] + f[1] + f[0] + f[4])
    assert [o[1] for o in out] == [0, 1, 4]
    assert (p.duplicates, p.reordered, p.lost) == (1, 1, 2)


def test_instrument_streams_at_its_rate_and_flags_settling() -> None:
    inst = EcInstrument(EcInstrumentConfig(rate_hz=500.0, settling_s=0.01))
    p = EcParser()
    assert p.feed(inst.feed(encode_command(b"G", 0, struct.pack("<H", 1000)), 0.0))[0][0] == 0x4B
    inst.set_signal(0.25, -0.5)
    out = []
    for k in range(1000):
        out += p.feed(inst.poll(k * 1e-3))
    assert len(out) == 1000 and p.lost == 0
    t_us, re, im, status = struct.unpack("<IffB", out[-1][2])
    assert (t_us, re, im, status) == (999000, 0.25, -0.5, 0)
    assert struct.unpack("<IffB", out[0][2])[3] & SETTLING
    stalled = p.feed(inst.poll(2.0))  # a stall of the caller: flagged as an overrun
    assert struct.unpack("<IffB", stalled[0][2])[3] & OVERRUN
    inst.feed(encode_command(b"H", 1), 2.002)
    assert inst.poll(2.01) == b""


def test_ec_stream_over_a_pty(serve) -> None:
    inst = EcInstrument(EcInstrumentConfig(rate_hz=500.0))
    server, port = serve(inst)
    with server.lock:
        inst.set_signal(1.5, 0.75, 0)
    link = EcLink(port.path)
    link.open()
    link.identify()
    link.start(500)
    got = []
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        got += link.poll(time.monotonic())
        time.sleep(0.001)
    link.close()
    assert link.ident == "OTHex-EC-emulator 1.0" and ("G", True) in link.acks
    assert 0.7 * 250 <= len(got) <= 1.05 * 250
    assert (got[-1].re_v, got[-1].im_v) == (1.5, 0.75)
    stamps = [s.t_s for s in got]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert link.parser.crc_errors == 0 and link.parser.duplicates == 0
    assert stamps[-1] == pytest.approx(time.monotonic(), abs=0.1)


def test_samples_read_together_after_a_stall_keep_their_spacing() -> None:
    """Samples that waited in the pty and come in one read are stamped by their device-time
    spacing, not all at the read's time."""
    port = PtyPort()
    link = EcLink(port.slave_path)
    link.open()
    period = 0.002

    def sample(seq: int) -> bytes:
        return ec_frame(b"S", seq, struct.pack("<IffB", 1000 + seq * 2000, 0.0, 0.0, 0))

    def poll_at(now_s: float) -> list[float]:
        time.sleep(0.01)  # the bytes are through the pty
        return [s.t_s for s in link.poll(now_s)]

    stamps = []
    try:
        for seq in range(4):  # on time
            port.write(sample(seq))
            stamps += poll_at(1.0 + seq * period)
        port.write(sample(4) + sample(5))  # sent late, read together
        late = poll_at(1.0 + 3 * period + 0.02)
        stamps += late
    finally:
        link.close()
        port.close()
    assert len(late) == 2 and len(stamps) == 6
    assert late[1] - late[0] == pytest.approx(period, abs=1e-9)
    assert all(b > a for a, b in itertools.pairwise(stamps))


def test_a_frozen_instrument_is_dropped_and_said_until_it_changes(serve) -> None:
    """The same value sample after sample (the instrument stuck): after ``frozen_samples``
    of them nothing more reaches ``ec/raw`` and health says "frozen"; a new value flows."""
    from dataclasses import replace

    from flightstack.config.stack import load_stack
    from flightstack.core.bus import InMemoryBus
    from flightstack.core.executive import TaskBus, TaskTiming
    from flightstack.core.msgs import ComponentHealth
    from flightstack.tasks.ec_link import EcLinkTask, make_ec

    inst = EcInstrument(EcInstrumentConfig(rate_hz=500.0))
    server, port = serve(inst)
    with server.lock:
        inst.set_signal(1.5, 0.75, 0)
    links = load_stack(ROOT_CONFIG).links
    links = replace(links, ec=replace(links.ec, device=port.path, rate_hz=500, frozen_samples=20))
    link = make_ec(links.ec)
    link.open()
    link.identify()
    link.start(500)
    task = EcLinkTask(TaskTiming(500.0, 1000.0, 0), link, links)
    bus = InMemoryBus()
    task.setup(TaskBus(bus, task))
    raw, health = bus.queue("ec/raw", 10**4), bus.queue("health", 100)

    def run(seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            task.step(time.monotonic())
            time.sleep(0.002)

    try:
        run(0.4)
        passed = raw.drain()
        assert len(passed) == 19  # the first 19 of the one value; then frozen
        assert task.frozen >= 100
        last = health.drain()[-1]
        assert last.text == "frozen" and last.level == ComponentHealth.FAILED
        with server.lock:
            inst.set_signal(1.25, 0.5, 0)  # it moves again
        run(0.1)
        again = raw.drain()
        assert 1 <= len(again) <= 19 and (again[0].w_re, again[0].w_im) == (1.25, 0.5)
    finally:
        link.close()
