"""Collision-free motions away from the pipe: RRT-Connect with shortcutting (pure numpy).

Configurations are ``(p_W_R, R_W_R, q_arm)``; an edge moves every DoF on one parameter
exactly as :func:`flightstack.reference.generators.goto` will fly it (position and joints on
straight lines, attitude on the geodesic ``R0 exp(s log(R0^T R1))``), so what is checked is
what is flown. Sampled configurations keep the body level at the start's heading; the goal
(the pre-contact pose) may be tilted. A configuration is valid if the vehicle keeps
``min_clearance`` from the pipe and the ground, the arm's links ``min_link_clearance``, the
probe ``probe_clearance`` (it must not touch before the push along the normal), the joints
their margin, and the static input margin its minimum. Edges are checked every
``resolution`` (in the weighted metric ``|dp| + w_q |dq| + w_q |dangle|``).

Seeded (``numpy.random.Generator``): a plan is reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.feasibility import margin_of_u, rotor_u
from ..model.planar import ArmPlane, arm_points_R, static_wrench_batch
from ..model.robot_model import RobotModel
from ..model.so3 import exp_so3, log_so3
from .collision import Spheres, arm_spheres_R, spheres_clearance, vehicle_clearance
from .pipe import Pipe


@dataclass(frozen=True, eq=False)
class Config:
    p: np.ndarray  # (3,)
    R: np.ndarray  # (3, 3)
    q: np.ndarray  # (2,)


@dataclass(frozen=True)
class FreeSpaceLimits:
    min_clearance_m: float
    min_link_clearance_m: float
    probe_clearance_m: float
    joint_margin_rad: float
    min_input_margin: float


@dataclass(frozen=True)
class RrtSettings:
    seed: int
    max_iterations: int
    step_m: float  # largest extension, in the FreeSpace metric
    shortcut_rounds: int
    box_margin_m: float  # the sampling box: the start's and goal's hull grown by this


class FreeSpace:
    """Validity of configurations and edges for one scene."""

    def __init__(
        self,
        model: RobotModel,
        ap: ArmPlane,
        pipe: Pipe,
        spheres: Spheres,
        ground_z_m: float,
        probe_length_m: float,
        probe_radius_m: float,
        limits: FreeSpaceLimits,
        w_q: float,
        resolution_m: float,
    ):
        self.m, self.ap, self.pipe, self.spheres = model, ap, pipe, spheres
        self.ground_z_m, self.probe_length_m = ground_z_m, probe_length_m
        self.probe_radius_m = probe_radius_m
        self.lim, self.w_q = limits, w_q
        self.resolution_m = resolution_m  # edges are checked this far apart (metric above)
        self.checked = 0  # configurations checked (for the report)

    def problems(self, p: np.ndarray, R: np.ndarray, q: np.ndarray) -> dict[str, np.ndarray]:
        """Violation masks (N,) of N configurations, per constraint."""
        lim, m = self.lim, self.m
        self.checked += p.shape[0]
        clear, _, ground = vehicle_clearance(
            self.pipe, self.ground_z_m, self.spheres, p, R, exact_below_m=lim.min_clearance_m
        )
        pts = arm_points_R(self.ap, q)
        cen, rad = arm_spheres_R(self.ap, q, self.probe_length_m, pts=pts)
        cen_W = p[:, None, :] + np.matmul(cen, np.swapaxes(R, 1, 2))
        link, _ = spheres_clearance(self.pipe, cen_W, rad)
        tip_W = p + np.einsum("nij,nj->ni", R, pts["tip"])
        probe = self.pipe.signed_distance(tip_W) - self.probe_radius_m
        u = rotor_u(m, static_wrench_batch(m, self.ap, R, q, pts=pts))
        lo = m.q_min_rad + lim.joint_margin_rad
        hi = m.q_max_rad - lim.joint_margin_rad
        return {
            "clearance": clear < lim.min_clearance_m,
            "ground_clearance": ground < lim.min_clearance_m,
            "link_clearance": link < lim.min_link_clearance_m,
            "probe": probe < lim.probe_clearance_m,
            "joint_limits": np.any((q < lo) | (q > hi), axis=1),
            "input_margin": margin_of_u(m, u) < lim.min_input_margin,
        }

    def valid(self, p, R, q) -> np.ndarray:
        bad = np.zeros(p.shape[0], dtype=bool)
        for v in self.problems(p, R, q).values():
            bad |= v
        return ~bad

    def distance(self, a: Config, b: Config) -> float:
        ang = float(np.linalg.norm(log_so3(a.R.T @ b.R)))
        return float(np.linalg.norm(b.p - a.p) + self.w_q * (np.linalg.norm(b.q - a.q) + ang))

    def interpolate(self, a: Config, b: Config, s: np.ndarray):
        """Configurations (N,) along the edge a -> b at parameters s (as goto flies it)."""
        phi = log_so3(a.R.T @ b.R)
        R = a.R @ exp_so3(s[:, None] * phi)
        return a.p + s[:, None] * (b.p - a.p), R, a.q + s[:, None] * (b.q - a.q)

    def edge_free(self, a: Config, b: Config) -> bool:
        n = max(2, int(np.ceil(self.distance(a, b) / self.resolution_m)) + 1)
        return bool(self.valid(*self.interpolate(a, b, np.linspace(0.0, 1.0, n))).all())


def plan_free(
    fs: FreeSpace, start: Config, goal: Config, rrt: RrtSettings
) -> tuple[list[Config], dict]:
    """A collision-free path start -> goal (list of configurations, shortcut), and statistics.

    Returns ``([], stats)`` if none was found within ``max_iterations``; the caller names the
    failure (see :func:`why_blocked`).
    """
    rng = np.random.default_rng(rrt.seed)
    stats = {"iterations": 0, "nodes": 2, "direct": False}
    if fs.edge_free(start, goal):
        stats["direct"] = True
        return [start, goal], stats
    lo = np.minimum(start.p, goal.p) - rrt.box_margin_m
    hi = np.maximum(start.p, goal.p) + rrt.box_margin_m
    lo[2] = max(lo[2], fs.ground_z_m)
    q_lo = fs.m.q_min_rad + fs.lim.joint_margin_rad
    q_hi = fs.m.q_max_rad - fs.lim.joint_margin_rad
    level = start.R  # sampled nodes keep the start's (level) attitude
    nodes_a, nodes_b = [start], [goal]
    par_a, par_b = [None], [None]
    for it in range(rrt.max_iterations):
        stats["iterations"] = it + 1
        sample = Config(rng.uniform(lo, hi), level, rng.uniform(q_lo, q_hi))
        new = _extend(fs, nodes_a, par_a, sample, rrt.step_m)
        if new is not None:
            reached = _connect(fs, nodes_b, par_b, nodes_a[new], rrt.step_m)
            if reached is not None:
                path_a = _trace(nodes_a, par_a, new)
                path_b = _trace(nodes_b, par_b, reached)
                path = path_a + path_b[::-1][1:]  # the meeting node once
                if path[0] is not start:
                    path = path[::-1]
                stats["nodes"] = len(nodes_a) + len(nodes_b)
                return shortcut(fs, path, rng, rrt.shortcut_rounds), stats
        nodes_a, nodes_b, par_a, par_b = nodes_b, nodes_a, par_b, par_a
    stats["nodes"] = len(nodes_a) + len(nodes_b)
    return [], stats


def _nearest(fs: FreeSpace, nodes: list[Config], x: Config) -> int:
    P = np.array([n.p for n in nodes])
    Q = np.array([n.q for n in nodes])
    d = np.linalg.norm(P - x.p, axis=1) + fs.w_q * np.linalg.norm(Q - x.q, axis=1)
    return int(np.argmin(d))


def _steer(fs: FreeSpace, a: Config, b: Config, step: float) -> Config:
    d = fs.distance(a, b)
    if d <= step:
        return b
    p, R, q = fs.interpolate(a, b, np.array([step / d]))
    return Config(p[0], R[0], q[0])


def _extend(fs, nodes, parents, target: Config, step: float) -> int | None:
    i = _nearest(fs, nodes, target)
    new = _steer(fs, nodes[i], target, step)
    if not fs.edge_free(nodes[i], new):
        return None
    nodes.append(new)
    parents.append(i)
    return len(nodes) - 1


def _connect(fs, nodes, parents, target: Config, step: float) -> int | None:
    while True:
        k = _extend(fs, nodes, parents, target, step)
        if k is None:
            return None
        if fs.distance(nodes[k], target) < 1e-9:
            nodes[k] = target
            return k


def _trace(nodes, parents, k) -> list[Config]:
    out = []
    while k is not None:
        out.append(nodes[k])
        k = parents[k]
    return out[::-1]


def shortcut(fs: FreeSpace, path: list[Config], rng, rounds: int) -> list[Config]:
    """Random shortcutting: replace a stretch by a straight edge when it is free."""
    path = list(path)
    for _ in range(rounds):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i < 2:
            continue
        if fs.edge_free(path[i], path[j]):
            path = path[: i + 1] + path[j:]
    return path


def why_blocked(fs: FreeSpace, c: Config) -> list[str]:
    """The constraints a single configuration violates (for error messages)."""
    probs = fs.problems(c.p[None], c.R[None], c.q[None])
    return [k for k, v in probs.items() if v[0]]
