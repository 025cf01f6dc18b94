"""One controller cycle as a compiled kernel: :meth:`VehicleController.step`, ``open_loop``
and ``inertial`` of :mod:`flightstack.control.controller` (the tested reference) on the flat
arrays of :mod:`.layout`.

:func:`control_cycle` reads the inputs ``X``, updates the memory ``S`` and writes ``O``; the
order inside a cycle is the reference's (arm terms, attitude, position, the observer's tip
moment, the rigid-body feed-forward, allocation, integrals, observer). Rotations arrive as
matrices or as quaternions (converted as :func:`flightstack.model.quat_floats.rot_from_quat`).
"""

from __future__ import annotations

import numba
import numpy as np

from ...core.jit import kernel, warmer
from .alloc import allocate
from .laws import (
    arm_terms_get,
    arm_terms_into,
    attitude_torque,
    integrate_clamped,
    position_force,
    position_integrate,
    position_observe,
)
from .layout import (
    ARM_COM,
    ARM_JV,
    ARM_M22,
    ARM_MGC,
    ARM_PRE,
    MODE_INERTIAL_V,
    MODE_OPEN_LOOP,
    MODE_STEP,
    O_ACHIEVED,
    O_SATURATED,
    O_SIGNED,
    O_SIZE,
    O_W_HZ,
    O_WRENCH,
    P_COND_INT,
    P_DESCENT,
    P_G1,
    P_INT_MAX,
    P_KD,
    P_KI,
    P_KI_A,
    P_MASS,
    P_OBS_L,
    P_RIGID_FF,
    P_SPIN,
    P_USE_EE,
    S_ARM,
    S_ARM_REF,
    S_E_R,
    S_FF_TIP,
    S_INT_E,
    S_SATURATED,
    S_SIGMA,
    S_SIZE,
    S_Z_VALID,
    W_SIZE,
    X_AIRBORNE,
    X_ATT,
    X_ATT_QUAT,
    X_CONTACT,
    X_DQ_ARM,
    X_DT,
    X_EE_KIN,
    X_OMEGA,
    X_P_E,
    X_P_R,
    X_Q_ARM,
    X_REF_A,
    X_REF_ATT,
    X_REF_ATT_QUAT,
    X_REF_DQ_ARM,
    X_REF_DW,
    X_REF_I,
    X_REF_I_QUAT,
    X_REF_P_E,
    X_REF_Q_ARM,
    X_REF_V,
    X_REF_W,
    X_SINK,
    X_SIZE,
    X_V,
    X_V_E,
)


@kernel
def rotation(X, at, quat):
    """The rotation at ``X[at]``: 9 row-major values, or (``quat``) a quaternion converted as
    :func:`~flightstack.model.quat_floats.rot_from_quat`."""
    if not quat:
        return (
            X[at], X[at + 1], X[at + 2], X[at + 3], X[at + 4],
            X[at + 5], X[at + 6], X[at + 7], X[at + 8],
        )  # fmt: skip
    w, x, y, z = X[at], X[at + 1], X[at + 2], X[at + 3]
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n
    return (
        1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y),
        s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x),
        s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y),
    )  # fmt: skip


@kernel
def _vec3(X, at):
    return (X[at], X[at + 1], X[at + 2])


@kernel
def _mat_vec(R, v):
    x, y, z = v
    return (
        R[0] * x + R[1] * y + R[2] * z,
        R[3] * x + R[4] * y + R[5] * z,
        R[6] * x + R[7] * y + R[8] * z,
    )


@kernel
def _mat_t_vec(R, v):
    x, y, z = v
    return (
        R[0] * x + R[3] * y + R[6] * z,
        R[1] * x + R[4] * y + R[7] * z,
        R[2] * x + R[5] * y + R[8] * z,
    )


@kernel
def _mat_t_mat(A, B):
    out = (
        A[0] * B[0] + A[3] * B[3] + A[6] * B[6],
        A[0] * B[1] + A[3] * B[4] + A[6] * B[7],
        A[0] * B[2] + A[3] * B[5] + A[6] * B[8],
        A[1] * B[0] + A[4] * B[3] + A[7] * B[6],
        A[1] * B[1] + A[4] * B[4] + A[7] * B[7],
        A[1] * B[2] + A[4] * B[5] + A[7] * B[8],
        A[2] * B[0] + A[5] * B[3] + A[8] * B[6],
        A[2] * B[1] + A[5] * B[4] + A[8] * B[7],
        A[2] * B[2] + A[5] * B[5] + A[8] * B[8],
    )
    return out


@kernel
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@kernel
def _g2(S, R):
    """``g2_R`` at the cached arm terms: ``mgc x z``, ``z`` the last row of ``R_W_R``."""
    c0, c1, c2 = S[S_ARM + ARM_MGC], S[S_ARM + ARM_MGC + 1], S[S_ARM + ARM_MGC + 2]
    z0, z1, z2 = R[6], R[7], R[8]
    return (c1 * z2 - c2 * z1, c2 * z0 - c0 * z2, c0 * z1 - c1 * z0)


@kernel
def _rel_tip_velocity(S, base, w, dq0, dq1):
    """``w x p_R_E + J_v dq`` of the arm-terms block at ``base`` (R frame)."""
    p = _vec3(S, base + ARM_PRE)
    c = _cross(w, p)
    J = base + ARM_JV
    return (
        c[0] + (S[J] * dq0 + S[J + 1] * dq1),
        c[1] + (S[J + 2] * dq0 + S[J + 3] * dq1),
        c[2] + (S[J + 4] * dq0 + S[J + 5] * dq1),
    )


@kernel
def _finish(P, S, O, Wk, f, tau):
    """The demand into ``O``, allocated; the saturation flag into ``S``."""
    for i in range(3):
        O[O_WRENCH + i] = f[i]
        O[O_WRENCH + 3 + i] = tau[i]
    allocate(P, O, Wk)
    for i in range(6):
        O[O_SIGNED + i] = P[P_SPIN + i] * O[O_W_HZ + i]
    S[S_SATURATED] = O[O_SATURATED]


@kernel
def _step(P, S, X, O, Wk, T, R):
    dt = X[X_DT]
    Rr = rotation(X, X_REF_ATT, X[X_REF_ATT_QUAT] != 0.0)
    E = _mat_t_mat(R, Rr)
    w_ref = _mat_vec(E, _vec3(X, X_REF_W))
    dw_ref = _mat_vec(E, _vec3(X, X_REF_DW))
    omega = _vec3(X, X_OMEGA)
    tau = attitude_torque(P, S, E, omega, w_ref, dw_ref, _g2(S, R), S[S_ARM + ARM_M22 :])
    v_R = _vec3(X, X_V)
    if X[X_EE_KIN] != 0.0:  # model.arm_terms.kinematic_ee: the rigid arm at the measured joints
        pr = _mat_vec(R, _vec3(S, S_ARM + ARM_PRE))
        p_E = (X[X_P_R] + pr[0], X[X_P_R + 1] + pr[1], X[X_P_R + 2] + pr[2])
        u = _mat_vec(R, _rel_tip_velocity(S, S_ARM, omega, X[X_DQ_ARM], X[X_DQ_ARM + 1]))
        v_E = (v_R[0] + u[0], v_R[1] + u[1], v_R[2] + u[2])
    else:
        p_E = _vec3(X, X_P_E)
        v_E = _vec3(X, X_V_E)
    v_ref = _vec3(X, X_REF_V)
    if P[P_USE_EE] != 0.0:  # controller.nominal_ee_velocity
        arm_terms_get(P, S, S_ARM_REF, X[X_REF_Q_ARM], X[X_REF_Q_ARM + 1], T[:16], T[16:])
        w_n = _vec3(X, X_REF_W)
        u = _mat_vec(Rr, _rel_tip_velocity(S, S_ARM_REF, w_n, X[X_REF_DQ_ARM], X[X_REF_DQ_ARM + 1]))
        a, c = (v_ref[0] + u[0], v_ref[1] + u[1], v_ref[2] + u[2]), v_E
    else:
        a, c = v_ref, v_R
    contact = X[X_CONTACT] != 0.0
    if contact:
        RI = rotation(X, X_REF_I, X[X_REF_I_QUAT] != 0.0)
        z = (RI[2], RI[5], RI[8])
    else:
        z = (0.0, 0.0, 0.0)
    a_ref = _vec3(X, X_REF_A)
    airborne = X[X_AIRBORNE]
    f = position_force(P, S, R, _vec3(X, X_REF_P_E), p_E, a, c, a_ref, v_ref, contact, z, airborne)
    obs = P[P_OBS_L] > 0.0
    if contact and obs:  # the observer's contact force acts at the tip: its moment too
        m = _cross(_vec3(S, S_ARM + ARM_PRE), _mat_t_vec(R, _vec3(S, S_FF_TIP)))
        tau = (tau[0] - m[0], tau[1] - m[1], tau[2] - m[2])
    if P[P_RIGID_FF] != 0.0:
        cm = _vec3(S, S_ARM + ARM_COM)
        mass = P[P_MASS]
        wc = _cross(w_ref, cm)
        x, y = _cross(dw_ref, cm), _cross(w_ref, wc)
        f = (
            f[0] + mass * (x[0] + y[0]),
            f[1] + mass * (x[1] + y[1]),
            f[2] + mass * (x[2] + y[2]),
        )
        x = _cross(cm, _mat_t_vec(R, a_ref))
        y = _cross(w_ref, _mat_vec(S[S_ARM + ARM_M22 :], w_ref))
        tau = (
            tau[0] + mass * x[0] + y[0],
            tau[1] + mass * x[1] + y[1],
            tau[2] + mass * x[2] + y[2],
        )
    _finish(P, S, O, Wk, f, tau)
    unwind = O[O_SATURATED] != 0.0 and P[P_COND_INT] != 0.0
    integrate_clamped(S, S_INT_E, S[S_E_R], S[S_E_R + 1], S[S_E_R + 2], dt, P, P_INT_MAX, unwind)
    position_integrate(P, S, dt, contact, z, unwind)
    if obs:
        position_observe(P, S, dt, v_R, _mat_vec(R, _vec3(O, O_ACHIEVED)))


@kernel
def _open_loop(P, S, O, Wk, R_ref):
    S[S_Z_VALID] = 0.0  # the observer restarts with the closed loop
    e, m = P[P_DESCENT], P[P_MASS]
    a_down = (-e * 0.0, -e * 0.0, -e * 1.0)
    f_W = (
        P[P_G1] + m * a_down[0] + P[P_KI] * S[S_SIGMA],
        P[P_G1 + 1] + m * a_down[1] + P[P_KI + 1] * S[S_SIGMA + 1],
        P[P_G1 + 2] + m * a_down[2] + P[P_KI + 2] * S[S_SIGMA + 2],
    )
    g2 = _g2(S, R_ref)
    tau = (
        g2[0] + P[P_KI_A] * S[S_INT_E],
        g2[1] + P[P_KI_A + 1] * S[S_INT_E + 1],
        g2[2] + P[P_KI_A + 2] * S[S_INT_E + 2],
    )
    _finish(P, S, O, Wk, _mat_t_vec(R_ref, f_W), tau)


@kernel
def _inertial(P, S, X, O, Wk, R, with_velocity):
    S[S_Z_VALID] = 0.0  # the observer restarts with the closed loop
    Rr = rotation(X, X_REF_ATT, X[X_REF_ATT_QUAT] != 0.0)
    E = _mat_t_mat(R, Rr)
    w_ref = _mat_vec(E, _vec3(X, X_REF_W))
    dw_ref = _mat_vec(E, _vec3(X, X_REF_DW))
    tau = attitude_torque(
        P, S, E, _vec3(X, X_OMEGA), w_ref, dw_ref, _g2(S, R), S[S_ARM + ARM_M22 :]
    )
    m = P[P_MASS]
    f = (
        P[P_G1] + P[P_KI] * S[S_SIGMA],
        P[P_G1 + 1] + P[P_KI + 1] * S[S_SIGMA + 1],
        P[P_G1 + 2] + P[P_KI + 2] * S[S_SIGMA + 2],
    )
    if not with_velocity:
        k = m * P[P_DESCENT]
        f = (f[0] - k * 0.0, f[1] - k * 0.0, f[2] - k * 1.0)
    else:
        v_des, a_des = _vec3(X, X_REF_V), _vec3(X, X_REF_A)
        sink = X[X_SINK]
        if v_des[2] > -sink:  # never climb: sink at sink_m_s at least
            v_des, a_des = (v_des[0], v_des[1], -sink), (a_des[0], a_des[1], 0.0)
        v = _vec3(X, X_V)
        f = (
            f[0] + m * a_des[0] + P[P_KD] * (v_des[0] - v[0]),
            f[1] + m * a_des[1] + P[P_KD + 1] * (v_des[1] - v[1]),
            f[2] + m * a_des[2] + P[P_KD + 2] * (v_des[2] - v[2]),
        )
    _finish(P, S, O, Wk, _mat_t_vec(R, f), tau)


@kernel
def control_cycle(P, S, X, O, Wk, T, mode):
    """One cycle in ``mode`` (:data:`.layout.MODE_STEP`, ``MODE_OPEN_LOOP``,
    ``MODE_INERTIAL_V`` with the velocity estimate, ``MODE_INERTIAL`` without); ``T`` is
    scratch (32) for the arm terms."""
    R = rotation(X, X_ATT, X[X_ATT_QUAT] != 0.0)
    arm_terms_get(P, S, S_ARM, X[X_Q_ARM], X[X_Q_ARM + 1], T[:16], T[16:])
    if mode == MODE_STEP:
        _step(P, S, X, O, Wk, T, R)
    elif mode == MODE_OPEN_LOOP:
        _open_loop(P, S, O, Wk, R)
    else:
        _inertial(P, S, X, O, Wk, R, mode == MODE_INERTIAL_V)


@kernel
def tip_offset(P, S, q0, q1, T, out):
    """``p_R_E`` at ``(q0, q1)`` through the measured arm-terms cache (into ``out``)."""
    arm_terms_get(P, S, S_ARM, q0, q1, T[:16], T[16:])
    for i in range(3):
        out[i] = S[S_ARM + ARM_PRE + i]


@kernel
def init_arm_terms(P, S, T):
    """Both arm-terms caches at ``q_arm = 0`` (as :class:`ArmTermsCache` starts)."""
    arm_terms_into(P, S, S_ARM, 0.0, 0.0, T[:16], T[16:])
    arm_terms_into(P, S, S_ARM_REF, 0.0, 0.0, T[:16], T[16:])


def workspace(P: np.ndarray) -> tuple[np.ndarray, ...]:
    """Fresh ``(S, X, O, Wk, T)`` arrays for one controller with parameters ``P``."""
    S = np.zeros(S_SIZE)
    S[S_ARM], S[S_ARM_REF] = np.nan, np.nan
    T = np.zeros(32)
    init_arm_terms(P, S, T)
    return S, np.zeros(X_SIZE), np.zeros(O_SIZE), np.zeros(W_SIZE), T


_F8 = numba.types.float64
_A1 = numba.types.Array(_F8, 1, "C")


@warmer
def _warm() -> None:
    """Compile (or load) the entry points for the types the tasks pass (no call)."""
    i8 = numba.types.int64
    control_cycle.compile((_A1, _A1, _A1, _A1, _A1, _A1, i8))
    tip_offset.compile((_A1, _A1, _F8, _F8, _A1, _A1))
    init_arm_terms.compile((_A1, _A1, _A1))
