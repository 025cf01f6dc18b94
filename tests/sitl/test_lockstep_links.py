"""The daemon's link tasks against the real simulator in lockstep: exact rates, a motor start
through the tk3 sequencer, and identical streams for one seed."""

from __future__ import annotations

import numpy as np
import pytest
from sitl_config import links_only

from flightstack.core.msgs import MotorCmd, MotorControl

SECONDS = 2.0


def record(sitl, seconds: float, before_tick=None):
    bus = sitl.bus
    qs = {t: bus.queue(t, depth=100000) for t in
          ("imu", "mocap/othex", "mocap/ee", "arm/state", "ec/raw", "motors/state",
           "health")}  # fmt: skip
    sitl.ex.start()
    for k in range(round(seconds * 1000)):
        if before_tick is not None:
            before_tick(k, sitl)
        sitl.ex.tick()
    return {t: q.drain() for t, q in qs.items()}


def test_links_run_at_their_rates_in_lockstep(sitl_factory):
    sitl = sitl_factory(configure=links_only)
    got = record(sitl, SECONDS)
    imu = got["imu"]
    seqs = np.array([m.seq for m in imu])
    # exactly one IMU frame per tick reaches the link; the ones the tk3 judge drops are
    # counted in its health errors (the plant's first samples: the vehicle settling on its
    # feet, a jump of 12 m/s^2 in a millisecond)
    dropped = [h.errors for h in got["health"] if h.component == "tk3"][-1]
    assert dropped <= 3
    assert len(imu) + dropped == SECONDS * 1000
    gaps = np.diff(seqs)
    assert np.all(gaps >= 1) and np.sum(gaps - 1) == dropped
    t = np.array([m.t_sample_s for m in imu])
    np.testing.assert_allclose(np.diff(t), 1e-3 * gaps, atol=1e-9)
    # at rest on the ground the IMU reads about +g along z
    acc = np.array([m.acc_R for m in imu])
    assert np.mean(acc[:, 2]) == pytest.approx(9.81, abs=0.3)
    mocap_hz = 100.0  # nominal scenario
    for body in ("mocap/othex", "mocap/ee"):
        n = len(got[body])
        assert abs(n - SECONDS * mocap_hz) <= 1, (body, n)
        lat = np.array([m.t_pub_s - m.t_sample_s for m in got[body]])
        assert np.all(lat >= 0.0) and np.median(lat) == pytest.approx(0.005, abs=0.0015)
    assert abs(len(got["arm/state"]) - SECONDS * 100) <= 1
    assert abs(len(got["ec/raw"]) - SECONDS * sitl.cfg.links.ec.rate_hz) <= 2
    assert abs(len(got["motors/state"]) - SECONDS * sitl.cfg.links.tk3.motor_rate_hz) <= 2


def test_motors_start_and_spin_through_the_tk3_sequencer(sitl_factory):
    sitl = sitl_factory(configure=links_only)
    cmd_pub = sitl.bus.publisher("motors/cmd")
    ctl_pub = sitl.bus.publisher("motors/control")
    spin = np.array([30.0, -30.0, 30.0, -30.0, 30.0, -30.0])

    def drive(k, s):
        t = k * 1e-3
        if k == 10:
            ctl_pub.publish(MotorControl(t, t, action=MotorControl.START))
        cmd_pub.publish(MotorCmd(t, t, prop_speed_hz=spin))

    got = record(sitl, 6.0, drive)
    last = got["motors/state"][-1]
    assert np.all(last.status & 0x20), last.status  # all spinning
    # after the 3 s ramp the measured speeds reach the command (first-order motors)
    np.testing.assert_allclose(last.prop_speed_hz, spin, rtol=0.05)


def test_same_seed_gives_identical_sensor_streams(sitl_factory):
    runs = []
    for _ in range(2):
        s = sitl_factory(seed=7, configure=links_only)
        got = record(s, 1.0)
        runs.append(got)
        s.close()
    a, b = runs
    for topic in ("imu", "mocap/othex", "ec/raw", "arm/state"):
        assert len(a[topic]) == len(b[topic]) > 0
        for x, y in zip(a[topic], b[topic], strict=True):
            assert x == y, topic
