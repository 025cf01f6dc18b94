"""The IMU-driven process model of the UKF, evaluated over all sigma points at once.

Per point: the attitude turned by ``exp(omega dt)``, velocity and position driven by the
specific force (trapezoidal over the step) plus gravity, biases held (their random walks enter
through ``Q``); the result as errors relative to the propagated mean, then the process noise
from the continuous densities. The caller gives the IMU sample averaged over the step. No
allocation per call; equal to the point-by-point formulas to rounding (tested against
filterpy's unscented transform). The formulas and the layout: docs/estimation.md.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from ..model.quat_batch import HAMILTON, ROTATION, left_matrix
from ..model.quat_floats import quat_to_rot_rows
from ..model.robot_model import GRAVITY_M_S2
from . import layout as L

G_W = np.array([0.0, 0.0, -GRAVITY_M_S2])
G_W.flags.writeable = False
_G_Z = -GRAVITY_M_S2

_EPS_NORM = 1e-12  # as quat_batch: below this a vector part is treated as zero


# Rows of the quaternion work array Z (19 rows x 62 columns: the attitude errors exp(dtheta),
# then the rotation increments dq): which component each row holds. The order is chosen so
# that every product the model needs is one elementwise product of two row windows of Z, with
# no broadcasting: rows 3:13 times rows 6:16 are the 10 distinct q_i q_j (for the rotations),
# the e-half of rows 0:16 times the dq-half of rows 3:19 the 16 e_a dq_b (for the attitude),
# rows 0:3 are x, y, z (for the norms) and the w rows form one block (one cosine call).
_Z_ROWS = "xyzwwwwxyzxyzyzxxyz"
_NZ = len(_Z_ROWS)
_COMP = {"w": 0, "x": 1, "y": 2, "z": 3}
_PAIR_A, _PAIR_B = slice(3, 13), slice(6, 16)
_CROSS_E, _CROSS_D = slice(0, 16), slice(3, 19)


def _rotation_pairs(add_identity: bool) -> np.ndarray:
    """(9, 10): ``R(q).ravel()`` from the 10 products ``Z[3:13] * Z[6:16]`` of a unit ``q``;
    with ``add_identity``, ``(I + R(q)).ravel()`` (``I = |q|^2 I``)."""
    C = np.zeros((9, 10))
    for p in range(10):
        i, j = _COMP[_Z_ROWS[_PAIR_A.start + p]], _COMP[_Z_ROWS[_PAIR_B.start + p]]
        C[:, p] = ROTATION[4 * i + j] + (ROTATION[4 * j + i] if i != j else 0.0)
        if add_identity and i == j:
            C[:, p] += np.eye(3).ravel()
    return C


def _conj_cross_tensor() -> np.ndarray:
    """``T`` (4, 96): ``(c @ T).reshape(6, 16) @ (e-half Z[0:16] * dq-half Z[3:19])`` is
    ``c * (e * dq)`` for a quaternion ``c``, as the rows ``(w/2, w/2, w/2, x, y, z)`` (the
    halved, repeated scalar part serves the logarithm without broadcasting)."""
    T = np.zeros((4, 6, 16))
    pairs = [
        4 * _COMP[_Z_ROWS[_CROSS_E.start + i]] + _COMP[_Z_ROWS[_CROSS_D.start + i]]
        for i in range(16)
    ]
    for a in range(4):
        e = np.zeros(4)
        e[a] = 1.0
        H = (HAMILTON @ left_matrix(e, np.empty((4, 4))).T).T  # (4 out, 16 pairs 4a+b)
        T[a, 0:3] = 0.5 * H[0, pairs]
        T[a, 3:6] = H[1:4][:, pairs]
    return T.reshape(4, 96)


# numpy's functions, bound once and called with positional outputs (the cheapest calls)
_add, _sub, _mul, _div, _max = np.add, np.subtract, np.multiply, np.divide, np.maximum
_sqrt, _cos, _sin, _atan2, _dot = np.sqrt, np.cos, np.sin, np.arctan2, np.dot

_ROT_PAIRS = np.vstack([_rotation_pairs(False), _rotation_pairs(True)])  # R(e); I + R(dq)
_CONJ_CROSS = _conj_cross_tensor()
_ONES = np.ones(3)
_SELECT = np.zeros((_NZ, 4))  # quaternions (4 rows) -> the rows of Z
for _j, _comp in enumerate(_Z_ROWS):
    _SELECT[_j, _COMP[_comp]] = 1.0
_QUARTER = np.full((3, 3), 0.25)  # |u|^2 / 4 in each of three rows
_GROUP = np.zeros((9, 9))  # (f + R(dq) f) repeated: row 3 r + c gets the sum of rows 3 c + d
_EXPAND = np.zeros((3, 9))  # K -> K (x) 1^T: column 3 r + c of the result is column r of K
for _r in range(3):
    for _c in range(3):
        _GROUP[3 * _r + _c, 3 * _c : 3 * _c + 3] = 1.0
        _EXPAND[_r, 3 * _r + _c] = 1.0
_EXPAND_T = np.ascontiguousarray(_EXPAND.T)
for _a in (_ROT_PAIRS, _CONJ_CROSS, _ONES, _SELECT, _QUARTER, _GROUP, _EXPAND_T):
    _a.flags.writeable = False


class ImuProcess:
    def __init__(
        self,
        n_sigma: int,
        gyro_noise: float,
        acc_noise: float,
        gyro_walk: float,
        acc_walk: float,
    ):
        m = n_sigma
        self.m = m
        n = L.N_ERROR
        # One product [W | c] [chi | 1]^T fills rows 9:36 of B, whose rows 0:15 are the
        # propagated errors X_T (components x points): rows 9:15 the bias errors (passed
        # through); rows 15:21 [dth_x, inc_x, dth_y, inc_y, dth_z, inc_z] / 2 (so that they
        # hold the 62 half rotation vectors, component by component), with
        # inc = (omega - db_g) dt; rows 21:30 the specific force f = acc - b_a - db_a
        # repeated (row 21 + 3 r + c holds f_c); rows 30:36 the linear parts of dp and dv.
        # Rows 36:45 later hold R(dtheta) (f + R(dq) f) (its row 3 r + c terms), after the
        # linear parts so that one product sums both. The offsets column c is Wo u with
        # u = [(gyro - b_g) dt / 2, acc - b_a].
        rows = 45
        self._B = np.zeros((rows, m))
        self.X_T = self._B[0:n]
        self._chi1 = np.zeros((m, n + 1))
        self._chi1[:, n] = 1.0
        W = self._W = np.zeros((36 - 9, n + 1), order="F")
        Wo = self._Wo = np.zeros((36 - 9, 6))
        o = -9  # B row -> W row
        dt_half, dt_one = [], []
        for c in range(3):
            W[o + 9 + c, L.E_BG.start + c] = W[o + 12 + c, L.E_BA.start + c] = 1.0
            W[o + 15 + 2 * c, L.E_TH.start + c] = 0.5
            dt_half.append((o + 15 + 2 * c + 1, L.E_BG.start + c))
            Wo[o + 15 + 2 * c + 1, c] = 1.0
        for r in range(3):
            for c in range(3):
                W[o + 21 + 3 * r + c, L.E_BA.start + c] = -1.0
                Wo[o + 21 + 3 * r + c, 3 + c] = 1.0
        for c in range(3):
            W[o + 30 + c, L.E_P.start + c] = 1.0
            dt_one.append((o + 30 + c, L.E_V.start + c))
            W[o + 33 + c, L.E_V.start + c] = 1.0
        self._dt_half = tuple(np.array(dt_half).T)
        self._dt_one = tuple(np.array(dt_one).T)
        self._W_dt = None
        self._u = np.zeros(6)
        # the symmetric set's linear image: [(gamma W L)^T; c^T]^T times [0, I, -I; 1 ... 1]
        self._gamma = None
        self._WgT = np.zeros((n, 36 - 9))
        self._T = np.zeros((n + 1, 36 - 9))
        self._SIGNS = np.zeros((n + 1, m))
        self._SIGNS[0:n, 1 : n + 1] = np.eye(n)
        self._SIGNS[0:n, n + 1 :] = -np.eye(n)
        self._SIGNS[n] = 1.0
        self._SIGNS.flags.writeable = False
        self._c = W[:, n]  # a contiguous column (W is in Fortran order)
        self._B_lin = self._B[9:36]
        self._phi = self._B[15:21].reshape(3, 2 * m)
        self._F_rep = self._B[21:30]
        self._prod = self._B[36:45]
        self._MY = self._B[30:45]
        self._sq = np.empty((3, 2 * m))
        self._th = np.empty(2 * m)
        self._s = np.empty(2 * m)
        self._quat = np.empty((4, 2 * m))
        self._Z = np.empty((_NZ, 2 * m))
        self._O = np.empty((10, 2 * m))
        self._RR = np.empty((18, 2 * m))
        self._P1 = np.empty((9, m))
        self._h = np.empty((9, m))
        self._Kt = np.empty((3, 6))
        self._MA_T = np.zeros((15, 6))  # [I | M]^T: the linear parts, then M = K (x) 1^T
        self._MA_T[0:6] = np.eye(6)
        self._Y = np.empty((6, m))
        self._cq = np.empty(4)
        self._HT = np.empty(96)
        self._PQ = np.empty((16, m))
        self._qrel = np.empty((6, m))
        self._usq = np.empty((3, m))
        self._nh = np.empty((3, m))
        self._k = np.empty((3, m))
        # Q(dt) = Q1 dt + Q2 dt^2 + Q3 dt^3 (exact for white acceleration noise on p, v).
        self._Q1 = np.zeros((n, n))
        self._Q2 = np.zeros((n, n))
        self._Q3 = np.zeros((n, n))
        s_a2 = acc_noise**2
        for i in range(3):
            self._Q1[3 + i, 3 + i] = s_a2
            self._Q1[6 + i, 6 + i] = gyro_noise**2
            self._Q1[9 + i, 9 + i] = gyro_walk**2
            self._Q1[12 + i, 12 + i] = acc_walk**2
            self._Q2[i, 3 + i] = self._Q2[3 + i, i] = 0.5 * s_a2
            self._Q3[i, i] = s_a2 / 3.0
        self._Qtmp = np.empty((n, n))
        self._Q_dt = None
        self._views = self._make_views()

    def _make_views(self) -> SimpleNamespace:
        """Every slice and reshape of the work arrays that propagate_T uses, made once (a
        view costs a numpy call too)."""
        m, Z, RR = self.m, self._Z, self._RR
        return SimpleNamespace(
            Wo=self._Wo,
            W=self._W,
            B_lin=self._B_lin,
            chi1_T=self._chi1.T,
            T_lin=self._T[0 : L.N_ERROR],
            T_c=self._T[L.N_ERROR],
            T_all_T=self._T.T,
            phi=self._phi,
            sq=self._sq,
            th=self._th,
            s=self._s,
            quat=self._quat,
            quat_w=self._quat[0],
            quat_vec=self._quat[1:4],
            Z=Z,
            Z_a=Z[_PAIR_A],
            Z_b=Z[_PAIR_B],
            O=self._O,
            RR=RR,
            R_e=RR[0:9, :m],
            R_dq=RR[9:18, m:],
            F_rep=self._F_rep,
            P1=self._P1,
            h=self._h,
            prod=self._prod,
            Kt=self._Kt,
            Kt_flat=self._Kt.reshape(-1),
            M_T=self._MA_T[6:15],
            MA=self._MA_T.T,
            MY=self._MY,
            Y=self._Y,
            Y0=self._Y[:, 0:1],
            Y0_flat=self._Y[:, 0],
            X_pv=self.X_T[0:6],
            X_th=self.X_T[L.E_TH],
            dq0=self._quat[:, m],  # the central point's increment
            cq=self._cq,
            HT=self._HT.reshape(6, 16),
            Z_e=Z[_CROSS_E, :m],
            Z_d=Z[_CROSS_D, m:],
            PQ=self._PQ,
            qrel=self._qrel,
            w_half=self._qrel[0:3],
            u=self._qrel[3:6],
            usq=self._usq,
            nh=self._nh,
            k=self._k,
        )

    def propagate(
        self,
        x: np.ndarray,
        chi: np.ndarray,
        gyro_R: np.ndarray,
        acc_R: np.ndarray,
        dt_s: float,
        X_out: np.ndarray,
    ) -> None:
        """Propagate the sigma points ``x [+] chi`` (m, 15) over ``dt_s``.

        ``x`` (16,) is overwritten with the propagated central point; ``X_out`` (m, 15) gets
        every point's error relative to it (row 0 is zero).
        """
        X_out[:] = self.propagate_T(x, chi, gyro_R, acc_R, dt_s).T

    def propagate_factor_T(
        self,
        x: np.ndarray,
        L_factor: np.ndarray,
        gamma: float,
        gyro_R: np.ndarray,
        acc_R: np.ndarray,
        dt_s: float,
    ) -> np.ndarray:
        """:meth:`propagate_T` of the symmetric set ``0, +gamma L e_k, -gamma L e_k`` (the
        filter's points, see :mod:`.sigma`) from the factor ``L`` itself: the points are never
        formed, their linear image is ``c 1^T + [0, W gamma L, -W gamma L]``, one product of
        ``[(gamma W L)^T; c^T]`` with a constant (16, m) matrix of zeros, ones and signs."""
        return self.propagate_T(x, None, gyro_R, acc_R, dt_s, (L_factor, gamma))

    def propagate_T(
        self,
        x: np.ndarray,
        chi: np.ndarray | None,
        gyro_R: np.ndarray,
        acc_R: np.ndarray,
        dt_s: float,
        _factor: tuple[np.ndarray, float] | None = None,
    ) -> np.ndarray:
        """:meth:`propagate`, returning the errors as columns: ``X_T`` (15, m), a view of a
        buffer that the next call overwrites."""
        v = self._views
        X = x.tolist()
        # the inputs: arrays, or plain floats (the estimator's 1 kHz path)
        gx, gy, gz = gyro_R.tolist() if type(gyro_R) is np.ndarray else gyro_R
        ax, ay, az = acc_R.tolist() if type(acc_R) is np.ndarray else acc_R
        # everything linear in the errors, in one product
        W = v.W
        if dt_s != self._W_dt or (_factor is not None and _factor[1] != self._gamma):
            self._W_dt = dt_s
            W[self._dt_half] = -0.5 * dt_s
            W[self._dt_one] = dt_s
            if _factor is not None:
                self._gamma = _factor[1]
                np.multiply(W[:, : L.N_ERROR].T, self._gamma, out=self._WgT)
        h = 0.5 * dt_s
        u_g = ((gx - X[10]) * h, (gy - X[11]) * h, (gz - X[12]) * h)
        self._u[:] = (*u_g, ax - X[13], ay - X[14], az - X[15])
        if _factor is None:
            self._chi1[:, : L.N_ERROR] = chi
            _dot(v.Wo, self._u, self._c)
            _dot(W, v.chi1_T, v.B_lin)
        else:
            _dot(_factor[0].T, self._WgT, v.T_lin)  # (gamma W L)^T
            _dot(v.Wo, self._u, v.T_c)
            _dot(v.T_all_T, self._SIGNS, v.B_lin)
        # the 62 unit quaternions exp(phi) of the half vectors phi (attitude errors, then
        # rotation increments), then their components in the rows of Z
        phi, th, sn = v.phi, v.th, v.s
        _mul(phi, phi, v.sq)
        _dot(_ONES, v.sq, th)
        _sqrt(th, th)  # th/2
        _cos(th, v.quat_w)
        _sin(th, sn)
        # sin(th/2)/(th/2) on phi/2; where th ~ 0 the vector part is ~0 too, so the guard's
        # error is nil.
        _max(th, 0.5 * _EPS_NORM, out=th)
        _div(sn, th, sn)
        _mul(phi, sn, v.quat_vec)
        _dot(_SELECT, v.quat, v.Z)
        # specific force through both rotations: a_W - g_W = R(q) R(dtheta) (f + R(dq) f) / 2
        _mul(v.Z_a, v.Z_b, v.O)
        _dot(_ROT_PAIRS, v.O, v.RR)  # R(dtheta) | I + R(dq), as rows of the 9 elements
        _mul(v.R_dq, v.F_rep, v.P1)
        _dot(_GROUP, v.P1, v.h)  # f + R(dq) f, component c in rows 3 r + c
        _mul(v.R_e, v.h, v.prod)
        # [dp; dv] = lin + [dt^2/4; dt/2] R(q) R(dtheta) (f + R(dq) f), relative to point 0
        w, i, j, k = X[6:10]
        # R(q) column by column (K^T's rows)
        r = (
            1 - 2 * (j * j + k * k), 2 * (i * j + w * k), 2 * (i * k - w * j),
            2 * (i * j - w * k), 1 - 2 * (i * i + k * k), 2 * (j * k + w * i),
            2 * (i * k + w * j), 2 * (j * k - w * i), 1 - 2 * (i * i + j * j),
        )  # fmt: skip
        a, b = 0.25 * dt_s * dt_s, 0.5 * dt_s
        ra = [a * e for e in r]
        rb = [b * e for e in r]
        v.Kt_flat[:] = ra[0:3] + rb[0:3] + ra[3:6] + rb[3:6] + ra[6:9] + rb[6:9]
        _dot(_EXPAND_T, v.Kt, v.M_T)
        Y = v.Y
        _dot(v.MA, v.MY, Y)
        _sub(Y, v.Y0, v.X_pv)
        # attitude errors: log(dq_0^-1 * exp(dtheta) * dq), one bilinear map of the pairs
        # (exp(dtheta), dq) whose coefficients are linear in conj(dq_0)
        dw, dx, dy, dz = v.dq0.tolist()
        v.cq[:] = dw, -dx, -dy, -dz
        _dot(v.cq, _CONJ_CROSS, self._HT)
        _mul(v.Z_e, v.Z_d, v.PQ)
        _dot(v.HT, v.PQ, v.qrel)  # (w/2, w/2, w/2, u)
        u, nh, kk = v.u, v.nh, v.k
        _mul(u, u, v.usq)
        _dot(_QUARTER, v.usq, nh)
        _sqrt(nh, nh)  # |u| / 2
        _atan2(nh, v.w_half, kk)
        _max(nh, 0.5 * _EPS_NORM, out=nh)
        _div(kk, nh, kk)  # 2 atan2(|u|, w) / |u|
        _mul(u, kk, v.X_th)
        # the central point itself (chi_0 = 0): Y[:, 0] holds its (a_W - g_W) dt^2/4 ...
        px, py, pz, vx, vy, vz = X[0:6]
        ppx, ppy, ppz, pvx, pvy, pvz = v.Y0_flat.tolist()
        gdt = _G_Z * dt_s  # g_W dt (along z)
        x[0:10] = (
            px + dt_s * vx + ppx,
            py + dt_s * vy + ppy,
            pz + dt_s * vz + ppz + 0.5 * dt_s * gdt,
            vx + pvx,
            vy + pvy,
            vz + pvz + gdt,
            w * dw - i * dx - j * dy - k * dz,  # q * dq_0
            w * dx + i * dw + j * dz - k * dy,
            w * dy - i * dz + j * dw + k * dx,
            w * dz + i * dy - j * dx + k * dw,
        )
        return self.X_T

    def propagate_mean(self, x: np.ndarray, gyro_R, acc_R, dt_s: float) -> None:
        """The nominal state alone over ``dt_s``, in place: the central sigma point of
        :meth:`propagate_T` (the same model, in plain floats, ~5 us), for the steps whose
        covariance is not propagated (``estimation.imu.covariance_every_n``)."""
        px, py, pz, vx, vy, vz, w, i, j, k, bgx, bgy, bgz, bax, bay, baz = x.tolist()
        gx, gy, gz = gyro_R
        fx, fy, fz = acc_R[0] - bax, acc_R[1] - bay, acc_R[2] - baz
        # dq = exp(h), h the half rotation increment (unit quaternion of the step's rotation)
        h = 0.5 * dt_s
        hx, hy, hz = (gx - bgx) * h, (gy - bgy) * h, (gz - bgz) * h
        th = math.sqrt(hx * hx + hy * hy + hz * hz)
        sn = math.sin(th) / max(th, 0.5 * _EPS_NORM)
        dw, dx, dy, dz = math.cos(th), sn * hx, sn * hy, sn * hz
        # g = f + R(dq) f: the specific force at both ends of the step, in R at its start
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = quat_to_rot_rows((dw, dx, dy, dz))
        ax = fx + r00 * fx + r01 * fy + r02 * fz
        ay = fy + r10 * fx + r11 * fy + r12 * fz
        az = fz + r20 * fx + r21 * fy + r22 * fz
        (q00, q01, q02), (q10, q11, q12), (q20, q21, q22) = quat_to_rot_rows((w, i, j, k))
        gwx = q00 * ax + q01 * ay + q02 * az  # R(q) g, in W
        gwy = q10 * ax + q11 * ay + q12 * az
        gwz = q20 * ax + q21 * ay + q22 * az
        a, b = 0.25 * dt_s * dt_s, 0.5 * dt_s
        gdt = _G_Z * dt_s
        x[0:10] = (
            px + dt_s * vx + a * gwx,
            py + dt_s * vy + a * gwy,
            pz + dt_s * vz + a * gwz + 0.5 * dt_s * gdt,
            vx + b * gwx,
            vy + b * gwy,
            vz + b * gwz + gdt,
            w * dw - i * dx - j * dy - k * dz,  # q * dq
            w * dx + i * dw + j * dz - k * dy,
            w * dy - i * dz + j * dw + k * dx,
            w * dz + i * dy - j * dx + k * dw,
        )

    def add_noise(self, P: np.ndarray, dt_s: float) -> None:
        """``P += Q(dt)`` in place (``Q`` kept for the last ``dt``: it is nearly always 1 ms)."""
        Qt = self._Qtmp
        if dt_s != self._Q_dt:
            self._Q_dt = dt_s
            np.multiply(self._Q3, dt_s, out=Qt)
            Qt += self._Q2
            Qt *= dt_s
            Qt += self._Q1
            Qt *= dt_s
        _add(P, Qt, P)
