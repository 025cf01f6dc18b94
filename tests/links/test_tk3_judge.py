"""The tk3 plausibility judge: bit flips that pass the framer never reach the estimator or the
flight sequence as physics; a real change (a sustained step, a motor the board cut) does."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from flightstack.drivers.tk3 import protocol as tk3
from flightstack.drivers.tk3.judge import JudgeLimits, Tk3Judge

LIMITS = JudgeLimits(imu_period_s=1e-3, motor_period_s=1e-2, speed_max_hz=75.0)


def imu_body(seq: int, acc, gyro) -> bytes:
    return struct.pack(">cB6h", b"I", seq & 0xFF, *(round(v * 1e3) for v in (*acc, *gyro)))


def flip(body: bytes, byte: int, bit: int) -> bytes:
    b = bytearray(body)
    b[byte] ^= 1 << bit
    return bytes(b)


def smooth_flight(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Accelerometer and gyro of a hovering airframe: gravity, slow motion, sensor noise."""
    t = np.arange(n) * 1e-3
    acc = np.stack([0.5 * np.sin(2 * t), 0.3 * np.cos(3 * t), 9.81 + 0.2 * np.sin(t)], 1)
    gyro = np.stack([0.2 * np.sin(5 * t), 0.1 * np.cos(4 * t), 0.05 * t], 1)
    return acc + 0.05 * rng.standard_normal(acc.shape), gyro + 0.01 * rng.standard_normal(
        gyro.shape
    )


def test_imu_bit_flips_above_the_noise_are_dropped_and_clean_samples_kept() -> None:
    rng = np.random.default_rng(3)
    acc, gyro = smooth_flight(4000, rng)
    judge = Tk3Judge(LIMITS, 6)
    flipped_high = dropped_clean = 0
    worst_acc = worst_gyro = 0.0
    for k in range(len(acc)):
        body = imu_body(k, acc[k], gyro[k])
        byte = bit = -1
        if k % 7 == 3:  # one frame in seven: one random value bit flipped
            byte, bit = 2 + int(rng.integers(12)), int(rng.integers(8))
            body = flip(body, byte, bit)
        s = tk3.decode_imu(body, k * 1e-3)
        ok = judge.imu(s)
        # the weight of the flipped bit in its int16 (big-endian: even offsets are high bytes)
        weight = (1 << (bit + 8 * ((byte - 2) % 2 == 0))) * 1e-3 if byte >= 0 else 0.0
        is_gyro = byte >= 8
        if byte >= 0 and weight > (LIMITS.gyro_step_rad_s if is_gyro else LIMITS.acc_step_m_s2):
            flipped_high += 1
            assert not ok, f"sample {k}: a flip of {weight:g} got through"
        if byte < 0 and not ok:
            dropped_clean += 1
        if ok:
            worst_acc = max(worst_acc, float(np.abs(np.array(s.acc_mps2) - acc[k]).max()))
            worst_gyro = max(worst_gyro, float(np.abs(np.array(s.gyro_rad_s) - gyro[k]).max()))
    assert flipped_high > 50  # the test did flip high bits
    assert dropped_clean == 0
    # what got through is a low bit, inside the gates the stream's noise sets (gyro noise
    # 0.01 rad/s: a gate of ~0.16, bit 7 = 0.128 passes; accelerometer: its 1.5 floor, bit
    # 10 = 1.02 passes)
    assert worst_acc < LIMITS.acc_floor_m_s2 and worst_gyro < 0.2
    # every drop was a flipped frame (one in seven), and every flip above the ceilings
    assert flipped_high <= judge.counters.imu_dropped <= len(acc) // 7 + 1
    assert judge.counters.imu_reanchored == 0


def test_a_jump_that_stays_is_believed_after_believe_after_samples() -> None:
    judge = Tk3Judge(LIMITS, 6)
    for k in range(20):
        assert judge.imu(tk3.ImuSample(k, k * 1e-3, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0)))
    verdicts = [
        judge.imu(tk3.ImuSample(20 + k, (20 + k) * 1e-3, (0.0, 0.0, 9.81), (5.0, 0.0, 0.0)))
        for k in range(15)
    ]
    n = LIMITS.believe_after
    assert verdicts == [False] * (n - 1) + [True] * (15 - n + 1)
    assert judge.counters.imu_reanchored == 1


def test_a_gap_in_the_stream_widens_the_allowed_step() -> None:
    judge = Tk3Judge(LIMITS, 6)
    assert judge.imu(tk3.ImuSample(0, 0.0, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0)))
    # 50 ms later the airframe may have turned faster: 2 rad/s is 40 rad/s^2 over the gap
    assert judge.imu(tk3.ImuSample(50, 0.05, (0.0, 0.0, 9.81), (2.0, 0.0, 0.0)))
    assert not judge.imu(tk3.ImuSample(51, 0.051, (0.0, 0.0, 9.81), (4.0, 0.0, 0.0)))


def motor(i: int, t: float, speed: float, status: int = 0x20) -> tk3.MotorSample:
    hp = tk3.velocity_hz_to_half_period_us(speed)
    body = struct.pack(">cBBhhH", b"M", 0, status | i, hp, 500, 3000)
    return tk3.decode_motor(body, t)


def test_one_flipped_status_bit_never_stops_a_motor_but_a_real_emergency_is_believed() -> None:
    judge = Tk3Judge(LIMITS, 6)
    for k in range(10):
        assert judge.motor(motor(1, k * 0.01, 45.0)).spinning
    # a flipped emergency bit, then a flipped spinning bit, each in one frame
    m = judge.motor(motor(1, 0.10, 45.0, 0x20 | 0x80))
    assert m.spinning and not m.emergency
    m = judge.motor(motor(1, 0.11, 45.0, 0x00))
    assert m.spinning and m.velocity_hz == pytest.approx(
        45.0, abs=1e-3
    )  # the last plausible speed is kept
    assert judge.motor(motor(1, 0.12, 45.0)).spinning
    # the board cut the motor: emergency, not spinning, in every frame from now on
    seen = [judge.motor(motor(1, 0.13 + k * 0.01, 0.0, 0x80)) for k in range(5)]
    n = LIMITS.status_confirm
    assert [m.emergency for m in seen] == [False] * (n - 1) + [True] * (5 - n + 1)
    assert not seen[-1].spinning and seen[-1].velocity_hz == 0.0
    assert judge.counters.status_held == 2 + (n - 1)


def test_implausible_motor_speeds_are_replaced_by_the_last_plausible_one() -> None:
    judge = Tk3Judge(LIMITS, 6)
    for k in range(10):
        judge.motor(motor(2, k * 0.01, 40.0 + k))  # spinning up, 1 rev/s per frame
    m = judge.motor(motor(2, 0.10, 120.0))  # above 1.3 x 75
    assert m.velocity_hz == pytest.approx(49.0, abs=1e-3)
    m = judge.motor(motor(2, 0.11, 90.0))  # in range, but +41 rev/s in 10 ms
    assert m.velocity_hz == pytest.approx(49.0, abs=1e-3)
    assert judge.motor(motor(2, 0.12, 51.0)).velocity_hz == pytest.approx(51.0, abs=1e-3)
    assert judge.counters.speed_dropped == 2
    # another motor's stream is judged on its own
    assert judge.motor(motor(3, 0.12, 20.0)).velocity_hz == pytest.approx(20.0, abs=1e-3)
