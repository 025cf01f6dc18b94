"""Allocation as a compiled kernel: exact inverse when feasible, the prioritised box QP when not.

The same algorithm as :func:`flightstack.model.allocation.allocate` and
:class:`flightstack.control.allocator.Allocator` (the tested reference): ``u = A^-1 wrench``;
inside ``[w_min^2, w_max^2]`` that is the answer; otherwise the primal active-set method of
``_box_lsq`` on ``D A u ~ D wrench``. Its least-squares steps on the free columns are solved
here by Householder QR (numpy's ``lstsq`` uses the SVD: the same solution to rounding; the
weights span 1e7, so the normal equations would not do). Bounded: at most
``MAX_ITER`` active-set steps of at most six columns each, in the scratch ``Wk``.
"""

from __future__ import annotations

import math

from ...core.jit import kernel
from .layout import (
    O_ACHIEVED,
    O_N_LIMIT,
    O_SATURATED,
    O_W_HZ,
    O_WRENCH,
    P_A,
    P_A_INV,
    P_AT_LIMIT,
    P_U_HI,
    P_U_LO,
    P_WEIGHTS,
)

MAX_ITER = 60  # model.allocation._box_lsq's guard against round-off cycling
# scratch blocks of Wk
_U, _CAND, _SIDE, _GRAD, _D, _RHS, _M, _QR = 0, 6, 12, 18, 24, 30, 36, 72


@kernel
def _lstsq_free(Wk, y, n_free, free_idx):
    """``cand[free] = argmin ||M[:, free] x - rhs||`` with the fixed columns' contribution
    already in ``rhs`` (``Wk[_RHS]``); Householder QR of the 6 x n_free block in ``Wk[_QR]``.
    ``free_idx`` is a 6-tuple, the first ``n_free`` entries used."""
    for r in range(6):
        for j in range(n_free):
            Wk[_QR + 6 * r + j] = Wk[_M + 6 * r + free_idx[j]]
    for j in range(n_free):
        # the reflector of column j below the diagonal
        s = 0.0
        for r in range(j, 6):
            v = Wk[_QR + 6 * r + j]
            s += v * v
        norm = math.sqrt(s)
        if norm == 0.0:
            continue
        a = Wk[_QR + 6 * j + j]
        alpha = -norm if a >= 0.0 else norm
        v0 = a - alpha
        Wk[_QR + 6 * j + j] = v0
        vnorm2 = s - a * a + v0 * v0
        # apply I - 2 v v^T / (v^T v) to the later columns and to rhs
        for c in range(j + 1, n_free):
            dot = 0.0
            for r in range(j, 6):
                dot += Wk[_QR + 6 * r + j] * Wk[_QR + 6 * r + c]
            f = 2.0 * dot / vnorm2
            for r in range(j, 6):
                Wk[_QR + 6 * r + c] -= f * Wk[_QR + 6 * r + j]
        dot = 0.0
        for r in range(j, 6):
            dot += Wk[_QR + 6 * r + j] * Wk[_RHS + r]
        f = 2.0 * dot / vnorm2
        for r in range(j, 6):
            Wk[_RHS + r] -= f * Wk[_QR + 6 * r + j]
        Wk[_QR + 6 * j + j] = alpha  # R's diagonal (the reflector is no longer needed)
    # back substitution R x = (Q^T rhs)[:n_free]
    for j in range(n_free - 1, -1, -1):
        s = Wk[_RHS + j]
        for c in range(j + 1, n_free):
            s -= Wk[_QR + 6 * j + c] * Wk[_CAND + free_idx[c]]
        Wk[_CAND + free_idx[j]] = s / Wk[_QR + 6 * j + j]


@kernel
def _box_lsq(Wk, y, lo, hi):
    """``model.allocation._box_lsq`` on ``M = Wk[_M]`` (6x6 row-major), from the
    unconstrained ``u_free`` in ``Wk[_U]``; leaves the clipped solution in ``Wk[_U]``, returns
    the iterations."""
    for i in range(6):
        u = Wk[_U + i]
        Wk[_SIDE + i] = -1.0 if u < lo else (1.0 if u > hi else 0.0)
        Wk[_U + i] = min(max(u, lo), hi)
    tol = 1e-12 * (hi - lo)
    for it in range(1, MAX_ITER + 1):
        n_free = 0
        f0 = f1 = f2 = f3 = f4 = f5 = 0
        for i in range(6):
            Wk[_CAND + i] = Wk[_U + i]
            if Wk[_SIDE + i] == 0.0:
                if n_free == 0:
                    f0 = i
                elif n_free == 1:
                    f1 = i
                elif n_free == 2:
                    f2 = i
                elif n_free == 3:
                    f3 = i
                elif n_free == 4:
                    f4 = i
                else:
                    f5 = i
                n_free += 1
        if n_free > 0:
            for r in range(6):
                s = 0.0
                for c in range(6):
                    if Wk[_SIDE + c] != 0.0:
                        s += Wk[_M + 6 * r + c] * Wk[_U + c]
                Wk[_RHS + r] = y[r] - s
            _lstsq_free(Wk, y, n_free, (f0, f1, f2, f3, f4, f5))
        cmin, cmax = Wk[_CAND], Wk[_CAND]
        for i in range(1, 6):
            cmin = min(cmin, Wk[_CAND + i])
            cmax = max(cmax, Wk[_CAND + i])
        if cmin >= lo - tol and cmax <= hi + tol:
            for i in range(6):
                Wk[_U + i] = min(max(Wk[_CAND + i], lo), hi)
            gmax = 0.0
            for c in range(6):  # grad = M^T (M u - y)
                Wk[_GRAD + c] = 0.0
            for r in range(6):
                res = -y[r]
                s = 0.0
                for c in range(6):
                    s += Wk[_M + 6 * r + c] * Wk[_U + c]
                res = s - y[r]
                for c in range(6):
                    Wk[_GRAD + c] += Wk[_M + 6 * r + c] * res
            j, wrong = 0, -math.inf
            for c in range(6):
                gmax = max(gmax, abs(Wk[_GRAD + c]))
                w = Wk[_SIDE + c] * Wk[_GRAD + c]
                if w > wrong:
                    j, wrong = c, w
            if wrong <= 1e-12 * max(1.0, gmax):
                return it
            Wk[_SIDE + j] = 0.0
            continue
        block, best = 0, math.inf
        for i in range(6):
            d = Wk[_CAND + i] - Wk[_U + i]
            Wk[_D + i] = d
            if Wk[_SIDE + i] == 0.0 and d != 0.0:
                b = lo if d < 0.0 else hi
                st = (b - Wk[_U + i]) / d
                if st < best:
                    block, best = i, st
        t = min(max(best, 0.0), 1.0)
        for i in range(6):
            Wk[_U + i] = Wk[_U + i] + t * Wk[_D + i]
        d = Wk[_D + block]
        Wk[_SIDE + block] = -1.0 if d < 0.0 else 1.0
        Wk[_U + block] = lo if d < 0.0 else hi
    for i in range(6):
        Wk[_U + i] = min(max(Wk[_U + i], lo), hi)
    return MAX_ITER


@kernel
def allocate(P, O, Wk):
    """Propeller speeds for the demand ``O[O_WRENCH:+6]``: writes ``w_hz``, ``achieved``,
    ``saturated`` and ``n_at_limit`` into ``O`` (:class:`~flightstack.control.Allocator`)."""
    lo, hi = P[P_U_LO], P[P_U_HI]
    umin, umax, s = math.inf, -math.inf, 0.0
    for r in range(6):
        u = 0.0
        for c in range(6):
            u += P[P_A_INV + 6 * r + c] * O[O_WRENCH + c]
        Wk[_U + r] = u
        s += u
        umin = min(umin, u)
        umax = max(umax, u)
    if umin >= lo and umax <= hi and s == s:
        for r in range(6):
            O[O_W_HZ + r] = math.sqrt(Wk[_U + r])
            O[O_ACHIEVED + r] = O[O_WRENCH + r]
        O[O_SATURATED] = 0.0
        O[O_N_LIMIT] = 0.0
        return
    y = (
        P[P_WEIGHTS] * O[O_WRENCH],
        P[P_WEIGHTS + 1] * O[O_WRENCH + 1],
        P[P_WEIGHTS + 2] * O[O_WRENCH + 2],
        P[P_WEIGHTS + 3] * O[O_WRENCH + 3],
        P[P_WEIGHTS + 4] * O[O_WRENCH + 4],
        P[P_WEIGHTS + 5] * O[O_WRENCH + 5],
    )
    for r in range(6):
        for c in range(6):
            Wk[_M + 6 * r + c] = P[P_WEIGHTS + r] * P[P_A + 6 * r + c]
    _box_lsq(Wk, y, lo, hi)
    tol = P[P_AT_LIMIT]
    n = 0
    for r in range(6):
        u = min(max(Wk[_U + r], lo), hi)
        O[O_W_HZ + r] = math.sqrt(u)
        if u <= lo + tol or u >= hi - tol:
            n += 1
    for r in range(6):
        a = 0.0
        for c in range(6):
            a += P[P_A + 6 * r + c] * min(max(Wk[_U + c], lo), hi)
        O[O_ACHIEVED + r] = a
    O[O_SATURATED] = 1.0
    O[O_N_LIMIT] = float(n)
