"""The control laws as compiled kernels on flat arrays (see :mod:`.layout`).

The same equations, clamps, limits and order of operations as the Python-float laws of
:mod:`flightstack.control.attitude`, :mod:`~flightstack.control.position`,
:mod:`~flightstack.control.integral` and :mod:`~flightstack.model.arm_terms` (the tested
reference; tests/control/test_kernels.py runs both side by side). Vectors are float tuples
or slices of the state array ``S``; nothing here allocates. ``_pmax``/``_pmin`` are Python's
``max``/``min`` on two floats (the first argument wins ties and NaNs).
"""

from __future__ import annotations

import math

from ...core.jit import kernel
from .layout import (
    ARM_COM,
    ARM_JV,
    ARM_M22,
    ARM_MGC,
    ARM_PRE,
    ARM_Q,
    P_CROD,
    P_DH,
    P_E_MAX,
    P_EPS_BELOW,
    P_EPS_I,
    P_EV_MAX,
    P_EW_MAX,
    P_G1,
    P_J_R,
    P_KD,
    P_KD_A,
    P_KI,
    P_KI_A,
    P_KP,
    P_KP_A,
    P_KP_EXTRA,
    P_KV,
    P_KV_HOLD_S,
    P_MASS,
    P_MG,
    P_MIX,
    P_MPT,
    P_MU,
    P_OBS_FRAC,
    P_OBS_L,
    P_OBS_LIM,
    P_OBS_TAN,
    P_PUSH_N,
    P_PUSH_RAMP_S,
    P_Q_TOL,
    P_SIGMA_MAX,
    P_T_R_B,
    P_TOOL_L,
    S_CONTACT_S,
    S_D,
    S_D0,
    S_D_LP,
    S_DE,
    S_DE_R,
    S_E_E,
    S_E_R,
    S_FF,
    S_FF_TIP,
    S_INT_E,
    S_SIGMA,
    S_XI,
    S_XI_LP,
    S_Z,
    S_Z_VALID,
)

_HOLD_TAU_S = 1.0  # position._HOLD_TAU_S
_V_EPS2 = 0.002**2  # position._V_EPS2


@kernel
def _pmax(a, b):
    return b if b > a else a


@kernel
def _pmin(a, b):
    return b if b < a else a


@kernel
def _clamp(x, b):
    return _pmin(_pmax(x, -b), b)


# ---- arm terms --------------------------------------------------------------------------------


@kernel
def _dh_times(T, a, alpha, d, theta, out):
    """``out = T @ dh_transform(a, alpha, d, theta)`` (4x4 row-major as 16-slices)."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    B0, B1, B2, B3 = ct, -st * ca, st * sa, a * ct
    B4, B5, B6, B7 = st, ct * ca, -ct * sa, a * st
    B9, B10, B11 = sa, ca, d
    for i in range(4):
        t0, t1, t2, t3 = T[4 * i], T[4 * i + 1], T[4 * i + 2], T[4 * i + 3]
        out[4 * i] = t0 * B0 + t1 * B4
        out[4 * i + 1] = t0 * B1 + t1 * B5 + t2 * B9
        out[4 * i + 2] = t0 * B2 + t1 * B6 + t2 * B10
        out[4 * i + 3] = t0 * B3 + t1 * B7 + t2 * B11 + t3


@kernel
def _mix_row(P, k, o):
    m0, m1, m2, m3 = (
        P[P_MIX + 4 * k],
        P[P_MIX + 4 * k + 1],
        P[P_MIX + 4 * k + 2],
        P[P_MIX + 4 * k + 3],
    )
    return (
        m0 * o[0][0] + m1 * o[1][0] + m2 * o[2][0] + m3 * o[3][0],
        m0 * o[0][1] + m1 * o[1][1] + m2 * o[2][1] + m3 * o[3][1],
        m0 * o[0][2] + m1 * o[1][2] + m2 * o[2][2] + m3 * o[3][2],
    )


@kernel
def arm_terms_into(P, S, base, q0, q1, T1, T2):
    """The arm terms of :func:`flightstack.model.arm_terms.arm_terms` at ``(q0, q1)`` into
    the block of ``S`` at ``base``; ``T1``, ``T2`` scratch (16 each)."""
    TB = P[P_T_R_B : P_T_R_B + 16]
    _dh_times(TB, P[P_DH], P[P_DH + 1], P[P_DH + 2], q0 + P[P_DH + 3], T1)
    _dh_times(T1, P[P_DH + 4], P[P_DH + 5], P[P_DH + 6], q1 + P[P_DH + 7], T2)
    L = P[P_TOOL_L]
    o = (
        (TB[3], TB[7], TB[11]),
        (T1[3], T1[7], T1[11]),
        (T2[3], T2[7], T2[11]),
        (T2[0] * L + T2[3], T2[4] * L + T2[7], T2[8] * L + T2[11]),
    )
    total = P[P_MASS]
    mt = (P[P_MPT], P[P_MPT + 1], P[P_MPT + 2], P[P_MPT + 3])
    c_rod = (P[P_CROD], P[P_CROD + 1], P[P_CROD + 2])
    # point masses p_k = sum_j mix[k, j] o_j
    pk = (_mix_row(P, 0, o), _mix_row(P, 1, o), _mix_row(P, 2, o), _mix_row(P, 3, o))
    scalar = 0.0
    for k in range(4):
        p = pk[k]
        scalar += mt[k] * (p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
    scalar += c_rod[0] + c_rod[1] + c_rod[2]
    x = ((T1[0], T1[4], T1[8]), (T2[0], T2[4], T2[8]), (T2[0], T2[4], T2[8]))
    for c in range(3):
        s = 0.0
        for k in range(4):
            s += mt[k] * pk[k][c]
        com = s / total
        S[base + ARM_COM + c] = com
        S[base + ARM_MGC + c] = P[P_MG] * com
    for a in range(3):
        for b in range(3):
            pp = 0.0
            for k in range(4):
                pp += pk[k][a] * mt[k] * pk[k][b]
            xx = 0.0
            for i in range(3):
                xx += x[i][a] * c_rod[i] * x[i][b]
            v = P[P_J_R + 3 * a + b] + (scalar if a == b else 0.0) - pp - xx
            S[base + ARM_M22 + 3 * a + b] = v
    oE = o[3]
    for c in range(3):
        S[base + ARM_PRE + c] = oE[c]
    for i in range(2):
        z = (TB[2], TB[6], TB[10]) if i == 0 else (T1[2], T1[6], T1[10])
        r = (oE[0] - o[i][0], oE[1] - o[i][1], oE[2] - o[i][2])
        S[base + ARM_JV + i] = z[1] * r[2] - z[2] * r[1]
        S[base + ARM_JV + 2 + i] = z[2] * r[0] - z[0] * r[2]
        S[base + ARM_JV + 4 + i] = z[0] * r[1] - z[1] * r[0]
    S[base + ARM_Q] = q0
    S[base + ARM_Q + 1] = q1


@kernel
def arm_terms_get(P, S, base, q0, q1, T1, T2):
    """:meth:`ArmTermsCache.get`: recompute only when ``q_arm`` moved beyond the tolerance;
    returns 1 if it recomputed."""
    tol = P[P_Q_TOL]
    if abs(q0 - S[base + ARM_Q]) > tol or abs(q1 - S[base + ARM_Q + 1]) > tol:
        arm_terms_into(P, S, base, q0, q1, T1, T2)
        return 1
    return 0


# ---- attitude ---------------------------------------------------------------------------------


@kernel
def attitude_torque(P, S, E, omega, w_ref, dw_ref, g2, M):
    """:meth:`AttitudeLaw.torque_f` (``E`` 9 row-major, ``M`` the M22 9-slice); stores the
    errors in ``S``."""
    e0 = 0.5 * (E[7] - E[5])
    e1 = 0.5 * (E[2] - E[6])
    e2 = 0.5 * (E[3] - E[1])
    de0 = _clamp(w_ref[0] - omega[0], P[P_EW_MAX])
    de1 = _clamp(w_ref[1] - omega[1], P[P_EW_MAX + 1])
    de2 = _clamp(w_ref[2] - omega[2], P[P_EW_MAX + 2])
    S[S_E_R], S[S_E_R + 1], S[S_E_R + 2] = e0, e1, e2
    S[S_DE_R], S[S_DE_R + 1], S[S_DE_R + 2] = de0, de1, de2
    x, y, z = dw_ref
    m0 = M[0] * x + M[1] * y + M[2] * z
    m1 = M[3] * x + M[4] * y + M[5] * z
    m2 = M[6] * x + M[7] * y + M[8] * z
    kp, kd, ki = P_KP_A, P_KD_A, P_KI_A
    return (
        g2[0] + m0 + P[kd] * de0 + P[kp] * e0 + P[ki] * S[S_INT_E],
        g2[1] + m1 + P[kd + 1] * de1 + P[kp + 1] * e1 + P[ki + 1] * S[S_INT_E + 1],
        g2[2] + m2 + P[kd + 2] * de2 + P[kp + 2] * e2 + P[ki + 2] * S[S_INT_E + 2],
    )


@kernel
def integrate_clamped(S, at, r0, r1, r2, dt, P, bound_at, unwind):
    """:func:`flightstack.control.integral.integrate_clamped` on ``S[at:at+3]``."""
    for i in range(3):
        r = r0 if i == 0 else (r1 if i == 1 else r2)
        a = S[at + i]
        step = dt * r
        if unwind and not a * step < 0.0:
            step = 0.0
        b = P[bound_at + i]
        S[at + i] = _pmin(_pmax(a + step, -b), b)


# ---- position ---------------------------------------------------------------------------------


@kernel
def _contact_feedforward(P, S, z, ramp, v_ref, airborne):
    """:meth:`PositionLaw._contact_feedforward`; stores the tip part in ``S``."""
    z0, z1, z2 = z
    if S[S_CONTACT_S] == 0.0:
        for i in range(3):
            S[S_D0 + i] = S[S_D_LP + i]
    d = (S[S_D], S[S_D + 1], S[S_D + 2])
    d0 = (S[S_D0], S[S_D0 + 1], S[S_D0 + 2])
    dd0, dd1, dd2 = d[0] - d0[0], d[1] - d0[1], d[2] - d0[2]
    dn = ramp * (dd0 * z0 + dd1 * z1 + dd2 * z2)
    lim = P[P_OBS_LIM]
    k = _pmin(_pmax(P[P_OBS_FRAC] * dn, -lim), lim)
    ff = (k * z0, k * z1, k * z2)
    friction = (0.0, 0.0, 0.0)
    if P[P_MU] > 0.0 and dn < 0.0:
        vn = v_ref[0] * z0 + v_ref[1] * z1 + v_ref[2] * z2
        t0, t1, t2 = v_ref[0] - vn * z0, v_ref[1] - vn * z1, v_ref[2] - vn * z2
        k = P[P_MU] * dn / math.sqrt((t0 * t0 + t1 * t1 + t2 * t2) + _V_EPS2)
        friction = (k * t0, k * t1, k * t2)
        ff = (ff[0] + friction[0], ff[1] + friction[1], ff[2] + friction[2])
    S[S_FF_TIP], S[S_FF_TIP + 1], S[S_FF_TIP + 2] = ff
    if airborne > 0.0:
        ff = (ff[0] + airborne * d0[0], ff[1] + airborne * d0[1], ff[2] + airborne * d0[2])
        if P[P_OBS_TAN] > 0.0:
            n = dd0 * z0 + dd1 * z1 + dd2 * z2
            k = airborne * ramp * P[P_OBS_TAN]
            ff = (
                ff[0] + k * (dd0 - n * z0 - friction[0]),
                ff[1] + k * (dd1 - n * z1 - friction[1]),
                ff[2] + k * (dd2 - n * z2 - friction[2]),
            )
    return ff


@kernel
def position_force(P, S, R, p_des, p_E, a, c, a_ref, v_ref, contact, z, airborne):
    """:meth:`PositionLaw.force_f`: ``a - c`` is the velocity error of the variant in use
    (``v_ref - v_R`` or ``v_E^d - v_E``), ``z`` the normal (used only in ``contact``)."""
    e0 = _clamp(p_des[0] - p_E[0], P[P_E_MAX])
    e1 = _clamp(p_des[1] - p_E[1], P[P_E_MAX + 1])
    e2 = _clamp(p_des[2] - p_E[2], P[P_E_MAX + 2])
    de0 = _clamp(a[0] - c[0], P[P_EV_MAX])
    de1 = _clamp(a[1] - c[1], P[P_EV_MAX + 1])
    de2 = _clamp(a[2] - c[2], P[P_EV_MAX + 2])
    S[S_E_E], S[S_E_E + 1], S[S_E_E + 2] = e0, e1, e2
    S[S_DE], S[S_DE + 1], S[S_DE + 2] = de0, de1, de2
    m = P[P_MASS]
    kd, kp, ki, g1 = P_KD, P_KP, P_KI, P_G1
    f0 = P[g1] + m * a_ref[0] + P[kd] * de0 + P[kp] * e0 + P[ki] * S[S_SIGMA]
    f1 = P[g1 + 1] + m * a_ref[1] + P[kd + 1] * de1 + P[kp + 1] * e1 + P[ki + 1] * S[S_SIGMA + 1]
    f2 = P[g1 + 2] + m * a_ref[2] + P[kd + 2] * de2 + P[kp + 2] * e2 + P[ki + 2] * S[S_SIGMA + 2]
    z0, z1, z2 = z
    if contact and P[P_KP_EXTRA] > 0.0:
        k = P[P_KP_EXTRA] * (e0 * z0 + e1 * z1 + e2 * z2)
        f0, f1, f2 = f0 + k * z0, f1 + k * z1, f2 + k * z2
    if contact and P[P_KV] > 0.0:
        k = P[P_KV]
        f0 += k * (S[S_XI] - S[S_XI_LP])
        f1 += k * (S[S_XI + 1] - S[S_XI_LP + 1])
        f2 += k * (S[S_XI + 2] - S[S_XI_LP + 2])
    for i in range(3):
        S[S_FF + i] = 0.0
        S[S_FF_TIP + i] = 0.0
    obs = P[P_OBS_L] > 0.0
    if contact and (P[P_PUSH_N] > 0.0 or obs):
        x = _pmin(1.0, S[S_CONTACT_S] / P[P_PUSH_RAMP_S])
        ramp = x * x * (3.0 - 2.0 * x)
        if P[P_PUSH_N] > 0.0:
            k = ramp * P[P_PUSH_N]
            f0, f1, f2 = f0 + k * z0, f1 + k * z1, f2 + k * z2
        if obs:
            ff = _contact_feedforward(P, S, z, ramp, v_ref, airborne)
            S[S_FF], S[S_FF + 1], S[S_FF + 2] = ff
            f0, f1, f2 = f0 - ff[0], f1 - ff[1], f2 - ff[2]
    elif airborne > 0.0 and obs:
        d0, d1, d2 = S[S_D], S[S_D + 1], S[S_D + 2]
        n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        lim = P[P_OBS_LIM]
        k = airborne * (_pmin(1.0, lim / n) if n > 0.0 else 0.0)
        S[S_FF], S[S_FF + 1], S[S_FF + 2] = k * d0, k * d1, k * d2
        f0, f1, f2 = f0 - k * d0, f1 - k * d1, f2 - k * d2
    return (
        R[0] * f0 + R[3] * f1 + R[6] * f2,
        R[1] * f0 + R[4] * f1 + R[7] * f2,
        R[2] * f0 + R[5] * f1 + R[8] * f2,
    )


@kernel
def position_integrate(P, S, dt, contact, z, unwind):
    """:meth:`PositionLaw.integrate_f`."""
    S[S_CONTACT_S] = S[S_CONTACT_S] + dt if contact else 0.0
    if contact and P[P_KV] > 0.0:
        k = _pmin(1.0, dt / P[P_KV_HOLD_S])
        for i in range(3):
            xi = S[S_XI + i] + dt * S[S_DE + i]
            S[S_XI + i] = xi
            lp = S[S_XI_LP + i]
            S[S_XI_LP + i] = lp + k * (xi - lp)
    else:
        for i in range(6):
            S[S_XI + i] = 0.0  # S_XI_LP follows S_XI
    e0, e1, e2 = S[S_E_E], S[S_E_E + 1], S[S_E_E + 2]
    if contact:
        z0, z1, z2 = z
        e_n = z0 * e0 + z1 * e1 + z2 * e2
        if -P[P_EPS_BELOW] < e_n < P[P_EPS_I]:
            e0, e1, e2 = e0 - e_n * z0, e1 - e_n * z1, e2 - e_n * z2
    integrate_clamped(S, S_SIGMA, e0, e1, e2, dt, P, P_SIGMA_MAX, unwind)


@kernel
def position_observe(P, S, dt, v_R, f_W):
    """:meth:`PositionLaw.observe_f`."""
    m = P[P_MASS]
    mv = (m * v_R[0], m * v_R[1], m * v_R[2])
    if S[S_Z_VALID] == 0.0:
        for i in range(3):
            S[S_Z + i] = mv[i]
            S[S_D_LP + i] = 0.0
        S[S_Z_VALID] = 1.0
    L = P[P_OBS_L]
    k = _pmin(1.0, dt / _HOLD_TAU_S)
    for i in range(3):
        z = S[S_Z + i]
        d = L * (mv[i] - z)
        S[S_D + i] = d
        lp = S[S_D_LP + i]
        S[S_D_LP + i] = lp + k * (d - lp)
        S[S_Z + i] = z + dt * (f_W[i] - P[P_G1 + i] + d)
