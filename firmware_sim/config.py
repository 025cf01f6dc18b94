"""Strict, compact YAML readers for the simulator: the robot file and the scenario files.

``firmware_sim`` never imports ``flightstack``: it reads the same ``config/robot/othex.yaml``
with its own reader. A spec is a nested dict of leaf specs (:class:`Num`, :class:`Vec`,
:class:`Choice`, ...). Reading checks every key it was given a spec for and raises one
:class:`SimConfigError` listing every problem as ``file: key.path: message``.

- In a :class:`Section` spec every key is required (unless the spec gives a default) and,
  when ``closed`` (the default), an unknown key is an error. The robot file is read through
  *open* sections: the flight stack's keys that the plant does not need are left alone, but
  the keys the plant reads are validated as strictly as anywhere else.
- Values come back as read-only :class:`Node` trees (attribute access), with vectors and
  matrices as read-only float64 arrays.
- A scenario may start with ``extends: <name>``: it is then read as the named sibling
  scenario with this file's keys overriding it; an override must name a key that exists in
  the base, so a typo cannot silently add a key that nothing reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

_NO_DEFAULT = object()


class SimConfigError(Exception):
    """One or more problems in a simulator configuration file."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


@dataclass(frozen=True)
class Num:
    """A real number in [lo, hi] (``lo_open``: lo excluded); ``integer`` asks for an int."""

    unit: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    integer: bool = False
    default: Any = _NO_DEFAULT


@dataclass(frozen=True)
class Vec:
    """A fixed-shape array of reals, each in [lo, hi]; ``shape`` is (n,) or (r, c)."""

    unit: str
    shape: tuple[int, ...]
    lo: float = -math.inf
    hi: float = math.inf
    default: Any = _NO_DEFAULT


@dataclass(frozen=True)
class Choice:
    """One of ``options`` (strings or integers; the type must match, so ``true`` is not 1)."""

    options: tuple[Any, ...]
    default: Any = _NO_DEFAULT


@dataclass(frozen=True)
class Flag:
    """A boolean (YAML true/false, not 0/1)."""

    default: Any = _NO_DEFAULT


@dataclass(frozen=True)
class ListOf:
    """A YAML list of items, each read with ``item``; length in [min_len, max_len]."""

    item: Any
    min_len: int = 0
    max_len: int = 1_000_000
    default: Any = _NO_DEFAULT


@dataclass(frozen=True)
class Section:
    """A mapping with fixed keys. ``closed=False`` ignores keys the spec does not name."""

    keys: dict[str, Any] = field(default_factory=dict)
    closed: bool = True
    default: Any = _NO_DEFAULT


class Node:
    """A read-only tree of values with attribute access (``cfg.vehicle.mass_kg``)."""

    __slots__ = ("_path", "_values")

    def __init__(self, values: dict[str, Any], path: str):
        object.__setattr__(self, "_values", values)
        object.__setattr__(self, "_path", path)

    def __getattr__(self, key: str) -> Any:
        try:
            return self._values[key]
        except KeyError:
            raise AttributeError(f"{self._path or '<root>'} has no key {key!r}") from None

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError("configuration nodes are read-only")

    def keys(self) -> list[str]:
        return list(self._values)

    def __repr__(self) -> str:
        return f"Node({self._path or '<root>'}: {sorted(self._values)})"


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _is_real(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _read(spec: Any, value: Any, path: str, errors: list[str]) -> Any:
    """Check one value against its spec; append problems to ``errors``; return the value."""
    if isinstance(spec, Section):
        if not isinstance(value, dict):
            errors.append(f"{path or '<root>'}: expected a mapping, got {type(value).__name__}")
            return None
        out = {}
        for key, sub in spec.keys.items():
            if key in value:
                out[key] = _read(sub, value[key], _join(path, key), errors)
            elif sub.default is not _NO_DEFAULT:
                out[key] = sub.default
            else:
                errors.append(f"{_join(path, key)}: missing key")
        if spec.closed:
            for key in value:
                if key not in spec.keys:
                    errors.append(f"{_join(path, str(key))}: unknown key")
        return Node(out, path)
    if isinstance(spec, ListOf):
        if not isinstance(value, list):
            errors.append(f"{path}: expected a list, got {type(value).__name__}")
            return ()
        if not spec.min_len <= len(value) <= spec.max_len:
            errors.append(
                f"{path}: expected {spec.min_len}..{spec.max_len} items, got {len(value)}"
            )
        return tuple(_read(spec.item, v, _join(path, i), errors) for i, v in enumerate(value))
    if isinstance(spec, Num):
        if not _is_real(value) or (spec.integer and not isinstance(value, int)):
            kind = "an integer" if spec.integer else "a number"
            errors.append(f"{path}: expected {kind} [{spec.unit}], got {value!r}")
            return None
        try:
            finite = math.isfinite(value)
        except OverflowError:  # an integer beyond any float
            finite = False
        low_bad = value <= spec.lo if spec.lo_open else value < spec.lo
        if low_bad or value > spec.hi or not finite:
            br = "(" if spec.lo_open else "["
            errors.append(f"{path}: {value!r} outside {br}{spec.lo:g}, {spec.hi:g}] {spec.unit}")
            return None
        return int(value) if spec.integer else float(value)
    if isinstance(spec, Vec):
        try:
            arr = np.array(value, dtype=float)
            ok = arr.shape == spec.shape and all(_is_real(x) for x in np.ravel(value))
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            errors.append(f"{path}: expected numbers of shape {spec.shape} [{spec.unit}]")
            return None
        if not (np.all(np.isfinite(arr)) and np.all(arr >= spec.lo) and np.all(arr <= spec.hi)):
            errors.append(f"{path}: values outside [{spec.lo:g}, {spec.hi:g}] {spec.unit}")
        arr.setflags(write=False)
        return arr
    if isinstance(spec, Choice):
        if not any(type(value) is type(o) and value == o for o in spec.options):
            errors.append(f"{path}: expected one of {list(spec.options)}, got {value!r}")
        return value
    if isinstance(spec, Flag):
        if not isinstance(value, bool):
            errors.append(f"{path}: expected true or false, got {value!r}")
        return value
    raise TypeError(f"unknown spec {spec!r}")


def _load_yaml(path: Path) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return yaml.safe_load(f)
    except OSError as e:
        raise SimConfigError([f"{path}: cannot read: {e.strerror}"]) from e
    except UnicodeDecodeError as e:
        raise SimConfigError([f"{path}: not UTF-8 text: {e}"]) from e
    except yaml.YAMLError as e:
        raise SimConfigError([f"{path}: invalid YAML: {e}"]) from e
    except RecursionError as e:  # PyYAML builds nested collections recursively
        raise SimConfigError([f"{path}: invalid YAML: nested too deeply"]) from e


def read_mapping(spec: Section, data: Any, file: str) -> Node:
    """Validate an already-parsed mapping; every problem names ``file`` and the key path."""
    errors: list[str] = []
    node = _read(spec, data, "", errors)
    if errors:
        raise SimConfigError([f"{file}: {e}" for e in errors])
    return node


def _expect_kind(data: Any, kind: str, file: str) -> dict:
    if not isinstance(data, dict):
        raise SimConfigError([f"{file}: <root>: expected a mapping"])
    if data.get("kind") != kind:
        raise SimConfigError([f"{file}: kind: expected {kind!r}, got {data.get('kind')!r}"])
    return {k: v for k, v in data.items() if k != "kind"}


def _merge(base: Any, over: Any, path: str, errors: list[str]) -> Any:
    """Deep-merge ``over`` into ``base``; keys of ``over`` must exist in ``base``."""
    if not isinstance(over, dict) or not isinstance(base, dict):
        return over
    out = dict(base)
    for key, value in over.items():
        if key not in base:
            errors.append(f"{_join(path, str(key))}: unknown key (not in the extended scenario)")
        else:
            out[key] = _merge(base[key], value, _join(path, str(key)), errors)
    return out


def load_scenario_data(path: str | Path, _depth: int = 0) -> dict:
    """The scenario's raw mapping, with ``extends`` resolved (not yet validated)."""
    path = Path(path)
    data = _expect_kind(_load_yaml(path), "scenario", str(path))
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    sibling = isinstance(base_name, str) and base_name not in ("", ".", "..")
    if not sibling or any(c in base_name for c in "/\\\0") or _depth > 4:
        raise SimConfigError([f"{path}: extends: expected a scenario name (at most 4 levels)"])
    base = load_scenario_data(path.with_name(f"{base_name}.yaml"), _depth + 1)
    errors: list[str] = []
    merged = _merge(base, data, "", errors)
    if errors:
        raise SimConfigError([f"{path}: {e}" for e in errors])
    return merged


# ---------------------------------------------------------------------------------------------
# The robot file: only the keys the plant reads (open sections), each checked strictly.

_POS = {"lo": 0.0, "lo_open": True}


def _pos(unit: str, hi: float = math.inf) -> Num:
    return Num(unit, hi=hi, **_POS)


def _open(**keys: Any) -> Section:
    return Section(keys, closed=False)


ROBOT_SPEC = _open(
    vehicle=_open(
        mass_kg=_pos("kg", 20.0),
        inertia_kg_m2=Vec("kg m^2", (3, 3), -5.0, 5.0),
        frame_radius_m=_pos("m", 1.5),
        body_radius_m=_pos("m", 2.0),
        body_height_m=_pos("m", 2.0),
        body_center_R_m=Vec("m", (3,), -1.0, 1.0),
    ),
    rotors=ListOf(
        _open(
            position_R_m=Vec("m", (3,), -2.0, 2.0),
            axis_R=Vec("-", (3,), -1.0, 1.0),
            spin=Choice((1, -1)),
        ),
        6,
        6,
    ),
    propeller=_open(
        thrust_coeff_n_per_hz2=_pos("N/(rev/s)^2", 1.0),
        drag_coeff_nm_per_hz2=_pos("N m/(rev/s)^2", 0.1),
        speed_min_hz=Num("rev/s", 0.0, 1000.0),
        speed_max_hz=_pos("rev/s", 1000.0),
        time_constant_s=_pos("s", 1.0),
        radius_m=_pos("m", 1.0),
    ),
    arm=_open(
        base_mass_kg=_pos("kg", 5.0),
        base_position_R_m=Vec("m", (3,), -1.0, 1.0),
        base_rpy_R_rad=Vec("rad", (3,), -math.pi, math.pi),
        dh=ListOf(
            _open(
                a_m=Num("m", 0.0, 2.0),
                alpha_rad=Num("rad", -math.pi, math.pi),
                d_m=Num("m", -2.0, 2.0),
                theta_offset_rad=Num("rad", -math.pi, math.pi),
            ),
            2,
            2,
        ),
        link_masses_kg=Vec("kg", (2,), 1e-3, 5.0),
        link_com_ratio=Vec("-", (2,), 0.0, 1.0),
        joint_min_rad=Vec("rad", (2,), -math.pi, math.pi),
        joint_max_rad=Vec("rad", (2,), -math.pi, math.pi),
        j_am=Vec("-", (2, 2), -10.0, 10.0),
        motor_speed_max_rad_s=Vec("rad/s", (2,), 1e-3, 50.0),
        motor_accel_max_rad_s2=Vec("rad/s^2", (2,), 1e-3, 1000.0),
        servo_models=ListOf(
            _open(model=Choice(("MX-64", "MX-28")), model_number=Num("-", 0, 65535, integer=True)),
            2,
            2,
        ),
    ),
    holder=_open(
        mass_kg=_pos("kg", 2.0),
        length_m=_pos("m", 1.0),
        spring_stiffness_n_per_m=_pos("N/m", 1e5),
        stroke_m=_pos("m", 0.1),
        preload_n=Num("N", 0.0, 100.0),
    ),
    probe=_open(
        length_m=_pos("m", 1.0),
        diameter_m=_pos("m", 0.1),
        tip_radius_m=_pos("m", 0.05),
        mass_kg=_pos("kg", 1.0),
    ),
)


def _check_robot(r: Node) -> list[str]:
    """Cross-key facts the plant relies on."""
    errors = []
    for i, rotor in enumerate(r.rotors):
        n = float(np.linalg.norm(rotor.axis_R))
        if abs(n - 1.0) > 1e-6:
            errors.append(f"rotors[{i}].axis_R: not a unit vector (norm {n:.9f})")
    if r.propeller.speed_min_hz >= r.propeller.speed_max_hz:
        errors.append("propeller.speed_min_hz: must be less than speed_max_hz")
    if abs(np.linalg.det(r.arm.j_am)) < 1e-6:
        errors.append("arm.j_am: must be invertible")
    if np.any(r.arm.joint_min_rad >= r.arm.joint_max_rad):
        errors.append("arm.joint_min_rad: must be less than joint_max_rad")
    if r.holder.stroke_m >= r.holder.length_m:
        errors.append("holder.stroke_m: must be less than holder.length_m")
    return errors


# ---------------------------------------------------------------------------------------------
# Scenario files: every key is the scenario's own, so every section is closed.

_FAULT_KINDS = ("off", "stuck", "noisy", "delayed", "garbage", "stall", "thrust_loss")
_FAULT_DEVICES = ("imu", "mocap", "ec", "motors", "servos")

# Angle ranges with a little slack, so that a rounded pi (3.1415927) is accepted.
_PI = math.pi + 1e-6

SCENARIO_SPEC = Section(
    dict(
        seed=Num("-", 0, 2**63 - 1, integer=True),
        physics=Section(dict(timestep_s=Num("s", 0.0005, 0.001))),
        initial=Section(
            dict(
                xy_W_m=Vec("m", (2,), -50.0, 50.0),
                gear_height_m=Num("m", 0.0, 50.0),
                yaw_rad=Num("rad", -_PI, _PI),
                q_arm_rad=Vec("rad", (2,), -_PI, _PI),
            )
        ),
        pipe=Section(
            dict(
                center_W_m=Vec("m", (3,), -50.0, 50.0),
                axis_yaw_rad=Num("rad", -_PI, _PI),
                axis_pitch_rad=Num("rad", -0.5 * _PI, 0.5 * _PI),
                diameter_m=Num("m", 0.02, 3.0),
                length_m=Num("m", 0.05, 10.0),
            )
        ),
        weld=Section(
            dict(
                axial_position_m=Num("m", -5.0, 5.0),
                normal_yaw_rad=Num("rad", -0.25 * _PI, 0.25 * _PI),
                normal_pitch_rad=Num("rad", -0.25 * _PI, 0.25 * _PI),
                width_m=Num("m", 0.001, 0.1),
            )
        ),
        perturbations=Section(
            dict(
                vehicle_mass_scale=Num("-", 0.5, 1.5),
                vehicle_com_offset_R_m=Vec("m", (3,), -0.05, 0.05),
                vehicle_inertia_scale=Num("-", 0.5, 1.5),
                arm_mass_scale=Num("-", 0.5, 1.5),
                thrust_coeff_scale=Vec("-", (6,), 0.5, 1.5),
                drag_coeff_scale=Num("-", 0.5, 1.5),
                motor_time_constant_scale=Num("-", 0.2, 5.0),
                arm_stiffness_scale=Vec("-", (2,), 0.5, 2.0),
                holder_stiffness_scale=Num("-", 0.5, 2.0),
                tip_friction=Num("-", 0.0, 2.0),
            )
        ),
        imu=Section(
            dict(
                rate_hz=Num("Hz", 100.0, 2000.0),
                accel_noise_m_s2=Num("m/s^2", 0.0, 10.0),
                gyro_noise_rad_s=Num("rad/s", 0.0, 1.0),
                accel_bias_init_m_s2=Num("m/s^2", 0.0, 2.0),
                gyro_bias_init_rad_s=Num("rad/s", 0.0, 0.5),
                accel_bias_walk_m_s2_sqrt_s=Num("m/s^2/sqrt(s)", 0.0, 1.0),
                gyro_bias_walk_rad_s_sqrt_s=Num("rad/s/sqrt(s)", 0.0, 0.1),
                vibration_accel_m_s2=Num("m/s^2", 0.0, 50.0),
                vibration_gyro_rad_s=Num("rad/s", 0.0, 5.0),
            )
        ),
        mocap=Section(
            dict(
                rate_hz=Num("Hz", 1.0, 500.0),
                latency_s=Num("s", 0.0, 0.5),
                position_noise_m=Num("m", 0.0, 0.5),
                attitude_noise_rad=Num("rad", 0.0, 0.5),
                dropout_prob=Num("-", 0.0, 1.0),
                glitch_prob=Num("-", 0.0, 1.0),
                glitch_position_m=Num("m", 0.0, 5.0),
                occlusion_rate_per_s=Num("1/s", 0.0, 10.0, default=0.0),
                occlusion_s=Num("s", 0.0, 10.0, default=0.2),
            )
        ),
        ec=Section(
            dict(
                rate_hz=Num("Hz", 10.0, 2000.0),
                latency_s=Num("s", 0.0, 0.5),
                liftoff_air=_pos("-", 1e4),
                liftoff_gap_scale_m=_pos("m", 0.1),
                liftoff_phase_rad=Num("rad", -_PI, _PI),
                weld_peak=_pos("-", 1e3),
                weld_gap_scale_m=_pos("m", 0.1),
                weld_phase_rad=Num("rad", -_PI, _PI),
                tilt_gap_m_per_rad=Num("m/rad", 0.0, 0.1),
                offset=Vec("-", (2,), -1e3, 1e3),
                noise=Num("-", 0.0, 100.0),
                drift_walk_per_sqrt_s=Num("1/sqrt(s)", 0.0, 10.0),
            )
        ),
        motors=Section(
            dict(speed_noise_hz=Num("rev/s", 0.0, 10.0), current_noise_a=Num("A", 0.0, 5.0))
        ),
        battery=Section(dict(charge_used_ah=Num("Ah", 0.0, 5.0))),
        wind=Section(
            dict(
                mean_speed_m_s=Num("m/s", 0.0, 30.0),
                blow_azimuth_rad=Num("rad", -_PI, _PI),
                gust_std_m_s=Num("m/s", 0.0, 10.0),
                gust_time_constant_s=_pos("s", 60.0),
                drag_area_R_m2=Vec("m^2", (3,), 0.0, 5.0),
            )
        ),
        faults=ListOf(
            Section(
                dict(
                    device=Choice(_FAULT_DEVICES),
                    kind=Choice(_FAULT_KINDS),
                    index=Num("-", 0, 5, integer=True),
                    start_s=Num("s", 0.0, 1e6),
                    duration_s=_pos("s", 1e6),
                    magnitude=Num("-", 0.0, 1e3),
                )
            )
        ),
    )
)

# Which fault kinds make sense on which device; "stall" and "thrust_loss" change the physics
# (the plant applies them), the others change what a device emits (its emulator applies them).
FAULTS_ALLOWED = {
    "imu": ("off", "stuck", "noisy", "delayed", "garbage"),
    "mocap": ("off", "stuck", "noisy", "delayed", "garbage"),
    "ec": ("off", "stuck", "noisy", "delayed", "garbage"),
    "motors": ("off", "stuck", "noisy", "delayed", "garbage", "stall", "thrust_loss"),
    "servos": ("off", "stuck", "noisy", "delayed", "garbage", "stall"),
}


def _check_scenario(s: Node) -> list[str]:
    errors = []
    for i, f in enumerate(s.faults):
        if f.kind not in FAULTS_ALLOWED[f.device]:
            errors.append(f"faults[{i}].kind: {f.kind!r} does not apply to {f.device!r}")
        if f.device == "servos" and f.index > 1:
            errors.append(f"faults[{i}].index: servos are 0 and 1")
        if f.device == "mocap" and f.index > 1:
            errors.append(f"faults[{i}].index: mocap bodies are 0 (othex) and 1 (ee)")
        if f.kind == "thrust_loss" and f.magnitude > 1.0:
            errors.append(f"faults[{i}].magnitude: thrust_loss is a fraction in [0, 1]")
    return errors


def _with_checks(node: Node, check: Any, file: str) -> Node:
    errors = check(node)
    if errors:
        raise SimConfigError([f"{file}: {e}" for e in errors])
    return node


def load_robot(path: str | Path) -> Node:
    """The physical robot file (``kind: robot``): the keys the plant needs, strictly."""
    path = Path(path)
    data = _expect_kind(_load_yaml(path), "robot", str(path))
    return _with_checks(read_mapping(ROBOT_SPEC, data, str(path)), _check_robot, str(path))


def load_scenario(path: str | Path, overrides: dict | None = None) -> Node:
    """A simulation scenario (``kind: scenario``), every key validated.

    ``overrides`` (a nested mapping, e.g. from a test) is merged over the file like an
    ``extends`` child: its keys must exist in the scenario.
    """
    path = Path(path)
    data = load_scenario_data(path)
    if overrides:
        errors: list[str] = []
        data = _merge(data, overrides, "", errors)
        if errors:
            raise SimConfigError([f"{path} (overrides): {e}" for e in errors])
    node = read_mapping(SCENARIO_SPEC, data, str(path))
    return _with_checks(node, _check_scenario, str(path))
