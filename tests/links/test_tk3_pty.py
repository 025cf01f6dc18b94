"""The tk3 host link against the board emulator over a real pseudo-terminal (pyserial)."""

from __future__ import annotations

import itertools
import time

import pytest

from firmware_sim.devices.ports import PtyPort
from firmware_sim.devices.tk3_board import Tk3Board, Tk3BoardConfig
from flightstack.drivers.tk3 import protocol as tk3
from flightstack.drivers.tk3.link import Tk3Link, Tk3LinkConfig
from flightstack.drivers.tk3.sequencer import Phase, SequencerConfig

IMU_HZ, MOTOR_HZ = 500.0, 100.0


def make_link(path: str, **seq_kw) -> Tk3Link:
    seq = SequencerConfig(
        n_motors=6,
        imu_rate_hz=IMU_HZ,
        motor_rate_hz=MOTOR_HZ,
        ramp_up_s=0.3,
        # real-time threads on a shared machine: rates are judged loosely here (the 80 % rule
        # is tested on simulated time in test_tk3_sequencer_clock.py)
        min_rate_ratio=0.5,
        **seq_kw,
    )
    link = Tk3Link(
        Tk3LinkConfig(path=path, imu_rate_hz=IMU_HZ, motor_rate_hz=MOTOR_HZ, sequencer=seq)
    )
    link.open(time.monotonic())
    return link


def run(link: Tk3Link, duration_s: float, desired_hz: list[float] | None, until=None):
    """Real-time loop at ~1 kHz: poll, command, tick. Returns the batches' IMU and motors."""
    imu, motors = [], []
    t_end = time.monotonic() + duration_s
    while (now := time.monotonic()) < t_end:
        batch = link.poll(now)
        imu += batch.imu
        motors += batch.motors
        if desired_hz is not None:
            link.set_desired(desired_hz, now)
        link.tick(now)
        if until is not None and until():
            break
        time.sleep(0.0005)
    return imu, motors


@pytest.fixture
def board_link(serve):
    board = Tk3Board(Tk3BoardConfig(start_delay_s=0.05))
    server, port = serve(board)
    link = make_link(port.path)
    yield board, server, link
    link.close()


def test_identification_over_pty(board_link) -> None:
    _, _, link = board_link
    assert link.identify(timeout_s=2.0) == ("flymu", 1.8)


def test_stream_periods_are_honoured(board_link) -> None:
    board, server, link = board_link
    with server.lock:
        board.set_imu((0.0, 0.0, 9.81), (0.01, 0.0, 0.0))
    run(link, 0.2, None)  # streams configured at open; let them settle
    imu, motors = run(link, 0.5, None)
    assert board.stream_period_us("I") == 2000 and board.stream_period_us("M") == 10000
    # real time on a shared machine: the emulator thread may miss ticks (it never bursts)
    assert 0.6 * 250 <= len(imu) <= 1.05 * 250
    assert 0.6 * 300 <= len(motors) <= 1.05 * 300  # 6 motors at 100 Hz
    assert imu[-1].acc_mps2 == (0.0, 0.0, 9.81)
    stamps = [s.t_s for s in imu]
    assert all(b > a for a, b in itertools.pairwise(stamps))  # monotonic stamps
    assert link.parser.dropped == 0


def test_frames_read_together_after_a_stall_keep_distinct_stamps() -> None:
    """Both sides stalled: two IMU frames wait in the pty and come in one read. Each is
    stamped no later than it can have arrived, so the stamps stay one period apart (they
    were both the read's time, and the estimator dropped the second as out of order)."""
    port = PtyPort()
    link = Tk3Link(Tk3LinkConfig(path=port.slave_path, imu_rate_hz=IMU_HZ, motor_rate_hz=0.0))
    link.open(0.0)
    period = 1.0 / IMU_HZ

    def imu_frame(seq: int) -> bytes:
        return tk3.frame(b"I" + bytes([seq]) + bytes(12))

    def poll_at(now_s: float) -> list[float]:
        time.sleep(0.01)  # the bytes are through the pty
        return [s.t_s for s in link.poll(now_s).imu]

    stamps = []
    try:
        for seq in range(4):  # on time
            port.write(imu_frame(seq))
            stamps += poll_at(1.0 + seq * period)
        port.write(imu_frame(4) + imu_frame(5))  # sent late, read together
        late = poll_at(1.0 + 3 * period + 0.02)
        port.write(imu_frame(6))
        stamps += late + poll_at(1.0 + 3 * period + 0.02 + period)
    finally:
        link.close()
        port.close()
    assert len(late) == 2 and len(stamps) == 7
    assert late[1] - late[0] == pytest.approx(period, abs=1e-9)
    assert all(b > a for a, b in itertools.pairwise(stamps))


def test_start_sequence_ramp_and_command_watchdog(board_link) -> None:
    board, _server, link = board_link
    run(link, 0.3, None)  # the IMU must be present (and at rate) before a start
    link.start(time.monotonic())
    run(link, 3.0, [80.0] * 6, until=lambda: link.sequencer.phase == Phase.RUNNING)
    assert link.sequencer.phase == Phase.RUNNING, link.sequencer.failure
    assert all(link.spinning)
    run(link, 0.05, [80.0] * 6)
    assert board.target_velocity_hz == pytest.approx([80.0] * 6, rel=1e-3)
    # the desired command goes stale: the link ramps down, then stops the motors
    run(link, 2.5, None, until=lambda: link.sequencer.phase == Phase.IDLE)
    assert link.sequencer.phase == Phase.IDLE, link.sequencer.failure
    assert link.sequencer.failure == "command timeout"
    time.sleep(0.02)
    assert board.target_velocity_hz == [0.0] * 6


def test_board_watchdog_when_the_host_goes_silent(board_link) -> None:
    board, _server, link = board_link
    run(link, 0.3, None)  # the IMU must be present (and at rate) before a start
    link.start(time.monotonic())
    run(link, 3.0, [60.0] * 6, until=lambda: link.sequencer.phase == Phase.RUNNING)
    assert link.sequencer.phase == Phase.RUNNING, link.sequencer.failure
    time.sleep(0.6)  # the host stops sending anything
    assert board.target_velocity_hz == [board.config.min_velocity_hz] * 6
    time.sleep(0.5)
    assert board.target_velocity_hz == [0.0] * 6 and board.watchdog_stop_events == 6
