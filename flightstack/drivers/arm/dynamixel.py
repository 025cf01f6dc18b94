"""The arm's two servos (MX-64 (2.0) joint 1, MX-28 (2.0) joint 2) through ``dynamixel-sdk``.

Per cycle: one ``GroupSyncWrite`` of goal velocities (address 104, 4 bytes each) and one
``GroupSyncRead`` of present velocity + position (128..135, contiguous); every
``health_period_s`` one servo (round robin) is asked for its hardware error status (70) and
its input voltage + temperature (144..146). Velocities here are *motor* velocities in rad/s
(the belt's ``J_AM`` is the caller's business); positions are multi-turn, in rad.

Latency timer: the SDK waits for a status packet for ``2 × LATENCY_TIMER + 2`` ms plus the
transfer time, where ``LATENCY_TIMER`` is a *module-level* constant of
``dynamixel_sdk.port_handler`` (16 ms by default, matching an FTDI adapter's default latency
timer). A pty has no such latency and the robot's FTDI adapter is set to 1 ms (like the tk3
link), so the driver lowers the constant to ``latency_timer_ms`` (1 ms by default): a servo
that does not answer then costs ~4 ms instead of ~34 ms. Since the constant is module-wide,
every PortHandler of the process shares it.

Waiting. The SDK polls the port in a loop until a status packet is complete, on a serial
port opened with ``timeout=0``: a core spins (holding Python's GIL) for as long as the
servos take to answer. The driver's port (:class:`BlockingPort`) gives the pyserial port a
read timeout equal to that packet timeout instead, so each of the SDK's reads sleeps in the
kernel until the bytes it asks for are there (the SDK asks for no more than the packet's
length): the same packets, no spinning, and another thread runs meanwhile.
``DynamixelArm.blocked_s`` counts the time spent waiting so.
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass

import dynamixel_sdk as dxl
import dynamixel_sdk.port_handler as dxl_port

ADDR_OPERATING_MODE = 11
ADDR_TORQUE_ENABLE = 64
ADDR_HARDWARE_ERROR = 70
ADDR_GOAL_VELOCITY = 104
ADDR_PRESENT_VELOCITY = 128  # + present position at 132: one contiguous 8-byte read
ADDR_PRESENT_VOLTAGE = 144  # + temperature at 146: one 3-byte read
VELOCITY_MODE = 1
VELOCITY_UNIT_RAD_S = 0.229 * 2.0 * math.pi / 60.0  # 0.229 rev/min
POSITION_UNIT_RAD = 2.0 * math.pi / 4096.0
MX64_2, MX28_2 = 311, 30


class ArmError(Exception):
    """Base of the arm driver's errors."""


class ArmNotResponding(ArmError):
    """A servo did not answer (ping, or a setup write)."""


class ArmModelMismatch(ArmError):
    """A servo answered with an unexpected model number."""


@dataclass(frozen=True)
class ArmConfig:
    path: str
    baud: int = 1_000_000
    servo_ids: tuple[int, ...] = (1, 2)
    model_numbers: tuple[int, ...] = (MX64_2, MX28_2)
    velocity_limit_rad_s: float = 6.0  # commands are clamped to this
    latency_timer_ms: float = 1.0
    health_period_s: float = 0.5


@dataclass(slots=True)
class ArmReading:
    position_rad: tuple[float, ...]  # motor positions, multi-turn
    velocity_rad_s: tuple[float, ...]  # motor velocities


@dataclass(slots=True)
class ServoHealth:
    servo_id: int
    hardware_error: int  # bits of address 70 (0 = healthy)
    voltage_v: float
    temperature_c: float


def rad_s_to_units(v_rad_s: float) -> int:
    return round(v_rad_s / VELOCITY_UNIT_RAD_S)


def units_to_rad_s(units: int) -> float:
    return units * VELOCITY_UNIT_RAD_S


def _signed32(x: int) -> int:
    return x - (1 << 32) if x & 0x80000000 else x


class BlockingPort(dxl.PortHandler):
    """The SDK's port handler, whose reads wait in the kernel (up to the serial port's
    timeout) instead of returning at once; counts the time spent waiting."""

    blocked_s = 0.0

    def readPort(self, length):  # the SDK's name
        t0 = time.perf_counter()
        data = self.ser.read(length)
        self.blocked_s += time.perf_counter() - t0
        return data


class StatusPackets(dxl.Protocol2PacketHandler):
    """The SDK's Protocol 2.0 handler, handing on a received status packet without its CRC.

    The SDK reads a status packet's parameters by slicing the whole packet, CRC included: a
    packet with fewer parameters than asked for would give its CRC bytes as data (a hardware
    error status, a model number) or be indexed past its end. Without the CRC it gives
    fewer bytes, which the driver counts as a failed read.
    """

    def rxPacket(self, port, fast_option):  # the SDK's name
        rxpacket, result = super().rxPacket(port, fast_option)
        if result == dxl.COMM_SUCCESS and not fast_option:
            del rxpacket[-2:]
        return rxpacket, result


class DynamixelArm:
    def __init__(self, config: ArmConfig) -> None:
        if len(config.servo_ids) != len(config.model_numbers):
            raise ValueError("ArmConfig: servo_ids and model_numbers differ in length")
        self.config = config
        self._port: dxl.PortHandler | None = None
        self._packet = StatusPackets()
        self._sync_write: dxl.GroupSyncWrite | None = None
        self._sync_read: dxl.GroupSyncRead | None = None
        self._next_health_s = -math.inf
        self._health_index = 0
        self.cycles = 0
        self.write_failures = 0
        self.read_failures = 0  # sync reads that timed out or were corrupt
        self.health_failures = 0
        self.last_comm_result = dxl.COMM_SUCCESS
        # the SDK's own packet timeout for a sync read of every servo (see open())
        self._answer_timeout_s = 2 * config.latency_timer_ms * 1e-3 + 0.002

    # --- setup ---------------------------------------------------------------------------

    def open(self) -> None:
        cfg = self.config
        dxl_port.LATENCY_TIMER = cfg.latency_timer_ms
        port = BlockingPort(cfg.path)
        try:
            opened = port.openPort() and port.setBaudRate(cfg.baud)
            if opened:  # setBaudRate made the serial port anew, with timeout=0
                port.ser.timeout = self._answer_timeout_s
        except Exception as e:  # pyserial raises SerialException, a subclass of OSError
            raise ArmNotResponding(f"cannot open the arm bus {cfg.path}: {e}") from e
        if not opened:
            raise ArmNotResponding(f"cannot open the arm bus {cfg.path} at {cfg.baud} baud")
        self._port = port
        try:
            for servo_id, model in zip(cfg.servo_ids, cfg.model_numbers, strict=True):
                self._check_model(servo_id, model)
                self._write1(servo_id, ADDR_TORQUE_ENABLE, 0)  # EEPROM writes need torque off
                self._write1(servo_id, ADDR_OPERATING_MODE, VELOCITY_MODE)
                self._write1(servo_id, ADDR_TORQUE_ENABLE, 1)
        except ArmError:
            port.closePort()
            self._port = None
            raise
        self._sync_write = dxl.GroupSyncWrite(port, self._packet, ADDR_GOAL_VELOCITY, 4)
        self._sync_read = dxl.GroupSyncRead(port, self._packet, ADDR_PRESENT_VELOCITY, 8)
        for servo_id in cfg.servo_ids:
            self._sync_write.addParam(servo_id, bytes(4))
            self._sync_read.addParam(servo_id)

    PING_ATTEMPTS = 3  # a ping lost at start-up (a servo still booting, a loaded host) is retried

    def _check_model(self, servo_id: int, expected: int) -> None:
        for _ in range(self.PING_ATTEMPTS):
            try:
                model, result, _ = self._packet.ping(self._port, servo_id)
            except IndexError:  # an answer without its model number (see StatusPackets)
                model, result = 0, dxl.COMM_RX_CORRUPT
            if result == dxl.COMM_SUCCESS:
                break
        if result != dxl.COMM_SUCCESS:
            raise ArmNotResponding(
                f"servo {servo_id} on {self.config.path}: {self._packet.getTxRxResult(result)}"
            )
        if model != expected:
            raise ArmModelMismatch(f"servo {servo_id} is model {model}, expected {expected}")

    def _write1(self, servo_id: int, addr: int, value: int) -> None:
        result, error = self._packet.write1ByteTxRx(self._port, servo_id, addr, value)
        if result != dxl.COMM_SUCCESS or error & 0x7F:
            why = (
                self._packet.getTxRxResult(result)
                if result != dxl.COMM_SUCCESS
                else self._packet.getRxPacketError(error)
            )
            raise ArmNotResponding(f"servo {servo_id}: write of {value} at {addr}: {why}")

    # --- per cycle -------------------------------------------------------------------------

    def write_velocities(self, v_motor_rad_s: tuple[float, ...] | list[float]) -> bool:
        """Goal velocities (rad/s, one per servo), clamped to ``velocity_limit_rad_s``."""
        lim = self.config.velocity_limit_rad_s
        sw = self._sync_write
        for servo_id, v in zip(self.config.servo_ids, v_motor_rad_s, strict=True):
            v = 0.0 if math.isnan(v) else max(-lim, min(lim, v))
            sw.changeParam(servo_id, struct.pack("<i", rad_s_to_units(v)))
        result = sw.txPacket()
        self.last_comm_result = result
        if result != dxl.COMM_SUCCESS:
            self.write_failures += 1
            return False
        return True

    def read_state(self) -> ArmReading | None:
        """Present positions and velocities of every servo, or None (counted) on failure."""
        sr = self._sync_read
        result = sr.txRxPacket()  # waits in the kernel (BlockingPort), does not spin
        self.last_comm_result = result
        self.cycles += 1
        if result != dxl.COMM_SUCCESS:
            self.read_failures += 1
            return None
        pos, vel = [], []
        for servo_id in self.config.servo_ids:
            if not sr.isAvailable(servo_id, ADDR_PRESENT_VELOCITY, 8):
                self.read_failures += 1
                return None
            try:  # the SDK indexes the answer without checking its length
                v = sr.getData(servo_id, ADDR_PRESENT_VELOCITY, 4)
                p = sr.getData(servo_id, ADDR_PRESENT_VELOCITY + 4, 4)
            except IndexError:  # a status packet shorter than the 8 bytes asked for
                self.read_failures += 1
                return None
            vel.append(units_to_rad_s(_signed32(v)))
            pos.append(_signed32(p))
        return ArmReading(tuple(p * POSITION_UNIT_RAD for p in pos), tuple(vel))

    def poll_health(self, now_s: float) -> ServoHealth | None:
        """Every ``health_period_s``, one servo's error status, voltage and temperature."""
        if now_s < self._next_health_s:
            return None
        self._next_health_s = now_s + self.config.health_period_s
        ids = self.config.servo_ids
        servo_id = ids[self._health_index]
        self._health_index = (self._health_index + 1) % len(ids)
        return self.read_health(servo_id)

    def read_health(self, servo_id: int) -> ServoHealth | None:
        err, result, _ = self._packet.readTxRx(self._port, servo_id, ADDR_HARDWARE_ERROR, 1)
        if result != dxl.COMM_SUCCESS or len(err) != 1:
            self.health_failures += 1
            return None
        data, result, _ = self._packet.readTxRx(self._port, servo_id, ADDR_PRESENT_VOLTAGE, 3)
        if result != dxl.COMM_SUCCESS or len(data) != 3:
            self.health_failures += 1
            return None
        return ServoHealth(servo_id, err[0], (data[0] | data[1] << 8) / 10.0, float(data[2]))

    # --- shutdown --------------------------------------------------------------------------

    def stop(self) -> bool:
        """Zero velocity on every servo (torque stays on: the arm holds against gravity)."""
        return self.write_velocities([0.0] * len(self.config.servo_ids))

    def close(self, torque_off: bool = False) -> None:
        if self._port is None:
            return
        self.stop()
        if torque_off:
            for servo_id in self.config.servo_ids:
                self._packet.write1ByteTxRx(self._port, servo_id, ADDR_TORQUE_ENABLE, 0)
        self._port.closePort()
        self._port = None

    @property
    def blocked_s(self) -> float:
        """Seconds spent waiting for the servos' answers since the bus was opened."""
        return self._port.blocked_s if self._port is not None else 0.0

    def counters(self) -> dict[str, int]:
        return {
            "cycles": self.cycles,
            "write_failures": self.write_failures,
            "read_failures": self.read_failures,
            "health_failures": self.health_failures,
        }
