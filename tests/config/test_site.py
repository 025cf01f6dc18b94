"""One description of the site: the mission file's pipe. A stack config that still carries its
own (``inspection.pipe``) is an error naming both files; the SITL launcher refuses a scenario
whose pipe is not the mission's; a plan made for another pipe is refused; the survey record the
logger keeps reads back as the mission's pipe."""

from __future__ import annotations

import dataclasses as dc
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from flightstack.config.inspection import inspection_from_mapping, load_inspection
from flightstack.config.mission import (
    load_mission,
    pipe_text,
    survey_from_mapping,
    survey_record,
)
from flightstack.config.mission_run import MissionRunConfig
from flightstack.config.stack import load_stack
from flightstack.core.validate import ConfigError
from othex_ground.sitl import SiteError, SitlOptions, check_site, run_sitl, site_differences

OLD_PIPE = {  # the example pipe stack.yaml carried before: 0.6 m here, 0.4 m in the mission
    "center_W_m": [1.8, 0.0, 1.2],
    "axis_yaw_rad": 1.5707963,
    "axis_pitch_rad": 0.0,
    "diameter_m": 0.6,
    "length_m": 0.5,
}


def stack_with(tmp_path: Path, repo_root: Path, edit) -> Path:
    data = yaml.safe_load((repo_root / "config/stack.yaml").read_text())
    data["mission"]["mission_file"] = str(repo_root / "config/missions/pipe_weld.yaml")
    edit(data)
    path = tmp_path / "stack.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_the_shipped_stack_config_has_no_pipe_of_its_own(repo_root):
    data = yaml.safe_load((repo_root / "config/stack.yaml").read_text())
    assert "pipe" not in data["inspection"]
    cfg = load_stack(repo_root / "config/stack.yaml")
    assert not hasattr(cfg.inspection, "pipe")


def test_a_stack_config_with_its_own_pipe_names_both_files(tmp_path, repo_root):
    path = stack_with(tmp_path, repo_root, lambda d: d["inspection"].update(pipe=OLD_PIPE))
    mission = repo_root / "config/missions/pipe_weld.yaml"
    with pytest.raises(ConfigError) as e:
        load_stack(path)
    (issue,) = e.value.issues
    assert issue.file == str(path) and issue.key == "inspection.pipe"
    assert str(mission) in issue.message and "remove inspection.pipe" in issue.message
    # and says how the two pipes differ (the weld map used the 0.6 m one)
    assert "diameter_m 0.6 vs 0.4" in issue.message
    # the analysis' --config reads the same file the same way
    with pytest.raises(ConfigError) as e2:
        load_inspection(path)
    assert [(i.file, i.key) for i in e2.value.issues] == [(str(path), "inspection.pipe")]


def test_the_pipe_error_comes_with_the_files_other_errors(tmp_path, repo_root):
    def edit(d):
        d["inspection"]["pipe"] = dict(OLD_PIPE, diameter_m=0.4)  # the same pipe: still an error
        d["inspection"]["thresholds"]["weld_min_cal"] = -1.0
        d["executive"]["base_hz"] = 1

    path = stack_with(tmp_path, repo_root, edit)
    with pytest.raises(ConfigError) as e:
        load_stack(path)
    keys = sorted(i.key for i in e.value.issues)
    assert keys == ["executive.base_hz", "inspection.pipe", "inspection.thresholds.weld_min_cal"]
    pipe = next(i for i in e.value.issues if i.key == "inspection.pipe")
    assert "differ" not in pipe.message  # they agree, but there must be one description


def test_without_a_mission_section_the_error_points_to_the_mission_file_kind(tmp_path, repo_root):
    def edit(d):
        d["inspection"]["pipe"] = OLD_PIPE
        del d["mission"]

    path = stack_with(tmp_path, repo_root, edit)
    with pytest.raises(ConfigError) as e:
        load_stack(path)
    (issue,) = e.value.issues
    assert issue.key == "inspection.pipe" and "kind: mission" in issue.message
    with pytest.raises(ConfigError, match=r"x\.yaml: pipe: the site is described once"):
        inspection_from_mapping(dict(yaml.safe_load(path.read_text())["inspection"]), "x.yaml")


def test_config_check_prints_the_error(tmp_path, repo_root):
    path = stack_with(tmp_path, repo_root, lambda d: d["inspection"].update(pipe=OLD_PIPE))
    out = subprocess.run(
        [sys.executable, "-m", "flightstack.cli", "config", "check", str(path)],
        capture_output=True,
        text=True,
        cwd=repo_root,
    )
    assert out.returncode == 1
    mission = repo_root / "config/missions/pipe_weld.yaml"
    head = f"{path}: inspection.pipe: the site is described once, in the mission file {mission}"
    assert out.stdout.startswith(head), out.stdout


def test_the_survey_record_reads_back_as_the_missions_pipe(repo_root):
    m = load_mission(repo_root / "config/missions/pipe_weld.yaml")
    rec = survey_record(m, "config/missions/pipe_weld.yaml")
    back = survey_from_mapping(yaml.safe_load(yaml.safe_dump(rec)), "log: meta.survey")
    assert back.pipe == m.pipe and back.site == m.site and back.mission == "pipe_weld"
    bad = dict(rec, pipe=dict(rec["pipe"], diameter_m=-0.3))
    with pytest.raises(ConfigError, match=r"log: meta.survey: pipe.diameter_m: value -0.3"):
        survey_from_mapping(bad, "log: meta.survey")


# ---- the SITL launcher: the scenario's world against the mission's survey -----------------


def _scenario(tmp_path: Path, **pipe) -> Path:
    """The nominal scenario, resolved, with ``pipe`` changed."""
    from othex_ground.sitl_log import resolved_scenario_text

    sc = yaml.safe_load(resolved_scenario_text("nominal"))
    sc["pipe"].update(pipe)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(sc, sort_keys=False))
    return path


@pytest.fixture
def opts(repo_root, monkeypatch):
    monkeypatch.chdir(repo_root)  # the stack config's mission_file is from the cwd

    def make(scenario: str, **kw) -> SitlOptions:
        return SitlOptions(
            scenario=scenario,
            seed=None,
            duration_s=1.0,
            realtime=False,
            stack_path=repo_root / "config/stack.yaml",
            robot_path=repo_root / "config/robot/othex.yaml",
            **kw,
        )

    return make


def test_the_shipped_scenarios_simulate_the_shipped_missions_pipe(opts, repo_root):
    for name in ("nominal", "wind_6mps", "mocap_noisy", "mocap_30hz"):
        site = check_site(opts(name))
        assert site.differences == () and site.mission_path == Path(
            "config/missions/pipe_weld.yaml"
        )


def test_sitl_refuses_a_scenario_whose_pipe_is_not_the_missions(opts, tmp_path):
    sc = _scenario(tmp_path, diameter_m=0.3, axis_yaw_rad=0.5)
    with pytest.raises(SiteError) as e:
        check_site(opts(str(sc)))
    msg = str(e.value)
    assert str(sc) in msg and "config/missions/pipe_weld.yaml" in msg
    assert "pipe.diameter_m 0.4 vs 0.3" in msg and "pipe.axis_yaw_rad 1.5708 vs 0.5" in msg
    # on purpose (a survey-error test): it flies, and the differences are kept
    site = check_site(opts(str(sc), survey_error=True))
    assert len(site.differences) == 2
    # the launcher stops before starting anything, exit code 2
    assert run_sitl(opts(str(sc)), tmp_path / "run") == 2
    assert not (tmp_path / "run").exists()


def test_site_differences_tolerances_and_angle_wrap(repo_root):
    m = load_mission(repo_root / "config/missions/pipe_weld.yaml")
    same = dict(OLD_PIPE, diameter_m=0.4)
    assert site_differences(m, {"pipe": same}) == []
    # a yaw written to more digits, or a full turn away, is the same pipe frame
    assert site_differences(m, {"pipe": dict(same, axis_yaw_rad=np.pi / 2)}) == []
    assert site_differences(m, {"pipe": dict(same, axis_yaw_rad=np.pi / 2 - 2 * np.pi)}) == []
    # the axis reversed is another pipe frame (axial positions change sign)
    assert site_differences(m, {"pipe": dict(same, axis_yaw_rad=-np.pi / 2)}) != []
    # 2 mm off is not the surveyed pipe; 0.5 mm is
    assert site_differences(m, {"pipe": dict(same, center_W_m=[1.8, 0.002, 1.2])}) != []
    assert site_differences(m, {"pipe": dict(same, center_W_m=[1.8, 0.0005, 1.2])}) == []
    assert site_differences(m, {"pipe": dict(same, length_m="long")}) == [
        "pipe.length_m: missing or not a number in the scenario"
    ]
    # the floor: the simulator's is z = 0
    high = dc.replace(m, site=dc.replace(m.site, ground_z_m=0.3))
    assert [d.split()[0] for d in site_differences(high, {"pipe": same})] == ["site.ground_z_m"]


# ---- a plan made for another pipe ----------------------------------------------------------


def test_a_plan_for_another_pipe_is_refused(tmp_path, repo_root):
    from flightstack.config.robot import load_robot
    from flightstack.model.robot_model import build_model
    from flightstack.reference import generators as gen
    from flightstack.reference.io import write_trajectory
    from flightstack.tasks.mission import MissionSetupError, load_plan

    mission = load_mission(repo_root / "config/missions/pipe_weld.yaml")
    model = build_model(load_robot(repo_root / "config/robot/othex.yaml"))
    a = gen.Waypoint.of([0.8, 0.0, 1.3], q_arm=[1.5708, 1.0])
    tr = gen.hover(model, a, 2.0, 100.0, 0)
    run = load_stack(repo_root / "config/stack.yaml").mission
    other = dc.replace(mission.pipe, diameter_m=0.3)

    class Ctx:
        def model(self):
            return model

    def plan_for(pipe) -> MissionRunConfig:
        path = tmp_path / f"plan_{pipe.diameter_m}.csv"
        write_trajectory(path, tr, {"mission": mission.name, "pipe": pipe_text(pipe)})
        return dc.replace(run, plan_file=str(path))

    ok = load_plan(plan_for(mission.pipe), mission, Ctx())
    assert ok.trajectory.duration_s == pytest.approx(tr.duration_s)
    with pytest.raises(MissionSetupError, match=r"planned for the pipe .*diameter_m=0.3.*plan it"):
        load_plan(plan_for(other), mission, Ctx())
