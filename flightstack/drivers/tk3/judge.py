"""Plausibility of the tk3 values that pass the framer: the protocol has no checksum.

:class:`Tk3Judge` looks at every decoded IMU and motor sample before anything else sees it:
an IMU sample jumping beyond a gate on the stream's own noise, a motor speed out of range or
faster than a propeller changes is dropped; a motor status change is believed after
``status_confirm`` frames; a value implausible ``believe_after`` samples in a row (and, for
the IMU, self-consistent) is believed. Pure: samples in, verdicts out, counters of what it
dropped; no clock, no I/O. The rules and what they catch: docs/links.md, "Plausibility".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import protocol as tk3


@dataclass(frozen=True)
class JudgeLimits:
    imu_period_s: float  # the IMU stream's requested period
    motor_period_s: float  # the M stream's requested period (per motor)
    speed_max_hz: float  # the propellers' top speed (robot file)
    gyro_step_rad_s: float = 2.0  # per IMU period: 2000 rad/s^2, the gate's ceiling
    acc_step_m_s2: float = 15.0  # per IMU period, the gate's ceiling
    gyro_floor_rad_s: float = 0.05  # the gate's floor
    acc_floor_m_s2: float = 1.5
    gate_factor: float = 8.0  # gate = this times the mean accepted jump
    gate_window: int = 200  # samples averaged (exponentially) into that mean
    speed_margin: float = 1.3  # |speed| above speed_max_hz times this is not a reading
    speed_step_hz: float = 30.0  # per motor period
    status_confirm: int = 3  # consecutive frames a new motor status must be seen in
    believe_after: int = 3  # consecutive implausible samples: believed, re-anchored


@dataclass(slots=True)
class JudgeCounters:
    imu_dropped: int = 0  # IMU samples dropped as implausible
    imu_reanchored: int = 0
    speed_dropped: int = 0  # motor speeds dropped (the sample's status still judged)
    speed_reanchored: int = 0
    status_held: int = 0  # motor frames whose new status was not confirmed (yet)


class _Motor:
    __slots__ = (
        "candidate",
        "candidate_n",
        "rejected_hz",
        "seen_t_s",
        "speed_hz",
        "status",
        "strikes",
    )

    def __init__(self) -> None:
        self.speed_hz = math.nan  # last accepted
        self.seen_t_s = -math.inf  # the last frame received
        self.strikes = 0  # consecutive dropped speeds that agree with each other
        self.rejected_hz = math.nan  # the last dropped speed
        self.status: tuple[bool, bool, bool] | None = None  # (starting, spinning, emergency)
        self.candidate: tuple[bool, bool, bool] | None = None
        self.candidate_n = 0


class Tk3Judge:
    def __init__(self, limits: JudgeLimits, n_motors: int) -> None:
        self.limits = limits
        self.counters = JudgeCounters()
        self._gyro: tuple[float, float, float] | None = None  # the last accepted sample
        self._acc: tuple[float, float, float] | None = None
        self._gyro_before: tuple[float, float, float] | None = None  # the one before it
        self._acc_before: tuple[float, float, float] | None = None
        self._imu_seen_t_s = -math.inf  # the last sample received, plausible or not
        self._imu_strikes = 0  # consecutive dropped samples that agree with each other
        self._rejected: tuple | None = None  # the last dropped sample (gyro, acc)
        # mean accepted jumps, started where the gate sits at its floor
        self._gyro_jump = limits.gyro_floor_rad_s / limits.gate_factor
        self._acc_jump = limits.acc_floor_m_s2 / limits.gate_factor
        self._motors = [_Motor() for _ in range(n_motors)]

    def reset(self) -> None:
        """The link re-opened: nothing before it is a reference."""
        self.__init__(self.limits, len(self._motors))

    @property
    def dropped(self) -> int:
        c = self.counters
        return c.imu_dropped + c.speed_dropped

    # --- IMU --------------------------------------------------------------------------------

    def imu(self, s: tk3.ImuSample) -> bool:
        """True if the sample is plausible (then it becomes the reference)."""
        lim, f = self.limits, self.limits.gate_factor
        gap_s, self._imu_seen_t_s = s.t_s - self._imu_seen_t_s, s.t_s
        if self._gyro is not None:
            scale = max(1.0, gap_s / lim.imu_period_s)
            jg, ja = _jump(s.gyro_rad_s, self._gyro), _jump(s.acc_mps2, self._acc)
            gate_g = min(lim.gyro_step_rad_s, max(lim.gyro_floor_rad_s, f * self._gyro_jump))
            gate_a = min(lim.acc_step_m_s2, max(lim.acc_floor_m_s2, f * self._acc_jump))
            near_last = jg <= gate_g * scale and ja <= gate_a * scale
            # (a flip just under the gate became the reference: the next clean sample is
            # judged against the accepted one before it too)
            near_before = self._gyro_before is not None and (
                _jump(s.gyro_rad_s, self._gyro_before) <= gate_g * scale
                and _jump(s.acc_mps2, self._acc_before) <= gate_a * scale
            )
            if not (near_last or near_before):
                # a new level counts only while the dropped samples agree with each other:
                # random flips never do, a real change (an impact, a turn) does
                r = self._rejected
                agree = r is not None and (
                    _jump(s.gyro_rad_s, r[0]) <= gate_g and _jump(s.acc_mps2, r[1]) <= gate_a
                )
                self._imu_strikes = self._imu_strikes + 1 if agree else 1
                self._rejected = (s.gyro_rad_s, s.acc_mps2)
                if self._imu_strikes < lim.believe_after:
                    self.counters.imu_dropped += 1
                    return False
                self.counters.imu_reanchored += 1
            elif near_last:
                a = 1.0 / lim.gate_window
                self._gyro_jump += a * (jg / scale - self._gyro_jump)
                self._acc_jump += a * (ja / scale - self._acc_jump)
        self._imu_strikes, self._rejected = 0, None
        self._gyro_before, self._acc_before = self._gyro, self._acc
        self._gyro, self._acc = s.gyro_rad_s, s.acc_mps2
        return True

    # --- motors -----------------------------------------------------------------------------

    def motor(self, m: tk3.MotorSample) -> tk3.MotorSample:
        """The sample as believed: its speed replaced by the last plausible one when it is not,
        its status flags by the confirmed ones while a change is not confirmed."""
        st = self._motors[m.motor_id - 1]
        self._judge_status(st, m)
        self._judge_speed(st, m)
        return m

    def _judge_status(self, st: _Motor, m: tk3.MotorSample) -> None:
        seen = (m.starting, m.spinning, m.emergency)
        if st.status is None or seen == st.status:
            st.status, st.candidate, st.candidate_n = seen, None, 0
            return
        if seen == st.candidate:
            st.candidate_n += 1
        else:
            st.candidate, st.candidate_n = seen, 1
        if st.candidate_n >= self.limits.status_confirm:
            st.status, st.candidate, st.candidate_n = seen, None, 0
            return
        self.counters.status_held += 1
        m.starting, m.spinning, m.emergency = st.status

    def _judge_speed(self, st: _Motor, m: tk3.MotorSample) -> None:
        lim = self.limits
        v = m.velocity_hz
        gap_s, st.seen_t_s = m.t_s - st.seen_t_s, m.t_s
        if not m.spinning:  # the board reports 0 unless spinning: nothing to judge
            st.speed_hz, st.strikes = 0.0, 0
            m.velocity_hz = 0.0
            return
        out_of_range = not abs(v) <= lim.speed_max_hz * lim.speed_margin
        if not out_of_range and not math.isnan(st.speed_hz):
            scale = max(1.0, gap_s / lim.motor_period_s)
            too_fast = abs(v - st.speed_hz) > lim.speed_step_hz * scale
        else:
            too_fast = False
        if out_of_range or too_fast:
            agree = abs(v - st.rejected_hz) <= lim.speed_step_hz  # (False while nan)
            st.strikes = st.strikes + 1 if agree else 1
            st.rejected_hz = v
            if out_of_range or st.strikes < lim.believe_after:
                self.counters.speed_dropped += 1
                m.velocity_hz = st.speed_hz if not math.isnan(st.speed_hz) else 0.0
                return
            self.counters.speed_reanchored += 1
        st.speed_hz, st.strikes = v, 0


def _jump(a: tuple[float, float, float], b: tuple[float, float, float] | None) -> float:
    if b is None:
        return 0.0
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]), abs(a[2] - b[2]))
