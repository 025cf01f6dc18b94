"""Another site, flown end to end in lockstep SITL: a 0.3 m pipe at another place, its axis at
another yaw, and a mission for it planned by the stack's own planner at start-up. The weld map
and the report must be in that pipe's coordinates (the survey the mission file gives, which
the flight log keeps), and find the weld where the simulator put it."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import yaml
from mission_harness import ROOT, fly

from flightstack.config.mission import load_mission
from othex_ground.analyze import analyze, open_log

pytestmark = pytest.mark.slow

# The site: the axis turned to 126 deg (neither along x_W nor y_W), the pipe 1.7 m from the
# take-off point with its +y_P side (angle +90 deg, 9 o'clock) facing it, the axis at 1.0 m.
YAW = 2.2
RADIUS = 0.15
LENGTH = 0.6
DIST = 1.7
Y_P = (-math.sin(YAW), math.cos(YAW))  # the side facing the robot (y_P, horizontal)
CENTER = [round(-DIST * Y_P[0], 4), round(-DIST * Y_P[1], 4), 1.0]
PIPE = {
    "center_W_m": CENTER,
    "axis_yaw_rad": YAW,
    "axis_pitch_rad": 0.0,
    "diameter_m": 2 * RADIUS,
    "length_m": LENGTH,
}
# The true weld: 5 cm on the -x_P side of the centre, oblique (normal pitched and turned).
WELD = {"axial_position_m": -0.05, "normal_yaw_rad": 0.03, "normal_pitch_rad": 0.06}
# Hover 0.95 m in front of the axis (0.8 m from the surface, as the paper's mission), facing it.
HOVER = {
    "p_W_R_m": [round(CENTER[0] + 0.95 * Y_P[0], 4), round(CENTER[1] + 0.95 * Y_P[1], 4), 1.1],
    "yaw_rad": round(YAW - 0.5 * math.pi, 6),
}
MISSION = {"name": "other_site", "pipe": PIPE, "approach": HOVER, "departure": HOVER}


def true_axial_m(angle_rad: np.ndarray) -> np.ndarray:
    """Axial position of the simulator's weld plane on the pipe surface at ``angle``, from the
    scenario's numbers: the plane through (a, 0, 0)_P with normal Rz(ny) Ry(np) x_P; the surface
    point (s, r sin th, r cos th)_P (angle = atan2(y_P, z_P))."""
    a, ny, npi = WELD["axial_position_m"], WELD["normal_yaw_rad"], WELD["normal_pitch_rad"]
    n = np.array([math.cos(ny) * math.cos(npi), math.sin(ny) * math.cos(npi), -math.sin(npi)])
    th = np.asarray(angle_rad)
    return a - RADIUS * (n[1] * np.sin(th) + n[2] * np.cos(th)) / n[0]


def to_pipe(p_W: np.ndarray) -> np.ndarray:
    """Points in W to the true pipe frame P (R_W_P = Rz(yaw), the axis horizontal)."""
    c, s = math.cos(YAW), math.sin(YAW)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return (np.asarray(p_W) - CENTER) @ R


def test_a_mission_for_another_pipe_maps_the_weld_in_its_coordinates(tmp_path):
    f = fly(
        tmp_path,
        passes=2,
        mission=MISSION,
        axial_range=(-0.11, 0.01),
        scenario={"pipe": PIPE, "weld": WELD},
        duration_s=200.0,
    )
    m = f.metrics
    assert f.rc == 0 and m["outcome"] == "completed", m
    assert m["contact_ratio"] >= 0.99 and m["perpendicularity_max_deg"] <= 10.0
    assert m["weld_passes_expected"] == 2 and m["weld_passes_detected"] == 2

    # The run's folder keeps the survey it flew: the mission file's copy, and the log's record.
    flown = load_mission(f.run_dir / "mission.yaml")
    assert flown.name == "other_site" and list(flown.pipe.center_W_m) == CENTER
    log = open_log(f.run_dir / "log.ulg")
    assert log.meta["survey"]["pipe"] == PIPE
    assert "pipe" not in log.meta["inspection"]  # the stack config has no pipe of its own

    # The weld map is in this pipe's coordinates, and the weld where the simulator put it.
    wm = json.loads((f.run_dir / "weld_map.json").read_text())
    survey = {k: wm["survey"][k] for k in PIPE}
    assert survey == PIPE and wm["survey"]["mission"] == "other_site"
    line = wm["weld_line"]
    assert line is not None and line["crossings"] == 2, wm["weld_line_problem"]
    th = np.radians([p["angle_deg"] for p in line["along_arc"]])
    axial = np.array([p["axial_m"] for p in line["along_arc"]])
    assert np.max(np.abs(axial - true_axial_m(th))) <= 0.004  # 4 mm everywhere on the arc
    assert 80.0 <= line["angle_ref_deg"] <= 100.0 and 8.6 <= line["clock_ref_h"] <= 9.4
    # ... the points on the true surface of this pipe (radius 150 mm), where it is in W
    for p in line["along_arc"]:
        q = to_pipe(np.array(p["p_W_m"]))
        assert math.hypot(q[1], q[2]) == pytest.approx(RADIUS, abs=1e-9)  # on the survey
        assert abs(q[0] - true_axial_m(math.atan2(q[1], q[2]))) <= 0.004
    with (f.run_dir / "weld_points.csv").open() as fh:
        pts = list(csv.DictReader(fh))
    xyz = np.array([[float(r[k]) for k in ("x_W_m", "y_W_m", "z_W_m")] for r in pts])
    q = to_pipe(xyz)
    assert np.all(np.abs(np.hypot(q[:, 1], q[:, 2]) - RADIUS) <= 2e-5)  # CSV: 10 um digits
    assert np.all(np.abs(q[:, 0]) <= 0.5 * LENGTH)
    assert np.allclose(q[:, 0], [float(r["axial_m"]) for r in pts], atol=2e-5)
    # every weld sample within the bead's half-width (6 mm) plus the estimate's error of the weld
    assert np.percentile(np.abs(q[:, 0] - true_axial_m(np.arctan2(q[:, 1], q[:, 2]))), 95) <= 0.01
    report = (f.run_dir / "report.md").read_text()
    assert "Survey (the pipe of mission `other_site`" in report and "diameter 300 mm" in report

    # analyze with the wrong survey given explicitly: the weld map follows the file it is given
    # (here the paper's 0.4 m pipe elsewhere), so the coordinates really come from the survey
    other = tmp_path / "paper_pipe.yaml"
    paper = yaml.safe_load((f.run_dir / "mission.yaml").read_text())
    paper["pipe"] = yaml.safe_load((ROOT / "config/missions/pipe_weld.yaml").read_text())["pipe"]
    other.write_text(yaml.safe_dump(paper, sort_keys=False))
    wrong = analyze(log, tmp_path / "wrong", mission_path=other).weld_map
    assert wrong["survey"]["diameter_m"] == 0.4 and wrong["survey"]["mission_file"] == str(other)
    assert wrong["weld_points"]["count"] < wm["weld_points"]["count"] or (
        abs(wrong["weld_line"]["axial_ref_m"] - line["axial_ref_m"]) > 0.05
    )
