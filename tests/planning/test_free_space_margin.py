"""A free-space motion whose poses keep the input margin but whose accelerations eat into it
is slowed until it keeps it, instead of refusing the site (the campaign's refusals at the
edge of the requirement: seed 1 draw 8, 0.099 < 0.100 at the approach)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from flightstack.config.control import load_control
from flightstack.config.mission import load_mission
from flightstack.config.robot import load_robot
from flightstack.model.robot_model import build_model
from flightstack.planning import planner as pl
from flightstack.planning.errors import PlanningError
from othex_ground import campaign as cp

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def edge_case(tmp_path_factory):
    draw = cp.make_draw(1, 8, cp.base_files(ROOT))
    path = tmp_path_factory.mktemp("draw") / "mission.yaml"
    path.write_text(yaml.safe_dump(draw.mission, sort_keys=False))
    robot = load_robot(ROOT / "config/robot/othex.yaml")
    return build_model(robot), robot, load_control(ROOT / "config/stack.yaml"), load_mission(path)


def test_the_approach_is_slowed_until_it_keeps_the_margin(edge_case):
    plan = pl.Planner(*edge_case).plan(run_check=False)
    assert float(plan.figures.margin.min()) >= plan.requirements.min_input_margin


def test_without_the_slow_down_the_site_is_refused(edge_case, monkeypatch):
    """The case is a real one: the approach at full speed breaks the margin."""
    monkeypatch.setattr(pl, "FREE_SPACE_SEGMENTS", ())
    with pytest.raises(PlanningError, match="input_margin"):
        pl.Planner(*edge_case).plan(run_check=False)
