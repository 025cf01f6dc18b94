"""Collision model of the robot against the pipe and the ground: spheres (pure numpy).

The vehicle is not its clearance cylinder (radius 0.6 m, propellers included): that envelope
would forbid the side of the pipe, which the OTHex reaches through the 85 deg aperture between
its front arms. It is the frame as built:

- each **propeller disc** (centre and spin axis from the robot file, radius from
  ``propeller.radius_m``): a centre sphere and a ring of spheres, whose union contains the
  disc to within ~7 mm at the rim and is ~4.5 cm thick (the propeller and its motor);
- each **frame arm**, from the rotors' centre to the rotor: a row of 1.5 cm spheres;
- the **hub** (battery, boards) and the **landing gear**, which the robot file does not
  describe: the sizes the SITL plant uses for its collision shapes [est, firmware_sim's
  mjcf: a 0.12 m hub, feet at 0.6 frame radius at the bottom of the body cylinder
  ``body_center_R_m``, ``body_height_m``], here a hub sphere and a ring of 2 cm spheres at
  the feet's radius with the legs down to it.

The arm's links (0.02 m spheres along the tensegrity bars [est]) are checked too, except the
last ``probe_length`` of the tool: the probe itself, which touches the pipe by design.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.planar import ArmPlane, arm_points_R
from ..model.robot_model import RobotModel
from . import collision_kernel
from .pipe import Pipe, signed_distance_local

HUB_RADIUS_M = 0.12
GEAR_RADIUS_FRACTION = 0.6  # of frame_radius_m
FRAME_ARM_SPHERE_M = 0.015
LINK_SPHERE_M = 0.02
LINK_SPHERES_PER_LINK = 6
PROP_RING_POINTS = 12


@dataclass(frozen=True, eq=False)
class Spheres:
    """Spheres in R, in groups (a propeller with its frame arm; the landing gear) with a
    bounding sphere each: a group is refined only where its bounding sphere comes closer than
    the distance of interest."""

    centres_R: np.ndarray  # (K, 3) in R
    radii_m: np.ndarray  # (K,)
    labels: tuple[str, ...]  # (K,) the part each sphere belongs to, for error messages
    group: np.ndarray  # (K,) int: -1 always tested, else the index of its bounding sphere
    bound_centres_R: np.ndarray  # (G, 3)
    bound_radii_m: np.ndarray  # (G,)


def vehicle_spheres(model: RobotModel, prop_radius_m: float) -> Spheres:
    """The vehicle's spheres in R (see the module)."""
    c, r, lab, grp = [], [], [], []
    hub_c = model.p_R_rotor_m.mean(axis=0)
    # ring spheres: centres at 0.82 r_p, radius 0.27 r_p -> the union reaches 0.96 r_p between
    # two ring centres and r_p + 9 % at them; the centre sphere closes the inside.
    ring_r, ring_s = 0.82 * prop_radius_m, 0.27 * prop_radius_m
    for i, (p, z) in enumerate(zip(model.p_R_rotor_m, model.z_R_rotor, strict=True)):
        e1 = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(z, e1)
        for a in np.linspace(0.0, 2 * np.pi, PROP_RING_POINTS, endpoint=False):
            c.append(p + ring_r * (np.cos(a) * e1 + np.sin(a) * e2))
            r.append(ring_s)
            lab.append(f"propeller {i + 1}")
            grp.append(i)
        c.append(p)
        r.append(ring_r - ring_s + 0.01)
        lab.append(f"propeller {i + 1}")
        grp.append(i)
        for f in (0.35, 0.55, 0.75):  # frame arm (inside the hub it is covered by the hub)
            c.append(hub_c + f * (p - hub_c))
            r.append(FRAME_ARM_SPHERE_M)
            lab.append(f"frame arm {i + 1}")
            grp.append(i)
    c.append(hub_c)
    r.append(HUB_RADIUS_M)
    lab.append("hub")
    grp.append(-1)
    bottom = model.body_center_R_m[2] - 0.5 * model.body_height_m
    gear_r = GEAR_RADIUS_FRACTION * model.frame_radius_m
    for a in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
        c.append([hub_c[0] + gear_r * np.cos(a), gear_r * np.sin(a), bottom + 0.02])
        r.append(0.02)
        lab.append("landing gear")
        grp.append(6)
    for f in (0.35, 0.7):  # legs from the hub down to the skid
        for a in np.linspace(0.0, 2 * np.pi, 4, endpoint=False):
            c.append(
                [
                    hub_c[0] + f * gear_r * np.cos(a + np.pi / 4),
                    f * gear_r * np.sin(a + np.pi / 4),
                    hub_c[2] + f * (bottom - hub_c[2]),
                ]
            )
            r.append(0.02)
            lab.append("landing gear")
            grp.append(6)
    c, r, grp = np.array(c), np.array(r), np.array(grp)
    n_g = int(grp.max()) + 1
    bc, br = [], []
    for g in range(n_g):  # bounding sphere: centred between the extremes of the group
        cg, rg = c[grp == g], r[grp == g]
        centre = 0.5 * ((cg - rg[:, None]).min(axis=0) + (cg + rg[:, None]).max(axis=0))
        bc.append(centre)
        br.append(np.max(np.linalg.norm(cg - centre, axis=1) + rg))
    return Spheres(c, r, tuple(lab), grp, np.array(bc), np.array(br))


def arm_spheres_R(
    ap: ArmPlane,
    q_arm: np.ndarray,
    probe_length_m: float,
    n_per_link: int = LINK_SPHERES_PER_LINK,
    pts=None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(centres (..., M, 3), radii (M,))`` along link 1, and link 2 + tool up to the probe."""
    pts = arm_points_R(ap, q_arm) if pts is None else pts
    b, e, t = pts["base"], pts["elbow"], pts["tip"]
    u2 = pts["z_E"]
    end = t - probe_length_m * u2
    f = np.linspace(0.15, 1.0, n_per_link)[:, None]
    l1 = b[..., None, :] + f * (e - b)[..., None, :]
    l2 = e[..., None, :] + f * (end - e)[..., None, :]
    centres = np.concatenate([l1, l2], axis=-2)
    return centres, np.full(2 * n_per_link, LINK_SPHERE_M)


def spheres_clearance(
    pipe: Pipe, centres_W: np.ndarray, radii: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(clearance (...,), index (...,))``: smallest surface distance of spheres (..., K, 3)
    to the pipe, and which sphere."""
    d = signed_distance_local(pipe.to_pipe(centres_W), pipe.radius_m, 0.5 * pipe.length_m)
    d = d - radii
    k = np.argmin(d, axis=-1)
    return np.take_along_axis(d, k[..., None], -1)[..., 0], k


def vehicle_clearance(
    pipe: Pipe,
    ground_z_m: float,
    spheres: Spheres,
    p_W_R: np.ndarray,
    R_W_R: np.ndarray,
    exact_below_m: float = np.inf,
    r_index: np.ndarray | None = None,
    kernels: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(pipe clearance, sphere index, ground clearance)`` of N vehicle poses.

    ``p_W_R`` (N, 3); ``R_W_R`` (M, 3, 3) with ``r_index`` (N,) saying which rotation each
    pose has (default: M = N, one each): candidates that share a rotation share the rotated
    spheres. A group whose bounding sphere is at least ``exact_below_m`` from the pipe is not
    refined: the clearance is then exact below ``exact_below_m`` and a lower bound above it
    (the index then points at the group's first sphere). A group's spheres are rotated only
    for the poses that refine it (a plan's validation: 14k poses, most far from the pipe).

    ``kernels`` (the default): the compiled loop :func:`.collision_kernel.clearance_loop`;
    False: the numpy code below, the reference it is tested against (the same figures to
    rounding, tests/planning/test_collision_kernel.py).
    """
    p = np.asarray(p_W_R, dtype=float).reshape(-1, 3)
    R = np.asarray(R_W_R, dtype=float).reshape(-1, 3, 3)
    ri = None if r_index is None else np.asarray(r_index).reshape(-1)
    h, rad_p = 0.5 * pipe.length_m, pipe.radius_m
    RP = np.einsum("ij,mjk->mik", pipe.R_W_P.T, R)  # R_P_W R, once per rotation
    if kernels:
        return _clearance_kernel(pipe, ground_z_m, spheres, p, R, RP, exact_below_m, ri)

    def in_p(centres_R: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        """Sphere centres (n, K, 3) in P of the poses ``rows`` (None: every pose)."""
        base = pP if rows is None else pP[rows]
        if ri is None:
            Rr = RP if rows is None else RP[rows]
            return (Rr @ centres_R.T).swapaxes(1, 2) + base[:, None, :]
        off = (RP @ centres_R.T).swapaxes(1, 2)  # per rotation, then per pose
        return off[ri if rows is None else ri[rows]] + base[:, None, :]

    pP = (p - pipe.center_W_m) @ pipe.R_W_P
    always = np.flatnonzero(spheres.group < 0)
    n_groups = len(spheres.bound_radii_m)
    d_a = signed_distance_local(in_p(spheres.centres_R[always], None), rad_p, h)
    d_a -= spheres.radii_m[always]
    d_b = signed_distance_local(in_p(spheres.bound_centres_R, None), rad_p, h)
    d_b -= spheres.bound_radii_m
    d = np.concatenate([d_a, d_b], axis=1)
    first = [int(np.flatnonzero(spheres.group == g)[0]) for g in range(n_groups)]
    ids = np.tile(np.concatenate([always, first]), (d.shape[0], 1))
    for g in range(n_groups):
        col = always.size + g
        near = np.flatnonzero(d[:, col] < exact_below_m)
        if near.size == 0:
            continue
        members = np.flatnonzero(spheres.group == g)
        dg = signed_distance_local(in_p(spheres.centres_R[members], near), rad_p, h)
        dg -= spheres.radii_m[members]
        kg = np.argmin(dg, axis=1)
        d[near, col] = dg[np.arange(near.size), kg]
        ids[near, col] = members[kg]
    rows = np.arange(d.shape[0])
    k = np.argmin(d, axis=1)
    z_off = R[:, 2, :] @ spheres.centres_R.T
    z = p[:, 2:3] + (z_off if ri is None else z_off[ri])
    ground = (z - spheres.radii_m).min(axis=1) - ground_z_m
    return d[rows, k], ids[rows, k], ground


def _clearance_kernel(pipe, ground_z_m, spheres: Spheres, p, R, RP, exact_below_m, ri):
    """:func:`vehicle_clearance` on the compiled loop (its arguments already as arrays)."""
    lay = _group_layout(spheres)
    n = p.shape[0]
    f = _arr
    ri = np.arange(n, dtype=np.int64) if ri is None else f(ri, dtype=np.int64)
    d, ids, ground = np.empty(n), np.empty(n, dtype=np.int64), np.empty(n)
    collision_kernel.clearance_loop(
        f((p - pipe.center_W_m) @ pipe.R_W_P), f(p[:, 2]), f(RP), f(R[:, 2, :]), ri,
        *lay, float(pipe.radius_m), 0.5 * float(pipe.length_m), float(exact_below_m),
        float(ground_z_m), d, ids, ground,
    )  # fmt: skip
    return d, ids, ground


def arm_and_wake(
    pipe: Pipe,
    model: RobotModel,
    probe_length_m: float,
    prop_radius_m: float,
    wake_length_m: float,
    p_W_R: np.ndarray,
    R_W_R: np.ndarray,
    r_index: np.ndarray,
    pts: dict[str, np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """``(link clearance, wake intrusion)`` of N candidates on the compiled loop
    (:func:`.collision_kernel.arm_and_wake_loop`): what :func:`arm_spheres_R` with
    :func:`spheres_clearance`, and :func:`wake_intrusion`, give (to rounding). ``p_W_R``
    (N, 3), ``R_W_R`` (M, 3, 3) with ``r_index`` (N,), ``pts`` the arm's points (N, 3) in R."""
    f = _arr
    n = p_W_R.shape[0]
    link, wake = np.empty(n), np.empty(n)
    collision_kernel.arm_and_wake_loop(
        f(p_W_R, dtype=float), f(R_W_R, dtype=float), f(r_index, dtype=np.int64),
        f(pts["base"], dtype=float), f(pts["elbow"], dtype=float), f(pts["tip"], dtype=float),
        f(pts["z_E"], dtype=float), np.linspace(0.15, 1.0, LINK_SPHERES_PER_LINK),
        float(probe_length_m), LINK_SPHERE_M, f(pipe.center_W_m, dtype=float),
        f(pipe.R_W_P, dtype=float), float(pipe.radius_m), 0.5 * float(pipe.length_m),
        f(model.p_R_rotor_m, dtype=float), f(model.z_R_rotor, dtype=float),
        float(prop_radius_m), float(wake_length_m),
        f(pipe.center_W_m - 0.5 * pipe.length_m * pipe.axis_W, dtype=float),
        f(pipe.length_m * pipe.axis_W, dtype=float), link, wake,
    )  # fmt: skip
    return link, wake


def _group_layout(spheres: Spheres) -> tuple[np.ndarray, ...]:
    """The spheres' arrays as :func:`.collision_kernel.clearance_loop` takes them (cached)."""
    lay = _LAYOUTS.get(id(spheres))
    if lay is not None and lay[0] is spheres:
        return lay[1]
    f = _arr
    g = spheres.group
    n_groups = len(spheres.bound_radii_m)
    members = [np.flatnonzero(g == k) for k in range(n_groups)]
    start = np.concatenate([[0], np.cumsum([m.size for m in members])]).astype(np.int64)
    out = (
        f(spheres.centres_R, dtype=float),
        f(spheres.radii_m, dtype=float),
        np.flatnonzero(g < 0).astype(np.int64),
        f(spheres.bound_centres_R, dtype=float),
        f(spheres.bound_radii_m, dtype=float),
        np.array([m[0] for m in members], dtype=np.int64),
        np.concatenate(members).astype(np.int64) if members else np.zeros(0, np.int64),
        start,
    )
    _LAYOUTS.clear()  # one robot at a time
    _LAYOUTS[id(spheres)] = (spheres, out)
    return out


_LAYOUTS: dict[int, tuple[Spheres, tuple]] = {}


def _arr(x, dtype=float) -> np.ndarray:
    """``x`` as the kernels take it: C-contiguous and writeable (the types they are warmed up
    with; a read-only array would be another signature)."""
    a = np.ascontiguousarray(x, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def _segment_distance(p0, d0, q0, d1) -> np.ndarray:
    """Distance between segments ``p0 + s d0`` and ``q0 + t d1``, s, t in [0, 1] (batched)."""
    r = p0 - q0
    a = (d0 * d0).sum(-1)
    e = (d1 * d1).sum(-1)
    b = (d0 * d1).sum(-1)
    c = (d0 * r).sum(-1)
    f = (d1 * r).sum(-1)
    den = np.maximum(a * e - b * b, 1e-12)
    s = np.clip((b * f - c * e) / den, 0.0, 1.0)
    t = np.clip((b * s + f) / e, 0.0, 1.0)
    s = np.clip((b * t - c) / a, 0.0, 1.0)
    return np.linalg.norm(r + s[..., None] * d0 - t[..., None] * d1, axis=-1)


def wake_intrusion(
    pipe: Pipe,
    model: RobotModel,
    prop_radius_m: float,
    wake_length_m: float,
    p_W_R: np.ndarray,
    R_W_R: np.ndarray,
    r_index: np.ndarray | None = None,
) -> np.ndarray:
    """How deep the pipe reaches into the propellers' wakes, in propeller radii (0: clear).

    Each wake is a cylinder of the propeller's radius from the disc along ``-axis`` (the air
    goes opposite to the thrust) over ``wake_length_m``; the pipe is its axis segment and
    radius. A pipe in the wake takes the thrust's ground effect and its downwash: the nominal
    model does not know either, so the planner prefers configurations that keep it out.
    """
    p = np.asarray(p_W_R, dtype=float).reshape(-1, 3)
    R = np.asarray(R_W_R, dtype=float).reshape(-1, 3, 3)
    ri = np.arange(p.shape[0]) if r_index is None else np.asarray(r_index).reshape(-1)
    M = R.shape[0]
    c_off = (R.reshape(M * 3, 3) @ model.p_R_rotor_m.T).reshape(M, 3, 6).swapaxes(1, 2)
    w_dir = -(R.reshape(M * 3, 3) @ model.z_R_rotor.T).reshape(M, 3, 6).swapaxes(1, 2)
    a0 = pipe.center_W_m - 0.5 * pipe.length_m * pipe.axis_W
    ax = pipe.length_m * pipe.axis_W
    d = _segment_distance(
        p[:, None, :] + c_off[ri], wake_length_m * w_dir[ri], a0[None, None, :], ax[None, None, :]
    )
    depth = (prop_radius_m + pipe.radius_m - d) / prop_radius_m
    return np.maximum(depth, 0.0).max(axis=1)
