"""One sample of a trajectory as a compiled kernel on its knot array (a hand-off file's
layout, :func:`~.handoff.knot_array`): :meth:`Trajectory.sample` (the tested reference) into
a preallocated packed row.

The same rules: before the first knot the first is held; after the last, the last with zero
rates; in between the interval's cubic (:func:`~.trajectory._interval_cubics`, made here
from its two knots with the same operations), then the quaternions normalised, or slerped
where the interval turns by more than 3.6 deg. The row's columns are the trajectory's packed
order (``trajectory._SLICE``). No allocation.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..core.jit import kernel, warmer

RATES_COLS = (5, 19)  # v_W_R, dq_arm, a_W_R, omega_R, domega_R in the packed row
QUATS_COL = 22  # q_W_R, q_W_E, q_W_I, four columns each


def _file_columns() -> np.ndarray:
    """Per packed column, its column in a hand-off file's knot array (``handoff``: ``t_s``,
    then the fields in ``FIELDS`` order, then ``in_contact``, ``segment``)."""
    from .trajectory import _PACK_ORDER, FIELDS

    start, col = {}, 1
    for name, width in FIELDS:
        start[name] = col
        col += width
    width = dict(FIELDS)
    return np.array([start[n] + k for n in _PACK_ORDER for k in range(width[n])], dtype=np.int64)


FILE_COL = _file_columns()  # packed column -> knot-array column
N_PACKED = int(FILE_COL.shape[0])
CONTACT_COL = N_PACKED + 1  # knot-array columns of the flags
SEGMENT_COL = N_PACKED + 2


@kernel
def _slerp_knots_into(K, i, fcol, u, row, col):
    """:func:`~.trajectory.slerp` of knots ``i`` and ``i + 1`` (their columns ``fcol``..) at
    ``u``, into ``row[col:]``."""
    a0, a1, a2, a3 = K[i, fcol], K[i, fcol + 1], K[i, fcol + 2], K[i, fcol + 3]
    b0, b1, b2, b3 = K[i + 1, fcol], K[i + 1, fcol + 1], K[i + 1, fcol + 2], K[i + 1, fcol + 3]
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
def sample_knots(K, t, row):
    """The packed row at time ``t`` into ``row`` from the knot array ``K`` (N,
    ``handoff.N_COLUMNS``); returns the knot index whose flags apply (the interval's first
    knot, or the first or last knot outside the trajectory). Nothing derived is kept: a file
    read is all the player needs."""
    n, W = K.shape[0], row.shape[0]
    if t <= K[0, 0]:
        for c in range(W):
            row[c] = K[0, FILE_COL[c]]
        return 0
    if t >= K[n - 1, 0]:
        for c in range(W):
            row[c] = K[n - 1, FILE_COL[c]]
        for c in range(RATES_COLS[0], RATES_COLS[1]):
            row[c] = 0.0
        return n - 1
    lo, hi = 0, n  # bisect_right
    while lo < hi:
        mid = (lo + hi) // 2
        if t < K[mid, 0]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    t0, t1 = K[i, 0], K[i + 1, 0]
    u = (t - t0) / (t1 - t0)
    u2 = u * u
    u3 = u2 * u
    h = t1 - t0
    nlerp = True
    sign0 = sign1 = sign2 = 1.0
    for j in range(3):
        f = FILE_COL[QUATS_COL + 4 * j]
        d = K[i, f] * K[i + 1, f]
        for k in range(1, 4):
            d += K[i, f + k] * K[i + 1, f + k]
        s = -1.0 if d < 0.0 else 1.0
        if j == 0:
            sign0 = s
        elif j == 1:
            sign1 = s
        else:
            sign2 = s
        nlerp = nlerp and abs(d) > 0.9995
    for c in range(W):
        f = FILE_COL[c]
        x0, x1 = K[i, f], K[i + 1, f]
        if c >= QUATS_COL:
            j = (c - QUATS_COL) // 4
            x1 *= sign0 if j == 0 else (sign1 if j == 1 else sign2)
        c1 = x1 - x0
        c2 = 0.0
        c3 = 0.0
        if c < 5:  # the positions: Hermite on their rates, 5 columns on
            fr = FILE_COL[c + 5]
            d0, d1 = h * K[i, fr], h * K[i + 1, fr]
            c1 = d0
            c2 = 3.0 * (x1 - x0) - 2.0 * d0 - d1
            c3 = 2.0 * (x0 - x1) + d0 + d1
        row[c] = x0 + u * c1 + u2 * c2 + u3 * c3
    if nlerp:
        for j in range(3):
            c = QUATS_COL + 4 * j
            q0, q1, q2, q3 = row[c], row[c + 1], row[c + 2], row[c + 3]
            norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
            row[c], row[c + 1], row[c + 2], row[c + 3] = q0 / norm, q1 / norm, q2 / norm, q3 / norm
    else:
        for j in range(3):
            c = QUATS_COL + 4 * j
            _slerp_knots_into(K, i, FILE_COL[c], u, row, c)
    return i


@warmer
def _warm() -> None:
    f8 = numba.types.float64
    ro = {"readonly": True}
    sample_knots.compile((numba.types.Array(f8, 2, "C", **ro), f8, numba.types.Array(f8, 1, "C")))


def new_row() -> np.ndarray:
    return np.zeros(QUATS_COL + 12)


def _check_layout() -> None:
    from .handoff import N_COLUMNS
    from .trajectory import _QUATS, _SLICE

    assert SEGMENT_COL == N_COLUMNS - 1  # the hand-off file's last two columns are the flags

    assert _SLICE["v_W_R"].start == RATES_COLS[0] and _SLICE["domega_R"].stop == RATES_COLS[1]
    assert _QUATS.start == QUATS_COL and _QUATS.stop == QUATS_COL + 12


_check_layout()
