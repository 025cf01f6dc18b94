"""Batched quaternion operations writing into preallocated arrays (the UKF's sigma points),
and single quaternions written into numpy arrays (the formulas of :mod:`.quat_floats`).

Same convention as :mod:`.so3` (``[w, x, y, z]``, Hamilton), the reference these are tested
against (``tests/estimation/test_kernels.py``). Why not use so3.py directly: its general
functions allocate and cost 20-30 µs each on 31 points on the target machines, which is the
whole budget of a 1 kHz prediction. Here each operation is two or three numpy calls: a
Hamilton product and a rotation matrix are bilinear/quadratic in the components, so they are
one outer product followed by one matrix product with a constant "structure" tensor.
"""

from __future__ import annotations

import numpy as np

from .quat_floats import (
    qcanonical,
    qconj_mul,
    qexp,
    qlog,
    qmul,
    rot_rows_to_quat,
)

_EPS_NORM = 1e-12  # below this the vector part is treated as zero (error < 1e-12 rad)


def _hamilton_tensor() -> np.ndarray:
    """``C`` (16, 4) with ``(p * q)_k = sum_ij p_i q_j C[4 i + j, k]``."""
    C = np.zeros((4, 4, 4))
    # w, x, y, z rows of the product as signed picks of p_i q_j
    table = {
        0: ((0, 0, 1), (1, 1, -1), (2, 2, -1), (3, 3, -1)),
        1: ((0, 1, 1), (1, 0, 1), (2, 3, 1), (3, 2, -1)),
        2: ((0, 2, 1), (1, 3, -1), (2, 0, 1), (3, 1, 1)),
        3: ((0, 3, 1), (1, 2, 1), (2, 1, -1), (3, 0, 1)),
    }
    for k, terms in table.items():
        for i, j, s in terms:
            C[i, j, k] = s
    return C.reshape(16, 4)


def _rotation_tensor() -> np.ndarray:
    """``C`` (16, 9) with ``R(q).ravel() = sum_ij q_i q_j C[4 i + j]`` for a unit ``q``.

    Uses the homogeneous form of the rotation matrix (w^2 + x^2 - y^2 - z^2 on the diagonal),
    which is exactly quadratic in q.
    """
    C = np.zeros((4, 4, 9))
    w, x, y, z = range(4)

    def add(r: int, c: int, i: int, j: int, s: float) -> None:
        C[i, j, 3 * r + c] += s

    for i, s in ((w, 1), (x, 1), (y, -1), (z, -1)):
        add(0, 0, i, i, s)
    for i, s in ((w, 1), (x, -1), (y, 1), (z, -1)):
        add(1, 1, i, i, s)
    for i, s in ((w, 1), (x, -1), (y, -1), (z, 1)):
        add(2, 2, i, i, s)
    off = (  # (row, col, (i, j, s), (i, j, s)): 2 (q_a q_b +- q_c q_d)
        (0, 1, (x, y, 2), (w, z, -2)),
        (0, 2, (x, z, 2), (w, y, 2)),
        (1, 0, (x, y, 2), (w, z, 2)),
        (1, 2, (y, z, 2), (w, x, -2)),
        (2, 0, (x, z, 2), (w, y, -2)),
        (2, 1, (y, z, 2), (w, x, 2)),
    )
    for r, c, *terms in off:
        for i, j, s in terms:
            add(r, c, i, j, s)
    return C.reshape(16, 9)


HAMILTON = _hamilton_tensor()
ROTATION = _rotation_tensor()
HAMILTON.flags.writeable = False
ROTATION.flags.writeable = False


class QuatBatch:
    """Scratch space for batched quaternion operations on up to ``n`` items."""

    def __init__(self, n: int):
        self.n = n
        self._outer = np.empty((n, 4, 4))
        self._th = np.empty(n)
        self._tmp = np.empty(n)

    def exp(self, phi: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Unit quaternions of rotation vectors: (m, 3) -> out (m, 4), m <= n."""
        m = phi.shape[0]
        th, tmp = self._th[:m], self._tmp[:m]
        np.einsum("ij,ij->i", phi, phi, out=th)
        np.sqrt(th, out=th)
        np.multiply(th, 0.5, out=tmp)
        np.cos(tmp, out=out[:, 0])
        np.sin(tmp, out=tmp)
        # sin(th/2)/th; where th ~ 0 the vector part is ~0 too, so the guard's error is nil.
        np.maximum(th, _EPS_NORM, out=th)
        np.divide(tmp, th, out=tmp)
        np.multiply(phi, tmp[:, None], out=out[:, 1:])
        return out

    def log(self, q: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Rotation vectors of unit quaternions with ``w > 0``: (m, 4) -> out (m, 3).

        The sigma points' relative rotations are small (w > 0), so no sign flip is needed.
        """
        m = q.shape[0]
        n, tmp = self._th[:m], self._tmp[:m]
        u = q[:, 1:]
        np.einsum("ij,ij->i", u, u, out=n)
        np.sqrt(n, out=n)
        np.arctan2(n, q[:, 0], out=tmp)
        np.maximum(n, _EPS_NORM, out=n)
        np.divide(tmp, n, out=tmp)
        tmp *= 2.0
        np.multiply(u, tmp[:, None], out=out)
        return out

    def mul(self, p: np.ndarray, q: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Hamilton products ``p * q`` row by row: (m, 4), (m, 4) -> out (m, 4)."""
        m = p.shape[0]
        outer = self._outer[:m]
        np.multiply(p[:, :, None], q[:, None, :], out=outer)
        np.matmul(outer.reshape(m, 16), HAMILTON, out=out)
        return out

    def bilinear(self, p: np.ndarray, q: np.ndarray, C: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Row by row ``outer(p, q).ravel() @ C``: (m, 4), (m, 4), (16, 4) -> out (m, 4) (with
        ``C = HAMILTON`` the Hamilton products)."""
        m = p.shape[0]
        outer = self._outer[:m]
        np.multiply(p[:, :, None], q[:, None, :], out=outer)
        np.matmul(outer.reshape(m, 16), C, out=out)
        return out

    def rot(self, q: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Rotation matrices of unit quaternions: (m, 4) -> out (m, 3, 3)."""
        m = q.shape[0]
        outer = self._outer[:m]
        np.multiply(q[:, :, None], q[:, None, :], out=outer)
        np.matmul(outer.reshape(m, 16), ROTATION, out=out.reshape(m, 9))
        return out


def left_matrix(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """4x4 ``L`` with ``q * p == L @ p`` (so a batch ``P`` (m, 4) maps as ``P @ L.T``)."""
    w, x, y, z = q
    out[0] = w, -x, -y, -z
    out[1] = x, w, -z, y
    out[2] = y, z, w, -x
    out[3] = z, -y, x, w
    return out


# ---- one quaternion into a numpy array: the formulas of :mod:`.quat_floats` ----------------


def mul_into(p: np.ndarray, q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out = p * q`` for single quaternions (out may alias p or q)."""
    out[0], out[1], out[2], out[3] = qmul(p.tolist(), q.tolist())
    return out


def exp_small_into(phi: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector (any angle)."""
    out[0], out[1], out[2], out[3] = qexp(*phi.tolist())
    return out


def normalize_into(q: np.ndarray) -> np.ndarray:
    """Normalise in place and pick ``w >= 0`` (the canonical sign)."""
    q[0], q[1], q[2], q[3] = qcanonical(q.tolist())
    return q


def rot_into(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Rotation matrix of one unit quaternion into ``out`` (3, 3): the formulas of
    :func:`.quat_floats.quat_to_rot_rows` written element by element (through its tuple of
    rows this costs 0.6 us more); the tests check both give the same bits."""
    w, x, y, z = q.tolist()
    out[0, 0] = 1 - 2 * (y * y + z * z)
    out[0, 1] = 2 * (x * y - w * z)
    out[0, 2] = 2 * (x * z + w * y)
    out[1, 0] = 2 * (x * y + w * z)
    out[1, 1] = 1 - 2 * (x * x + z * z)
    out[1, 2] = 2 * (y * z - w * x)
    out[2, 0] = 2 * (x * z - w * y)
    out[2, 1] = 2 * (y * z + w * x)
    out[2, 2] = 1 - 2 * (x * x + y * y)
    return out


def log_into(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Rotation vector (angle in [0, pi]) of one unit quaternion; ``q`` and ``-q`` agree."""
    out[0], out[1], out[2] = qlog(q.tolist())
    return out


def conj_mul_into(p: np.ndarray, q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out = conj(p) * q`` for single quaternions: the rotation from p to q, in p's frame."""
    out[0], out[1], out[2], out[3] = qconj_mul(p.tolist(), q.tolist())
    return out


def rot_to_quat_into(R: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Unit quaternion (``w >= 0``) of one rotation matrix (Shepperd, as ``so3.rot_to_quat``)."""
    out[0], out[1], out[2], out[3] = rot_rows_to_quat(R.tolist())
    return out
