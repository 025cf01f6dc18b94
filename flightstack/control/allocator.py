"""Wrench to propeller speeds for the 500 Hz loop: exact inverse first, prioritised QP when not.

:func:`flightstack.model.allocation.allocate` is the reference: it builds a result record and
clips even when the demand is feasible, ~80 us. Feasible demands are the rule in flight, so
this wrapper does that case itself (one 6x6 product, a min and a max, a square root) and calls
``allocate`` only when the exact ``u = A^-1 wrench`` leaves the box ``[w_min^2, w_max^2]``;
the answer is the same (the tests compare them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.allocation import allocate, priority_weights
from ..model.robot_model import RobotModel

_AT_LIMIT_REL = 1e-9  # a rotor within this fraction of the u range from a bound is "at it"


@dataclass(frozen=True, eq=False)
class AllocationOut:
    w_hz: np.ndarray  # (6,) propeller speeds, unsigned, in [w_min, w_max]
    achieved: np.ndarray  # (6,) [f_R; tau_R] these speeds produce (nominal model)
    saturated: bool  # the demand was outside the input box
    n_at_limit: int  # propellers at a speed limit


class Allocator:
    """Holds the model and the priority weights; ``allocate`` is pure given them."""

    def __init__(self, model: RobotModel, weights: np.ndarray | None = None):
        self.model = model
        self.weights = priority_weights(model) if weights is None else np.array(weights)
        self.A_inv = model.A_inv
        self.lo, self.hi = model.u_min_hz2, model.u_max_hz2
        self._tol = _AT_LIMIT_REL * (self.hi - self.lo)

    def allocate(self, wrench: np.ndarray) -> AllocationOut:
        u = self.A_inv @ wrench
        ul = u.tolist()  # min, max and the NaN check on floats: ~3 us less than numpy's
        s = sum(ul)
        if min(ul) >= self.lo and max(ul) <= self.hi and s == s:
            return AllocationOut(np.sqrt(u), wrench, False, 0)
        res = allocate(self.model, wrench, self.weights)
        n = int(
            np.count_nonzero(
                (res.u_hz2 <= self.lo + self._tol) | (res.u_hz2 >= self.hi - self._tol)
            )
        )
        return AllocationOut(res.w_hz, res.wrench, True, n)
