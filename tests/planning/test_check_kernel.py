"""The control-aware check's compiled loop (planning/check_kernel.py, plant_kernel.py)
against its Python reference (``check.simulate(..., kernels=False)``): the same figures at
every control step, the same fast-forward skips, the same plant steps, on a planned scan with
contact and on a hover the propellers cannot hold (saturation)."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from conftest import scan_variant
from test_check import _hover_traj, _pipe

from flightstack.control.params import control_params
from flightstack.model.so3 import rot_from_rpy
from flightstack.planning import check as chk

FIELDS = ("gap_m", "perpendicularity_rad", "tracking_m", "force_n", "margin")


@pytest.fixture(scope="module")
def short_side(mission, plans):
    m = scan_variant(mission, (85.0, 95.0), axial=(-0.06, 0.06))
    m = dc.replace(m, approach=dc.replace(m.approach, hold_s=6.0))  # test_check's short_side
    return m, plans.get(("check", "side"), m, run_check=False)


def _both(model, control_cfg, m, traj, q_link, scan, free, ff):
    args = (
        model, control_params(control_cfg), _pipe(m), m.contact.friction_coeff, traj, q_link,
        100.0, 200.0, ff, np.asarray(scan, int), np.asarray(free, int),
    )  # fmt: skip
    return chk.simulate(*args, kernels=True), chk.simulate(*args, kernels=False)


def _assert_same(k: chk.CheckResult, r: chk.CheckResult) -> None:
    assert k.sim_steps == r.sim_steps
    np.testing.assert_allclose(
        np.array(k.skipped).reshape(-1, 2), np.array(r.skipped).reshape(-1, 2), atol=1e-12
    )
    np.testing.assert_array_equal(k.saturated, r.saturated)
    for f in FIELDS:
        a, b = getattr(k, f), getattr(r, f)
        scale = max(float(np.nanmax(np.abs(b))), 1e-3)
        print(f"{f}: max |kernel - reference| {np.nanmax(np.abs(a - b)):.2e} of {scale:.2e}")
        # rounding: the kernel sums in another order than numpy, and the closed loop carries
        # it (acos near 0 amplifies it); a wrong term shows as 1e-3 of the scale or more
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-6 * scale, err_msg=f)


@pytest.mark.parametrize("ff", [True, False], ids=["fast-forward", "every-step"])
def test_kernel_flies_a_planned_scan_as_the_reference(model, control_cfg, short_side, ff):
    m, plan = short_side
    names = plan.segment_names
    scan = [i for i, n in enumerate(names) if n == "dwell" or n.startswith(("pass", "transition"))]
    free = [i for i, n in enumerate(names) if i not in scan and n not in ("contact", "take-off")]
    k, r = _both(model, control_cfg, m, plan.trajectory, plan.knots.q_link[0], scan, free, ff)
    assert k.scan.any() and k.force_n[k.scan].max() > 0.5  # the probe does push on the pipe
    if ff:
        assert r.skipped_s > 1.0  # the fast-forward is exercised
    _assert_same(k, r)


def test_kernel_saturates_where_the_reference_does(model, control_cfg, mission):
    q = np.array([0.3, 0.2])
    R = rot_from_rpy(np.array([0.0, np.radians(35.0), 0.0]))
    traj = _hover_traj(model, R, q, seconds=2.0)
    k, r = _both(model, control_cfg, mission, traj, q, [], [0], False)
    assert r.saturated.any()
    _assert_same(k, r)
