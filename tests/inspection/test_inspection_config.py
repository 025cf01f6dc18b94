"""The inspection section and the calibration file: load as shipped, fail naming the key."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from ec_scans import DATE, INSPECTION_YAML, ROOT, SETTINGS, scenario

from flightstack.config.inspection import (
    calibration_to_mapping,
    inspection_from_mapping,
    load_calibration,
    load_checked_calibration,
    save_calibration,
)
from flightstack.core.executive import TaskTiming
from flightstack.core.validate import ConfigError
from flightstack.inspection import Thresholds, features
from flightstack.tasks.ec_features import make_ec_features_task


def _section():
    return yaml.safe_load(INSPECTION_YAML.read_text())["inspection"]


def test_shipped_section_has_the_papers_thresholds(cfg):
    assert (cfg.thresholds.liftoff_max_cal, cfg.thresholds.weld_min_cal) == (15.0, 1.4)
    data = _section()
    del data["thresholds"]["weld_min_cal"]  # an explicit schema default, documented
    assert inspection_from_mapping(data).thresholds.weld_min_cal == 1.4


@pytest.mark.parametrize(
    ("path", "value", "needle"),
    [
        (("thresholds", "weld_min_cal"), -1.0, "thresholds.weld_min_cal: value -1.0 out of range"),
        (("calibration", "min_samples"), 2.5, "calibration.min_samples: expected an integer"),
        (("calibration", "contact_gap_max_m"), 0.002, "calibration.contact_gap_max_m"),
        (("weld_map", "min_crossings"), 1, "weld_map.min_crossings: value 1 out of range"),
        (("weld_map", "min_crosings"), 2, "weld_map.min_crosings: unknown key (did you mean"),
        (("calibration_file",), "", "calibration_file: expected a path"),
    ],
)
def test_bad_values_name_the_key(path, value, needle):
    data = copy.deepcopy(_section())
    node = data
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    with pytest.raises(ConfigError) as e:
        inspection_from_mapping(data, "stack.yaml")
    assert needle in str(e.value)


def test_calibration_file_round_trip(session, tmp_path):
    path = tmp_path / "cal.yaml"
    save_calibration(path, session.cal, Thresholds())
    text = path.read_text()
    assert "kind: ec_calibration" in text and DATE in text and SETTINGS.probe in text
    back = load_calibration(path)
    assert back.instrument == SETTINGS and back.date == DATE and back.quality == session.cal.quality
    w = session.scan.w[:1000]
    assert np.array_equal(np.stack(features(back, w)), np.stack(features(session.cal, w)))


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda d: d.update(kind="stack"), "kind: expected 'ec_calibration'"),
        (lambda d: d["basis"].update(liftoff_dir=[0.9, 0.1]), "basis.liftoff_dir: expected a unit"),
        (lambda d: d["basis"].update(weld_dir=d["basis"]["liftoff_dir"]), "parallel"),
        (lambda d: d.update(date="yesterday"), "date: expected ISO 8601"),
        (lambda d: d["instrument"].pop("frequency_hz"), "instrument.frequency_hz: missing key"),
        (lambda d: d.update(version=2), "version: value 2 out of range"),
    ],
)
def test_bad_calibration_files_name_the_key(session, tmp_path, edit, needle):
    data = calibration_to_mapping(session.cal, Thresholds())
    edit(data)
    path = tmp_path / "cal.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as e:
        load_calibration(path)
    assert str(path) in str(e.value) and needle in str(e.value)


def test_shipped_sim_calibration_fits_the_simulated_instrument(cfg):
    cal = load_checked_calibration(ROOT / cfg.calibration_file, cfg)
    ec = scenario().ec
    assert abs(cal.liftoff_angle_rad - ec.liftoff_phase_rad) < 0.02
    assert abs(cal.liftoff_angle_rad + cal.weld_angle_rad - ec.weld_phase_rad) < 0.03
    assert abs(cal.null_v - complex(*ec.offset)) < 0.5
    assert cal.scale_v_per_cal == pytest.approx(1.0, abs=0.01)


def test_the_task_factory_loads_and_checks_the_calibration(cfg, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # calibration_file is relative to the working directory
    task = make_ec_features_task(TaskTiming(100.0, 500.0, 10), cfg)
    assert task.name == "ec" and task.depth == cfg.raw_queue_depth
    strict = inspection_from_mapping({**_section(), "thresholds": {"weld_min_cal": 0.3}})
    with pytest.raises(ConfigError, match=r"ec_calibration_sim.yaml(.txt)?: quality: signal noise"):
        make_ec_features_task(TaskTiming(100.0, 500.0, 10), strict)
    missing = inspection_from_mapping({**_section(), "calibration_file": str(tmp_path / "no")})
    with pytest.raises(ConfigError, match="cannot read"):
        make_ec_features_task(TaskTiming(100.0, 500.0, 10), missing)
