"""Single-item rotation and 3-vector helpers for the 500 Hz laws (numpy, and plain floats).

:mod:`flightstack.model.so3` is written for stacks of items (the UKF maps sigma points in one
call); on one quaternion its generality costs ~15 us per call, more than the whole law should.
These are the same formulas for exactly one item, with the same conventions
(``[w, x, y, z]`` Hamilton, ``R_A_B`` maps B to A); the tests check them against so3.
"""

from __future__ import annotations

import numpy as np


def rot_from_quat(q: np.ndarray) -> np.ndarray:
    """3x3 rotation of one unit quaternion; ``q`` and ``-q`` give the same matrix."""
    w, x, y, z = q.tolist()  # Python floats: scalar arithmetic without numpy dispatch
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n  # tolerates a slightly non-unit input (as if it were normalised)
    return np.array(
        [
            [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
            [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
            [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
        ]
    )


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` for two 3-vectors (``np.cross`` costs several microseconds)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def clamp(x: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """``x`` clamped to ``[-bound, bound]`` per component (``np.clip`` costs ~4 us of Python
    dispatch on 3-vectors, two ufuncs well under 1 us)."""
    return np.minimum(np.maximum(x, -bound), bound)


# ---- plain-float 3-vectors and 3x3 matrices -------------------------------------------------
# The 500 Hz laws compute on Python floats: on 3-vectors each numpy call costs ~1 us of
# dispatch, more than its arithmetic. A vector is a tuple ``(x, y, z)``, a matrix a tuple of
# three row tuples (what ``ndarray.tolist()`` gives, as tuples or lists). Element-wise
# operations round exactly as numpy's; products and dot products may differ from numpy's in
# the last bit (summation order).


def mat_vec(M, v) -> tuple[float, float, float]:
    """``M v``."""
    (a, b, c), (d, e, f), (g, h, i) = M
    x, y, z = v
    return (a * x + b * y + c * z, d * x + e * y + f * z, g * x + h * y + i * z)


def mat_t_vec(M, v) -> tuple[float, float, float]:
    """``M^T v``."""
    (a, b, c), (d, e, f), (g, h, i) = M
    x, y, z = v
    return (a * x + d * y + g * z, b * x + e * y + h * z, c * x + f * y + i * z)


def mat_t_mat(A, B) -> tuple[tuple[float, float, float], ...]:
    """``A^T B``."""
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = A
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = B
    return (
        (a0 * b0 + a3 * b3 + a6 * b6, a0 * b1 + a3 * b4 + a6 * b7, a0 * b2 + a3 * b5 + a6 * b8),
        (a1 * b0 + a4 * b3 + a7 * b6, a1 * b1 + a4 * b4 + a7 * b7, a1 * b2 + a4 * b5 + a7 * b8),
        (a2 * b0 + a5 * b3 + a8 * b6, a2 * b1 + a5 * b4 + a8 * b7, a2 * b2 + a5 * b5 + a8 * b8),
    )


def cross(a, b) -> tuple[float, float, float]:
    """``a x b`` on float 3-tuples."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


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
