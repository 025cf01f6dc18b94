"""The contact path as continuous functions, and the pieces of the plan built from it.

:class:`ContactPath` turns the redundancy stages into the free DoFs along each piece of the
raster (a constant on a rigid pass; a smoothed spline elsewhere) and rebuilds, for any path
parameter, the exact configuration (perpendicular, tip at the planned depth): the
reconstruction functions the time parametrisation (:mod:`.timing`) samples. The pushes along
the normal (on at the start, off at the end) use the first and last configuration of the
path. The free-space helpers turn RRT paths into timed parts with the generators' ``goto``.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.interpolate import CubicSpline

from ..model.arm import ee_pose_W
from ..model.planar import ArmPlane, arm_points_R
from ..model.robot_model import RobotModel
from ..model.so3 import quat_to_rot, rot_to_quat
from ..reference.generators import MotionLimits, Waypoint, goto
from ..reference.trajectory import Trajectory
from .configuration import configurations, pitch_for_frozen_arm
from .freespace import Config
from .path import PathSamples, Piece, samples_at
from .pipe import Pipe
from .redundancy import Resolution
from .timing import Part


class ContactPath:
    """The raster's pieces with the free DoFs chosen along them."""

    def __init__(
        self,
        ap: ArmPlane,
        R0: np.ndarray,
        pipe: Pipe,
        pieces: list[Piece],
        depth_m: float,
        standoff_m: float,
        axial_passes: bool,
        frozen_q: np.ndarray | None = None,
    ):
        self.ap, self.R0, self.pipe, self.pieces = ap, R0, pipe, pieces
        self.depth, self.standoff = depth_m, standoff_m
        self.axial_passes = axial_passes
        self.frozen = frozen_q
        lengths = np.array([pc.length_m(pipe) for pc in pieces])
        self.u_start = np.concatenate([[0.0], np.cumsum(lengths)])
        self.piece_fn: list = []

    @property
    def length_m(self) -> float:
        return float(self.u_start[-1])

    def rigid_piece(self, i: int) -> bool:
        """An axial pass is flown as a rigid translation (one configuration): the pipe is
        invariant along it, so is the closed loop (see :mod:`.check`)."""
        return self.pieces[i].kind == "pass" and self.axial_passes

    def set_stages(self, stages: PathSamples, res: Resolution, width: float) -> None:
        """The free DoFs along each piece: a constant on a rigid pass; elsewhere the stages'
        values (the corner before included) smoothed over ``width`` with the ends held
        (:func:`smooth_pinned`), through a cubic spline with zero slope at both ends (the
        motion stops at every corner, so the configuration may turn there)."""
        x = np.stack([res.rho, res.pitch, res.q1], axis=1)
        self.stage_values = x
        self.piece_fn = []
        for i in range(len(self.pieces)):
            idx = np.flatnonzero(stages.piece == i)
            if i > 0:
                idx = np.concatenate([[idx[0] - 1], idx])
            if self.rigid_piece(i):
                value = x[idx[-1]].copy()
                self.piece_fn.append(lambda u, v=value: np.broadcast_to(v, (u.shape[0], 3)))
                continue
            u, xi = stages.u_m[idx], x[idx].copy()
            if width > 0.0 and idx.size > 2:
                xi = smooth_pinned(u, xi, width)
            spl = CubicSpline(u, xi, axis=0, bc_type="clamped")
            lo, hi = u[0], u[-1]
            self.piece_fn.append(lambda q, f=spl, lo=lo, hi=hi: f(np.clip(q, lo, hi)))

    def free_dofs(self, i: int, u: np.ndarray, n_in: np.ndarray) -> tuple[np.ndarray, ...]:
        x = self.piece_fn[i](u)
        if self.frozen is not None:
            pitch = pitch_for_frozen_arm(self.ap, self.R0, n_in, self.frozen)
            return x[:, 0], pitch, np.full(u.shape, self.frozen[0])
        return x[:, 0], x[:, 1], x[:, 2]

    def configs(self, tip, n_in, rho, pitch, q1) -> dict[str, np.ndarray]:
        c = configurations(self.ap, self.R0, tip, n_in, rho[:, None], pitch[:, None], q1[:, None])
        R = c["R"][:, 0, 0]
        q = c["q"][:, 0, 0, 0]
        pts = arm_points_R(self.ap, q)
        return {
            "p": c["p"][:, 0, 0, 0],
            "R": R,
            "q": q,
            "tip": tip,
            "z_E": np.einsum("nij,nj->ni", R, pts["z_E"]),
        }

    def piece_recon(self, i: int):
        pc: Piece = self.pieces[i]
        u0 = float(self.u_start[i])

        def recon(sigma: np.ndarray) -> dict:
            s, th = pc.at(self.pipe, sigma)
            smp = samples_at(
                self.pipe, None, u0 + sigma, s, th, pc.tangent_W(self.pipe, th), self.depth
            )
            out = self.configs(smp.tip_W, smp.n_in_W, *self.free_dofs(i, smp.u_m, smp.n_in_W))
            n = sigma.shape[0]
            out.update(
                n_in=smp.n_in_W, t_W=smp.t_W, depth=np.full(n, self.depth),
                piece=np.full(n, i), u=smp.u_m,
            )  # fmt: skip
            return out

        return recon

    def normal_recon(self, u: float, outward: bool):
        """The push along the normal at path position ``u`` (``outward``: the take-off)."""
        i = int(
            np.clip(np.searchsorted(self.u_start, u, side="right") - 1, 0, len(self.pieces) - 1)
        )
        pc = self.pieces[i]
        s, th = pc.at(self.pipe, np.array([u - self.u_start[i]]))
        n_out = self.pipe.outward_normal_W(th)[0]
        surf = self.pipe.surface_point_W(s, th)[0]
        standoff = self.standoff
        L = standoff + self.depth
        free = self.free_dofs(i, np.array([u]), -n_out[None])

        def recon(sigma: np.ndarray) -> dict:
            n = sigma.shape[0]
            depth = (self.depth - sigma) if outward else (sigma - standoff)
            tip = surf[None] - depth[:, None] * n_out[None]
            n_in = np.broadcast_to(-n_out, (n, 3))
            out = self.configs(tip, np.ascontiguousarray(n_in), *(np.full(n, f[0]) for f in free))
            out.update(
                n_in=np.ascontiguousarray(n_in), t_W=np.zeros((n, 3)), depth=depth,
                piece=np.full(n, -1), u=np.full(n, u),
            )  # fmt: skip
            return out

        recon.length = L
        return recon

    def push_recon(self, u: float):
        return self.normal_recon(u, outward=False)

    def takeoff_recon(self, u: float):
        return self.normal_recon(u, outward=True)


def smooth_pinned(u: np.ndarray, x: np.ndarray, width: float) -> np.ndarray:
    """Penalised least squares along ``u``: ``min sum du (y - x)^2 + width^4 sum du (y'')^2``
    with ``y`` equal to ``x`` at both ends and flat there (mirrored neighbours), per column."""
    n = u.shape[0]
    h = np.diff(u)
    du = np.gradient(u)
    D = np.zeros((n, n))
    for k in range(n):  # second difference on the non-uniform grid, mirrored at the ends
        hl = h[k - 1] if k > 0 else h[0]
        hr = h[k] if k < n - 1 else h[-1]
        left, right = (k - 1 if k > 0 else 1), (k + 1 if k < n - 1 else n - 2)
        D[k, left] += 2.0 / (hl * (hl + hr))
        D[k, right] += 2.0 / (hr * (hl + hr))
        D[k, k] -= 2.0 / (hl * hr)
    W = np.diag(du)
    A = W + width**4 * D.T @ W @ D
    b = W @ x
    free = np.arange(1, n - 1)
    y = x.copy()
    rhs = b[free] - A[np.ix_(free, [0, n - 1])] @ x[[0, n - 1]]
    y[free] = np.linalg.solve(A[np.ix_(free, free)], rhs)
    return y


def free_knot(model: RobotModel, c: Config) -> dict:
    """One still knot of a free-space configuration (for the holds)."""
    p_E, R_E = ee_pose_W(model, c.p, c.R, c.q)
    return {
        "p": c.p, "R": c.R, "q": c.q, "tip": p_E, "z_E": R_E[:, 2], "n_in": np.zeros(3),
        "depth": np.nan, "in_contact": False, "piece": -1, "u": np.nan,
    }  # fmt: skip


def goto_chain(
    model: RobotModel, path: list[Config], lim: MotionLimits, hz: float, sid: int
) -> Part:
    """The free-space path flown rest-to-rest from waypoint to waypoint (the generators'
    ``goto``: the motion the RRT checked)."""
    legs = []
    for a, b in itertools.pairwise(path):
        wa = Waypoint(a.p, rot_to_quat(a.R), a.q)
        wb = Waypoint(b.p, rot_to_quat(b.R), b.q)
        legs.append(goto(model, wa, wb, lim, hz, sid))
    return goto_part(legs, sid)


def goto_part(legs: list[Trajectory], sid: int) -> Part:
    """One part from consecutive ``goto`` legs (each leg's first knot, the previous end,
    dropped)."""
    ts, cols = [], {n: [] for n in ("p_W_R", "v_W_R", "a_W_R", "q_W_R", "omega_R", "domega_R",
                                     "q_arm", "dq_arm", "p_W_E", "q_W_E")}  # fmt: skip
    t_end = 0.0
    for j, tr in enumerate(legs):
        sl = slice(0 if j == 0 else 1, None)
        ts.append(tr.t_s[sl] - tr.t_s[0] + t_end)
        for n in cols:
            cols[n].append(getattr(tr, n)[sl])
        t_end = float(ts[-1][-1])
    c = {n: np.concatenate(v) for n, v in cols.items()}
    n = c["p_W_R"].shape[0]
    return Part(
        t=np.concatenate(ts),
        p=c["p_W_R"], v=c["v_W_R"], a=c["a_W_R"], R=quat_to_rot(c["q_W_R"]),
        omega=c["omega_R"], domega=c["domega_R"], q=c["q_arm"], dq=c["dq_arm"],
        tip=c["p_W_E"], z_E=quat_to_rot(c["q_W_E"])[:, :, 2], n_in=np.zeros((n, 3)),
        t_W=np.zeros((n, 3)), depth=np.full(n, np.nan), in_contact=np.zeros(n, dtype=bool),
        segment=sid, piece=np.full(n, -1), u=np.full(n, np.nan),
    )  # fmt: skip
