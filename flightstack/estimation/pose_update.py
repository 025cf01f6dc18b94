"""Unscented update by a MoCap pose of the vehicle, with a Mahalanobis gate.

The measurement is the pose of the MoCap body (origin ``o_R`` in R, axes those of R):
``p_M = p + R(q) o_R``, ``q_M = q``. It is expressed in a chart around the prediction of the
central sigma point: position relative to ``p_hat + R(q_hat) o_R``, attitude as the rotation
vector ``log(q_hat^-1 * q_M)`` (so the attitude part of every sigma point's prediction is
exactly its own ``dtheta``). Predicted mean and innovation covariance are filterpy's
``unscented_transform`` (the same sums, computed without its diagonal weight matrix); with
``o_R = 0`` the model is linear in the error state and the update is the Kalman update
exactly.

The function computes the correction without applying it: the caller applies it to the
current state, or to a past one and carries it to now (:mod:`.vehicle`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from ..model.quat_batch import (
    QuatBatch,
    conj_mul_into,
    exp_small_into,
    log_into,
    mul_into,
    normalize_into,
    rot_into,
)
from ..model.so3 import hat
from . import layout as L
from .sigma import SigmaPoints


@dataclass
class PoseCorrection:
    """The outcome of one pose update, before it is applied."""

    d2: float  # Mahalanobis^2 of the innovation
    accepted: bool  # d2 within the gate
    dx: np.ndarray  # (15,) error-state correction K y = B w
    B: np.ndarray  # (15, 6) square root of the covariance reduction: K S K^T = B B^T
    w: np.ndarray  # (6,) whitened innovation C^-1 y (S = C C^T); d2 = |w|^2
    innovation: np.ndarray  # (6,) y: [position m, rotation vector rad]
    S_diag: np.ndarray | None = None  # (6,) predicted innovation variances


class PoseUpdater:
    def __init__(self, sigma: SigmaPoints, offset_R_m: np.ndarray, R_meas: np.ndarray):
        self.sigma = sigma
        self.o_R = np.array(offset_R_m, dtype=float)
        self._lever = bool(np.any(self.o_R))
        self.R_nominal = np.array(R_meas, dtype=float)  # (6, 6) noise of [position, rotation]
        self.R_meas = self.R_nominal.copy()  # the one in use (see set_noise_scale)
        m = sigma.n_sigma
        self._qb = QuatBatch(m)
        self._q = np.empty((m, 4))
        self._rot = np.empty((m, 3, 3))
        self._Z = np.empty((m, 6))
        self._R_W_R = np.empty((3, 3))
        self._dq = np.empty(4)
        self._z = np.empty(6)

    def set_noise_scale(self, scale_p: float, scale_a: float) -> None:
        """Use ``scale_p`` / ``scale_a`` times the nominal position / attitude variances."""
        self.R_meas[:3, :3] = scale_p * self.R_nominal[:3, :3]
        self.R_meas[3:, 3:] = scale_a * self.R_nominal[3:, 3:]

    def correction(
        self, x: np.ndarray, P: np.ndarray, p_W_M: np.ndarray, q_W_M: np.ndarray, gate_chi2: float
    ) -> PoseCorrection:
        """Correction of the prior ``(x, P)`` by a measured pose (position, quaternion)."""
        chi = self.sigma.generate(P)
        Z = self._Z
        Z[:, 0:3] = chi[:, L.E_P]
        Z[:, 3:6] = chi[:, L.E_TH]
        R_W_R = rot_into(x[L.X_Q], self._R_W_R)
        if self._lever:
            # lever arm: R(q_hat) (R(exp(dtheta)) - I) o_R
            self._qb.rot(self._qb.exp(chi[:, L.E_TH], self._q), self._rot)
            lever = self._rot @ self.o_R - self.o_R
            Z[:, 0:3] += lever @ R_W_R.T
        # filterpy's unscented_transform, without its (m, m) diagonal weight matrix
        Wc = self.sigma.Wc
        z_bar = self.sigma.Wm @ Z
        Y = Z - z_bar
        YW = Y * Wc[:, None]
        S = Y.T @ YW + self.R_meas
        P_xz = chi.T @ YW
        z = self._z
        z[0:3] = p_W_M - (x[L.X_P] + R_W_R @ self.o_R)
        log_into(conj_mul_into(x[L.X_Q], q_W_M, self._dq), z[3:6])
        y = z - z_bar
        finite = all(map(math.isfinite, y.tolist()))
        # Square-root form through the Cholesky factor of S (dpotrf, dtrtri: no LAPACK
        # solve, which OpenBLAS hands to worker threads): with B = P_xz C^-T, w = C^-1 y,
        # K y = B w and K S K^T = B B^T, a rank-6 reduction that is cheap to carry (late_fusion).
        C, info = lapack.dpotrf(S, lower=1, clean=1)
        if info == 0:
            C_inv, info = lapack.dtrtri(C, lower=1)
        if info != 0 or not finite:
            return PoseCorrection(np.inf, False, np.zeros(15), np.zeros((15, 6)), np.zeros(6), y)
        w = C_inv @ y
        B = P_xz @ C_inv.T
        d2 = float(w @ w)
        return PoseCorrection(d2, d2 <= gate_chi2, B @ w, B, w, y, np.diagonal(S).copy())


def apply_correction(x: np.ndarray, P: np.ndarray, dx: np.ndarray, B: np.ndarray) -> None:
    """``x [+]= dx``, ``P -= B B^T``, then the reset of the attitude chart, in place.

    Moving the chart's centre by ``dtheta`` maps the remaining attitude error by
    ``G = I - hat(dtheta) / 2`` (first order of BCH), so ``P <- G P G^T``.
    """
    P -= B @ B.T
    dth = dx[L.E_TH]
    G = np.eye(L.N_ERROR)
    G[6:9, 6:9] -= 0.5 * hat(dth)
    P[:] = G @ P @ G.T
    P[:] = 0.5 * (P + P.T)
    x[L.X_P] += dx[L.E_P]
    x[L.X_V] += dx[L.E_V]
    x[L.X_BG] += dx[L.E_BG]
    x[L.X_BA] += dx[L.E_BA]
    q = x[L.X_Q]
    mul_into(q, exp_small_into(dth, np.empty(4)), q)
    normalize_into(q)
