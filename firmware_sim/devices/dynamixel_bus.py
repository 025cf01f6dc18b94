"""The arm's servo bus: MX-64 (2.0) and MX-28 (2.0) speaking Dynamixel Protocol 2.0.

Packets (little-endian)::

    instruction: FF FF FD 00 | id | len_l len_h | inst   | params… | crc_l crc_h
    status:      FF FF FD 00 | id | len_l len_h | 0x55 err | params… | crc_l crc_h

``len`` counts the bytes after itself (instruction or 0x55+error, parameters, CRC). The CRC is
CRC-16 (polynomial 0x8005, initial value 0, not reflected) over everything before it, computed
on the *stuffed* packet; stuffing inserts ``FD`` after every ``FF FF FD`` in the body so that
the header never appears inside a packet. This matches ``dynamixel-sdk``.

Control table (Protocol 2.0 table of the MX (2.0) e-manual pages ``mx-28-2`` and ``mx-64-2``,
ROBOTIS e-manual, confirmed for this project): model number 0 (u16: MX-28 (2.0) 30, MX-64
(2.0) 311), firmware version 6, id 7, baud rate 8, operating mode 11 (1 = velocity, 3 =
position, the initial value), velocity limit 44 (u32; initial 380 on MX-28, 435 on MX-64),
torque enable 64, status return level 68, hardware error status 70, goal velocity 104 (i32,
0.229 rev/min per unit), realtime tick 120 (u16 ms), present velocity 128 (i32), present
position 132 (i32, 4096 per revolution, multi-turn in velocity mode), present input voltage
144 (u16, 0.1 V), present temperature 146 (u8, °C). Addresses 0–63 (EEPROM) are writable
only with torque off.

Instructions served: ping (1), read (2), write (3), sync read (0x82), sync write (0x83);
others get an instruction error. Stricter than a real servo, on purpose: a goal velocity
written while torque is off is refused with an access error, so that a driver that forgets
torque enable fails in SITL instead of sitting still.

Interface to the plant: :meth:`Servo.set_measurement` (position, velocity, voltage,
temperature), :meth:`Servo.set_hardware_error`; it reads :attr:`Servo.goal_velocity_rad_s`
(0 unless torque is on in velocity mode with no hardware error).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
INST_PING, INST_READ, INST_WRITE = 0x01, 0x02, 0x03
INST_SYNC_READ, INST_SYNC_WRITE, INST_STATUS = 0x82, 0x83, 0x55
BROADCAST_ID = 0xFE

ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC = 1, 2, 3
ERR_DATA_RANGE, ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_ACCESS = 4, 5, 6, 7
ALERT = 0x80  # set in every status while the hardware error status is non-zero

ADDR_MODEL = 0
ADDR_FIRMWARE = 6
ADDR_ID = 7
ADDR_BAUD = 8
ADDR_OPERATING_MODE = 11
ADDR_VELOCITY_LIMIT = 44
ADDR_TORQUE_ENABLE = 64
ADDR_STATUS_RETURN = 68
ADDR_HARDWARE_ERROR = 70
ADDR_GOAL_VELOCITY = 104
ADDR_REALTIME_TICK = 120
ADDR_PRESENT_VELOCITY = 128
ADDR_PRESENT_POSITION = 132
ADDR_PRESENT_VOLTAGE = 144
ADDR_PRESENT_TEMPERATURE = 146
TABLE_SIZE = 147
EEPROM_END = 64

VELOCITY_UNIT_RAD_S = 0.229 * 2.0 * math.pi / 60.0
POSITION_UNIT_RAD = 2.0 * math.pi / 4096.0
_WRITABLE = {
    ADDR_ID,
    ADDR_BAUD,
    ADDR_OPERATING_MODE,
    *range(ADDR_VELOCITY_LIMIT, ADDR_VELOCITY_LIMIT + 4),
    ADDR_TORQUE_ENABLE,
    65,  # LED
    ADDR_STATUS_RETURN,
    *range(ADDR_GOAL_VELOCITY, ADDR_GOAL_VELOCITY + 4),
}
_MODES = (0, 1, 3, 4, 5, 16)


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()
_RX_CRC_MEMO = 256  # received packets whose CRC is remembered


def crc16(data: bytes) -> int:
    crc = 0
    for b in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    body = stuff(bytes((INST_STATUS, error)) + params)
    head = HEADER + struct.pack("<BH", servo_id, len(body) + 2)
    packet = head + body
    return packet + struct.pack("<H", crc16(packet))


@dataclass(frozen=True)
class ServoSpec:
    servo_id: int
    model_number: int
    velocity_limit: int  # units of 0.229 rev/min
    firmware_version: int = 45


MX64_2 = 311
MX28_2 = 30
DEFAULT_SERVOS = (ServoSpec(1, MX64_2, 435), ServoSpec(2, MX28_2, 380))


class Servo:
    """One servo's control table and the plant-facing view of it."""

    def __init__(self, spec: ServoSpec) -> None:
        self.spec = spec
        t = bytearray(TABLE_SIZE)
        struct.pack_into("<H", t, ADDR_MODEL, spec.model_number)
        t[ADDR_FIRMWARE] = spec.firmware_version
        t[ADDR_ID] = spec.servo_id
        t[ADDR_BAUD] = 3  # 1 Mbps
        t[ADDR_OPERATING_MODE] = 3
        struct.pack_into("<I", t, ADDR_VELOCITY_LIMIT, spec.velocity_limit)
        t[ADDR_STATUS_RETURN] = 2
        struct.pack_into("<H", t, ADDR_PRESENT_VOLTAGE, 120)
        t[ADDR_PRESENT_TEMPERATURE] = 30
        self.table = t
        self.refused_writes = 0

    @property
    def torque_enabled(self) -> bool:
        return self.table[ADDR_TORQUE_ENABLE] == 1

    @property
    def operating_mode(self) -> int:
        return self.table[ADDR_OPERATING_MODE]

    @property
    def hardware_error(self) -> int:
        return self.table[ADDR_HARDWARE_ERROR]

    @property
    def goal_velocity_rad_s(self) -> float:
        """What the servo's velocity loop tracks now (0 unless torque on in velocity mode)."""
        if not self.torque_enabled or self.operating_mode != 1 or self.hardware_error:
            return 0.0
        return struct.unpack_from("<i", self.table, ADDR_GOAL_VELOCITY)[0] * VELOCITY_UNIT_RAD_S

    def set_measurement(
        self, position_rad: float, velocity_rad_s: float, voltage_v: float, temperature_c: float
    ) -> None:
        t = self.table
        pos = max(-(2**31), min(2**31 - 1, round(position_rad / POSITION_UNIT_RAD)))
        vel = max(-(2**31), min(2**31 - 1, round(velocity_rad_s / VELOCITY_UNIT_RAD_S)))
        struct.pack_into("<ii", t, ADDR_PRESENT_VELOCITY, vel, pos)
        struct.pack_into("<H", t, ADDR_PRESENT_VOLTAGE, max(0, min(65535, round(voltage_v * 10))))
        t[ADDR_PRESENT_TEMPERATURE] = max(0, min(255, round(temperature_c)))

    def set_hardware_error(self, bits: int) -> None:
        """Overload (0x20), electrical shock (0x10), encoder (0x08), overheating (0x04),
        input voltage (0x01). A non-zero value switches torque off, as the servo's shutdown."""
        self.table[ADDR_HARDWARE_ERROR] = bits & 0xFF
        if bits:
            self.table[ADDR_TORQUE_ENABLE] = 0

    def set_tick(self, now_s: float) -> None:
        struct.pack_into("<H", self.table, ADDR_REALTIME_TICK, round(now_s * 1e3) & 0xFFFF)

    def read(self, addr: int, length: int) -> tuple[int, bytes]:
        if length == 0 or addr + length > TABLE_SIZE:
            return ERR_ACCESS, b""
        return 0, bytes(self.table[addr : addr + length])

    def write(self, addr: int, data: bytes) -> int:
        err = self._check_write(addr, data)
        if err:
            self.refused_writes += 1
            return err
        self.table[addr : addr + len(data)] = data
        return 0

    def _check_write(self, addr: int, data: bytes) -> int:
        end = addr + len(data)
        if not data or end > TABLE_SIZE or not _WRITABLE.issuperset(range(addr, end)):
            return ERR_ACCESS
        if addr < EEPROM_END and self.torque_enabled:
            return ERR_ACCESS
        checked = addr <= ADDR_OPERATING_MODE < end or addr <= ADDR_TORQUE_ENABLE < end
        for a, v in zip(range(addr, end), data, strict=True) if checked else ():
            if a == ADDR_OPERATING_MODE and v not in _MODES:
                return ERR_DATA_RANGE
            if a == ADDR_TORQUE_ENABLE and v > 1:
                return ERR_DATA_RANGE
            if a == ADDR_TORQUE_ENABLE and v == 1 and self.hardware_error:
                return ERR_RESULT_FAIL
        if addr <= ADDR_GOAL_VELOCITY < end:
            if not self.torque_enabled and not (addr <= ADDR_TORQUE_ENABLE < end):
                return ERR_ACCESS
            if end < ADDR_GOAL_VELOCITY + 4:
                return ERR_DATA_LENGTH
            v = struct.unpack_from("<i", data, ADDR_GOAL_VELOCITY - addr)[0]
            limit = struct.unpack_from("<I", self.table, ADDR_VELOCITY_LIMIT)[0]
            if abs(v) > limit:
                return ERR_DATA_LIMIT
        return 0

    def status_error(self) -> int:
        return ALERT if self.hardware_error else 0


class DynamixelBus:
    """Every servo on one half-duplex bus: instruction packets in, status packets out."""

    def __init__(
        self, servos: tuple[ServoSpec, ...] = DEFAULT_SERVOS, packet_timeout_s: float = 0.005
    ) -> None:
        self.servos = {s.servo_id: Servo(s) for s in servos}
        self.packet_timeout_s = packet_timeout_s  # a partial packet older than this is dropped
        self._buf = bytearray()
        self._last_rx_s = 0.0
        self.packets_ok = 0
        self.crc_errors = 0
        self.garbage_bytes = 0
        self.bad_instructions = 0
        self._rx_crc: dict[bytes, int] = {}  # CRC of received packets (whole packet -> CRC)

    def servo(self, servo_id: int) -> Servo:
        return self.servos[servo_id]

    def poll(self, now_s: float) -> bytes:
        """Servos only answer; this just updates their realtime tick."""
        for s in self.servos.values():
            s.set_tick(now_s)
        return b""

    def feed(self, data: bytes, now_s: float) -> bytes:
        buf = self._buf
        if buf and now_s - self._last_rx_s > self.packet_timeout_s:
            self.garbage_bytes += len(buf)  # the rest of that packet never came
            buf.clear()
        self._last_rx_s = now_s
        buf += data
        out = []
        pos = 0
        while True:
            start = buf.find(HEADER, pos)
            if start < 0:
                keep = max(pos, len(buf) - 3)  # a header may be split across reads
                self.garbage_bytes += keep - pos
                pos = keep
                break
            self.garbage_bytes += start - pos
            if len(buf) - start < 7:
                pos = start
                break
            length = buf[start + 5] | (buf[start + 6] << 8)
            if length < 3 or length > 1024:
                self.garbage_bytes += 1
                pos = start + 1
                continue
            end = start + 7 + length
            if len(buf) < end:
                pos = start
                break
            packet = bytes(buf[start:end])
            crc = self._rx_crc.get(packet)
            if crc is None:  # (a host repeats its requests: most are known)
                if len(self._rx_crc) >= _RX_CRC_MEMO:
                    self._rx_crc.clear()
                crc = self._rx_crc[packet] = crc16(packet[:-2])
            if crc != (packet[-2] | (packet[-1] << 8)):
                self.crc_errors += 1
                pos = start + 1
                if packet[4] in self.servos:
                    out.append(status_packet(packet[4], ERR_CRC))
                continue
            pos = end
            self.packets_ok += 1
            out.append(self._execute(packet[4], unstuff(packet[7:-2])))
        del buf[:pos]
        return b"".join(out)

    def _execute(self, target: int, body: bytes) -> bytes:
        inst, params = body[0], body[1:]
        if inst == INST_SYNC_WRITE:
            self._sync_write(params)
            return b""
        if inst == INST_SYNC_READ:
            return self._sync_read(params)
        if inst == INST_PING:
            ids = sorted(self.servos) if target == BROADCAST_ID else [target]
            return b"".join(self._ping(i) for i in ids if i in self.servos)
        servo = self.servos.get(target)
        if servo is None:
            return b""  # nobody answers for an absent id or a broadcast read/write
        if inst == INST_READ and len(params) == 4:
            addr, length = struct.unpack("<HH", params)
            err, data = servo.read(addr, length)
            return status_packet(target, err | servo.status_error(), data)
        if inst == INST_WRITE and len(params) >= 3:
            addr = params[0] | (params[1] << 8)
            err = servo.write(addr, params[2:])
            return status_packet(target, err | servo.status_error())
        self.bad_instructions += 1
        return status_packet(target, ERR_INSTRUCTION | servo.status_error())

    def _ping(self, servo_id: int) -> bytes:
        s = self.servos[servo_id]
        params = struct.pack("<HB", s.spec.model_number, s.spec.firmware_version)
        return status_packet(servo_id, s.status_error(), params)

    def _sync_read(self, params: bytes) -> bytes:
        if len(params) < 5:
            self.bad_instructions += 1
            return b""
        addr, length = struct.unpack_from("<HH", params)
        out = []
        for servo_id in params[4:]:
            s = self.servos.get(servo_id)
            if s is not None:
                err, data = s.read(addr, length)
                out.append(status_packet(servo_id, err | s.status_error(), data))
        return b"".join(out)

    def _sync_write(self, params: bytes) -> None:
        if len(params) < 4:
            self.bad_instructions += 1
            return
        addr, length = struct.unpack_from("<HH", params)
        step = 1 + length
        if length == 0 or (len(params) - 4) % step:
            self.bad_instructions += 1
            return
        for i in range(4, len(params), step):
            s = self.servos.get(params[i])
            if s is not None:
                s.write(addr, params[i + 1 : i + step])
