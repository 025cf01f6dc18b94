"""Clamps and low-passes for the 500 Hz laws, on one numpy 3-vector or on float 3-tuples.

The rotations and 3-vector products the laws use are the model's
(:mod:`flightstack.model.quat_floats`); these are the laws' own saturations and filters.
"""

from __future__ import annotations

import numpy as np


def clamp(x: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """``x`` clamped to ``[-bound, bound]`` per component (``np.clip`` costs ~4 us of Python
    dispatch on 3-vectors, two ufuncs well under 1 us)."""
    return np.minimum(np.maximum(x, -bound), bound)


def toward3(lp, x, k: float) -> tuple[float, float, float]:
    """One step of a first-order low-pass on float 3-tuples: ``lp + k (x - lp)``."""
    return (lp[0] + k * (x[0] - lp[0]), lp[1] + k * (x[1] - lp[1]), lp[2] + k * (x[2] - lp[2]))


def clamp3(x, bound) -> tuple[float, float, float]:
    """:func:`clamp` on float 3-tuples (the same max-then-min, so the same NaN behaviour)."""
    return (
        min(max(x[0], -bound[0]), bound[0]),
        min(max(x[1], -bound[1]), bound[1]),
        min(max(x[2], -bound[2]), bound[2]),
    )
