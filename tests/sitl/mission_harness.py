"""Fly a (short) inspection mission in lockstep SITL, with faults, and read what happened.

The mission is ``config/missions/pipe_weld.yaml`` cut to one shorter pass (the failsafe tests
need the vehicle in contact, not the whole raster), or another site merged into it; the
scenario is ``nominal`` resolved, with the faults and changes of the test (a pipe that is not
the mission's only with ``survey_error``: the launcher refuses it otherwise); the stack is
``config/stack.yaml`` with the test's changes. The run goes through
``othex_ground.sitl.run_sitl``, as ``tools/sitl`` does, and the test reads the run's
``metrics.json`` and ``log.ulg`` (its ``truth`` topic and events).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from othex_ground.analyze.logsource import open_log
from othex_ground.sitl import SitlOptions, run_sitl
from othex_ground.sitl_log import resolved_scenario_text

ROOT = Path(__file__).resolve().parents[2]


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def short_mission(
    path: Path, passes: int = 1, axial_range=(-0.02, 0.10), over: dict | None = None
) -> Path:
    """``pipe_weld.yaml`` with ``over`` merged in (another site: its pipe, hover poses), cut
    to ``passes`` passes over ``axial_range`` on the side of the pipe facing the robot."""
    m = yaml.safe_load((ROOT / "config/missions/pipe_weld.yaml").read_text())
    m = _merge(m, over or {})
    m["pattern"]["passes"] = passes
    m["region"]["axial_range_m"] = list(axial_range)
    # the side facing the robot, as wide as the passes (the mission check wants it covered)
    half_deg = math.degrees((passes - 1) * m["pattern"]["spacing_m"] / m["pipe"]["diameter_m"])
    m["region"]["angular_range_deg"] = [90.0 - half_deg, 90.0 + half_deg]
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    return path


@dataclass
class Flight:
    rc: int
    metrics: dict
    truth: dict[str, np.ndarray]
    events: list[tuple[float, str, str]]  # (t, source, text)
    mission: dict[str, np.ndarray]
    run_dir: Path

    def event_time(self, text: str) -> float:
        for t, _, e in self.events:
            if text in e:
                return t
        raise AssertionError(f"no event containing {text!r}: {[e for _, _, e in self.events]}")

    def truth_after(self, t_s: float) -> dict[str, np.ndarray]:
        sel = self.truth["t_pub_s"] >= t_s
        return {k: v[sel] for k, v in self.truth.items()}


def fly(
    out: Path,
    faults: list[dict] = (),
    stack: dict | None = None,
    scenario: dict | None = None,
    passes: int = 1,
    duration_s: float = 150.0,
    realtime: bool = False,
    mission: dict | None = None,
    axial_range=(-0.02, 0.10),
    survey_error: bool = False,
) -> Flight:
    """``mission``: merged into the mission file (another site); ``survey_error``: fly a
    scenario whose pipe is not the mission's (the SITL launcher refuses it otherwise)."""
    out.mkdir(parents=True, exist_ok=True)
    mission = short_mission(out / "mission.yaml", passes, axial_range, mission)
    sc = yaml.safe_load(resolved_scenario_text("nominal"))
    sc = _merge(sc, scenario or {})
    sc["faults"] = list(faults)
    (out / "scenario.yaml").write_text(yaml.safe_dump(sc, sort_keys=False))
    st = yaml.safe_load((ROOT / "config/stack.yaml").read_text())
    st = _merge(st, {"mission": {"mission_file": str(mission)}})
    st = _merge(st, stack or {})
    (out / "stack_in.yaml").write_text(yaml.safe_dump(st, sort_keys=False))
    run_dir = out / "run"
    rc = run_sitl(
        SitlOptions(
            scenario=str(out / "scenario.yaml"),
            seed=None,
            duration_s=duration_s,
            realtime=realtime,
            stack_path=out / "stack_in.yaml",
            robot_path=ROOT / "config/robot/othex.yaml",
            survey_error=survey_error,
        ),
        run_dir,
    )
    if rc == 2 and not (run_dir / "metrics.json").exists():
        raise AssertionError(f"the SITL run was refused (exit 2): see the test's stderr ({out})")
    metrics = json.loads((run_dir / "metrics.json").read_text())
    log = open_log(run_dir / "log.ulg")
    ev = log.topic("events")
    events = [
        (float(t), str(s), str(x))
        for t, s, x in zip(ev["t_pub_s"], ev["source"], ev["text"], strict=True)
    ]
    truth = {k: np.asarray(v) for k, v in log.topic("truth").items()}
    mission_topic = {k: np.asarray(v) for k, v in log.topic("mission").items()}
    return Flight(rc, metrics, truth, events, mission_topic, run_dir)
