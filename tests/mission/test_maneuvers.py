"""The mission's own trajectories on a real plan: they start where the vehicle is, join the plan
where they must, and the retreat moves the probe away from the pipe."""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

import numpy as np
import pytest

from flightstack.config.control import load_control
from flightstack.config.mission import load_mission
from flightstack.config.robot import load_robot
from flightstack.control.flight_trajectories import TipModel
from flightstack.mission.machine import REAPPROACH_SEGMENT, RETREAT_SEGMENT, TRANSFER_SEGMENT
from flightstack.mission.maneuvers import Generators, reapproach, retreat, slice_from, transfer
from flightstack.model.robot_model import build_model
from flightstack.planning.pipe import Pipe
from flightstack.planning.planner import Planner
from flightstack.reference.check import check_trajectory
from flightstack.reference.generators import MotionLimits, Waypoint, hover

ROOT = Path(__file__).resolve().parents[2]
CLEAR = {"landing_clearance_m": 0.15}


@pytest.fixture(scope="module")
def setup():
    robot = load_robot(ROOT / "config/robot/othex.yaml")
    model = build_model(robot)
    control = load_control(ROOT / "config/stack.yaml")
    m = load_mission(ROOT / "config/missions/pipe_weld.yaml")
    m = dc.replace(
        m,
        pattern=dc.replace(m.pattern, passes=1),
        region=dc.replace(m.region, axial_range_m=(-0.02, 0.06)),
    )
    plan = Planner(model, robot, control, m).plan(run_check=False)
    g = Generators(model, MotionLimits.from_config(control.reference), 100.0)
    p = m.pipe
    pipe = Pipe.from_survey(
        p.center_W_m, p.axis_yaw_rad, p.axis_pitch_rad, p.diameter_m, p.length_m
    )
    return model, plan, g, pipe, m


def in_contact_sample(plan, name="pass 1"):
    sid = plan.segment_names.index(name)
    tr = plan.trajectory
    k = np.flatnonzero(tr.segment == sid)
    return tr, float(tr.t_s[k[len(k) // 2]])


def surface_distance(pipe: Pipe, p_W: np.ndarray) -> np.ndarray:
    _, _, rho = pipe.coordinates(p_W)
    return rho - pipe.radius_m


def test_slice_from_plays_the_same_motion(setup):
    _, plan, *_ = setup
    tr, t = in_contact_sample(plan)
    rest = slice_from(tr, t)
    assert rest.t0_s == pytest.approx(t)
    for dt in (0.0, 0.013, 1.0, 5.37):
        a, b = rest.sample(t + dt), tr.sample(t + dt)
        assert np.allclose(a.p_W_R, b.p_W_R, atol=1e-9) and np.allclose(a.q_arm, b.q_arm)
    assert rest.t_s[-1] == tr.t_s[-1]


def test_transfer_goes_from_the_hover_to_the_plan_start(setup):
    model, plan, g, *_ = setup
    held = hover(model, Waypoint.of([0.0, 0.0, 1.23], q_arm=[1.5, 0.95]), 0.0, 100.0).knot(0)
    tr = transfer(g, TipModel(model), held, plan.trajectory)
    assert np.allclose(tr.p_W_R[0], held.p_W_R) and np.allclose(tr.q_arm[0], held.q_arm)
    k0 = plan.trajectory.knot(0)
    assert np.allclose(tr.p_W_R[-1], k0.p_W_R) and np.allclose(tr.q_arm[-1], k0.q_arm)
    assert np.all(tr.segment == TRANSFER_SEGMENT)
    assert not check_trajectory(model, tr)


def test_reapproach_backs_off_and_joins_the_plan_where_it_resumes(setup):
    model, plan, g, pipe, m = setup
    tr, t = in_contact_sample(plan)
    held = tr.sample(t)
    resume = t - 2.0
    off = m.contact.standoff_m + m.contact.preload_depth_m
    traj, offset = reapproach(g, held, tr, resume, off)
    assert np.allclose(traj.p_W_R[0], held.p_W_R)
    # the plan part plays the plan's own samples, shifted by the offset
    for dt in (0.0, 0.5, 3.0):
        a, b = traj.sample(resume + offset + dt), tr.sample(resume + dt)
        assert np.allclose(a.p_W_R, b.p_W_R, atol=1e-9) and np.allclose(a.p_W_E, b.p_W_E)
    prefix = traj.segment == REAPPROACH_SEGMENT
    assert prefix[0] and not prefix[-1]
    # off the surface by the stand-off during the prefix (the tip reference)
    gap = surface_distance(pipe, traj.p_W_E[prefix])
    assert gap.max() >= m.contact.standoff_m - 1e-3
    assert not traj.in_contact[prefix].any()
    assert not check_trajectory(model, traj)


def test_retreat_moves_the_probe_away_and_folds_the_arm(setup):
    model, plan, g, pipe, m = setup
    tr, t = in_contact_sample(plan)
    held = tr.sample(t)
    folded = np.array(m.departure.q_arm_rad)
    traj = retreat(g, TipModel(model), held, pipe, folded, 0.10, 2.0, 0.30, 0.15, **CLEAR)
    assert np.allclose(traj.p_W_R[0], held.p_W_R) and np.all(traj.segment == RETREAT_SEGMENT)
    assert np.allclose(traj.q_arm[-1], folded)
    gap = surface_distance(pipe, traj.p_W_E)
    assert gap[0] < 0.0  # the reference starts inside the surface (the planned push)
    k_out = int(np.argmax(gap >= 0.10 - 1e-6))
    assert k_out > 0, "the tip never got 10 cm out"
    # once out, the tip never comes back closer than the retreat distance
    assert gap[k_out:].min() >= 0.10 - 1e-3
    # the vehicle ends farther from the pipe, level
    d0 = surface_distance(pipe, traj.p_W_R[0])
    assert surface_distance(pipe, traj.p_W_R[-1]) >= d0 + 0.3
    assert abs(traj.q_W_R[-1][1]) < 1e-9 and abs(traj.q_W_R[-1][2]) < 1e-9
    assert not check_trajectory(model, traj)


def landing_clearance(model, pipe: Pipe, traj) -> float:
    """The least distance from the pipe's surface to the vehicle's clearance cylinder on the
    vertical line down from the retreat's last pose (the landing that follows it)."""
    p = traj.p_W_R[-1]
    z = np.linspace(0.0, p[2], 400)
    line = np.column_stack([np.full_like(z, p[0]), np.full_like(z, p[1]), z])
    return float(pipe.signed_distance(line).min()) - model.body_radius_m


def test_retreat_from_the_top_of_the_pipe_lands_beside_it(setup):
    """A probe on the top: the 30 cm back-off alone left the vehicle's cylinder 0.31 m into
    the pipe (the campaign's strike, seed 1 draw 4); the retreat goes across the axis until
    the landing below it clears the pipe by the clearance asked (0 m asked: it touches)."""
    model, _, g, pipe, m = setup
    top = dc.replace(
        m,
        pattern=dc.replace(m.pattern, passes=1),
        region=dc.replace(m.region, axial_range_m=(-0.02, 0.06), angular_range_deg=(10.0, 30.0)),
    )
    robot = load_robot(ROOT / "config/robot/othex.yaml")
    plan = Planner(model, robot, load_control(ROOT / "config/stack.yaml"), top).plan(
        run_check=False
    )
    tr, t = in_contact_sample(plan)
    held = tr.sample(t)
    folded = np.array(m.departure.q_arm_rad)
    short = retreat(g, TipModel(model), held, pipe, folded, 0.10, 2.0, 0.30, 0.15,
                    landing_clearance_m=0.0)  # fmt: skip
    safe = retreat(g, TipModel(model), held, pipe, folded, 0.10, 2.0, 0.30, 0.15, **CLEAR)
    assert landing_clearance(model, pipe, short) < 0.10  # the case is a real one
    assert landing_clearance(model, pipe, safe) >= 0.15 - 1e-9
    gap = surface_distance(pipe, safe.p_W_E)
    k_out = int(np.argmax(gap >= 0.10 - 1e-6))
    assert gap[k_out:].min() >= 0.10 - 1e-3  # the tip never comes back to the pipe
    assert not check_trajectory(model, safe)


def test_retreat_from_the_side_keeps_its_back_off(setup):
    """Beside the pipe (the example mission) the back-off already clears it: unchanged."""
    model, plan, g, pipe, m = setup
    tr, t = in_contact_sample(plan)
    held = tr.sample(t)
    folded = np.array(m.departure.q_arm_rad)
    a = retreat(g, TipModel(model), held, pipe, folded, 0.10, 2.0, 0.30, 0.15, **CLEAR)
    b = retreat(g, TipModel(model), held, pipe, folded, 0.10, 2.0, 0.30, 0.15,
                landing_clearance_m=0.0)  # fmt: skip
    assert np.array_equal(a.p_W_R, b.p_W_R)
    assert landing_clearance(model, pipe, a) >= 0.15


def test_retreat_far_from_the_pipe_does_not_back_off_first(setup):
    model, plan, g, pipe, m = setup
    held = plan.trajectory.knot(0)  # the approach hover, far from the pipe
    traj = retreat(g, TipModel(model), held, pipe, np.array(m.departure.q_arm_rad), 0.1, 2.0,
                   0.3, 0.15, **CLEAR)  # fmt: skip
    hold = traj.t_s <= traj.t0_s + 2.0
    assert np.allclose(traj.p_W_R[hold], held.p_W_R)  # straight into the hold


def test_retreat_with_the_position_lost_goes_down_at_once_clear_of_the_pipe(setup):
    model, plan, g, pipe, m = setup
    tr, t = in_contact_sample(plan)
    held = tr.sample(t)
    folded = np.array(m.departure.q_arm_rad)
    z_ground = 0.23 - 0.05
    fast = retreat(g, TipModel(model), held, pipe, folded, 0.10, 0.5, 0.30, 0.15, z_ground, **CLEAR)
    slow = retreat(g, TipModel(model), held, pipe, folded, 0.10, 0.5, 0.30, 0.15, **CLEAR)
    assert fast.p_W_R[-1][2] == pytest.approx(z_ground) and np.allclose(fast.q_arm[-1], folded)
    # on the ground within 10 s (the normal way: the retreat, then a 1.4 m descent at the
    # landing speed, 0.15 m/s, alone more than 9 s)
    assert fast.duration_s < 10.0 < slow.duration_s + 1.4 / 0.15
    gap = surface_distance(pipe, fast.p_W_E)
    k_out = int(np.argmax(gap >= 0.10 - 1e-6))
    # the fold now overlaps the back-off: its swing may take back a few millimetres of the
    # 10 cm, never the clearance
    assert gap[k_out:].min() >= 0.095
    assert not check_trajectory(model, fast)
