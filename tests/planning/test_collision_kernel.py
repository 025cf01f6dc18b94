"""The compiled vehicle clearance (planning/collision_kernel.py) against its numpy reference
(``collision.vehicle_clearance(..., kernels=False)``): the same clearances to rounding and the
same nearest spheres, on poses all around the pipe (groups refined and not, one rotation per
pose and rotations shared between poses), and on a planned trajectory's knots."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.model.so3 import rot_from_rpy
from flightstack.planning import collision as col
from flightstack.planning.pipe import Pipe


@pytest.fixture(scope="module")
def scene(model, robot_cfg, mission):
    pp = mission.pipe
    pipe = Pipe.from_survey(
        pp.center_W_m, pp.axis_yaw_rad, pp.axis_pitch_rad, pp.diameter_m, pp.length_m
    )
    return pipe, col.vehicle_spheres(model, robot_cfg.propeller.radius_m), mission.site.ground_z_m


def _poses(pipe: Pipe, n: int, seed: int):
    """Vehicle poses 0.2-1.2 m from the pipe's axis (some past its ends), random attitudes."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(-0.8, 0.8, n) * pipe.length_m
    th = rng.uniform(-np.pi, np.pi, n)
    r = rng.uniform(0.2, 1.2, n)
    p = pipe.center_W_m + s[:, None] * pipe.axis_W + r[:, None] * pipe.outward_normal_W(th)
    R = rot_from_rpy(rng.uniform(-0.6, 0.6, (n, 3)) * [1.0, 1.0, 5.0])
    return p, R


def _same(scene, p, R, exact, ri=None):
    pipe, spheres, ground_z = scene
    args = (pipe, ground_z, spheres, p, R, exact, ri)
    d_k, id_k, g_k = col.vehicle_clearance(*args, kernels=True)
    d_r, id_r, g_r = col.vehicle_clearance(*args, kernels=False)
    # rounding only: the reference rotates with BLAS (fused multiply-adds), the kernel not
    np.testing.assert_allclose(d_k, d_r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g_k, g_r, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(id_k, id_r)
    return d_r, id_r


@pytest.mark.parametrize("exact", [0.15, 0.5, np.inf], ids=["soft", "validation", "exact"])
def test_kernel_clearance_is_the_reference_one_pose_per_rotation(scene, exact):
    pipe, spheres, _ = scene
    p, R = _poses(pipe, 3000, seed=1)
    d, ids = _same(scene, p, R, exact)
    # the poses exercise what the kernel reimplements: near and far groups, several parts
    assert (d < 0.0).any() and (d > 0.5).any()
    first = {int(np.flatnonzero(spheres.group == g)[0]) for g in range(len(spheres.bound_radii_m))}
    assert len({spheres.labels[i] for i in ids}) >= 4
    if np.isfinite(exact):
        assert not set(ids[d < exact].tolist()) <= first  # refined groups name their sphere


def test_kernel_clearance_is_the_reference_with_shared_rotations(scene):
    pipe, _, _ = scene
    p, R = _poses(pipe, 2000, seed=2)
    ri = np.random.default_rng(3).integers(0, 40, p.shape[0])
    _same(scene, p, R[:40], 0.15, ri)


def test_kernel_clearance_on_a_planned_trajectory(scene, plans, mission):
    k = plans.get("pipe_weld:nocheck", mission, run_check=False).knots
    d, _ = _same(scene, k.p, k.R, 0.5)
    assert d.min() > 0.0


def test_kernel_links_and_wake_are_the_reference(scene, model, mission, robot_cfg):
    from flightstack.model.planar import arm_plane, arm_points_R

    pipe, _, _ = scene
    ap = arm_plane(model)
    p, R = _poses(pipe, 3000, seed=4)
    rng = np.random.default_rng(5)
    ri = rng.integers(0, 500, p.shape[0])
    q = rng.uniform(model.q_min_rad, model.q_max_rad, (p.shape[0], 2))
    pts = arm_points_R(ap, q)
    probe, prop_r, wake_l = robot_cfg.probe.length_m, robot_cfg.propeller.radius_m, 0.5
    link, wake = col.arm_and_wake(pipe, model, probe, prop_r, wake_l, p, R[:500], ri, pts)
    cen, rad = col.arm_spheres_R(ap, q, probe, pts=pts)
    ref_link, _ = col.spheres_clearance(
        pipe, p[:, None, :] + np.matmul(cen, np.swapaxes(R[:500][ri], 1, 2)), rad
    )
    ref_wake = col.wake_intrusion(pipe, model, prop_r, wake_l, p, R[:500], ri)
    np.testing.assert_allclose(link, ref_link, rtol=0, atol=1e-12)
    np.testing.assert_allclose(wake, ref_wake, rtol=0, atol=1e-12)
    assert (ref_link < 0.0).any() and (ref_link > 0.3).any()
    assert (ref_wake > 0.0).mean() > 0.05 and (ref_wake == 0.0).mean() > 0.05


def test_kernel_evaluation_is_the_reference(model, robot_cfg, control_cfg, mission, monkeypatch):
    """Every candidate the paper's redundancy resolution evaluates, both ways."""
    from flightstack.planning import redundancy
    from flightstack.planning.planner import Planner

    orig, seen = redundancy.evaluate, []

    def both(*a, **kw):
        ev = orig(*a, **kw)
        ref = orig(*a, **{**kw, "kernels": False})
        np.testing.assert_array_equal(ev.feasible, ref.feasible)
        for name in ("clearance", "link_clearance", "ground", "cost"):
            x, y = getattr(ev, name), getattr(ref, name)
            np.testing.assert_allclose(x, y, rtol=1e-14, atol=1e-12, err_msg=name)
        seen.append((int(ref.feasible.sum()), int(np.isfinite(ref.link_clearance).sum())))
        return ev

    monkeypatch.setattr(redundancy, "evaluate", both)
    Planner(model, robot_cfg, control_cfg, mission).plan(run_check=False)
    feasible, with_clearance = np.sum(seen, axis=0)
    assert len(seen) > 10 and feasible > 1000 and with_clearance > feasible


def test_kernel_clearance_takes_read_only_arrays_after_the_warm_up(scene):
    """After the warm-up no kernel compiles: read-only inputs (another numba signature) must
    reach the kernel as the warmed-up types."""
    from flightstack.core import jit

    jit.warm_up()
    pipe, _, _ = scene
    p, R = _poses(pipe, 50, seed=6)
    p.setflags(write=False)
    R.setflags(write=False)
    _same(scene, p, R, 0.5)
