"""Plant ↔ device emulators, once per physics step and around every host request.

Direction plant → devices (what the robot measures):

- tk3 board: the IMU sample (``imu_sample``), motor speeds/currents and the battery
  (``motor_state``), a magnetometer (the Earth's field rotated into R by the true attitude),
  each refreshed only when the board is about to send that stream;
- servo registers (``servo_state``: position, velocity, voltage, temperature, hardware error),
  refreshed before the bus answers a request if the plant moved since the last one;
- NatNet frames for the bodies ``othex`` and ``ee``, one per ``pop_mocap_frames`` frame,
  stamped with the frame's capture time and sent at the step it became available;
- EC samples, one per ``pop_ec_samples`` sample, stamped with its sample time.

Direction devices → plant (what the host commanded), pushed whenever the board's or the
bus's state changed: motor start (``g``), stop (``x``, watchdog), emergency (over-current),
propeller speed targets (``w``; ``q`` throttles as a fraction of the top speed), servo torque
enable and goal velocities. Plant-side emergencies (a ``stall`` fault) go back to the board.

Device-level faults (``faults.py``) are applied here, on values and on bytes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..devices.dynamixel_bus import POSITION_UNIT_RAD, VELOCITY_UNIT_RAD_S, DynamixelBus
from ..devices.ec_instrument import EcInstrument
from ..devices.natnet import NatNetServer
from ..devices.tk3_board import EMERGENCY, SPINNING, STARTING, Tk3Board
from ..plant import MOCAP_BODIES, Plant
from .faults import (
    ActiveFaults,
    DelayLine,
    corrupt,
    fault_rng,
    garble_messages,
    garble_tk3_value_frame,
    split_dxl_status,
    split_tk3_frames,
    tk3_frame_type,
    tk3_motor_id,
)

# Earth's field in W (z up), Toulouse-like: ~21 µT horizontal (along x_W), ~39 µT down.
MAG_W_T = (21e-6, 0.0, -39e-6)
_RUNNING = STARTING | SPINNING
_I, _M = ord("I"), ord("M")


class Emission(NamedTuple):
    """What the devices send after one step, in the order it goes on the wire."""

    mocap: list[bytes]  # datagrams
    ec: bytes
    arm: bytes  # only delayed replies (a fault) come out at a step
    tk3: bytes  # C, B, M frames, then the I frame last
    imu_made: int  # I frames the board produced
    imu_sent: int  # I frames in ``tk3`` (a fault may hold or drop them)


def _rotate_inv(q_wxyz, v) -> tuple[float, float, float]:
    """R(q)^T v: a world vector in the body frame."""
    w, x, y, z = q_wxyz
    vx, vy, vz = v
    # t = 2 * (q_vec x v) with q conjugated
    tx = 2.0 * (-y * vz + z * vy)
    ty = 2.0 * (-z * vx + x * vz)
    tz = 2.0 * (-x * vy + y * vx)
    return (
        vx + w * tx + (-y * tz + z * ty),
        vy + w * ty + (-z * tx + x * tz),
        vz + w * tz + (-x * ty + y * tx),
    )


def _quat_small_rotation(q_wxyz: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """q ⊗ exp(dtheta / 2) (a small rotation in the body frame), normalized."""
    half = 0.5 * dtheta
    dq = np.array([1.0, half[0], half[1], half[2]])
    w0, x0, y0, z0 = q_wxyz
    w1, x1, y1, z1 = dq
    q = np.array(
        [
            w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,
            w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
            w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1,
            w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1,
        ]
    )
    return q / np.linalg.norm(q)


class Wiring:
    def __init__(
        self,
        plant: Plant,
        board: Tk3Board,
        bus: DynamixelBus,
        natnet: NatNetServer,
        ec: EcInstrument,
        seed: int,
    ) -> None:
        self.plant, self.board, self.bus, self.natnet, self.ec = plant, board, bus, natnet, ec
        self.faults = ActiveFaults()
        self._rng = {d: fault_rng(seed, d) for d in ("imu", "mocap", "ec", "motors", "servos")}
        self._n_motors = board.config.n_motors
        self._w_max_hz = float(plant.robot.propeller.speed_max_hz)
        self._board_rev = -1
        self._targets: list[float] | None = None
        self._flags = [0] * self._n_motors
        self._servo_ids = sorted(bus.servos)
        self._servo_k = -1
        self._servo_cmd: tuple[float, ...] = (0.0,) * len(self._servo_ids)
        self._servo_torque = [False] * len(self._servo_ids)
        self._motor_state = None
        self._motor_state_k = -1
        self._last_imu: tuple | None = None
        self._last_motor = [(0.0, 0.0)] * self._n_motors
        self._last_servo: dict[int, tuple] = {}
        self._last_pose: list[tuple | None] = [None, None]
        self._last_ec: complex | None = None
        self._delay = {d: DelayLine() for d in ("tk3", "imu", "mocap", "ec", "arm")}
        # Their queues, tested per step (empty unless a ``delayed`` fault filled them).
        self._tk3_line, self._imu_line, self._mocap_line, self._ec_line, self._arm_line = (
            self._delay[d].queue for d in ("tk3", "imu", "mocap", "ec", "arm")
        )
        self._mocap_queue, self._ec_queue = plant.mocap, plant.ec  # their next_available_s
        scenario = plant.scenario
        self._imu_std = (scenario.imu.accel_noise_m_s2, scenario.imu.gyro_noise_rad_s)
        self._mocap_std = (scenario.mocap.position_noise_m, scenario.mocap.attitude_noise_rad)
        self._ec_std = scenario.ec.noise
        self._motor_std = (scenario.motors.speed_noise_hz, scenario.motors.current_noise_a)
        # A Dynamixel boots with its torque off: the plant's servos follow the bus.
        for j in range(len(self._servo_ids)):
            plant.set_servo_torque_enable(j, False)
        self.push_board()

    # --- per step ---------------------------------------------------------------------------
    def after_step(self) -> Emission:
        plant = self.plant
        t = plant.t_s
        if self.faults.update(plant.active_faults()):
            self._sync_emergencies()
        # (the sensors' queues are looked at only when something is due in them)
        if t + 1e-9 >= self._mocap_queue.next_available_s or self._mocap_line:
            mocap = self._mocap(t)
        else:
            mocap = []
        if t + 1e-9 >= self._ec_queue.next_available_s or self._ec_line:
            ec = self._ec_samples(t)
        else:
            ec = b""
        arm = b"".join(self._delay["arm"].pop_due(t)) if self._arm_line else b""
        tk3, made, sent = self._tk3(t)
        return Emission(mocap, ec, arm, tk3, made, sent)

    # --- tk3 board --------------------------------------------------------------------------
    def _motor_state_now(self):
        k = self.plant.k
        if self._motor_state_k != k:
            self._motor_state = self.plant.motor_state()
            self._motor_state_k = k
        return self._motor_state

    def _tk3(self, t: float) -> tuple[bytes, int, int]:
        board, faults = self.board, self.faults
        due = board.due_streams(t)  # refresh only what is about to be sent
        imu_due = "I" in due
        if imu_due:
            if faults.any:
                self._refresh_imu()
            else:
                board.set_imu_values(self.plant.imu_values())
                self._last_imu = True
        if len(due) > imu_due:
            if "M" in due:
                self._refresh_motors()
            if "B" in due:
                board.set_battery(self._motor_state_now().battery_v)
            if "C" in due:
                q = self.plant.truth().q_W_R.tolist()
                board.set_mag(_rotate_inv(q, MAG_W_T))
        out = board.poll(t)
        if board.revision != self._board_rev:
            self.push_board()
        made = 1 if imu_due else 0
        if not faults.any and not self._imu_line and not self._tk3_line:
            return out, made, made
        return self._tk3_faults(out, t, made)

    def _refresh_imu(self) -> None:
        faults = self.faults
        if faults.any and faults.has("imu", "stuck") and self._last_imu is not None:
            return  # the board keeps the last values
        s = self.plant.imu_sample()
        acc, gyro = s.acc_R_m_s2.tolist(), s.gyro_R_rad_s.tolist()
        mag = faults.get("imu", "noisy") if faults.any else None
        if mag is not None:
            n = self._rng["imu"].standard_normal(6)
            acc = [a + mag * self._imu_std[0] * e for a, e in zip(acc, n[:3], strict=True)]
            gyro = [g + mag * self._imu_std[1] * e for g, e in zip(gyro, n[3:], strict=True)]
        self._last_imu = (acc, gyro)
        self.board.set_imu(acc, gyro)

    def _refresh_motors(self) -> None:
        ms = self._motor_state_now()
        board, faults = self.board, self.faults
        w, current = ms.w_hz.tolist(), ms.current_a.tolist()
        if any(s & EMERGENCY for s in ms.status):
            for i, s in enumerate(ms.status):
                if s & EMERGENCY and not board.motor_flags(i) & EMERGENCY:
                    board.set_emergency(i)
        if faults.any:
            for i in range(self._n_motors):
                if faults.has("motors", "stuck", i):
                    w[i], current[i] = self._last_motor[i]
                    continue
                mag = faults.get("motors", "noisy", i)
                if mag is not None:
                    n = self._rng["motors"].standard_normal(2)
                    w[i] += mag * self._motor_std[0] * n[0]
                    current[i] = max(0.0, current[i] + mag * self._motor_std[1] * n[1])
        self._last_motor = list(zip(w, current, strict=True))
        board.set_motor_measurements(w, current, [wi / self._w_max_hz for wi in w])

    def _sync_emergencies(self) -> None:
        """A fault event happened: motors the plant stopped with an emergency (stall)."""
        ms = self.plant.motor_state()
        for i in range(self._n_motors):
            if ms.status[i] & EMERGENCY and not self.board.motor_flags(i) & EMERGENCY:
                self.board.set_emergency(i)
        if self.board.revision != self._board_rev:
            self.push_board()

    def after_board_commands(self) -> None:
        """The host's commands were fed to the board: push what changed into the plant."""
        if self.board.revision != self._board_rev:
            self.push_board()

    def push_board(self) -> None:
        """The board's motor modes and targets into the plant (after a command or a poll)."""
        board, plant = self.board, self.plant
        self._board_rev = board.revision
        flags = board.motor_flags_all()
        for i in range(self._n_motors) if flags != self._flags else ():
            prev, now = self._flags[i], flags[i]
            if prev == now:
                continue
            self._flags[i] = now
            was_on, is_on = prev & _RUNNING, now & _RUNNING
            if is_on and not was_on:
                plant.start_motor(i)
            elif (was_on and not is_on) or (now & EMERGENCY and not prev & EMERGENCY):
                if now & EMERGENCY:
                    plant.emergency_stop(i)
                else:
                    plant.stop_motors(i)
            elif prev & EMERGENCY and not now & EMERGENCY:
                plant.stop_motors(i)  # ``x`` cleared the latched emergency
        targets = board.speed_targets_hz()
        if board.any_throttle:
            for i, thr in enumerate(board.target_throttle):
                if thr is not None:
                    targets[i] = thr * self._w_max_hz
        if targets != self._targets:  # most ``w`` frames repeat the last command
            self._targets = targets
            plant.set_prop_speed_cmd(targets)

    def _tk3_faults(self, out: bytes, t: float, made: int) -> tuple[bytes, int, int]:
        faults = self.faults
        frames = split_tk3_frames(out)
        imu_off = faults.has("imu", "off")
        imu_garbage = faults.get("imu", "garbage")
        motor_garbage = faults.get("motors", "garbage")
        keep, imu_frames, motor_frames = [], [], []
        for raw in frames:
            kind = tk3_frame_type(raw)
            if kind == _I:
                if not imu_off:
                    imu_frames.append(raw)
            elif kind == _M:
                if not faults.has("motors", "off", tk3_motor_id(raw) - 1):
                    motor_frames.append(raw)
            else:
                keep.append(raw)
        if motor_garbage is not None:
            m = garble_messages(motor_frames, min(1.0, motor_garbage), self._rng["motors"])
            motor_frames = [m] if m else []
        motor_delay = faults.get("motors", "delayed")
        line = self._delay["tk3"]
        if motor_delay is not None or len(line):
            motor_frames = line.pass_through(t, motor_delay, b"".join(motor_frames))
        imu_delay = faults.get("imu", "delayed")
        imu_line = self._delay["imu"]
        if imu_delay is not None or len(imu_line):
            imu_frames = imu_line.pass_through(t, imu_delay, b"".join(imu_frames))
        sent = sum(f.count(b"^I") for f in imu_frames)
        if imu_garbage is not None:
            p = min(1.0, imu_garbage)
            imu_frames = [
                garble_tk3_value_frame(raw, p, self._rng["imu"])
                for f in imu_frames
                for raw in split_tk3_frames(f)
            ]
        return b"".join(keep + motor_frames + imu_frames), made, sent

    # --- servos -----------------------------------------------------------------------------
    def before_arm_request(self, t: float) -> None:
        """Servo registers from the plant, if it moved since the last request."""
        plant = self.plant
        if plant.k == self._servo_k:
            return
        self._servo_k = plant.k
        regs = plant.servo_registers()
        faults = self.faults
        for j, sid in enumerate(self._servo_ids):
            servo = self.bus.servo(sid)
            pos, vel, volt, temp, err = regs[j]
            if err != servo.hardware_error:
                servo.set_hardware_error(err)
            values = (pos, vel, volt, temp)
            if faults.any:
                if faults.has("servos", "stuck", j) and sid in self._last_servo:
                    continue
                mag = faults.get("servos", "noisy", j)
                if mag is not None:
                    n = self._rng["servos"].standard_normal(2)
                    values = (
                        values[0] + mag * POSITION_UNIT_RAD * n[0],
                        values[1] + mag * VELOCITY_UNIT_RAD_S * n[1],
                        values[2],
                        values[3],
                    )
            self._last_servo[sid] = values
            servo.set_measurement(*values)
        self.bus.poll(t)

    def after_arm_request(self) -> None:
        """Torque enable and goal velocities from the bus into the plant, when they changed."""
        plant = self.plant
        cmd = []
        for j, sid in enumerate(self._servo_ids):
            servo = self.bus.servo(sid)
            on = servo.torque_enabled
            if on != self._servo_torque[j]:
                self._servo_torque[j] = on
                plant.set_servo_torque_enable(j, on)
            cmd.append(servo.goal_velocity_rad_s)
        cmd_t = tuple(cmd)
        if cmd_t != self._servo_cmd:
            self._servo_cmd = cmd_t
            plant.set_arm_motor_velocity_cmd(cmd_t)

    def arm_out(self, reply: bytes, t: float) -> bytes:
        """The bus's replies, after the servo faults."""
        faults = self.faults
        line = self._delay["arm"]
        if not faults.any and not line.queue:
            return reply
        if faults.any and reply:
            packets = [
                p for p in split_dxl_status(reply) if not faults.has("servos", "off", p[4] - 1)
            ]
            g = faults.get("servos", "garbage")
            if g is not None:
                reply = garble_messages(packets, min(1.0, g), self._rng["servos"])
            else:
                reply = b"".join(packets)
        return b"".join(line.pass_through(t, faults.get("servos", "delayed"), reply))

    # --- EC instrument ----------------------------------------------------------------------
    def ec_silent(self) -> bool:
        return self.faults.any and self.faults.has("ec", "off")

    def _ec_samples(self, t: float) -> bytes:
        samples = self.plant.pop_ec_samples()
        faults = self.faults
        if not samples and not (faults.any and self._ec_line):
            return b""
        frames = []
        for s in samples:
            w = s.w
            if faults.any:
                if faults.has("ec", "off"):
                    continue
                if faults.has("ec", "stuck") and self._last_ec is not None:
                    w = self._last_ec
                else:
                    mag = faults.get("ec", "noisy")
                    if mag is not None:
                        n = self._rng["ec"].standard_normal(2)
                        w += mag * self._ec_std * complex(n[0], n[1])
            self._last_ec = w
            frame = self.ec.push_sample(s.t_sample_s, w.real, w.imag)
            if frame:
                frames.append(frame)
        return self.ec_out(frames, t)

    def ec_out(self, frames: list[bytes], t: float) -> bytes:
        faults = self.faults
        line = self._delay["ec"]
        if not faults.any and not line.queue:
            return b"".join(frames)
        g = faults.get("ec", "garbage")
        data = (
            garble_messages(frames, min(1.0, g), self._rng["ec"])
            if g is not None
            else b"".join(frames)
        )
        return b"".join(line.pass_through(t, faults.get("ec", "delayed"), data))

    # --- MoCap ------------------------------------------------------------------------------
    def mocap_silent(self) -> bool:
        f = self.faults
        return f.any and f.has("mocap", "off", 0) and f.has("mocap", "off", 1)

    def _mocap(self, t: float) -> list[bytes]:
        frames = self.plant.pop_mocap_frames()
        if not frames and not self._mocap_line:
            return []
        faults = self.faults
        line = self._delay["mocap"]
        out = []
        for f in frames:
            if faults.any and self.mocap_silent():
                continue
            for b, name in enumerate(MOCAP_BODIES):
                p, q, tracked = f.p_W_m[b], f.q_W[b], f.tracked[b]
                if faults.any:
                    if faults.has("mocap", "off", b):
                        tracked = False
                    elif faults.has("mocap", "stuck", b) and self._last_pose[b] is not None:
                        p, q = self._last_pose[b]
                    else:
                        mag = faults.get("mocap", "noisy", b)
                        if mag is not None:
                            n = self._rng["mocap"].standard_normal(6)
                            p = p + mag * self._mocap_std[0] * n[:3]
                            q = _quat_small_rotation(q, mag * self._mocap_std[1] * n[3:])
                self._last_pose[b] = (p, q)
                self.natnet.set_body_pose(name, p.tolist(), q.tolist(), tracked)
            out.append(self.natnet.frame(t, f.t_capture_s, f.frame_number))
        if not faults.any and not line.queue:
            return out
        g = faults.get("mocap", "garbage")
        if g is not None:
            rng = self._rng["mocap"]
            out = [corrupt(d, rng) if rng.random() < min(1.0, g) else d for d in out]
        delay = faults.get("mocap", "delayed")
        if delay is None and not line.queue:
            return out
        for d in out:
            line.push(t, delay or 0.0, d)
        return line.pop_due(t)
