"""The paper's case (config/missions/pipe_weld.yaml): 4 axial passes over the side of the
pipe crossing the girth weld, ~110 s of contact; written to the trajectory file, read back,
and every knot checked independently."""

from __future__ import annotations

import numpy as np
import pytest
from independent_checker import check_trajectory

from flightstack.reference.io import read_trajectory, write_trajectory


def test_structure_and_contact_time(mission, plans):
    plan = plans.get("pipe_weld:nocheck", mission, run_check=False)
    names = plan.segment_names
    assert [n for n in names if n.startswith("pass")] == ["pass 1", "pass 2", "pass 3", "pass 4"]
    assert names[0] == "approach hover" and names[-1] == "departure hover"
    assert 100.0 < plan.summary["contact_s"] < 120.0  # the paper: 110 s
    k = plan.knots
    for i, n in enumerate(names):  # each pass spans the region's axial range at one angle
        if n.startswith("pass"):
            msk = k.segment == i
            s, th, _ = plan.pipe.coordinates(
                k.tip[msk] + mission.contact.preload_depth_m * k.n_in[msk]
            )
            assert np.isclose(s.min(), mission.region.axial_range_m[0], atol=1e-6)
            assert np.isclose(s.max(), mission.region.axial_range_m[1], atol=1e-6)
            assert np.ptp(th) < 1e-9
            assert 75.0 <= np.degrees(th[0]) <= 105.0
    assert np.all(np.diff(plan.trajectory.t_s) <= 0.01 + 1e-9)  # >= 100 Hz knots


@pytest.mark.slow
def test_the_papers_plan_passes_the_check_and_the_independent_checker(
    tmp_path, mission, plans, model, robot_cfg, limits, control_cfg
):
    plan = plans.get("pipe_weld", mission)
    assert plan.check is not None and plan.repairs == ()
    f = tmp_path / "pipe_weld.traj.csv"
    write_trajectory(f, plan.trajectory, {"robot": model.name, "source": "test"})
    traj, meta = read_trajectory(f)
    assert meta["robot"] == "othex" and traj.n == plan.trajectory.n
    assert np.array_equal(traj.q_arm, plan.trajectory.q_arm)
    rep = check_trajectory(traj, model, robot_cfg, mission, limits, control_cfg.position)
    print("\n" + "\n".join(f"  {k}: {v:.4g}" for k, v in rep.figures.items()))
    assert rep.violations == []
    s = plan.summary
    assert s["predicted_worst_perpendicularity_deg"] < 10.0 and s["predicted_max_gap_mm"] < 1.0
    assert s["predicted_saturated_steps"] == 0
