"""The control-aware check: the stack's controller on the nominal elastic robot. It holds a
hover, the fast-forward over settled rigid translations changes nothing it predicts, its
rates are fine enough, and it does catch a plan the propellers cannot fly."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from conftest import scan_variant

from flightstack.control.params import control_params
from flightstack.model.arm import ee_pose_W
from flightstack.model.elastic import motor_side_joints
from flightstack.model.planar import arm_gravity_torque, arm_plane
from flightstack.model.so3 import rot_from_rpy, rot_to_quat
from flightstack.planning import check as chk
from flightstack.planning.pipe import Pipe
from flightstack.reference.trajectory import Trajectory

TOL = chk.Tolerances(np.radians(10.0), 1e-3, 0.01, 0.025)


def _pipe(m):
    p = m.pipe
    return Pipe.from_survey(
        p.center_W_m, p.axis_yaw_rad, p.axis_pitch_rad, p.diameter_m, p.length_m
    )


def _hover_traj(model, R, q_link, p=(0.5, 0.0, 1.5), seconds=8.0):
    """A hover knot sequence with the servo-side joints that hold the sagging arm at q_link."""
    ap = arm_plane(model)
    q_servo = motor_side_joints(model, q_link, arm_gravity_torque(ap, R, q_link))
    n = int(seconds * 100) + 1
    p_E, R_E = ee_pose_W(model, np.array(p), R, q_link)
    one = np.ones((n, 1))
    z3 = np.zeros((n, 3))
    return Trajectory(
        t_s=np.linspace(0.0, seconds, n), p_W_R=one * p, v_W_R=z3, a_W_R=z3,
        q_W_R=one * rot_to_quat(R), omega_R=z3, domega_R=z3, q_arm=one * q_servo,
        dq_arm=np.zeros((n, 2)), p_W_E=one * p_E, q_W_E=one * rot_to_quat(R_E),
        q_W_I=one * [1.0, 0, 0, 0], in_contact=np.zeros(n, bool), segment=np.zeros(n, int),
    )  # fmt: skip


def _sim(model, control_cfg, mission, traj, q_link, ctl=100.0, phys=200.0, ff=False):
    return chk.simulate(
        model, control_params(control_cfg), _pipe(mission), 0.3, traj, q_link, ctl, phys, ff,
        np.array([], dtype=int), np.array([0]),
    )  # fmt: skip


def test_hover_settles_on_the_nominal(model, control_cfg, mission):
    """Arm stretched forward (the largest sag): the controller's gravity terms use the servo
    side, so the attitude integral takes a few seconds, then the tip sits on its reference."""
    q = np.array([1.6, -0.3])
    res = _sim(model, control_cfg, mission, _hover_traj(model, np.eye(3), q), q)
    late = res.t_s > res.t_s[-1] - 2.0
    print(f"\nhover: tip error at start {res.tracking_m[:300].max() * 1e3:.2f} mm, settled "
          f"{res.tracking_m[late].max() * 1e3:.3f} mm")  # fmt: skip
    assert res.tracking_m[late].max() < 5e-4
    assert not res.saturated.any() and res.margin.min() > 0.1


def test_check_catches_what_the_propellers_cannot_fly(model, control_cfg, mission):
    """A hover tilted 35 deg: far outside what the vehicle can hold still."""
    q = np.array([0.3, 0.2])
    R = rot_from_rpy(np.array([0.0, np.radians(35.0), 0.0]))
    res = _sim(model, control_cfg, mission, _hover_traj(model, R, q, seconds=2.0), q)
    assert res.saturated.any()
    assert "input saturation" in [v[0] for v in res.violations(TOL)]


@pytest.fixture(scope="module")
def short_side(mission, plans):
    m = scan_variant(mission, (85.0, 95.0), axial=(-0.06, 0.06))
    # a longer hover before the approach: a stretch the fast-forward skips in any case (in
    # contact, the friction keeps the observer's estimate moving by a few mN/s, above
    # SETTLE_TOL, on most passes)
    m = dc.replace(m, approach=dc.replace(m.approach, hold_s=6.0))
    return m, plans.get(("check", "side"), m, run_check=False)


def _figures(res: chk.CheckResult) -> dict[str, float]:
    s, f = res.scan, res.free_space
    return {
        "perp_deg": float(np.degrees(res.perpendicularity_rad[s].max())),
        "track_mm": 1e3 * float(res.tracking_m[s].max()),
        "free_mm": 1e3 * float(res.tracking_m[f].max()),
        "gap_mm": 1e3 * float(res.gap_m[s].max()),
        "margin": float(res.margin.min()),
    }


def _scan_sim(model, control_cfg, m, plan, ctl, phys, ff):
    names = plan.segment_names
    scan = np.array(
        [i for i, n in enumerate(names) if n == "dwell" or n.startswith(("pass", "transition"))]
    )
    free = np.array(
        [i for i, n in enumerate(names) if i not in scan and n not in ("contact", "take-off")]
    )
    return chk.simulate(
        model, control_params(control_cfg), _pipe(m), m.contact.friction_coeff, plan.trajectory,
        plan.knots.q_link[0], ctl, phys, ff, scan, free,
    )  # fmt: skip


def test_fast_forward_predicts_what_the_full_simulation_does(model, control_cfg, short_side):
    m, plan = short_side
    full = _scan_sim(model, control_cfg, m, plan, 100.0, 200.0, False)
    fast = _scan_sim(model, control_cfg, m, plan, 100.0, 200.0, True)
    a, b = _figures(full), _figures(fast)
    print(f"\nfull {a}\nfast-forward {b} (skipped {fast.skipped_s:.1f} s of {full.t_s[-1]:.1f})")
    assert fast.skipped_s > 5.0
    assert abs(a["perp_deg"] - b["perp_deg"]) < 0.1
    assert abs(a["track_mm"] - b["track_mm"]) < 0.5 and abs(a["free_mm"] - b["free_mm"]) < 0.5
    assert abs(a["gap_mm"] - b["gap_mm"]) < 0.1 and abs(a["margin"] - b["margin"]) < 0.01


@pytest.mark.slow
def test_check_rates_agree_with_the_stacks_rates(model, control_cfg, short_side):
    """The mission's check rates (planner.check) against the stack's 500 Hz controller on a
    1 kHz plant."""
    m, plan = short_side
    c = m.planner.check
    a = _figures(_scan_sim(model, control_cfg, m, plan, c.control_rate_hz, c.physics_rate_hz, True))
    b = _figures(_scan_sim(model, control_cfg, m, plan, 500.0, 1000.0, True))
    print(f"\n{c.control_rate_hz:.0f}/{c.physics_rate_hz:.0f} Hz {a}\n500/1000 Hz {b}")
    assert abs(a["perp_deg"] - b["perp_deg"]) < 0.2
    assert abs(a["track_mm"] - b["track_mm"]) < 1.0 and abs(a["free_mm"] - b["free_mm"]) < 2.0
    assert abs(a["margin"] - b["margin"]) < 0.02
