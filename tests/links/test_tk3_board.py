"""The tk3 board emulator as a protocol machine, on simulated time (no I/O)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_sim.devices.tk3_board import SPINNING, STARTING, Tk3Board, Tk3BoardConfig
from flightstack.drivers.tk3 import protocol as tk3


def run(board: Tk3Board, t0_s: float, t1_s: float, dt_s: float = 0.001) -> list[bytes]:
    """Poll the board every ``dt_s`` over [t0, t1); returns the parsed bodies."""
    parser = tk3.Tk3Parser()
    out: list[bytes] = []
    k = 0
    while t0_s + k * dt_s < t1_s - 1e-12:
        out += parser.feed(board.poll(t0_s + k * dt_s))
        k += 1
    assert parser.dropped == 0
    return out


def test_identification_answer() -> None:
    board = Tk3Board(Tk3BoardConfig(version="flymu1.8"))
    reply = tk3.Tk3Parser().feed(board.feed(tk3.encode_identify(), 0.0))
    assert reply == [b"?flymu1.8"]


def test_stream_periods_are_honoured_and_the_imu_closes_each_tick() -> None:
    board = Tk3Board()
    cmds = (
        tk3.encode_period("i", 1000)
        + tk3.encode_period("m", 2000)
        + tk3.encode_period("b", 100_000)
        + tk3.encode_period("c", 10_000)
    )
    assert board.feed(cmds, 0.0) == b""
    bodies = run(board, 0.0, 1.0)
    kinds = [chr(b[0]) for b in bodies]
    assert kinds.count("I") == 1000
    assert kinds.count("M") == 6 * 500
    assert kinds.count("B") == 10
    assert kinds.count("C") == 100
    # within a tick the IMU sample comes last
    assert kinds[:9] == ["C", "B", "M", "M", "M", "M", "M", "M", "I"]
    imu_seqs = [b[1] for b in bodies if b[0] == 0x49]
    assert imu_seqs[:3] == [0, 1, 2] and imu_seqs[256] == 0  # 8-bit wrap
    board.feed(tk3.encode_period("i", 0), 1.0)
    assert not any(b[0] == 0x49 for b in run(board, 1.0, 1.1))


def test_sensor_values_are_encoded_in_protocol_units() -> None:
    board = Tk3Board()
    board.feed(tk3.encode_period("i", 1000) + tk3.encode_period("b", 1000), 0.0)
    board.set_imu((0.5, -1.25, 9.81), (0.1, -0.2, 0.3))
    board.set_battery(15.2)
    bodies = run(board, 0.0, 0.001)
    imu = tk3.decode_imu(next(b for b in bodies if b[0] == 0x49), 0.0)
    assert imu.acc_mps2 == (0.5, -1.25, 9.81) and imu.gyro_rad_s == (0.1, -0.2, 0.3)
    assert tk3.decode_battery(next(b for b in bodies if b[0] == 0x42), 0.0).voltage_v == 15.2


def _motor_status(board: Tk3Board, now_s: float) -> dict[int, int]:
    bodies = tk3.Tk3Parser().feed(board.poll(now_s))
    return {b[2] & 0x0F: b[2] & 0xF0 for b in bodies if b[0] == 0x4D}


def test_start_sequence_reports_starting_then_spinning() -> None:
    cfg = Tk3BoardConfig(start_delay_s=0.2)
    board = Tk3Board(cfg)
    board.feed(tk3.encode_period("m", 1000) + tk3.encode_start(2), 0.0)
    assert _motor_status(board, 0.01) == {1: 0, 2: STARTING, 3: 0, 4: 0, 5: 0, 6: 0}
    assert _motor_status(board, 0.21)[2] == SPINNING
    assert board.target_velocity_hz[1] == cfg.min_velocity_hz  # spinning, no w yet: slowest
    board.feed(tk3.encode_velocity([0.0, -80.0]), 0.22)
    board.poll(0.22)
    assert board.target_velocity_hz[:3] == [0.0, -80.0, 0.0]  # not-started motors ignore w
    board.feed(tk3.encode_stop(2), 0.3)
    assert _motor_status(board, 0.3)[2] == 0 and board.target_velocity_hz[1] == 0.0


def test_velocity_targets_are_clamped_to_the_firmware_range() -> None:
    cfg = Tk3BoardConfig(start_delay_s=0.0, min_velocity_hz=20.0, max_velocity_hz=150.0)
    board = Tk3Board(cfg)
    board.feed(tk3.encode_start(1) + tk3.encode_start(2) + tk3.encode_start(3), 0.0)
    board.poll(0.0)
    board.feed(tk3.encode_velocity([500.0, 5.0, 90.0]), 0.001)
    board.poll(0.001)
    assert board.target_velocity_hz[:3] == pytest.approx([150.0, 20.0, 90.0], rel=2e-4)


def test_watchdog_drops_to_slowest_speed_then_stops() -> None:
    cfg = Tk3BoardConfig(start_delay_s=0.0, watchdog_s=0.5, watchdog_stop_s=1.0)
    board = Tk3Board(cfg)
    board.feed(tk3.encode_start(1), 0.0)
    board.poll(0.0)
    board.feed(tk3.encode_velocity([100.0]), 0.01)
    board.poll(0.4)
    assert board.target_velocity_hz[0] == 100.0
    board.poll(0.52)
    assert board.target_velocity_hz[0] == cfg.min_velocity_hz and board.watchdog_slow_events == 1
    board.poll(1.02)
    assert board.target_velocity_hz[0] == 0.0 and board.motor_flags(0) == 0
    assert board.watchdog_stop_events == 1


def test_emergency_on_over_current_until_stopped() -> None:
    board = Tk3Board(Tk3BoardConfig(start_delay_s=0.0, max_current_a=20.0))
    board.feed(tk3.encode_period("m", 1000) + tk3.encode_start(4), 0.0)
    board.poll(0.0)
    board.set_motor_measurement(3, 90.0, 25.0)
    status = _motor_status(board, 0.001)
    assert status[4] == 0x80 and board.target_velocity_hz[3] == 0.0
    board.feed(tk3.encode_start(4), 0.002)  # refused while the flag is up
    assert board.motor_flags(3) == 0x80
    board.feed(tk3.encode_stop(4), 0.003)
    assert board.motor_flags(3) == 0


def test_motor_measurement_round_trip() -> None:
    board = Tk3Board(Tk3BoardConfig(start_delay_s=0.0))
    board.feed(tk3.encode_period("m", 1000) + tk3.encode_start(1), 0.0)
    board.poll(0.0)
    board.set_motor_measurement(0, -95.0, 3.2, throttle=0.5)
    bodies = tk3.Tk3Parser().feed(board.poll(0.001))
    m = tk3.decode_motor(bodies[0], 0.0)
    assert m.spinning and m.velocity_hz == pytest.approx(-95.0, rel=2e-4)
    assert abs(m.current_a - 3.2) < 1e-9 and abs(m.throttle - 0.5) < 1e-3


@given(st.binary(max_size=400))
def test_board_survives_any_input(garbage: bytes) -> None:
    board = Tk3Board()
    board.feed(garbage, 0.0)
    reply = board.feed(tk3.encode_identify(), 0.0)  # and answers the next good command
    assert reply == b"^?flymu1.8$"


def test_board_rejects_malformed_commands() -> None:
    board = Tk3Board()
    board.feed(b"^i\x00\x01$" + b"^w\x01$" + b"^Z$", 0.0)
    assert board.rx_rejected == 3 and board.stream_period_us("I") == 0
