"""The nominal plant of the control-aware check as a compiled kernel: :meth:`NominalPlant.step`
(the tested reference, :mod:`.nominal_plant`) on flat arrays.

:func:`pack_plant` takes a built :class:`~.nominal_plant.NominalPlant` (its constructor is the
one place the constants are derived) and returns ``(C, S)``: the constants and the state, laid
out by the names below. :func:`plant_step` is the step, the same operations in the same order;
the rigid-body terms are recomputed when the links moved by ``Q_TOL_RAD`` (the arm terms by the
control kernels' :func:`~flightstack.control.kernels.laws.arm_terms_into`, the 6x6 inverse by
Gauss-Jordan with partial pivoting).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..control.kernels import layout as CL
from ..control.kernels.laws import arm_terms_into
from ..core.jit import kernel, warmer
from ..model.robot_model import GRAVITY_M_S2
from .nominal_plant import (
    CONTACT_DAMPING_N_S_PER_M,
    CONTACT_STIFFNESS_N_PER_M,
    FRICTION_V_EPS_M_S,
    Q_TOL_RAD,
    NominalPlant,
)

# ---- C: constants -------------------------------------------------------------------------
C_XB, C_YB, C_BASE, C_OFF = 0, 3, 6, 9  # arm plane axes and base (3 each), offsets (2)
C_M1, C_LC1, C_I1, C_M2, C_LC2, C_I2 = 11, 12, 13, 14, 15, 16
C_K, C_D, C_JAM, C_MASS = 17, 19, 21, 25  # stiffness (2), damping (2), J_AM (4), mass
C_A = 26  # allocation matrix (36)
C_WMIN, C_WMAX, C_TAU, C_VMAX, C_AMAX = 62, 63, 64, 65, 67  # ..., v_mot_max (2), a_max (2)
C_PRELOAD, C_KS, C_STROKE, C_MU = 69, 70, 71, 72
C_PIPE_C, C_PIPE_R, C_PIPE_RAD, C_PIPE_H = 73, 76, 85, 86  # centre (3), R_W_P (9)
C_KGEO, C_KARM = 87, 90  # (3), (9)
C_SIZE = 99

# ---- S: state -------------------------------------------------------------------------------
S_P, S_V, S_R, S_W = 0, 3, 6, 15  # position, velocity (W), R_W_R row-major, omega (R)
S_QMOT, S_VMOT, S_QL, S_DQL = 18, 20, 22, 24  # servo and link joints (2 each)
S_AR, S_PROPS = 26, 29  # R^T a_O of the last step (3), propeller speeds (6)
S_FORCE, S_GAP, S_TIP, S_TIPV, S_NOUT = 35, 36, 37, 40, 43
S_RIGQ, S_COM, S_INERTIA, S_MINV = 46, 48, 51, 60  # (2), (3), (9), (36)
S_DT, S_ALPHA = 96, 97
S_ARM = 98  # arm-terms scratch (control kernels' block)
S_SIZE = S_ARM + CL.ARM_SIZE + 32  # + 32: the transforms' scratch


def pack_plant(p: NominalPlant) -> tuple[np.ndarray, np.ndarray]:
    """``(C, S)`` of a plant in its current state."""
    C = np.zeros(C_SIZE)
    C[C_XB : C_XB + 3], C[C_YB : C_YB + 3], C[C_BASE : C_BASE + 3] = p._xB, p._yB, p._b
    C[C_OFF : C_OFF + 2] = p._off
    C[C_M1], C[C_LC1], C[C_I1], C[C_M2], C[C_LC2], C[C_I2] = p.m1, p.lc1, p.I1, p.M2, p.lc2, p.I2
    C[C_K : C_K + 2], C[C_D : C_D + 2] = p.k, p.d
    C[C_JAM : C_JAM + 4] = np.ravel(p.J_AM)
    C[C_MASS] = p.mass
    C[C_A : C_A + 36] = p._A.ravel()
    C[C_WMIN], C[C_WMAX], C[C_TAU] = p.w_min, p.w_max, p.tau_m
    C[C_VMAX : C_VMAX + 2], C[C_AMAX : C_AMAX + 2] = p.v_mot_max, p.a_mot_max
    C[C_PRELOAD], C[C_KS], C[C_STROKE], C[C_MU] = p.preload, p.k_s, p.stroke, p.mu
    C[C_PIPE_C : C_PIPE_C + 3], C[C_PIPE_R : C_PIPE_R + 9] = p.pipe_c, np.ravel(p.pipe_R)
    C[C_PIPE_RAD], C[C_PIPE_H] = p.pipe_r, p.pipe_h
    C[C_KGEO : C_KGEO + 3], C[C_KARM : C_KARM + 9] = p._k_geo, p._k_arm
    S = np.zeros(S_SIZE)
    S[S_P : S_P + 3], S[S_V : S_V + 3], S[S_R : S_R + 9], S[S_W : S_W + 3] = p.p, p.v, p.R, p.w
    S[S_QMOT : S_QMOT + 2], S[S_VMOT : S_VMOT + 2] = p.q_mot, p.v_mot
    S[S_QL : S_QL + 2], S[S_DQL : S_DQL + 2] = p.ql, p.dql
    S[S_AR : S_AR + 3], S[S_PROPS : S_PROPS + 6] = p.a_R, p.props
    S[S_FORCE], S[S_GAP] = p.force_n, p.gap_m
    S[S_TIP : S_TIP + 3], S[S_TIPV : S_TIPV + 3], S[S_NOUT : S_NOUT + 3] = (
        p.tip_W,
        p.tip_v_W,
        p.n_out,
    )
    S[S_RIGQ : S_RIGQ + 2], S[S_COM : S_COM + 3] = p._rigid_q, p._c
    S[S_INERTIA : S_INERTIA + 9], S[S_MINV : S_MINV + 36] = np.ravel(p._I), p._Minv.ravel()
    S[S_DT] = np.nan if p._dt is None else p._dt
    S[S_ALPHA] = p._alpha
    return C, S


@kernel
def _invert6(M, out, base):
    """``out[base:base+36] = inv(M)`` (6x6 row-major, ``M`` overwritten): Gauss-Jordan with
    partial pivoting."""
    for i in range(36):
        out[base + i] = 0.0
    for i in range(6):
        out[base + 7 * i] = 1.0
    for c in range(6):
        piv, best = c, abs(M[6 * c + c])
        for r in range(c + 1, 6):
            if abs(M[6 * r + c]) > best:
                piv, best = r, abs(M[6 * r + c])
        if piv != c:
            for j in range(6):
                M[6 * c + j], M[6 * piv + j] = M[6 * piv + j], M[6 * c + j]
                a, b = out[base + 6 * c + j], out[base + 6 * piv + j]
                out[base + 6 * c + j], out[base + 6 * piv + j] = b, a
        d = M[6 * c + c]
        for j in range(6):
            M[6 * c + j] /= d
            out[base + 6 * c + j] /= d
        for r in range(6):
            if r != c:
                f = M[6 * r + c]
                if f != 0.0:
                    for j in range(6):
                        M[6 * r + j] -= f * M[6 * c + j]
                        out[base + 6 * r + j] -= f * out[base + 6 * c + j]


@kernel
def _rigid(C, S, P, M6):
    """:meth:`NominalPlant._rigid` at the current links (``P`` the control kernels' model
    constants, ``M6`` scratch of 36)."""
    q0, q1 = S[S_QL], S[S_QL + 1]
    T = S[S_ARM + CL.ARM_SIZE :]
    arm_terms_into(P, S, S_ARM, q0, q1, T[:16], T[16:])
    c0, c1, c2 = S[S_ARM + CL.ARM_COM], S[S_ARM + CL.ARM_COM + 1], S[S_ARM + CL.ARM_COM + 2]
    m = C[C_MASS]
    Cx = (0.0, -c2, c1, c2, 0.0, -c0, -c1, c0, 0.0)
    for i in range(36):
        M6[i] = 0.0
    for i in range(3):
        M6[6 * i + i] = m
        for j in range(3):
            M6[6 * i + 3 + j] = -m * Cx[3 * i + j]
            M6[6 * (3 + i) + j] = m * Cx[3 * i + j]
            M6[6 * (3 + i) + 3 + j] = S[S_ARM + CL.ARM_M22 + 3 * i + j]
    _invert6(M6, S, S_MINV)
    S[S_COM], S[S_COM + 1], S[S_COM + 2] = c0, c1, c2
    for i in range(9):
        S[S_INERTIA + i] = S[S_ARM + CL.ARM_M22 + i]
    S[S_RIGQ], S[S_RIGQ + 1] = q0, q1


@kernel
def _contact(C, S, tip, vtip):
    """:meth:`NominalPlant._contact`: the pipe's force on the tip (W); sets force, gap, n."""
    P = C[C_PIPE_R : C_PIPE_R + 9]
    d0, d1, d2 = tip[0] - C[C_PIPE_C], tip[1] - C[C_PIPE_C + 1], tip[2] - C[C_PIPE_C + 2]
    x = P[0] * d0 + P[3] * d1 + P[6] * d2
    y = P[1] * d0 + P[4] * d1 + P[7] * d2
    z = P[2] * d0 + P[5] * d1 + P[8] * d2
    rho = math.hypot(y, z)
    S[S_FORCE] = 0.0
    if rho < 1e-9 or abs(x) > C[C_PIPE_H]:
        S[S_GAP] = math.inf
        return (0.0, 0.0, 0.0)
    uy, uz = y / rho, z / rho
    n0, n1, n2 = P[1] * uy + P[2] * uz, P[4] * uy + P[5] * uz, P[7] * uy + P[8] * uz
    S[S_NOUT], S[S_NOUT + 1], S[S_NOUT + 2] = n0, n1, n2
    pen = C[C_PIPE_RAD] - rho
    S[S_GAP] = max(-pen, 0.0)
    if pen <= 0.0:
        return (0.0, 0.0, 0.0)
    k_c = CONTACT_STIFFNESS_N_PER_M
    dd = C[C_PRELOAD] / k_c
    if pen <= dd:
        f = k_c * pen
    elif pen <= dd + C[C_STROKE]:
        f = C[C_PRELOAD] + C[C_KS] * (pen - dd)
    else:
        f = C[C_PRELOAD] + C[C_KS] * C[C_STROKE] + k_c * (pen - dd - C[C_STROKE])
    vx, vy, vz = vtip
    vn = vx * n0 + vy * n1 + vz * n2
    f = max(0.0, f - CONTACT_DAMPING_N_S_PER_M * vn)
    t0, t1, t2 = vx - vn * n0, vy - vn * n1, vz - vn * n2
    sp = math.sqrt(t0**2 + t1**2 + t2**2 + FRICTION_V_EPS_M_S**2)
    k = -C[C_MU] * f / sp
    S[S_FORCE] = f
    return (f * n0 + k * t0, f * n1 + k * t1, f * n2 + k * t2)


@kernel
def _rotate(S, wx, wy, wz, dt):
    """``R <- R exp(hat(w) dt)`` in place (nominal_plant._rotate)."""
    x, y, z = wx * dt, wy * dt, wz * dt
    th2 = x * x + y * y + z * z
    if th2 < 1e-16:
        a, b = 1.0, 0.5
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    e0, e1, e2 = 1.0 - b * (y * y + z * z), -a * z + b * x * y, a * y + b * x * z
    e3, e4, e5 = a * z + b * x * y, 1.0 - b * (x * x + z * z), -a * x + b * y * z
    e6, e7, e8 = -a * y + b * x * z, a * x + b * y * z, 1.0 - b * (x * x + y * y)
    for i in range(3):
        r0, r1, r2 = S[S_R + 3 * i], S[S_R + 3 * i + 1], S[S_R + 3 * i + 2]
        S[S_R + 3 * i] = r0 * e0 + r1 * e3 + r2 * e6
        S[S_R + 3 * i + 1] = r0 * e1 + r1 * e4 + r2 * e7
        S[S_R + 3 * i + 2] = r0 * e2 + r1 * e5 + r2 * e8


@kernel
def plant_step(C, S, P, M6, dt, w_cmd, vm_cmd0, vm_cmd1):
    """:meth:`NominalPlant.step` with the propeller commands ``w_cmd`` (6) and the servo
    velocity commands held for ``dt``."""
    q1, q2 = S[S_QL], S[S_QL + 1]
    if not (abs(q1 - S[S_RIGQ]) < Q_TOL_RAD and abs(q2 - S[S_RIGQ + 1]) < Q_TOL_RAD):
        _rigid(C, S, P, M6)
    if dt != S[S_DT]:
        S[S_DT], S[S_ALPHA] = dt, 1.0 - math.exp(-dt / C[C_TAU])
    alpha, w_lo, w_hi = S[S_ALPHA], C[C_WMIN], C[C_WMAX]
    for i in range(6):
        p = S[S_PROPS + i]
        S[S_PROPS + i] = p + (min(max(w_cmd[i], w_lo), w_hi) - p) * alpha
    fx = fy = fz = tx = ty = tz = 0.0
    for c in range(6):
        pc = S[S_PROPS + c]
        u = pc * pc
        fx += C[C_A + c] * u
        fy += C[C_A + 6 + c] * u
        fz += C[C_A + 12 + c] * u
        tx += C[C_A + 18 + c] * u
        ty += C[C_A + 24 + c] * u
        tz += C[C_A + 30 + c] * u
    R0, R1, R2 = S[S_R], S[S_R + 1], S[S_R + 2]
    R3, R4, R5 = S[S_R + 3], S[S_R + 4], S[S_R + 5]
    R6, R7, R8 = S[S_R + 6], S[S_R + 7], S[S_R + 8]
    wx, wy, wz = S[S_W], S[S_W + 1], S[S_W + 2]
    dq1, dq2 = S[S_DQL], S[S_DQL + 1]
    off0, off1 = C[C_OFF], C[C_OFF + 1]
    ph1 = q1 + off0
    ph2 = ph1 + q2 + off1
    c1, s1, c2, s2 = math.cos(ph1), math.sin(ph1), math.cos(ph2), math.sin(ph2)
    a1, L2, na1 = C[C_KGEO], C[C_KGEO + 1], C[C_KGEO + 2]
    eX, eY = a1 * c1, a1 * s1
    tX, tY = eX + L2 * c2, eY + L2 * s2
    d2 = dq1 + dq2
    vtX = na1 * s1 * dq1 - L2 * s2 * d2
    vtY = a1 * c1 * dq1 + L2 * c2 * d2
    xB0, xB1, xB2 = C[C_XB], C[C_XB + 1], C[C_XB + 2]
    yB0, yB1, yB2 = C[C_YB], C[C_YB + 1], C[C_YB + 2]
    b0, b1, b2 = C[C_BASE], C[C_BASE + 1], C[C_BASE + 2]
    rx, ry, rz = b0 + xB0 * tX + yB0 * tY, b1 + xB1 * tX + yB1 * tY, b2 + xB2 * tX + yB2 * tY
    ux = wy * rz - wz * ry + xB0 * vtX + yB0 * vtY
    uy = wz * rx - wx * rz + xB1 * vtX + yB1 * vtY
    uz = wx * ry - wy * rx + xB2 * vtX + yB2 * vtY
    p0, p1, p2 = S[S_P], S[S_P + 1], S[S_P + 2]
    v0, v1, v2 = S[S_V], S[S_V + 1], S[S_V + 2]
    tip = (p0 + R0 * rx + R1 * ry + R2 * rz, p1 + R3 * rx + R4 * ry + R5 * rz,
           p2 + R6 * rx + R7 * ry + R8 * rz)  # fmt: skip
    vtip = (v0 + R0 * ux + R1 * uy + R2 * uz, v1 + R3 * ux + R4 * uy + R5 * uz,
            v2 + R6 * ux + R7 * uy + R8 * uz)  # fmt: skip
    Fw0, Fw1, Fw2 = _contact(C, S, tip, vtip)
    Fx = R0 * Fw0 + R3 * Fw1 + R6 * Fw2
    Fy = R1 * Fw0 + R4 * Fw1 + R7 * Fw2
    Fz = R2 * Fw0 + R5 * Fw1 + R8 * Fw2
    g = -GRAVITY_M_S2
    gx, gy, gz = R6 * g, R7 * g, R8 * g
    m = C[C_MASS]
    cx, cy, cz = S[S_COM], S[S_COM + 1], S[S_COM + 2]
    I = S[S_INERTIA : S_INERTIA + 9]
    kx, ky, kz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
    wwcx, wwcy, wwcz = wy * kz - wz * ky, wz * kx - wx * kz, wx * ky - wy * kx
    Iwx = I[0] * wx + I[1] * wy + I[2] * wz
    Iwy = I[3] * wx + I[4] * wy + I[5] * wz
    Iwz = I[6] * wx + I[7] * wy + I[8] * wz
    mgx, mgy, mgz = m * gx, m * gy, m * gz
    rhs = (
        fx + mgx + Fx - m * wwcx,
        fy + mgy + Fy - m * wwcy,
        fz + mgz + Fz - m * wwcz,
        tx + cy * mgz - cz * mgy + ry * Fz - rz * Fy - (wy * Iwz - wz * Iwy),
        ty + cz * mgx - cx * mgz + rz * Fx - rx * Fz - (wz * Iwx - wx * Iwz),
        tz + cx * mgy - cy * mgx + rx * Fy - ry * Fx - (wx * Iwy - wy * Iwx),
    )
    aRx = aRy = aRz = dwx = dwy = dwz = 0.0
    for j in range(6):
        r = rhs[j]
        aRx += S[S_MINV + j] * r
        aRy += S[S_MINV + 6 + j] * r
        aRz += S[S_MINV + 12 + j] * r
        dwx += S[S_MINV + 18 + j] * r
        dwy += S[S_MINV + 24 + j] * r
        dwz += S[S_MINV + 30 + j] * r
    S[S_AR], S[S_AR + 1], S[S_AR + 2] = aRx, aRy, aRz
    hx, hy, hz = gx - aRx, gy - aRy, gz - aRz
    gX = hx * xB0 + hy * xB1 + hz * xB2
    gY = hx * yB0 + hy * yB1 + hz * yB2
    FX = Fx * xB0 + Fy * xB1 + Fz * xB2
    FY = Fx * yB0 + Fy * yB1 + Fz * yB2
    M2, lc2 = C[C_M2], C[C_LC2]
    K = C[C_KARM : C_KARM + 9]
    m1lc1, M2lc2, C11, A11, B11, L22, A12, M22, H = (
        K[0],
        K[1],
        K[2],
        K[3],
        K[4],
        K[5],
        K[6],
        K[7],
        K[8],
    )
    c2X, c2Y = eX + lc2 * c2, eY + lc2 * s2
    tau_g1 = m1lc1 * (c1 * gY - s1 * gX) + M2 * (c2X * gY - c2Y * gX)
    tau_g2 = M2lc2 * (c2 * gY - s2 * gX)
    tau_f1 = tX * FY - tY * FX
    tau_f2 = (tX - eX) * FY - (tY - eY) * FX
    J00, J01, J10, J11 = C[C_JAM], C[C_JAM + 1], C[C_JAM + 2], C[C_JAM + 3]
    qm0, qm1 = S[S_QMOT], S[S_QMOT + 1]
    vm0, vm1 = S[S_VMOT], S[S_VMOT + 1]
    k1, k2 = C[C_K], C[C_K + 1]
    d1, d2_ = C[C_D], C[C_D + 1]
    tau_e1 = k1 * (J00 * qm0 + J01 * qm1 - q1) + d1 * (J00 * vm0 + J01 * vm1 - dq1)
    tau_e2 = k2 * (J10 * qm0 + J11 * qm1 - q2) + d2_ * (J10 * vm0 + J11 * vm1 - dq2)
    q2o = q2 + off1
    cq2, sq2 = math.cos(q2o), math.sin(q2o)
    I2 = C[C_I2]
    M11 = C11 + M2 * (A11 + B11 * cq2)
    M12 = I2 + M2 * (L22 + A12 * cq2)
    h = H * sq2
    e1 = tau_e1 + tau_g1 + tau_f1 + h * dq2 * (2 * dq1 + dq2)
    e2 = tau_e2 + tau_g2 + tau_f2 - h * dq1 * dq1
    det = M11 * M22 - M12 * M12
    dd1 = (M22 * e1 - M12 * e2) / det
    dd2 = (M11 * e2 - M12 * e1) / det
    v0 = v0 + (R0 * aRx + R1 * aRy + R2 * aRz) * dt
    v1 = v1 + (R3 * aRx + R4 * aRy + R5 * aRz) * dt
    v2 = v2 + (R6 * aRx + R7 * aRy + R8 * aRz) * dt
    S[S_V], S[S_V + 1], S[S_V + 2] = v0, v1, v2
    S[S_P] = p0 + v0 * dt
    S[S_P + 1] = p1 + v1 * dt
    S[S_P + 2] = p2 + v2 * dt
    S[S_W], S[S_W + 1], S[S_W + 2] = wx + dwx * dt, wy + dwy * dt, wz + dwz * dt
    dq1 += dd1 * dt
    dq2 += dd2 * dt
    S[S_DQL], S[S_DQL + 1] = dq1, dq2
    S[S_QL], S[S_QL + 1] = q1 + dq1 * dt, q2 + dq2 * dt
    _rotate(S, S[S_W], S[S_W + 1], S[S_W + 2], dt)
    goal = min(max(vm_cmd0, -C[C_VMAX]), C[C_VMAX])
    dv = C[C_AMAX] * dt
    vm0 += min(max(goal - vm0, -dv), dv)
    goal = min(max(vm_cmd1, -C[C_VMAX + 1]), C[C_VMAX + 1])
    dv = C[C_AMAX + 1] * dt
    vm1 += min(max(goal - vm1, -dv), dv)
    S[S_VMOT], S[S_VMOT + 1] = vm0, vm1
    S[S_QMOT], S[S_QMOT + 1] = qm0 + vm0 * dt, qm1 + vm1 * dt
    for i in range(3):
        S[S_TIP + i] = tip[i]
        S[S_TIPV + i] = vtip[i]


@warmer
def _warm() -> None:
    a1 = numba.types.Array(numba.types.float64, 1, "C")
    f8 = numba.types.float64
    plant_step.compile((a1, a1, a1, a1, f8, a1, f8, f8))
