"""The vehicle controller of one 500 Hz cycle: attitude + displaced position + allocation.

Pure composition of :mod:`.attitude`, :mod:`.position`, :mod:`.allocator` and the cached arm
terms; no bus, no clock. In a cycle: the arm terms at the measured ``q_arm``, ``tau_R`` and
``f_R``, allocation with saturation, then the integrals (unwinding only if this cycle
saturated). Optional rigid-body feed-forward of the nominal motion (not in the paper; off: eqs.
(3)-(4) exactly); :meth:`VehicleController.inertial` and :meth:`VehicleController.open_loop`
are the safe outputs without position, or without attitude. Details: docs/control.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.arm_terms import ArmTerms, ArmTermsCache
from ..model.dynamics import gravity_force_W
from ..model.quat_floats import cross, cross3, mat_t_mat, mat_t_vec, mat_vec
from ..model.robot_model import RobotModel
from .allocator import AllocationOut, Allocator
from .attitude import AttitudeLaw
from .params import ControlParams
from .position import PositionLaw

_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class VehicleRef:
    """The reference sample the laws use (arrays from the ``ref`` topic)."""

    R_W_R: np.ndarray  # (3, 3) nominal attitude
    v_W_R: np.ndarray  # (3,) m/s
    a_W_R: np.ndarray  # (3,) m/s^2
    omega_R: np.ndarray  # (3,) rad/s, nominal body frame
    domega_R: np.ndarray  # (3,) rad/s^2, nominal body frame
    p_W_E: np.ndarray  # (3,) desired end-effector position
    R_W_I: np.ndarray  # (3, 3) interaction frame (z_I into the surface)
    in_contact: bool
    q_arm: np.ndarray  # (2,) nominal joints (for the end-effector variant's v_E^d)
    dq_arm: np.ndarray  # (2,)
    airborne: float = 0.0  # 0..1, weight of the observer's free-flight feed-forward


@dataclass(frozen=True, eq=False)
class ControlOut:
    wrench: np.ndarray  # (6,) demanded [f_R; tau_R]
    alloc: AllocationOut


class VehicleController:
    def __init__(self, model: RobotModel, params: ControlParams):
        self.model = model
        self.params = params
        self.mass_kg = model.total_mass_kg
        self.g1_W = gravity_force_W(model)
        self.attitude = AttitudeLaw(params.attitude)
        self.position = PositionLaw(params.position, self.mass_kg, self.g1_W)
        self.allocator = Allocator(model)
        self.arm = ArmTermsCache(model)
        self._ref_arm = ArmTermsCache(model)  # nominal configuration (end-effector variant)
        self.saturated = False

    def reset(self) -> None:
        self.attitude.state.reset()
        self.position.state.reset()
        self.position.contact_s = 0.0
        self.position.obs_z = None
        self.position.reset_contact_stiffness()
        self.saturated = False

    def step(
        self,
        dt_s: float,
        R_W_R: np.ndarray,
        omega_R: np.ndarray,
        v_W_R: np.ndarray,
        p_W_E: np.ndarray,
        v_W_E: np.ndarray,
        q_arm: np.ndarray,
        ref: VehicleRef,
    ) -> ControlOut:
        """One closed-loop cycle (see the module for the order).

        The arithmetic is on Python floats (see :mod:`.small`): the arrays are read once
        into tuples, and only the wrench becomes an array again, for the allocation."""
        terms = self.arm.get(q_arm)
        pos = self.position
        R = R_W_R.tolist()
        E = mat_t_mat(R, ref.R_W_R.tolist())  # R_R_ref: reference attitude seen from the body
        w_ref, dw_ref = mat_vec(E, ref.omega_R.tolist()), mat_vec(E, ref.domega_R.tolist())
        tau_R = self.attitude.torque_f(
            E, omega_R.tolist(), w_ref, dw_ref, terms.g2_f(R[2]), terms.M22_f
        )
        if pos.use_ee_derivative:
            v_E_des, v_E = self.nominal_ee_velocity(ref).tolist(), v_W_E.tolist()
        else:
            v_E_des = v_E = None
        z_W_I = ref.R_W_I[:, 2].tolist() if ref.in_contact else None
        v_R = v_W_R.tolist()
        a_ref = ref.a_W_R.tolist()
        f_R = pos.force_f(
            R,
            ref.p_W_E.tolist(),
            p_W_E.tolist(),
            ref.v_W_R.tolist(),
            v_R,
            a_ref,
            v_E_des,
            v_E,
            z_W_I,
            ref.airborne,
        )
        if z_W_I is not None and pos.p.observer_rad_s > 0.0:
            # the observer's contact force acts at the tip: cancel its moment about O_R too
            c = cross(terms.p_R_E_f, mat_t_vec(R, pos._ff_tip))
            tau_R = (tau_R[0] - c[0], tau_R[1] - c[1], tau_R[2] - c[2])
        if self.params.rigid_body_feedforward:
            f_R, tau_R = self._add_rigid_body_ff(f_R, tau_R, R, w_ref, dw_ref, a_ref, terms)
        wrench = np.array(f_R + tau_R)
        out = self.allocator.allocate(wrench)
        self.saturated = out.saturated
        unwind = out.saturated and self.params.conditional_integration
        self.attitude.integrate(dt_s, unwind)
        pos.integrate_f(dt_s, z_W_I, unwind)
        if pos.p.observer_rad_s > 0.0:
            pos.observe_f(dt_s, v_R, mat_vec(R, out.achieved[:3].tolist()))
        return ControlOut(wrench, out)

    def _add_rigid_body_ff(self, f_R, tau_R, R, w, dw, a_ref, terms: ArmTerms):
        """The nominal rigid-body terms (see the module) on floats; ``w``, ``dw`` the nominal
        body rates seen from the current body (``R_W_R^T R_W_ref omega^n``)."""
        c, m = terms.com_f, self.mass_kg
        wc = cross(w, c)
        x, y = cross(dw, c), cross(w, wc)
        f_R = (
            f_R[0] + m * (x[0] + y[0]),
            f_R[1] + m * (x[1] + y[1]),
            f_R[2] + m * (x[2] + y[2]),
        )
        x, y = cross(c, mat_t_vec(R, a_ref)), cross(w, mat_vec(terms.M22_f, w))
        tau_R = (
            tau_R[0] + m * x[0] + y[0],
            tau_R[1] + m * x[1] + y[1],
            tau_R[2] + m * x[2] + y[2],
        )
        return f_R, tau_R

    def open_loop(self, R_W_ref: np.ndarray, q_arm: np.ndarray) -> ControlOut:
        """Emergency output without a state estimate (see the module); integrals frozen."""
        self.position.obs_z = None  # the observer restarts with the closed loop
        terms = self.arm.get(q_arm)
        a_down = -self.params.emergency_descent_m_s2 * _Z
        i_force_W = self.position.p.ki_n_per_m_s * self.position.state.sigma_W
        i_torque_R = self.attitude.p.ki_nm_per_rad_s * self.attitude.state.int_e_R
        f_W = self.g1_W + self.mass_kg * a_down + i_force_W
        tau_R = terms.g2_R(R_W_ref) + i_torque_R
        wrench = np.concatenate((R_W_ref.T @ f_W, tau_R))
        out = self.allocator.allocate(wrench)
        self.saturated = out.saturated
        return ControlOut(wrench, out)

    def inertial(
        self,
        R_W_R: np.ndarray,
        omega_R: np.ndarray,
        v_W_R: np.ndarray | None,
        ref: VehicleRef,
        q_arm: np.ndarray,
        sink_m_s: float,
    ) -> ControlOut:
        """The safe output when the position estimate is lost but the attitude is not (MoCap
        lost: the UKF's inertial prediction keeps the attitude good for minutes, the velocity
        for seconds, while the position drifts).

        The attitude law tracks the reference attitude in closed loop. With a velocity
        estimate (``v_W_R``), the force tracks the reference's velocity and acceleration with
        the position law's derivative gain, never climbing and sinking at ``sink_m_s`` at
        least: the mission's retreat and landing are flown as velocity profiles, and the
        vehicle does come down. Without one (``None``: too uncertain), the force is LAAS's
        emergency descent (:meth:`open_loop`), but at a closed-loop attitude, so the vehicle
        cannot tip over. Integrals frozen in both."""
        self.position.obs_z = None  # the observer restarts with the closed loop
        terms = self.arm.get(q_arm)
        tau_R = self.attitude.torque(
            R_W_R, omega_R, ref.R_W_R, ref.omega_R, ref.domega_R, terms.g2_R(R_W_R), terms.M22_R
        )
        f_W = self.g1_W + self.position.p.ki_n_per_m_s * self.position.state.sigma_W
        if v_W_R is None:
            f_W = f_W - self.mass_kg * self.params.emergency_descent_m_s2 * _Z
        else:
            v_des, a_des = ref.v_W_R.copy(), ref.a_W_R.copy()
            if v_des[2] > -sink_m_s:  # never climb: sink at sink_m_s at least
                v_des[2], a_des[2] = -sink_m_s, 0.0
            f_W = f_W + self.mass_kg * a_des + self.position.p.kd_n_s_per_m * (v_des - v_W_R)
        wrench = np.concatenate((R_W_R.T @ f_W, tau_R))
        out = self.allocator.allocate(wrench)
        self.saturated = out.saturated
        return ControlOut(wrench, out)

    def nominal_ee_velocity(self, ref: VehicleRef) -> np.ndarray:
        """``v_E^d`` (W) of the nominal motion through the rigid kinematics.

        The planner's desired end-effector trajectory is the forward kinematics of its
        nominal DoFs, so its velocity is ``v_R^n + R^n (omega^n x p_R_E(q^n) + J_A dq^n)``.
        """
        t = self._ref_arm.get(ref.q_arm)
        v_rel_R = cross3(ref.omega_R, t.p_R_E) + t.J_A_R[:3] @ ref.dq_arm
        return ref.v_W_R + ref.R_W_R @ v_rel_R
