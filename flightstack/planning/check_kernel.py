"""The control-aware check's closed loop as one compiled kernel: the loop of
:func:`.check.simulate` (the tested reference, ``kernels=False``) with the controller kernel
(:func:`~flightstack.control.kernels.cycle.control_cycle`), the arm law, the plant kernel
(:mod:`.plant_kernel`), the recorded figures and the fast-forward, in the same order.

:func:`closed_loop` takes the references sampled at the control steps (arrays ``(K, ...)``),
the controller's and the plant's arrays, and fills the records; it returns the number of
skipped intervals (their bounds in ``skipped``) and the plant steps taken.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..control.kernels import layout as L
from ..control.kernels.cycle import control_cycle
from ..core.jit import kernel, warmer
from . import plant_kernel as PK

# arm law constants (AP): J_AM_inv (4), q_min (2), q_max (2), v_max (2), kp (2), e_max (2)
AP_JINV, AP_QMIN, AP_QMAX, AP_VMAX, AP_KP, AP_EMAX, AP_SIZE = 0, 4, 6, 8, 10, 12, 14
# records (REC, (6, K)): gap, perpendicularity, tracking, force, margin, saturated
R_GAP, R_PERP, R_TRACK, R_FORCE, R_MARGIN, R_SAT = 0, 1, 2, 3, 4, 5
# settle tolerances (check.SETTLE_TOL) and the snapshot's groups: pos 10, vel 7, ang 15,
# props 6, obs 6 (+ 3 out of contact)
SNAP_GROUPS = ((0, 10), (10, 17), (17, 32), (32, 38), (38, 47))
SNAP_SIZE = 47


def pack_arm_law(arm) -> np.ndarray:
    """``AP`` of an :class:`~flightstack.control.ArmJointLaw`."""
    AP = np.zeros(AP_SIZE)
    AP[AP_JINV : AP_JINV + 4] = arm.J_AM_inv.ravel()
    AP[AP_QMIN : AP_QMIN + 2], AP[AP_QMAX : AP_QMAX + 2] = arm.q_min, arm.q_max
    AP[AP_VMAX : AP_VMAX + 2], AP[AP_KP : AP_KP + 2] = arm.v_max, arm.p.kp_per_s
    AP[AP_EMAX : AP_EMAX + 2] = arm.p.e_max_rad
    return AP


@kernel
def _arm_command(AP, qr0, qr1, dqr0, dqr1, qm0, qm1):
    """:meth:`ArmJointLaw.command`."""
    q0 = min(max(qr0, AP[AP_QMIN]), AP[AP_QMAX])
    q1 = min(max(qr1, AP[AP_QMIN + 1]), AP[AP_QMAX + 1])
    d0 = 0.0 if q0 != qr0 else dqr0
    d1 = 0.0 if q1 != qr1 else dqr1
    J = AP[AP_JINV : AP_JINV + 4]
    qn0, qn1 = J[0] * q0 + J[1] * q1, J[2] * q0 + J[3] * q1
    vn0, vn1 = J[0] * d0 + J[1] * d1, J[2] * d0 + J[3] * d1
    e0 = min(max(qn0 - qm0, -AP[AP_EMAX]), AP[AP_EMAX])
    e1 = min(max(qn1 - qm1, -AP[AP_EMAX + 1]), AP[AP_EMAX + 1])
    c0, c1 = vn0 + AP[AP_KP] * e0, vn1 + AP[AP_KP + 1] * e1
    return (
        min(max(c0, -AP[AP_VMAX]), AP[AP_VMAX]),
        min(max(c1, -AP[AP_VMAX + 1]), AP[AP_VMAX + 1]),
    )


@kernel
def _relative_state(PC, PS, CS, p_ref, v_ref, in_contact, m, out):
    """check._relative_state into ``out`` (SNAP_SIZE)."""
    for i in range(3):
        out[i] = PS[PK.S_P + i] - p_ref[i]
    out[3], out[4] = PS[PK.S_QL], PS[PK.S_QL + 1]
    J = PC[PK.C_JAM : PK.C_JAM + 4]
    qm0, qm1 = PS[PK.S_QMOT], PS[PK.S_QMOT + 1]
    out[5], out[6] = J[0] * qm0 + J[1] * qm1, J[2] * qm0 + J[3] * qm1
    for i in range(3):
        out[7 + i] = CS[L.S_SIGMA + i]
        out[10 + i] = PS[PK.S_V + i] - v_ref[i]
    out[13], out[14] = PS[PK.S_DQL], PS[PK.S_DQL + 1]
    out[15], out[16] = PS[PK.S_VMOT], PS[PK.S_VMOT + 1]
    for i in range(9):
        out[17 + i] = PS[PK.S_R + i]
    for i in range(3):
        out[26 + i] = PS[PK.S_W + i]
        out[29 + i] = CS[L.S_INT_E + i]
    for i in range(6):
        out[32 + i] = PS[PK.S_PROPS + i]
    for i in range(3):
        out[38 + i] = CS[L.S_D + i]
        out[41 + i] = CS[L.S_Z + i] - m * v_ref[i] if CS[L.S_Z_VALID] != 0.0 else 0.0
        out[44 + i] = 0.0 if in_contact else CS[L.S_D_LP + i]


@kernel
def _settled(a, b, tol, in_contact):
    for g in range(5):
        lo, hi = SNAP_GROUPS[g]
        if g == 4 and in_contact:
            hi = 44
        worst = 0.0
        for i in range(lo, hi):
            worst = max(worst, abs(a[i] - b[i]))
        if not worst < tol[g]:
            return False
    return True


@kernel
def _record(PC, PS, REC, k, pE, zI, in_contact):
    """check._record."""
    t0, t1, t2 = PS[PK.S_TIP], PS[PK.S_TIP + 1], PS[PK.S_TIP + 2]
    ex, ey, ez = pE[0] - t0, pE[1] - t1, pE[2] - t2
    REC[R_FORCE, k] = PS[PK.S_FORCE]
    if in_contact:
        n0, n1, n2 = PS[PK.S_NOUT], PS[PK.S_NOUT + 1], PS[PK.S_NOUT + 2]
        ph2 = PS[PK.S_QL] + PS[PK.S_QL + 1] + PC[PK.C_OFF] + PC[PK.C_OFF + 1]
        c2, s2 = math.cos(ph2), math.sin(ph2)
        d0 = PC[PK.C_XB] * c2 + PC[PK.C_YB] * s2
        d1 = PC[PK.C_XB + 1] * c2 + PC[PK.C_YB + 1] * s2
        d2 = PC[PK.C_XB + 2] * c2 + PC[PK.C_YB + 2] * s2
        R = PS[PK.S_R : PK.S_R + 9]
        ax0 = R[0] * d0 + R[1] * d1 + R[2] * d2
        ax1 = R[3] * d0 + R[4] * d1 + R[5] * d2
        ax2 = R[6] * d0 + R[7] * d1 + R[8] * d2
        REC[R_GAP, k] = PS[PK.S_GAP]
        cosang = -(ax0 * n0 + ax1 * n1 + ax2 * n2)
        REC[R_PERP, k] = math.acos(min(1.0, max(-1.0, cosang)))
        en = ex * zI[0] + ey * zI[1] + ez * zI[2]
        tx, ty, tz = ex - en * zI[0], ey - en * zI[1], ez - en * zI[2]
        REC[R_TRACK, k] = math.sqrt(tx * tx + ty * ty + tz * tz)
    else:
        REC[R_GAP, k] = 0.0
        REC[R_PERP, k] = 0.0
        REC[R_TRACK, k] = math.sqrt(ex * ex + ey * ey + ez * ez)


@kernel
def closed_loop(
    t, R_ref, p_ref, v_ref, a_ref, w_ref, dw_ref, pE_ref, R_I, in_c, qa, dqa, ends,
    P, CS, X, O, Wk, T, AP, PC, PS, M6, pE0, dt_c, n_sub, fast_forward, tol, settle, REC,
    skipped, snap, cur,
):  # fmt: skip
    """The loop of :func:`.check.simulate` (see the module); ``settle`` = (window, keep
    before the end, min skip) in s, ``tol`` the five settle tolerances."""
    K = t.shape[0]
    dt_p = dt_c / n_sub
    lo2, hi2 = P[L.P_U_LO], P[L.P_U_HI]
    span2 = hi2 - lo2
    m = P[L.P_MASS]
    window, keep, min_skip = settle[0], settle[1], settle[2]
    snap_t, have_snap, n_skip, steps, k = -math.inf, False, 0, 0, 0
    while k < K:
        contact = in_c[k] != 0.0
        X[L.X_DT] = dt_c
        for i in range(9):
            X[L.X_ATT + i] = PS[PK.S_R + i]
            X[L.X_REF_ATT + i] = R_ref[k, i]
            X[L.X_REF_I + i] = R_I[k, i]
        X[L.X_ATT_QUAT] = X[L.X_REF_ATT_QUAT] = X[L.X_REF_I_QUAT] = X[L.X_EE_KIN] = 0.0
        for i in range(3):
            X[L.X_OMEGA + i] = PS[PK.S_W + i]
            X[L.X_V + i] = PS[PK.S_V + i]
            X[L.X_P_E + i] = PS[PK.S_TIP + i] if steps else pE0[i]
            X[L.X_V_E + i] = PS[PK.S_TIPV + i]
            X[L.X_REF_V + i] = v_ref[k, i]
            X[L.X_REF_A + i] = a_ref[k, i]
            X[L.X_REF_W + i] = w_ref[k, i]
            X[L.X_REF_DW + i] = dw_ref[k, i]
            X[L.X_REF_P_E + i] = pE_ref[k, i]
        J = PC[PK.C_JAM : PK.C_JAM + 4]
        qm0, qm1 = PS[PK.S_QMOT], PS[PK.S_QMOT + 1]
        X[L.X_Q_ARM], X[L.X_Q_ARM + 1] = J[0] * qm0 + J[1] * qm1, J[2] * qm0 + J[3] * qm1
        X[L.X_CONTACT] = in_c[k]
        X[L.X_REF_Q_ARM], X[L.X_REF_Q_ARM + 1] = qa[k, 0], qa[k, 1]
        X[L.X_REF_DQ_ARM], X[L.X_REF_DQ_ARM + 1] = dqa[k, 0], dqa[k, 1]
        X[L.X_AIRBORNE] = 1.0  # the plan is flown in the air
        control_cycle(P, CS, X, O, Wk, T, L.MODE_STEP)
        vm0, vm1 = _arm_command(AP, qa[k, 0], qa[k, 1], dqa[k, 0], dqa[k, 1], qm0, qm1)
        w_cmd = O[L.O_W_HZ : L.O_W_HZ + 6]
        for _ in range(n_sub):
            PK.plant_step(PC, PS, P, M6, dt_p, w_cmd, vm0, vm1)
        steps += n_sub
        REC[R_SAT, k] = O[L.O_SATURATED]
        w_lo, w_hi = w_cmd[0], w_cmd[0]
        for i in range(1, 6):
            w_lo = min(w_lo, w_cmd[i])
            w_hi = max(w_hi, w_cmd[i])
        REC[R_MARGIN, k] = min(w_lo * w_lo - lo2, hi2 - w_hi * w_hi) / span2
        _record(PC, PS, REC, k, pE_ref[k], (R_I[k, 2], R_I[k, 5], R_I[k, 8]), contact)
        if fast_forward and math.isfinite(ends[k]):
            _relative_state(PC, PS, CS, p_ref[k], v_ref[k], contact, m, cur)
            if t[k] - snap_t >= window:
                if have_snap and _settled(snap, cur, tol, contact) and k > 0:
                    jump_to = ends[k] - keep
                    if jump_to - t[k] >= min_skip:
                        k2 = np.searchsorted(t, jump_to)
                        dt_jump = t[k2] - t[k]
                        for i in range(3):
                            shift = v_ref[k, i] * dt_jump
                            PS[PK.S_P + i] += shift
                            PS[PK.S_TIP + i] += shift
                        for r in range(6):
                            for j in range(k + 1, k2 + 1):
                                REC[r, j] = REC[r, k]
                        skipped[n_skip, 0], skipped[n_skip, 1] = t[k], t[k2]
                        n_skip += 1
                        k = k2
                        snap_t, have_snap = -math.inf, False
                        continue
                snap_t, have_snap = t[k], True
                for i in range(SNAP_SIZE):
                    snap[i] = cur[i]
        else:
            snap_t, have_snap = -math.inf, False
        k += 1
    return n_skip, steps


@warmer
def _warm() -> None:
    f8, i8, b1 = numba.types.float64, numba.types.int64, numba.types.boolean
    a1 = numba.types.Array(f8, 1, "C")
    a2 = numba.types.Array(f8, 2, "C")
    refs = (a1, a2, a2, a2, a2, a2, a2, a2, a2, a1, a2, a2, a1)
    arrays = (a1,) * 11  # P, CS, X, O, Wk, T, AP, PC, PS, M6, pE0
    closed_loop.compile((*refs, *arrays, f8, i8, b1, a1, a1, a2, a2, a1, a1))
