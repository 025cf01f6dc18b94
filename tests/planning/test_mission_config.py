"""The mission schema: the shipped mission is valid; bad missions name the file and the key."""

from __future__ import annotations

import pytest
import yaml
from conftest import MISSION

from flightstack.config import check_file
from flightstack.config.mission import load_mission
from flightstack.core.validate import ConfigError


def _write(tmp_path, edit):
    data = yaml.safe_load(MISSION.read_text())
    edit(data)
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_the_papers_mission_is_valid_and_has_no_weld():
    assert check_file(MISSION) == []
    m = load_mission(MISSION)
    assert m.pattern.passes == 4 and m.pattern.direction == "axial"

    def keys(d):
        for k, v in d.items():
            yield k
            if isinstance(v, dict):
                yield from keys(v)

    # the weld's position is for the inspection to find: no key of the mission holds it
    assert not [k for k in keys(yaml.safe_load(MISSION.read_text())) if "weld" in k]


@pytest.mark.parametrize(
    ("edit", "key", "text"),
    [
        (
            lambda d: d["contact"].update(sliding_speed_m_s=-0.01),
            "contact.sliding_speed_m_s",
            "out of range",
        ),
        (lambda d: d["region"].update(axial_range_m=[-0.1, 0.3]), "", "leaves the pipe"),
        (lambda d: d["pattern"].update(spacing_m=0.05), "", "more than the region"),
        (lambda d: d["pattern"].update(spacing_m=0.01), "", "unscanned"),
        (
            lambda d: d["region"].update(angular_range_deg=[100, 80]),
            "region",
            "expected min <= max",
        ),
        (lambda d: d["planner"]["check"].update(physics_rate_hz=600.0), "", "multiple"),
        (
            lambda d: d["tolerances"].update(perpendicular_deg=10),
            "tolerances.perpendicular_deg",
            "unknown key",
        ),
        (lambda d: d["contact"].pop("friction_coeff"), "contact.friction_coeff", "missing key"),
    ],
)
def test_bad_missions_name_the_key(tmp_path, edit, key, text):
    p = _write(tmp_path, edit)
    with pytest.raises(ConfigError) as e:
        load_mission(p)
    msg = str(e.value)
    assert str(p) in msg and key in msg and text in msg
