"""Displaced position PID, the paper's eq. (4), with the contact additions (pure: no I/O;
Python floats per cycle).

    f_R = R_W_R^T (g1 + M11 dv_R^n + K_P^D de + K_P^P e_E + K_P^I sigma(e_E))

``e_E = p_E^d - p_E`` (W); ``de`` is the vehicle velocity error (``"vehicle"``, the paper's
displaced PD) or the end-effector one (``"end_effector"``, for the comparison only). Not in the
paper, each off at zero: a constant push in contact, a disturbance observer on the vehicle's
momentum, a vehicle stiffness in contact. Errors are clamped per axis before the gains, the
integral (:mod:`.integral`) is bounded and only unwinds while the allocation saturates; the
result is in the body frame of the measured attitude. Derivations: docs/control.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model.quat_floats import mat_t_vec
from .integral import dead_zone_rate_z, integrate_clamped
from .params import PositionParams
from .small import toward3

_ZERO3 = (0.0, 0.0, 0.0)
_V_EPS2 = 0.002**2  # (m/s)^2: friction regularised below 2 mm/s of planned sliding
# The estimate held from the contact's start is the estimate low-passed over ~1 s, not one
# sample: with noisy MoCap (mocap_noisy) the observer's estimate has ~0.2 N of noise, and one
# sample held for the whole scan offsets the regulated depth by 0.2 N / K_n ~ 4 mm.
_HOLD_TAU_S = 1.0


def _vec(a) -> tuple[float, float, float]:
    return tuple(np.asarray(a, dtype=float).tolist())


@dataclass
class PositionState:
    """The law's memory: ``sigma`` (m s, W axes, an array: others rescale it in place) and the
    last errors (float 3-tuples, for logs and tests)."""

    sigma_W: np.ndarray = field(default_factory=lambda: np.zeros(3))
    e_E_W: tuple = _ZERO3  # last clamped e_E
    de_W: tuple = _ZERO3  # last clamped velocity error

    def reset(self) -> None:
        self.sigma_W[:] = 0.0
        self.e_E_W = self.de_W = _ZERO3


class PositionLaw:
    """``f_R`` from the end-effector error; ``force`` then ``integrate`` each cycle.

    The per-cycle arithmetic is on Python floats (3-tuples); the observer's vectors are kept
    as tuples and shown as arrays by the ``obs_*`` properties."""

    def __init__(self, params: PositionParams, mass_kg: float, g1_W: np.ndarray):
        self.p = params
        self.m11_kg = float(mass_kg)  # M11 = m I for v_R in W (model.dynamics)
        self.g1_W = np.array(g1_W, dtype=float)  # gravity compensation, q-independent
        self._g1 = _vec(self.g1_W)
        self.state = PositionState()
        self.contact_s = 0.0  # time in contact, for the push's ramp
        self._z = None  # observer's momentum integral (m v, W); None: start afresh
        self._d = _ZERO3  # external force estimate (N, W)
        self._d_lp = _ZERO3  # ... low-passed over _HOLD_TAU_S
        self._d0 = _ZERO3  # ... the low-passed one at the first cycle in contact
        self._ff = _ZERO3  # last feed-forward (N, W), subtracted from f_W
        self._ff_tip = _ZERO3  # ... the part of it that acts at the tip (contact)
        self._xi = _ZERO3  # in contact: integral of the vehicle velocity error (m, W)
        self._xi_lp = _ZERO3  # ... low-passed over contact_vehicle_hold_s
        self.use_ee_derivative = False
        self.select_derivative(params.derivative)

    @property
    def p(self) -> PositionParams:
        return self._p

    @p.setter
    def p(self, params: PositionParams) -> None:
        # the gains as floats for the per-cycle arithmetic (new gains: a new params object)
        self._p = params
        self._kp = _vec(params.kp_n_per_m)
        self._kd = _vec(params.kd_n_s_per_m)
        self._ki = _vec(params.ki_n_per_m_s)
        self._e_max = _vec(params.e_max_m)
        self._ev_max = _vec(params.ev_max_m_s)
        self._sigma_max = _vec(params.sigma_max_m_s)

    # the observer's vectors as arrays (W); assigning one sets the law's state
    obs_z = property(
        lambda self: None if self._z is None else np.array(self._z),
        lambda self, v: setattr(self, "_z", None if v is None else _vec(v)),
    )
    obs_d_W = property(lambda self: np.array(self._d), lambda self, v: setattr(self, "_d", _vec(v)))
    obs_d_lp_W = property(
        lambda self: np.array(self._d_lp), lambda self, v: setattr(self, "_d_lp", _vec(v))
    )
    obs_d0_W = property(
        lambda self: np.array(self._d0), lambda self, v: setattr(self, "_d0", _vec(v))
    )
    obs_ff_W = property(lambda self: np.array(self._ff))
    obs_ff_tip_W = property(lambda self: np.array(self._ff_tip))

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
        f = self.force_f(
            R_W_R.tolist(),
            p_W_E_des.tolist(),
            p_W_E.tolist(),
            v_W_R_ref.tolist(),
            v_W_R.tolist(),
            a_W_R_ref.tolist(),
            None if v_W_E_des is None else _vec(v_W_E_des),
            None if v_W_E is None else _vec(v_W_E),
            None if z_W_I is None else _vec(z_W_I),
            airborne,
        )
        return np.array(f)

    def force_f(
        self, R, p_des, p_E, v_ref, v_R, a_ref, v_E_des, v_E, z, airborne: float
    ) -> tuple[float, float, float]:
        """:meth:`force` on floats (3-sequences, ``R`` as rows), for the 500 Hz cycle."""
        p, s = self._p, self.state
        b = self._e_max
        e = (
            min(max(p_des[0] - p_E[0], -b[0]), b[0]),
            min(max(p_des[1] - p_E[1], -b[1]), b[1]),
            min(max(p_des[2] - p_E[2], -b[2]), b[2]),
        )
        a, c = (v_E_des, v_E) if self.use_ee_derivative else (v_ref, v_R)
        b = self._ev_max
        de = (
            min(max(a[0] - c[0], -b[0]), b[0]),
            min(max(a[1] - c[1], -b[1]), b[1]),
            min(max(a[2] - c[2], -b[2]), b[2]),
        )
        s.e_E_W, s.de_W = e, de
        g1, m, kd, kp, ki = self._g1, self.m11_kg, self._kd, self._kp, self._ki
        s0, s1, s2 = s.sigma_W.tolist()
        f0 = g1[0] + m * a_ref[0] + kd[0] * de[0] + kp[0] * e[0] + ki[0] * s0
        f1 = g1[1] + m * a_ref[1] + kd[1] * de[1] + kp[1] * e[1] + ki[1] * s1
        f2 = g1[2] + m * a_ref[2] + kd[2] * de[2] + kp[2] * e[2] + ki[2] * s2
        if z is not None and p.contact_kp_extra_n_per_m > 0.0:
            # in contact, a stiffer normal: the tip rests on the surface, the holder spring
            # and the arm are in series with the loop (the planner's check proves it)
            k = p.contact_kp_extra_n_per_m * (e[0] * z[0] + e[1] * z[1] + e[2] * z[2])
            f0, f1, f2 = f0 + k * z[0], f1 + k * z[1], f2 + k * z[2]
        if z is not None and p.contact_vehicle_kp_n_per_m > 0.0:
            # in contact, a stiffness on the vehicle's own excursion (collocated: no elastic
            # joint in the loop), less the offset it settles at (see the module)
            k, xi, lp = p.contact_vehicle_kp_n_per_m, self._xi, self._xi_lp
            f0 += k * (xi[0] - lp[0])
            f1 += k * (xi[1] - lp[1])
            f2 += k * (xi[2] - lp[2])
        self._ff = self._ff_tip = _ZERO3
        if z is not None and (p.contact_force_n > 0.0 or p.observer_rad_s > 0.0):
            x = min(1.0, self.contact_s / p.contact_force_ramp_s)
            ramp = x * x * (3.0 - 2.0 * x)  # smoothstep: no jerk step for the elastic arm
            if p.contact_force_n > 0.0:
                k = ramp * p.contact_force_n
                f0, f1, f2 = f0 + k * z[0], f1 + k * z[1], f2 + k * z[2]
            if p.observer_rad_s > 0.0:
                ff = self._ff = self._contact_feedforward(z, ramp, v_ref, airborne)
                f0, f1, f2 = f0 - ff[0], f1 - ff[1], f2 - ff[2]
        elif airborne > 0.0 and p.observer_rad_s > 0.0:
            # free flight: the whole external force (wind, gusts, model errors) is cancelled,
            # bounded; it acts on the airframe, not at the tip
            d0, d1, d2 = self._d
            n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            lim = p.observer_limit_n
            k = airborne * (min(1.0, lim / n) if n > 0.0 else 0.0)
            ff = self._ff = (k * d0, k * d1, k * d2)
            f0, f1, f2 = f0 - ff[0], f1 - ff[1], f2 - ff[2]
        return mat_t_vec(R, (f0, f1, f2))

    def _contact_feedforward(self, z, ramp: float, v_ref, airborne: float):
        """The observer's feed-forward in contact (N, W; see the module); keeps the part that
        acts at the tip in ``obs_ff_tip_W``."""
        p = self._p
        z0, z1, z2 = z
        if self.contact_s == 0.0:
            self._d0 = self._d_lp
        d, d0 = self._d, self._d0
        # the change along the normal: the surface's reaction and the gusts
        dd0, dd1, dd2 = d[0] - d0[0], d[1] - d0[1], d[2] - d0[2]
        dn = ramp * (dd0 * z0 + dd1 * z1 + dd2 * z2)
        lim = p.observer_limit_n
        k = min(max(p.observer_fraction * dn, -lim), lim)
        ff = (k * z0, k * z1, k * z2)
        friction = _ZERO3
        if p.friction_coeff > 0.0 and dn < 0.0:
            # Coulomb friction against the planned sliding (regularised as the plant's)
            vn = v_ref[0] * z0 + v_ref[1] * z1 + v_ref[2] * z2
            t0, t1, t2 = v_ref[0] - vn * z0, v_ref[1] - vn * z1, v_ref[2] - vn * z2
            k = p.friction_coeff * dn / math.sqrt((t0 * t0 + t1 * t1 + t2 * t2) + _V_EPS2)
            friction = (k * t0, k * t1, k * t2)
            ff = (ff[0] + friction[0], ff[1] + friction[1], ff[2] + friction[2])
        self._ff_tip = ff  # acts at the tip: its moment is cancelled too
        if airborne > 0.0:
            # what was cancelled in free flight when the contact began stays cancelled, and
            # a share of the change along the surface less the friction expected there
            ff = (ff[0] + airborne * d0[0], ff[1] + airborne * d0[1], ff[2] + airborne * d0[2])
            if p.observer_tangent_fraction > 0.0:
                n = dd0 * z0 + dd1 * z1 + dd2 * z2
                k = airborne * ramp * p.observer_tangent_fraction
                ff = (
                    ff[0] + k * (dd0 - n * z0 - friction[0]),
                    ff[1] + k * (dd1 - n * z1 - friction[1]),
                    ff[2] + k * (dd2 - n * z2 - friction[2]),
                )
        return ff

    def reset_contact_stiffness(self) -> None:
        """Forget the vehicle's excursion in contact (a new contact starts from zero)."""
        self._xi = self._xi_lp = _ZERO3

    def observe(self, dt_s: float, v_W_R: np.ndarray, f_W_applied: np.ndarray) -> None:
        """Advance the external-force observer (see the module) with the measured velocity
        and the force (N, W, gravity excluded) this cycle's allocation achieved."""
        self.observe_f(dt_s, _vec(v_W_R), _vec(f_W_applied))

    def observe_f(self, dt_s: float, v_R, f_W) -> None:
        """:meth:`observe` on float 3-sequences."""
        m = self.m11_kg
        mv = (m * v_R[0], m * v_R[1], m * v_R[2])
        if self._z is None:
            self._z = mv
            self._d_lp = _ZERO3
        z, lp, g1, L = self._z, self._d_lp, self._g1, self._p.observer_rad_s
        d = self._d = (L * (mv[0] - z[0]), L * (mv[1] - z[1]), L * (mv[2] - z[2]))
        self._d_lp = toward3(lp, d, min(1.0, dt_s / _HOLD_TAU_S))
        self._z = (
            z[0] + dt_s * (f_W[0] - g1[0] + d[0]),
            z[1] + dt_s * (f_W[1] - g1[1] + d[1]),
            z[2] + dt_s * (f_W[2] - g1[2] + d[2]),
        )

    def integrate(
        self, dt_s: float, R_W_I: np.ndarray, in_contact: bool, unwind_only: bool
    ) -> None:
        """Advance ``sigma`` with the dead zone of the interaction frame (see .integral), and
        the time in contact of the push's ramp."""
        self.integrate_f(dt_s, R_W_I[:, 2].tolist() if in_contact else None, unwind_only)

    def integrate_f(self, dt_s: float, z_I, unwind_only: bool) -> None:
        """:meth:`integrate` with ``z_I`` (float 3-sequence) in contact, ``None`` out of it."""
        self.contact_s = self.contact_s + dt_s if z_I is not None else 0.0
        p, e = self._p, self.state.e_E_W
        if z_I is not None and p.contact_vehicle_kp_n_per_m > 0.0:
            de, xi = self.state.de_W, self._xi
            xi = self._xi = (xi[0] + dt_s * de[0], xi[1] + dt_s * de[1], xi[2] + dt_s * de[2])
            self._xi_lp = toward3(self._xi_lp, xi, min(1.0, dt_s / p.contact_vehicle_hold_s))
        elif self._xi is not _ZERO3:
            self.reset_contact_stiffness()
        rate = e if z_I is None else dead_zone_rate_z(e, z_I, p.epsilon_i_m, p.epsilon_i_below_m)
        integrate_clamped(self.state.sigma_W, rate, dt_s, self._sigma_max, unwind_only)
