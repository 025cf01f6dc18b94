"""One quaternion, rotation or 3-vector in plain Python floats (tuples), for the 1 kHz paths.

:mod:`.so3` is written for stacks of items; on one item numpy's per-call dispatch costs more
than the arithmetic (a 3-vector operation ~1 us, a quaternion product ~10 us). These are the
same formulas for exactly one item with the same conventions (``[w, x, y, z]`` Hamilton,
``R_A_B`` maps B to A, rotation matrices as row tuples); ``tests/model/test_quat_floats.py``
checks them against :mod:`.so3`. They accept any sequence of floats and return tuples.
"""

from __future__ import annotations

import math


def qmul(p, q) -> tuple[float, float, float, float]:
    """Hamilton product ``p * q``."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def qconj(q) -> tuple[float, float, float, float]:
    """The inverse of a unit quaternion."""
    w, x, y, z = q
    return (w, -x, -y, -z)


def qnormalize(q) -> tuple[float, float, float, float]:
    """``q`` scaled to unit norm (its sign kept)."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return (w / n, x / n, y / n, z / n)


def qlog(q) -> tuple[float, float, float]:
    """Rotation vector (angle in [0, pi]) of a unit quaternion; ``q`` and ``-q`` agree."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    k = 2.0 * math.atan2(n, w) / n if n > 1e-12 else 2.0 / max(w, 1e-300)
    return (k * x, k * y, k * z)


def qexp(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Unit quaternion of the rotation vector ``(x, y, z)`` (rad)."""
    th = math.sqrt(x * x + y * y + z * z)
    s = math.sin(0.5 * th) / th if th > 1e-9 else 0.5 - th * th / 48.0
    return (math.cos(0.5 * th), s * x, s * y, s * z)


def qrot(q, v) -> tuple[float, float, float]:
    """``R(q) v`` for a unit quaternion (two cross products, no matrix)."""
    w, qx, qy, qz = q
    vx, vy, vz = v
    tx = 2.0 * (qy * vz - qz * vy)
    ty = 2.0 * (qz * vx - qx * vz)
    tz = 2.0 * (qx * vy - qy * vx)
    return (
        vx + w * tx + qy * tz - qz * ty,
        vy + w * ty + qz * tx - qx * tz,
        vz + w * tz + qx * ty - qy * tx,
    )


def mat_vec(M, v) -> tuple[float, float, float]:
    """``M v`` for a 3x3 given as rows."""
    (a, b, c), (d, e, f), (g, h, i) = M
    x, y, z = v
    return (a * x + b * y + c * z, d * x + e * y + f * z, g * x + h * y + i * z)


def cross(a, b) -> tuple[float, float, float]:
    """``a x b``."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def compose(R1, p1, R2, p2):
    """``(R1 R2, R1 p2 + p1)``: two rigid transforms chained, rotations as rows."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = R1
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = R2
    x, y, z = p2
    return (
        (
            (a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21,
             a00 * b02 + a01 * b12 + a02 * b22),
            (a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21,
             a10 * b02 + a11 * b12 + a12 * b22),
            (a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21,
             a20 * b02 + a21 * b12 + a22 * b22),
        ),
        (
            a00 * x + a01 * y + a02 * z + p1[0],
            a10 * x + a11 * y + a12 * z + p1[1],
            a20 * x + a21 * y + a22 * z + p1[2],
        ),
    )  # fmt: skip
