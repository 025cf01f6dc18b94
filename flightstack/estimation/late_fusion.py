"""Fusing a pose at its capture time, however late: two equivalent ways to bring the
correction from the capture time to now.

Both start the same way: the history entry nearest the capture time ``c`` gives the prior
there, the unscented update gives the correction ``dx_c`` and the covariance reduction
``dP_c = K S K^T = B B^T`` (:mod:`.pose_update`). Then:

* **linear** (default): the correction is carried along the stored steps with the UKF's own
  regressed transitions ``F_j`` (``P_{j,j-1} P_{j-1}^-1``, from the sigma points of step j):
  ``M_c = I, M_j = F_j M_{j-1}``, and for every stored entry ``j = c .. now``
  ``x_j [+]= M_j dx_c``, ``P_j -= (M_j B)(M_j B)^T``. For a linear system this is exactly the
  re-propagated filter (the covariance evolution does not depend on the measurements and
  the mean is linear in the correction; Larsen et al. 1998 carry the same term); here it is
  first order in the correction (millimetres, milliradians), and it costs one 15x15 product
  per stored step instead of one full UKF prediction per stored step (measured by
  ``tools/bench/ukf.py``). Entries between ``c`` and now are corrected too, so the next
  late pose starts from a prior that already contains this one.
* **replay** (reference): restore the prior at ``c``, apply the correction, and run the UKF
  prediction again over every stored IMU input up to now, rewriting the entries. Exact for
  the UKF, but 100 ms of latency is 100 predictions in one tick.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.so3 import quat_exp, quat_mul
from . import layout as L
from .history import History
from .ukf import ErrorStateUkf


def carry_linear(history: History, s: int, B: np.ndarray, w: np.ndarray) -> None:
    """Apply the correction ``dx = B w``, ``dP = B B^T`` computed at entry ``s`` to the
    entries ``s .. head`` in place.

    Only the 15x6 factor is carried (``M_j B = F_j (M_{j-1} B)``): the reduction stays rank 6
    along the way, and a step costs one 15x15 by 15x6 product.
    """
    n = L.N_ERROR
    i0, i1 = history.slot(s), history.slot(history.head)
    m = history.head - s + 1
    # the entries as one slice when they do not wrap around the ring (views, in place)
    idx = slice(i0, i1 + 1) if i0 + m - 1 == i1 else history.slots(s)
    MB = _buffer(m, n, B.shape[1])
    MB[0] = B
    F = history.F[idx]
    for k in range(1, m):
        np.dot(F[k], MB[k - 1], out=MB[k])
    dX = MB @ w  # (m, 15)
    P = history.P[idx]
    P -= MB @ np.swapaxes(MB, 1, 2)
    # recentre every entry's attitude chart on its corrected attitude (see apply_correction):
    # G = I - hat(dtheta) / 2 touches only the attitude rows and columns of P
    A = (0.5 * dX[:, 6:9]) @ _MINUS_HAT
    A += _EYE3
    A = A.reshape(m, 3, 3)
    P[:, 6:9, :] = A @ P[:, 6:9, :]
    P[:, :, 6:9] = P[:, :, 6:9] @ np.swapaxes(A, 1, 2)
    P += np.swapaxes(P, 1, 2)
    P *= 0.5
    view = isinstance(idx, slice)  # P and x are the history's own entries: no write-back
    if not view:
        history.P[idx] = P
    x = history.x[idx]
    x[:, 0:6] += dX[:, 0:6]
    x[:, 10:16] += dX[:, 9:15]
    if m <= _FLOAT_ROWS:  # a few entries: plain floats beat numpy's per-call cost
        for xk, d in zip(x, dX[:, L.E_TH].tolist(), strict=True):
            xk[L.X_Q] = _rotated(xk[L.X_Q].tolist(), d)
    else:
        q = quat_mul(x[:, L.X_Q], quat_exp(dX[:, L.E_TH]))
        x[:, L.X_Q] = q / np.linalg.norm(q, axis=1, keepdims=True)
    if not view:
        history.x[idx] = x


_FLOAT_ROWS = 12


def _rotated(q: list[float], d: list[float]) -> tuple[float, float, float, float]:
    """``q * exp(d)`` normalised (the vectorised branch's formulas, for one quaternion)."""
    x, y, z = d
    th = math.sqrt(x * x + y * y + z * z)
    s = 0.5 - th * th / 48.0 if th < 1e-4 else math.sin(0.5 * th) / th
    ew, ex, ey, ez = math.cos(0.5 * th), s * x, s * y, s * z
    pw, px, py, pz = q
    r = (
        pw * ew - px * ex - py * ey - pz * ez,
        pw * ex + px * ew + py * ez - pz * ey,
        pw * ey - px * ez + py * ew + pz * ex,
        pw * ez + px * ey - py * ex + pz * ew,
    )
    n = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3])
    return (r[0] / n, r[1] / n, r[2] / n, r[3] / n)


# I - hat(h) = (h @ _MINUS_HAT + _EYE3).reshape(3, 3): the chart recentring of carry_linear
_MINUS_HAT = np.zeros((3, 9))
_MINUS_HAT[2, 1], _MINUS_HAT[1, 2], _MINUS_HAT[0, 5] = 1.0, -1.0, 1.0
_MINUS_HAT[2, 3], _MINUS_HAT[1, 6], _MINUS_HAT[0, 7] = -1.0, 1.0, -1.0
_EYE3 = np.eye(3).ravel()
_MB = [np.empty((0, L.N_ERROR, 6))]


def _buffer(m: int, n: int, k: int) -> np.ndarray:
    """A reusable (m, n, k) work array (grown to the longest carry seen, then kept)."""
    a = _MB[0]
    if a.shape[0] < m or a.shape[1:] != (n, k):
        a = _MB[0] = np.empty((max(m, a.shape[0]), n, k))
    return a[:m]


def replay(
    history: History,
    s: int,
    ukf: ErrorStateUkf,
    apply,
    transition: bool,
) -> None:
    """Re-run the filter from entry ``s``: ``apply(x, P)`` corrects the prior there in place,
    then every stored IMU input from ``s + 1`` to the head is predicted again."""
    i = history.slot(s)
    ukf.set_state(history.x[i], history.P[i])
    apply(ukf.x, ukf.P)
    history.x[i] = ukf.x
    history.P[i] = ukf.P
    for j in range(s + 1, history.head + 1):
        i = history.slot(j)
        u = history.u[i]
        ukf.predict(u[0:3], u[3:6], float(u[6]), transition=transition)
        history.x[i] = ukf.x
        history.P[i] = ukf.P
        if transition:
            history.F[i] = ukf.F
