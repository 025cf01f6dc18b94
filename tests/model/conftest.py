from __future__ import annotations

from pathlib import Path

import pytest

from flightstack.config.robot import load_robot
from flightstack.model.robot_model import build_model

ROBOT_YAML = Path(__file__).resolve().parents[2] / "config" / "robot" / "othex.yaml"


@pytest.fixture(scope="session")
def model():
    return build_model(load_robot(ROBOT_YAML))
