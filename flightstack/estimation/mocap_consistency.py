"""Is the end-effector's MoCap body telling the truth? Judged against itself, the vehicle's
body and the arm's kinematics.

:class:`EeMocapJudge` finds a frame implausible when the ``ee`` body stepped farther than a
tip can (``speed_max_m_s * dt + step_noise_m``, ``rate_max_rad_s * dt + step_noise_rad``) or
its tip in the vehicle's frame is farther than ``offset_max_m`` from the nominal kinematics;
the body is inconsistent once half of its last ``window`` frames are, consistent again when
none is. Pure, plain floats (~20 us a frame), no clock, no I/O. Why and the figures:
docs/estimation.md.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from ..model.arm_floats import ArmFloats
from ..model.quat_floats import qnormalize, quat_to_rot_rows
from ..model.robot_model import RobotModel


@dataclass(frozen=True)
class EeJudgeLimits:
    speed_max_m_s: float  # the fastest a probe tip moves
    step_noise_m: float  # what the MoCap noise adds to a step, at most
    rate_max_rad_s: float  # the fastest a probe turns
    step_noise_rad: float
    offset_max_m: float  # largest tip offset from the rigid kinematics (deflection, model)
    window: int  # frames judged together
    max_gap_s: float = 0.2  # a longer capture gap: no step to judge
    arm_max_age_s: float = 0.05  # joints older than this at the capture: no consistency test


@dataclass(slots=True)
class BodyPose:
    t_capture_s: float
    p_W: tuple[float, float, float]  # m
    q_W: tuple[float, float, float, float]  # [w, x, y, z]


def _angle(q0, q1) -> float:
    """The rotation angle between two orientations (rad, in [0, pi])."""
    d = abs(sum(a * b for a, b in zip(q0, q1, strict=True)))
    n = math.sqrt(sum(a * a for a in q0) * sum(b * b for b in q1))
    return 2.0 * math.acos(min(1.0, d / n))


class StepTest:
    """The noise-level test of one body: its step from the previous frame."""

    def __init__(self, limits: EeJudgeLimits):
        self.lim = limits
        self._last: BodyPose | None = None

    def plausible(self, pose: BodyPose) -> bool:
        last, self._last = self._last, pose
        if last is None:
            return True
        dt = pose.t_capture_s - last.t_capture_s
        if not 0.0 < dt <= self.lim.max_gap_s:
            return True  # nothing to compare with (a gap, a repeated or reordered frame)
        lim = self.lim
        step = math.dist(pose.p_W, last.p_W)
        if step > lim.speed_max_m_s * dt + lim.step_noise_m:
            return False
        return _angle(pose.q_W, last.q_W) <= lim.rate_max_rad_s * dt + lim.step_noise_rad


class _TipPosition:
    """``p_R_E(q_motor)`` of :func:`~flightstack.model.arm.ee_pose_R`, through the
    estimator's plain-float arm kinematics (tested equal to the model)."""

    def __init__(self, model: RobotModel):
        self._kin = ArmFloats(model)

    def __call__(self, q_motor) -> tuple[float, float, float]:
        kin = self._kin
        return kin.tip(kin.joints(q_motor), (0.0, 0.0))[0]


class EeMocapJudge:
    """The verdict on the ``ee`` body, frame by frame (see the module)."""

    def __init__(self, model: RobotModel, limits: EeJudgeLimits):
        if limits.window < 1:
            raise ValueError("EeMocapJudge: window must be >= 1")
        self.lim = limits
        self.tip = _TipPosition(model)
        self.ee_steps = StepTest(limits)
        self.vehicle_steps = StepTest(limits)
        self._vehicle: tuple[BodyPose, bool] | None = None  # its last pose, plausible
        self._arm: tuple[float, tuple, tuple] | None = None  # t, q_motor, v_motor
        self._recent: deque[bool] = deque(maxlen=limits.window)  # implausible, per ee frame
        self._n_bad = 0  # in _recent
        self.inconsistent = False
        self.implausible = 0  # ee frames that failed a test
        self.last_offset_m = math.nan  # |y| of the last frame judged for consistency

    def arm(self, t_sample_s: float, q_motor, v_motor) -> None:
        """The joints as measured (motor side, an ``ok`` arm state)."""
        self._arm = (t_sample_s, tuple(map(float, q_motor)), tuple(map(float, v_motor)))

    def arm_lost(self) -> None:
        """The arm state is not usable (not ok, a hardware error): no consistency test."""
        self._arm = None

    def vehicle(self, pose: BodyPose | None) -> None:
        """The vehicle's body in a frame (None: untracked)."""
        if pose is None:
            self._vehicle = None
            return
        self._vehicle = (pose, self.vehicle_steps.plausible(pose))

    def ee(self, pose: BodyPose) -> bool:
        """The ``ee`` body in a frame (after the vehicle's of the same frame): is the body
        judged inconsistent now?"""
        bad = not self.ee_steps.plausible(pose)
        if not bad:
            offset = self._offset(pose)
            if offset is not None:
                self.last_offset_m = offset
                bad = offset > self.lim.offset_max_m
        self.implausible += bad
        recent = self._recent
        if len(recent) == recent.maxlen:
            self._n_bad -= recent[0]
        recent.append(bad)
        self._n_bad += bad
        if not self.inconsistent and 2 * self._n_bad >= self.lim.window:
            self.inconsistent = True
        elif self.inconsistent and self._n_bad == 0 and len(recent) == recent.maxlen:
            self.inconsistent = False
        return self.inconsistent

    def _offset(self, pose: BodyPose) -> float | None:
        """|y| (module doc), or None when it cannot blame the ee body."""
        veh, arm_sample = self._vehicle, self._arm
        if veh is None or arm_sample is None:
            return None
        vpose, vplausible = veh
        if not vplausible or vpose.t_capture_s != pose.t_capture_s:
            return None
        t_arm, (m0, m1), (w0, w1) = arm_sample
        h = pose.t_capture_s - t_arm
        if abs(h) > self.lim.arm_max_age_s:
            return None
        tx, ty, tz = self.tip((m0 + w0 * h, m1 + w1 * h))
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = quat_to_rot_rows(qnormalize(vpose.q_W))
        ex, ey, ez = (a - b for a, b in zip(pose.p_W, vpose.p_W, strict=True))
        return math.sqrt(
            (r00 * ex + r10 * ey + r20 * ez - tx) ** 2
            + (r01 * ex + r11 * ey + r21 * ez - ty) ** 2
            + (r02 * ex + r12 * ey + r22 * ez - tz) ** 2
        )
