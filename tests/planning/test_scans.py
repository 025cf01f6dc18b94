"""Scans of the top, the side and as far under the pipe as the robot reaches: they succeed,
pass the independent checker on every knot, and they need the arm's redundancy: the same
scans with the arm frozen fail (the vehicle cannot tilt that far) or keep less margin."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from conftest import scan_variant
from independent_checker import check_trajectory

from flightstack.planning.errors import PlanningError
from flightstack.planning.planner import Planner

# angle ranges (deg; 0 on the top, 90 the side facing the robot, 180 the bottom); beyond
# ~240 deg the far-bottom side is out of reach (tests/planning/test_infeasible.py)
SCANS = {"top": (-10.0, 10.0), "side": (80.0, 100.0), "under": (215.0, 235.0)}


@pytest.fixture(scope="module", params=list(SCANS))
def scan(request, mission, plans):
    name = request.param
    m = scan_variant(mission, SCANS[name], passes=3)
    return name, m, plans.get(("scan", name), m)


def test_scan_succeeds_and_every_knot_passes_the_independent_checker(
    scan, model, robot_cfg, limits, control_cfg
):
    name, m, plan = scan
    rep = check_trajectory(plan.trajectory, model, robot_cfg, m, limits, control_cfg.position)
    f = rep.figures
    s = plan.summary
    print(
        f"\n{name}: {s['contact_s']:.1f} s contact, margin {f['min_input_margin']:.3f}, "
        f"clearance {f['min_clearance_m'] * 1e3:.0f} mm, "
        f"links {f['min_link_clearance_m'] * 1e3:.0f} mm, predicted perpendicularity "
        f"{s['predicted_worst_perpendicularity_deg']:.2f} deg, "
        f"tracking {s['predicted_max_tracking_mm']:.1f} mm"
    )
    assert rep.violations == []
    assert plan.check is not None and plan.check.violations(_tol(plan)) == []
    assert f["max_knot_interval_s"] <= 0.01 + 1e-9
    # the probe points along the normal; the vehicle stays near level: the arm points it
    assert f["worst_perpendicularity_deg"] < 0.05
    pitch = np.degrees(np.abs(plan.resolution.pitch)).max()
    assert pitch <= 16.0


def _tol(plan):
    from flightstack.planning.check import Tolerances

    return Tolerances(np.radians(10.0), 1e-3, 0.01, 0.025)


def _mid_scan_link_joints(plan) -> np.ndarray:
    k = plan.knots
    mid = plan.stages.piece[plan.stages.n // 2]
    return k.q_link[np.flatnonzero(k.piece == mid)[0]]


def test_frozen_arm_fails_or_loses_margin(scan, mission, model, robot_cfg, control_cfg):
    name, m, plan = scan
    q_frozen = _mid_scan_link_joints(plan)
    with pytest.raises(PlanningError) as e:
        Planner(model, robot_cfg, control_cfg, m).plan(frozen_arm=q_frozen, run_check=False)
    assert e.value.constraint == "input_margin"
    print(f"\n{name}, arm frozen at {np.round(q_frozen, 3).tolist()}: {e.value}")
    # without the margin requirement the frozen arm flies, tilting the vehicle, with less margin
    relaxed = dc.replace(m, tolerances=dc.replace(m.tolerances, min_input_margin=0.0))
    try:
        fz = Planner(model, robot_cfg, control_cfg, relaxed).plan(
            frozen_arm=q_frozen, run_check=False
        )
    except PlanningError as e2:
        # or it cannot fly at all: the propellers out of range somewhere, or the feasible
        # vehicle poses of neighbouring samples do not connect (it would have to jump)
        assert e2.constraint in ("input_margin", "continuity")
        print(f"{name}, arm frozen, margin 0 allowed: still infeasible: {e2}")
        return
    tilt = np.degrees(np.abs(fz.resolution.pitch)).max()
    print(
        f"{name}, arm frozen, margin 0 allowed: min margin {fz.summary['min_input_margin']:.3f} "
        f"(with the arm {plan.summary['min_input_margin']:.3f}), vehicle pitch up to {tilt:.1f} deg"
    )
    assert fz.summary["min_input_margin"] < plan.summary["min_input_margin"] - 0.02
    assert tilt > np.degrees(np.abs(plan.resolution.pitch)).max() + 5.0
