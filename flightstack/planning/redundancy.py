"""Global redundancy resolution over the whole contact path: a dynamic program (pure numpy).

Every path stage gets a grid of exactly perpendicular candidate configurations over the three
free DoFs (:mod:`.configuration`), checked against the hard constraints (joint limits link and
servo side, propeller input margin, clearances) and scored (margin, manipulability, energy,
clearance, wake, smoothness between stages). The least-cost path through the stages, coarse
then fine, is globally optimal on the grid; a stage with no feasible candidate raises, naming
the constraint that excludes the most. The constraints and the cost: docs/planning.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..model.elastic import motor_side_joints
from ..model.feasibility import margin_of_u, rotor_u
from ..model.planar import (
    ArmPlane,
    arm_gravity_torque,
    arm_points_R,
    manipulability,
    static_wrench_batch,
)
from ..model.robot_model import RobotModel
from .collision import (
    Spheres,
    arm_and_wake,
    arm_spheres_R,
    spheres_clearance,
    vehicle_clearance,
    wake_intrusion,
)
from .configuration import configurations, pitch_for_frozen_arm
from .errors import PlanningError, Where
from .path import PathSamples
from .pipe import Pipe

U_REF_M = 0.01  # stage weights and smoothness are per centimetre of path
_CHUNK = 6000  # candidates evaluated at once (memory ~ chunk x spheres x 3 doubles)


@dataclass(frozen=True, eq=False)
class Scene:
    """What the planner knows of the robot and the site."""

    model: RobotModel
    ap: ArmPlane
    pipe: Pipe
    R0: np.ndarray  # (3, 3) level frame, arm plane across the pipe axis
    spheres: Spheres
    ground_z_m: float
    probe_length_m: float  # the tool's last part, allowed to touch
    friction: float  # Coulomb coefficient assumed for the tip on the pipe
    prop_radius_m: float
    wake_length_m: float  # propeller wakes kept off the pipe this far (a soft cost)


@dataclass(frozen=True)
class Requirements:
    min_input_margin: float
    min_clearance_m: float
    min_link_clearance_m: float
    joint_margin_rad: float


@dataclass(frozen=True)
class Preferences:
    w_margin: float
    w_manipulability: float
    w_energy: float
    w_clearance: float
    clearance_soft_m: float
    w_smooth: float
    w_wake: float


@dataclass(frozen=True)
class Grid:
    rho_max_rad: float
    rho_step_rad: float
    pitch_max_rad: float
    pitch_step_rad: float
    q1_step_rad: float
    refine: int  # the fine grid's step is the coarse step / refine


@dataclass(frozen=True, eq=False)
class StageLoads:
    """Per-stage contact forces: for the margin (the spring force at the planned depth, the
    conservative one) and for the deflection compensation (the expected steady push)."""

    f_margin_n: np.ndarray  # (S,)
    f_expected_n: np.ndarray  # (S,)
    # (S,) bool: the margin must also hold without contact (the first and last stages: the
    # pre- and post-contact poses; the margin is concave in the force, so both ends of the
    # push along the normal cover it)
    unloaded: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Evaluated:
    """Candidates of S stages on a grid (..., A, B, C) with their figures."""

    R: np.ndarray
    q: np.ndarray  # link side
    q_motor: np.ndarray  # servo side (joint coordinates)
    p: np.ndarray
    margin: np.ndarray
    clearance: np.ndarray
    link_clearance: np.ndarray
    ground: np.ndarray
    manip: np.ndarray
    energy: np.ndarray
    violations: dict[str, np.ndarray]  # constraint -> violated mask
    cost: np.ndarray  # +inf where infeasible

    @property
    def feasible(self) -> np.ndarray:
        return np.isfinite(self.cost)


def tip_forces_W(scene: Scene, samples: PathSamples, f_n: np.ndarray) -> np.ndarray:
    """Force of the surface on the tip (S, 3): ``f_n`` outward plus friction against motion."""
    return f_n[:, None] * (-samples.n_in_W) - scene.friction * f_n[:, None] * samples.t_W


def evaluate(
    scene: Scene,
    req: Requirements,
    pref: Preferences,
    samples: PathSamples,
    loads: StageLoads,
    rho: np.ndarray,
    pitch: np.ndarray,
    q1: np.ndarray,
    prune: bool = True,
    kernels: bool = True,
) -> Evaluated:
    """Every candidate of every stage (see :func:`.configuration.configurations` for shapes).

    With ``prune``, the clearances (the costly part) are computed only for the candidates
    inside the joint limits with enough input margin; the others get NaN clearances (their
    violation masks then say nothing about clearance).

    ``kernels`` (the default): the clearances and the wake intrusion on the compiled loops
    of :mod:`.collision_kernel`; False: the numpy reference (the same figures to rounding,
    tests/planning/test_collision_kernel.py).
    """
    m, ap = scene.model, scene.ap
    c = configurations(ap, scene.R0, samples.tip_W, samples.n_in_W, rho, pitch, q1)
    S, A, B, C = shape = c["p"].shape[:4]
    R = np.broadcast_to(c["R"][:, :, :, None], (S, A, B, C, 3, 3))
    r_index = np.broadcast_to(np.arange(S * A * B).reshape(S, A, B, 1), shape)
    q, p = c["q"], c["p"]
    # the joints do not depend on rho, the attitude not on q1: what depends on one only is
    # computed once and broadcast (the same values, element by element)
    q_b = q[:, :1]  # (S, 1, B, C, 2)
    R_b = c["R"][:, :, :, None]  # (S, A, B, 1, 3, 3)
    pts = arm_points_R(ap, q_b)
    f_marg = tip_forces_W(scene, samples, loads.f_margin_n)[:, None, None, None]
    f_exp = (-loads.f_expected_n[:, None] * samples.n_in_W)[:, None, None, None]
    u = rotor_u(m, static_wrench_batch(m, ap, R_b, q_b, f_marg, pts))
    margin = margin_of_u(m, u)
    if loads.unloaded is not None and loads.unloaded.any():
        free = margin_of_u(m, rotor_u(m, static_wrench_batch(m, ap, R_b, q_b, None, pts)))
        margin = np.where(loads.unloaded[:, None, None, None], np.minimum(margin, free), margin)
    q_motor = motor_side_joints(m, q, arm_gravity_torque(ap, R_b, q_b, f_exp, pts))
    lo, hi = m.q_min_rad + req.joint_margin_rad, m.q_max_rad - req.joint_margin_rad
    joint_bad = np.any((q < lo) | (q > hi) | (q_motor < lo) | (q_motor > hi), axis=-1)
    margin_bad = margin < req.min_input_margin
    todo = ~(joint_bad | margin_bad) if prune else np.ones(shape, dtype=bool)
    clear, ground, link, wake = (np.full(shape, np.nan) for _ in range(4))
    sel = np.flatnonzero(todo.ravel())
    if sel.size:
        flat_p = p.reshape(-1, 3)[sel]
        ri = r_index.reshape(-1)[sel]
        exact = max(req.min_clearance_m, pref.clearance_soft_m)
        cl, _, gr = vehicle_clearance(
            scene.pipe, scene.ground_z_m, scene.spheres, flat_p, c["R"], exact, ri, kernels
        )
        sub = {k: np.broadcast_to(v, (*shape, 3)).reshape(-1, 3)[sel] for k, v in pts.items()}
        if kernels:
            lk, wk = arm_and_wake(
                scene.pipe, m, scene.probe_length_m, scene.prop_radius_m, scene.wake_length_m,
                flat_p, c["R"].reshape(-1, 3, 3), ri, sub,
            )  # fmt: skip
        else:
            cen, rad = arm_spheres_R(ap, None, scene.probe_length_m, pts=sub)
            Rs = c["R"].reshape(-1, 3, 3)[ri]
            cen_W = flat_p[:, None, :] + np.matmul(cen, Rs.swapaxes(1, 2))
            lk, _ = spheres_clearance(scene.pipe, cen_W, rad)
            wk = wake_intrusion(
                scene.pipe, m, scene.prop_radius_m, scene.wake_length_m, flat_p, c["R"], ri
            )
        for arr, val in ((clear, cl), (ground, gr), (link, lk), (wake, wk)):
            arr.reshape(-1)[sel] = val
    manip = np.broadcast_to(manipulability(ap, q_b), shape)
    u_ref = rotor_u(m, static_wrench_batch(m, ap, np.eye(3), np.zeros(2)))
    energy = (np.maximum(u, 0.0) ** 1.5).sum(axis=-1) / (u_ref**1.5).sum()
    with np.errstate(invalid="ignore"):
        violations = {
            "joint_limits": joint_bad,
            "input_margin": margin_bad,
            "clearance": ~(clear >= req.min_clearance_m),
            "link_clearance": ~(link >= req.min_link_clearance_m),
            "ground_clearance": ~(ground >= req.min_clearance_m),
        }
    bad = np.zeros(shape, dtype=bool)
    for v in violations.values():
        bad |= v
    # the vehicle's clearance only: the links next to the probe are near the pipe by design
    soft = np.maximum(0.0, pref.clearance_soft_m - np.nan_to_num(clear, nan=1e9))
    soft /= pref.clearance_soft_m
    cost = (
        -pref.w_margin * margin
        - pref.w_manipulability * manip
        + pref.w_energy * energy
        + pref.w_clearance * soft**2
        + pref.w_wake * np.nan_to_num(wake, nan=0.0) ** 2
    )
    cost = np.where(bad, np.inf, cost)
    return Evaluated(R, q, q_motor, p, margin, clear, link, ground, manip, energy, violations, cost)


def evaluate_chunked(
    scene, req, pref, samples: PathSamples, loads: StageLoads, rho, pitch, q1, prune=True
):
    """:func:`evaluate` over the stages in chunks (bounded memory); arrays concatenated."""
    per_stage = np.shape(rho)[-1] * np.shape(pitch)[-1] * np.shape(q1)[-1]
    step = max(1, _CHUNK // per_stage)
    parts = []
    for a in range(0, samples.n, step):
        sl = slice(a, min(samples.n, a + step))
        sub = _subset(samples, sl)
        ld = _loads_subset(loads, sl)
        args = [x[sl] if np.ndim(x) == 2 else x for x in (rho, pitch, q1)]
        parts.append(evaluate(scene, req, pref, sub, ld, *args, prune=prune))
    fields = {}
    for name in ("R", "q", "q_motor", "p", "margin", "clearance", "link_clearance", "ground"):
        fields[name] = np.concatenate([getattr(e, name) for e in parts])
    for name in ("manip", "energy", "cost"):
        fields[name] = np.concatenate([getattr(e, name) for e in parts])
    viol = {k: np.concatenate([e.violations[k] for e in parts]) for k in parts[0].violations}
    return Evaluated(violations=viol, **fields)


def _loads_subset(ld: StageLoads, sl) -> StageLoads:
    un = None if ld.unloaded is None else ld.unloaded[sl]
    return StageLoads(ld.f_margin_n[sl], ld.f_expected_n[sl], un)


def _subset(s: PathSamples, sl) -> PathSamples:
    return PathSamples(
        s.piece[sl], s.u_m[sl], s.s_m[sl], s.theta_rad[sl], s.tip_W[sl], s.n_in_W[sl], s.t_W[sl]
    )


@dataclass(frozen=True, eq=False)
class Resolution:
    """The chosen free DoFs per stage and their figures."""

    rho: np.ndarray  # (S,)
    pitch: np.ndarray  # (S,)
    q1: np.ndarray  # (S,)
    margin: np.ndarray  # (S,) at the chosen candidate
    clearance: np.ndarray
    link_clearance: np.ndarray
    manip: np.ndarray
    total_cost: float
    n_candidates: int  # per stage on the coarse grid


def _stage_weights(u: np.ndarray) -> np.ndarray:
    du = np.diff(u)
    w = np.zeros_like(u)
    w[:-1] += 0.5 * du
    w[1:] += 0.5 * du
    return w / U_REF_M


def _explain(ev: Evaluated, k: int, req: Requirements) -> tuple[str, str]:
    """The binding constraint at stage k: the one whose relaxation would admit the most
    candidates, with its best value among those."""
    names = list(ev.violations)
    masks = {n: ev.violations[n][k] for n in names}
    total = masks[names[0]].size
    counts = {n: int(m.sum()) for n, m in masks.items()}
    best, best_n = None, 0
    for n in names:
        others = np.zeros_like(masks[n])
        for o in names:
            if o != n:
                others |= masks[o]
        admitted = int((~others).sum())
        if admitted > best_n:
            best, best_n = n, admitted
    summary = ", ".join(f"{n} excludes {c}" for n, c in counts.items() if c)
    if best is None:
        return "joint_limits" if counts["joint_limits"] == total else max(
            counts, key=counts.get
        ), f"no candidate of {total} passes; several constraints together: {summary}"
    others = np.zeros_like(masks[best])
    for o in names:
        if o != best:
            others |= masks[o]
    value = {
        "input_margin": (ev.margin[k], req.min_input_margin, "", 3),
        "clearance": (ev.clearance[k], req.min_clearance_m, " m", 3),
        "link_clearance": (ev.link_clearance[k], req.min_link_clearance_m, " m", 3),
        "ground_clearance": (ev.ground[k], req.min_clearance_m, " m", 3),
    }.get(best)
    text = f"0 of {total} candidate configurations pass ({summary})"
    if value is not None:
        arr, need, unit, nd = value
        text += (
            f"; relaxing {best} would admit {best_n}, the best of which has "
            f"{arr[~others].max():.{nd + 1}f}{unit} (required {need:.{nd}f}{unit})"
        )
    return best, text


def _coarse_dp(cost_w: np.ndarray, u: np.ndarray, steps: np.ndarray, w_s: float):
    """Trellis over (S, A, B, C) with moves into stage k of at most ``steps[k]`` (S, 3) grid
    steps, one step costing ``w_s`` per centimetre; returns (indices (S, 3), total cost) or
    (the stage where every path dies, None).

    The move cost is a sum over the dimensions, so the minimum over the box of moves is taken
    one dimension after the other (a separable min-convolution): exact, and 3 + 3 + 5 array
    passes per stage instead of 3 x 3 x 5.
    """
    S = cost_w.shape[0]
    dims = cost_w.shape[1:]
    back = [np.zeros((S, *dims), dtype=np.int8) for _ in dims]
    acc = cost_w[0].copy()
    for k in range(1, S):
        du = max(u[k] - u[k - 1], 1e-9) / U_REF_M
        cur = acc
        for d, kd in enumerate(steps[k]):
            if kd == 0:
                continue
            best = cur.copy()
            arg = np.zeros(dims, dtype=np.int8)
            for o in range(-kd, kd + 1):
                if o == 0:
                    continue
                shifted = np.full(dims, np.inf)
                dst = [slice(None)] * 3
                src = [slice(None)] * 3
                if o > 0:  # state i comes from i - o
                    dst[d], src[d] = slice(o, None), slice(None, -o)
                else:
                    dst[d], src[d] = slice(None, o), slice(-o, None)
                shifted[tuple(dst)] = cur[tuple(src)]
                cand = shifted + w_s * o * o / du
                better = cand < best
                best = np.where(better, cand, best)
                arg = np.where(better, o, arg)
            back[d][k] = arg
            cur = best
        acc = cur + cost_w[k]
        if not np.isfinite(acc).any():
            return k, None
    idx = np.zeros((S, 3), dtype=int)
    flat = int(np.argmin(acc))
    state = np.array(np.unravel_index(flat, dims))
    total = float(acc.flat[flat])
    for k in range(S - 1, -1, -1):
        idx[k] = state
        if k > 0:
            for d in reversed(range(3)):
                if steps[k][d]:
                    state[d] -= back[d][k][tuple(state)]
    return idx, total


def _dense_dp(
    cost_w: np.ndarray, x: np.ndarray, u: np.ndarray, scales: np.ndarray, w_s: float, rigid
):
    """Trellis over (S, M) states with values x (S, M, 3), every transition allowed; a move
    of one coarse step (``scales``) per centimetre costs ``w_s``, as in :func:`_coarse_dp`."""
    S, M = cost_w.shape
    acc = cost_w[0].copy()
    back = np.zeros((S, M), dtype=np.int32)
    for k in range(1, S):
        du = max(u[k] - u[k - 1], 1e-9) / U_REF_M
        d = ((x[k][:, None, :] - x[k - 1][None, :, :]) / scales) ** 2
        trans = acc[None, :] + w_s * d.sum(-1) / du
        if rigid[k]:  # the same configuration as the previous stage (same grid there)
            trans = np.where(np.eye(M, dtype=bool), trans, np.inf)
        j = np.argmin(trans, axis=1)
        back[k] = j
        acc = trans[np.arange(M), j] + cost_w[k]
        if not np.isfinite(acc).any():
            return k, None
    idx = np.zeros(S, dtype=int)
    idx[-1] = int(np.argmin(acc))
    total = float(acc[idx[-1]])
    for k in range(S - 1, 0, -1):
        idx[k - 1] = back[k][idx[k]]
    return idx, total


def resolve(
    scene: Scene,
    req: Requirements,
    pref: Preferences,
    grid: Grid,
    samples: PathSamples,
    loads: StageLoads,
    where_of: Callable[[int], Where],
    frozen_q: np.ndarray | None = None,
    rigid: np.ndarray | None = None,
) -> Resolution:
    """The globally best grid path of free DoFs over the stages (see the module).

    ``frozen_q``: the arm held at these joints (the comparison without the arm's
    redundancy): the pitch is then imposed by the normal and only ``rho`` is free.
    ``rigid`` (S,) bool: stage k must keep stage k-1's free DoFs (the inside of an axial
    pass, flown as a rigid translation: one configuration feasible over the whole pass).
    Raises :class:`PlanningError` naming the binding constraint and the stage.
    """
    m = scene.model
    nr = round(grid.rho_max_rad / grid.rho_step_rad)
    rho = np.arange(-nr, nr + 1) * grid.rho_step_rad
    if frozen_q is None:
        npch = round(grid.pitch_max_rad / grid.pitch_step_rad)
        pitch = np.arange(-npch, npch + 1) * grid.pitch_step_rad
        # strictly inside the margin by half a fine step: the fine grid and the spline
        # through the stages must not step over it
        inset = req.joint_margin_rad + 0.5 * grid.q1_step_rad / max(grid.refine, 1)
        q1 = np.arange(m.q_min_rad[0] + inset, m.q_max_rad[0] - inset + 1e-9, grid.q1_step_rad)
    else:
        pitch = pitch_for_frozen_arm(scene.ap, scene.R0, samples.n_in_W, frozen_q)[:, None]
        q1 = np.array([float(frozen_q[0])])
    ev = evaluate_chunked(scene, req, pref, samples, loads, rho, pitch, q1)
    w_stage = _stage_weights(samples.u_m)
    cost_w = ev.cost * w_stage[:, None, None, None]
    cost_w = np.where(np.isfinite(ev.cost), cost_w, np.inf)
    _fail_if_empty(scene, req, pref, samples, loads, ev, (rho, pitch, q1), where_of)
    rigid = np.zeros(samples.n, dtype=bool) if rigid is None else np.asarray(rigid)
    free_steps = (1, 1 if frozen_q is None else 0, 2 if frozen_q is None else 0)
    steps = np.where(rigid[:, None], 0, np.array(free_steps)[None, :])
    idx, total = _coarse_dp(cost_w, samples.u_m, steps, pref.w_smooth)
    if total is None:
        raise PlanningError(
            "continuity",
            where_of(int(idx)),
            "every configuration feasible here needs a jump from the previous sample's "
            "(the feasible sets do not connect); try a finer grid or a shorter region",
        )
    S = samples.n
    k_ = np.arange(S)
    x = np.stack(
        [
            rho[idx[:, 0]],
            np.take_along_axis(np.broadcast_to(pitch, (S, pitch.shape[-1])), idx[:, 1:2], 1)[:, 0],
            q1[idx[:, 2]],
        ],
        axis=-1,
    )
    n_coarse = int(np.prod(ev.cost.shape[1:]))
    if grid.refine > 1:
        x, total, ev_f, j = _refine(
            scene, req, pref, grid, samples, loads, x, frozen_q, w_stage, rigid
        )
        pick = lambda a: a.reshape(S, -1)[k_, j]  # noqa: E731
        fig = ev_f
    else:
        flat = np.ravel_multi_index(idx.T, ev.cost.shape[1:])
        pick = lambda a: a.reshape(S, -1)[k_, flat]  # noqa: E731
        fig = ev
    return Resolution(
        rho=x[:, 0],
        pitch=x[:, 1],
        q1=x[:, 2],
        margin=pick(fig.margin),
        clearance=pick(fig.clearance),
        link_clearance=pick(fig.link_clearance),
        manip=pick(fig.manip),
        total_cost=total,
        n_candidates=n_coarse,
    )


def _refine(scene, req, pref, grid: Grid, samples, loads, x, frozen_q, w_stage, rigid):
    r = grid.refine
    j = np.arange(-(r - 1), r) / r  # within one coarse step either side
    rho = x[:, 0:1] + j * grid.rho_step_rad
    if frozen_q is None:
        pitch = x[:, 1:2] + j * grid.pitch_step_rad
        q1 = x[:, 2:3] + j * grid.q1_step_rad
    else:
        pitch, q1 = x[:, 1:2], x[:, 2:3]
    ev = evaluate_chunked(scene, req, pref, samples, loads, rho, pitch, q1)
    S = samples.n
    vals = np.stack(
        np.broadcast_arrays(rho[:, :, None, None], pitch[:, None, :, None], q1[:, None, None, :]),
        axis=-1,
    ).reshape(S, -1, 3)
    cost_w = np.where(np.isfinite(ev.cost), ev.cost * w_stage[:, None, None, None], np.inf).reshape(
        S, -1
    )
    scales = np.array([grid.rho_step_rad, grid.pitch_step_rad, grid.q1_step_rad])
    idx, total = _dense_dp(cost_w, vals, samples.u_m, scales, pref.w_smooth, rigid)
    if total is None:  # cannot happen: the coarse path is on the fine grid
        raise RuntimeError("refinement lost the coarse path")
    return vals[np.arange(S), idx], total, ev, idx


def _fail_if_empty(scene, req, pref, samples, loads, ev: Evaluated, grids, where_of) -> None:
    any_ok = ev.feasible.reshape(ev.cost.shape[0], -1).any(axis=1)
    if any_ok.all():
        return
    k = int(np.flatnonzero(~any_ok)[0])
    one = _subset(samples, slice(k, k + 1))
    ld = _loads_subset(loads, slice(k, k + 1))
    args = [g[k : k + 1] if np.ndim(g) == 2 else g for g in grids]
    full = evaluate(scene, req, pref, one, ld, *args, prune=False)
    constraint, text = _explain(full, 0, req)
    raise PlanningError(constraint, where_of(k), text)
