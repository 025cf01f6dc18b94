"""Integral actions of the laws: bounded integration and the paper's dead zone (pure, floats).

In contact the normal component of ``e_E`` (``e_n = z_I . e_E``, ``z_I`` into the surface)
is not integrated while ``-epsilon_i_below_m < e_n < eps_I`` (the paper's zone is ``0 < e_n``;
the part below zero is this project's); out of contact ``sigma_dot = e_E``. The frame
convention and why the zone extends below zero: docs/control.md.
"""

from __future__ import annotations

import numpy as np


def dead_zone_rate(
    e_E_W,
    R_W_I: np.ndarray,
    in_contact: bool,
    epsilon_i_m: float,
    epsilon_below_m: float = 0.0,
):
    """``sigma_dot`` (m, W axes) of the end-effector error ``e_E_W`` (see the module);
    ``epsilon_below_m`` > 0 extends the zone to ``-epsilon_below_m < e_n <= 0``. Floats:
    ``e_E_W`` a 3-sequence, the result a float 3-tuple (or ``e_E_W`` itself)."""
    if not in_contact:
        return e_E_W
    return dead_zone_rate_z(e_E_W, R_W_I[:, 2].tolist(), epsilon_i_m, epsilon_below_m)


def dead_zone_rate_z(e_E_W, z_I, epsilon_i_m: float, epsilon_below_m: float):
    """:func:`dead_zone_rate` in contact, with ``z_I`` (the last column of ``R_W_I``) as a
    float 3-sequence."""
    e0, e1, e2 = e_E_W
    z0, z1, z2 = z_I
    e_n = z0 * e0 + z1 * e1 + z2 * e2
    if -epsilon_below_m < e_n < epsilon_i_m:
        return (e0 - e_n * z0, e1 - e_n * z1, e2 - e_n * z2)
    return e_E_W


def integrate_clamped(acc: np.ndarray, rate, dt_s: float, bound, unwind_only: bool) -> None:
    """``acc += dt * rate`` in place, then ``|acc_i| <= bound_i`` (``acc`` a (3,) array,
    ``rate`` and ``bound`` 3-sequences of floats).

    With ``unwind_only`` (the allocation is saturating) a component may only move towards
    zero: integrating further would ask for more of what the propellers cannot give, and the
    excess would come back later as overshoot.
    """
    a = acc.tolist()
    for i in range(3):
        step = dt_s * rate[i]
        if unwind_only and not a[i] * step < 0.0:
            step = 0.0
        b = bound[i]
        acc[i] = min(max(a[i] + step, -b), b)
