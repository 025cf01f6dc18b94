"""Scheduled device faults applied by the runner at the device level, in lockstep."""

from __future__ import annotations

import itertools
import shutil
import struct

import pytest
from host import ROOT, Arm, Host, natnet_frame

pytestmark = pytest.mark.slow

FAULTS = """\
# "off" is quoted: bare `off` is a boolean in YAML 1.1 (what PyYAML reads)
kind: scenario
extends: nominal
faults:
  - {device: mocap, kind: "off", index: 0, start_s: 0.2, duration_s: 0.2, magnitude: 0.0}
  - {device: mocap, kind: "off", index: 1, start_s: 0.2, duration_s: 0.2, magnitude: 0.0}
  - {device: mocap, kind: "off", index: 1, start_s: 0.6, duration_s: 0.1, magnitude: 0.0}
  - {device: ec, kind: stuck, index: 0, start_s: 0.1, duration_s: 0.2, magnitude: 0.0}
  - {device: motors, kind: garbage, index: 0, start_s: 0.0, duration_s: 1.0, magnitude: 1.0}
  - {device: imu, kind: garbage, index: 0, start_s: 0.3, duration_s: 0.1, magnitude: 1.0}
  - {device: imu, kind: "off", index: 0, start_s: 0.8, duration_s: 0.05, magnitude: 0.0}
"""


def test_device_faults_in_lockstep(start_sim, tmp_path) -> None:
    shutil.copy(ROOT / "config/scenarios/nominal.yaml", tmp_path / "nominal.yaml")
    (tmp_path / "faulty.yaml").write_text(FAULTS)
    sim = start_sim("--scenario", str(tmp_path / "faulty.yaml"))
    host = Host(sim.ready, sim.sock)
    host.ec_command(b"G", struct.pack("<H", 0))
    host.ec_wait(b"K")
    host.start_streams(motor_us=1000)  # M frames every tick: the garbage has work to do
    seqs, ec, mocap, n_motor_ok, no_imu = [], [], [], 0, 0
    for _ in range(1000):  # 1000 ticks (the clock is lockstep's), 50 of them without IMU
        frames, samples, datagrams = host.tick()
        imu = [f for f in frames if f[:1] == b"I" and len(f) == 14]
        assert len(imu) <= 1  # the IMU frames keep their framing under garbage
        if imu:
            assert frames[-1] == imu[0]  # the I frame last, just before the clock
            seqs.append(imu[0][1])
        else:
            no_imu += 1
        n_motor_ok += sum(f[:1] == b"M" and len(f) == 9 for f in frames)
        ec += [struct.unpack("<Iff", payload[:12]) for kind, _, payload in samples]
        mocap += [natnet_frame(d) for d in datagrams]
        host.ack()
    host.close()
    assert sim.wait(10) == 0
    assert no_imu == 50
    assert "ticks without an IMU frame 50" in sim.stderr()

    gaps = [(b - a) % 256 for a, b in itertools.pairwise(seqs)]
    assert gaps.count(1) == len(gaps) - 1 and gaps.count(51) == 1  # 50 IMU frames lost
    assert host.tk3.deframer.dropped > 50  # M frames garbled...
    assert 0.3 * 6000 < n_motor_ok < 6000  # ...but most still readable

    stamps = [round(f["stamp"], 3) for f in mocap]
    assert not any(0.2 <= s < 0.395 for s in stamps) and len(stamps) >= 79  # MoCap off
    for f, s in zip(mocap, stamps, strict=True):
        othex, ee = f["bodies"][0][2], f["bodies"][1][2]
        assert othex and ee == (not 0.6 <= s < 0.695)  # only ee untracked in [0.6, 0.7)

    by_t = {t_us: (re, im) for t_us, re, im in ec}
    stuck = by_t[90_000]
    assert all(by_t[t] == stuck for t in range(95_000, 295_000, 5000))
    assert by_t[295_000] != stuck and by_t[85_000] != stuck


DELAYS = """\
kind: scenario
extends: nominal
faults:
  - {device: mocap, kind: delayed, index: 0, start_s: 0.1, duration_s: 0.1, magnitude: 0.02}
  - {device: servos, kind: "off", index: 1, start_s: 0.05, duration_s: 0.05, magnitude: 0.0}
  - {device: mocap, kind: stuck, index: 0, start_s: 0.25, duration_s: 0.05, magnitude: 0.0}
"""


def test_delayed_mocap_stuck_body_and_a_silent_servo(start_sim, tmp_path) -> None:
    shutil.copy(ROOT / "config/scenarios/nominal.yaml", tmp_path / "nominal.yaml")
    (tmp_path / "delays.yaml").write_text(DELAYS)
    sim = start_sim("--scenario", str(tmp_path / "delays.yaml"))
    host = Host(sim.ready, sim.sock)
    arm = Arm(sim.ready["arm"])
    host.start_streams()
    arrivals = []  # (tick time, capture stamp, othex position)
    pings = {}
    for n in range(400):
        _, _, datagrams = host.tick()
        for d in datagrams:
            f = natnet_frame(d)
            arrivals.append(((n + 1) * 1e-3, f["stamp"], f["bodies"][0][1]))
        if n in (30, 70, 120):
            pings[n] = (arm.try_ping(1), arm.try_ping(2))
        host.ack()
    arm.close()
    host.close()
    assert sim.wait(10) == 0
    assert pings == {30: (311, 30), 70: (311, None), 120: (311, 30)}  # servo 2 silent
    late = {round(s, 3): round(t - s, 3) for t, s, _ in arrivals}
    assert late[0.09] == 0.005 and late[0.23] == 0.005  # before and after: the latency
    assert all(late[round(s, 3)] == 0.025 for s in (0.1, 0.12, 0.15, 0.17))  # held 20 ms more
    assert [s for _, s, _ in arrivals] == sorted(s for _, s, _ in arrivals)  # order kept
    poses = {round(s, 3): p for _, s, p in arrivals}
    assert poses[0.25] == poses[0.26] == poses[0.29] == poses[0.24] != poses[0.30]
