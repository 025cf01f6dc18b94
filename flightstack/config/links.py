"""Schema of the ``links`` section of ``config/stack.yaml``: one block per device link.

On the robot the device paths are ``/dev/tty*`` (better: ``/dev/serial/by-id/...``); in SITL
the launcher points them at the simulator's pseudo-terminals. Formats and behaviour of each
link are in ``docs/links.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..core.validate import param


@dataclass(frozen=True)
class Tk3Section:
    """Motor-controller / IMU board (tk3 serial protocol)."""

    device: str = param("-", doc="serial device path")
    baud: int = param("baud", 9600, 4_000_000, "ignored on a pseudo-terminal")
    imu_rate_hz: float = param("Hz", 0, 2000, "IMU stream rate requested (the SITL clock)")
    motor_rate_hz: float = param("Hz", 0, 2000, "propeller state stream rate requested")
    battery_rate_hz: float = param("Hz", 0, 100, "battery stream rate requested")
    identify_timeout_s: float = param("s", 0.1, 30, "time allowed for the board to identify")
    start_timeout_s: float = param("s", 0.1, 30, "a started motor must spin within this")
    ramp_up_s: float = param("s", 0, 30, "input ramp 0 -> 1 once all motors spin")
    ramp_down_s: float = param("s", 0, 30, "input ramp 1 -> 0 before stopping")
    command_timeout_s: float = param("s", 0.01, 5, "older propeller commands ramp down and stop")
    imu_timeout_s: float = param("s", 0.01, 5, "no IMU for this long: IMU absent")
    min_rate_ratio: float = param("-", 0, 1, "a stream below this fraction of its rate...")
    rate_fail_s: float = param(
        "s", 0, 10, "...for this long while the motors start (once up: reported, never cut)"
    )
    gyro_step_rad_s: float = param("rad/s", 0.1, 100, "larger IMU-to-IMU gyro jump: dropped")
    acc_step_m_s2: float = param("m/s^2", 1, 100, "larger IMU-to-IMU accel jump: dropped")
    gyro_floor_rad_s: float = param("rad/s", 0.001, 100, "the gyro gate is never tighter")
    acc_floor_m_s2: float = param("m/s^2", 0.01, 100, "the accel gate is never tighter")
    gate_factor: float = param("-", 2, 100, "IMU gate = this x the mean accepted jump")
    gate_window: int = param("samples", 1, 100000, "the mean's (exponential) window")
    speed_step_hz: float = param("rev/s", 1, 200, "larger motor-to-motor speed jump: dropped")
    status_confirm: int = param("frames", 1, 100, "a new motor status is believed after this")
    believe_after: int = param("samples", 1, 1000, "this many implausible in a row: believed")
    lockstep_timeout_s: float = param("s", 0.1, 120, "lockstep: no IMU for this long stops")
    lockstep_pipelined: bool = param(
        "-",
        doc="lockstep: the simulator steps while the stack computes (firmware_sim "
        "--actuation-delay-ticks 1, its default): each tick's tk3 bytes leave in the next "
        "tick, from fc_ack; false for a serial simulator (0)",
    )


@dataclass(frozen=True)
class ArmSection:
    """The arm's two Dynamixel servos (Protocol 2.0) on one bus."""

    device: str = param("-", doc="serial device path of the servo bus")
    baud: int = param("baud", 9600, 4_500_000)
    latency_timer_ms: float = param("ms", 0.5, 20, "SDK packet timeout base (see docs/links.md)")
    velocity_limit_rad_s: float = param("rad/s", 0, 10, "motor commands are clamped to this")
    health_period_s: float = param("s", 0.01, 10, "period of the error/voltage/temperature reads")
    frozen_motion_rad: float = param(
        "rad",
        0.005,
        1.0,
        "a servo's reading unchanged while its commands (slewed at its profile acceleration) "
        "turned it by more than this is frozen: the arm state is not ok (drivers/arm/judge.py)",
        lo_open=True,
    )
    cycle_hz: float = param(
        "Hz",
        1,
        1000,
        "bus cycles (sync write + sync read) per second; tasks.arm_link.rate_hz is a multiple",
        default=100.0,
        lo_open=True,
    )


@dataclass(frozen=True)
class MocapBody:
    streaming_id: int = param("-", 1, 65535, "rigid body id in the MoCap system")


@dataclass(frozen=True)
class EeCheck:
    """Judging the end-effector's body against itself, the vehicle's and the arm's kinematics
    (estimation/mocap_consistency.py): an implausible body is published untracked."""

    speed_max_m_s: float = param("m/s", 0.1, 20, "the ee body faster than this between frames...")
    step_noise_m: float = param("m", 0.001, 1, "...plus this much pose noise: implausible")
    rate_max_rad_s: float = param("rad/s", 0.1, 50, "the same in rotation...")
    step_noise_rad: float = param("rad", 0.001, 3.2, "...plus this much attitude noise")
    offset_max_m: float = param(
        "m", 0.01, 1, "tip farther than this from the vehicle body's rigid kinematics: implausible"
    )
    window: int = param(
        "frames", 1, 1000, "inconsistent: half of this many frames implausible; clear: none"
    )


@dataclass(frozen=True)
class MocapSection:
    """Motion capture (OptiTrack NatNet over UDP unicast)."""

    host: str = param("-", doc="local address the client binds (127.0.0.1 in SITL)")
    port: int = param("-", 1024, 65535, "local UDP port the frames are sent to")
    clock_hz: float = param("Hz", 1, 1e10, "tick rate of the server's high-resolution stamps")
    bodies: dict[str, MocapBody] = param("-", doc="name -> body; published on mocap/<name>")
    allow_lan: bool = param(
        "-", doc="true on the robot: host may be a LAN address (false: loopback only, SITL/HIL)"
    )
    stuck_frames: int = param(
        "frames", 2, 1000, "a pose repeated bit for bit this many frames: untracked (frozen)"
    )
    max_latency_s: float = param("s", 0.001, 1, "a pose older than this on arrival: untracked")
    ee_check: EeCheck
    server: str = param(
        "-",
        doc="'ip:port' of the NatNet server's command port: a connect request is sent there at "
        "start-up so it streams to us (OptiTrack Motive: port 1510); empty: none (the SITL "
        "server streams unasked)",
    )

    def __post_init__(self) -> None:
        if self.server:
            host, sep, port = self.server.rpartition(":")
            if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ValueError(f"server '{self.server}': expected 'ip:port', e.g. 10.0.0.5:1510")


@dataclass(frozen=True)
class EcSection:
    """Eddy-current instrument (the project's framed serial format, docs/links.md)."""

    device: str = param("-", doc="serial device path")
    baud: int = param("baud", 9600, 4_000_000)
    rate_hz: int = param("Hz", 1, 10000, "sample rate requested from the instrument")
    frozen_samples: int = param(
        "samples", 0, 100000, "this many bit-identical samples in a row: frozen (0: off)"
    )


@dataclass(frozen=True)
class LinksConfig:
    tk3: Tk3Section
    arm: ArmSection
    mocap: MocapSection
    ec: EcSection
    silent_after_s: float = param("s", 0.05, 10, "a link silent this long is flagged on health")
