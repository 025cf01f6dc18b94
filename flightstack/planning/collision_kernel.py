"""The candidates' clearances to the pipe and the ground as compiled loops (numba).

:func:`vehicle_clearance` computes what :func:`.collision.vehicle_clearance` (the tested
reference, ``kernels=False``) computes, pose by pose in one pass: the always-tested spheres,
each group's bounding sphere, the group's own spheres where the bounding sphere is nearer
than ``exact_below_m``, the smallest of them with its sphere index, and the ground clearance
of the lowest sphere. The reference rotates the spheres with ``numpy.matmul`` (BLAS, fused
multiply-adds); the kernel sums the three products in order: the distances agree to rounding
(~1e-16 m), the indices exactly except between spheres tied to rounding.

:func:`arm_and_wake_loop` does the same for the redundancy resolution's other two figures of
a candidate: the clearance of the arm's links and how deep the pipe reaches into the
propellers' wakes.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.jit import kernel, warmer


@kernel
def _signed_distance(x, y, z, radius, half_length):
    """:func:`.pipe.signed_distance_local` of one point in P."""
    rho = math.sqrt(y**2 + z**2)
    d_r = rho - radius
    d_a = abs(x) - half_length
    outside = math.sqrt(max(d_r, 0.0) ** 2 + max(d_a, 0.0) ** 2)
    return outside + min(max(d_r, d_a), 0.0)


@kernel
def _sphere_distance(RP, m, base, c, r, radius, half_length):
    """Signed distance to the pipe of sphere ``c`` (R), radius ``r``, of a pose with rotation
    ``RP[m]`` (R to P) and origin ``base`` (in P)."""
    x = RP[m, 0, 0] * c[0] + RP[m, 0, 1] * c[1] + RP[m, 0, 2] * c[2] + base[0]
    y = RP[m, 1, 0] * c[0] + RP[m, 1, 1] * c[1] + RP[m, 1, 2] * c[2] + base[1]
    z = RP[m, 2, 0] * c[0] + RP[m, 2, 1] * c[1] + RP[m, 2, 2] * c[2] + base[2]
    return _signed_distance(x, y, z, radius, half_length) - r


@kernel
def clearance_loop(
    pP, p_z, RP, Rz, ri, centres, radii, always, bound_c, bound_r, first, members, member_start,
    radius, half_length, exact_below, ground_z, out_d, out_id, out_ground,
):  # fmt: skip
    """Per pose n (rotation ``ri[n]``): pipe clearance, the sphere's index, ground clearance.

    ``members[member_start[g]:member_start[g + 1]]`` are group g's spheres, ``first[g]`` the
    index reported when the group is not refined; ``Rz`` (M, 3) the rotations' third rows."""
    n_groups = bound_r.shape[0]
    K = radii.shape[0]
    for n in range(pP.shape[0]):
        m = ri[n]
        base = pP[n]
        best = math.inf
        best_id = -1
        for j in range(always.shape[0]):
            k = always[j]
            d = _sphere_distance(RP, m, base, centres[k], radii[k], radius, half_length)
            if d < best or best_id < 0:
                best, best_id = d, k
        for g in range(n_groups):
            d = _sphere_distance(RP, m, base, bound_c[g], bound_r[g], radius, half_length)
            k_g = first[g]
            if d < exact_below:
                d = math.inf
                k_g = -1
                for j in range(member_start[g], member_start[g + 1]):
                    k = members[j]
                    dk = _sphere_distance(RP, m, base, centres[k], radii[k], radius, half_length)
                    if dk < d or k_g < 0:
                        d, k_g = dk, k
            if d < best:
                best, best_id = d, k_g
        out_d[n], out_id[n] = best, best_id
        low = math.inf
        for k in range(K):
            z = p_z[n] + (
                Rz[m, 0] * centres[k, 0] + Rz[m, 1] * centres[k, 1] + Rz[m, 2] * centres[k, 2]
            )
            low = min(low, z - radii[k])
        out_ground[n] = low - ground_z


@kernel
def _to_pipe_distance(pipe_c, R_W_P, x, y, z, radius, half_length):
    """:func:`.pipe.signed_distance_local` of a point given in W."""
    dx, dy, dz = x - pipe_c[0], y - pipe_c[1], z - pipe_c[2]
    px = dx * R_W_P[0, 0] + dy * R_W_P[1, 0] + dz * R_W_P[2, 0]
    py = dx * R_W_P[0, 1] + dy * R_W_P[1, 1] + dz * R_W_P[2, 1]
    pz = dx * R_W_P[0, 2] + dy * R_W_P[1, 2] + dz * R_W_P[2, 2]
    return _signed_distance(px, py, pz, radius, half_length)


@kernel
def _clip01(x):
    return min(max(x, 0.0), 1.0)


@kernel
def arm_and_wake_loop(
    p, Rs, ri, base, elbow, tip, z_E, fractions, probe_length, link_radius, pipe_c, R_W_P,
    radius, half_length, rotor_p, rotor_z, prop_radius, wake_length, a0, ax, out_link, out_wake,
):  # fmt: skip
    """Per candidate n (vehicle at ``p[n]``, attitude ``Rs[ri[n]]``, arm points in R): the
    links' clearance to the pipe (:func:`.collision.arm_spheres_R` with
    :func:`.collision.spheres_clearance`) and the wake intrusion
    (:func:`.collision.wake_intrusion`), in the reference's order of operations."""
    nf = fractions.shape[0]
    e_ax = ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]
    for n in range(p.shape[0]):
        m = ri[n]
        R = Rs[m]
        best = math.inf
        for link in range(2):
            if link == 0:
                s0, s1, s2 = base[n, 0], base[n, 1], base[n, 2]
                e0, e1, e2 = elbow[n, 0], elbow[n, 1], elbow[n, 2]
            else:
                s0, s1, s2 = elbow[n, 0], elbow[n, 1], elbow[n, 2]
                e0 = tip[n, 0] - probe_length * z_E[n, 0]
                e1 = tip[n, 1] - probe_length * z_E[n, 1]
                e2 = tip[n, 2] - probe_length * z_E[n, 2]
            for j in range(nf):
                f = fractions[j]
                c0, c1, c2 = s0 + f * (e0 - s0), s1 + f * (e1 - s1), s2 + f * (e2 - s2)
                x = p[n, 0] + (c0 * R[0, 0] + c1 * R[0, 1] + c2 * R[0, 2])
                y = p[n, 1] + (c0 * R[1, 0] + c1 * R[1, 1] + c2 * R[1, 2])
                z = p[n, 2] + (c0 * R[2, 0] + c1 * R[2, 1] + c2 * R[2, 2])
                d = _to_pipe_distance(pipe_c, R_W_P, x, y, z, radius, half_length) - link_radius
                if d < best:
                    best = d
        out_link[n] = best
        worst = 0.0
        for k in range(rotor_p.shape[0]):
            c0, c1, c2 = rotor_p[k, 0], rotor_p[k, 1], rotor_p[k, 2]
            z0, z1, z2 = rotor_z[k, 0], rotor_z[k, 1], rotor_z[k, 2]
            r0 = (p[n, 0] + (R[0, 0] * c0 + R[0, 1] * c1 + R[0, 2] * c2)) - a0[0]
            r1 = (p[n, 1] + (R[1, 0] * c0 + R[1, 1] * c1 + R[1, 2] * c2)) - a0[1]
            r2 = (p[n, 2] + (R[2, 0] * c0 + R[2, 1] * c1 + R[2, 2] * c2)) - a0[2]
            d0 = wake_length * -(R[0, 0] * z0 + R[0, 1] * z1 + R[0, 2] * z2)
            d1 = wake_length * -(R[1, 0] * z0 + R[1, 1] * z1 + R[1, 2] * z2)
            d2 = wake_length * -(R[2, 0] * z0 + R[2, 1] * z1 + R[2, 2] * z2)
            a = d0 * d0 + d1 * d1 + d2 * d2
            b = d0 * ax[0] + d1 * ax[1] + d2 * ax[2]
            cc = d0 * r0 + d1 * r1 + d2 * r2
            ff = ax[0] * r0 + ax[1] * r1 + ax[2] * r2
            den = max(a * e_ax - b * b, 1e-12)
            s = _clip01((b * ff - cc * e_ax) / den)
            t = _clip01((b * s + ff) / e_ax)
            s = _clip01((b * t - cc) / a)
            v0 = r0 + s * d0 - t * ax[0]
            v1 = r1 + s * d1 - t * ax[1]
            v2 = r2 + s * d2 - t * ax[2]
            depth = (prop_radius + radius - math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)) / prop_radius
            worst = max(worst, max(depth, 0.0))
        out_wake[n] = worst


@warmer
def _warm() -> None:
    f, i = np.zeros, np.zeros
    eye = np.eye(3).reshape(1, 3, 3)
    clearance_loop(
        f((1, 3)), f(1), eye, eye[:, 2, :].copy(), i(1, np.int64), f((2, 3)), np.ones(2),
        np.array([0], np.int64), f((1, 3)), np.ones(1), np.array([1], np.int64),
        np.array([1], np.int64), np.array([0, 1], np.int64), 0.2, 0.25, 0.5, 0.0, f(1),
        i(1, np.int64), f(1),
    )  # fmt: skip
    o = np.ones((1, 3))
    arm_and_wake_loop(
        o, eye, i(1, np.int64), f((1, 3)), o, 2.0 * o, o, np.linspace(0.15, 1.0, 6), 0.1, 0.02,
        f(3), np.eye(3), 0.2, 0.25, f((6, 3)), np.ones((6, 3)), 0.1, 0.5, f(3), np.ones(3),
        f(1), f(1),
    )  # fmt: skip
