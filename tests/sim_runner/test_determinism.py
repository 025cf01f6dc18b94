"""Two lockstep runs with one seed record identical bytes on every link, in both directions;
another seed changes them."""

from __future__ import annotations

import struct

import pytest
from host import Arm, Host, tk3_frame

pytestmark = pytest.mark.slow

N_TICKS = 700
SPIN = (1, -1, 1, -1, 1, -1)


def _w(speed_hz: float) -> bytes:
    return tk3_frame(b"w" + struct.pack(">6h", *(round(1e6 / (2 * s * speed_hz)) for s in SPIN)))


def _fly(sim) -> None:
    """A deterministic host: arm, EC, start the motors, spin them up, read the arm."""
    host = Host(sim.ready, sim.sock)
    arm = Arm(sim.ready["arm"])
    host.ec_command(b"G", struct.pack("<H", 0))
    host.ec_wait(b"K")
    arm.velocity_mode()
    host.start_streams()
    for n in range(N_TICKS):
        host.tick()
        if n == 50:
            arm.set_velocities((30, -15))
        if n % 10 == 0:
            arm.positions()
        if n == 100:
            host.tk3.send(tk3_frame(b"g"))  # start every motor
        host.tk3.send(_w(40.0) if n >= 400 else tk3_frame(b"w" + bytes(12)))
    arm.close()
    host.close()
    assert sim.wait(10) == 0


def _records(d) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def test_same_seed_same_bytes_on_every_link(start_sim, tmp_path) -> None:
    runs = []
    for i, seed in enumerate((7, 7, 8)):
        rec = tmp_path / f"rec{i}"
        _fly(start_sim("--scenario", "nominal", "--seed", str(seed), "--record", str(rec)))
        runs.append(_records(rec))
    a, b, c = runs
    names = {f"{n}.{d}" for n in ("tk3", "arm", "ec", "mocap") for d in ("rx", "tx")}
    assert set(a) == names
    for name in ("tk3.tx", "arm.tx", "ec.tx", "mocap.tx", "tk3.rx", "arm.rx"):
        assert len(a[name]) > 1000, name
    assert a == b  # byte for byte, every link, both directions
    assert a["tk3.tx"] != c["tk3.tx"] and a["mocap.tx"] != c["mocap.tx"]  # the seed matters
    assert a["tk3.rx"] == c["tk3.rx"]  # the host did the same


def test_serial_lockstep_is_reproducible_and_differs_by_the_one_tick_delay(start_sim, tmp_path):
    """``--actuation-delay-ticks 0`` (serial): reproducible too; the host's commands then take
    effect one step earlier than in the default pipelined loop, so once the propellers are
    commanded the plant's streams differ, while the host's own bytes are the same."""
    runs = []
    for i, delay in enumerate((0, 0, 1)):
        rec = tmp_path / f"rec{i}"
        _fly(start_sim("--scenario", "nominal", "--seed", "7", "--record", str(rec),
                       "--actuation-delay-ticks", str(delay)))  # fmt: skip
        runs.append(_records(rec))
    serial, serial_again, pipelined = runs
    assert serial == serial_again
    assert serial["tk3.rx"] == pipelined["tk3.rx"]
    assert serial["tk3.tx"] != pipelined["tk3.tx"]
