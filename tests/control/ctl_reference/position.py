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

**The disturbance observer** (not in the paper; ``observer_rad_s`` = 0 turns it off): a
first-order observer of the external force on the vehicle from its momentum (``m v_R``) and
the force the allocation achieved, ``d = L (m v_R - z)``, ``z' = f_R,W - m g + d`` (the
estimate follows the true force through ``L / (s + L)``). What is fed forward
(:meth:`PositionLaw._observer_feedforward`):

- in free flight, weighted by ``airborne`` (0 on the ground, whose reaction is an external
  force too): the whole estimate, bounded by ``observer_limit_n``; it acts on the airframe;
- in contact: what was cancelled when the contact began stays cancelled (the estimate
  low-passed over 1 s, not one noisy sample); the share
  ``observer_fraction`` (a) of the change along ``z_I`` since then (ramped in with the push,
  bounded); a Coulomb feed-forward ``mu |dn|`` along the planned sliding (the vehicle's
  nominal velocity projected on the surface); the share ``observer_tangent_fraction`` of the
  change along the surface less that expected friction (the gusts there). The normal and
  friction parts act at the tip: :class:`~.controller.VehicleController` cancels their
  moment too (friction at 0.6 m from O_R is a yaw torque).

What ``wind_6mps`` taught (issue 10; config/stack.yaml has the figures):

- along the normal the displaced PID does not see a disturbance in contact: the tip rests on
  the surface, so a gust moves the vehicle (through the arm and the holder spring) but not
  ``e_E``; the contact force takes the whole gust, and the normal integral is stopped by the
  dead zone. With a = 1 the holder is regulated at the planned depth instead, and
  ``contact_kp_extra_n_per_m`` stiffens the normal in contact;
- on the convex pipe the surface's reaction turns with the contact point: a push ``F`` on a
  radius ``r`` is a negative stiffness ``F / r`` around the pipe, against ``K_P`` there;
  above ``K_P r`` the tip slides around the pipe;
- cancelling the whole change along the surface closes a loop through the arm's soft
  in-plane direction (the planner's check diverges): only a share, less the friction;
- in free flight the gusts moved the tip by centimetres, so the approach touched early and
  off its planned point: hence the free-flight part.

The elastic-joint condition concerns the feedback on the tip (``K_P``, and in contact the
extra normal gain, which the planner's check proves); the observer closes on the vehicle's
own velocity (collocated), below the arm's modes.

``sigma`` integrates with the dead zone of :mod:`.integral` in the interaction frame. Errors
are clamped per axis before the gains (as LAAS's nhfc does), the integral is bounded per axis,
and while the allocation saturates it may only unwind. Gains act on the axes of W; the result
is expressed in the body frame with the *measured* attitude, as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flightstack.control.params import PositionParams

from .integral import dead_zone_rate, integrate_clamped
from .small import clamp

_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
_V_EPS2 = 0.002**2  # (m/s)^2: friction regularised below 2 mm/s of planned sliding
# The estimate held from the contact's start is the estimate low-passed over ~1 s, not one
# sample: with noisy MoCap (mocap_noisy) the observer's estimate has ~0.2 N of noise, and one
# sample held for the whole scan offsets the regulated depth by 0.2 N / K_n ~ 4 mm.
_HOLD_TAU_S = 1.0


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
        self.obs_z = None  # observer's momentum integral (m v, W); None: start afresh
        self.obs_d_W = np.zeros(3)  # external force estimate (N, W)
        self.obs_d_lp_W = np.zeros(3)  # ... low-passed over _HOLD_TAU_S
        self.obs_d0_W = np.zeros(3)  # ... the low-passed one at the first cycle in contact
        self.obs_ff_W = _ZERO3  # last feed-forward (N, W), subtracted from f_W
        self.obs_ff_tip_W = _ZERO3  # ... the part of it that acts at the tip (contact)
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
        airborne: float = 0.0,
    ) -> np.ndarray:
        """The body force (N, in R) with the current integral; stores the errors.

        ``v_W_E_des``/``v_W_E`` are needed only by the end-effector variant; ``z_W_I`` (the
        surface normal, into it) only in contact, for the push. ``airborne`` (0..1) weighs the
        observer's free-flight feed-forward: 0 on the ground, where the ground's reaction is
        an external force too.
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
        if z_W_I is not None and p.contact_kp_extra_n_per_m > 0.0:
            # in contact, a stiffer normal: the tip rests on the surface, the holder spring
            # and the arm are in series with the loop (the planner's check proves it)
            f_W = f_W + (p.contact_kp_extra_n_per_m * float(e @ z_W_I)) * z_W_I
        self.obs_ff_W = self.obs_ff_tip_W = _ZERO3
        if z_W_I is not None and (p.contact_force_n > 0.0 or p.observer_rad_s > 0.0):
            x = min(1.0, self.contact_s / p.contact_force_ramp_s)
            ramp = x * x * (3.0 - 2.0 * x)  # smoothstep: no jerk step for the elastic arm
            if p.contact_force_n > 0.0:
                f_W = f_W + (ramp * p.contact_force_n) * z_W_I
            if p.observer_rad_s > 0.0:
                self.obs_ff_W = self._contact_feedforward(z_W_I, ramp, v_W_R_ref, airborne)
                f_W = f_W - self.obs_ff_W
        elif airborne > 0.0 and p.observer_rad_s > 0.0:
            # free flight: the whole external force (wind, gusts, model errors) is cancelled,
            # bounded; it acts on the airframe, not at the tip
            d = self.obs_d_W
            n = math.sqrt(float(d @ d))
            lim = p.observer_limit_n
            self.obs_ff_W = (airborne * (min(1.0, lim / n) if n > 0.0 else 0.0)) * d
            f_W = f_W - self.obs_ff_W
        return R_W_R.T @ f_W

    def _contact_feedforward(
        self, z_W_I: np.ndarray, ramp: float, v_W_R_ref: np.ndarray, airborne: float
    ) -> np.ndarray:
        """The observer's feed-forward in contact (N, W; see the module); keeps the part that
        acts at the tip in ``obs_ff_tip_W``."""
        p = self.p
        if self.contact_s == 0.0:
            self.obs_d0_W = self.obs_d_lp_W.copy()
        # the change along the normal: the surface's reaction and the gusts
        dn = ramp * float((self.obs_d_W - self.obs_d0_W) @ z_W_I)
        lim = p.observer_limit_n
        ff = min(max(p.observer_fraction * dn, -lim), lim) * z_W_I
        friction = _ZERO3
        if p.friction_coeff > 0.0 and dn < 0.0:
            # Coulomb friction against the planned sliding (regularised as the plant's)
            v_t = v_W_R_ref - float(v_W_R_ref @ z_W_I) * z_W_I
            friction = (p.friction_coeff * dn / math.sqrt(float(v_t @ v_t) + _V_EPS2)) * v_t
            ff = ff + friction
        self.obs_ff_tip_W = ff  # acts at the tip: its moment is cancelled too
        if airborne > 0.0:
            # what was cancelled in free flight when the contact began stays cancelled, and
            # a share of the change along the surface less the friction expected there
            ff = ff + airborne * self.obs_d0_W
            if p.observer_tangent_fraction > 0.0:
                dd = self.obs_d_W - self.obs_d0_W
                dd = dd - float(dd @ z_W_I) * z_W_I - friction
                ff = ff + (airborne * ramp * p.observer_tangent_fraction) * dd
        return ff

    def observe(self, dt_s: float, v_W_R: np.ndarray, f_W_applied: np.ndarray) -> None:
        """Advance the external-force observer (see the module) with the measured velocity
        and the force (N, W, gravity excluded) this cycle's allocation achieved."""
        mv = self.m11_kg * v_W_R
        if self.obs_z is None:
            self.obs_z = mv.copy()
            self.obs_d_lp_W = np.zeros(3)
        d = self.p.observer_rad_s * (mv - self.obs_z)
        self.obs_d_W = d
        self.obs_d_lp_W = self.obs_d_lp_W + (min(1.0, dt_s / _HOLD_TAU_S)) * (d - self.obs_d_lp_W)
        self.obs_z = self.obs_z + dt_s * (f_W_applied - self.g1_W + d)

    def integrate(
        self, dt_s: float, R_W_I: np.ndarray, in_contact: bool, unwind_only: bool
    ) -> None:
        """Advance ``sigma`` with the dead zone of the interaction frame (see .integral), and
        the time in contact of the push's ramp."""
        self.contact_s = self.contact_s + dt_s if in_contact else 0.0
        p = self.p
        rate = dead_zone_rate(
            self.state.e_E_W, R_W_I, in_contact, p.epsilon_i_m, p.epsilon_i_below_m
        )
        integrate_clamped(self.state.sigma_W, rate, dt_s, p.sigma_max_m_s, unwind_only)
