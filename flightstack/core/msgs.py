"""Every message on the bus, in one place.

Each message is a typed record with a fixed little-endian binary layout::

    header: u16 msg_id, u16 version, f64 t_pub_s, f64 t_sample_s
    body:   the fields below, in declaration order

``t_pub_s`` is when the message was published and ``t_sample_s`` when the data it carries was
sampled (e.g. a MoCap capture time), both on the stack's clock (simulated time in lockstep
SITL, monotonic time on the robot). Every field states its unit and frame. Frames: ``W`` world
(z up), ``R`` vehicle body at the CoM, ``E`` end-effector (probe tip), ``I`` interaction
frame. Quaternions are ``[w, x, y, z]`` Hamilton (see ``flightstack/model/so3.py``).
Propeller speeds are in rev/s (``_hz``) as the motor controllers count them; everything else
is SI unless the name says otherwise.

Inside the daemon, messages travel as Python objects (no encoding); they are encoded only for
other processes (Zenoh) and the log. Encoding then decoding gives back exactly the same
values; a payload of the wrong length, id or version raises :class:`MessageFormatError`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

HEADER = struct.Struct("<HHdd")


class MessageFormatError(ValueError):
    """A payload that does not decode as the expected message."""


@dataclass(frozen=True)
class F:
    """One field: name, binary kind, count (vector length), unit, frame, meaning.

    kind: ``d`` float64, ``I`` uint32, ``Q`` uint64, ``B`` uint8, ``?`` bool, ``s`` text of
    ``count`` bytes (UTF-8, zero padded). A count > 1 (or ``vec=True``) makes a numeric field a
    float64/uint8 numpy vector; otherwise it is a Python scalar.
    """

    name: str
    kind: str = "d"
    count: int = 1
    unit: str = "-"
    frame: str = "-"
    doc: str = ""
    vec: bool = False

    @property
    def is_vector(self) -> bool:
        return self.kind != "s" and (self.count > 1 or self.vec)


_DTYPES = {"d": np.float64, "B": np.uint8, "I": np.uint32}


class Message:
    """Base of every message; subclasses declare ``MSG_ID``, ``VERSION``, ``TOPIC``, ``FIELDS``.

    ``TOPIC`` may end in ``/*`` for a family of topics (``mocap/*`` → ``mocap/othex``).
    """

    MSG_ID: ClassVar[int]
    VERSION: ClassVar[int]
    TOPIC: ClassVar[str]
    FIELDS: ClassVar[tuple[F, ...]]
    _struct: ClassVar[struct.Struct]
    _vectors: ClassVar[tuple[tuple[str, int, Any], ...]]
    _scalars: ClassVar[tuple[tuple[str, Any], ...]]
    __slots__ = ("t_pub_s", "t_sample_s")

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        fmt = "<"
        for f in cls.FIELDS:
            fmt += f"{f.count}s" if f.kind == "s" else f"{f.count}{f.kind}"
        cls._struct = struct.Struct(fmt)
        # Precomputed for a cheap constructor: (name, count, dtype) and (name, default).
        cls._vectors = tuple(
            (f.name, f.count, np.dtype(_DTYPES.get(f.kind, np.float64)))
            for f in cls.FIELDS
            if f.is_vector
        )
        cls._scalars = tuple(
            (f.name, "" if f.kind == "s" else (False if f.kind == "?" else 0))
            for f in cls.FIELDS
            if not f.is_vector
        )
        cls.SIZE = HEADER.size + cls._struct.size
        if cls.MSG_ID in _REGISTRY:
            raise TypeError(f"message id {cls.MSG_ID} used twice")
        _REGISTRY[cls.MSG_ID] = cls

    def __init__(self, t_pub_s: float = 0.0, t_sample_s: float = 0.0, **values: Any) -> None:
        self.t_pub_s = t_pub_s
        self.t_sample_s = t_sample_s
        setattr_ = object.__setattr__
        for name, count, dtype in self._vectors:
            v = values.pop(name, None)
            if type(v) is np.ndarray and v.dtype is dtype and v.shape == (count,):
                arr = v.copy()  # the usual case, 3x cheaper than np.array(v, dtype)
            elif v is None:
                arr = np.zeros(count, dtype)
            else:
                arr = np.array(v, dtype)
                if arr.shape != (count,):
                    raise ValueError(f"{type(self).__name__}.{name}: expected {count} values")
            setattr_(self, name, arr)
        for name, default in self._scalars:
            setattr_(self, name, values.pop(name, default) if values else default)
        if values:
            raise TypeError(f"{type(self).__name__} has no field(s) {sorted(values)}")

    def encode(self) -> bytes:
        flat: list[Any] = []
        for f in self.FIELDS:
            v = getattr(self, f.name)
            if f.kind == "s":
                b = v.encode()
                if len(b) > f.count:  # cut on a character boundary so decoding is exact
                    b = b[: f.count].decode(errors="ignore").encode()
                flat.append(b)
            elif f.is_vector:
                flat.extend(v.tolist())
            else:
                flat.append(v)
        return HEADER.pack(self.MSG_ID, self.VERSION, self.t_pub_s, self.t_sample_s) + (
            self._struct.pack(*flat)
        )

    @classmethod
    def decode(cls, payload: bytes | bytearray | memoryview) -> Message:
        if len(payload) != cls.SIZE:
            raise MessageFormatError(
                f"{cls.__name__}: payload of {len(payload)} bytes, expected {cls.SIZE}"
            )
        msg_id, version, t_pub, t_sample = HEADER.unpack_from(payload, 0)
        if msg_id != cls.MSG_ID:
            raise MessageFormatError(f"{cls.__name__}: message id {msg_id}, expected {cls.MSG_ID}")
        if version != cls.VERSION:
            raise MessageFormatError(
                f"{cls.__name__}: schema version {version}, this build reads {cls.VERSION}"
            )
        flat = cls._struct.unpack_from(payload, HEADER.size)
        out = cls.__new__(cls)
        out.t_pub_s, out.t_sample_s = t_pub, t_sample
        i = 0
        for f in cls.FIELDS:
            if f.kind == "s":
                object.__setattr__(out, f.name, flat[i].rstrip(b"\0").decode(errors="replace"))
                i += 1
            elif f.is_vector:
                arr = np.array(flat[i : i + f.count], dtype=_DTYPES.get(f.kind, np.float64))
                object.__setattr__(out, f.name, arr)
                i += f.count
            else:
                object.__setattr__(out, f.name, flat[i])
                i += 1
        return out

    def copy(self) -> Message:
        return type(self).decode(self.encode())

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        if (self.t_pub_s, self.t_sample_s) != (other.t_pub_s, other.t_sample_s):  # type: ignore[attr-defined]
            return False
        for f in self.FIELDS:
            a, b = getattr(self, f.name), getattr(other, f.name)
            if f.is_vector:
                if not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        body = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in self.FIELDS)
        return f"{type(self).__name__}(t_sample_s={self.t_sample_s}, {body})"


_REGISTRY: dict[int, type[Message]] = {}


def message_class(msg_id: int) -> type[Message]:
    return _REGISTRY[msg_id]


def decode_any(payload: bytes | bytearray | memoryview) -> Message:
    """Decode a payload whose type is given by its header (for tools and the logger)."""
    if len(payload) < HEADER.size:
        raise MessageFormatError(f"payload of {len(payload)} bytes is shorter than a header")
    msg_id = HEADER.unpack_from(payload, 0)[0]
    cls = _REGISTRY.get(msg_id)
    if cls is None:
        raise MessageFormatError(f"unknown message id {msg_id}")
    return cls.decode(payload)


def _slots(fields: tuple[F, ...]) -> tuple[str, ...]:
    return tuple(f.name for f in fields)


# --------------------------------------------------------------------------------------------
# Sensors and actuators (drivers publish / consume these)
# --------------------------------------------------------------------------------------------


class Imu(Message):
    """Raw 6D IMU sample from the flight-controller board, in body frame R."""

    MSG_ID, VERSION, TOPIC = 1, 1, "imu"
    FIELDS = (
        F("seq", "I", doc="board sequence number, unwrapped"),
        F("gyro_R", "d", 3, "rad/s", "R", "angular velocity, sensor bias included"),
        F("acc_R", "d", 3, "m/s^2", "R", "specific force (reads +g up when at rest, level)"),
    )
    __slots__ = _slots(FIELDS)


class MotorState(Message):
    """Measured state of the six propellers (tk3 ``M`` stream)."""

    MSG_ID, VERSION, TOPIC = 2, 1, "motors/state"
    FIELDS = (
        F("prop_speed_hz", "d", 6, "rev/s", "-", "measured speed, signed by spin direction"),
        F("current_a", "d", 6, "A", "-", "motor current"),
        F("status", "B", 6, "-", "-", "bit 0x10 starting, 0x20 spinning, 0x80 emergency"),
        F("battery_v", "d", 1, "V", "-", "battery voltage (tk3 ``B`` stream), 0 if unknown"),
    )
    __slots__ = _slots(FIELDS)


class MotorCmd(Message):
    """Desired propeller speeds, sent to the board as ``w`` at 1 kHz."""

    MSG_ID, VERSION, TOPIC = 3, 1, "motors/cmd"
    FIELDS = (F("prop_speed_hz", "d", 6, "rev/s", "-", "desired speed, signed by spin direction"),)
    __slots__ = _slots(FIELDS)


class MotorControl(Message):
    """A request to the motor link: start the start/ramp sequence, or stop the motors."""

    MSG_ID, VERSION, TOPIC = 4, 1, "motors/control"
    START, STOP, EMERGENCY_STOP = 1, 2, 3
    FIELDS = (F("action", "B", doc="1 start, 2 stop (ramp down), 3 emergency stop"),)
    __slots__ = _slots(FIELDS)


class MocapPose(Message):
    """Pose of one rigid body from motion capture; ``t_sample_s`` is the capture time."""

    MSG_ID, VERSION, TOPIC = 5, 1, "mocap/*"
    FIELDS = (
        F("frame", "I", doc="MoCap frame number"),
        F("p_W", "d", 3, "m", "W", "position of the body origin"),
        F("q_W", "d", 4, "-", "W", "orientation [w, x, y, z] of the body in W"),
        F("mean_error_m", "d", 1, "m", "-", "mean marker residual reported by the system"),
        F("tracked", "?", doc="false when the system lost the body in this frame"),
    )
    __slots__ = _slots(FIELDS)


class ArmState(Message):
    """Measured state of the two arm servos (motor side: belt and elasticity not seen)."""

    MSG_ID, VERSION, TOPIC = 6, 1, "arm/state"
    FIELDS = (
        F("q_motor", "d", 2, "rad", "-", "motor positions"),
        F("v_motor", "d", 2, "rad/s", "-", "motor velocities"),
        F("voltage_v", "d", 2, "V", "-", "servo input voltages"),
        F("temperature_c", "d", 2, "degC", "-", "servo temperatures"),
        F("hw_error", "B", 2, "-", "-", "hardware error status bits per servo"),
        F("ok", "?", doc="both servos answered this cycle"),
    )
    __slots__ = _slots(FIELDS)


class ArmCmd(Message):
    """Motor velocity command to the two servos."""

    MSG_ID, VERSION, TOPIC = 7, 1, "arm/cmd"
    FIELDS = (
        F("v_motor", "d", 2, "rad/s", "-", "desired motor velocities"),
        F("enable", "?", doc="torque on; false sends zero velocity and disables torque"),
    )
    __slots__ = _slots(FIELDS)


class EcRaw(Message):
    """One complex sample of the eddy-current instrument (DC-coupled, unfiltered)."""

    MSG_ID, VERSION, TOPIC = 8, 1, "ec/raw"
    FIELDS = (
        F("seq", "I", doc="instrument sequence number, unwrapped"),
        F("w_re", "d", 1, "V", "-", "in-phase component"),
        F("w_im", "d", 1, "V", "-", "quadrature component"),
        F("status", "B", doc="instrument status bits (0 = ok)"),
    )
    __slots__ = _slots(FIELDS)


class EcFeatures(Message):
    """Calibrated EC features and the contact and weld decisions."""

    MSG_ID, VERSION, TOPIC = 9, 1, "ec/features"
    FIELDS = (
        F("w_l", "d", 1, "cal", "-", "lift-off component, calibrated units"),
        F("w_w", "d", 1, "cal", "-", "weld component, calibrated units"),
        F("contact", "?", doc="w_l < threshold"),
        F("weld", "?", doc="contact and w_w > threshold"),
    )
    __slots__ = _slots(FIELDS)


class Battery(Message):
    """Battery state."""

    MSG_ID, VERSION, TOPIC = 10, 1, "battery"
    FIELDS = (
        F("voltage_v", "d", 1, "V"),
        F("current_a", "d", 1, "A", doc="total current, 0 if unknown"),
        F("remaining", "d", 1, "-", doc="fraction 0..1, estimated from the voltage"),
    )
    __slots__ = _slots(FIELDS)


# --------------------------------------------------------------------------------------------
# Estimation, reference and control
# --------------------------------------------------------------------------------------------


class State(Message):
    """Estimated vehicle state (UKF), at the IMU sample time."""

    MSG_ID, VERSION, TOPIC = 20, 1, "state"
    FIELDS = (
        F("p_W_R", "d", 3, "m", "W", "position of the CoM"),
        F("v_W_R", "d", 3, "m/s", "W", "velocity of the CoM"),
        F("q_W_R", "d", 4, "-", "W", "attitude [w, x, y, z]"),
        F("omega_R", "d", 3, "rad/s", "R", "angular velocity, bias removed"),
        F("a_W_R", "d", 3, "m/s^2", "W", "acceleration, gravity removed"),
        F("gyro_bias_R", "d", 3, "rad/s", "R"),
        F("acc_bias_R", "d", 3, "m/s^2", "R"),
        F("cov_diag", "d", 15, "SI", "-", "variances: p, v, attitude error, b_g, b_a"),
        F("healthy", "?", doc="converged, fresh and within uncertainty limits"),
        F("flags", "I", doc="estimator status bits (see estimation.health)"),
    )
    __slots__ = _slots(FIELDS)


class EePose(Message):
    """Estimated end-effector (probe tip) pose."""

    MSG_ID, VERSION, TOPIC = 21, 2, "ee"
    FIELDS = (
        F("p_W_E", "d", 3, "m", "W", "probe tip position"),
        F("q_W_E", "d", 4, "-", "W", "probe frame, z_E along the probe"),
        F("v_W_E", "d", 3, "m/s", "W", "probe tip velocity"),
        F("deflection", "d", 3, "m", "W", "offset of the MoCap tip from the rigid-kinematics tip"),
        F("mocap_age_s", "d", 1, "s", "-", "age of the last end-effector MoCap used"),
        F("flags", "I", doc="estimator status bits (see estimation.health)"),
    )
    __slots__ = _slots(FIELDS)


class Reference(Message):
    """Nominal trajectory sample: vehicle, arm, end-effector, interaction frame."""

    MSG_ID, VERSION, TOPIC = 22, 1, "ref"
    FIELDS = (
        F("p_W_R", "d", 3, "m", "W"),
        F("v_W_R", "d", 3, "m/s", "W"),
        F("a_W_R", "d", 3, "m/s^2", "W"),
        F("q_W_R", "d", 4, "-", "W"),
        F("omega_R", "d", 3, "rad/s", "R"),
        F("domega_R", "d", 3, "rad/s^2", "R"),
        F("q_arm", "d", 2, "rad", "-", "joint (link-side) positions"),
        F("dq_arm", "d", 2, "rad/s", "-", "joint velocities"),
        F("p_W_E", "d", 3, "m", "W", "desired end-effector position"),
        F("q_W_E", "d", 4, "-", "W", "desired end-effector orientation"),
        F("q_W_I", "d", 4, "-", "W", "interaction frame (z along the surface normal)"),
        F("in_contact", "?", doc="the interaction frame applies"),
        F("segment", "I", doc="index of the trajectory segment being played"),
    )
    __slots__ = _slots(FIELDS)


class Wrench(Message):
    """Body wrench demanded by the controllers and achieved after allocation saturation."""

    MSG_ID, VERSION, TOPIC = 23, 1, "wrench"
    FIELDS = (
        F("f_R", "d", 3, "N", "R", "demanded force"),
        F("tau_R", "d", 3, "N m", "R", "demanded torque"),
        F("f_R_achieved", "d", 3, "N", "R"),
        F("tau_R_achieved", "d", 3, "N m", "R"),
        F("saturated", "B", doc="number of propellers at a speed limit"),
    )
    __slots__ = _slots(FIELDS)


# --------------------------------------------------------------------------------------------
# Mission, health and events
# --------------------------------------------------------------------------------------------


class MissionStatus(Message):
    """Mission phase and failsafe state."""

    MSG_ID, VERSION, TOPIC = 30, 1, "mission"
    FIELDS = (
        F("phase", "s", 16, doc="phase name"),
        F("failsafe", "s", 24, doc="active failsafe, empty if none"),
        F("phase_time_s", "d", 1, "s", doc="time in the current phase"),
        F("armed", "?"),
    )
    __slots__ = _slots(FIELDS)


class MissionCommand(Message):
    """An operator command for the mission (from the ground station or a tool)."""

    MSG_ID, VERSION, TOPIC = 36, 1, "mission/cmd"
    ARM, DISARM, TAKEOFF, LAND, START, ABORT = 1, 2, 3, 4, 5, 6
    FIELDS = (
        F("action", "B", doc="1 arm, 2 disarm, 3 take-off, 4 land, 5 mission start, 6 abort"),
        F("seq", "I", doc="commands accepted by the sender since it started"),
        F("altitude_m", "d", 1, "m", "W", "take-off: height above the start point; NaN: default"),
        F("force", "?", doc="disarm even when airborne (MAVLink param2 = 21196)"),
        F("source", "s", 16, doc="who sent it, e.g. 'gcs 255/190'"),
    )
    __slots__ = _slots(FIELDS)


class ComponentHealth(Message):
    """Health report of one component (a link, the estimator, ...) on ``health``."""

    MSG_ID, VERSION, TOPIC = 31, 1, "health"
    OK, DEGRADED, FAILED = 0, 1, 2
    FIELDS = (
        F("component", "s", 16, doc="who reports"),
        F("level", "B", doc="0 ok, 1 degraded, 2 failed"),
        F("flags", "I", doc="component-specific bits"),
        F("rate_hz", "d", 1, "Hz", doc="measured input rate, 0 if not applicable"),
        F("errors", "Q", doc="counted errors (dropped bytes, rejected samples, ...)"),
        F("text", "s", 64, doc="short human-readable state"),
    )
    __slots__ = _slots(FIELDS)


class TaskStats(Message):
    """Timing statistics of one executive task over the last report period."""

    MSG_ID, VERSION, TOPIC = 32, 1, "health/task/*"
    FIELDS = (
        F("name", "s", 24),
        F("rate_hz", "d", 1, "Hz", doc="declared rate"),
        F("budget_us", "d", 1, "us"),
        F("exec_min_us", "d", 1, "us"),
        F("exec_mean_us", "d", 1, "us"),
        F("exec_max_us", "d", 1, "us"),
        F("exec_p99_us", "d", 1, "us"),
        F("lateness_p99_us", "d", 1, "us", doc="start lateness relative to the tick"),
        F("runs", "Q", doc="since start"),
        F("overruns", "Q", doc="runs over budget, since start"),
        F("slips", "Q", doc="periods missed, since start"),
    )
    __slots__ = _slots(FIELDS)


class ExecutiveStats(Message):
    """Load of the whole executive over the last report period."""

    MSG_ID, VERSION, TOPIC = 33, 1, "health/executive"
    FIELDS = (
        F("base_hz", "d", 1, "Hz"),
        F("load", "d", 1, "-", doc="fraction of wall time spent in tasks"),
        F("ticks", "Q"),
        F("overruns", "Q"),
        F("slips", "Q"),
        F("tick_lateness_p99_us", "d", 1, "us"),
        F("n_tasks", "I"),
        F("clock", "s", 8, doc="wall or sim"),
    )
    __slots__ = _slots(FIELDS)


class ProcessStats(Message):
    """Resources of the stack's process since it started, on ``health/process`` (the logger
    publishes it): CPU per simulated second in lockstep SITL is ``d cpu_s / d t_pub_s``."""

    MSG_ID, VERSION, TOPIC = 37, 1, "health/process"
    FIELDS = (
        F(
            "cpu_s",
            "d",
            1,
            "s",
            doc="CPU time of all threads, user + system, since the process began",
        ),
        F("cpu_user_s", "d", 1, "s", doc="of which user time"),
        F("wall_s", "d", 1, "s", doc="wall (monotonic) time since the logger was built"),
        F("max_rss_kib", "Q", doc="peak resident memory, KiB"),
    )
    __slots__ = _slots(FIELDS)


class TopicCounters(Message):
    """Counters of one bus topic in the publishing process, on ``health/topic/<topic>``."""

    MSG_ID, VERSION, TOPIC = 35, 1, "health/topic/*"
    FIELDS = (
        F("topic", "s", 32),
        F("published", "Q", doc="messages published in this process, since start"),
        F("received", "Q", doc="new messages read by this process's subscribers"),
        F("dropped", "Q", doc="lost to full queues or undecodable remote payloads"),
        F("rate_hz", "d", 1, "Hz", doc="publish rate, averaged over ~100 messages"),
        F("remote_in", "Q", doc="received from other processes"),
        F("remote_out", "Q", doc="sent to other processes"),
    )
    __slots__ = _slots(FIELDS)


class Event(Message):
    """A text event for the operator and the log."""

    MSG_ID, VERSION, TOPIC = 34, 1, "events"
    INFO, WARNING, ERROR = 0, 1, 2
    FIELDS = (
        F("severity", "B", doc="0 info, 1 warning, 2 error"),
        F("source", "s", 16),
        F("text", "s", 96),
    )
    __slots__ = _slots(FIELDS)


def topic_class(topic: str) -> type[Message]:
    """The message class carried on ``topic`` (without the vehicle namespace)."""
    for cls in _REGISTRY.values():
        t = cls.TOPIC
        if t == topic or (
            t.endswith("/*") and topic.startswith(t[:-1]) and len(topic) > len(t) - 1
        ):
            return cls
    raise KeyError(f"no message is defined for topic '{topic}'")


ALL_MESSAGES: tuple[type[Message], ...] = tuple(_REGISTRY.values())
