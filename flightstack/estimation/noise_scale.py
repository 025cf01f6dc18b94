"""Adapting the MoCap noise to what the innovations show (robust windowed statistics).

Why: the configured MoCap noise is the system's specification; a degraded MoCap (fewer
cameras, reflections: the "noisy" scenario has 1 cm / 2 deg against 0.5 mm / 0.2 deg) would
otherwise be gated out frame after frame and the filter would coast on the IMU.

How (covariance matching, Mehra 1972, made robust): the innovation covariance is
``S = H P H^T + R``. Over a window of poses, per axis, the spread of the innovations is
measured as ``(1.4826 MAD)^2`` (the median absolute deviation from their median: a Gaussian's
variance, blind to the occasional glitch); minus the median predicted prior part
``(H P H^T)_ii = S_ii - R_ii``, it estimates the actual ``R_ii``. The variance scale of the
position block and of the attitude block is the mean ratio of that estimate to the
configured variance over its three axes, clamped to ``[1, max]``: one window is enough, even
right after an initialisation when ``P`` dominates ``S``. Gated poses count too (a too small
noise is what trips the gate). Only the *spread* counts, not the mean: a lasting jump of
the MoCap frame is a constant innovation with no spread, which must stay gated (and
re-initialise the filter) rather than pass as noise. The scale never goes below 1: the
configuration is the best the MoCap can do; above ``max`` (``beyond``) the MoCap is not
measuring the body at all (a marker set reporting noise as tracked), and none of its poses is
fused until the spread comes back under it.
"""

from __future__ import annotations

import math

import numpy as np

MAD_TO_STD = 1.4826  # std of a Gaussian = 1.4826 * its median absolute deviation


class NoiseScale:
    def __init__(self, window: int, max_scale: float, R_nominal_diag: np.ndarray, every: int = 10):
        self.window = window
        self.max_scale = max_scale
        self.R_nominal = np.array(R_nominal_diag, dtype=float)  # (6,) configured variances
        self.every = min(every, max(window, 1))
        self.scale_p = 1.0  # position variance scale
        self.scale_a = 1.0  # attitude variance scale
        # the noise seen is beyond the largest scale: the MoCap is not measuring the body (it
        # reports noise as tracked); the estimator fuses none of its poses while this holds
        self.beyond = False
        n = max(window, 1)
        self._y = np.zeros((n, 6))
        self._s = np.zeros((n, 6))
        self._n = 0  # poses recorded (the ring holds the last `window`)

    @property
    def enabled(self) -> bool:
        return self.window > 0

    @property
    def adapted(self) -> bool:
        return self.scale_p > 1.0 or self.scale_a > 1.0

    def observe(self, y: np.ndarray, S_diag: np.ndarray, R_diag: np.ndarray) -> bool:
        """Record one pose's innovation ``y`` (6,), its predicted variances ``S_diag`` and the
        measurement variances ``R_diag`` they include; True when the scales were updated
        (every ``every`` poses, on the last ``window`` ones)."""
        if not self.enabled or not all(map(math.isfinite, y.tolist() + S_diag.tolist())):
            return False
        i = self._n % self.window
        self._y[i] = y
        self._s[i] = S_diag - R_diag  # the prior's part
        self._n += 1
        if self._n % self.every:
            return False
        held = min(self._n, self.window)
        Y, H = self._y[:held], self._s[:held]
        mad = _median0(np.abs(Y - _median0(Y)))
        R_est = (MAD_TO_STD * mad) ** 2 - _median0(H)
        r = (R_est / self.R_nominal).tolist()  # plain floats: numpy's mean and clip cost more
        mean_p, mean_a = (r[0] + r[1] + r[2]) / 3.0, (r[3] + r[4] + r[5]) / 3.0
        self.beyond = max(mean_p, mean_a) > self.max_scale
        self.scale_p = min(max(mean_p, 1.0), self.max_scale)
        self.scale_a = min(max(mean_a, 1.0), self.max_scale)
        return True


def _median0(a: np.ndarray) -> np.ndarray:
    """``np.median(a, axis=0)``, bit for bit, at a sixth of its cost on a (50, 6) window
    (np.median's own overhead was ~11 us a call, three calls per update in a MoCap tick)."""
    s = np.sort(a, axis=0)
    n = s.shape[0]
    k = n // 2
    return s[k].copy() if n % 2 else (s[k - 1] + s[k]) * 0.5
