"""Is the end-effector's MoCap body telling the truth? Judged against itself, the vehicle's
body and the arm's kinematics.

A MoCap system that reports a body tracked can still report noise (a marker set confused
with a reflection, a body with too few markers left): the ``ee`` body is the only measurement
of the arm's elastic deflection, and a tip estimate that follows its noise moves the vehicle
(in the fault matrix, the contact went and the propellers came within 4.5 cm of the pipe).
:class:`EeMocapJudge` looks at each frame's ``ee`` pose with two tests:

- **Noise level**: the body cannot move between two frames faster than a probe tip does. Its
  step from the previous frame is implausible beyond ``speed_max_m_s * dt + step_noise_m`` in
  position, or ``rate_max_rad_s * dt + step_noise_rad`` in rotation (``dt`` the capture
  interval; a gap longer than ``max_gap_s`` leaves nothing to compare with).
- **Consistency**: the tip seen in the vehicle's frame, ``y = R_W_R^T (p_W_E - p_W_R) -
  p_R_E(q_arm)``, is the arm's elastic deflection plus the nominal model's error (a few cm,
  slowly changing); beyond ``offset_max_m`` the two bodies and the arm do not describe one
  robot. Judged only when it can blame the ``ee`` body: the vehicle's body tracked and itself
  plausible by the noise-level test (else the estimator judges that body), and the joints
  measured (``q_arm`` extrapolated to the capture time with the joint rates, at most
  ``arm_max_age_s``; without them the arm link's own failsafe acts).

A frame failing either test is implausible. The body is judged **inconsistent** when at least
half of its last ``window`` frames are, and consistent again when none of them is. Noise as
large as the degraded-MoCap scenario's (1 cm, 2 deg per pose) fails a test in fewer than one
frame in 10^4; noise of 0.3 m per pose fails one in nearly every frame.

Pure: poses, joint angles and times in, a verdict out. No clock, no I/O.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..model.arm import ee_pose_R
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
    p_W: np.ndarray  # (3,)
    q_W: np.ndarray  # (4,) [w, x, y, z]


def _rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = (float(c) for c in q / np.linalg.norm(q))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _angle(q0: np.ndarray, q1: np.ndarray) -> float:
    """The rotation angle between two orientations (rad, in [0, pi])."""
    d = abs(float(np.dot(q0, q1))) / float(np.linalg.norm(q0) * np.linalg.norm(q1))
    return 2.0 * math.acos(min(1.0, d))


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
        step = float(np.linalg.norm(pose.p_W - last.p_W))
        turn = _angle(pose.q_W, last.q_W)
        return (
            step <= lim.speed_max_m_s * dt + lim.step_noise_m
            and turn <= lim.rate_max_rad_s * dt + lim.step_noise_rad
        )


class EeMocapJudge:
    """The verdict on the ``ee`` body, frame by frame (see the module)."""

    def __init__(self, model: RobotModel, limits: EeJudgeLimits):
        if limits.window < 1:
            raise ValueError("EeMocapJudge: window must be >= 1")
        self.model = model
        self.lim = limits
        self.ee_steps = StepTest(limits)
        self.vehicle_steps = StepTest(limits)
        self._vehicle: tuple[BodyPose, bool] | None = None  # its last pose, plausible
        self._arm: tuple[float, np.ndarray, np.ndarray] | None = None  # t, q_motor, v_motor
        self._recent: deque[bool] = deque(maxlen=limits.window)  # implausible, per ee frame
        self.inconsistent = False
        self.implausible = 0  # ee frames that failed a test
        self.last_offset_m = math.nan  # |y| of the last frame judged for consistency

    def arm(self, t_sample_s: float, q_motor: np.ndarray, v_motor: np.ndarray) -> None:
        """The joints as measured (motor side, an ``ok`` arm state)."""
        self._arm = (t_sample_s, np.array(q_motor, dtype=float), np.array(v_motor, dtype=float))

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
        self._recent.append(bad)
        n_bad = sum(self._recent)
        if not self.inconsistent and 2 * n_bad >= self.lim.window:
            self.inconsistent = True
        elif self.inconsistent and n_bad == 0 and len(self._recent) == self.lim.window:
            self.inconsistent = False
        return self.inconsistent

    def _offset(self, pose: BodyPose) -> float | None:
        """|y| (module doc), or None when it cannot blame the ee body."""
        veh, arm = self._vehicle, self._arm
        if veh is None or arm is None:
            return None
        vpose, vplausible = veh
        if not vplausible or vpose.t_capture_s != pose.t_capture_s:
            return None
        t_arm, q_m, v_m = arm
        h = pose.t_capture_s - t_arm
        if abs(h) > self.lim.arm_max_age_s:
            return None
        J = self.model.J_AM
        p_R_E, _ = ee_pose_R(self.model, J @ (q_m + v_m * h))
        y = _rotation(vpose.q_W).T @ (pose.p_W - vpose.p_W) - p_R_E
        return float(np.linalg.norm(y))
