"""The control laws against a frozen copy of their numpy implementation (``ctl_reference``).

The laws compute on Python floats since the 500 Hz cycle was made cheaper; the equations,
the order of the clamps and limits, the anti-windup and the observer are meant to be those of
the numpy code, so both are run side by side on the same inputs and must agree to rounding
(1e-9 relative to each output's scale), cycle after cycle, with the controller's memory
(integrals, observer) carried along:

- closed loop: the reference controller flies the nominal rigid plant (a climb, a move with
  the arm turning, a stretch flagged "in contact", a descent) and the new one sees the same
  inputs every cycle;
- open loop: seeded random inputs that toggle contact, move the arm, change ``dt`` and the
  airborne weight, and saturate the allocation now and then, for several parameter variants
  (end-effector derivative, observer off, no rigid-body feed-forward, a constant push), with
  the safe outputs (``inertial``, ``open_loop``) in between.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from ctl_reference.arm import ArmJointLaw as RefArmJointLaw
from ctl_reference.controller import VehicleController as RefController
from ctl_reference.controller import VehicleRef as RefVehicleRef
from nominal_rigid_plant import NominalPlant

from flightstack.control import ArmJointLaw, VehicleController, VehicleRef
from flightstack.model.arm import ee_pose_W
from flightstack.model.so3 import exp_so3

RTOL = 1e-9


@pytest.fixture
def params(params):
    """The shipped parameters without the contact vehicle stiffness: the frozen numpy laws
    predate it (it is tested on its own in test_position.py)."""
    return replace(params, position=replace(params.position, contact_vehicle_kp_n_per_m=0.0))


def _close(a, b, what: str, k: int) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.max(np.abs(b))))
    np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * scale, err_msg=f"{what}, cycle {k}")


def _compare(new: VehicleController, ref: RefController, out_n, out_r, k: int) -> None:
    _close(out_n.wrench, out_r.wrench, "wrench", k)
    _close(out_n.alloc.w_hz, out_r.alloc.w_hz, "w_hz", k)
    _close(out_n.alloc.achieved, out_r.alloc.achieved, "achieved", k)
    assert out_n.alloc.saturated == out_r.alloc.saturated, k
    assert out_n.alloc.n_at_limit == out_r.alloc.n_at_limit, k
    _close(new.position.state.sigma_W, ref.position.state.sigma_W, "sigma", k)
    _close(new.attitude.state.int_e_R, ref.attitude.state.int_e_R, "int e_R", k)
    _close(new.position.obs_d_W, ref.position.obs_d_W, "observer d", k)
    _close(new.position.obs_d_lp_W, ref.position.obs_d_lp_W, "observer d lp", k)
    assert (new.position.obs_z is None) == (ref.position.obs_z is None), k
    if ref.position.obs_z is not None:
        _close(new.position.obs_z, ref.position.obs_z, "observer z", k)
    assert new.position.contact_s == ref.position.contact_s, k


def _share_saturated_allocations(new: VehicleController, ref: RefController) -> None:
    """In a saturated cycle the new controller takes the reference's allocation.

    The prioritised box QP (:func:`flightstack.model.allocation.allocate`, the same function
    on both sides) is an active-set method: a demand changed in its last bit may end on
    another active set, ~1e-3 Hz away (seen once in 1500 random cycles). That is the QP's own
    sensitivity, not the laws'; so the demands are compared to rounding, and the laws then
    continue from the same allocation. Feasible cycles are not touched."""
    last = {}
    ref_allocate, new_allocate = ref.allocator.allocate, new.allocator.allocate

    def ref_side(wrench):
        last["out"] = out = ref_allocate(wrench)
        return out

    def new_side(wrench):
        out = new_allocate(wrench)
        r = last.pop("out")
        assert out.saturated == r.saturated
        return r if out.saturated else out  # the demands are compared by _compare

    ref.allocator.allocate, new.allocator.allocate = ref_side, new_side


def _refs(**kw) -> tuple[VehicleRef, RefVehicleRef]:
    return VehicleRef(**kw), RefVehicleRef(**kw)


def test_closed_loop_on_the_nominal_plant_matches_the_numpy_laws(model, params):
    dt, n = 1.0 / 500.0, 6000  # 12 s
    R0 = exp_so3(np.array([0.0, 0.0, 0.3]))
    q0 = np.array([0.8, 0.6])
    plant = NominalPlant(model, [0.0, 0.0, 1.0], R0, q0)
    new, ref = VehicleController(model, params), RefController(model, params)
    arm_n = ArmJointLaw.from_model(params.arm, model)
    arm_r = RefArmJointLaw.from_model(params.arm, model)
    p_E0, _ = ee_pose_W(model, plant.p, R0, q0)
    R_W_I = exp_so3(np.array([0.0, 1.3, 0.0]))
    n_contact = n_sat = 0
    for k in range(n):
        t = k * dt
        s = min(1.0, t / 6.0)
        move = np.array([0.3 * s, -0.1 * s, 0.2 * np.sin(0.5 * t)])
        vel = np.array(
            [0.05 if t < 6.0 else 0.0, -0.1 / 6.0 if t < 6.0 else 0.0, 0.1 * np.cos(0.5 * t)]
        )
        q_ref = q0 + np.array([0.2 * np.sin(0.4 * t), -0.1 * s])
        dq_ref = np.array([0.08 * np.cos(0.4 * t), -0.1 / 6.0 if t < 6.0 else 0.0])
        R_ref = exp_so3(np.array([0.02 * np.sin(t), -0.03 * s, 0.3 + 0.1 * s]))
        in_contact = 4.0 <= t < 9.0
        kw = dict(
            R_W_R=R_ref,
            v_W_R=vel,
            a_W_R=np.array([0.0, 0.0, -0.05 * np.sin(0.5 * t)]),
            omega_R=np.array([0.02 * np.cos(t), 0.0, 0.1 / 6.0 if t < 6.0 else 0.0]),
            domega_R=np.array([-0.02 * np.sin(t), 0.0, 0.0]),
            p_W_E=p_E0 + move,
            R_W_I=R_W_I if in_contact else np.eye(3),
            in_contact=in_contact,
            q_arm=q_ref,
            dq_arm=dq_ref,
            airborne=min(1.0, t / 2.0),
        )
        vr_n, vr_r = _refs(**kw)
        p_W_E, _, v_W_E = plant.ee()
        args = (dt, plant.R.copy(), plant.omega.copy(), plant.v.copy(), p_W_E, v_W_E, plant.q_arm)
        out_r = ref.step(*args, vr_r)
        out_n = new.step(*args, vr_n)
        _compare(new, ref, out_n, out_r, k)
        q_motor = plant.q_motor.copy()
        v_r = arm_r.command(q_ref, dq_ref, q_motor)
        _close(arm_n.command(q_ref, dq_ref, q_motor), v_r, "arm command", k)
        n_contact += in_contact
        n_sat += out_r.alloc.saturated
        plant.step(dt, out_r.alloc.w_hz, v_r)
    assert n_contact > 2000
    assert np.linalg.norm(plant.ee()[0] - (p_E0 + move)) < 0.05  # it flew the reference
    assert n_sat < n // 10  # the nominal path, mostly


VARIANTS = {
    "shipped": {},
    "end_effector_derivative": {"derivative": "end_effector"},
    "observer_off": {"observer_rad_s": 0.0},
    "constant_push": {"contact_force_n": 1.5, "friction_coeff": 0.0},
    "no_tangent_share": {"observer_tangent_fraction": 0.0},
}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("rigid_ff", [True, False])
def test_random_sequences_match_the_numpy_laws(model, params, variant, rigid_ff):
    p = replace(
        params,
        position=replace(params.position, **VARIANTS[variant]),
        rigid_body_feedforward=rigid_ff,
    )
    rng = np.random.default_rng(sorted(VARIANTS).index(variant) + 10 * rigid_ff)
    new, ref = VehicleController(model, p), RefController(model, p)
    _share_saturated_allocations(new, ref)
    q = np.array([0.9, 0.4])
    in_contact, n_sat, n_contact, n_moves = False, 0, 0, 0
    for k in range(800):  # (every path is taken: the asserts below)
        if rng.random() < 0.01:
            in_contact = not in_contact
        if rng.random() < 0.05:
            q = q + rng.normal(0.0, 3e-3, 2)  # above the cache's tolerance: recomputed
            n_moves += 1
        else:
            q = q + rng.normal(0.0, 2e-5, 2)  # below it: the cached terms
        big = 4.0 if rng.random() < 0.1 else 1.0  # now and then beyond the propellers
        R = exp_so3(rng.normal(0.0, 0.1, 3))
        p_W_R = rng.normal(0.0, 0.5, 3)
        p_E, _ = ee_pose_W(model, p_W_R, R, q)
        kw = dict(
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
        vr_n, vr_r = _refs(**kw)
        dt = float(rng.uniform(0.001, 0.004))
        omega = rng.normal(0.0, 0.3 * big, 3)
        v_R, v_E = rng.normal(0.0, 0.3, 3), rng.normal(0.0, 0.3, 3)
        u = rng.random()
        if u < 0.02:
            out_r = ref.open_loop(kw["R_W_R"], q)
            out_n = new.open_loop(kw["R_W_R"], q)
        elif u < 0.04:
            v = None if rng.random() < 0.5 else v_R
            out_r = ref.inertial(R, omega, v, vr_r, q, 0.05)
            out_n = new.inertial(R, omega, v, vr_n, q, 0.05)
        else:
            out_r = ref.step(dt, R, omega, v_R, p_E, v_E, q, vr_r)
            out_n = new.step(dt, R, omega, v_R, p_E, v_E, q, vr_n)
        _compare(new, ref, out_n, out_r, k)
        n_sat += out_r.alloc.saturated
        n_contact += in_contact
    assert 20 < n_sat < 780 and 100 < n_contact < 780 and n_moves > 20  # every path taken


def test_arm_law_matches_the_numpy_law(model, params):
    rng = np.random.default_rng(3)
    new = ArmJointLaw.from_model(params.arm, model)
    ref = RefArmJointLaw.from_model(params.arm, model)
    span = model.q_max_rad - model.q_min_rad
    for k in range(2000):
        q_ref = model.q_min_rad + rng.uniform(-0.1, 1.1, 2) * span  # limits crossed too
        dq_ref, q_motor = rng.normal(0.0, 1.0, 2), rng.normal(0.0, 1.5, 2)
        _close(new.command(q_ref, dq_ref, q_motor), ref.command(q_ref, dq_ref, q_motor), "v_M", k)
