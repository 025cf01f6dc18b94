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
"""

from __future__ import annotations

import numpy as np

from ..model.robot_model import GRAVITY_M_S2
from . import layout as L
from .quat_batch import HAMILTON, QuatBatch, left_matrix, mul_into, rot_into

G_W = np.array([0.0, 0.0, -GRAVITY_M_S2])
G_W.flags.writeable = False


def _conj_left_hamilton() -> np.ndarray:
    """``T`` (4, 64): ``(c @ T).reshape(16, 4) = HAMILTON @ left_matrix(c).T``, so that
    ``c * (p * q)`` is ``outer(p, q).ravel() @ (c @ T).reshape(16, 4)``."""
    T = np.empty((4, 16, 4))
    for a in range(4):
        e = np.zeros(4)
        e[a] = 1.0
        T[a] = HAMILTON @ left_matrix(e, np.empty((4, 4))).T
    return T.reshape(4, 64)


_CONJ_LEFT_HAMILTON = _conj_left_hamilton()
_CONJ_LEFT_HAMILTON.flags.writeable = False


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
        self._qb = QuatBatch(2 * m)
        self._phi = np.empty((2 * m, 3))  # [attitude errors; rotation increments]
        self._quat = np.empty((2 * m, 4))  # [exp(dtheta); dq]
        self._rot = np.empty((2 * m, 3, 3))  # [R(exp(dtheta)); R(dq)]
        self._f = np.empty((m, 3, 1))
        self._fm = np.empty((m, 3, 1))
        # position and velocity errors in one product: [dp dv] = [chi_p chi_v fb] @ M, with
        # M = [[I, 0], [dt I, I], [dt^2/4 R^T, dt/2 R^T]] (fb: twice the body-frame specific
        # force, see propagate), less row 0 (the central point)
        self._Z = np.zeros((m, 9))
        self._fb = self._Z[:, 6:9, None]  # R(dtheta) (f + R(dq) f) lands in Z directly
        self._M = np.zeros((9, 6))
        self._M[0:3, 0:3] = np.eye(3)
        self._M[3:6, 3:6] = np.eye(3)
        self._M_dt = None
        self._Y = np.empty((m, 6))
        self._qrel = np.empty((m, 4))
        self._conj_dq0 = np.empty(4)
        self._H = np.empty(64)
        self._R_q = np.empty((3, 3))
        self._tmp3 = np.empty(3)
        # Q(dt) = Q1 dt + Q2 dt^2 + Q3 dt^3 (exact for white acceleration noise on p, v).
        n = L.N_ERROR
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

    def propagate(
        self,
        x: np.ndarray,
        chi: np.ndarray,
        gyro_R: np.ndarray,
        acc_R: np.ndarray,
        dt_s: float,
        X_out: np.ndarray,
    ) -> None:
        """Propagate the sigma points ``x [+] chi`` over ``dt_s``.

        ``x`` (16,) is overwritten with the propagated central point; ``X_out`` (m, 15) gets
        every point's error relative to it (row 0 is zero).
        """
        m, qb = self.m, self._qb
        phi, quat, rot = self._phi, self._quat, self._rot
        # rotation vectors: the attitude errors, then the increments (omega - db_g) dt
        phi[:m] = chi[:, L.E_TH]
        np.subtract(gyro_R, x[L.X_BG], out=self._tmp3)
        np.subtract(self._tmp3, chi[:, L.E_BG], out=phi[m:])
        phi[m:] *= dt_s
        qb.exp(phi, quat)
        qb.rot(quat, rot)
        q_e, dq = quat[:m], quat[m:]
        R_e, R_dq = rot[:m], rot[m:]
        # specific force in the nominal body frame, trapezoid over the step
        f = self._f[:, :, 0]
        np.subtract(acc_R, x[L.X_BA], out=self._tmp3)
        np.subtract(self._tmp3, chi[:, L.E_BA], out=f)
        np.matmul(R_dq, self._f, out=self._fm)
        self._fm += self._f
        np.matmul(R_e, self._fm, out=self._fb)
        # a_W = R(q) fb / 2 + g_W per point; its difference to the central point's, da, makes
        # the position and velocity errors: dv = chi_v + da dt, dp = chi_p + (chi_v + da dt/2) dt
        M = self._M
        if dt_s != self._M_dt:
            self._M_dt = dt_s
            M[3:6, 0:3] = np.eye(3) * dt_s
        rot_into(x[L.X_Q], self._R_q)
        R_T = self._R_q.T
        np.multiply(R_T, 0.25 * dt_s * dt_s, out=M[6:9, 0:3])
        np.multiply(R_T, 0.5 * dt_s, out=M[6:9, 3:6])
        Z = self._Z
        Z[:, 0:6] = chi[:, 0:6]
        Y = self._Y
        np.matmul(Z, M, out=Y)
        np.subtract(Y, Y[0], out=X_out[:, 0:6])
        # attitude errors: log(dq_0^-1 * exp(dtheta) * dq), the triple product as one
        # bilinear map of (exp(dtheta), dq) whose coefficients are linear in conj(dq_0)
        c = self._conj_dq0
        c[0] = dq[0, 0]
        np.negative(dq[0, 1:], out=c[1:])
        np.matmul(c, _CONJ_LEFT_HAMILTON, out=self._H)
        qb.bilinear(q_e, dq, self._H.reshape(16, 4), self._qrel)
        qb.log(self._qrel, X_out[:, L.E_TH])
        X_out[:, 9:] = chi[:, 9:]
        # the central point itself (chi_0 = 0): Y[0] holds its (a_W - g_W) dt^2/2 and dt
        px, py, pz, vx, vy, vz = x[0:6].tolist()
        ax, ay, az, bx, by, bz = Y[0].tolist()
        gx, gy, gz = (G_W * dt_s).tolist()  # g_W dt
        h = 0.5 * dt_s
        x[0:6] = (
            px + dt_s * vx + ax + h * gx,
            py + dt_s * vy + ay + h * gy,
            pz + dt_s * vz + az + h * gz,
            vx + bx + gx,
            vy + by + gy,
            vz + bz + gz,
        )
        mul_into(x[L.X_Q], dq[0], x[L.X_Q])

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
        P += Qt
