"""Whether the IMU can still be believed, and when the vehicle's state must come from the
IMU-free estimate (:mod:`.mocap_only`) instead of the UKF.

Judged once the UKF has been healthy: a **bridge** (not latched) while the UKF is unhealthy
and the IMU-free estimate consistent, until the UKF has been healthy ``handback_s``; a
**fault** (latched for the flight) on positive evidence that the IMU's values are wrong:
stuck, late, or disagreeing with poses the IMU-free estimate accepts. Pure: the task hands in
samples, flags and times. The rules in full: docs/estimation.md.
"""

from __future__ import annotations

import math

from ..config.estimation import MocapOnlyConfig
from .health import Flag

_MOCAP_REJECTED = int(Flag.MOCAP_REJECTED)
_IMU_ABSENT = int(Flag.IMU_STALE | Flag.IMU_GAP)

STUCK = "imu stuck"
LATE = "imu late"
DISAGREES = "imu disagrees with mocap"


class ImuFaultJudge:
    def __init__(self, cfg: MocapOnlyConfig):
        self.cfg = cfg
        self.fault = ""  # the latched verdict ("" while the IMU is believed)
        self.t_fault_s = math.nan
        self._last: tuple | None = None
        self._same = 0
        self._armed = False
        self._since_s: float | None = None
        self.bridging = False  # flying the IMU-free estimate while the UKF recovers
        self._healthy_since_s: float | None = None
        self._t_newest_s = -math.inf  # the newest IMU sample's time
        self._sampled = False  # a sample arrived since the last update

    def sample(self, t_sample_s: float, gyro, acc) -> None:
        """One IMU sample as the board sent it (3-vectors, compared exactly) and its time."""
        s = (*gyro.tolist(), *acc.tolist()) if hasattr(gyro, "tolist") else (*gyro, *acc)
        if s == self._last:
            self._same += 1
        else:
            self._same, self._last = 0, s
        self._t_newest_s = max(self._t_newest_s, t_sample_s)
        self._sampled = True

    def update(
        self,
        t_s: float,
        ukf_healthy: bool,
        ukf_flags: int,
        alt_consistent: bool,
        alt_fit: bool,
        ukf_gated_in_row: int = 0,
    ) -> bool:
        """True when this tick's state must be the IMU-free estimate's. ``ukf_gated_in_row``:
        the vehicle poses the UKF has gated since its last fused one."""
        sampled, self._sampled = self._sampled, False
        if self.fault:
            return True
        if ukf_healthy:
            self._armed = True
        if not self._armed:
            return False
        cfg = self.cfg
        if self._same + 1 >= cfg.stuck_samples:
            self._latch(t_s, STUCK)
            return True
        # samples that arrive, but late: the UKF would fly an old state, healthy or not
        late = sampled and t_s - self._t_newest_s > cfg.late_s
        rejecting = ukf_flags & _MOCAP_REJECTED and not ukf_flags & _IMU_ABSENT
        if (late or rejecting) and alt_consistent:  # (and something better to fly on)
            if self._since_s is None:
                self._since_s = t_s
            if t_s - self._since_s >= cfg.confirm_s and (
                late or ukf_gated_in_row >= cfg.disagree_poses
            ):
                self._latch(t_s, LATE if late else DISAGREES)
                return True
        else:
            self._since_s = None
        if not ukf_healthy:
            self._healthy_since_s = None
        elif self._healthy_since_s is None:
            self._healthy_since_s = t_s
        if ukf_healthy and not (self.bridging and t_s - self._healthy_since_s < cfg.handback_s):
            self.bridging = False  # (healthy for handback_s: a recovery that holds)
            return False
        if self.bridging:
            self.bridging = alt_fit
        else:
            self.bridging = alt_consistent and alt_fit and not ukf_healthy
        return self.bridging

    def _latch(self, t_s: float, why: str) -> None:
        self.fault, self.t_fault_s = why, t_s
