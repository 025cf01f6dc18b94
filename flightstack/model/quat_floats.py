"""One quaternion, rotation or 3-vector in plain Python floats (tuples), for the 1 kHz paths.

:mod:`.so3` is the reference, written for stacks of items; on one item numpy's per-call
dispatch costs more than the arithmetic (a 3-vector operation ~1 us, a quaternion product
~10 us). These are the same formulas for exactly one item with the same conventions
(``[w, x, y, z]`` Hamilton, ``R_A_B`` maps B to A, rotation matrices as row tuples);
``tests/model/test_quat_floats.py`` checks them against :mod:`.so3`. They accept any sequence
of floats and return tuples, except the last two (:func:`rot_from_quat`, :func:`cross3`),
which take and return one numpy item. Products and dot products may differ from numpy's in
the last bit (summation order); element-wise operations round as numpy's.
"""

from __future__ import annotations

import math

import numpy as np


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


def qcanonical(q) -> tuple[float, float, float, float]:
    """``q`` scaled to unit norm with ``w >= 0`` (the canonical one of ``q``, ``-q``)."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def qconj_mul(p, q) -> tuple[float, float, float, float]:
    """``conj(p) * q``: the rotation from p to q, in p's frame."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw + px * qx + py * qy + pz * qz,
        pw * qx - px * qw - py * qz + pz * qy,
        pw * qy + px * qz - py * qw - pz * qx,
        pw * qz - px * qy + py * qx - pz * qw,
    )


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


def qz_axis(q) -> tuple[float, float, float]:
    """``R(q) z``: the third column of the rotation of a unit quaternion."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def quat_to_rot_rows(q) -> tuple[tuple[float, float, float], ...]:
    """Rotation matrix of a unit quaternion, as three row tuples."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def rot_rows_to_quat(R) -> tuple[float, float, float, float]:
    """Unit quaternion (``w >= 0``) of a rotation given as three rows, Shepperd's method as
    ``so3.rot_to_quat`` (the largest squared component is the pivot)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
    tr = r00 + r11 + r22
    k = max(range(4), key=(tr, r00, r11, r22).__getitem__)
    pivot = (tr, r00, r11, r22)[k]
    s = 2.0 * math.sqrt(max(1.0 + 2.0 * pivot - tr, 1e-300))  # 4 * |pivot component|
    if k == 0:
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif k == 1:
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif k == 2:
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    return qcanonical(q)


def mat_vec(M, v) -> tuple[float, float, float]:
    """``M v`` for a 3x3 given as rows."""
    (a, b, c), (d, e, f), (g, h, i) = M
    x, y, z = v
    return (a * x + b * y + c * z, d * x + e * y + f * z, g * x + h * y + i * z)


def mat_t_vec(M, v) -> tuple[float, float, float]:
    """``M^T v`` for a 3x3 given as rows."""
    (a, b, c), (d, e, f), (g, h, i) = M
    x, y, z = v
    return (a * x + d * y + g * z, b * x + e * y + h * z, c * x + f * y + i * z)


def mat_t_mat(A, B) -> tuple[tuple[float, float, float], ...]:
    """``A^T B`` for two 3x3 given as rows."""
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = A
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = B
    return (
        (a0 * b0 + a3 * b3 + a6 * b6, a0 * b1 + a3 * b4 + a6 * b7, a0 * b2 + a3 * b5 + a6 * b8),
        (a1 * b0 + a4 * b3 + a7 * b6, a1 * b1 + a4 * b4 + a7 * b7, a1 * b2 + a4 * b5 + a7 * b8),
        (a2 * b0 + a5 * b3 + a8 * b6, a2 * b1 + a5 * b4 + a8 * b7, a2 * b2 + a5 * b5 + a8 * b8),
    )


def cross(a, b) -> tuple[float, float, float]:
    """``a x b``."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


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


# ---- one numpy item in, one numpy item out -------------------------------------------------


def rot_from_quat(q: np.ndarray) -> np.ndarray:
    """3x3 rotation of one quaternion; ``q`` and ``-q`` give the same matrix, and a slightly
    non-unit ``q`` is treated as if it were normalised."""
    w, x, y, z = q.tolist()  # Python floats: scalar arithmetic without numpy dispatch
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n
    return np.array(
        [
            [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
            [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
            [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
        ]
    )


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` for two numpy 3-vectors (``np.cross`` costs several microseconds)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
