"""One sample of a trajectory as a compiled kernel: :meth:`Trajectory.sample` (the tested
reference) into a preallocated packed row.

The same rules: before the first knot the first is held; after the last, the last with zero
rates; in between the per-interval cubics (:func:`~.trajectory._interval_cubics`), then the
quaternions normalised, or slerped where the interval turns by more than 3.6 deg. The row's
columns are the trajectory's packed order (``trajectory._SLICE``). No allocation.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..core.jit import kernel, warmer

RATES_COLS = (5, 19)  # v_W_R, dq_arm, a_W_R, omega_R, domega_R in the packed row
QUATS_COL = 22  # q_W_R, q_W_E, q_W_I, four columns each


@kernel
def _slerp_into(K, i, col, u, row):
    """:func:`~.trajectory.slerp` of knots ``i`` and ``i + 1`` at ``u`` into ``row[col:]``."""
    a0, a1, a2, a3 = K[i, col], K[i, col + 1], K[i, col + 2], K[i, col + 3]
    b0, b1, b2, b3 = K[i + 1, col], K[i + 1, col + 1], K[i + 1, col + 2], K[i + 1, col + 3]
    d = a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3
    if d < 0.0:
        b0, b1, b2, b3, d = -b0, -b1, -b2, -b3, -d
    if d > 0.9995:
        q0, q1 = a0 + u * (b0 - a0), a1 + u * (b1 - a1)
        q2, q3 = a2 + u * (b2 - a2), a3 + u * (b3 - a3)
        n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        row[col], row[col + 1], row[col + 2], row[col + 3] = q0 / n, q1 / n, q2 / n, q3 / n
        return
    th = math.acos(d)
    s = math.sin(th)
    ka, kb = math.sin((1.0 - u) * th) / s, math.sin(u * th) / s
    row[col], row[col + 1] = ka * a0 + kb * b0, ka * a1 + kb * b1
    row[col + 2], row[col + 3] = ka * a2 + kb * b2, ka * a3 + kb * b3


@kernel
def sample_packed(t_s, C, K, nlerp, t, row):
    """The packed row at time ``t`` into ``row``; returns the knot index whose flags apply
    (the interval's first knot, or the first or last knot outside the trajectory).

    ``t_s`` (N,) the knot times, ``C`` (N-1, 4, W) the cubics, ``K`` (N, W) the packed knots,
    ``nlerp`` (N-1,) 1.0 where the normalised lerp is within 1e-6 rad of the slerp."""
    n, W = t_s.shape[0], row.shape[0]
    if t <= t_s[0]:
        for c in range(W):
            row[c] = K[0, c]
        return 0
    if t >= t_s[n - 1]:
        for c in range(W):
            row[c] = K[n - 1, c]
        for c in range(RATES_COLS[0], RATES_COLS[1]):
            row[c] = 0.0
        return n - 1
    lo, hi = 0, n  # bisect_right
    while lo < hi:
        mid = (lo + hi) // 2
        if t < t_s[mid]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    u = (t - t_s[i]) / (t_s[i + 1] - t_s[i])
    u2 = u * u
    u3 = u2 * u
    for c in range(W):
        row[c] = C[i, 0, c] + u * C[i, 1, c] + u2 * C[i, 2, c] + u3 * C[i, 3, c]
    if nlerp[i] != 0.0:
        for j in range(3):
            c = QUATS_COL + 4 * j
            q0, q1, q2, q3 = row[c], row[c + 1], row[c + 2], row[c + 3]
            norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
            row[c], row[c + 1], row[c + 2], row[c + 3] = q0 / norm, q1 / norm, q2 / norm, q3 / norm
    else:
        for j in range(3):
            _slerp_into(K, i, QUATS_COL + 4 * j, u, row)
    return i


@warmer
def _warm() -> None:
    f8 = numba.types.float64
    ro = {"readonly": True}
    sample_packed.compile(
        (
            numba.types.Array(f8, 1, "C", **ro),
            numba.types.Array(f8, 3, "C", **ro),
            numba.types.Array(f8, 2, "C", **ro),
            numba.types.Array(f8, 1, "C", **ro),
            f8,
            numba.types.Array(f8, 1, "C"),
        )
    )


def new_row() -> np.ndarray:
    return np.zeros(QUATS_COL + 12)


def _check_layout() -> None:
    from .trajectory import _QUATS, _SLICE

    assert _SLICE["v_W_R"].start == RATES_COLS[0] and _SLICE["domega_R"].stop == RATES_COLS[1]
    assert _QUATS.start == QUATS_COL and _QUATS.stop == QUATS_COL + 12


_check_layout()
