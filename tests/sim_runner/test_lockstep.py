"""``python -m firmware_sim run`` in lockstep against a small host on every link: one IMU
frame per tick, everything of tick k before its IMU frame, tick k+2 held until the ``w`` of k."""

from __future__ import annotations

import itertools
import struct
import time

import numpy as np
import pytest
from host import Arm, Host, natnet_frame, period, tk3_frame

from firmware_sim.devices.tk3_board import Tk3Board

pytestmark = pytest.mark.slow

N_TICKS = 1000  # 1 s of simulated time at 1 kHz
HOLD_AT = 500


def test_lockstep_links_against_a_host(start_sim) -> None:
    sim = start_sim("--scenario", "nominal")
    ready = sim.ready
    assert ready["mode"] == "lockstep" and ready["scenario"] == "nominal"
    assert ready["seed"] == 20190521 and ready["pid"] == sim.proc.pid
    host = Host(ready, sim.sock)
    arm = Arm(ready["arm"])

    # start-up, IMU stream off: every device answers, nothing moves
    host.tk3.send(tk3_frame(b"?"))
    reply = host.tk3.ser.read(len(b"^?flymu1.8$"))
    assert reply == b"^?flymu1.8$"
    host.ec_command(b"?")
    assert host.ec_wait(b"V")[2] == b"OTHex-EC-emulator 1.0"
    host.ec_command(b"G", struct.pack("<H", 0))  # 0: the instrument's (the scenario's) rate
    assert host.ec_wait(b"K")[2] == b"G\x00"
    assert (arm.ping(1), arm.ping(2)) == (311, 30)
    arm.velocity_mode()
    p0 = arm.positions()
    arm.set_velocities((40, -20))  # 0.96 rad/s, -0.48 rad/s
    assert arm.positions() == p0  # no tick yet: the plant has not moved
    assert host.mocap_read() == [] and host.ec_read() == []

    host.start_streams(imu_us=1000, motor_us=10000, bat_us=100000)
    seqs, ec_t_us, mocap, n_motor, n_bat = [], [], [], 0, 0
    positions = []
    for n in range(N_TICKS):
        frames, ec, datagrams = host.tick()
        imu = [f for f in frames if f[:1] == b"I"]
        assert len(imu) == 1 and frames[-1][:1] == b"I" and len(frames[-1]) == 14
        seqs.append(frames[-1][1])
        n_motor += sum(f[:1] == b"M" for f in frames)
        n_bat += sum(f[:1] == b"B" for f in frames)
        t_tick_us = (n + 1) * 1000  # sim time after the step of tick n
        for kind, _seq, payload in ec:
            assert kind == b"S"
            t_us = struct.unpack_from("<I", payload)[0]
            assert t_us + 10_000 == t_tick_us  # sent at the tick it became available
            ec_t_us.append(t_us)
        for d in datagrams:
            f = natnet_frame(d)
            assert round(f["stamp"] * 1e6) + 5_000 == t_tick_us
            assert [b[0] for b in f["bodies"]] == [1, 2] and all(b[2] for b in f["bodies"])
            mocap.append(f)
        if n % 100 == 50:
            positions.append(arm.positions())  # answered at once, inside the tick
        if n == HOLD_AT:  # the host dawdles: the plant sends the next tick, then waits
            time.sleep(0.15)
            ahead = host.tk3.peek()
            assert sum(f[:1] == b"I" for f in ahead) == 1 and ahead[-2:][0][:1] == b"I"
            assert ahead[-1] == b"K"  # the tick's clock frame last
        host.ack()

    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(seqs))
    assert n_motor == 6 * 100 and n_bat == 10  # every 10 ms / 100 ms
    assert len(mocap) == 100  # 100 Hz over 1 s: captures at 0..990 ms
    assert [f["frame"] for f in mocap] == list(range(100))
    assert len(ec_t_us) == 199 and {b - a for a, b in itertools.pairwise(ec_t_us)} == {5000}
    d1 = [p[0] - p0[0] for p in positions]
    d2 = [p[1] - p0[1] for p in positions]
    assert all(b > a for a, b in itertools.pairwise(d1)) and d1[-1] > 300
    assert all(b < a for a, b in itertools.pairwise(d2)) and d2[-1] < -150

    # the host closes its tk3 port: the simulator stops, cleans up and reports
    host.close()
    arm.close()
    assert sim.wait(10) == 0
    err = sim.stderr()
    assert "stopped (host closed tk3)" in err and "real-time factor" in err
    assert f"{N_TICKS} acks" in err or f"acks {N_TICKS}" in err
    assert not (sim.link_dir / "ready.json").exists()
    assert not any((sim.link_dir / n).is_symlink() for n in ("tk3", "arm", "ec"))


def test_two_steps_per_imu_frame_at_500_hz(start_sim) -> None:
    sim = start_sim("--scenario", "mocap_30hz")
    host = Host(sim.ready, sim.sock)
    host.ec_command(b"G", struct.pack("<H", 200))  # the scenario's rate: accepted
    assert host.ec_wait(b"K")[2] == b"G\x00"
    host.tk3.send(period(b"i", 2000))
    n_ec = n_mocap = 0
    for _ in range(500):  # 1 s of simulated time
        _, ec, datagrams = host.tick()
        n_ec += len(ec)
        n_mocap += len(datagrams)
        host.ack()
    assert n_mocap == 30  # 30 Hz: captures at 0, 34, 67, ... 967 ms
    assert n_ec == 199
    host.ec_command(b"G", struct.pack("<H", 500))  # not the instrument's rate: refused
    assert host.ec_wait(b"K")[2] == b"G\x01"
    host.close()
    assert sim.wait(10) == 0
    assert "acks 500," in sim.stderr()


def test_imu_values_pack_as_the_general_rounding() -> None:
    """The board's per-tick IMU packing (C-level maps) gives the bytes of the plain rounding of
    ``x * 1e3`` with its saturation, for floats, ints and a value float does not multiply."""
    board = Tk3Board()
    rng = np.random.default_rng(3)
    cases = [rng.normal(0.0, s, 6).tolist() for s in (0.01, 1.0, 10.0, 40.0) for _ in range(200)]
    cases += [[0, 1, -2, 3, 4, 5], [0.0005, -0.0005, 0.0015, 2.5e-3, -32.7685, 32.7675]]
    cases += [[np.float32(0.25)] * 6]
    for values in cases:
        board.set_imu_values(values)
        v = [max(-32768, min(32767, round(x * 1e3))) for x in values]
        assert board._imu_values == struct.pack(">6h", *v)
