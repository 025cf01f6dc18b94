"""The randomized campaign's sampler and report (``tools/experiments --random``): the draws keep
to the documented ranges, make files the simulator and the stack accept for one site, come back
identical from the seed and the draw's index (and from a draw's folder), and the report counts
the criteria of issue 18 over the planned draws, the refused ones apart. No flight here (the
one short flight is in test_campaign_cluster.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from firmware_sim.config import load_scenario
from flightstack.config.mission import load_mission
from othex_ground import campaign as cp
from othex_ground.sitl import site_differences

ROOT = Path(__file__).resolve().parents[2]
N = 150


@pytest.fixture(scope="module")
def base():
    return cp.base_files(ROOT)


@pytest.fixture(scope="module")
def draws(base):
    return [cp.make_draw(11, k, base) for k in range(N)]


def _within(v, lo, hi) -> bool:
    return all(lo - 1e-9 <= x <= hi + 1e-9 for x in np.ravel(v))


def test_every_drawn_parameter_is_in_its_documented_range(draws):
    for d in draws:
        for name, (lo, hi, _, _) in cp.RANGES.items():
            assert _within(d.params[name], lo, hi), (d.index, name, d.params[name])
    # ... and the draws cover the ranges (uniform: 150 draws reach each end's 10 %)
    for name, (lo, hi, _, _) in cp.RANGES.items():
        vals = np.concatenate([np.ravel(d.params[name]) for d in draws])
        assert vals.min() <= lo + 0.1 * (hi - lo) and vals.max() >= hi - 0.1 * (hi - lo), name
    assert {d.params["region.passes"] for d in draws} == {2, 3, 4}


def test_the_scenario_simulates_what_was_drawn(draws, base):
    sc0, _, weld_threshold_u = base
    assert weld_threshold_u == pytest.approx(1.4)  # stack.yaml's 1.4 cal, 1 u per cal here
    for d in draws:
        p, s = d.params, d.scenario
        pert, moc, wind, ec = s["perturbations"], s["mocap"], s["wind"], s["ec"]
        assert pert["vehicle_mass_scale"] == p["robot.vehicle_mass_scale"]
        assert pert["vehicle_com_offset_R_m"] == p["robot.com_offset_m"]
        assert pert["thrust_coeff_scale"] == p["robot.thrust_coeff_scale"]
        assert pert["arm_stiffness_scale"] == p["robot.arm_stiffness_scale"]
        assert pert["tip_friction"] == p["robot.tip_friction"]
        assert moc["rate_hz"] == p["lab.mocap_rate_hz"] and moc["rate_hz"] % 1 == 0
        assert moc["occlusion_s"] == 0.2
        assert moc["occlusion_rate_per_s"] == p["lab.mocap_occlusion_rate_per_s"]
        assert wind["mean_speed_m_s"] == p["lab.wind_mean_m_s"] <= 6.0
        assert wind["gust_std_m_s"] <= 2.0
        # the weld signature 1.6x to the nominal 4 u over the 1.4 u threshold
        assert 1.6 * 1.4 - 1e-3 <= ec["weld_peak"] <= 4.0 + 1e-3
        assert sc0["ec"]["noise"] <= ec["noise"] <= 3 * sc0["ec"]["noise"] + 1e-6
        assert ec["drift_walk_per_sqrt_s"] <= 3 * sc0["ec"]["drift_walk_per_sqrt_s"] + 1e-6
        assert s["seed"] == p["sim_seed"] and s["faults"] == []
        # what has no range stays nominal
        assert pert["arm_mass_scale"] == sc0["perturbations"]["arm_mass_scale"]
        assert s["imu"] == sc0["imu"] and s["initial"] == sc0["initial"]


def test_the_site_is_one_pipe_with_its_region_and_weld_where_the_ranges_say(draws):
    """Checked from the files' numbers alone, with the simulator's weld plane."""
    for d in draws:
        pipe, m = d.scenario["pipe"], d.mission
        assert pipe == m["pipe"]
        r, half = 0.5 * pipe["diameter_m"], 0.5 * pipe["length_m"]
        assert 0.8 <= pipe["center_W_m"][2] <= 2.0
        assert abs(pipe["axis_pitch_rad"]) <= math.radians(10.0) + 1e-9
        # the +y_P side (angle 90 deg) faces the take-off point at the origin
        yaw = pipe["axis_yaw_rad"]
        y_p = np.array([-math.sin(yaw), math.cos(yaw)])
        to_origin = -np.array(pipe["center_W_m"][:2])
        assert to_origin @ y_p == pytest.approx(np.linalg.norm(to_origin), rel=1e-3)
        # the region: between the top and that side, away from the pipe's ends
        a0, a1 = m["region"]["axial_range_m"]
        t0, t1 = m["region"]["angular_range_deg"]
        assert -1e-9 <= t0 < t1 <= 90.0 + 1e-9
        assert -half + 0.05 - 1e-9 <= a0 < a1 <= half - 0.05 + 1e-9
        # the weld crosses every pass inside the region, at least 2 cm from its ends
        w = d.scenario["weld"]
        ny, npi = w["normal_yaw_rad"], w["normal_pitch_rad"]
        n = np.array([math.cos(ny) * math.cos(npi), math.sin(ny) * math.cos(npi), -math.sin(npi)])
        assert math.degrees(math.acos(n[0])) <= 15.0 + 1e-3  # oblique up to 15 deg
        th = np.radians(np.linspace(t0, t1, 50))
        s = w["axial_position_m"] - r * (n[1] * np.sin(th) + n[2] * np.cos(th)) / n[0]
        assert np.all(s >= a0 + 0.02 - 1e-6) and np.all(s <= a1 - 0.02 + 1e-6), d.index
        # the hover poses: in front of the facing side, facing the pipe
        hov = np.array(m["approach"]["p_W_R_m"])
        assert (hov[:2] - pipe["center_W_m"][:2]) @ y_p == pytest.approx(r + 0.8, abs=1e-3)
        heading = np.array([math.cos(m["approach"]["yaw_rad"]), math.sin(m["approach"]["yaw_rad"])])
        assert heading @ -y_p == pytest.approx(1.0, abs=1e-5)


def test_the_files_load_in_the_simulator_and_the_stack_as_one_site(tmp_path, base):
    stack_text = (ROOT / "config/stack.yaml").read_text()
    for k in range(12):
        d = cp.make_draw(3, k, base)
        folder = tmp_path / d.name
        folder.mkdir()
        for name, text in cp.draw_files(d, stack_text).items():
            (folder / name).write_text(text)
        sim = load_scenario(folder / "scenario.yaml")  # strict: every key, every range
        assert sim.mocap.occlusion_rate_per_s == d.params["lab.mocap_occlusion_rate_per_s"]
        mission = load_mission(folder / "mission.yaml")
        assert mission.pattern.passes == d.params["region.passes"]
        scenario = yaml.safe_load((folder / "scenario.yaml").read_text())
        assert site_differences(mission, scenario) == []


def test_a_draw_comes_back_identical_from_its_seed_and_index(base, draws):
    again = [cp.make_draw(11, k, base) for k in (0, 7, 149)]
    for d in again:
        ref = draws[d.index]
        assert (d.params, d.scenario, d.mission) == (ref.params, ref.scenario, ref.mission)
    # another seed or index: another draw
    assert cp.make_draw(12, 0, base).params != draws[0].params
    assert draws[1].params != draws[0].params
    assert len({json.dumps(d.params, sort_keys=True) for d in draws}) == N


def _files(folder: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(folder.iterdir()) if p.is_file()}


def test_the_replay_command_and_the_folder_give_the_same_draw(tmp_path):
    assert cp.main(["--random", "6", "--seed", "5", "--dry-run", "--out", str(tmp_path / "a")]) == 0
    cmd = [*cp.replay_command(5, 4).split()[1:], "--dry-run", "--out", str(tmp_path / "b")]
    assert cp.main(cmd) == 0
    assert _files(tmp_path / "b/draw-004") == _files(tmp_path / "a/draw-004")
    assert not (tmp_path / "b/draw-000").exists()
    # the folder's draw.json replays it too, and is checked against a new draw
    replay = ["--replay", str(tmp_path / "a/draw-004"), "--dry-run", "--out", str(tmp_path / "c")]
    assert cp.main(replay) == 0
    assert _files(tmp_path / "c/draw-004") == _files(tmp_path / "a/draw-004")
    info = json.loads((tmp_path / "a/draw-004/draw.json").read_text())
    info["params"]["pipe.diameter_m"] += 0.01
    (tmp_path / "a/draw-004/draw.json").write_text(json.dumps(info))
    assert cp.main(replay) == 2  # not the draw this code makes: refused, not flown
    # through tools/experiments' entry point as well; --draw asks for --random 1
    from othex_ground import experiments

    assert experiments.main(["--random", "2", "--seed", "5", "--draw", "1", "--dry-run"]) == 2


def _result(k: int, status: str, metrics: dict | None = None, reason: str = "") -> dict:
    failed = cp.failed_criteria(metrics) if metrics is not None else []
    return {"name": f"draw-{k:03d}", "status": status, "reason": reason or ", ".join(failed),
            "metrics": metrics, "failed": failed, "wall_s": 100.0}  # fmt: skip


GOOD = {
    "outcome": "completed",
    "contact_ratio": 0.995,
    "perpendicularity_max_deg": 6.0,
    "weld_passes_detected": 3,
    "weld_passes_expected": 3,
    "weld_rms_error_mm": 2.0,
    "min_clearance_mm": 120.0,
    "max_gap_mm": 0.5,
}


def test_the_criteria_of_item_3():
    assert cp.failed_criteria(GOOD) == []
    assert cp.failed_criteria({**GOOD, "weld_passes_detected": 4}) == ["weld_crossings"]  # spurious
    assert cp.failed_criteria({**GOOD, "weld_passes_detected": 2}) == ["weld_crossings"]  # missed
    assert cp.failed_criteria({**GOOD, "contact_ratio": 0.979}) == ["contact"]
    assert cp.failed_criteria({**GOOD, "perpendicularity_max_deg": 10.5}) == ["perpendicularity"]
    assert cp.failed_criteria({**GOOD, "weld_rms_error_mm": None}) == ["weld_rms"]
    assert cp.failed_criteria({**GOOD, "min_clearance_mm": -3.0}) == ["no_strike"]
    assert cp.failed_criteria({**GOOD, "outcome": "aborted: contact lost"}) == ["completed"]
    assert cp.failed_criteria(None) == [c.key for c in cp.CRITERIA]


def test_the_report_rates_the_planned_draws_and_counts_the_refused_apart(base):
    draws = {k: cp.make_draw(2, k, base) for k in range(4)}
    results = {
        0: _result(0, "passed", GOOD),
        1: _result(1, "failed", {**GOOD, "contact_ratio": 0.95, "weld_passes_detected": 2}),
        2: _result(2, "refused", None, "infeasible: input margin 0.02 below 0.10 at pass 2"),
        3: _result(3, "error", None, "sitl exit 1, no metrics.json"),
    }
    thr = cp.throughput(list(results.values()), 3600.0, 2)
    assert thr["runs_per_hour"] == pytest.approx(4.0) and thr["runs_per_hour_per_worker"] == 2.0
    header = {"seed": 2, "created": "now", "where": "local", "command": "x", "throughput": thr}
    md = cp.render(draws, results, header)
    assert "Planned 3 of 4; refused by the planner 1" in md
    assert "| contact_ratio ≥ 0.98 | 1/3 | 33 % |" in md
    assert "| outcome = completed | 2/3 | 67 % |" in md
    assert "| **all of them** | **1/3** | **33 %** |" in md
    assert "- draw 2: infeasible: input margin 0.02 below 0.10 at pass 2" in md
    assert "4.00 runs/hour, 2.00 runs/hour per worker (2 worker(s))" in md
    worst = md.split("## Worst draws")[1]
    assert worst.index("### draw 3") < worst.index("### draw 1")  # all criteria failed first
    assert "### draw 0" not in worst and "### draw 2" not in worst
    assert f"replay: `{cp.replay_command(2, 1)}`" in worst


def test_the_report_is_rebuilt_from_the_draws_folders(tmp_path):
    assert cp.main(["--random", "3", "--seed", "9", "--dry-run", "--out", str(tmp_path)]) == 0
    (tmp_path / "draw-000/result.json").write_text(json.dumps(_result(0, "passed", GOOD)))
    bad = {**GOOD, "outcome": "aborted: contact lost", "contact_ratio": 0.6}
    (tmp_path / "draw-002/result.json").write_text(json.dumps(_result(2, "failed", bad)))
    assert cp.main(["--report-campaign", str(tmp_path)]) == 0
    md = (tmp_path / "campaign.md").read_text()
    assert "2 draw(s)" in md and "| **all of them** | **1/2** | **50 %** |" in md
    assert "### draw 2: failed (completed, contact)" in md
    doc = json.loads((tmp_path / "campaign.json").read_text())
    assert [r["replay"] for r in doc["results"]] == [
        cp.replay_command(9, 0),
        cp.replay_command(9, 2),
    ]
