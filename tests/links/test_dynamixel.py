"""The real ``dynamixel-sdk`` against the servo-bus emulator over a real pseudo-terminal."""

from __future__ import annotations

import os
import struct

import dynamixel_sdk as dxl
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_sim.devices import dynamixel_bus as bus_mod
from firmware_sim.devices.dynamixel_bus import DynamixelBus, ServoSpec, status_packet
from flightstack.drivers.arm.dynamixel import (
    ArmConfig,
    ArmModelMismatch,
    ArmNotResponding,
    DynamixelArm,
)

LATENCY_TIMER_MS = 4.0


@pytest.fixture
def arm_bus(serve):
    bus = DynamixelBus()
    server, port = serve(bus)
    # the emulator runs in a thread of this process, on a machine shared with other jobs:
    # a 4 ms latency timer (10 ms timeout) keeps a descheduled thread from failing the test
    arm = DynamixelArm(ArmConfig(path=port.path, latency_timer_ms=LATENCY_TIMER_MS))
    arm.open()
    yield arm, bus, server
    arm.close()


def test_crc_matches_the_sdk() -> None:
    sdk = dxl.PacketHandler(2.0)
    for packet in (b"\xff\xff\xfd\x00\x01\x03\x00\x01", bytes(range(40))):
        assert bus_mod.crc16(packet) == sdk.updateCRC(0, list(packet), len(packet))


def test_ping_both_models_and_velocity_mode_setup(arm_bus) -> None:
    _arm, bus, _ = arm_bus
    for servo_id, model in ((1, 311), (2, 30)):
        s = bus.servo(servo_id)
        assert s.spec.model_number == model
        assert s.torque_enabled and s.operating_mode == 1


def test_sync_write_velocities_and_sync_read_state(arm_bus) -> None:
    arm, bus, server = arm_bus
    assert arm.write_velocities([1.2, -0.7])
    assert arm.read_state() is not None  # a round trip: the broadcast write was handled
    with server.lock:
        assert bus.servo(1).goal_velocity_rad_s == pytest.approx(1.2, abs=0.013)
        assert bus.servo(2).goal_velocity_rad_s == pytest.approx(-0.7, abs=0.013)
        bus.servo(1).set_measurement(3.0, 1.19, 12.0, 40.0)
        bus.servo(2).set_measurement(-25.5, -0.69, 12.0, 40.0)  # multi-turn, negative
    reading = arm.read_state()
    assert reading is not None
    assert reading.position_rad == pytest.approx((3.0, -25.5), abs=2e-3)
    assert reading.velocity_rad_s == pytest.approx((1.19, -0.69), abs=0.013)
    assert arm.stop() and arm.read_state() is not None
    assert bus.servo(1).goal_velocity_rad_s == 0.0


def test_health_read_reports_error_status_voltage_temperature(arm_bus) -> None:
    arm, bus, server = arm_bus
    with server.lock:
        bus.servo(2).set_measurement(0.0, 0.0, 11.6, 52.0)
        bus.servo(2).set_hardware_error(0x20)  # overload: torque goes off
    health = arm.read_health(2)
    assert health is not None
    assert (health.hardware_error, health.voltage_v, health.temperature_c) == (0x20, 11.6, 52.0)
    assert not bus.servo(2).torque_enabled and bus.servo(2).goal_velocity_rad_s == 0.0
    assert arm.poll_health(0.0).servo_id == 1 and arm.poll_health(0.1) is None


def test_goal_velocity_refused_while_torque_off(arm_bus) -> None:
    arm, bus, _ = arm_bus
    sdk, port = arm._packet, arm._port
    sdk.write1ByteTxRx(port, 1, 64, 0)
    result, error = sdk.write4ByteTxRx(port, 1, 104, 50)
    assert result == dxl.COMM_SUCCESS and error == bus_mod.ERR_ACCESS
    assert bus.servo(1).refused_writes == 1
    result, error = sdk.write1ByteTxRx(port, 1, 11, 7)  # not an operating mode
    assert error == bus_mod.ERR_DATA_RANGE


def test_missing_servo_and_wrong_model_are_typed_errors(serve) -> None:
    _, port = serve(DynamixelBus((ServoSpec(1, 311, 435),)))
    with pytest.raises(ArmNotResponding):
        DynamixelArm(ArmConfig(path=port.path, latency_timer_ms=LATENCY_TIMER_MS)).open()
    _, port2 = serve(DynamixelBus((ServoSpec(1, 311, 435), ServoSpec(2, 1020, 380))))
    with pytest.raises(ArmModelMismatch):
        DynamixelArm(ArmConfig(path=port2.path, latency_timer_ms=LATENCY_TIMER_MS)).open()


def test_arm_cycle_cost_over_pty(arm_bus) -> None:
    import time

    arm, _, _ = arm_bus
    n = 100
    t0 = time.perf_counter()
    for _ in range(n):
        arm.write_velocities([0.5, 0.5])
        assert arm.read_state() is not None
    cycle_ms = (time.perf_counter() - t0) / n * 1e3
    assert cycle_ms < 5.0, f"{cycle_ms:.2f} ms per write + sync read"
    assert arm.read_failures == 0 and arm.write_failures == 0


@given(st.binary(max_size=200))
def test_bus_survives_garbage_and_answers_the_next_packet(garbage: bytes) -> None:
    bus = DynamixelBus()
    bus.feed(garbage, 0.0)
    ping = b"\xff\xff\xfd\x00\x01\x03\x00\x01"
    ping += struct.pack("<H", bus_mod.crc16(ping))
    reply = bus.feed(ping, 0.1)  # a partial packet from the garbage has timed out by then
    assert reply == status_packet(1, 0, struct.pack("<HB", 311, 45))


def test_bad_crc_is_answered_with_a_crc_error() -> None:
    bus = DynamixelBus()
    ping = b"\xff\xff\xfd\x00\x01\x03\x00\x01\x00\x00"
    assert bus.feed(ping, 0.0) == status_packet(1, bus_mod.ERR_CRC)
    assert bus.crc_errors == 1


def test_stuffing_round_trip() -> None:
    body = b"\x01\xff\xff\xfd\x02\xff\xff\xfd"
    assert bus_mod.unstuff(bus_mod.stuff(body)) == body
    assert b"\xff\xff\xfd\x00" not in bus_mod.stuff(b"\xff\xff\xfd\x00")


# ---- the bus on the driver's thread -----------------------------------------------------------


def test_the_bus_process_runs_cycles_without_holding_the_caller(serve) -> None:
    import time

    from flightstack.drivers.arm.process import ArmBusProcess

    bus = DynamixelBus()
    server, port = serve(bus)
    with server.lock:
        bus.servo(1).set_measurement(1.5, 0.3, 12.0, 40.0)
    proc = ArmBusProcess(ArmConfig(path=port.path, latency_timer_ms=LATENCY_TIMER_MS))
    try:
        assert proc.pid != os.getpid() and bus.servo(1).torque_enabled  # opened by the child
        t0 = time.perf_counter()
        proc.request([0.8, -0.4], t_s=1.0)
        handed_over_s = time.perf_counter() - t0
        cycle = None
        deadline = time.monotonic() + 5.0
        while cycle is None and time.monotonic() < deadline:
            cycle = proc.take()
            time.sleep(0.0005)
        assert cycle is not None and cycle.error == ""
        # the request returned before the servos answered: the cycle took longer than it
        assert handed_over_s < cycle.duration_s
        assert cycle.reading is not None
        assert cycle.reading.position_rad[0] == pytest.approx(1.5, abs=2e-3)
        # stamped on the monotonic clock both processes share
        assert cycle.t_request_s == 1.0 and t0 < cycle.t_sample_s < time.perf_counter()
        assert cycle.counters["cycles"] == 1 and proc.counters()["read_failures"] == 0
        with server.lock:
            assert bus.servo(1).goal_velocity_rad_s == pytest.approx(0.8, abs=0.013)
        assert proc.take() is None  # a cycle is taken once
        # requests sent while a cycle runs: the newest wins
        for k in range(5):
            proc.request([0.1 * k, 0.1], 2.0 + k)
        deadline = time.monotonic() + 5.0
        last = None
        while time.monotonic() < deadline:
            c = proc.take()
            last = c or last
            if last is not None and last.t_request_s == 6.0:
                break
            time.sleep(0.001)
        assert last is not None and last.t_request_s == 6.0
        with server.lock:
            assert bus.servo(1).goal_velocity_rad_s == pytest.approx(0.4, abs=0.013)
        assert proc.cycles <= 6
    finally:
        proc.stop()
    assert proc._proc.exitcode == 0
    with server.lock:  # the process stopped the servos as it closed the bus
        assert bus.servo(1).goal_velocity_rad_s == 0.0
    gone = proc.take()  # a process that ended says so, every time it is asked
    assert gone is not None and gone.reading is None and "stopped" in gone.error


def test_a_bus_process_that_cannot_open_the_bus_says_why(tmp_path) -> None:
    from flightstack.drivers.arm.process import ArmBusProcess, ArmProcessError

    with pytest.raises(ArmProcessError, match="no-such-port"):
        ArmBusProcess(ArmConfig(path=str(tmp_path / "no-such-port")))


def test_the_sdk_waits_in_the_kernel_not_in_a_spin(arm_bus) -> None:
    import time

    arm, _bus, _server = arm_bus
    cpu0, wall0, blocked0 = time.thread_time(), time.perf_counter(), arm.blocked_s
    for _ in range(20):
        assert arm.read_state() is not None
    cpu, wall = time.thread_time() - cpu0, time.perf_counter() - wall0
    assert arm.blocked_s > blocked0
    # the emulator answers from another thread: a spinning reader would burn its wall time
    assert cpu < 0.8 * wall, (cpu, wall)
