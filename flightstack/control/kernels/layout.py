"""Where each quantity sits in the flat float64 arrays the control kernels share.

A kernel takes a few preallocated arrays instead of objects: ``P`` (parameters and model
constants, packed once by :func:`pack_params`), ``S`` (the controller's memory: integrals,
last errors, the observer, the two arm-terms caches), ``Wk`` (scratch for the allocation's
QP) and ``O`` (outputs). Each name below is the first index of its block; the comment gives
its width and meaning (units and frames as in :mod:`flightstack.control`). numba reads these
module constants as compile-time constants.
"""

from __future__ import annotations

import numpy as np

from ...model.arm_terms import Q_TOL_RAD, mass_constants
from ...model.dynamics import gravity_force_W
from ...model.robot_model import GRAVITY_M_S2
from ..params import ControlParams


class _Slots:
    def __init__(self) -> None:
        self.n = 0

    def take(self, width: int) -> int:
        i, self.n = self.n, self.n + width
        return i


# ---- P: parameters and model constants ------------------------------------------------------
_p = _Slots()
P_KP_A = _p.take(3)  # attitude K_R^P
P_KD_A = _p.take(3)  # K_R^D
P_KI_A = _p.take(3)  # K_R^I
P_EW_MAX = _p.take(3)  # rate-error clamp
P_INT_MAX = _p.take(3)  # bound of int e_R
P_KP = _p.take(3)  # position K_P^P (W axes)
P_KD = _p.take(3)  # K_P^D
P_KI = _p.take(3)  # K_P^I
P_E_MAX = _p.take(3)  # e_E clamp
P_EV_MAX = _p.take(3)  # velocity-error clamp
P_SIGMA_MAX = _p.take(3)  # bound of sigma
P_EPS_I = _p.take(1)  # dead zone along z_I, above
P_EPS_BELOW = _p.take(1)  # ... and below zero
P_PUSH_N = _p.take(1)  # contact push
P_PUSH_RAMP_S = _p.take(1)
P_OBS_L = _p.take(1)  # observer bandwidth (0: off)
P_OBS_FRAC = _p.take(1)
P_OBS_LIM = _p.take(1)
P_OBS_TAN = _p.take(1)
P_KP_EXTRA = _p.take(1)  # more K_P along z_I in contact
P_MU = _p.take(1)  # friction feed-forward coefficient
P_KV = _p.take(1)  # contact vehicle stiffness
P_KV_HOLD_S = _p.take(1)
P_USE_EE = _p.take(1)  # 1: the end-effector derivative variant
P_G1 = _p.take(3)  # gravity compensation m g z_W
P_MASS = _p.take(1)  # total mass (M11 = m I)
P_COND_INT = _p.take(1)  # 1: conditional integration while saturated
P_RIGID_FF = _p.take(1)  # 1: the rigid-body feed-forward
P_DESCENT = _p.take(1)  # emergency descent acceleration
P_A_INV = _p.take(36)  # allocation inverse, row-major
P_A = _p.take(36)  # allocation matrix
P_WEIGHTS = _p.take(6)  # priority weights D
P_U_LO = _p.take(1)  # w_min^2
P_U_HI = _p.take(1)  # w_max^2
P_AT_LIMIT = _p.take(1)  # a rotor within this of a bound is at it
P_T_R_B = _p.take(16)  # arm base in R, row-major 4x4
P_DH = _p.take(8)  # two DH rows [a, alpha, d, theta_offset]
P_TOOL_L = _p.take(1)  # tool length along x_J2
P_MIX = _p.take(16)  # frame origins -> point masses (4x4)
P_MPT = _p.take(4)  # the point masses
P_CROD = _p.take(3)  # slender-rod terms
P_J_R = _p.take(9)  # airframe inertia
P_MG = _p.take(1)  # m_tot g
P_Q_TOL = _p.take(1)  # arm-terms cache tolerance
P_SPIN = _p.take(6)  # propeller spin signs (motors/cmd carries signed speeds)
P_SIZE = _p.n

# ---- S: the controller's memory ---------------------------------------------------------------
_s = _Slots()
S_SIGMA = _s.take(3)  # position integral sigma (m s, W)
S_INT_E = _s.take(3)  # attitude integral (rad s, R)
S_E_E = _s.take(3)  # last clamped e_E
S_DE = _s.take(3)  # last clamped velocity error
S_E_R = _s.take(3)  # last attitude error
S_DE_R = _s.take(3)  # last clamped rate error
S_CONTACT_S = _s.take(1)  # time in contact
S_Z_VALID = _s.take(1)  # 0: the observer starts afresh (None in the reference)
S_Z = _s.take(3)  # observer momentum integral
S_D = _s.take(3)  # external force estimate
S_D_LP = _s.take(3)  # ... low-passed
S_D0 = _s.take(3)  # ... at the contact's start
S_FF = _s.take(3)  # last observer feed-forward
S_FF_TIP = _s.take(3)  # ... acting at the tip
S_XI = _s.take(3)  # vehicle excursion in contact
S_XI_LP = _s.take(3)  # ... low-passed
S_SATURATED = _s.take(1)  # last allocation saturated
S_ARM = _s.take(26)  # arm terms at the measured q_arm (block below)
S_ARM_REF = _s.take(26)  # arm terms at the nominal q_arm (end-effector variant)
S_SIZE = _s.n
# offsets inside an arm-terms block
ARM_Q, ARM_COM, ARM_MGC, ARM_M22, ARM_PRE, ARM_JV = 0, 2, 5, 8, 17, 20  # JV: 3x2 row-major
ARM_SIZE = 26

# ---- O: outputs -----------------------------------------------------------------------------
O_WRENCH = 0  # (6) demanded [f_R; tau_R]
O_W_HZ = 6  # (6) propeller speeds
O_ACHIEVED = 12  # (6) what they produce
O_SATURATED = 18  # 1.0 if saturated
O_N_LIMIT = 19  # propellers at a limit
O_SIGNED = 20  # (6) signed propeller speeds, spin * w_hz
O_SIZE = 26

# ---- X: one cycle's inputs (a rotation is 9 row-major values, or a quaternion [w, x, y, z]
# in its first 4 when its flag is 1)
_x = _Slots()
X_DT = _x.take(1)  # s
X_ATT = _x.take(9)  # R_W_R (open loop: the reference attitude R_W_ref)
X_ATT_QUAT = _x.take(1)
X_OMEGA = _x.take(3)  # rad/s, body
X_V = _x.take(3)  # v_W_R
X_P_E = _x.take(3)  # p_W_E estimate
X_V_E = _x.take(3)  # v_W_E estimate
X_EE_KIN = _x.take(1)  # 1: the estimate is stale, use the rigid kinematics (p_W_R, dq_arm)
X_P_R = _x.take(3)  # p_W_R (for the kinematic end-effector)
X_Q_ARM = _x.take(2)  # measured joints
X_DQ_ARM = _x.take(2)  # measured joint rates (for the kinematic end-effector)
X_REF_ATT = _x.take(9)  # nominal R_W_R
X_REF_ATT_QUAT = _x.take(1)
X_REF_V = _x.take(3)
X_REF_A = _x.take(3)
X_REF_W = _x.take(3)  # nominal body rates (reference body frame)
X_REF_DW = _x.take(3)
X_REF_P_E = _x.take(3)  # desired p_W_E
X_REF_I = _x.take(9)  # R_W_I (used in contact only)
X_REF_I_QUAT = _x.take(1)
X_CONTACT = _x.take(1)  # 1 in contact
X_REF_Q_ARM = _x.take(2)
X_REF_DQ_ARM = _x.take(2)
X_AIRBORNE = _x.take(1)  # 0..1
X_SINK = _x.take(1)  # inertial: sink at least this fast (m/s)
X_SIZE = _x.n

W_SIZE = 108  # QP scratch: u, cand, side, grad, d, rhs (6 each), M (36), QR copy (36)

# the cycle's modes
MODE_STEP, MODE_OPEN_LOOP, MODE_INERTIAL_V, MODE_INERTIAL = 0, 1, 2, 3


def pack_params(model, params: ControlParams, out: np.ndarray | None = None) -> np.ndarray:
    """``P`` of a model and control parameters (the allocator's default priority weights)."""
    from ...model.allocation import priority_weights

    P = np.zeros(P_SIZE) if out is None else out
    a, p = params.attitude, params.position

    def put(i: int, v) -> None:
        v = np.asarray(v, dtype=float).ravel()
        P[i : i + v.size] = v

    put(P_KP_A, a.kp_nm_per_rad)
    put(P_KD_A, a.kd_nm_s_per_rad)
    put(P_KI_A, a.ki_nm_per_rad_s)
    put(P_EW_MAX, a.ew_max_rad_s)
    put(P_INT_MAX, a.int_max_rad_s)
    put(P_KP, p.kp_n_per_m)
    put(P_KD, p.kd_n_s_per_m)
    put(P_KI, p.ki_n_per_m_s)
    put(P_E_MAX, p.e_max_m)
    put(P_EV_MAX, p.ev_max_m_s)
    put(P_SIGMA_MAX, p.sigma_max_m_s)
    P[P_EPS_I], P[P_EPS_BELOW] = p.epsilon_i_m, p.epsilon_i_below_m
    P[P_PUSH_N], P[P_PUSH_RAMP_S] = p.contact_force_n, p.contact_force_ramp_s
    P[P_OBS_L], P[P_OBS_FRAC] = p.observer_rad_s, p.observer_fraction
    P[P_OBS_LIM], P[P_OBS_TAN] = p.observer_limit_n, p.observer_tangent_fraction
    P[P_KP_EXTRA], P[P_MU] = p.contact_kp_extra_n_per_m, p.friction_coeff
    P[P_KV], P[P_KV_HOLD_S] = p.contact_vehicle_kp_n_per_m, p.contact_vehicle_hold_s
    P[P_USE_EE] = 1.0 if p.derivative == "end_effector" else 0.0
    m = float(model.total_mass_kg)
    P[P_MASS] = m
    put(P_G1, gravity_force_W(model))
    P[P_COND_INT] = float(params.conditional_integration)
    P[P_RIGID_FF] = float(params.rigid_body_feedforward)
    P[P_DESCENT] = params.emergency_descent_m_s2
    put(P_A_INV, model.A_inv)
    put(P_A, model.A)
    put(P_WEIGHTS, priority_weights(model))
    P[P_U_LO], P[P_U_HI] = model.u_min_hz2, model.u_max_hz2
    P[P_AT_LIMIT] = 1e-9 * (model.u_max_hz2 - model.u_min_hz2)  # allocator._AT_LIMIT_REL
    put(P_T_R_B, model.T_R_B)
    put(P_DH, model.dh)
    P[P_TOOL_L] = model.tool_length_m
    mix, mpt, c_rod, J_R = mass_constants(model)
    put(P_MIX, mix)
    put(P_MPT, mpt)
    put(P_CROD, c_rod)
    put(P_J_R, J_R)
    P[P_MG] = m * GRAVITY_M_S2
    P[P_Q_TOL] = Q_TOL_RAD
    put(P_SPIN, model.spin)
    return P


assert S_XI_LP == S_XI + 3  # position_integrate resets both in one loop
