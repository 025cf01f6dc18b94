"""The error-state unscented Kalman filter: one prediction per IMU sample, pose updates.

Mean and covariance live in two preallocated arrays (``x`` nominal, ``P`` error covariance,
see :mod:`.layout`), with ``F``, views of one flat buffer ``buf`` (the layout the compiled
kernels read, :mod:`.kernels`). A prediction draws the error sigma points of ``P``
(filterpy's scaled weights), propagates all of them at once (:mod:`.process`), takes the
weighted mean and covariance of their errors, folds the mean error into the nominal state
(reset) and adds the process noise. It can also return the step's *statistical linearisation*
``F = P_{k+1,k} P_k^-1``, regressed from the same sigma points: the late-pose fusion
(:mod:`.vehicle`) uses it to carry a correction from a capture time to now.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from . import kernels as K
from . import layout as L
from .process import ImuProcess
from .sigma import NotPositiveDefinite, SigmaPoints

_dot = np.dot  # called with positional outputs


class ErrorStateUkf:
    def __init__(self, sigma: SigmaPoints, process: ImuProcess):
        n = L.N_ERROR
        if sigma.n != n or process.m != sigma.n_sigma:
            raise ValueError("sigma points and process model disagree on the state size")
        self.sigma = sigma
        self.process = process
        self.buf = np.zeros(K.STATE_SIZE)
        self.x = self.buf[K.S_X : K.S_X + L.N_NOMINAL]
        self.P = self.buf[K.S_P : K.S_P + n * n].reshape(n, n)
        self.F = self.buf[K.S_F : K.S_F + n * n].reshape(n, n)  # the last prediction's transition
        self.x[6] = 1.0
        self.P[:] = np.eye(n)
        self.F[:] = np.eye(n)
        m = sigma.n_sigma
        self._X_T = process.X_T
        # One product X C gives, for the propagated errors X (columns), the weighted
        # deviations X G (G = (I - Wm 1^T) diag(Wc) (I - Wm 1^T)^T, so that X G X^T is the
        # unscented covariance), the differences of the +/- points over 2 gamma (for the
        # regressed transition) and the weighted mean X Wm.
        Wm, Wc = np.array(sigma.Wm), np.array(sigma.Wc)
        Cm = np.eye(m) - Wm[:, None]
        D = np.zeros((m, n))
        D[1 : n + 1] = np.eye(n) / (2.0 * sigma.gamma)
        D[n + 1 :] = -np.eye(n) / (2.0 * sigma.gamma)
        self._C = np.hstack([Cm * Wc @ Cm.T, D, Wm[:, None]])
        self._C.flags.writeable = False
        self._XC = np.empty((n, m + n + 1))
        self._XG = self._XC[:, :m]
        self._D_T = self._XC[:, m : m + n]
        self._mean = self._XC[:, m + n]
        self._X_T_T = self._X_T.T
        self._x_start = np.zeros(L.N_NOMINAL)  # predict_interval's central point (scratch)
        self._FP = np.empty((n, n))  # predict_mean's F P (scratch)

    def set_state(self, x: np.ndarray, P: np.ndarray) -> None:
        self.x[:] = x
        self.P[:] = P

    def predict(
        self, gyro_R: np.ndarray, acc_R: np.ndarray, dt_s: float, transition: bool = False
    ) -> None:
        """One step over ``dt_s`` with the (step-averaged) IMU sample (arrays, or three plain
        floats each); raises :class:`~.sigma.NotPositiveDefinite` if ``P`` broke down."""
        sigma = self.sigma
        X = self.process.propagate_factor_T(
            self.x, sigma.factor(self.P), sigma.gamma, gyro_R, acc_R, dt_s
        )
        # unscented transform of the errors (the bias rows pass through unchanged)
        _dot(X, self._C, self._XC)
        _dot(self._XG, self._X_T_T, self.P)
        if transition:
            self._regress_transition()
        self.process.add_noise(self.P, dt_s)
        self._fold_mean(self._mean)

    def predict_mean(self, gyro_R, acc_R, dt_s: float, F_step: np.ndarray) -> None:
        """The nominal state over ``dt_s`` (plain floats, the central sigma point's model),
        and the covariance carried by a given linear transition, ``P = F P F^T + Q``: a step
        inside an interval whose covariance :meth:`predict_interval` then propagates in
        full (:mod:`.vehicle`)."""
        self.process.propagate_mean(self.x, gyro_R, acc_R, dt_s)
        P, tmp = self.P, self._FP
        _dot(F_step, P, tmp)
        _dot(tmp, F_step.T, P)
        self.process.add_noise(P, dt_s)

    def predict_interval(
        self,
        x0: np.ndarray,
        P0: np.ndarray,
        gyro_R,
        acc_R,
        dt_s: float,
        transition: bool = False,
    ) -> None:
        """The covariance over an interval of ``dt_s`` from its start ``(x0, P0)`` with the
        interval's mean IMU input, the mean already being at its end (:meth:`predict_mean`):
        ``P`` (and ``F``, the interval's transition) from the unscented transform around
        ``x0``, plus the interval's process noise; the transform's mean error (its
        second-order shift from the central point) is folded into the nominal state."""
        sigma = self.sigma
        x_c = self._x_start
        x_c[:] = x0  # propagated in place, then dropped: the mean is self.x
        X = self.process.propagate_factor_T(x_c, sigma.factor(P0), sigma.gamma, gyro_R, acc_R, dt_s)
        _dot(X, self._C, self._XC)
        _dot(self._XG, self._X_T_T, self.P)
        if transition:
            self._regress_transition()
        self.process.add_noise(self.P, dt_s)
        self._fold_mean(self._mean)

    def _regress_transition(self) -> None:
        """``F = D^T L^-1``, D's rows the differences of the +/- sigma points over
        ``2 gamma`` (from the product in :meth:`predict`).

        This is ``P_{k+1,k} P_k^-1`` for the symmetric sigma set (chi = +/- gamma L e_k).
        """
        # F = D^T L^-1 through the triangular inverse (dtrtri, 4 µs). Not a triangular solve:
        # OpenBLAS runs dtrtrs/dtrsm on its worker threads even at 15x15, and a hand-off to a
        # thread that is not scheduled costs milliseconds on a loaded two-core computer.
        L_inv, info = lapack.dtrtri(self.sigma.L, lower=1)
        if info != 0:
            raise NotPositiveDefinite(f"singular Cholesky factor (dtrtri {info})")
        _dot(self._D_T, L_inv, self.F)

    def _fold_mean(self, dx: np.ndarray) -> None:
        """Reset: nominal state ``[+]`` the mean error (which is then zero)."""
        x = self.x
        px, py, pz, vx, vy, vz, w, i, j, k, gx, gy, gz, ax, ay, az = x.tolist()
        e = dx.tolist()
        # q * exp(dtheta), normalised with w >= 0 (exp_small_into, mul_into, normalize_into)
        ex, ey, ez = e[6:9]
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
        x[:] = (
            px + e[0], py + e[1], pz + e[2], vx + e[3], vy + e[4], vz + e[5],
            qw / nq, qx / nq, qy / nq, qz / nq,
            gx + e[9], gy + e[10], gz + e[11], ax + e[12], ay + e[13], az + e[14],
        )  # fmt: skip
