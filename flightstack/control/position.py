"""Displaced position PID, the paper's eq. (4) (pure numpy, no I/O).

    f_R = R_W_R^T (g1 + M11 dv_R^n + K_P^D de + K_P^P e_E + K_P^I sigma(e_E))

``e_E = p_E^d - p_E`` is the end-effector position error (W). The derivative term is where the
two variants differ:

- ``"vehicle"`` (the paper's displaced PD): ``de = v_R^n - v_R``, the vehicle velocity error.
  For a 1-DoF elastic joint this mixed feedback (link position, motor velocity) is stable for
  any ``K_D > 0`` if ``K_P`` is below the joint stiffness (see :mod:`.elastic`);
- ``"end_effector"``: ``de = v_E^d - v_E``, full end-effector feedback, unstable on an elastic
  arm whatever the gains. It exists only for the comparison of the technical report.

**The push** (not in the paper): in contact, ``contact_force_n`` along ``z_I`` is added,
ramped in (smoothstep) over ``contact_force_ramp_s`` from the first cycle in contact. The P
term on the 1 cm planned depth alone pushes ``K_P^P x 1 cm`` (0.08 N with the shipped gains):
below the probe holder's 0.5 N preload, the spring never works, and a wind gust of a newton
lifts the probe off.
With ~1.5 N the spring is compressed by a third of its stroke, which is the compliance left
for disturbances (the displaced-PD stability argument is unchanged: a constant force).

``sigma`` integrates with the dead zone of :mod:`.integral` in the interaction frame. Errors
are clamped per axis before the gains (as LAAS's nhfc does), the integral is bounded per axis,
and while the allocation saturates it may only unwind. Gains act on the axes of W; the result
is expressed in the body frame with the *measured* attitude, as in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .integral import dead_zone_rate, integrate_clamped
from .params import PositionParams
from .small import clamp


@dataclass
class PositionState:
    """The law's memory: ``sigma`` (m s, W axes) and the last errors (for logs and tests)."""

    sigma_W: np.ndarray = field(default_factory=lambda: np.zeros(3))
    e_E_W: np.ndarray = field(default_factory=lambda: np.zeros(3))  # last clamped e_E
    de_W: np.ndarray = field(default_factory=lambda: np.zeros(3))  # last clamped velocity error

    def reset(self) -> None:
        self.sigma_W[:] = 0.0
        self.e_E_W[:] = 0.0
        self.de_W[:] = 0.0


class PositionLaw:
    """``f_R`` from the end-effector error; ``force`` then ``integrate`` each cycle."""

    def __init__(self, params: PositionParams, mass_kg: float, g1_W: np.ndarray):
        self.p = params
        self.m11_kg = float(mass_kg)  # M11 = m I for v_R in W (model.dynamics)
        self.g1_W = np.array(g1_W, dtype=float)  # gravity compensation, q-independent
        self.state = PositionState()
        self.contact_s = 0.0  # time in contact, for the push's ramp
        self.use_ee_derivative = False
        self.select_derivative(params.derivative)

    def select_derivative(self, derivative: str) -> None:
        """``"vehicle"`` (the paper's displaced PD) or ``"end_effector"`` (the comparison
        variant); switching keeps the integral, so a comparison can start from one state."""
        if derivative not in ("vehicle", "end_effector"):
            raise ValueError(f"derivative must be 'vehicle' or 'end_effector', got {derivative!r}")
        self.use_ee_derivative = derivative == "end_effector"

    def force(
        self,
        R_W_R: np.ndarray,
        p_W_E_des: np.ndarray,
        p_W_E: np.ndarray,
        v_W_R_ref: np.ndarray,
        v_W_R: np.ndarray,
        a_W_R_ref: np.ndarray,
        v_W_E_des: np.ndarray | None = None,
        v_W_E: np.ndarray | None = None,
        z_W_I: np.ndarray | None = None,
    ) -> np.ndarray:
        """The body force (N, in R) with the current integral; stores the errors.

        ``v_W_E_des``/``v_W_E`` are needed only by the end-effector variant; ``z_W_I`` (the
        surface normal, into it) only in contact, for the push.
        """
        p, s = self.p, self.state
        e = clamp(p_W_E_des - p_W_E, p.e_max_m)
        if self.use_ee_derivative:
            de = v_W_E_des - v_W_E
        else:
            de = v_W_R_ref - v_W_R
        de = clamp(de, p.ev_max_m_s)
        s.e_E_W, s.de_W = e, de
        f_W = (
            self.g1_W
            + self.m11_kg * a_W_R_ref
            + p.kd_n_s_per_m * de
            + p.kp_n_per_m * e
            + p.ki_n_per_m_s * s.sigma_W
        )
        if z_W_I is not None and p.contact_force_n > 0.0:
            x = min(1.0, self.contact_s / p.contact_force_ramp_s)
            ramp = x * x * (3.0 - 2.0 * x)  # smoothstep: no jerk step for the elastic arm
            f_W = f_W + (ramp * p.contact_force_n) * z_W_I
        return R_W_R.T @ f_W

    def integrate(
        self, dt_s: float, R_W_I: np.ndarray, in_contact: bool, unwind_only: bool
    ) -> None:
        """Advance ``sigma`` with the dead zone of the interaction frame (see .integral), and
        the time in contact of the push's ramp."""
        self.contact_s = self.contact_s + dt_s if in_contact else 0.0
        rate = dead_zone_rate(self.state.e_E_W, R_W_I, in_contact, self.p.epsilon_i_m)
        integrate_clamped(self.state.sigma_W, rate, dt_s, self.p.sigma_max_m_s, unwind_only)
