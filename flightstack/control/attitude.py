"""Attitude PID on SO(3), the paper's eq. (3) (pure: no I/O; Python floats per cycle).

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

from ..model.quat_floats import mat_t_mat, mat_vec
from .integral import integrate_clamped
from .params import AttitudeParams

_ZERO3 = (0.0, 0.0, 0.0)


@dataclass
class AttitudeState:
    """The law's memory: the integral of ``e_R`` (rad s, R axes, an array: others rescale it
    in place) and the last errors (float 3-tuples)."""

    int_e_R: np.ndarray = field(default_factory=lambda: np.zeros(3))
    e_R: tuple = _ZERO3  # last attitude error
    de_R: tuple = _ZERO3  # last rate error (clamped)

    def reset(self) -> None:
        self.int_e_R[:] = 0.0
        self.e_R = self.de_R = _ZERO3


class AttitudeLaw:
    """``tau_R`` from the attitude error; ``update`` integrates, ``torque`` does not."""

    def __init__(self, params: AttitudeParams):
        self.p = params
        self.state = AttitudeState()

    @property
    def p(self) -> AttitudeParams:
        return self._p

    @p.setter
    def p(self, params: AttitudeParams) -> None:
        # the gains as floats for the per-cycle arithmetic (new gains: a new params object)
        self._p = params
        self._kp = tuple(params.kp_nm_per_rad.tolist())
        self._kd = tuple(params.kd_nm_s_per_rad.tolist())
        self._ki = tuple(params.ki_nm_per_rad_s.tolist())
        self._ew_max = tuple(params.ew_max_rad_s.tolist())
        self._int_max = tuple(params.int_max_rad_s.tolist())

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
        E = mat_t_mat(R_W_R.tolist(), R_W_ref.tolist())
        w_ref, dw_ref = mat_vec(E, omega_ref.tolist()), mat_vec(E, domega_ref.tolist())
        tau = self.torque_f(E, omega_R.tolist(), w_ref, dw_ref, g2_R.tolist(), M22_R.tolist())
        return np.array(tau)

    def torque_f(self, E, omega_R, w_ref, dw_ref, g2_R, M22_R) -> tuple[float, float, float]:
        """:meth:`torque` on floats (3-tuples, 3x3 as row tuples), for the 500 Hz cycle:
        ``E = R_W_R^T R_W_ref`` (the reference attitude seen from the body), ``w_ref`` and
        ``dw_ref`` the reference rates already transported by ``E``."""
        s = self.state
        kp, kd, ki, b = self._kp, self._kd, self._ki, self._ew_max
        e = (0.5 * (E[2][1] - E[1][2]), 0.5 * (E[0][2] - E[2][0]), 0.5 * (E[1][0] - E[0][1]))
        de = (
            min(max(w_ref[0] - omega_R[0], -b[0]), b[0]),
            min(max(w_ref[1] - omega_R[1], -b[1]), b[1]),
            min(max(w_ref[2] - omega_R[2], -b[2]), b[2]),
        )
        s.e_R, s.de_R = e, de
        m = mat_vec(M22_R, dw_ref)
        i0, i1, i2 = s.int_e_R.tolist()
        return (
            g2_R[0] + m[0] + kd[0] * de[0] + kp[0] * e[0] + ki[0] * i0,
            g2_R[1] + m[1] + kd[1] * de[1] + kp[1] * e[1] + ki[1] * i1,
            g2_R[2] + m[2] + kd[2] * de[2] + kp[2] * e[2] + ki[2] * i2,
        )

    def integrate(self, dt_s: float, unwind_only: bool) -> None:
        """Advance ``int e_R`` by the last error (forward Euler: the torque of step k used the
        integral of step k); bounded per axis, and only unwinding while ``unwind_only``."""
        integrate_clamped(self.state.int_e_R, self.state.e_R, dt_s, self._int_max, unwind_only)
