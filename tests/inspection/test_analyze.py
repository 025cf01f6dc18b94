"""``flightstack analyze`` on a recording of a simulated inspection: files, figures, numbers."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import yaml
from ec_scans import ROOT, recording_meta, recording_topics, run_ec_task

from flightstack.estimation.health import Flag
from flightstack.flightlog.reader import LogReadError
from othex_ground.analyze import NpzLogSource, open_log, write_npz_log
from othex_ground.analyze.cli import main
from othex_ground.analyze.weld_report import analyze_inspection, inspection_settings

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def log(session_noisy, thr, tmp_path_factory):
    s = session_noisy
    scan = s.rec.window(s.t_scan - 2.0, np.inf)
    raw, feats, _ = run_ec_task(scan, s.cal, thr)
    path = tmp_path_factory.mktemp("log") / "inspection.npz"
    write_npz_log(path, recording_topics(scan, raw, feats), recording_meta(scan, s.cal))
    return path


@pytest.fixture(scope="module")
def analysed(log, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    code = main([str(log), "--out", str(out)])
    return code, out


def test_analyze_writes_the_weld_map_points_and_report(analysed):
    code, out = analysed
    assert code == 0
    data = json.loads((out / "weld_map.json").read_text())
    line, err = data["weld_line"], data["error_vs_truth"]
    assert line["crossings"] == 4 and data["samples"]["features_from"] == "log"
    assert err["rms_m"] <= 0.004 and err["max_m"] <= 0.008  # 2 mm position noise
    assert abs(line["axial_ref_m"] - 0.04) < 0.004  # the scenario's weld at 40 mm, 90 deg
    assert 8.3 < line["clock_ref_h"] < 9.7 and len(line["along_arc"]) == 9
    with (out / "weld_points.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == data["weld_points"]["count"] > 500
    assert {"x_W_m", "axial_m", "angle_deg", "clock_h", "crossing"} <= set(rows[0])
    report = (out / "report.md").read_text()
    for fig in ("fig3_path.png", "fig4_variables.png", "fig5_raw.png"):
        assert f"]({fig})" in report
        blob = (out / fig).read_bytes()
        assert blob.startswith(PNG) and len(blob) > 50_000
    assert "Against the true weld" in report and "o'clock" in report
    assert "no `state` topic" in report  # the recording has no vehicle: said, not hidden


def test_without_onboard_features_they_are_recomputed_from_the_raw_signal(log, tmp_path):
    src = NpzLogSource(log)
    topics = {t: dict(src.topic(t)) for t in src.topics() if t != "ec/features"}
    stripped = tmp_path / "raw_only.npz"
    write_npz_log(stripped, topics, dict(src.meta))
    s2 = open_log(stripped)
    cfg, cal = inspection_settings(s2, None, None)
    a = analyze_inspection(s2, cfg, cal)
    b = analyze_inspection(src, cfg, cal)
    assert a.features_from == "recomputed" and b.features_from == "log"
    assert np.array_equal(a.weld, b.weld) and np.allclose(a.w_l, b.w_l)
    assert a.line.axial_ref_m == pytest.approx(b.line.axial_ref_m)


def test_unreadable_logs_fail_clearly(tmp_path, capsys):
    assert main([str(tmp_path / "missing.npz"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "flight.ulg").write_bytes(b"ULog")  # a truncated header
    with pytest.raises(LogReadError, match="not a ULog file"):
        open_log(tmp_path / "flight.ulg").topics()
    write_npz_log(tmp_path / "empty.npz", {"ee": {"t_sample_s": np.zeros(1)}}, {})
    assert main([str(tmp_path / "empty.npz"), "--out", str(tmp_path / "o")]) == 2
    assert "no inspection section" in capsys.readouterr().err


def test_flagged_end_effector_estimates_are_not_used_for_positions(log, tmp_path):
    src = NpzLogSource(log)
    topics = {t: dict(src.topic(t)) for t in src.topics()}
    ee = topics["ee"]
    cfg, cal = inspection_settings(src, None, None)
    first = analyze_inspection(src, cfg, cal).points
    t0 = first.t_s[first.crossing == 0]
    stale = (ee["t_sample_s"] > t0[0] - 1.0) & (ee["t_sample_s"] < t0[-1] + 1.0)
    ee["flags"] = np.where(stale, int(Flag.EE_STALE), int(Flag.MOCAP_REJECTED)).astype(np.uint32)
    write_npz_log(tmp_path / "flagged.npz", topics, dict(src.meta))
    a = analyze_inspection(open_log(tmp_path / "flagged.npz"), cfg, cal)
    assert a.n_ee_unusable == int(stale.sum())
    assert a.points.n_no_pose == t0.size and a.line.n_crossings == 3


def test_the_survey_is_the_logs_or_the_mission_file_given(log, tmp_path, capsys):
    src = NpzLogSource(log)
    topics = {t: dict(src.topic(t)) for t in src.topics()}
    cfg, cal = inspection_settings(src, None, None)
    base = analyze_inspection(src, cfg, cal)
    assert base.site.mission == "pipe_weld" and base.survey.radius_m == 0.2
    # a log from before the site moved to the mission file: inspection.pipe, no survey
    old_meta = {k: v for k, v in src.meta.items() if k != "survey"}
    old_meta["inspection"] = dict(old_meta["inspection"], pipe=dict(src.meta["survey"]["pipe"]))
    write_npz_log(tmp_path / "old.npz", topics, old_meta)
    assert main([str(tmp_path / "old.npz"), "--out", str(tmp_path / "o")]) == 2
    assert "carries no survey" in capsys.readouterr().err
    # ... given its mission file, it is analysed as the log that has it
    mission = tmp_path / "pipe_weld.yaml"
    shipped = ROOT / "config" / "missions" / "pipe_weld.yaml"
    mission.write_text(shipped.read_text())
    old = str(tmp_path / "old.npz")
    assert main([old, "--out", str(tmp_path / "o"), "--mission", str(mission)]) == 0
    data = json.loads((tmp_path / "o" / "weld_map.json").read_text())
    assert data["survey"]["mission_file"] == str(mission)
    assert data["weld_line"]["axial_ref_m"] == pytest.approx(base.line.axial_ref_m)
    # another pipe given: the weld map is in its coordinates (here 10 cm along the axis)
    moved = yaml.safe_load(shipped.read_text())
    moved["pipe"]["center_W_m"] = [1.8, 0.1, 1.2]
    mission.write_text(yaml.safe_dump(moved, sort_keys=False))
    code = main([str(log), "--out", str(tmp_path / "m"), "--mission", str(mission)])
    assert code == 0
    line = json.loads((tmp_path / "m" / "weld_map.json").read_text())["weld_line"]
    assert line["axial_ref_m"] == pytest.approx(base.line.axial_ref_m - 0.1, abs=1e-6)
