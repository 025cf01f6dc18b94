"""The trajectory check finds what its rules, applied knot by knot, find."""

from __future__ import annotations

import numpy as np

from flightstack.model.arm_terms import arm_terms
from flightstack.reference.trajectory import FIELDS, Trajectory

TRAJ_FIELDS = (*(n for n, _ in FIELDS), "in_contact", "segment")


def test_the_trajectory_check_finds_what_the_knot_by_knot_rules_find(model, cfg):
    """The batched check against its rules applied knot by knot: limits and input margin."""
    from flightstack.model.feasibility import input_margin
    from flightstack.model.robot_model import GRAVITY_M_S2
    from flightstack.model.so3 import quat_exp, quat_to_rot
    from flightstack.reference import generators as gen
    from flightstack.reference.check import check_trajectory

    lim = gen.MotionLimits.from_config(cfg.reference)
    a = gen.Waypoint.of([0, 0, 1], q_arm=[0.3, 0.3])
    b = gen.Waypoint.of([0.6, 0.2, 1.3], quat_exp(np.array([0.1, 0.2, 0.6])), [1.0, 0.5])
    tr = gen.goto(model, a, b, lim, 50.0, 1)
    m = model.total_mass_kg
    worst = np.inf
    for i in range(tr.n):
        t = arm_terms(model, tr.q_arm[i])
        R = quat_to_rot(tr.q_W_R[i])
        f = R.T @ (m * GRAVITY_M_S2 * np.array([0.0, 0.0, 1.0]) + m * tr.a_W_R[i])
        tau = t.g2_R(R) + t.M22_R @ tr.domega_R[i]
        worst = min(worst, float(input_margin(model, np.concatenate([f, tau]))))
    assert check_trajectory(model, tr, margin=worst - 1e-9) == []
    assert "input margin" in check_trajectory(model, tr, margin=worst + 1e-9)[0]
    q = tr.q_arm.copy()
    q[7, 1] = model.q_max_rad[1] + 0.01
    bad = Trajectory(**{**{n: getattr(tr, n) for n in ("t_s", *TRAJ_FIELDS)}, "q_arm": q})
    assert check_trajectory(model, bad)[0].startswith("knot 7 ")
