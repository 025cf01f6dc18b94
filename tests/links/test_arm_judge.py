"""Frozen servo readings: a servo that turns as it is told never reads frozen, whatever it is
told (at rest, one register unit, full-speed steps, reversals); one whose reading stops while
it is told to turn is judged frozen once its commands have turned it by ``motion_rad``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightstack.drivers.arm.dynamixel import (
    POSITION_UNIT_RAD,
    VELOCITY_UNIT_RAD_S,
    rad_s_to_units,
    units_to_rad_s,
)
from flightstack.drivers.arm.judge import FrozenServoJudge

CYCLE_S = 0.01  # links.arm.cycle_hz 100
MOTION_RAD = 0.05  # links.arm.frozen_motion_rad
ACCEL = (20.0, 20.0)  # the robot file's profile accelerations (rad/s^2)
LIMIT = 5.5  # links.arm.velocity_limit_rad_s


class Servo:
    """A servo in velocity mode: the goal in register units, slewed at its own acceleration
    (not necessarily the nominal one), integrated; the reading is whole encoder ticks of the
    position one cycle ago (the status packet answers the previous write)."""

    def __init__(self, accel_rad_s2: float, start_rad: float = 0.3):
        self.a = accel_rad_s2
        self.v = 0.0
        self.p = start_rad
        self.goal = 0.0
        self.prev_p = start_rad

    def write(self, v: float) -> None:
        self.goal = units_to_rad_s(rad_s_to_units(max(-LIMIT, min(LIMIT, v))))

    def step(self, dt: float) -> None:
        self.prev_p = self.p
        n = 20
        for _ in range(n):
            dv = self.goal - self.v
            self.v += math.copysign(min(abs(dv), self.a * dt / n), dv)
            self.p += self.v * dt / n

    def read(self) -> float:
        return math.floor(self.prev_p / POSITION_UNIT_RAD) * POSITION_UNIT_RAD


def commands(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    t = np.arange(n) * CYCLE_S
    if kind == "rest":
        return np.zeros(n)
    if kind == "one unit":  # the slowest a servo turns: a tick every 64 ms
        return np.where((t // 2.0) % 2 == 0, 1.0, -1.0) * VELOCITY_UNIT_RAD_S
    if kind == "steady unit":
        return np.full(n, VELOCITY_UNIT_RAD_S)
    if kind == "below a unit":  # rounded to zero by the register: it does not turn
        return np.full(n, 0.4 * VELOCITY_UNIT_RAD_S)
    if kind == "full-speed steps":
        return np.where((t // 0.7) % 3 == 0, LIMIT, np.where((t // 0.7) % 3 == 1, -LIMIT, 0.0))
    if kind == "joint law":  # v_n + K_P e on a smooth reference, with the P term's jitter
        return 0.5 * np.sin(2 * np.pi * 0.3 * t) + 0.02 * rng.standard_normal(n)
    raise ValueError(kind)


KINDS = ["rest", "one unit", "steady unit", "below a unit", "full-speed steps", "joint law"]


def fly(cmd: np.ndarray, accel: float, freeze_at: int | None = None):
    """Runs one servo and the judge for len(cmd) cycles; returns the cycle it was judged
    frozen at (or None) and the servo's true motion since the freeze then."""
    judge = FrozenServoJudge(1, MOTION_RAD, ACCEL[:1], LIMIT)
    servo = Servo(accel)
    frozen_reading = None
    p_freeze = None
    for k, v in enumerate(cmd):
        t = k * CYCLE_S
        judge.command(t, [v])  # a cycle: write, then read (the task's order)
        servo.write(v)
        reading = servo.read()
        if freeze_at is not None and k >= freeze_at:
            if frozen_reading is None:
                frozen_reading, p_freeze = reading, servo.prev_p
            reading = frozen_reading
        if judge.reading(t, [reading])[0]:
            return k, abs(servo.prev_p - p_freeze) if p_freeze is not None else None
        servo.step(CYCLE_S)
    return None, None


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("accel", [12.0, 20.0, 40.0])  # the real servo's own acceleration
def test_a_servo_that_turns_as_told_never_reads_frozen(kind, accel):
    cmd = commands(kind, 3000, np.random.default_rng(1))
    k, _ = fly(cmd, accel)
    assert k is None


@pytest.mark.parametrize("kind", ["steady unit", "joint law"])
@pytest.mark.parametrize("freeze_at", [350, 777, 1234])
def test_a_frozen_reading_is_judged_once_the_commands_turned_it_by_motion_rad(kind, freeze_at):
    cmd = commands(kind, 3000, np.random.default_rng(2))
    k, moved = fly(cmd, 20.0, freeze_at)
    assert k is not None and k > freeze_at
    # by then the servo truly turned by about motion_rad (the commands' integral), not more
    # than the commands in two more cycles
    v_max = np.abs(cmd).max()
    assert MOTION_RAD - 2 * POSITION_UNIT_RAD <= moved <= MOTION_RAD + v_max * 2 * CYCLE_S


def test_full_speed_reversals_are_judged_once_both_profiles_agree():
    # commands reversing at full speed faster than the slowest profile follows: the judge
    # waits until the slowest acceleration it allows (half the robot file's) has turned too,
    # at most two of the slow profile's full-speed turns (2 LIMIT / a_lo = 1.1 s) later
    cmd = commands("full-speed steps", 3000, np.random.default_rng(2))
    k, _moved = fly(cmd, 20.0, 350)
    assert k is not None and (k - 350) * CYCLE_S <= 2 * LIMIT / (0.5 * ACCEL[0])


def test_a_frozen_reading_at_rest_is_not_a_fault_until_the_servo_is_told_to_move():
    n = 600
    cmd = np.zeros(n)
    cmd[400:] = 0.2  # told to move at 4 s
    k, _ = fly(cmd, 20.0, freeze_at=100)
    # 0.05 rad at 0.2 rad/s: 0.25 s after the command (plus the slew, 10 ms)
    assert k is not None and 400 + 24 <= k <= 400 + 28


def test_a_reading_that_moves_again_clears_the_verdict():
    judge = FrozenServoJudge(2, MOTION_RAD, ACCEL, LIMIT)
    t = 0.0
    judge.reading(t, [0.1, 0.2])
    for _ in range(50):  # 0.5 s at 1 rad/s on servo 2, its reading stuck
        t += CYCLE_S
        judge.command(t, [0.0, 1.0])
        verdict = judge.reading(t, [0.1, 0.2])
    assert verdict == [False, True] and judge.judged == 1
    assert judge.reading(t + CYCLE_S, [0.1, 0.2 + POSITION_UNIT_RAD]) == [False, False]
    assert judge.expected_rad[1] == 0.0


def test_nan_commands_are_zero_and_bad_limits_are_refused():
    judge = FrozenServoJudge(1, MOTION_RAD, ACCEL[:1], LIMIT)
    for k in range(200):
        judge.command(k * CYCLE_S, [math.nan])
        assert judge.reading(k * CYCLE_S, [0.0]) == [False]
    with pytest.raises(ValueError):
        FrozenServoJudge(1, 0.0, ACCEL[:1], LIMIT)
    with pytest.raises(ValueError):
        FrozenServoJudge(2, MOTION_RAD, ACCEL[:1], LIMIT)
