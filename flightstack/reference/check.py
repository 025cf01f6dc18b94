"""Checks of a trajectory against the nominal robot before it is played (pure numpy).

A well-formed file (see :mod:`.io`) can still ask for the impossible; these are the checks the
player runs before accepting it:

- joints inside their limits at every knot;
- the quasi-static wrench ``static_wrench(R, q) + [R^T M11 a; M22 domega]`` (the
  controller's feed-forward at zero error) inside the input box with at least ``margin`` to
  spare (:func:`flightstack.model.feasibility.input_margin`, the planner's test).
"""

from __future__ import annotations

import numpy as np

from ..model.arm_terms import arm_mass_terms_batch
from ..model.dynamics import gravity_force_W
from ..model.feasibility import input_margin
from ..model.robot_model import GRAVITY_M_S2, RobotModel
from ..model.so3 import quat_to_rot
from .trajectory import Trajectory


def check_trajectory(model: RobotModel, traj: Trajectory, margin: float = 0.0) -> list[str]:
    """Problems found (empty if none), each naming the first knot where it occurs."""
    problems: list[str] = []
    R = quat_to_rot(traj.q_W_R)
    q = traj.q_arm
    outside = np.any((q < model.q_min_rad) | (q > model.q_max_rad), axis=1)
    if outside.any():
        bad_joint = int(np.argmax(outside))
        problems.append(
            f"knot {bad_joint} (t = {traj.t_s[bad_joint]:.3f} s): joints "
            f"{np.round(traj.q_arm[bad_joint], 4).tolist()} outside the limits"
        )
    # Wrench of every knot (the arm terms are the ones the controller uses), then the margins
    # of all knots in one call; all batched: the flight task checks a whole plan (~13000
    # knots) in one cycle, knot by knot that took 0.6 s.
    m_tot = model.total_mass_kg
    g1_W = gravity_force_W(model)
    com, M22 = arm_mass_terms_batch(model, q)
    wrench = np.empty((traj.n, 6))
    wrench[:, :3] = np.einsum("nji,nj->ni", R, g1_W + m_tot * traj.a_W_R)  # R^T (...)
    z = R[:, 2, :]  # z_W seen from the body: the last row of R_W_R
    wrench[:, 3:] = np.cross(m_tot * GRAVITY_M_S2 * com, z) + np.einsum(
        "nab,nb->na", M22, traj.domega_R
    )
    margins = np.atleast_1d(input_margin(model, wrench))
    worst_i = int(np.argmin(margins))
    worst = float(margins[worst_i])
    if worst < margin:
        problems.append(
            f"knot {worst_i} (t = {traj.t_s[worst_i]:.3f} s): input margin {worst:.3f} "
            f"below {margin:.3f} (propeller speeds out of range)"
        )
    return problems
