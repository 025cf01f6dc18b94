"""Ring history of the filter, one entry per IMU step, for poses that arrive late.

Entry ``s`` (a step sequence number, stored at ``s % capacity``) holds the time of the IMU
sample, the posterior nominal state and covariance after that step, the step's regressed
transition ``F`` (error at s-1 to error at s) and the IMU input that drove it (step-averaged
gyro and accelerometer, dt). All arrays are preallocated, as views of one flat buffer
``buf`` (the layout of :func:`.kernels.history_views`, which the compiled kernels write
directly); :meth:`push` copies into them.
"""

from __future__ import annotations

import numpy as np

from . import layout as L
from .kernels import H_ENTRY, history_views


class History:
    def __init__(self, capacity: int):
        if capacity < 2:
            raise ValueError("history needs at least 2 entries")
        self.capacity = capacity
        self.buf = np.zeros(capacity * H_ENTRY)
        # t_s (cap,), x (cap, 16), P and F (cap, 15, 15), u (cap, 7): gyro_R, acc_R, dt_s
        self.t_s, self.x, self.P, self.F, self.u = history_views(self.buf, capacity)
        assert self.x.shape[1] == L.N_NOMINAL and self.P.shape[1] == L.N_ERROR
        self._t = [0.0] * capacity  # the same as plain floats (the search reads them)
        self.head = -1  # sequence number of the newest entry
        self.count = 0  # entries held (<= capacity)

    def clear(self) -> None:
        self.head = -1
        self.count = 0

    def push(
        self,
        t_s: float,
        x: np.ndarray,
        P: np.ndarray,
        F: np.ndarray,
        gyro_R: np.ndarray,
        acc_R: np.ndarray,
        dt_s: float,
    ) -> int:
        self.head += 1
        self.count = min(self.count + 1, self.capacity)
        i = self.head % self.capacity
        self.t_s[i] = self._t[i] = t_s
        self.x[i] = x
        self.P[i] = P
        self.F[i] = F
        self.u[i] = (*gyro_R, *acc_R, dt_s)
        return self.head

    def next_slot(self) -> int:
        """The ring index the next entry goes to (written there by a kernel, then
        :meth:`commit`)."""
        return (self.head + 1) % self.capacity

    def commit(self, t_s: float) -> None:
        """Count the entry a kernel wrote at :meth:`next_slot`, sampled at ``t_s``."""
        self.head += 1
        self.count = min(self.count + 1, self.capacity)
        self._t[self.head % self.capacity] = t_s

    @property
    def oldest(self) -> int:
        return self.head - self.count + 1

    def slot(self, s: int) -> int:
        return s % self.capacity

    def time_of(self, s: int) -> float:
        return self._t[s % self.capacity]

    def find(self, t_s: float, tolerance_s: float) -> int | None:
        """Sequence number of the entry nearest to ``t_s``, or None if ``t_s`` is older than
        the oldest entry (by more than half a step) or newer than the newest by more than
        ``tolerance_s``."""
        if self.count == 0:
            return None
        lo, hi = self.oldest, self.head
        t_lo, t_hi = self.time_of(lo), self.time_of(hi)
        if t_s >= t_hi:
            return hi if t_s - t_hi <= tolerance_s else None
        half_step = 0.5 * (t_hi - t_lo) / max(hi - lo, 1)
        if t_s < t_lo - half_step:
            return None
        # bisect on the (monotonic) sample times: first entry with time >= t_s
        while lo < hi:
            mid = (lo + hi) // 2
            if self.time_of(mid) < t_s:
                lo = mid + 1
            else:
                hi = mid
        if lo > self.oldest and t_s - self.time_of(lo - 1) < self.time_of(lo) - t_s:
            return lo - 1
        return lo

    def slots(self, s_from: int) -> np.ndarray:
        """Ring indices of the entries ``s_from .. head`` (allocates; update path only)."""
        return np.arange(s_from, self.head + 1) % self.capacity
