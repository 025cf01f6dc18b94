"""The true pipe and its weld: where the probe is with respect to them.

Frame P: origin at the pipe's centre, x_P along its axis, ``R_W_P = Rz(axis_yaw) Ry(axis_pitch)``.
The weld is a girth weld: the band of ``width_m`` around the plane through the axis point at
``axial_position_m`` with normal ``Rz(normal_yaw) Ry(normal_pitch) x_P`` (an oblique plane
makes the weld line tilted on the pipe's side). Pure numpy: used by the ground truth and by the
eddy-current model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import rot_y, rot_z


def pipe_rotation(pipe) -> np.ndarray:
    """``R_W_P``: x_P along the pipe axis."""
    return rot_z(pipe.axis_yaw_rad) @ rot_y(pipe.axis_pitch_rad)


@dataclass(frozen=True)
class SurfaceQuery:
    gap_m: float  # signed distance from the probe's tip sphere to the pipe (< 0: penetrating)
    p_W_surface: np.ndarray  # closest point of the pipe surface
    n_W: np.ndarray  # outward surface normal there
    tilt_rad: float  # angle between the probe axis and the inward normal
    weld_distance_m: float  # signed distance of the surface point to the weld plane
    axial_m: float  # position of the surface point along x_P
    angle_rad: float  # its angle around x_P: atan2(y_P, z_P), 0 on the top of the pipe


class PipeGeometry:
    def __init__(self, pipe, weld) -> None:
        self.R_W_P = pipe_rotation(pipe)
        self.c_W = np.asarray(pipe.center_W_m, dtype=float)
        self.radius_m = 0.5 * pipe.diameter_m
        self.half_length_m = 0.5 * pipe.length_m
        n_P = rot_z(weld.normal_yaw_rad) @ rot_y(weld.normal_pitch_rad) @ np.array([1.0, 0, 0])
        self.weld_n_W = self.R_W_P @ n_P
        self.weld_c_W = self.c_W + self.R_W_P @ np.array([weld.axial_position_m, 0.0, 0.0])
        self.weld_width_m = weld.width_m

        # Scalars for the per-sample path (plain floats: numpy is slow on 3-vectors).
        self._R = tuple(float(x) for x in self.R_W_P.ravel())
        self._c = tuple(float(x) for x in self.c_W)
        self._n_weld_P = tuple(float(x) for x in n_P)
        self._s_weld = float(weld.axial_position_m)

    def _closest_P(self, x: float, y: float, z: float):
        """Distance of a point (in P) to the solid pipe, closest surface point and normal."""
        r, h = self.radius_m, self.half_length_m
        rho = math.hypot(y, z)
        uy, uz = (y / rho, z / rho) if rho > 1e-12 else (0.0, 1.0)
        d_rad, d_ax = rho - r, abs(x) - h
        sx = math.copysign(1.0, x)
        if d_rad <= 0.0 and d_ax <= 0.0:  # inside: the nearest face
            if d_rad >= d_ax:
                return d_rad, (x, r * uy, r * uz), (0.0, uy, uz)
            return d_ax, (sx * h, y, z), (sx, 0.0, 0.0)
        qx = min(max(x, -h), h)
        qr = min(rho, r)
        q = (qx, qr * uy, qr * uz)
        dist = math.hypot(max(d_rad, 0.0), max(d_ax, 0.0))
        if dist < 1e-12:
            return dist, q, (0.0, uy, uz)
        return dist, q, ((x - q[0]) / dist, (y - q[1]) / dist, (z - q[2]) / dist)

    def _to_P(self, v, origin: bool):
        R = self._R
        if origin:
            v = (v[0] - self._c[0], v[1] - self._c[1], v[2] - self._c[2])
        return (
            R[0] * v[0] + R[3] * v[1] + R[6] * v[2],
            R[1] * v[0] + R[4] * v[1] + R[7] * v[2],
            R[2] * v[0] + R[5] * v[1] + R[8] * v[2],
        )

    def probe_state(self, p_W_tip_center, z_W_probe, tip_radius_m: float):
        """``(gap_m, tilt_rad, weld_distance_m)``: the fast path of :meth:`query`."""
        p = self._to_P(p_W_tip_center, True)
        z = self._to_P(z_W_probe, False)
        dist, q, n = self._closest_P(*p)
        cos_tilt = -(z[0] * n[0] + z[1] * n[1] + z[2] * n[2])
        nw = self._n_weld_P
        weld_d = (q[0] - self._s_weld) * nw[0] + q[1] * nw[1] + q[2] * nw[2]
        return dist - tip_radius_m, math.acos(min(max(cos_tilt, -1.0), 1.0)), weld_d

    def distance(self, p_W) -> float:
        """The distance part of :meth:`signed_distance` (no arrays made)."""
        return self._closest_P(*self._to_P(p_W, True))[0]

    def min_distance(self, points_W) -> float:
        """``min(distance(p) for p in points_W)`` (at least one point), the same operations
        inlined: the truth's propeller clearance, six points per row."""
        R0, R1, R2, R3, R4, R5, R6, R7, R8 = self._R
        cx, cy, cz = self._c
        r, h = self.radius_m, self.half_length_m
        best = None
        for px, py, pz in points_W:
            vx, vy, vz = px - cx, py - cy, pz - cz
            x = R0 * vx + R3 * vy + R6 * vz
            y = R1 * vx + R4 * vy + R7 * vz
            z = R2 * vx + R5 * vy + R8 * vz
            d_rad, d_ax = math.hypot(y, z) - r, abs(x) - h
            if d_rad <= 0.0 and d_ax <= 0.0:  # inside: the nearest face
                dist = d_rad if d_rad >= d_ax else d_ax
            else:
                dist = math.hypot(max(d_rad, 0.0), max(d_ax, 0.0))
            if best is None or dist < best:
                best = dist
        return best

    def probe_coordinates(self, p_W_tip_center, z_W_probe, tip_radius_m: float):
        """``(gap_m, tilt_rad, weld_distance_m, axial_m, angle_rad)``: the scalars of
        :meth:`query`, computed as it does, without the arrays it returns besides."""
        p = self._to_P(p_W_tip_center, True)
        z = self._to_P(z_W_probe, False)
        dist, q, n = self._closest_P(*p)
        cos_tilt = -(z[0] * n[0] + z[1] * n[1] + z[2] * n[2])
        nw = self._n_weld_P
        weld_d = (q[0] - self._s_weld) * nw[0] + q[1] * nw[1] + q[2] * nw[2]
        q_W = self.c_W + self.R_W_P @ np.array(q)
        q_P = self.R_W_P.T @ (q_W - self.c_W)
        return (
            dist - tip_radius_m,
            math.acos(min(max(cos_tilt, -1.0), 1.0)),
            weld_d,
            float(q_P[0]),
            math.atan2(q_P[1], q_P[2]),
        )

    def signed_distance(self, p_W: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(distance, closest surface point, outward normal) of a point to the solid pipe."""
        dist, q, n = self._closest_P(*self._to_P(p_W, True))
        return dist, self.c_W + self.R_W_P @ np.array(q), self.R_W_P @ np.array(n)

    def query(self, p_W_tip_center: np.ndarray, z_W_probe: np.ndarray, tip_radius_m: float):
        """Where the probe tip (its sphere's centre, its axis pointing out) is on the pipe."""
        gap, tilt, weld_d = self.probe_state(p_W_tip_center, z_W_probe, tip_radius_m)
        _, q_W, n_W = self.signed_distance(p_W_tip_center)
        q_P = self.R_W_P.T @ (q_W - self.c_W)
        return SurfaceQuery(
            gap_m=gap,
            p_W_surface=q_W,
            n_W=n_W,
            tilt_rad=tilt,
            weld_distance_m=weld_d,
            axial_m=float(q_P[0]),
            angle_rad=math.atan2(q_P[1], q_P[2]),
        )
