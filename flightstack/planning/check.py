"""The control-aware check: the stack's own controller flying the plan on the nominal robot.

The closed loop is :class:`flightstack.control.VehicleController` and
:class:`flightstack.control.ArmJointLaw` with the stack's ``control`` gains at
``control_rate_hz``, on :mod:`.nominal_plant` at ``physics_rate_hz`` with perfect state. It
predicts the air gap, perpendicularity, tracking, contact force, saturation and margins at
every control step, judged on the scan, the pushes and free space by their own tolerances.
Optional fast-forward over time-invariant stretches (pessimistic). Details:
docs/planning.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control import ArmJointLaw, ControlParams, VehicleController, VehicleRef
from ..control.kernel_controller import KernelController
from ..model.allocation import hover_speeds
from ..model.robot_model import RobotModel
from ..model.so3 import quat_to_rot
from ..reference.trajectory import Trajectory
from . import check_kernel, plant_kernel
from .nominal_plant import NominalPlant
from .pipe import Pipe

SETTLE_WINDOW_S = 1.0
# The observer's state creeps (the friction and the push it estimates settle slowly): at
# 3e-3 a pass was cut while it still drifted, and the prediction came out 0.15 deg optimistic
# at the next transition (tests/planning/test_check.py); at 1e-3 it stays on the safe side.
SETTLE_TOL = {"pos": 3e-3, "vel": 3e-3, "ang": 3e-3, "props": 0.1, "obs": 1e-3}
KEEP_BEFORE_END_S = 1.0
MIN_SKIP_S = 1.0
_SETTLE_ORDER = ("pos", "vel", "ang", "props", "obs")  # the kernel's snapshot groups


@dataclass(frozen=True)
class Tolerances:
    perpendicularity_max_rad: float
    gap_max_m: float
    tracking_max_m: float  # along the surface, on the scan
    free_tracking_max_m: float  # the whole tip error, in free space


@dataclass(frozen=True, eq=False)
class CheckResult:
    """Predicted figures at the control steps (arrays (K,)), and what was skipped."""

    t_s: np.ndarray
    in_contact: np.ndarray
    scan: np.ndarray  # the task tolerances apply (dwell, passes, transitions)
    free_space: np.ndarray  # no contact may happen (not the pushes along the normal)
    segment: np.ndarray
    gap_m: np.ndarray  # air gap of the holder's tip point (0 while touching)
    perpendicularity_rad: np.ndarray  # probe axis to the inward normal (in contact)
    tracking_m: np.ndarray  # tip error along the surface (in contact), whole error otherwise
    force_n: np.ndarray  # contact force
    saturated: np.ndarray  # allocation saturated at this step
    margin: np.ndarray  # smallest propeller margin of the commanded speeds
    skipped_s: float  # simulated time saved by the fast-forward
    skipped: tuple[tuple[float, float], ...]  # (start, end) of each skipped interval
    sim_steps: int

    def violations(self, tol: Tolerances) -> list[tuple[str, int, float, float]]:
        """``(what, index, value, limit)`` of the worst sample of each violated tolerance."""
        out = []
        scan, free = self.scan, self.free_space
        checks = (
            ("air gap", scan, self.gap_m, tol.gap_max_m),
            ("perpendicularity", scan, self.perpendicularity_rad, tol.perpendicularity_max_rad),
            ("tip tracking", scan, self.tracking_m, tol.tracking_max_m),
            ("free-space tip tracking", free, self.tracking_m, tol.free_tracking_max_m),
        )
        for name, mask, val, lim in checks:
            bad = mask & (val > lim)
            if bad.any():
                i = int(np.argmax(np.where(bad, val, -np.inf)))
                out.append((name, i, float(val[i]), lim))
        if self.saturated.any():
            i = int(np.flatnonzero(self.saturated)[0])
            out.append(("input saturation", i, float(self.margin[i]), 0.0))
        unplanned = self.free_space & (self.force_n > 0.0)
        if unplanned.any():
            i = int(np.flatnonzero(unplanned)[0])
            out.append(("unplanned contact", i, float(self.force_n[i]), 0.0))
        return out


def _sample_refs(traj: Trajectory, t: np.ndarray) -> dict[str, np.ndarray]:
    """Every field at times ``t`` by linear interpolation (quaternions renormalised)."""
    i = np.clip(np.searchsorted(traj.t_s, t, side="right") - 1, 0, traj.n - 2)
    f = np.clip((t - traj.t_s[i]) / (traj.t_s[i + 1] - traj.t_s[i]), 0.0, 1.0)[:, None]
    # every field side by side: two gathers instead of two per field (the same arithmetic)
    lin = ("p_W_R", "v_W_R", "a_W_R", "omega_R", "domega_R", "q_arm", "dq_arm", "p_W_E")
    quats = ("q_W_R", "q_W_I")
    cols = [getattr(traj, name) for name in lin + quats]
    ends = np.cumsum([0] + [c.shape[1] for c in cols])
    table = np.concatenate(cols, axis=1)
    a0, a1 = table[i], table[i + 1]
    n_lin = ends[len(lin)]
    mixed = a0[:, :n_lin] + f * (a1[:, :n_lin] - a0[:, :n_lin])
    out = {name: mixed[:, ends[j] : ends[j + 1]] for j, name in enumerate(lin)}
    for j, name in enumerate(quats, start=len(lin)):
        a, b = a0[:, ends[j] : ends[j + 1]], a1[:, ends[j] : ends[j + 1]]
        b = np.where((a * b).sum(1, keepdims=True) < 0, -b, b)
        q = a + f * (b - a)
        out[name] = q / np.linalg.norm(q, axis=1, keepdims=True)
    out["in_contact"] = traj.in_contact[i]
    out["segment"] = traj.segment[i]
    return out


# What "constant" means for the invariance test: far below anything the loop can feel (the
# knots' derivatives come from finite differences with round-off of this order).
INVARIANCE_TOL = {"acc": 1e-6, "rate": 1e-7, "vel": 1e-7, "pose": 1e-9}


def invariant_stretches(traj: Trajectory, pipe: Pipe) -> np.ndarray:
    """Knot-wise flag: the nominal is a rigid constant-velocity translation there (and, in
    contact, along the pipe axis), so the closed loop is time-invariant."""
    tol = INVARIANCE_TOL
    still = (
        (np.abs(traj.a_W_R).max(1) < tol["acc"])
        & (np.abs(traj.omega_R).max(1) < tol["rate"])
        & (np.abs(traj.domega_R).max(1) < tol["acc"])
        & (np.abs(traj.dq_arm).max(1) < tol["rate"])
    )
    same = np.zeros(traj.n, dtype=bool)
    same[1:] = (
        (np.abs(np.diff(traj.v_W_R, axis=0)).max(1) < tol["vel"])
        & (np.abs(np.diff(traj.q_arm, axis=0)).max(1) < tol["pose"])
        & (np.abs(np.diff(traj.q_W_R, axis=0)).max(1) < tol["pose"])
        & (np.diff(traj.in_contact.astype(int)) == 0)
    )
    v = traj.v_W_R
    speed = np.linalg.norm(v, axis=1)
    along = np.abs(v @ pipe.axis_W) >= speed * (1.0 - 1e-9)
    return still & same & (~traj.in_contact | along)


def simulate(
    model: RobotModel,
    params: ControlParams,
    pipe: Pipe,
    friction: float,
    traj: Trajectory,
    q_link0: np.ndarray,
    control_rate_hz: float,
    physics_rate_hz: float,
    fast_forward: bool,
    scan_segments: np.ndarray,
    free_segments: np.ndarray,
    kernels: bool = True,
) -> CheckResult:
    """Fly ``traj`` in closed loop from its first knot (see the module); ``scan_segments``
    the segment ids of the scan, where the task tolerances apply, ``free_segments`` those
    where the probe must not touch anything.

    ``kernels`` (the default): the whole loop is one compiled kernel
    (:func:`.check_kernel.closed_loop`, the stack's controller kernel included); False runs
    the loop below on the Python laws and plant, the reference the kernel is tested against
    (tests/planning/test_check_kernel.py)."""
    dt_c = 1.0 / control_rate_hz
    n_sub = round(physics_rate_hz / control_rate_hz)
    dt_p = dt_c / n_sub
    t = np.arange(traj.t_s[0], traj.t_s[-1] + 0.5 * dt_c, dt_c)
    K = t.shape[0]
    ref = _sample_refs(traj, t)
    R_ref = quat_to_rot(ref["q_W_R"])
    R_I = quat_to_rot(ref["q_W_I"])
    inv = invariant_stretches(traj, pipe)
    # the end of the invariant stretch each control step is in (nan if none)
    kidx = np.clip(np.searchsorted(traj.t_s, t, side="right") - 1, 0, traj.n - 1)
    stretch_end = _stretch_ends(traj.t_s, inv)[kidx]

    plant = NominalPlant(model, pipe, friction, traj.p_W_R[0], R_ref[0], q_link0)
    plant.q_mot = list(model.J_AM_inv @ traj.q_arm[0])
    plant.set_hover(hover_speeds(model, R_ref[0], q_link0))
    arm = ArmJointLaw.from_model(params.arm, model)
    if kernels:
        return _simulate_kernel(
            model, params, traj, plant, arm, ref, R_ref, R_I, t, stretch_end, dt_c, n_sub,
            fast_forward, scan_segments, free_segments,
        )  # fmt: skip
    ctl = VehicleController(model, params)
    lo2, hi2 = model.u_min_hz2, model.u_max_hz2
    span2 = hi2 - lo2
    pE_ref = ref["p_W_E"].tolist()
    z_I = R_I[:, :, 2].tolist()
    in_c = ref["in_contact"]
    rec = {k: np.zeros(K) for k in ("gap", "perp", "track", "force", "margin")}
    sat = np.zeros(K, dtype=bool)
    skipped: list[tuple[float, float]] = []
    snap_t, snap = -math.inf, None
    k = 0
    steps = 0
    # the loop's lookups bound once (the same calls, in the same order)
    v_ref, a_ref, w_ref, dw_ref = ref["v_W_R"], ref["a_W_R"], ref["omega_R"], ref["domega_R"]
    pE_arr, qa_ref, dqa_ref = ref["p_W_E"], ref["q_arm"], ref["dq_arm"]
    in_c_list = [bool(x) for x in in_c]
    ctl_step, arm_command, plant_step = ctl.step, arm.command, plant.step
    margin_rec = rec["margin"]
    ends = stretch_end.tolist()
    isfinite, asarray = math.isfinite, np.array
    while k < K:
        R = asarray(plant.R).reshape(3, 3)
        tip = asarray(plant.tip_W) if steps else traj.p_W_E[0]
        vtip = asarray(plant.tip_v_W)
        q_meas = asarray(plant.q_motor_joint())
        contact_k = in_c_list[k]
        qa_k, dqa_k = qa_ref[k], dqa_ref[k]
        vr = VehicleRef(
            R_ref[k], v_ref[k], a_ref[k], w_ref[k], dw_ref[k], pE_arr[k], R_I[k], contact_k,
            qa_k, dqa_k, 1.0,  # the plan is flown in the air
        )  # fmt: skip
        out = ctl_step(dt_c, R, asarray(plant.w), asarray(plant.v), tip, vtip, q_meas, vr)
        v_mot = arm_command(qa_k, dqa_k, asarray(plant.q_mot))
        alloc = out.alloc
        w_cmd = alloc.w_hz.tolist()
        vm = v_mot.tolist()
        for _ in range(n_sub):
            plant_step(dt_p, w_cmd, vm)
        steps += n_sub
        sat[k] = alloc.saturated
        w_lo, w_hi = min(w_cmd), max(w_cmd)  # u = w^2 is monotone in w
        margin_rec[k] = min(w_lo * w_lo - lo2, hi2 - w_hi * w_hi) / span2
        _record(rec, k, plant, pE_ref[k], z_I[k], contact_k)
        # fast-forward on a settled invariant stretch
        if fast_forward and isfinite(ends[k]):
            state = _relative_state(plant, ctl, ref, k)
            if t[k] - snap_t >= SETTLE_WINDOW_S:
                if snap is not None and _settled(snap, state) and k > 0:
                    jump_to = stretch_end[k] - KEEP_BEFORE_END_S
                    if jump_to - t[k] >= MIN_SKIP_S:
                        k2 = int(np.searchsorted(t, jump_to))
                        dt_jump = t[k2] - t[k]
                        for i in range(3):  # the whole robot moves with the nominal
                            shift = ref["v_W_R"][k][i] * dt_jump
                            plant.p[i] += shift
                            plant.tip_W[i] += shift
                        for name in rec:
                            rec[name][k + 1 : k2 + 1] = rec[name][k]
                        sat[k + 1 : k2 + 1] = sat[k]
                        skipped.append((float(t[k]), float(t[k2])))
                        k = k2
                        snap_t, snap = -math.inf, None
                        continue
                snap_t, snap = t[k], state
        else:
            snap_t, snap = -math.inf, None
        k += 1
    return CheckResult(
        t_s=t,
        in_contact=ref["in_contact"].astype(bool),
        scan=np.isin(ref["segment"], scan_segments) & ref["in_contact"].astype(bool),
        free_space=np.isin(ref["segment"], free_segments),
        segment=ref["segment"],
        gap_m=rec["gap"],
        perpendicularity_rad=rec["perp"],
        tracking_m=rec["track"],
        force_n=rec["force"],
        saturated=sat,
        margin=rec["margin"],
        skipped_s=float(sum(b - a for a, b in skipped)),
        skipped=tuple(skipped),
        sim_steps=steps,
    )


def _simulate_kernel(
    model, params, traj, plant, arm, ref, R_ref, R_I, t, stretch_end, dt_c, n_sub,
    fast_forward, scan_segments, free_segments,
) -> CheckResult:  # fmt: skip
    """:func:`simulate`'s loop on the compiled kernels (see there)."""
    ctl = KernelController(model, params)  # warms the kernels up
    PC, PS = plant_kernel.pack_plant(plant)
    K = t.shape[0]
    REC = np.zeros((6, K))
    skipped = np.zeros((K, 2))
    f = np.ascontiguousarray
    n_skip, steps = check_kernel.closed_loop(
        t, f(R_ref.reshape(K, 9)), f(ref["p_W_R"]), f(ref["v_W_R"]), f(ref["a_W_R"]),
        f(ref["omega_R"]), f(ref["domega_R"]), f(ref["p_W_E"]), f(R_I.reshape(K, 9)),
        ref["in_contact"].astype(float), f(ref["q_arm"]), f(ref["dq_arm"]), f(stretch_end),
        ctl.P, ctl.S, ctl.X, ctl.O, ctl.Wk, ctl.T, check_kernel.pack_arm_law(arm), PC, PS,
        np.zeros(36), np.array(traj.p_W_E[0], dtype=float), float(dt_c), int(n_sub),
        bool(fast_forward), np.array([SETTLE_TOL[k] for k in _SETTLE_ORDER]),
        np.array([SETTLE_WINDOW_S, KEEP_BEFORE_END_S, MIN_SKIP_S]), REC, skipped,
        np.zeros(check_kernel.SNAP_SIZE), np.zeros(check_kernel.SNAP_SIZE),
    )  # fmt: skip
    sk = tuple((float(a), float(b)) for a, b in skipped[:n_skip])
    in_contact = ref["in_contact"].astype(bool)
    return CheckResult(
        t_s=t,
        in_contact=in_contact,
        scan=np.isin(ref["segment"], scan_segments) & in_contact,
        free_space=np.isin(ref["segment"], free_segments),
        segment=ref["segment"],
        gap_m=REC[check_kernel.R_GAP],
        perpendicularity_rad=REC[check_kernel.R_PERP],
        tracking_m=REC[check_kernel.R_TRACK],
        force_n=REC[check_kernel.R_FORCE],
        saturated=REC[check_kernel.R_SAT] != 0.0,
        margin=REC[check_kernel.R_MARGIN],
        skipped_s=float(sum(b - a for a, b in sk)),
        skipped=sk,
        sim_steps=int(steps),
    )


def _stretch_ends(t_s: np.ndarray, inv: np.ndarray) -> np.ndarray:
    """Per knot: the time its invariant stretch ends (nan outside stretches)."""
    out = np.full(t_s.shape, np.nan)
    i, n = 0, t_s.shape[0]
    while i < n:
        if not inv[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and inv[j + 1]:
            j += 1
        out[i : j + 1] = t_s[j]
        i = j + 1
    return out


def _record(rec, k, plant: NominalPlant, pE_ref, z_I, in_contact: bool) -> None:
    """The predicted figures of step k (scalar code, as the plant's)."""
    tip = plant.tip_W
    ex, ey, ez = pE_ref[0] - tip[0], pE_ref[1] - tip[1], pE_ref[2] - tip[2]
    rec["force"][k] = plant.force_n
    if in_contact:
        n = plant.n_out
        ax = plant.probe_axis_W()
        rec["gap"][k] = plant.gap_m
        cosang = -(ax[0] * n[0] + ax[1] * n[1] + ax[2] * n[2])
        rec["perp"][k] = math.acos(min(1.0, max(-1.0, cosang)))
        en = ex * z_I[0] + ey * z_I[1] + ez * z_I[2]
        tx, ty, tz = ex - en * z_I[0], ey - en * z_I[1], ez - en * z_I[2]
        rec["track"][k] = math.sqrt(tx * tx + ty * ty + tz * tz)
    else:
        rec["gap"][k] = 0.0
        rec["perp"][k] = 0.0
        rec["track"][k] = math.sqrt(ex * ex + ey * ey + ez * ez)


def _relative_state(plant: NominalPlant, ctl: VehicleController, ref, k: int) -> dict:
    return {
        "pos": np.concatenate(
            [
                np.array(plant.p) - ref["p_W_R"][k],
                np.array(plant.ql),
                np.array(plant.q_motor_joint()),
                ctl.position.state.sigma_W,
            ]
        ),
        "vel": np.concatenate([np.array(plant.v) - ref["v_W_R"][k], plant.dql, plant.v_mot]),
        "ang": np.concatenate([np.array(plant.R), plant.w, ctl.attitude.state.int_e_R]),
        "props": np.array(plant.props),
        # the disturbance observer's estimate (N) and momentum integral relative to the
        # nominal's (N s): part of the closed loop's state; out of contact also the estimate's
        # low-pass, whose value the next contact holds (in contact it is out of the loop)
        "obs": np.concatenate(
            [ctl.position.obs_d_W, _obs_momentum(ctl, ref, k)]
            + ([] if ref["in_contact"][k] else [ctl.position.obs_d_lp_W])
        ),
    }


def _obs_momentum(ctl: VehicleController, ref, k: int) -> np.ndarray:
    z = ctl.position.obs_z
    return np.zeros(3) if z is None else z - ctl.position.m11_kg * ref["v_W_R"][k]


def _settled(a: dict, b: dict) -> bool:
    return all(float(np.max(np.abs(a[k] - b[k]))) < SETTLE_TOL[k] for k in SETTLE_TOL)
