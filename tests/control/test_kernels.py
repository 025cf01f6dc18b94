"""The compiled control kernels against the Python laws they implement (the reference).

:class:`~flightstack.control.kernel_controller.KernelController` and
:class:`~flightstack.control.VehicleController` run side by side on the same inputs, cycle
after cycle, with their memories (integrals, observer, contact stiffness, arm-terms caches)
carried along, and must agree to rounding:

- closed loop: the reference flies the nominal rigid plant through a climb, a move with the
  arm turning, contact with the push and the observer, and a demand beyond the propellers
  (the prioritised QP), for each parameter variant (the end-effector PD among them);
- open loop: seeded random inputs that toggle contact, move the arm, change ``dt`` and the
  airborne weight, saturate now and then, with the safe outputs in between;
- the controller task on both paths, with stale state, reference, end-effector and arm;
- the allocation (feasible and saturated) and the arm terms alone.

Tolerances: 1e-9 of each output's scale for the laws and feasible allocations; saturated
allocations 1e-7 (the box QP's least squares: Householder QR in the kernel, numpy's SVD in
the reference, on weights spanning 1e7). A test shows a 1e-6 gain change is caught.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from nominal_rigid_plant import NominalPlant

from flightstack.control import VehicleController, VehicleRef
from flightstack.control.allocator import Allocator
from flightstack.control.kernel_controller import KernelController
from flightstack.control.kernels import is_warm
from flightstack.control.kernels import layout as L
from flightstack.control.kernels.alloc import allocate as allocate_kernel
from flightstack.control.kernels.cycle import control_cycle, tip_offset
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.core.msgs import ArmState, EePose, MotorCmd, Reference, State, Wrench
from flightstack.model.arm import ee_pose_W
from flightstack.model.arm_terms import arm_terms
from flightstack.model.dynamics import static_wrench
from flightstack.model.so3 import exp_so3, rot_to_quat
from flightstack.tasks.controller import ControllerTask

RTOL, RTOL_QP = 1e-9, 1e-7
WORST: dict[str, float] = {}  # the largest relative differences seen (printed at the end)

VARIANTS = {
    "shipped": {},
    "end_effector_derivative": {"derivative": "end_effector"},
    "observer_off": {"observer_rad_s": 0.0},
    "constant_push": {"contact_force_n": 1.5, "friction_coeff": 0.0},
    "no_vehicle_stiffness": {"contact_vehicle_kp_n_per_m": 0.0},
}


def _diff(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b))) / max(1.0, float(np.max(np.abs(b))))


def _close(a, b, what: str, k, rtol: float = RTOL) -> None:
    d = _diff(a, b)
    WORST[what] = max(WORST.get(what, 0.0), d)
    assert d <= rtol, f"{what}, cycle {k}: relative difference {d:.3g} > {rtol:.0e}"


QP_SPLITS = {"n": 0, "saturated": 0}  # saturated cycles that ended on another active set


def _qp_cost(model, wrench, w_hz) -> float:
    D = Allocator(model).weights
    return float(np.sum((D * (model.A @ (w_hz * w_hz) - wrench)) ** 2))


def _same_or_better_qp(new: KernelController, ref: VehicleController, out_n, out_r, k) -> None:
    """A saturated cycle whose allocations differ: the box QP is degenerate along its lowest
    tier (lateral force, weight 1 against 3e6), and a demand changed in its last bits may end
    on another active set (the reference's stopping test is relative, 1e-12). Then the
    kernel's answer must be as good (its cost not above the reference's, to 1e-6), in the
    box, and the kernel continues from the reference's observer momentum (the only memory
    the allocation feeds)."""
    m = ref.model
    c_n, c_r = (
        _qp_cost(m, out_r.wrench, out_n.alloc.w_hz),
        _qp_cost(m, out_r.wrench, out_r.alloc.w_hz),
    )
    assert c_n <= c_r * (1.0 + 1e-6), (k, c_n, c_r)
    w = out_n.alloc.w_hz
    assert np.all(w >= m.w_min_hz - 1e-9) and np.all(w <= m.w_max_hz + 1e-9), k
    QP_SPLITS["n"] += 1
    if ref.position.obs_z is not None:
        new.position.obs_z = ref.position.obs_z


def _compare(new: KernelController, ref: VehicleController, out_n, out_r, k) -> None:
    sat = out_r.alloc.saturated
    assert out_n.alloc.saturated == sat, k
    _close(out_n.wrench, out_r.wrench, "wrench", k)
    QP_SPLITS["saturated"] += sat
    if sat and _diff(out_n.alloc.w_hz, out_r.alloc.w_hz) > RTOL_QP:
        _same_or_better_qp(new, ref, out_n, out_r, k)
        _compare_memory(new, ref, k, RTOL)
        return
    tol = RTOL_QP if sat else RTOL
    _close(out_n.alloc.w_hz, out_r.alloc.w_hz, "w_hz saturated" if sat else "w_hz", k, tol)
    _close(out_n.alloc.achieved, out_r.alloc.achieved, "achieved", k, tol)
    assert out_n.alloc.n_at_limit == out_r.alloc.n_at_limit, k
    _compare_memory(new, ref, k, tol)


def _compare_memory(new: KernelController, ref: VehicleController, k, tol: float) -> None:
    n, r = new.position, ref.position
    _close(n.state.sigma_W, r.state.sigma_W, "sigma", k)
    _close(new.attitude.state.int_e_R, ref.attitude.state.int_e_R, "int e_R", k)
    _close(new.attitude.state.e_R, ref.attitude.state.e_R, "e_R", k)
    _close(n.state.e_E_W, r.state.e_E_W, "e_E", k)
    _close(n.obs_d_W, r.obs_d_W, "observer d", k, tol)
    _close(n.obs_d_lp_W, r.obs_d_lp_W, "observer d lp", k, tol)
    _close(n.obs_ff_W, r.obs_ff_W, "observer ff", k, tol)
    assert (n.obs_z is None) == (r.obs_z is None), k
    if r.obs_z is not None:
        _close(n.obs_z, r.obs_z, "observer z", k, tol)
    assert n.contact_s == pytest.approx(r.contact_s, rel=1e-12, abs=1e-12), k
    assert new.saturated == ref.saturated


def _params(params, variant: str, rigid_ff: bool = True):
    return replace(
        params,
        position=replace(params.position, **VARIANTS[variant]),
        rigid_body_feedforward=rigid_ff,
    )


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_closed_loop_on_the_nominal_plant_matches_the_python_laws(model, params, variant):
    p = _params(params, variant)
    dt, n = 1.0 / 500.0, 5000  # 10 s
    R0 = exp_so3(np.array([0.0, 0.0, 0.3]))
    q0 = np.array([0.8, 0.6])
    plant = NominalPlant(model, [0.0, 0.0, 1.0], R0, q0)
    new, ref = KernelController(model, p), VehicleController(model, p)
    p_E0, _ = ee_pose_W(model, plant.p, R0, q0)
    R_W_I = exp_so3(np.array([0.0, 1.3, 0.0]))
    n_contact = n_sat = 0
    for k in range(n):
        t = k * dt
        s = min(1.0, t / 5.0)
        move = np.array([0.3 * s, -0.1 * s, 0.2 * np.sin(0.5 * t)])
        vel = np.array([0.06 if t < 5.0 else 0.0, -0.02 if t < 5.0 else 0.0, 0.1 * np.cos(0.5 * t)])
        # a demand the propellers cannot give for 0.2 s: the QP
        a_up = 15.0 if 8.0 <= t < 8.2 else 0.0
        q_ref = q0 + np.array([0.2 * np.sin(0.4 * t), -0.1 * s])
        dq_ref = np.array([0.08 * np.cos(0.4 * t), -0.02 if t < 5.0 else 0.0])
        in_contact = 3.0 <= t < 7.0
        vr = VehicleRef(
            R_W_R=exp_so3(np.array([0.02 * np.sin(t), -0.03 * s, 0.3 + 0.1 * s])),
            v_W_R=vel,
            a_W_R=np.array([0.0, 0.0, -0.05 * np.sin(0.5 * t) + a_up]),
            omega_R=np.array([0.02 * np.cos(t), 0.0, 0.02 if t < 5.0 else 0.0]),
            domega_R=np.array([-0.02 * np.sin(t), 0.0, 0.0]),
            p_W_E=p_E0 + move,
            R_W_I=R_W_I if in_contact else np.eye(3),
            in_contact=in_contact,
            q_arm=q_ref,
            dq_arm=dq_ref,
            airborne=min(1.0, t / 2.0),
        )
        p_W_E, _, v_W_E = plant.ee()
        args = (dt, plant.R.copy(), plant.omega.copy(), plant.v.copy(), p_W_E, v_W_E, plant.q_arm)
        out_r = ref.step(*args, vr)
        out_n = new.step(*args, vr)
        _compare(new, ref, out_n, out_r, k)
        n_contact += in_contact
        n_sat += out_r.alloc.saturated
        plant.step(dt, out_r.alloc.w_hz, np.zeros(2))
    assert n_contact > 1500 and n_sat > 10, (n_contact, n_sat)  # every path taken


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("rigid_ff", [True, False])
def test_random_sequences_match_the_python_laws(model, params, variant, rigid_ff):
    p = _params(params, variant, rigid_ff)
    rng = np.random.default_rng(sorted(VARIANTS).index(variant) + 10 * rigid_ff)
    new, ref = KernelController(model, p), VehicleController(model, p)
    q = np.array([0.9, 0.4])
    in_contact, n_sat, n_contact, n_safe = False, 0, 0, 0
    for k in range(800):  # (every path is taken: the asserts below)
        if rng.random() < 0.01:
            in_contact = not in_contact
        q = q + rng.normal(0.0, 3e-3 if rng.random() < 0.05 else 2e-5, 2)  # cache hit or not
        big = 4.0 if rng.random() < 0.1 else 1.0  # now and then beyond the propellers
        R = exp_so3(rng.normal(0.0, 0.1, 3))
        p_E, _ = ee_pose_W(model, rng.normal(0.0, 0.5, 3), R, q)
        vr = VehicleRef(
            R_W_R=exp_so3(rng.normal(0.0, 0.1, 3)) @ R,
            v_W_R=rng.normal(0.0, 0.2, 3),
            a_W_R=rng.normal(0.0, 0.3, 3),
            omega_R=rng.normal(0.0, 0.2, 3),
            domega_R=rng.normal(0.0, 0.3, 3),
            p_W_E=p_E + rng.normal(0.0, 0.05 * big, 3),
            R_W_I=exp_so3(rng.normal(0.0, 1.0, 3)) if in_contact else np.eye(3),
            in_contact=in_contact,
            q_arm=q + rng.normal(0.0, 0.05, 2),
            dq_arm=rng.normal(0.0, 0.2, 2),
            airborne=float(rng.choice([0.0, 0.4, 1.0])),
        )
        dt = float(rng.uniform(0.001, 0.004))
        omega = rng.normal(0.0, 0.3 * big, 3)
        v_R, v_E = rng.normal(0.0, 0.3, 3), rng.normal(0.0, 0.3, 3)
        u = rng.random()
        if u < 0.02:
            out_r, out_n = ref.open_loop(vr.R_W_R, q), new.open_loop(vr.R_W_R, q)
            n_safe += 1
        elif u < 0.04:
            v = None if rng.random() < 0.5 else v_R
            out_r = ref.inertial(R, omega, v, vr, q, 0.05)
            out_n = new.inertial(R, omega, v, vr, q, 0.05)
            n_safe += 1
        else:
            out_r = ref.step(dt, R, omega, v_R, p_E, v_E, q, vr)
            out_n = new.step(dt, R, omega, v_R, p_E, v_E, q, vr)
        _compare(new, ref, out_n, out_r, k)
        if rng.random() < 0.003:
            ref.reset(), new.reset()
        n_sat += out_r.alloc.saturated
        n_contact += in_contact
    assert 20 < n_sat < 780 and 100 < n_contact < 780 and n_safe > 20
    assert QP_SPLITS["n"] <= 0.02 * QP_SPLITS["saturated"] + 1, QP_SPLITS


def test_a_wrong_gain_is_caught(model, params):
    """The comparison can fail: a kernel with K_P^P off by a millionth does not pass."""
    new, ref = KernelController(model, params), VehicleController(model, params)
    new.P[L.P_KP] *= 1.0 + 1e-6
    R, q = np.eye(3), np.array([0.9, 0.4])
    p_E, _ = ee_pose_W(model, np.array([0.0, 0.0, 1.0]), R, q)
    z3 = np.zeros(3)
    vr = VehicleRef(R, z3, z3, z3, z3, p_E + 0.01, R, False, q, np.zeros(2))
    args = (0.002, R, z3, z3, p_E, z3, q, vr)
    with pytest.raises(AssertionError, match="wrench"):
        _compare(new, ref, new.step(*args), ref.step(*args), 0)


def test_allocation_kernel_matches_the_allocator(model):
    alloc = Allocator(model)
    P = L.pack_params(model, _any_params())
    O, Wk = np.zeros(L.O_SIZE), np.zeros(L.W_SIZE)
    rng = np.random.default_rng(5)
    n_sat = 0
    for k in range(3000):
        R = exp_so3(rng.normal(0.0, 0.3, 3))
        scale = 10.0 if k % 3 == 0 else 0.5
        w = static_wrench(model, R, rng.uniform(-1.0, 1.5, 2)) + rng.normal(0.0, scale, 6)
        O[L.O_WRENCH : L.O_WRENCH + 6] = w
        allocate_kernel(P, O, Wk)
        r = alloc.allocate(w)
        assert bool(O[L.O_SATURATED]) == r.saturated, k
        tol = RTOL_QP if r.saturated else RTOL
        _close(O[L.O_W_HZ : L.O_W_HZ + 6], r.w_hz, "allocation w_hz", k, tol)
        _close(O[L.O_ACHIEVED : L.O_ACHIEVED + 6], r.achieved, "allocation achieved", k, tol)
        assert int(O[L.O_N_LIMIT]) == r.n_at_limit, k
        n_sat += r.saturated
    assert 500 < n_sat < 2900


def test_arm_terms_kernel_matches_arm_terms(model, params):
    ctl = KernelController(model, params)
    rng = np.random.default_rng(7)
    out = np.zeros(3)
    for k in range(300):
        q = rng.uniform(model.q_min_rad - 0.2, model.q_max_rad + 0.2)
        tip_offset(ctl.P, ctl.S, float(q[0]), float(q[1]), ctl.T, out)
        t = arm_terms(model, q)
        a = L.S_ARM
        _close(out, t.p_R_E, "p_R_E", k)
        _close(ctl.S[a + L.ARM_COM : a + L.ARM_COM + 3], t.com_R_m, "com", k)
        _close(ctl.S[a + L.ARM_MGC : a + L.ARM_MGC + 3], t.mgc_R, "mgc", k)
        _close(ctl.S[a + L.ARM_M22 : a + L.ARM_M22 + 9], t.M22_R.ravel(), "M22", k)
        _close(ctl.S[a + L.ARM_JV : a + L.ARM_JV + 6], t.J_A_R[:3].ravel(), "J_v", k)


def test_warm_up_forbids_compiling_in_flight(model, params):
    ctl = KernelController(model, params)
    assert is_warm()
    with pytest.raises(TypeError):  # float32 inputs would need a new compilation
        control_cycle(ctl.P, ctl.S, ctl.X.astype(np.float32), ctl.O, ctl.Wk, ctl.T, 0)


def _any_params():
    from pathlib import Path

    from flightstack.config.control import load_control
    from flightstack.control.params import control_params

    # (not `from conftest import`: which conftest that names depends on the tests run before)
    return control_params(load_control(Path(__file__).resolve().parents[2] / "config/stack.yaml"))


# ---- the task on both paths, stale inputs included -------------------------------------------


def _cov(rng) -> np.ndarray:
    """A covariance diagonal: now and then the velocity, or the attitude, too uncertain."""
    c = np.full(15, 1e-6)
    if rng.random() < 0.3:
        c[3:6] = 1.0
    if rng.random() < 0.15:
        c[6:9] = 1.0
    return c


class _Side:
    def __init__(self, model, cfg, kernels: bool):
        self.bus = InMemoryBus()
        self.task = ControllerTask(TaskTiming(500, 500, 0), model, cfg, kernels=kernels)
        self.task.setup(TaskBus(self.bus, self.task))
        self.pub = {
            t: self.bus.publisher(t, c)
            for t, c in (
                ("state", State),
                ("ee", EePose),
                ("ref", Reference),
                ("arm/state", ArmState),
            )
        }
        self.wrench = self.bus.latest("wrench", Wrench)
        self.motors = self.bus.latest("motors/cmd", MotorCmd)


def test_the_task_on_kernels_matches_the_python_task_with_stale_inputs(model, cfg):
    a, b = _Side(model, cfg, kernels=True), _Side(model, cfg, kernels=False)
    rng = np.random.default_rng(11)
    q_arm = np.array([0.9, 0.4])
    R = exp_so3(np.array([0.02, -0.03, 0.4]))
    p_R = np.array([0.3, 0.1, 1.2])
    p_E, R_E = ee_pose_W(model, p_R, R, q_arm)
    fed = {"state": True, "ee": True, "ref": True, "arm/state": True}
    seen_modes, n_out = set(), 0
    for k in range(4000):
        t = 1.0 + k * 0.002
        if k % 250 == 0:  # every input goes stale now and then, alone or with others
            for name in fed:
                fed[name] = rng.random() > 0.3
        in_contact = (k // 400) % 2 == 1
        dq = rng.normal(0.0, 0.01, 3)
        msgs = {
            "state": State(
                t, t, p_W_R=p_R + dq, v_W_R=rng.normal(0.0, 0.05, 3),
                q_W_R=rot_to_quat(exp_so3(rng.normal(0.0, 0.01, 3)) @ R),
                omega_R=rng.normal(0.0, 0.05, 3), healthy=bool(rng.random() > 0.01),
                cov_diag=_cov(rng),
            ),
            "ee": EePose(t, t, p_W_E=p_E + dq, q_W_E=rot_to_quat(R_E), v_W_E=rng.normal(0, 0.1, 3)),
            "arm/state": ArmState(
                t, t, q_motor=model.J_AM_inv @ (q_arm + rng.normal(0.0, 2e-4, 2)),
                v_motor=rng.normal(0.0, 0.02, 2), ok=True,
            ),
            "ref": Reference(
                t, t, p_W_R=p_R, v_W_R=rng.normal(0.0, 0.02, 3), a_W_R=rng.normal(0.0, 0.05, 3),
                q_W_R=rot_to_quat(R), omega_R=rng.normal(0.0, 0.01, 3),
                domega_R=rng.normal(0.0, 0.02, 3), q_arm=q_arm, dq_arm=np.zeros(2),
                p_W_E=p_E + 0.005, q_W_E=rot_to_quat(R_E),
                q_W_I=rot_to_quat(exp_so3(np.array([0.0, 1.2, 0.0]))), in_contact=in_contact,
            ),
        }  # fmt: skip
        for side in (a, b):
            for name, m in msgs.items():
                if fed[name]:
                    side.pub[name].publish(m)
            side.task.step(t + 0.001)
        assert a.task.flags == b.task.flags and a.task.mode == b.task.mode, k
        seen_modes.add(a.task.mode)
        wa, wb = a.wrench.get(), b.wrench.get()
        assert (wa is None) == (wb is None), k
        if wa is None:
            continue
        n_out += 1
        for f in ("f_R", "tau_R", "f_R_achieved", "tau_R_achieved"):
            _close(getattr(wa, f), getattr(wb, f), f"task {f}", k, RTOL_QP)
        assert wa.saturated == wb.saturated, k
        _close(a.motors.get().prop_speed_hz, b.motors.get().prop_speed_hz, "task w", k, RTOL_QP)
    assert n_out > 3000
    assert {"normal", "inertial velocity", "inertial attitude", "emergency"} <= seen_modes


def test_report_the_largest_differences():
    """Prints what the comparisons above saw (run with -s); always passes once they ran."""
    print(f"\nQP ended on another active set: {QP_SPLITS}")
    print("largest relative differences, kernel vs reference:")
    for k, v in sorted(WORST.items()):
        print(f"  {k:<24} {v:.2e}")
