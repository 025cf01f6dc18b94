"""Integral actions of the laws: bounded integration and the paper's dead zone (pure numpy).

Dead zone (paper, after eq. 4)::

    sigma_dot = R_I^T P R_I e_E   if 0 < [0 0 1] R_I e_E < eps_I,   P = diag(1, 1, 0)
    sigma_dot = e_E               otherwise

**Frame convention.** The paper calls ``R_I`` "the attitude of F_I w.r.t. F_W", but the
condition is "the error along z in F_I", so ``R_I`` must map W coordinates *into* I: in this
project's names ``R_I = R_W_I^T`` (``R_W_I`` has the axes of I as columns, the ``q_W_I`` of
the ``ref`` topic). Hence ``e_n = [0 0 1] R_W_I^T e_E = z_I . e_E`` and
``R_I^T P R_I e_E = R_W_I P R_W_I^T e_E = e_E - (z_I . e_E) z_I``: the tangential part.
``z_I`` is the surface normal pointing *into* the surface (along the probe axis ``z_E`` when
perpendicular; see docs/trajectory_format.md), and ``e_E = p_E^d - p_E`` with the desired
point planned slightly inside the surface. So ``0 < e_n < eps_I`` is the planned push the
holder spring absorbs: integrating it would only wind up (the error never vanishes), so the
normal component stops; above ``eps_I`` (contact lost, or the surface farther than planned)
or at ``e_n <= 0`` (deeper than planned) the whole error integrates. ``F_I`` exists only in
contact (paper: "while performing the task, namely when the sensor is in contact"), so out of
contact ``sigma_dot = e_E``.

**The zone below zero** (``epsilon_i_below_m``, not in the paper). The one-sided zone assumes
the loop settles at ``e_n > 0`` (the push is ``K_P`` times the planned depth). With the
disturbance observer regulating the holder at the planned depth (:mod:`.position`, share
a = 1) the loop settles at ``e_n = 0``, on the zone's edge: then the estimate's noise (mocap_noisy:
6 mm std along the normal) crosses the edge all the time, only the excursions below zero
integrate, and the rectified noise winds the normal integral back until the probe lifts off
(the contact force went from 1.2 N to 0.3 N over the scan). Extending the zone to
``-epsilon_i_below_m < e_n`` keeps the integral out of the band the observer regulates.
"""

from __future__ import annotations

import numpy as np


def dead_zone_rate(
    e_E_W: np.ndarray,
    R_W_I: np.ndarray,
    in_contact: bool,
    epsilon_i_m: float,
    epsilon_below_m: float = 0.0,
) -> np.ndarray:
    """``sigma_dot`` (m, W axes) of the end-effector error ``e_E_W`` (see the module);
    ``epsilon_below_m`` > 0 extends the zone to ``-epsilon_below_m < e_n <= 0``."""
    if not in_contact:
        return e_E_W
    z_I = R_W_I[:, 2]
    e_n = float(z_I @ e_E_W)
    if -epsilon_below_m < e_n < epsilon_i_m:
        return e_E_W - e_n * z_I
    return e_E_W


def integrate_clamped(
    acc: np.ndarray, rate: np.ndarray, dt_s: float, bound: np.ndarray, unwind_only: bool
) -> None:
    """``acc += dt * rate`` in place, then ``|acc_i| <= bound_i``.

    With ``unwind_only`` (the allocation is saturating) a component may only move towards
    zero: integrating further would ask for more of what the propellers cannot give, and the
    excess would come back later as overshoot.
    """
    step = dt_s * rate
    if unwind_only:
        step = np.where(acc * step < 0.0, step, 0.0)
    acc[:] = np.minimum(np.maximum(acc + step, -bound), bound)
