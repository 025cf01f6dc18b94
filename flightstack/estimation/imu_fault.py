"""Whether the IMU can still be believed, and when the vehicle's state must come from the
IMU-free estimate (:mod:`.mocap_only`) instead of the UKF.

Judged only once the UKF has been healthy (a start-up is not a fault):

* **bridge** (not latched): the UKF is unhealthy (the IMU silent or with a gap, a NaN sample's
  reset, the re-convergence after it) while the IMU-free estimate is consistent: its state is
  flown until the UKF has been healthy again for ``handback_s``, as long as it stays fit
  (fresh poses: a lost MoCap leaves nothing to bridge with). A lasting silence is the
  mission's "tk3 link lost".
* **fault** (latched for the flight): positive evidence that the IMU's *values* are wrong:

  - stuck: ``stuck_samples`` IMU samples in a row identical bit for bit on all six axes (a
    working MEMS IMU's noise of several LSB per sample makes two such samples a 1e-8 event);
  - late: for ``confirm_s`` the samples that arrive are older than ``late_s`` at the tick (a
    link or board that delays them: the UKF, healthy or not, would fly an old state), while
    the IMU-free estimate is consistent;
  - disagreement: for ``confirm_s`` and at least ``disagree_poses`` poses in a row the UKF
    gates the vehicle poses while its IMU flows, and the IMU-free estimate accepts the same
    poses as consistent with the robot's dynamics. The MoCap then agrees with itself and with
    the wrench: the IMU is what disagrees (delayed, noisy, biased). (The UKF's gated flag holds
    until its next fused pose: at 30 Hz, time alone made two gated poses a fault.)

  An IMU that has lied once is not believed again: the mission answers with "imu fault".

Consistent (to start flying the IMU-free estimate) and fit (to go on) are the estimate's own
judgements (:meth:`MocapOnlyEstimator.consistent`, ``fit``). Pure: the task hands in samples,
flags and times.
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
