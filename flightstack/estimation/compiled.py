"""The compiled kernels (:mod:`.kernels`) bound to one estimator's arrays: its filter's
state buffer, its history's buffer, and the kernels' own constant model and work arrays.

:class:`KernelSteps` replaces, in :class:`.vehicle.VehicleEstimator` with
``estimation.kernel: compiled``, the numpy prediction (``ErrorStateUkf.predict`` or the
interval covariance's step, then the guards and the history push), the pose correction
(``PoseUpdater.correction``) and the linear carry (``late_fusion.carry_linear``) by one
kernel call each; everything else (guards, gating, noise adaptation, resets) stays the
estimator's. One call per IMU sample, two per fused pose.
"""

from __future__ import annotations

import numpy as np

from . import kernels as K
from .history import History
from .pose_update import PoseCorrection, PoseUpdater
from .sigma import NotPositiveDefinite
from .ukf import ErrorStateUkf


class KernelSteps:
    def __init__(self, ukf: ErrorStateUkf, history: History, updater: PoseUpdater):
        K.warm_up()
        sigma, process = ukf.sigma, ukf.process
        self.model = K.make_model(sigma.Wm, sigma.Wc, sigma.gamma, process._Q1, process._Q2,
                                  process._Q3, updater.o_R)  # fmt: skip
        self._st = ukf.buf
        self._hist = history.buf
        self._history = history
        self._R_meas = updater.R_meas  # updated in place by set_noise_scale
        self.iv = np.zeros(K.INTERVAL_SIZE)
        self.work = np.zeros(K.WORK_SIZE)
        self.out = np.zeros(K.OUT_SIZE)
        o = self.out
        self._dx = o[K.O_DX : K.O_DX + K.N]
        self._B = o[K.O_B : K.O_B + 6 * K.N].reshape(K.N, 6)
        self._w = o[K.O_W : K.O_W + 6]
        self._y = o[K.O_Y : K.O_Y + 6]
        self._S_diag = o[K.O_SD : K.O_SD + 6]
        self._predict = K.predict
        K.start_interval(self._st, self.iv)

    def predict(self, t_s: float, dt: float, u_gyro, u_acc, every: int, transition: bool) -> int:
        """One IMU step into the filter and the next history entry (committed if OK);
        returns the kernel's status (:data:`.kernels.OK`, ...)."""
        h = self._history
        g0, g1, g2 = u_gyro
        a0, a1, a2 = u_acc
        status = self._predict(self.model, self._st, self.iv, self._hist, self.work,
                               h.next_slot(), t_s, g0, g1, g2, a0, a1, a2, dt, every,
                               transition)  # fmt: skip
        if status == K.OK:
            h.commit(t_s)
        return status

    def start_interval(self) -> None:
        K.start_interval(self._st, self.iv)

    def correction(self, slot: int, p: list[float], q: list[float], gate_chi2: float):
        """:meth:`.pose_update.PoseUpdater.correction` of history entry ``slot`` by the pose
        ``p`` (3) and unit quaternion ``q`` (4), plain floats. The arrays of the result are
        views of this object's output buffer: valid until the next correction."""
        status = K.pose_correction(self.model, self._hist, slot, self._R_meas, p[0], p[1],
                                   p[2], q[0], q[1], q[2], q[3], self.work, self.out)  # fmt: skip
        if status == K.NOT_POSITIVE_DEFINITE:
            raise NotPositiveDefinite("covariance is not positive definite (pose update)")
        if status != K.OK:
            z15 = np.zeros(K.N)
            return PoseCorrection(np.inf, False, z15, np.zeros((K.N, 6)), np.zeros(6),
                                  self._y.copy())  # fmt: skip
        d2 = float(self.out[K.O_D2])
        return PoseCorrection(d2, d2 <= gate_chi2, self._dx, self._B, self._w, self._y,
                              self._S_diag)  # fmt: skip

    def carry(self, s: int) -> None:
        """Carry the last correction from entry ``s`` to the head, then the filter's state
        from the head entry and a new covariance interval."""
        K.carry_linear(self._st, self.iv, self._hist, s, self._history.head, self.out,
                       self.work)  # fmt: skip
