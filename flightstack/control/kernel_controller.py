"""The vehicle controller on compiled kernels: :class:`VehicleController`'s interface and
behaviour (the tested reference), one kernel call per cycle.

:class:`KernelController` packs the gains and the model once (:func:`~.kernels.layout.
pack_params`) and keeps the controller's memory in one flat array (:mod:`.kernels.layout`);
``step``, ``open_loop`` and ``inertial`` copy their inputs into a preallocated input array,
call :func:`~.kernels.cycle.control_cycle` and return a :class:`ControlOut` whose arrays are
views of the output array (valid until the next call: copy what must outlive it; the bus
messages copy on construction). :meth:`KernelController.cycle` is the task's path: the
inputs already in :attr:`X` (quaternions allowed), nothing returned but :attr:`O`.

The memory is visible as the reference shows it: ``position.state.sigma_W`` and
``attitude.state.int_e_R`` are views (writing them writes the controller's integrals), the
observer's vectors are the ``position.obs_*`` properties, and new gains go through
``position.p`` / ``attitude.p`` (or :meth:`set_params`). Constructing one warms the kernels
up (:func:`.kernels.warm_up`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..core.jit import warm_up
from ..model.dynamics import gravity_force_W
from ..model.robot_model import RobotModel
from .allocator import AllocationOut
from .controller import ControlOut, VehicleRef
from .kernels import layout as L
from .kernels.cycle import control_cycle, tip_offset, workspace
from .params import AttitudeParams, ControlParams, PositionParams


class _State:
    """``PositionState`` / ``AttitudeState`` as views of the kernel's memory."""

    def __init__(self, S: np.ndarray, acc: int, e: int, de: int):
        self._S, self._e, self._de = S, e, de
        self.acc = S[acc : acc + 3]

    def _tuple(self, i: int) -> tuple:
        return tuple(self._S[i : i + 3].tolist())

    def reset(self) -> None:
        self.acc[:] = 0.0
        self._S[self._e : self._e + 3] = 0.0
        self._S[self._de : self._de + 3] = 0.0


class _PositionState(_State):
    sigma_W = property(lambda self: self.acc)
    e_E_W = property(lambda self: self._tuple(self._e))
    de_W = property(lambda self: self._tuple(self._de))


class _AttitudeState(_State):
    int_e_R = property(lambda self: self.acc)
    e_R = property(lambda self: self._tuple(self._e))
    de_R = property(lambda self: self._tuple(self._de))


def _vec_prop(i: int, settable: bool = True):
    def get(self):
        return self._S[i : i + 3].copy()

    def put(self, v):
        self._S[i : i + 3] = v

    return property(get, put if settable else None)


class _Position:
    """What :class:`~.position.PositionLaw` shows of itself (memory in the kernel's array)."""

    def __init__(self, owner: KernelController):
        self._owner, self._S = owner, owner.S
        self.state = _PositionState(owner.S, L.S_SIGMA, L.S_E_E, L.S_DE)
        self.m11_kg = float(owner.mass_kg)
        self.g1_W = owner.g1_W

    @property
    def p(self) -> PositionParams:
        return self._owner.params.position

    @p.setter
    def p(self, params: PositionParams) -> None:
        o = self._owner
        o._set(replace(o.params, position=params))

    @property
    def use_ee_derivative(self) -> bool:
        return self.p.derivative == "end_effector"

    def select_derivative(self, derivative: str) -> None:
        """``"vehicle"`` or ``"end_effector"``; switching keeps the integral."""
        if derivative not in ("vehicle", "end_effector"):
            raise ValueError(f"derivative must be 'vehicle' or 'end_effector', got {derivative!r}")
        self._owner.P[L.P_USE_EE] = 1.0 if derivative == "end_effector" else 0.0
        self._owner._derivative = derivative

    @property
    def contact_s(self) -> float:
        return float(self._S[L.S_CONTACT_S])

    @contact_s.setter
    def contact_s(self, v: float) -> None:
        self._S[L.S_CONTACT_S] = v

    @property
    def obs_z(self):
        return self._S[L.S_Z : L.S_Z + 3].copy() if self._S[L.S_Z_VALID] else None

    @obs_z.setter
    def obs_z(self, v) -> None:
        if v is None:
            self._S[L.S_Z_VALID] = 0.0
        else:
            self._S[L.S_Z : L.S_Z + 3] = v
            self._S[L.S_Z_VALID] = 1.0

    obs_d_W = _vec_prop(L.S_D)
    obs_d_lp_W = _vec_prop(L.S_D_LP)
    obs_d0_W = _vec_prop(L.S_D0)
    obs_ff_W = _vec_prop(L.S_FF, settable=False)
    obs_ff_tip_W = _vec_prop(L.S_FF_TIP, settable=False)

    def reset_contact_stiffness(self) -> None:
        self._S[L.S_XI : L.S_XI + 6] = 0.0


class _Attitude:
    def __init__(self, owner: KernelController):
        self._owner = owner
        self.state = _AttitudeState(owner.S, L.S_INT_E, L.S_E_R, L.S_DE_R)

    @property
    def p(self) -> AttitudeParams:
        return self._owner.params.attitude

    @p.setter
    def p(self, params: AttitudeParams) -> None:
        o = self._owner
        o._set(replace(o.params, attitude=params))


class KernelController:
    """:class:`~.controller.VehicleController` on kernels (see the module)."""

    def __init__(self, model: RobotModel, params: ControlParams):
        warm_up()
        self.model = model
        self.mass_kg = model.total_mass_kg
        self.g1_W = gravity_force_W(model)
        self.P = np.zeros(L.P_SIZE)
        self._derivative = params.position.derivative
        self._set(params)
        self.S, self.X, self.O, self.Wk, self.T = workspace(self.P)
        self.position = _Position(self)
        self.attitude = _Attitude(self)
        O = self.O
        self.wrench = O[L.O_WRENCH : L.O_WRENCH + 6]
        self.w_hz = O[L.O_W_HZ : L.O_W_HZ + 6]
        self.achieved = O[L.O_ACHIEVED : L.O_ACHIEVED + 6]
        self.signed_w_hz = O[L.O_SIGNED : L.O_SIGNED + 6]
        self._p_R_E = np.zeros(3)

    # ---- parameters and memory ----------------------------------------------------------------

    def _set(self, params: ControlParams) -> None:
        self.params = params
        L.pack_params(self.model, params, self.P)
        self.P[L.P_USE_EE] = 1.0 if self._derivative == "end_effector" else 0.0

    def set_params(self, params: ControlParams) -> None:
        """New gains and limits, in force from the next cycle (the memory and the derivative
        variant in use are kept as they are, as by the reference's ``p`` setters)."""
        self._set(params)

    @property
    def saturated(self) -> bool:
        return bool(self.S[L.S_SATURATED])

    def reset(self) -> None:
        """:meth:`VehicleController.reset` (the observer's estimates are kept, as there)."""
        S = self.S
        for i in (L.S_SIGMA, L.S_INT_E, L.S_E_E, L.S_DE, L.S_E_R, L.S_DE_R, L.S_XI, L.S_XI_LP):
            S[i : i + 3] = 0.0
        S[L.S_CONTACT_S] = S[L.S_Z_VALID] = S[L.S_SATURATED] = 0.0

    # ---- one cycle ------------------------------------------------------------------------

    def cycle(self, mode: int) -> None:
        """The kernel on the inputs already in :attr:`X`; outputs in :attr:`O`."""
        control_cycle(self.P, self.S, self.X, self.O, self.Wk, self.T, mode)

    def _put_ref(self, ref: VehicleRef) -> None:
        X = self.X
        X[L.X_REF_ATT : L.X_REF_ATT + 9] = ref.R_W_R.reshape(9)
        X[L.X_REF_ATT_QUAT] = 0.0
        X[L.X_REF_V : L.X_REF_V + 3] = ref.v_W_R
        X[L.X_REF_A : L.X_REF_A + 3] = ref.a_W_R
        X[L.X_REF_W : L.X_REF_W + 3] = ref.omega_R
        X[L.X_REF_DW : L.X_REF_DW + 3] = ref.domega_R
        X[L.X_REF_P_E : L.X_REF_P_E + 3] = ref.p_W_E
        X[L.X_REF_I : L.X_REF_I + 9] = ref.R_W_I.reshape(9)
        X[L.X_REF_I_QUAT] = 0.0
        X[L.X_CONTACT] = 1.0 if ref.in_contact else 0.0
        X[L.X_REF_Q_ARM : L.X_REF_Q_ARM + 2] = ref.q_arm
        X[L.X_REF_DQ_ARM : L.X_REF_DQ_ARM + 2] = ref.dq_arm
        X[L.X_AIRBORNE] = ref.airborne

    def _out(self) -> ControlOut:
        O = self.O
        sat = bool(O[L.O_SATURATED])
        alloc = AllocationOut(self.w_hz, self.achieved, sat, int(O[L.O_N_LIMIT]))
        return ControlOut(self.wrench, alloc)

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
        """:meth:`VehicleController.step`."""
        X = self.X
        X[L.X_DT] = dt_s
        X[L.X_ATT : L.X_ATT + 9] = R_W_R.reshape(9)
        X[L.X_ATT_QUAT] = 0.0
        X[L.X_OMEGA : L.X_OMEGA + 3] = omega_R
        X[L.X_V : L.X_V + 3] = v_W_R
        X[L.X_P_E : L.X_P_E + 3] = p_W_E
        X[L.X_V_E : L.X_V_E + 3] = v_W_E
        X[L.X_EE_KIN] = 0.0
        X[L.X_Q_ARM : L.X_Q_ARM + 2] = q_arm
        self._put_ref(ref)
        self.cycle(L.MODE_STEP)
        return self._out()

    def open_loop(self, R_W_ref: np.ndarray, q_arm: np.ndarray) -> ControlOut:
        """:meth:`VehicleController.open_loop`."""
        X = self.X
        X[L.X_ATT : L.X_ATT + 9] = R_W_ref.reshape(9)
        X[L.X_ATT_QUAT] = 0.0
        X[L.X_Q_ARM : L.X_Q_ARM + 2] = q_arm
        self.cycle(L.MODE_OPEN_LOOP)
        return self._out()

    def inertial(
        self,
        R_W_R: np.ndarray,
        omega_R: np.ndarray,
        v_W_R: np.ndarray | None,
        ref: VehicleRef,
        q_arm: np.ndarray,
        sink_m_s: float,
    ) -> ControlOut:
        """:meth:`VehicleController.inertial`."""
        X = self.X
        X[L.X_ATT : L.X_ATT + 9] = R_W_R.reshape(9)
        X[L.X_ATT_QUAT] = 0.0
        X[L.X_OMEGA : L.X_OMEGA + 3] = omega_R
        if v_W_R is not None:
            X[L.X_V : L.X_V + 3] = v_W_R
        X[L.X_Q_ARM : L.X_Q_ARM + 2] = q_arm
        X[L.X_SINK] = sink_m_s
        self._put_ref(ref)
        self.cycle(L.MODE_INERTIAL if v_W_R is None else L.MODE_INERTIAL_V)
        return self._out()

    def tip_offset_R(self, q_arm: np.ndarray) -> np.ndarray:
        """``p_R_E`` of the rigid arm at ``q_arm`` through the controller's arm-terms cache
        (what ``VehicleController.arm.get(q_arm).p_R_E`` gives)."""
        q0, q1 = q_arm.tolist()
        tip_offset(self.P, self.S, q0, q1, self.T, self._p_R_E)
        return self._p_R_E.copy()
