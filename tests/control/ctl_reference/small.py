"""Single-item rotation helpers for the 500 Hz laws (pure numpy + math).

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
