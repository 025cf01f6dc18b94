"""Attitude PID on SO(3), the paper's eq. (3) (pure numpy, no I/O).

    tau_R = g2(q) + M22 domega_R^n + K_R^D de_R + K_R^P e_R + K_R^I int e_R

with ``e_R = 1/2 [R^T R^n - R^n^T R]^vee`` (body frame, ``sin(angle) * axis``) and
``de_R = omega_R^n - omega_R``. The reference rates live in the reference body frame; they are
transported into the current body frame with ``R^T R^n`` before being compared (Lee et al.'s
``R^T R_d omega_d``), which is the paper's expression at zero error and stays consistent when
the error is not small. Like the paper, the gyroscopic and Coriolis terms are neglected
(quasi-static task; :mod:`.controller` can add the nominal ones as feed-forward).

The law works on rotation matrices; the attitude quaternions are converted by a map that is
quadratic in ``q``, so ``q`` and ``-q`` give the same torque (no unwinding).

Anti-windup: the integral is bounded per axis, and while the allocation saturates it may only
shrink (conditional integration).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flightstack.control.params import AttitudeParams

from .integral import integrate_clamped
from .small import clamp


@dataclass
class AttitudeState:
    """The law's memory: the integral of ``e_R`` (rad s, R axes) and the last errors."""

    int_e_R: np.ndarray = field(default_factory=lambda: np.zeros(3))
    e_R: np.ndarray = field(default_factory=lambda: np.zeros(3))  # last attitude error
    de_R: np.ndarray = field(default_factory=lambda: np.zeros(3))  # last rate error (clamped)

    def reset(self) -> None:
        self.int_e_R[:] = 0.0
        self.e_R[:] = 0.0
        self.de_R[:] = 0.0


class AttitudeLaw:
    """``tau_R`` from the attitude error; ``update`` integrates, ``torque`` does not."""

    def __init__(self, params: AttitudeParams):
        self.p = params
        self.state = AttitudeState()

    def torque(
        self,
        R_W_R: np.ndarray,
        omega_R: np.ndarray,
        R_W_ref: np.ndarray,
        omega_ref: np.ndarray,
        domega_ref: np.ndarray,
        g2_R: np.ndarray,
        M22_R: np.ndarray,
    ) -> np.ndarray:
        """The torque (N m, in R) with the current integral; stores the errors in ``state``.

        ``omega_ref``/``domega_ref`` are in the reference body frame (as in the ``ref``
        topic); ``g2_R`` and ``M22_R`` come from the model at the current arm configuration.
        """
        p, s = self.p, self.state
        E = R_W_R.T @ R_W_ref  # R_R_ref: reference attitude seen from the body
        e = s.e_R
        e[0] = 0.5 * (E[2, 1] - E[1, 2])
        e[1] = 0.5 * (E[0, 2] - E[2, 0])
        e[2] = 0.5 * (E[1, 0] - E[0, 1])
        de = clamp(E @ omega_ref - omega_R, p.ew_max_rad_s)
        s.de_R = de
        return (
            g2_R
            + M22_R @ (E @ domega_ref)
            + p.kd_nm_s_per_rad * de
            + p.kp_nm_per_rad * e
            + p.ki_nm_per_rad_s * s.int_e_R
        )

    def integrate(self, dt_s: float, unwind_only: bool) -> None:
        """Advance ``int e_R`` by the last error (forward Euler: the torque of step k used the
        integral of step k); bounded per axis, and only unwinding while ``unwind_only``."""
        integrate_clamped(
            self.state.int_e_R, self.state.e_R, dt_s, self.p.int_max_rad_s, unwind_only
        )
