"""Passive clock synchronisation and the start/ramp/stop state machine of the tk3 link."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from flightstack.drivers.passive_clock import PassiveClock, RateMeter, RemoteClock
from flightstack.drivers.tk3 import protocol as tk3
from flightstack.drivers.tk3.sequencer import LinkState, Phase, SequencerConfig, Tk3Sequencer


def test_passive_clock_removes_arrival_jitter() -> None:
    rng = np.random.default_rng(1)
    clock = PassiveClock(1000.0)
    t0 = 100.0
    errors = []
    for k in range(3000):
        true_s = t0 + k * 1e-3
        arrival = true_s + 0.0002 + rng.exponential(0.0003)  # delay ≥ 0.2 ms, jittered
        errors.append(clock.stamp(k & 0xFF, arrival) - true_s)
    steady = np.array(errors[100:])
    assert np.ptp(steady) < 1e-4  # jitter of ~0.3 ms mostly removed
    assert 0.0 <= steady.mean() < 4e-4  # stamps close to the minimum delay
    assert clock.resets == 0


def test_passive_clock_is_exact_in_lockstep() -> None:
    clock = PassiveClock(1000.0)
    for k in range(600):
        assert clock.stamp(k & 0xFF, k * 1e-3) == pytest.approx(k * 1e-3, abs=1e-12)


def test_passive_clock_resets_after_a_large_loss() -> None:
    clock = PassiveClock(1000.0)
    for k in range(50):
        clock.stamp(k, k * 1e-3)
    # 300 samples lost: the 8-bit sequence wrapped, ds alone would be wrong
    t = clock.stamp((50 + 300) & 0xFF, 0.350)
    assert t == pytest.approx(0.350) and clock.resets == 1


def test_passive_clock_follows_a_slow_sensor_clock_within_drift() -> None:
    clock = PassiveClock(1000.0, drift=1e-3)
    for k in range(5000):  # the sensor's clock runs 0.05 % slow
        true_s = k * 1.0005e-3
        assert abs(clock.stamp(k & 0xFF, true_s) - true_s) < 6e-3


def test_passive_clock_stamps_never_go_back_after_a_late_sample() -> None:
    """A late sample resets the offset and is stamped at its arrival; the frames that follow
    it in a burst carry a smaller delay (their bound is the burst's read minus their sequence
    distance), so their model stamps fall before the late one's. They are held just after it,
    and the stamps are back on the model once the burst is through."""
    period = 2e-3
    clock = PassiveClock(1.0 / period)
    delay = 2e-4
    stamps = [clock.stamp(k, k * period + delay) for k in range(100)]
    late_arrival = 100 * period + delay + 0.008  # stalled 8 ms: more than reset_s behind
    stamps.append(clock.stamp(100, late_arrival))
    assert clock.resets == 1 and stamps[-1] == pytest.approx(late_arrival)
    read_s = late_arrival + 1e-4  # 101..104 sent meanwhile, read together
    for k in range(101, 105):
        stamps.append(clock.stamp(k, read_s - (104 - k) * period))
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert clock.held >= 1
    for k in range(105, 110):
        stamps.append(clock.stamp(k, k * period + delay))
    assert stamps[-1] == pytest.approx(109 * period + delay, abs=1e-4)


def test_passive_clock_is_never_held_in_lockstep() -> None:
    clock = PassiveClock(500.0)
    for k in range(1000):
        clock.stamp(k & 0xFF, k * 2e-3)
    assert clock.held == 0


def test_remote_clock_maps_device_stamps() -> None:
    clock = RemoteClock()
    for k in range(200):
        dev = 5000.0 + k * 2e-3
        host = 10.0 + k * 2e-3 + (0.001 if k % 7 else 0.0)
        t = clock.stamp(dev, host)
    assert t == pytest.approx(10.0 + 199 * 2e-3, abs=2e-4)


def test_rate_meter() -> None:
    r = RateMeter(window_s=0.25)
    r.reset(0.0)
    for k in range(1000):
        r.tick(k * 1e-3)
        r.update(k * 1e-3)
    assert r.rate_hz == pytest.approx(1000.0, rel=0.01)


def _state(now_s, spinning, last_command_s=None, **kw) -> LinkState:
    n = len(spinning)
    return LinkState(
        now_s=now_s,
        spinning=spinning,
        emergency=kw.get("emergency", [False] * n),
        last_command_s=now_s if last_command_s is None else last_command_s,
        last_imu_s=kw.get("last_imu_s", now_s),
        imu_rate_hz=kw.get("imu_rate_hz", math.nan),
        motor_rate_hz=kw.get("motor_rate_hz", [math.nan] * n),
    )


def _started(n: int = 3) -> tuple[Tk3Sequencer, float]:
    seq = Tk3Sequencer(SequencerConfig(n_motors=n, ramp_up_s=3.0))
    seq.start(0.0)
    out = seq.step(_state(0.0, [False] * n))
    assert out.frames == [tk3.encode_start(1)] and seq.phase == Phase.STARTING
    spinning = [False] * n
    t = 0.0
    for i in range(n):
        t += 0.3
        spinning[i] = True
        out = seq.step(_state(t, list(spinning)))
        if i + 1 < n:
            assert out.frames == [tk3.encode_start(i + 2)]  # one by one
    assert seq.phase == Phase.RAMP_UP
    return seq, t


def test_start_one_by_one_then_ramp_over_three_seconds() -> None:
    seq, t = _started()
    out = seq.step(_state(t + 1.5, [True] * 3))
    assert out.scale == pytest.approx(0.5) and out.send_velocity
    out = seq.step(_state(t + 3.0, [True] * 3))
    assert out.scale == 1.0 and seq.phase == Phase.RUNNING


def test_motor_that_does_not_start_is_a_failure() -> None:
    seq = Tk3Sequencer(SequencerConfig(n_motors=2, start_timeout_s=1.0))
    seq.start(0.0)
    seq.step(_state(0.0, [False, False]))
    out = seq.step(_state(1.5, [False, False]))
    assert seq.phase == Phase.FAILED and out.frames == [tk3.encode_stop()]
    assert "motor 1" in seq.failure


def test_stale_command_ramps_down_then_stops() -> None:
    seq, t = _started()
    seq.step(_state(t + 3.0, [True] * 3))
    last_cmd = t + 3.0
    out = seq.step(_state(t + 3.6, [True] * 3, last_command_s=last_cmd))
    assert seq.phase == Phase.RAMP_DOWN and seq.failure == "command timeout"
    out = seq.step(_state(t + 4.1, [True] * 3, last_command_s=last_cmd))
    assert out.scale == pytest.approx(0.5) and out.send_velocity
    out = seq.step(_state(t + 4.7, [True] * 3, last_command_s=last_cmd))
    assert out.frames == [tk3.encode_stop()] and seq.phase == Phase.IDLE


def test_the_imu_absent_with_the_motors_up_is_reported_the_motors_fly_on() -> None:
    # the estimator flies on the MoCap alone, the mission lands ("tk3 link lost")
    seq, t = _started()
    out = seq.step(_state(t + 1.0, [True] * 3, last_imu_s=-1.0))
    assert seq.phase == Phase.RAMP_UP and out.health == "imu absent"
    assert out.frames == [] and out.send_velocity and out.scale == pytest.approx(1.0 / 3.0)


@pytest.mark.parametrize(
    ("spinning", "kw", "why"),
    [
        ([True] * 3, {"emergency": [False, True, False]}, "motor 2 emergency"),
        ([True, False, True], {}, "motor 2 stopped"),
    ],
)
def test_a_motor_lost_with_the_motors_up_is_reported_the_others_fly_on(spinning, kw, why):
    # the board cut that motor itself; an "x" for it would stop all six in the air
    seq, t = _started()
    for dt in (0.5, 1.0, 5.0):
        out = seq.step(_state(t + dt, spinning, **kw))
        assert why in out.health and seq.phase != Phase.FAILED
        assert out.frames == [] and out.send_velocity


def test_a_motor_emergency_while_starting_stops_them() -> None:
    seq = Tk3Sequencer(SequencerConfig(n_motors=3))
    seq.start(0.0)
    seq.step(_state(0.0, [False] * 3))
    out = seq.step(_state(0.1, [True, False, False], emergency=[True, False, False]))
    assert seq.phase is Phase.FAILED and "motor 1 emergency" in seq.failure
    assert out.frames == [tk3.encode_stop()]


@pytest.mark.parametrize(
    ("kw", "why"),
    [
        ({"imu_rate_hz": 700.0}, "imu rate"),
        ({"motor_rate_hz": [1000.0, 790.0, 1000.0]}, "motor 2 rate"),
    ],
)
def test_a_low_rate_with_the_motors_up_is_reported_never_cut(kw, why) -> None:
    seq, t = _started()  # rate_fail_s 1.0 by default
    for dt in (1.0, 1.5, 3.0, 10.0):  # however long it lasts: the vehicle may be flying
        out = seq.step(_state(t + dt, [True] * 3, **kw))
        assert why in out.health and seq.phase != Phase.FAILED and out.send_velocity
    out = seq.step(_state(t + 10.5, [True] * 3))
    assert out.health == "ok"


@pytest.mark.parametrize(
    ("kw", "why"),
    [
        ({"imu_rate_hz": 700.0}, "imu rate"),
        ({"motor_rate_hz": [1000.0, 790.0, 1000.0]}, "motor 2 rate"),
    ],
)
def test_a_low_rate_fails_a_motor_start_only_if_it_lasts(kw, why) -> None:
    seq = Tk3Sequencer(SequencerConfig(n_motors=3, start_timeout_s=30.0))
    seq.start(0.0)
    seq.step(_state(0.0, [False] * 3))
    out = seq.step(_state(0.5, [False] * 3, **kw))
    assert why in out.health and seq.phase is Phase.STARTING
    out = seq.step(_state(0.9, [False] * 3))  # one bad window (a host stall) is over
    assert out.health == "ok" and seq.phase is Phase.STARTING
    seq.step(_state(1.0, [False] * 3, **kw))  # it starts again, and lasts
    seq.step(_state(1.9, [False] * 3, **kw))
    assert seq.phase is Phase.STARTING
    out = seq.step(_state(2.0, [False] * 3, **kw))
    assert seq.phase is Phase.FAILED and why in seq.failure
    assert out.frames == [tk3.encode_stop()] and not out.send_velocity


def test_problems_are_only_reported_when_idle() -> None:
    seq = Tk3Sequencer(SequencerConfig(n_motors=2))
    out = seq.step(_state(5.0, [False, False], last_imu_s=0.0))
    assert out.health == "imu absent" and not out.imu_present
    assert seq.phase == Phase.IDLE and out.frames == []
