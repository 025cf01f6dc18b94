"""The propeller command's slew limit against the simulator's motors and their current.

The motors are the plant's (:class:`firmware_sim.plant.motors.PropellerMotors`: the speed
loop's first-order response and the current it draws, acceleration included), without
noise, at 1 kHz; the tk3 board cuts a motor above ``max_current_a`` (30 A).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from firmware_sim.config import load_robot
from firmware_sim.devices.tk3_board import Tk3BoardConfig
from firmware_sim.plant.motors import PropellerMotors
from flightstack.config.robot import load_robot as load_robot_config
from flightstack.control.motor_slew import MotorSlew
from flightstack.model.robot_model import build_model

ROOT = Path(__file__).resolve().parents[2]
ROBOT = ROOT / "config/robot/othex.yaml"
LIMIT_A = Tk3BoardConfig().max_current_a
BATTERY_LOW_V = 14.0  # mission.failsafe.battery_low_v: the lowest voltage flown
ACCEL = 400.0  # config/stack.yaml control.safety.motor_accel_max_hz_s


def motors(time_constant_scale: float = 1.0):
    robot = load_robot(ROBOT)
    pert = SimpleNamespace(thrust_coeff_scale=[1.0] * 6, drag_coeff_scale=1.0,
                           motor_time_constant_scale=time_constant_scale)  # fmt: skip
    noise = SimpleNamespace(speed_noise_hz=0.0, current_noise_a=0.0)
    m = PropellerMotors(robot, pert, 0.001, np.zeros(6), np.random.default_rng(0), noise)
    return m, np.array([r.spin for r in robot.rotors], dtype=float)


def fly(commands, slew: MotorSlew | None, scale: float = 1.0) -> float:
    """Runs the motors from ``commands[0]`` (steady) through ``commands``, a list of
    (t_s, unsigned speeds), at 1 kHz; the largest current drawn (A)."""
    m, spin = motors(scale)
    m.set_speeds_now(spin * np.asarray(commands[0][1]))
    if slew is not None:
        slew.limit(0.0, list(commands[0][1]))
    peak, k_cmd = 0.0, 0
    t_end = commands[-1][0] + 0.3
    for k in range(round(t_end * 1000)):
        t = k * 0.001
        while k_cmd < len(commands) and commands[k_cmd][0] <= t + 1e-9:
            w = list(commands[k_cmd][1])
            if slew is not None:
                w, _ = slew.limit(commands[k_cmd][0], w)
            m.command(spin * np.asarray(w))
            k_cmd += 1
        m.step()
        peak = max(peak, float(m.currents_a(BATTERY_LOW_V).max()))
    return peak


def slew():
    return MotorSlew(6, build_model(load_robot_config(ROBOT)).motor_time_constant_s, ACCEL)


HIGH, LOW = [27.0, 24.0, 16.0, 35.0, 73.0, 74.0], [75.0, 75.0, 75.0, 70.0, 15.0, 15.0]


def test_a_flip_of_the_speeds_over_currents_a_motor_unless_slew_limited():
    # what the controller commanded in the overrun flight (tests/sitl/test_realtime_overrun:
    # the loop ran once in 35 ms) the cycle before the board cut motors 5 and 6
    step = [(0.0, HIGH), (0.01, LOW)]
    assert fly(step, None) > LIMIT_A
    assert fly(step, slew()) < LIMIT_A
    # the same flip every 35 ms (a loop that runs once in 35 ms and thrashes), and with the
    # motors 20 % faster than the robot file's time constant says
    thrash = [(0.035 * k, HIGH if k % 2 == 0 else LOW) for k in range(12)]
    assert fly(thrash, None) > LIMIT_A
    assert fly(thrash, slew()) < LIMIT_A
    assert fly(thrash, slew(), scale=0.8) < LIMIT_A


def test_commands_within_the_band_pass_bit_for_bit():
    s = slew()
    rng = np.random.default_rng(1)
    w = np.full(6, 45.0)
    for k in range(2000):  # 4 s at 500 Hz, a few rev/s of wander: far inside the band
        w = np.clip(w + rng.normal(0.0, 0.3, 6), 15.0, 75.0)
        cmd = w.tolist()
        out, held = s.limit(k * 0.002, cmd)
        assert out == cmd and not held
    assert s.limited == 0


def test_the_model_follows_the_commands_over_a_stall():
    s = slew()
    s.limit(0.0, [40.0] * 6)
    out, held = s.limit(0.002, [75.0] * 6)
    assert held and out[0] == pytest.approx(40.0 + ACCEL * s.tau_s)
    # 0.2 s without a command (five time constants): the motors reached the last one
    out, held = s.limit(0.202, [75.0] * 6)
    assert held and out[0] == pytest.approx(40.0 + 16.0 * (1 - np.exp(-5.0)) + 16.0)
    s.reset()
    out, held = s.limit(1.0, [15.0] * 6)  # after a reset, the first command passes
    assert out == [15.0] * 6 and not held
