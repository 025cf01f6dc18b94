"""Compiled (numba) kernels of the 15-D error-state UKF: the 1 kHz prediction, the pose
correction and the linear carry of a late correction, allocation-free.

The same formulas as the numpy reference (:mod:`.ukf`, :mod:`.process`, :mod:`.pose_update`,
:mod:`.late_fusion`) to rounding (tests/estimation/test_compiled.py); :mod:`.compiled` binds
them. Every array is made once by the caller (float64, 1-D, C-contiguous) and only viewed
here; scalars are Python ``int``/``float``/``bool``, one signature each: :func:`warm_up`
compiles them and then forbids compiling. Cached machine code; no ``fastmath``. The array
layouts: docs/estimation.md.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model.robot_model import GRAVITY_M_S2

N = 15  # error state
NX = 16  # nominal state
M = 2 * N + 1  # sigma points
NN = N * N

_G_Z = -GRAVITY_M_S2
_EPS = 1e-12  # as process.py / model/quat_batch.py: below this a vector part is treated as zero

# ---- layouts of the flat arrays --------------------------------------------------------------
# model: sigma weights, gamma, Q(dt) = ((Q3 dt + Q2) dt + Q1) dt, MoCap body offset in R
M_WM = 0
M_WC = M_WM + M
M_GAMMA = M_WC + M
M_Q1 = M_GAMMA + 1
M_Q2 = M_Q1 + NN
M_Q3 = M_Q2 + NN
M_OR = M_Q3 + NN
M_LEVER = M_OR + 3
MODEL_SIZE = M_LEVER + 1
# st: the filter
S_X = 0
S_P = S_X + NX
S_F = S_P + NN
STATE_SIZE = S_F + NN
# iv: the covariance's interval
I_X0 = 0
I_P0 = I_X0 + NX
I_A = I_P0 + NN
I_FS = I_A + NN
I_G = I_FS + NN
I_N = I_G + NN  # samples so far
I_DT = I_N + 1  # its length (s)
I_U = I_DT + 1  # sum of the step inputs times their dt: gyro (3), acc (3)
INTERVAL_SIZE = I_U + 6
# hist: per entry t (1), x (16), P (225), F (225), u (7), each field contiguous over entries
H_ENTRY = 1 + NX + NN + NN + 7
# work
W_L = 0
W_X = W_L + NN  # propagated errors (M, N)
W_XC = W_X + M * N  # central point
W_MEAN = W_XC + NX
W_T1 = W_MEAN + N  # two (N, N) temporaries
W_T2 = W_T1 + NN
W_MB = W_T2 + NN  # two (N, 6) carried factors
W_Z = W_MB + 2 * N * 6  # pose sigma predictions (M, 6)
W_S = W_Z + M * 6  # (6, 6) innovation covariance, then its factor
W_C = W_S + 36
W_CI = W_C + 36
W_PXZ = W_CI + 36  # (N, 6)
WORK_SIZE = W_PXZ + N * 6
# out: a pose correction
O_D2 = 0
O_DX = 1
O_B = O_DX + N  # (N, 6)
O_W = O_B + N * 6
O_Y = O_W + 6
O_SD = O_Y + 6  # diagonal of S
OUT_SIZE = O_SD + 6

OK, NOT_POSITIVE_DEFINITE, NOT_FINITE = 0, 1, 2

_jit = njit(cache=True, nogil=True, error_model="numpy")


def make_model(Wm, Wc, gamma, Q1, Q2, Q3, offset_R_m) -> np.ndarray:
    """The constant ``model`` array from the sigma weights, the noise polynomial's matrices
    (:class:`.process.ImuProcess`) and the MoCap body's offset in R."""
    m = np.zeros(MODEL_SIZE)
    m[M_WM : M_WM + M] = Wm
    m[M_WC : M_WC + M] = Wc
    m[M_GAMMA] = gamma
    m[M_Q1 : M_Q1 + NN] = np.ravel(Q1)
    m[M_Q2 : M_Q2 + NN] = np.ravel(Q2)
    m[M_Q3 : M_Q3 + NN] = np.ravel(Q3)
    m[M_OR : M_OR + 3] = offset_R_m
    m[M_LEVER] = 1.0 if np.any(np.asarray(offset_R_m) != 0.0) else 0.0
    return m


def history_views(buf: np.ndarray, capacity: int):
    """``(t, x, P, F, u)`` views of a history buffer of ``capacity * H_ENTRY`` floats."""
    c = capacity
    o_x, o_P = c, c + c * NX
    o_F = o_P + c * NN
    o_u = o_F + c * NN
    return (
        buf[0:c],
        buf[o_x:o_P].reshape(c, NX),
        buf[o_P:o_F].reshape(c, N, N),
        buf[o_F:o_u].reshape(c, N, N),
        buf[o_u : o_u + 7 * c].reshape(c, 7),
    )


@_jit
def _hist(hist):
    c = hist.size // H_ENTRY
    o_x, o_P = c, c + c * NX
    o_F = o_P + c * NN
    o_u = o_F + c * NN
    return (
        hist[0:c],
        hist[o_x:o_P].reshape((c, NX)),
        hist[o_P:o_F].reshape((c, N, N)),
        hist[o_F:o_u].reshape((c, N, N)),
        hist[o_u : o_u + 7 * c].reshape((c, 7)),
    )


# ---- small linear algebra ---------------------------------------------------------------------


@_jit
def cholesky(A, L, n):
    """Lower Cholesky factor of the lower triangle of ``A`` (n, n) into ``L`` (its upper
    triangle zeroed); 0, or ``j + 1`` if the pivot of column ``j`` is not positive (as
    LAPACK's ``dpotrf`` info)."""
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return j + 1
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
        for i in range(j):
            L[i, j] = 0.0
    return 0


@_jit
def _lower_inverse(C, Ci, n):
    """Inverse of a lower-triangular ``C`` (nonzero diagonal) into ``Ci``."""
    for j in range(n):
        for i in range(j):
            Ci[i, j] = 0.0
        Ci[j, j] = 1.0 / C[j, j]
        for i in range(j + 1, n):
            s = 0.0
            for k in range(j, i):
                s -= C[i, k] * Ci[k, j]
            Ci[i, j] = s / C[i, i]


@_jit
def _matmul(A, B, C):
    """``C = A B`` (C distinct from A and B)."""
    n, m, p = A.shape[0], A.shape[1], B.shape[1]
    for i in range(n):
        for j in range(p):
            C[i, j] = 0.0
        for k in range(m):
            a = A[i, k]
            for j in range(p):
                C[i, j] += a * B[k, j]


@_jit
def _inverse(A, Ai, T):
    """Inverse of a square ``A`` into ``Ai`` by Gauss-Jordan with partial pivoting (``T``
    scratch of A's shape); False if singular."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            T[i, j] = A[i, j]
            Ai[i, j] = 1.0 if i == j else 0.0
    for c in range(n):
        p, best = c, abs(T[c, c])
        for r in range(c + 1, n):
            if abs(T[r, c]) > best:
                p, best = r, abs(T[r, c])
        if best == 0.0:
            return False
        if p != c:
            for j in range(n):
                T[c, j], T[p, j] = T[p, j], T[c, j]
                Ai[c, j], Ai[p, j] = Ai[p, j], Ai[c, j]
        d = 1.0 / T[c, c]
        for j in range(n):
            T[c, j] *= d
            Ai[c, j] *= d
        for r in range(n):
            if r != c:
                f = T[r, c]
                if f != 0.0:
                    for j in range(n):
                        T[r, j] -= f * T[c, j]
                        Ai[r, j] -= f * Ai[c, j]
    return True


@_jit
def _add_noise(model, P, dt):
    """``P += Q(dt)``, the same operations as :meth:`.process.ImuProcess.add_noise`."""
    Q1 = model[M_Q1 : M_Q1 + NN].reshape((N, N))
    Q2 = model[M_Q2 : M_Q2 + NN].reshape((N, N))
    Q3 = model[M_Q3 : M_Q3 + NN].reshape((N, N))
    for i in range(N):
        for j in range(N):
            P[i, j] += ((Q3[i, j] * dt + Q2[i, j]) * dt + Q1[i, j]) * dt


# ---- the process model -------------------------------------------------------------------------


@_jit
def propagate_mean(x, g0, g1, g2, a0, a1, a2, dt):
    """The nominal state over ``dt`` in place (:meth:`.process.ImuProcess.propagate_mean`)."""
    px, py, pz, vx, vy, vz = x[0], x[1], x[2], x[3], x[4], x[5]
    w, i, j, k = x[6], x[7], x[8], x[9]
    fx, fy, fz = a0 - x[13], a1 - x[14], a2 - x[15]
    h = 0.5 * dt
    hx, hy, hz = (g0 - x[10]) * h, (g1 - x[11]) * h, (g2 - x[12]) * h
    th = math.sqrt(hx * hx + hy * hy + hz * hz)
    sn = math.sin(th) / max(th, 0.5 * _EPS)
    dw, dx, dy, dz = math.cos(th), sn * hx, sn * hy, sn * hz
    ax = fx + (1 - 2 * (dy * dy + dz * dz)) * fx + 2 * (dx * dy - dw * dz) * fy
    ax += 2 * (dx * dz + dw * dy) * fz
    ay = fy + 2 * (dx * dy + dw * dz) * fx + (1 - 2 * (dx * dx + dz * dz)) * fy
    ay += 2 * (dy * dz - dw * dx) * fz
    az = fz + 2 * (dx * dz - dw * dy) * fx + 2 * (dy * dz + dw * dx) * fy
    az += (1 - 2 * (dx * dx + dy * dy)) * fz
    gwx = (1 - 2 * (j * j + k * k)) * ax + 2 * (i * j - w * k) * ay + 2 * (i * k + w * j) * az
    gwy = 2 * (i * j + w * k) * ax + (1 - 2 * (i * i + k * k)) * ay + 2 * (j * k - w * i) * az
    gwz = 2 * (i * k - w * j) * ax + 2 * (j * k + w * i) * ay + (1 - 2 * (i * i + j * j)) * az
    a, b = 0.25 * dt * dt, 0.5 * dt
    gdt = _G_Z * dt
    x[0] = px + dt * vx + a * gwx
    x[1] = py + dt * vy + a * gwy
    x[2] = pz + dt * vz + a * gwz + 0.5 * dt * gdt
    x[3] = vx + b * gwx
    x[4] = vy + b * gwy
    x[5] = vz + b * gwz + gdt
    x[6] = w * dw - i * dx - j * dy - k * dz
    x[7] = w * dx + i * dw + j * dz - k * dy
    x[8] = w * dy - i * dz + j * dw + k * dx
    x[9] = w * dz + i * dy - j * dx + k * dw


@_jit
def _unscented(model, x0, P0, g0, g1, g2, a0, a1, a2, dt, transition, xc, P, F, mean, work):
    """The unscented transform of the process over ``dt`` from ``(x0, P0)``
    (:meth:`.process.ImuProcess.propagate_factor_T` and the products of :mod:`.ukf`):
    ``xc`` the propagated central point, ``P`` the covariance of the propagated errors (no
    noise), ``F`` the regressed transition if ``transition``, ``mean`` their mean error.
    Returns OK or NOT_POSITIVE_DEFINITE (then nothing is written)."""
    L = work[W_L : W_L + NN].reshape((N, N))
    X = work[W_X : W_X + M * N].reshape((M, N))
    if cholesky(P0, L, N) != 0:
        return NOT_POSITIVE_DEFINITE
    gamma = model[M_GAMMA]
    w, qi, qj, qk = x0[6], x0[7], x0[8], x0[9]
    r00, r01, r02 = 1 - 2 * (qj * qj + qk * qk), 2 * (qi * qj - w * qk), 2 * (qi * qk + w * qj)
    r10, r11, r12 = 2 * (qi * qj + w * qk), 1 - 2 * (qi * qi + qk * qk), 2 * (qj * qk - w * qi)
    r20, r21, r22 = 2 * (qi * qk - w * qj), 2 * (qj * qk + w * qi), 1 - 2 * (qi * qi + qj * qj)
    h = 0.5 * dt
    ug0, ug1, ug2 = (g0 - x0[10]) * h, (g1 - x0[11]) * h, (g2 - x0[12]) * h
    f0, f1, f2 = a0 - x0[13], a1 - x0[14], a2 - x0[15]
    aa, bb = 0.25 * dt * dt, 0.5 * dt
    mh = -0.5 * dt
    # the central point first (its increment is every point's reference), then the others
    c0w = c0x = c0y = c0z = 0.0
    y0p0 = y0p1 = y0p2 = y0v0 = y0v1 = y0v2 = 0.0
    for jj in range(M):
        # the point's error chi: 0, +gamma L e_k, -gamma L e_k
        if jj == 0:
            k, sg = 0, 0.0
        elif jj <= N:
            k, sg = jj - 1, gamma
        else:
            k, sg = jj - 1 - N, -gamma
        e = X[jj]  # filled below; chi components read from L
        dp0, dp1, dp2 = sg * L[0, k], sg * L[1, k], sg * L[2, k]
        dv0, dv1, dv2 = sg * L[3, k], sg * L[4, k], sg * L[5, k]
        t0, t1, t2 = sg * L[6, k], sg * L[7, k], sg * L[8, k]
        b0, b1, b2 = sg * L[9, k], sg * L[10, k], sg * L[11, k]
        c0, c1, c2 = sg * L[12, k], sg * L[13, k], sg * L[14, k]
        # exp(dtheta) from the half vector
        hx, hy, hz = 0.5 * t0, 0.5 * t1, 0.5 * t2
        th = math.sqrt(hx * hx + hy * hy + hz * hz)
        ew = math.cos(th)
        s = math.sin(th) / max(th, 0.5 * _EPS)
        ex, ey, ez = hx * s, hy * s, hz * s
        # the rotation increment dq = exp((omega - db_g) dt)
        hx, hy, hz = ug0 + mh * b0, ug1 + mh * b1, ug2 + mh * b2
        th = math.sqrt(hx * hx + hy * hy + hz * hz)
        dw = math.cos(th)
        s = math.sin(th) / max(th, 0.5 * _EPS)
        dx, dy, dz = hx * s, hy * s, hz * s
        # the specific force at both ends of the step, g = f + R(dq) f, then R(dtheta) g
        fx, fy, fz = f0 - c0, f1 - c1, f2 - c2
        gx = fx + (1 - 2 * (dy * dy + dz * dz)) * fx + 2 * (dx * dy - dw * dz) * fy
        gx += 2 * (dx * dz + dw * dy) * fz
        gy = fy + 2 * (dx * dy + dw * dz) * fx + (1 - 2 * (dx * dx + dz * dz)) * fy
        gy += 2 * (dy * dz - dw * dx) * fz
        gz = fz + 2 * (dx * dz - dw * dy) * fx + 2 * (dy * dz + dw * dx) * fy
        gz += (1 - 2 * (dx * dx + dy * dy)) * fz
        sx = (1 - 2 * (ey * ey + ez * ez)) * gx + 2 * (ex * ey - ew * ez) * gy
        sx += 2 * (ex * ez + ew * ey) * gz
        sy = 2 * (ex * ey + ew * ez) * gx + (1 - 2 * (ex * ex + ez * ez)) * gy
        sy += 2 * (ey * ez - ew * ex) * gz
        sz = 2 * (ex * ez - ew * ey) * gx + 2 * (ey * ez + ew * ex) * gy
        sz += (1 - 2 * (ex * ex + ey * ey)) * gz
        rx = r00 * sx + r01 * sy + r02 * sz
        ry = r10 * sx + r11 * sy + r12 * sz
        rz = r20 * sx + r21 * sy + r22 * sz
        yp0 = dp0 + dt * dv0 + aa * rx
        yp1 = dp1 + dt * dv1 + aa * ry
        yp2 = dp2 + dt * dv2 + aa * rz
        yv0, yv1, yv2 = dv0 + bb * rx, dv1 + bb * ry, dv2 + bb * rz
        if jj == 0:
            c0w, c0x, c0y, c0z = dw, -dx, -dy, -dz
            y0p0, y0p1, y0p2, y0v0, y0v1, y0v2 = yp0, yp1, yp2, yv0, yv1, yv2
        e[0], e[1], e[2] = yp0 - y0p0, yp1 - y0p1, yp2 - y0p2
        e[3], e[4], e[5] = yv0 - y0v0, yv1 - y0v1, yv2 - y0v2
        # attitude error log(dq_0^-1 * exp(dtheta) * dq)
        mw = ew * dw - ex * dx - ey * dy - ez * dz
        mx = ew * dx + ex * dw + ey * dz - ez * dy
        my = ew * dy - ex * dz + ey * dw + ez * dx
        mz = ew * dz + ex * dy - ey * dx + ez * dw
        uw = c0w * mw - c0x * mx - c0y * my - c0z * mz
        ux = c0w * mx + c0x * mw + c0y * mz - c0z * my
        uy = c0w * my - c0x * mz + c0y * mw + c0z * mx
        uz = c0w * mz + c0x * my - c0y * mx + c0z * mw
        nu = math.sqrt(ux * ux + uy * uy + uz * uz)
        kk = 2.0 * math.atan2(nu, uw) / max(nu, _EPS)
        e[6], e[7], e[8] = ux * kk, uy * kk, uz * kk
        e[9], e[10], e[11], e[12], e[13], e[14] = b0, b1, b2, c0, c1, c2
    # the central point itself
    gdt = _G_Z * dt
    xc[0] = x0[0] + dt * x0[3] + y0p0
    xc[1] = x0[1] + dt * x0[4] + y0p1
    xc[2] = x0[2] + dt * x0[5] + y0p2 + 0.5 * dt * gdt
    xc[3] = x0[3] + y0v0
    xc[4] = x0[4] + y0v1
    xc[5] = x0[5] + y0v2 + gdt
    dw, dx, dy, dz = c0w, -c0x, -c0y, -c0z
    xc[6] = w * dw - qi * dx - qj * dy - qk * dz
    xc[7] = w * dx + qi * dw + qj * dz - qk * dy
    xc[8] = w * dy - qi * dz + qj * dw + qk * dx
    xc[9] = w * dz + qi * dy - qj * dx + qk * dw
    for r in range(10, NX):
        xc[r] = x0[r]
    # weighted mean and covariance of the errors
    for r in range(N):
        s = 0.0
        for jj in range(M):
            s += model[M_WM + jj] * X[jj, r]
        mean[r] = s
    T = work[W_T1 : W_T1 + NN].reshape((N, N))
    for r in range(N):
        for c in range(N):
            T[r, c] = 0.0
    for jj in range(M):
        wc = model[M_WC + jj]
        for r in range(N):
            d = (X[jj, r] - mean[r]) * wc
            for c in range(r + 1):
                T[r, c] += d * (X[jj, c] - mean[c])
    for r in range(N):
        for c in range(r + 1):
            P[r, c] = T[r, c]
            P[c, r] = T[r, c]
    if transition:
        # F = D^T L^-1 (D^T's columns the +/- differences over 2 gamma): F L = D^T, row by row
        inv2g = 1.0 / (2.0 * gamma)
        for r in range(N):
            for c in range(N - 1, -1, -1):
                s = (X[1 + c, r] - X[1 + N + c, r]) * inv2g
                for i in range(c + 1, N):
                    s -= F[r, i] * L[i, c]
                F[r, c] = s / L[c, c]
    return OK


@_jit
def _fold_mean(x, e):
    """Reset: the nominal state ``[+]`` the mean error (:meth:`.ukf.ErrorStateUkf._fold_mean`)."""
    w, i, j, k = x[6], x[7], x[8], x[9]
    ex, ey, ez = e[6], e[7], e[8]
    th = math.sqrt(ex * ex + ey * ey + ez * ez)
    s = math.sin(0.5 * th) / th if th > 1e-9 else 0.5 - th * th / 48.0
    c, ex, ey, ez = math.cos(0.5 * th), s * ex, s * ey, s * ez
    qw = w * c - i * ex - j * ey - k * ez
    qx = w * ex + i * c + j * ez - k * ey
    qy = w * ey - i * ez + j * c + k * ex
    qz = w * ez + i * ey - j * ex + k * c
    nq = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if qw < 0.0:
        nq = -nq
    for r in range(6):
        x[r] += e[r]
    x[6], x[7], x[8], x[9] = qw / nq, qx / nq, qy / nq, qz / nq
    for r in range(6):
        x[10 + r] += e[9 + r]


@_jit
def predict(model, st, iv, hist, work, slot, t_s, g0, g1, g2, a0, a1, a2, dt, every, transition):
    """One IMU step of :meth:`.vehicle.VehicleEstimator._predict`: the unscented prediction
    (``every`` 1, the regressed transition if ``transition``), or the interval covariance's
    step (``every`` > 1: the mean, ``P = F P F^T + Q`` with ``F = I + A dt``, and at the
    interval's last step the transform over the whole interval); then, if the state and
    the covariance's trace are finite, the step is written to history entry ``slot``.
    Returns OK, NOT_POSITIVE_DEFINITE or NOT_FINITE."""
    x = st[S_X : S_X + NX]
    P = st[S_P : S_P + NN].reshape((N, N))
    F = st[S_F : S_F + NN].reshape((N, N))
    xc = work[W_XC : W_XC + NX]
    mean = work[W_MEAN : W_MEAN + N]
    F_step = F
    if every == 1:
        if _unscented(model, x, P, g0, g1, g2, a0, a1, a2, dt, transition, xc, P, F, mean, work):
            return NOT_POSITIVE_DEFINITE
        x[:] = xc
        _add_noise(model, P, dt)
        _fold_mean(x, mean)
    else:
        A = iv[I_A : I_A + NN].reshape((N, N))
        F_step = iv[I_FS : I_FS + NN].reshape((N, N))
        G = iv[I_G : I_G + NN].reshape((N, N))
        T1 = work[W_T1 : W_T1 + NN].reshape((N, N))
        T2 = work[W_T2 : W_T2 + NN].reshape((N, N))
        for r in range(N):
            for c in range(N):
                F_step[r, c] = A[r, c] * dt + (1.0 if r == c else 0.0)
        propagate_mean(x, g0, g1, g2, a0, a1, a2, dt)
        _matmul(F_step, P, T1)
        for r in range(N):  # P = (F P) F^T
            for c in range(N):
                s = 0.0
                for i in range(N):
                    s += T1[r, i] * F_step[c, i]
                P[r, c] = s
        _add_noise(model, P, dt)
        iv[I_U] += g0 * dt
        iv[I_U + 1] += g1 * dt
        iv[I_U + 2] += g2 * dt
        iv[I_U + 3] += a0 * dt
        iv[I_U + 4] += a1 * dt
        iv[I_U + 5] += a2 * dt
        iv[I_DT] += dt
        iv[I_N] += 1.0
        if iv[I_N] < every:
            _matmul(F_step, G, T1)  # G = F G: the interval's transition so far
            G[:, :] = T1
        else:
            T = iv[I_DT]
            u0, u1, u2 = iv[I_U] / T, iv[I_U + 1] / T, iv[I_U + 2] / T
            u3, u4, u5 = iv[I_U + 3] / T, iv[I_U + 4] / T, iv[I_U + 5] / T
            x0 = iv[I_X0 : I_X0 + NX]
            P0 = iv[I_P0 : I_P0 + NN].reshape((N, N))
            if _unscented(model, x0, P0, u0, u1, u2, u3, u4, u5, T, True, xc, P, F, mean, work):
                return NOT_POSITIVE_DEFINITE
            _add_noise(model, P, T)
            _fold_mean(x, mean)
            inv_T = 1.0 / T
            for r in range(N):
                for c in range(N):
                    A[r, c] = (F[r, c] - (1.0 if r == c else 0.0)) * inv_T
            # this step's share of the interval's transition, F_interval G^-1
            if not _inverse(G, T1, T2):
                return NOT_POSITIVE_DEFINITE
            _matmul(F, T1, F_step)
            start_interval(st, iv)
    # the guards, then the history entry
    s = 0.0
    for r in range(N):
        s += P[r, r]
    if not math.isfinite(s):
        return NOT_FINITE
    for r in range(NX):
        if not math.isfinite(x[r]):
            return NOT_FINITE
    ht, hx, hP, hF, hu = _hist(hist)
    ht[slot] = t_s
    hx[slot] = x
    hP[slot] = P
    hF[slot] = F_step
    u = hu[slot]
    u[0], u[1], u[2], u[3], u[4], u[5], u[6] = g0, g1, g2, a0, a1, a2, dt
    return OK


@_jit
def start_interval(st, iv):
    """The covariance's next interval starts from the current state
    (:meth:`.vehicle.VehicleEstimator._start_interval`)."""
    iv[I_X0 : I_X0 + NX] = st[S_X : S_X + NX]
    iv[I_P0 : I_P0 + NN] = st[S_P : S_P + NN]
    G = iv[I_G : I_G + NN].reshape((N, N))
    for r in range(N):
        for c in range(N):
            G[r, c] = 1.0 if r == c else 0.0
    iv[I_N] = 0.0
    iv[I_DT] = 0.0
    for r in range(6):
        iv[I_U + r] = 0.0


# ---- the pose update ----------------------------------------------------------------------------


@_jit
def pose_correction(model, hist, slot, R_meas, p0, p1, p2, q0, q1, q2, q3, work, out):
    """:meth:`.pose_update.PoseUpdater.correction` of history entry ``slot`` by a measured
    pose (position, unit quaternion), into ``out`` (d2, dx, B, w, y, S's diagonal).
    Returns OK; NOT_FINITE if the innovation is not finite or ``S`` is not positive definite
    (then only ``y`` is written: the pose is rejected); NOT_POSITIVE_DEFINITE if the prior's
    covariance is not (the reference raises)."""
    _, hx, hP, _, _ = _hist(hist)
    x = hx[slot]
    L = work[W_L : W_L + NN].reshape((N, N))
    if cholesky(hP[slot], L, N) != 0:
        return NOT_POSITIVE_DEFINITE
    gamma = model[M_GAMMA]
    Z = work[W_Z : W_Z + M * 6].reshape((M, 6))
    w, qi, qj, qk = x[6], x[7], x[8], x[9]
    r00, r01, r02 = 1 - 2 * (qj * qj + qk * qk), 2 * (qi * qj - w * qk), 2 * (qi * qk + w * qj)
    r10, r11, r12 = 2 * (qi * qj + w * qk), 1 - 2 * (qi * qi + qk * qk), 2 * (qj * qk - w * qi)
    r20, r21, r22 = 2 * (qi * qk - w * qj), 2 * (qj * qk + w * qi), 1 - 2 * (qi * qi + qj * qj)
    o0, o1, o2 = model[M_OR], model[M_OR + 1], model[M_OR + 2]
    lever = model[M_LEVER] != 0.0
    for jj in range(M):
        if jj == 0:
            k, sg = 0, 0.0
        elif jj <= N:
            k, sg = jj - 1, gamma
        else:
            k, sg = jj - 1 - N, -gamma
        z = Z[jj]
        for r in range(3):
            z[r] = sg * L[r, k]
            z[3 + r] = sg * L[6 + r, k]
        if lever:  # R(q_hat) (R(exp(dtheta)) - I) o_R
            t0, t1, t2 = z[3], z[4], z[5]
            th = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            ew = math.cos(0.5 * th)
            s = math.sin(0.5 * th) / max(th, _EPS)
            ex, ey, ez = t0 * s, t1 * s, t2 * s
            lx = (ew * ew + ex * ex - ey * ey - ez * ez) * o0 + 2 * (ex * ey - ew * ez) * o1
            lx += 2 * (ex * ez + ew * ey) * o2 - o0
            ly = 2 * (ex * ey + ew * ez) * o0 + (ew * ew - ex * ex + ey * ey - ez * ez) * o1
            ly += 2 * (ey * ez - ew * ex) * o2 - o1
            lz = 2 * (ex * ez - ew * ey) * o0 + 2 * (ey * ez + ew * ex) * o1
            lz += (ew * ew - ex * ex - ey * ey + ez * ez) * o2 - o2
            z[0] += r00 * lx + r01 * ly + r02 * lz
            z[1] += r10 * lx + r11 * ly + r12 * lz
            z[2] += r20 * lx + r21 * ly + r22 * lz
    zbar = out[O_Y : O_Y + 6]  # the predicted mean first, then the innovation
    for r in range(6):
        s = 0.0
        for jj in range(M):
            s += model[M_WM + jj] * Z[jj, r]
        zbar[r] = s
    S = work[W_S : W_S + 36].reshape((6, 6))
    Pxz = work[W_PXZ : W_PXZ + N * 6].reshape((N, 6))
    S[:, :] = 0.0
    Pxz[:, :] = 0.0
    for jj in range(M):
        if jj == 0:
            k, sg = 0, 0.0
        elif jj <= N:
            k, sg = jj - 1, gamma
        else:
            k, sg = jj - 1 - N, -gamma
        wc = model[M_WC + jj]
        for c in range(6):
            yw = (Z[jj, c] - zbar[c]) * wc
            for r in range(6):
                S[r, c] += (Z[jj, r] - zbar[r]) * yw
            for r in range(N):
                Pxz[r, c] += sg * L[r, k] * yw
    for r in range(6):
        for c in range(6):
            S[r, c] += R_meas[r, c]
    # the innovation in the chart around the prior
    y = zbar
    y[0] = p0 - (x[0] + (r00 * o0 + r01 * o1 + r02 * o2)) - zbar[0]
    y[1] = p1 - (x[1] + (r10 * o0 + r11 * o1 + r12 * o2)) - zbar[1]
    y[2] = p2 - (x[2] + (r20 * o0 + r21 * o1 + r22 * o2)) - zbar[2]
    dw = w * q0 + qi * q1 + qj * q2 + qk * q3  # conj(q_hat) * q_M
    dx = w * q1 - qi * q0 - qj * q3 + qk * q2
    dy = w * q2 + qi * q3 - qj * q0 - qk * q1
    dz = w * q3 - qi * q2 + qj * q1 - qk * q0
    if dw < 0.0:
        dw, dx, dy, dz = -dw, -dx, -dy, -dz
    nd = math.sqrt(dx * dx + dy * dy + dz * dz)
    kk = 2.0 * math.atan2(nd, dw) / nd if nd > 1e-12 else 2.0 / max(dw, 1e-300)
    y[3], y[4], y[5] = kk * dx - zbar[3], kk * dy - zbar[4], kk * dz - zbar[5]
    for r in range(6):
        if not math.isfinite(y[r]):
            return NOT_FINITE
    C = work[W_C : W_C + 36].reshape((6, 6))
    Ci = work[W_CI : W_CI + 36].reshape((6, 6))
    if cholesky(S, C, 6) != 0:
        return NOT_FINITE
    _lower_inverse(C, Ci, 6)
    wv = out[O_W : O_W + 6]
    d2 = 0.0
    for r in range(6):
        s = 0.0
        for c in range(r + 1):
            s += Ci[r, c] * y[c]
        wv[r] = s
        d2 += s * s
    B = out[O_B : O_B + N * 6].reshape((N, 6))
    for r in range(N):
        for c in range(6):  # B = P_xz C^-T
            s = 0.0
            for i in range(c + 1):
                s += Pxz[r, i] * Ci[c, i]
            B[r, c] = s
    for r in range(N):
        s = 0.0
        for c in range(6):
            s += B[r, c] * wv[c]
        out[O_DX + r] = s
    for r in range(6):
        out[O_SD + r] = S[r, r]
    out[O_D2] = d2
    return OK


@_jit
def carry_linear(st, iv, hist, s, head, out, work):
    """:func:`.late_fusion.carry_linear` of the correction in ``out`` (``dx = B w``,
    ``dP = B B^T``, computed at history entry ``s``) over the entries ``s .. head`` (sequence
    numbers), then the filter's state from the head entry and a new covariance interval."""
    _, hx, hP, hF, _ = _hist(hist)
    cap = hx.shape[0]
    B = out[O_B : O_B + N * 6].reshape((N, 6))
    wv = out[O_W : O_W + 6]
    MB = work[W_MB : W_MB + N * 6].reshape((N, 6))
    MBn = work[W_MB + N * 6 : W_MB + 2 * N * 6].reshape((N, 6))
    dX = work[W_MEAN : W_MEAN + N]
    MB[:, :] = B
    for seq in range(s, head + 1):
        i = seq % cap
        if seq > s:  # M_j B = F_j (M_{j-1} B)
            Fj = hF[i]
            for r in range(N):
                for c in range(6):
                    v = 0.0
                    for k in range(N):
                        v += Fj[r, k] * MB[k, c]
                    MBn[r, c] = v
            MB[:, :] = MBn
        for r in range(N):
            v = 0.0
            for c in range(6):
                v += MB[r, c] * wv[c]
            dX[r] = v
        P = hP[i]
        for r in range(N):
            for c in range(N):
                v = 0.0
                for k in range(6):
                    v += MB[r, k] * MB[c, k]
                P[r, c] -= v
        # recentre the attitude chart: G = I - hat(dtheta / 2) on the attitude rows, columns
        h0, h1, h2 = 0.5 * dX[6], 0.5 * dX[7], 0.5 * dX[8]
        for c in range(N):
            p6, p7, p8 = P[6, c], P[7, c], P[8, c]
            P[6, c] = p6 + h2 * p7 - h1 * p8
            P[7, c] = -h2 * p6 + p7 + h0 * p8
            P[8, c] = h1 * p6 - h0 * p7 + p8
        for r in range(N):
            p6, p7, p8 = P[r, 6], P[r, 7], P[r, 8]
            P[r, 6] = p6 + h2 * p7 - h1 * p8
            P[r, 7] = -h2 * p6 + p7 + h0 * p8
            P[r, 8] = h1 * p6 - h0 * p7 + p8
        for r in range(N):
            for c in range(r):
                v = (P[r, c] + P[c, r]) * 0.5
                P[r, c] = v
                P[c, r] = v
        x = hx[i]
        for r in range(6):
            x[r] += dX[r]
            x[10 + r] += dX[9 + r]
        ex, ey, ez = dX[6], dX[7], dX[8]
        th = math.sqrt(ex * ex + ey * ey + ez * ez)
        sn = 0.5 - th * th / 48.0 if th < 1e-4 else math.sin(0.5 * th) / th
        ew, ex, ey, ez = math.cos(0.5 * th), sn * ex, sn * ey, sn * ez
        pw, px, py, pz = x[6], x[7], x[8], x[9]
        rw = pw * ew - px * ex - py * ey - pz * ez
        rx = pw * ex + px * ew + py * ez - pz * ey
        ry = pw * ey - px * ez + py * ew + pz * ex
        rz = pw * ez + px * ey - py * ex + pz * ew
        n = math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
        x[6], x[7], x[8], x[9] = rw / n, rx / n, ry / n, rz / n
    h = head % cap
    st[S_X : S_X + NX] = hx[h]
    st[S_P : S_P + NN] = hP[h].reshape((NN,))
    start_interval(st, iv)


# ---- start-up ------------------------------------------------------------------------------------

_WARM = [False]


def warm_up() -> None:
    """Compile (or load from the cache) every kernel with the one signature the estimator
    calls it with, then forbid further compilation: call at start-up, before arming (the
    ``ukf`` task does, at construction). Idempotent."""
    if _WARM[0]:
        return
    from .layout import N_ERROR

    assert N_ERROR == N
    model = make_model(np.full(M, 1.0 / M), np.full(M, 1.0 / M), 1.0, np.eye(N) * 1e-6,
                       np.zeros((N, N)), np.zeros((N, N)), np.zeros(3))  # fmt: skip
    st, iv = np.zeros(STATE_SIZE), np.zeros(INTERVAL_SIZE)
    hist, work, out = np.zeros(4 * H_ENTRY), np.zeros(WORK_SIZE), np.zeros(OUT_SIZE)
    st[S_X + 6] = 1.0
    st[S_P : S_P + NN] = np.eye(N).ravel() * 1e-4
    start_interval(st, iv)
    predict(model, st, iv, hist, work, 0, 0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 9.8, 0.001, 1, True)
    predict(model, st, iv, hist, work, 1, 0.002, 0.0, 0.0, 0.0, 0.0, 0.0, 9.8, 0.001, 2, True)
    pose_correction(model, hist, 1, np.eye(6) * 1e-6, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
                    work, out)  # fmt: skip
    carry_linear(st, iv, hist, 0, 1, out, work)
    for kernel in KERNELS:
        kernel.disable_compile()
    _WARM[0] = True


KERNELS = (predict, start_interval, pose_correction, carry_linear)
