"""The IMU-driven process model, evaluated over all sigma points at once.

Per sigma point (nominal state plus its error ``chi``), with the bias-corrected body rate
``omega = gyro - b_g`` and specific force ``f = acc - b_a`` over one step ``dt``::

    dq    = exp(omega dt)                       q+ = q * dq
    a_W   = R(q) (f + R(dq) f) / 2 + g_W        (specific force rotated with the attitude at
                                                 both ends of the step: trapezoidal rule)
    v+    = v + a_W dt                          p+ = p + v dt + a_W dt^2 / 2
    b+    = b                                   (random walks enter through Q)

The result is expressed as errors relative to the propagated central point (sigma 0, the
mean), so the attitude never leaves the chart: ``dtheta+ = log(dq_0^-1 * exp(dtheta) * dq)``
needs neither the nominal attitude nor a wrap-around. The caller supplies the IMU sample
already averaged over the step (trapezoid on the inputs as well).

Process noise is added after the transform, from the continuous densities: white gyro noise
on the attitude, white accelerometer noise on the velocity (and its integral on the
position), random walks on the biases. No allocation per call.

Layout and cost. numpy costs about a microsecond per call on arrays this small, whatever
their size, and more when the innermost loop is short (a quaternion's 4 components): so the
propagated points are held as columns (components x points: the sigma points come in as
rows and the first product transposes them for free), every kernel runs along rows of 31 or
62 points, and the work is grouped into as few calls as the formulas allow (the work arrays
are made once, with every view of them, and shared where one is used up before the next):

* everything linear in the error: one product ``W chi`` gives the attitude errors, the
  rotation increments, the specific forces and the linear part of the position and
  velocity errors;
* the two rotations of the specific force are trilinear maps of ``(q q^T, f)``, so each is one
  outer product and one matrix product with a constant tensor (the ``f +`` of the trapezoid
  folds into the first through ``|dq| = 1``, the nominal rotation and the ``dt`` factors
  into the second);
* the attitude triple product is one bilinear map of ``(exp(dtheta), dq)``.

The result is the same as the point-by-point formulas above to rounding (tested against
filterpy's unscented transform of the same points).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from ..model.robot_model import GRAVITY_M_S2
from . import layout as L
from .quat_batch import HAMILTON, ROTATION, left_matrix

G_W = np.array([0.0, 0.0, -GRAVITY_M_S2])
G_W.flags.writeable = False
_G_Z = -GRAVITY_M_S2

_EPS_NORM = 1e-12  # as quat_batch: below this a vector part is treated as zero


def _conj_left_hamilton_T() -> np.ndarray:
    """``T`` (4, 64): ``(c @ T).reshape(4, 16)`` is the map ``outer(p, q).ravel() -> c * (p * q)``
    (as a matrix acting on columns of stacked outer products)."""
    T = np.empty((4, 4, 16))
    for a in range(4):
        e = np.zeros(4)
        e[a] = 1.0
        T[a] = (HAMILTON @ left_matrix(e, np.empty((4, 4))).T).T
    return T.reshape(4, 64)


def _rotate_tensor(add_identity: bool) -> np.ndarray:
    """``T`` (3, 48) with ``R(q) f = T @ (outer(q, q).ravel() x f)`` (index ``3 k + c`` for
    the outer product's ``k`` and the vector's ``c``), for a unit ``q``; with
    ``add_identity``, ``f + R(q) f`` (``f = |q|^2 f``)."""
    T = np.zeros((3, 16, 3))
    for r in range(3):
        for c in range(3):
            T[r, :, c] = ROTATION[:, 3 * r + c]
            if add_identity and r == c:
                T[r, [0, 5, 10, 15], c] += 1.0
    return T.reshape(3, 48)


# numpy's functions, bound once and called with positional outputs (the cheapest calls)
_add, _sub, _mul, _div, _max = np.add, np.subtract, np.multiply, np.divide, np.maximum
_sqrt, _cos, _sin, _atan2, _dot = np.sqrt, np.cos, np.sin, np.arctan2, np.dot

_CONJ_LEFT_HAMILTON_T = _conj_left_hamilton_T()
_ROTATE = _rotate_tensor(False)
_ROTATE_PLUS_I = _rotate_tensor(True)
for _a in (_CONJ_LEFT_HAMILTON_T, _ROTATE, _ROTATE_PLUS_I):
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
        # One product W chi^T fills rows 9:30 of B, whose rows 0:15 are the propagated errors
        # X_T (components x points): rows 9:15 the bias errors (passed through), then
        # C = rows 15:30: [dth_x, inc_x, dth_y, inc_y, dth_z, inc_z] (so that C[0:6] holds
        # the 62 rotation vectors, component by component), f (3), the linear parts of dp (3)
        # and dv (3), with inc = (omega - db_g) dt, f = acc - b_a - db_a (offsets in c).
        self._B = np.zeros((n + n, m))
        self.X_T = self._B[0:n]
        C = self._C = self._B[n:]
        self._W = np.zeros((6 + n, n))
        W = self._W
        for c in range(3):
            W[c, L.E_BG.start + c] = W[3 + c, L.E_BA.start + c] = 1.0
            W[6 + 2 * c, L.E_TH.start + c] = 0.5  # half angles (see propagate_T)
            W[6 + 6 + c, L.E_BA.start + c] = -1.0
            W[6 + 9 + c, L.E_P.start + c] = 1.0
            W[6 + 12 + c, L.E_V.start + c] = 1.0
        self._W_dt = None
        self._c = np.zeros((n, 1))
        self._phi = C[0:6].reshape(3, 2 * m)  # a view: half rotation vectors, one per column
        self._f = C[6:9]
        self._lin = C[9:15]
        self._sq = np.empty((3, 2 * m))
        self._th = np.empty(2 * m)
        self._s = np.empty(2 * m)
        self._quat = np.empty((4, 2 * m))  # [exp(dtheta) | dq] per column
        self._outer = np.empty((4, 4, 2 * m))
        self._Of = np.empty((16, 3, m))
        self._h = np.empty((3, m))
        self._Oh = self._Of  # the same memory: Of is used up before Oh is written
        self._K = np.zeros((6, 3))
        self._Mt = np.empty((6, 48))
        self._Y = np.empty((6, m))
        self._pq = self._outer.reshape(-1)[: 16 * m].reshape(4, 4, m)  # outer's, used up
        self._conj_dq0 = np.empty(4)
        self._HT = np.empty(64)
        self._qrel = np.empty((4, m))
        self._usq = np.empty((3, m))
        self._n = np.empty(m)
        self._k = np.empty(m)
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
        m, quat, O = self.m, self._quat, self._outer.reshape(16, 2 * self.m)
        return SimpleNamespace(
            B_out=self._B[9:],
            C=self._C,
            phi=self._phi,
            sq=self._sq,
            sq0=self._sq[0],
            sq1=self._sq[1],
            sq2=self._sq[2],
            th=self._th,
            s=self._s,
            quat_w=quat[0],
            quat_vec=quat[1:4],
            quat_a=quat[:, None, :],
            quat_b=quat[None, :, :],
            outer=self._outer,
            O_dq=O[:, None, m:],
            O_e=O[:, None, :m],
            f=self._f[None],
            Of=self._Of,
            Of48=self._Of.reshape(48, m),
            h=self._h,
            h_b=self._h[None],
            Oh=self._Oh,
            Oh48=self._Oh.reshape(48, m),
            K_flat=self._K.reshape(-1),
            Y0=self._Y[:, 0:1],
            X_pv=self.X_T[0:6],
            X_th=self.X_T[L.E_TH],
            dq0=quat[:, m],
            q_e_a=quat[:, None, :m],
            dq_b=quat[None, :, m:],
            HT=self._HT.reshape(4, 16),
            pq16=self._pq.reshape(16, m),
            u=self._qrel[1:4],
            usq=self._usq,
            usq0=self._usq[0],
            usq1=self._usq[1],
            usq2=self._usq[2],
            qrel_w=self._qrel[0],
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

    def propagate_T(
        self, x: np.ndarray, chi: np.ndarray, gyro_R: np.ndarray, acc_R: np.ndarray, dt_s: float
    ) -> np.ndarray:
        """:meth:`propagate`, returning the errors as columns: ``X_T`` (15, m), a view of a
        buffer that the next call overwrites."""
        v = self._views
        X = x.tolist()
        # the inputs: arrays, or plain floats (the estimator's 1 kHz path)
        gx, gy, gz = gyro_R.tolist() if type(gyro_R) is np.ndarray else gyro_R
        ax, ay, az = acc_R.tolist() if type(acc_R) is np.ndarray else acc_R
        # everything linear in the errors, in one product
        W, c = self._W, self._c
        if dt_s != self._W_dt:
            self._W_dt = dt_s
            for k in range(3):
                W[6 + 2 * k + 1, L.E_BG.start + k] = -0.5 * dt_s
                W[6 + 9 + k, L.E_V.start + k] = dt_s
        h = 0.5 * dt_s
        c[1, 0], c[3, 0], c[5, 0] = (gx - X[10]) * h, (gy - X[11]) * h, (gz - X[12]) * h
        c[6, 0], c[7, 0], c[8, 0] = ax - X[13], ay - X[14], az - X[15]
        _dot(W, chi.T, v.B_out)
        _add(v.C, c, v.C)
        # the 62 unit quaternions exp(phi): attitude errors, then rotation increments, from
        # the half vectors phi/2 (exact scalings by 2, one call fewer than from phi)
        phi, th, s = v.phi, v.th, v.s
        _mul(phi, phi, v.sq)
        _add(v.sq0, v.sq1, th)
        _add(th, v.sq2, th)
        _sqrt(th, th)  # th/2
        _cos(th, v.quat_w)
        _sin(th, s)
        # sin(th/2)/(th/2) on phi/2; where th ~ 0 the vector part is ~0 too, so the guard's
        # error is nil.
        _max(th, 0.5 * _EPS_NORM, out=th)
        _div(s, th, s)
        _mul(phi, s, v.quat_vec)
        _mul(v.quat_a, v.quat_b, v.outer)
        # specific force through both rotations: a_W - g_W = R(q) R(dtheta) (f + R(dq) f) / 2
        _mul(v.O_dq, v.f, v.Of)
        _dot(_ROTATE_PLUS_I, v.Of48, v.h)
        _mul(v.O_e, v.h_b, v.Oh)
        # [dp; dv] = lin + [dt^2/4; dt/2] R(q) R(dtheta) (f + R(dq) f), relative to point 0
        w, i, j, k = X[6:10]
        r = (
            1 - 2 * (j * j + k * k), 2 * (i * j - w * k), 2 * (i * k + w * j),
            2 * (i * j + w * k), 1 - 2 * (i * i + k * k), 2 * (j * k - w * i),
            2 * (i * k - w * j), 2 * (j * k + w * i), 1 - 2 * (i * i + j * j),
        )  # fmt: skip
        a, b = 0.25 * dt_s * dt_s, 0.5 * dt_s
        v.K_flat[:] = [a * e for e in r] + [b * e for e in r]
        _dot(self._K, _ROTATE, self._Mt)
        Y = self._Y
        _dot(self._Mt, v.Oh48, Y)
        _add(Y, self._lin, Y)
        _sub(Y, v.Y0, v.X_pv)
        # attitude errors: log(dq_0^-1 * exp(dtheta) * dq), one bilinear map of the pairs
        # (exp(dtheta), dq) whose coefficients are linear in conj(dq_0)
        dw, dx, dy, dz = v.dq0.tolist()
        cq = self._conj_dq0
        cq[0], cq[1], cq[2], cq[3] = dw, -dx, -dy, -dz
        _dot(cq, _CONJ_LEFT_HAMILTON_T, self._HT)
        _mul(v.q_e_a, v.dq_b, self._pq)
        qrel, nrm, kk = self._qrel, self._n, self._k
        _dot(v.HT, v.pq16, qrel)
        u = v.u
        _mul(u, u, v.usq)
        _add(v.usq0, v.usq1, nrm)
        _add(nrm, v.usq2, nrm)
        _sqrt(nrm, nrm)
        _atan2(nrm, v.qrel_w, kk)
        _max(nrm, _EPS_NORM, out=nrm)
        _div(kk, nrm, kk)
        _mul(kk, 2.0, kk)
        _mul(u, kk, v.X_th)
        # the central point itself (chi_0 = 0): Y[:, 0] holds its (a_W - g_W) dt^2/4 ...
        px, py, pz, vx, vy, vz = X[0:6]
        ppx, ppy, ppz, pvx, pvy, pvz = v.Y0.ravel().tolist()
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
