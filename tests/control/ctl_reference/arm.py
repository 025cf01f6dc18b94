"""Joint-space arm law, the paper's eq. (2), on the servo (motor) side (pure numpy).

    v_M* = v_M^n + K_M^P e_M,   e_M = q_M^n - q_M

The nominal motor positions and velocities come from the nominal joint trajectory through the
belt's ``J_AM`` (``v_A = J_AM v_M``, the same linear map for positions measured from the
stretched-down configuration). The servos only see the motor side: the joint elasticity is
invisible to this loop by construction, and the end-effector error is left to the vehicle
(the displaced position law), which is the paper's split.

The nominal joints are first clamped into the joint limits (a bad reference must not drive
the arm into its stops); the feedback error is clamped per motor; the command is clamped to
the servo speed limits.
"""

from __future__ import annotations

import numpy as np

from flightstack.control.params import ArmParams

from .small import clamp


class ArmJointLaw:
    """Stateless: ``command`` maps the nominal joints and the measured motors to ``v_M*``."""

    def __init__(
        self,
        params: ArmParams,
        J_AM_inv: np.ndarray,
        q_min_rad: np.ndarray,
        q_max_rad: np.ndarray,
        v_motor_max_rad_s: np.ndarray,
    ):
        self.p = params
        self.J_AM_inv = np.array(J_AM_inv, dtype=float)
        self.q_min = np.array(q_min_rad, dtype=float)
        self.q_max = np.array(q_max_rad, dtype=float)
        self.v_max = np.array(v_motor_max_rad_s, dtype=float)

    @classmethod
    def from_model(cls, params: ArmParams, model) -> ArmJointLaw:
        return cls(
            params, model.J_AM_inv, model.q_min_rad, model.q_max_rad, model.v_motor_max_rad_s
        )

    def nominal_motor(
        self, q_arm_ref: np.ndarray, dq_arm_ref: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(q_M^n, v_M^n)`` from the nominal joints, clamped into the joint limits.

        A joint held at a limit gets zero nominal rate, so the feed-forward does not push it
        further.
        """
        q = np.minimum(np.maximum(q_arm_ref, self.q_min), self.q_max)
        held = q != q_arm_ref
        dq = np.where(held, 0.0, dq_arm_ref)
        return self.J_AM_inv @ q, self.J_AM_inv @ dq

    def command(
        self, q_arm_ref: np.ndarray, dq_arm_ref: np.ndarray, q_motor: np.ndarray
    ) -> np.ndarray:
        """Motor velocity command ``v_M*`` (rad/s), within the servo speed limits."""
        q_n, v_n = self.nominal_motor(q_arm_ref, dq_arm_ref)
        e_M = clamp(q_n - q_motor, self.p.e_max_rad)
        return clamp(v_n + self.p.kp_per_s * e_M, self.v_max)
