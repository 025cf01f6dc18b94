"""Schema of the ``inspection:`` section of ``config/stack.yaml``, and the EC calibration file.

The section: the acceptance thresholds (calibrated units; defaults the paper's 15 and 1.4),
the calibration file the ``ec`` task loads, the calibration procedure's limits and the
weld-map parameters. The pipe (the survey the weld map's coordinates are taken in) is not
here: the site is described once, in the mission file (``config/missions/*.yaml``, key
``pipe``: :mod:`.mission`); a stack config that still carries ``inspection.pipe`` is an
error naming both files (:func:`site_issues`).

The calibration file (``kind: ec_calibration``) is YAML written by :func:`save_calibration`:
the instrument settings it is valid for, the date, the basis (null, lift-off and weld
directions, scale) and the recording's quality figures. :func:`load_calibration` checks it
like any config file (unknown, missing, out-of-range keys name the file and the key) and
gives the pure :class:`flightstack.inspection.Calibration`.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import yaml

from ..core.validate import (
    ConfigError,
    ConfigIssue,
    from_mapping,
    load_section,
    param,
    positive,
    read_yaml,
)
from ..inspection.calibration import (
    Calibration,
    CalibrationError,
    CalibrationQuality,
    InstrumentSettings,
    limits_from,
)
from ..inspection.features import thresholds_from

Vec = tuple[float, ...]
CALIBRATION_KIND = "ec_calibration"
CALIBRATION_VERSION = 1


@dataclass(frozen=True)
class ThresholdsConfig:
    liftoff_max_cal: float = positive("cal", 100.0, "contact when w_l is below", default=15.0)
    weld_min_cal: float = positive(
        "cal", 100.0, "weld when in contact and w_w is above", default=1.4
    )


@dataclass(frozen=True)
class CalibrationProcedureConfig:
    contact_gap_max_m: float = param(
        "m", -0.02, 0.0, "estimated gap at or below which a sample is contact (pressed in)"
    )
    air_gap_min_m: float = positive("m", 1.0, "estimated gap at or above which a sample is air")
    air_span_cal: float = positive("cal", 1e4, "calibrated size of the air-to-contact span")
    liftoff_range_factor: float = param(
        "-", 1.0, 6.0, "lift-off range checked for linearity, times the contact threshold"
    )
    max_noise_fraction: float = positive("-", 1.0, "largest noise std, times the weld threshold")
    max_nonlinearity_fraction: float = positive(
        "-", 1.0, "largest lift-off deviation across its line, times the weld threshold"
    )
    min_samples: int = param("-", 10, 10**6, "contact and air samples needed, each")
    min_range_samples: int = param("-", 10, 10**6, "approach samples in the checked range")
    weld_detect_sigma: float = param(
        "-", 3.0, 100.0, "reference-weld samples stand this many noise std off lift-off"
    )
    min_weld_samples: int = param("-", 5, 10**6, "reference-weld samples needed")
    min_weld_angle_rad: float = positive(
        "rad", 0.5 * math.pi, "smallest angle between weld and lift-off directions"
    )


@dataclass(frozen=True)
class WeldMapConfig:
    max_pose_gap_s: float = positive("s", 1.0, "a weld sample needs pose estimates this close")
    crossing_gap_s: float = positive("s", 10.0, "a longer pause between weld samples: new crossing")
    min_run_samples: int = param("-", 1, 10**4, "shorter crossings are noise, left out")
    min_crossings: int = param("-", 2, 10**4, "crossings needed for a weld line")
    position_std_m: float = positive("m", 0.1, "probe position estimate error, per crossing")


@dataclass(frozen=True)
class InspectionConfig:
    calibration_file: str = param("-", doc="EC calibration (kind ec_calibration), from the cwd")
    raw_queue_depth: int = param("-", 4, 10**4, "EC samples buffered between two ec runs")
    thresholds: ThresholdsConfig
    calibration: CalibrationProcedureConfig
    weld_map: WeldMapConfig

    def __post_init__(self) -> None:
        if not self.calibration_file:
            raise ValueError("calibration_file: expected a path")


# Keys of the inspection section that belong to the site, described in the mission file only.
SITE_KEYS = ("pipe",)


def site_issues(stack: Any, file: str) -> list[ConfigIssue]:
    """Problems of a stack config mapping (``file``) that describes the site itself.

    ``inspection.pipe`` (the survey the weld map used before it moved to the mission file) is
    an error naming this file and the mission file the stack flies (``mission.mission_file``),
    with the keys in which the two pipes differ when the mission file can be read.
    """
    if not isinstance(stack, dict) or not isinstance(stack.get("inspection"), dict):
        return []
    run = stack.get("mission")
    mission_file = run.get("mission_file") if isinstance(run, dict) else None
    return _section_site_issues(stack["inspection"], file, "inspection.", mission_file)


def _section_site_issues(
    section: dict, file: str, prefix: str, mission_file: str | None
) -> list[ConfigIssue]:
    out = []
    for key in SITE_KEYS:
        if key not in section:
            continue
        where = (
            f"the mission file {mission_file} (its key '{key}')"
            if mission_file
            else f"the mission file (kind: mission, its key '{key}')"
        )
        msg = (
            f"the site is described once, in {where}, which the planner, the mission and "
            f"the weld map all read: remove inspection.{key} from {file}"
        )
        diff = _differences(section[key], mission_file, key)
        if diff:
            msg += f" (the two differ: {diff})"
        out.append(ConfigIssue(file, f"{prefix}{key}", msg))
    return out


def _differences(here: Any, mission_file: str | None, key: str) -> str:
    """``name here vs there`` for the keys in which ``here`` and the mission file's differ."""
    if not mission_file or not isinstance(here, dict):
        return ""
    try:
        there = read_yaml(mission_file)
    except ConfigError:
        return ""
    there = there.get(key) if isinstance(there, dict) else None
    if not isinstance(there, dict):
        return ""
    diff = [f"{k} {here.get(k)} vs {there.get(k)}" for k in sorted(set(here) | set(there))
            if here.get(k) != there.get(k)]  # fmt: skip
    return "; ".join(diff)


def inspection_from_mapping(data: Any, file: str = "<mapping>") -> InspectionConfig:
    if isinstance(data, dict) and any(k in data for k in SITE_KEYS):
        issues = _section_site_issues(data, file, "", None)
        rest = {k: v for k, v in data.items() if k not in SITE_KEYS}
        try:
            from_mapping(InspectionConfig, rest, file)
        except ConfigError as e:
            issues += e.issues
        raise ConfigError(issues)
    return from_mapping(InspectionConfig, data, file)


def load_inspection(path: str | Path) -> InspectionConfig:
    """The ``inspection`` section of a YAML file (``config/stack.yaml``)."""
    data = read_yaml(path)
    issues = site_issues(data, str(path))
    if issues:
        rest = {k: v for k, v in data["inspection"].items() if k not in SITE_KEYS}
        try:
            from_mapping(InspectionConfig, rest, f"{path}: inspection")
        except ConfigError as e:
            issues += e.issues
        raise ConfigError(issues)
    return load_section(InspectionConfig, path, "inspection")


# ---- the calibration file ------------------------------------------------------------------


@dataclass(frozen=True)
class InstrumentFile:
    instrument: str = param("-", doc="instrument model and serial")
    probe: str = param("-", doc="probe model and serial")
    frequency_hz: float = positive("Hz", 1e8, "excitation frequency")
    gain_db: float = param("dB", -100.0, 200.0, "instrument gain")
    rate_hz: float = positive("Hz", 1e6, "sample rate")


@dataclass(frozen=True)
class BasisFile:
    null_v: Vec = param("V", -1e6, 1e6, "signal in contact on base metal [re, im]", shape=(2,))
    liftoff_dir: Vec = param("-", -1.0, 1.0, "unit lift-off direction [re, im]", shape=(2,))
    weld_dir: Vec = param("-", -1.0, 1.0, "unit weld direction [re, im]", shape=(2,))
    scale_v_per_cal: float = positive("V/cal", 1e6, "instrument units per calibrated unit")
    weld_from: Literal["reference", "setting"] = param("-", doc="how the weld direction was found")


@dataclass(frozen=True)
class QualityFile:
    noise_cal: float = param("cal", 0.0, 1e6, "noise std per component")
    nonlinearity_cal: float = param("cal", 0.0, 1e6, "largest lift-off deviation across its line")
    checked_range_cal: float = positive("cal", 1e6, "lift-off range checked for linearity")
    span_v: float = positive("V", 1e6, "air-to-contact span")
    contact_spread_cal: float = param("cal", 0.0, 1e6, "robust std of w_l in contact")
    n_contact: int = param("-", 0, 10**9, "contact samples")
    n_air: int = param("-", 0, 10**9, "air samples")
    n_range: int = param("-", 0, 10**9, "approach samples in the checked range")
    n_weld: int = param("-", 0, 10**9, "reference-weld samples")
    weld_peak_cal: float | None = param("cal", -1e6, 1e6, "reference weld's 99th percentile")


@dataclass(frozen=True)
class ThresholdsChecked:
    liftoff_max_cal: float = positive(
        "cal", 100.0, "contact threshold the recording was checked for"
    )
    weld_min_cal: float = positive("cal", 100.0, "weld threshold the recording was checked for")


@dataclass(frozen=True)
class CalibrationFile:
    version: int = param("-", CALIBRATION_VERSION, CALIBRATION_VERSION, "file format version")
    date: str = param("-", doc="ISO 8601 date and time of the calibration")
    source: str = param("-", doc="name of the calibration recording")
    instrument: InstrumentFile
    basis: BasisFile
    quality: QualityFile
    checked_for: ThresholdsChecked

    def __post_init__(self) -> None:
        try:
            dt.datetime.fromisoformat(self.date)
        except ValueError:
            raise ValueError(
                f"date: expected ISO 8601 (2025-01-31T14:05:00+00:00), got {self.date!r}"
            ) from None
        for name in ("liftoff_dir", "weld_dir"):
            v = getattr(self.basis, name)
            if abs(math.hypot(*v) - 1.0) > 1e-6:
                raise ValueError(f"basis.{name}: expected a unit vector, norm {math.hypot(*v):.9f}")


def calibration_to_mapping(cal: Calibration, checked_for) -> dict:
    """The calibration file's content; ``checked_for`` has the thresholds it was checked for."""
    q = asdict(cal.quality)
    if math.isnan(q["weld_peak_cal"]):
        q["weld_peak_cal"] = None
    return {
        "kind": CALIBRATION_KIND,
        "version": CALIBRATION_VERSION,
        "date": cal.date,
        "source": cal.source,
        "instrument": asdict(cal.instrument),
        "basis": {
            "null_v": [cal.null_v.real, cal.null_v.imag],
            "liftoff_dir": [cal.liftoff_dir.real, cal.liftoff_dir.imag],
            "weld_dir": [cal.weld_dir.real, cal.weld_dir.imag],
            "scale_v_per_cal": cal.scale_v_per_cal,
            "weld_from": cal.weld_from,
        },
        "quality": {k: (float(v) if isinstance(v, float) else v) for k, v in q.items()},
        "checked_for": {
            "liftoff_max_cal": float(checked_for.liftoff_max_cal),
            "weld_min_cal": float(checked_for.weld_min_cal),
        },
    }


def calibration_from_mapping(data: Any, file: str = "<mapping>") -> Calibration:
    if isinstance(data, dict) and data.get("kind") != CALIBRATION_KIND:
        raise ConfigError(
            [ConfigIssue(file, "kind", f"expected {CALIBRATION_KIND!r}, got {data.get('kind')!r}")]
        )
    body = {k: v for k, v in data.items() if k != "kind"} if isinstance(data, dict) else data
    f = from_mapping(CalibrationFile, body, file)
    b, q = f.basis, asdict(f.quality)
    q["weld_peak_cal"] = math.nan if q["weld_peak_cal"] is None else q["weld_peak_cal"]
    try:
        return Calibration(
            null_v=complex(*b.null_v),
            liftoff_dir=complex(*b.liftoff_dir),
            weld_dir=complex(*b.weld_dir),
            scale_v_per_cal=b.scale_v_per_cal,
            weld_from=b.weld_from,
            instrument=InstrumentSettings(**asdict(f.instrument)),
            date=f.date,
            source=f.source,
            quality=CalibrationQuality(**q),
        )
    except ValueError as e:
        raise ConfigError([ConfigIssue(file, "basis", str(e))]) from None


class _Dumper(yaml.SafeDumper):
    """Block style, except vectors on one line (``null_v: [1.34, -0.75]``)."""


_Dumper.add_representer(
    list, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True)
)


def _header(cal: Calibration) -> str:
    return (
        "# Eddy-current calibration (flightstack/config/inspection.py; flightstack.inspection).\n"
        "# w - null_v = scale_v_per_cal * (w_l liftoff_dir + w_w weld_dir), directions as\n"
        "# [re, im] unit vectors; 1 cal = 1/100 of the air-to-contact lift-off span.\n"
        "# Valid for the instrument settings below only.\n"
        f"# Made {cal.date} from the recording '{cal.source}'.\n"
    )


def save_calibration(path: str | Path, cal: Calibration, checked_for) -> None:
    """Write ``cal`` as a calibration file (YAML)."""
    text = yaml.dump(calibration_to_mapping(cal, checked_for), Dumper=_Dumper, sort_keys=False)
    Path(path).write_text(_header(cal) + text)


def load_calibration(path: str | Path) -> Calibration:
    """Read and check a calibration file; raises :class:`ConfigError` naming file and key."""
    return calibration_from_mapping(read_yaml(path), str(path))


def load_checked_calibration(path: str | Path, cfg: InspectionConfig) -> Calibration:
    """A calibration file, checked against the thresholds and limits of ``cfg``."""
    cal = load_calibration(path)
    try:
        cal.validate_for(thresholds_from(cfg.thresholds), limits_from(cfg.calibration))
    except CalibrationError as e:
        raise ConfigError([ConfigIssue(str(path), "quality", str(e))]) from None
    return cal
