"""The weld map: where the weld samples were, the fitted weld line, its error against the truth.

1. **Weld points**: each EC sample flagged *weld* gets the probe's contact point at its sample
   time: the end-effector estimate (position, and the probe axis from its attitude) linearly
   interpolated between the two estimates around that time, then taken to the surveyed pipe
   surface along the probe axis (:func:`.pipe.contact_points_W`). Samples with no estimate on
   either side within ``max_pose_gap_s`` are dropped and counted. Points are given in W and in
   pipe coordinates (axial position, angle, clock position: :mod:`.pipe`).
2. **Crossings**: weld samples grouped in time; a pause longer than ``crossing_gap_s`` starts a
   new crossing (shorter ones, a noisy edge or a brief lift-off over the weld, do not).
   Crossings of fewer than ``min_run_samples`` samples are isolated noise decisions, left out
   of the fit (and counted).
3. **Weld line** (the paper's linear regression): ordinary least squares of the axial
   position on the angle, ``s = s_ref + slope (theta - theta_ref)`` with ``theta_ref`` the
   points' mean angle. Consecutive samples of one crossing are not independent: the
   uncertainty counts crossings, not samples (:func:`fit_weld_line`).
4. **Error** (simulation): the distance between the fitted and the true weld line, measured on
   the unrolled surface perpendicular to the true line, on a fine grid over the scanned arc
   (the angles the probe covered in contact): RMS and maximum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .pipe import PipeSurvey, WeldPlane, clock_hours, contact_points_W, pipe_coordinates


class WeldMapError(ValueError):
    """Not enough weld detections for a weld line."""


def _ro(a) -> np.ndarray:
    out = np.array(a)
    out.flags.writeable = False
    return out


def interpolate_poses(
    t_query: np.ndarray,
    t_pose: np.ndarray,
    p_W: np.ndarray,
    q_W: np.ndarray | None,
    max_gap_s: float,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Positions (N, 3), probe axes z (N, 3) or None, and validity (N,) at ``t_query``.

    Linear in position; the quaternion ``[w, x, y, z]`` is interpolated component-wise after
    aligning signs and normalised (nlerp: exact enough between 1 kHz estimates). A query is
    valid when pose samples bracket it no more than ``max_gap_s`` apart. A repeated sample
    time (an estimate republished while no new IMU frame came, on the wall clock) keeps its
    first sample; times that go back are an error.
    """
    t_pose = np.asarray(t_pose, dtype=float)
    t_query = np.asarray(t_query, dtype=float)
    step = np.diff(t_pose)
    if np.any(step < 0.0):
        raise ValueError("pose sample times must not decrease")
    if np.any(step == 0.0):
        keep = np.concatenate(([True], step > 0.0))
        t_pose, p_W = t_pose[keep], np.asarray(p_W)[keep]
        q_W = None if q_W is None else np.asarray(q_W)[keep]
    n = t_pose.size
    if n < 2:
        return np.zeros((t_query.size, 3)), None, np.zeros(t_query.size, bool)
    j = np.clip(np.searchsorted(t_pose, t_query, side="right"), 1, n - 1)
    t0, t1 = t_pose[j - 1], t_pose[j]
    valid = (t_query >= t0) & (t_query <= t1) & (t1 - t0 <= max_gap_s)
    a = np.clip((t_query - t0) / (t1 - t0), 0.0, 1.0)[:, None]
    p = (1.0 - a) * p_W[j - 1] + a * p_W[j]
    if q_W is None:
        return p, None, valid
    q0, q1 = q_W[j - 1], q_W[j]
    q1 = np.where((np.sum(q0 * q1, axis=1) < 0.0)[:, None], -q1, q1)
    q = (1.0 - a) * q0 + a * q1
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    z_axis = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)
    return p, z_axis, valid


@dataclass(frozen=True, eq=False)
class WeldPoints:
    """The weld samples that got a position, in sample order."""

    t_s: np.ndarray
    p_W_m: np.ndarray  # (N, 3) contact point on the surveyed surface
    axial_m: np.ndarray
    angle_rad: np.ndarray
    clock_h: np.ndarray
    w_l: np.ndarray
    w_w: np.ndarray
    crossing: np.ndarray  # index of the crossing (0, 1, ...), -1: too short, left out
    n_no_pose: int  # weld samples without a pose estimate around them
    n_short_runs: int  # samples in crossings shorter than min_run_samples

    @property
    def used(self) -> np.ndarray:
        return self.crossing >= 0


def _crossings(t_s: np.ndarray, gap_s: float) -> np.ndarray:
    """Crossing index of weld samples at sorted times ``t_s``: a new crossing starts after a
    pause longer than ``gap_s`` (shorter ones, a noisy edge or a brief lift-off, do not)."""
    if t_s.size == 0:
        return np.zeros(0, int)
    return np.cumsum(np.concatenate([[0], np.diff(t_s) > gap_s]))


@dataclass(frozen=True)
class WeldMapParams:
    """From the ``inspection.weld_map`` config section (same field names)."""

    max_pose_gap_s: float  # a weld sample needs pose estimates around it this close
    crossing_gap_s: float  # a longer pause between weld samples starts a new crossing
    min_run_samples: int  # shorter crossings are noise, left out of the fit
    min_crossings: int  # a weld line needs this many crossings
    position_std_m: float  # error of the probe position estimate, per crossing (1 sigma)


def weld_map_params(cfg) -> WeldMapParams:
    return WeldMapParams(
        float(cfg.max_pose_gap_s),
        float(cfg.crossing_gap_s),
        int(cfg.min_run_samples),
        int(cfg.min_crossings),
        float(cfg.position_std_m),
    )


def weld_points(
    t_ec: np.ndarray,
    w_l: np.ndarray,
    w_w: np.ndarray,
    weld: np.ndarray,
    t_ee: np.ndarray,
    p_W_E: np.ndarray,
    q_W_E: np.ndarray | None,
    survey: PipeSurvey,
    params: WeldMapParams,
) -> WeldPoints:
    """Weld samples located on the pipe (see the module docstring). ``t_ec`` increasing."""
    t_ec = np.asarray(t_ec, dtype=float)
    idx = np.flatnonzero(np.asarray(weld, bool))
    run = _crossings(t_ec[idx], params.crossing_gap_s)
    run_len = np.bincount(run) if run.size else np.zeros(0, int)
    long_run = run_len[run] >= params.min_run_samples
    p, z, valid = interpolate_poses(t_ec[idx], t_ee, p_W_E, q_W_E, params.max_pose_gap_s)
    idx, run, p, long_run = idx[valid], run[valid], p[valid], long_run[valid]
    z = z[valid] if z is not None else None
    pts = contact_points_W(survey, p, z)
    s, th = pipe_coordinates(survey, pts)
    crossing = np.full(run.size, -1)
    crossing[long_run] = np.unique(run[long_run], return_inverse=True)[1]  # renumber 0, 1, ...
    return WeldPoints(
        t_s=_ro(t_ec[idx]),
        p_W_m=_ro(pts),
        axial_m=_ro(s),
        angle_rad=_ro(th),
        clock_h=_ro(clock_hours(th)),
        w_l=_ro(np.asarray(w_l)[idx]),
        w_w=_ro(np.asarray(w_w)[idx]),
        crossing=_ro(crossing),
        n_no_pose=int((~valid).sum()),
        n_short_runs=int((~long_run).sum()),
    )


@dataclass(frozen=True, eq=False)
class WeldLine:
    """``axial = axial_ref_m + slope_m_per_rad * (angle - angle_ref_rad)`` on the pipe."""

    angle_ref_rad: float
    axial_ref_m: float
    slope_m_per_rad: float
    cov: np.ndarray  # (2, 2) of (axial_ref_m, slope_m_per_rad)
    n_points: int
    n_crossings: int
    residual_rms_m: float  # scatter of the points about the line (the detection band)
    angle_min_rad: float  # angles the detections span
    angle_max_rad: float

    def axial_at(self, angle_rad) -> np.ndarray:
        return self.axial_ref_m + self.slope_m_per_rad * (
            np.asarray(angle_rad) - self.angle_ref_rad
        )

    def axial_std_at(self, angle_rad) -> np.ndarray:
        """1-sigma uncertainty of the fitted line's axial position at these angles."""
        d = np.asarray(angle_rad, dtype=float) - self.angle_ref_rad
        C = self.cov
        return np.sqrt(C[0, 0] + 2.0 * d * C[0, 1] + d * d * C[1, 1])

    def angle_to_circumference_rad(self, radius_m: float) -> float:
        """Angle of the line to the pipe's circumferential direction (0: a square girth weld)."""
        return math.atan(self.slope_m_per_rad / radius_m)


def fit_weld_line(points: WeldPoints, params: WeldMapParams) -> WeldLine:
    """Least-squares weld line through the used weld points (raises :class:`WeldMapError`).

    Covariance: the cluster-robust (CR1) one, one cluster per crossing (from 3 crossings),
    plus the pose estimate's own error ``position_std_m`` taken as independent per crossing
    and common to its samples (it does not average out within a crossing), propagated
    through the crossings' mean angles. With few crossings CR1 alone is overconfident.
    """
    used = points.used
    th, s, g = points.angle_rad[used], points.axial_m[used], points.crossing[used]
    n_cross = int(np.unique(g).size)
    if n_cross < params.min_crossings:
        raise WeldMapError(
            f"{n_cross} weld crossing(s) with a position ({used.sum()} samples): a weld line "
            f"needs {params.min_crossings} at different angles around the pipe"
        )
    th_ref = float(np.mean(th))
    X = np.stack([np.ones_like(th), th - th_ref], axis=1)
    th_c = np.array([np.mean(th[g == k]) for k in range(n_cross)]) - th_ref
    Xc = np.stack([np.ones_like(th_c), th_c], axis=1)
    if np.ptp(th_c) < 1e-3 or np.linalg.cond(Xc.T @ Xc) > 1e12:
        raise WeldMapError(
            f"the {n_cross} weld crossings are all at one angle "
            f"({np.degrees(th_ref):.1f} deg): the line's slope is unknown"
        )
    B = np.linalg.inv(X.T @ X)
    beta = B @ (X.T @ s)
    e = s - X @ beta
    n = s.size
    cov = params.position_std_m**2 * np.linalg.inv(Xc.T @ Xc)
    if n_cross >= 3:
        meat = np.zeros((2, 2))
        for k in range(n_cross):
            u = X[g == k].T @ e[g == k]
            meat += np.outer(u, u)
        cov = cov + B @ meat @ B * (n_cross / (n_cross - 1)) * ((n - 1) / (n - 2))
    return WeldLine(
        th_ref,
        float(beta[0]),
        float(beta[1]),
        _ro(cov),
        n,
        n_cross,
        float(np.sqrt(np.mean(e * e))),
        float(th.min()),
        float(th.max()),
    )


@dataclass(frozen=True)
class WeldError:
    rms_m: float
    max_m: float
    angle_min_rad: float
    angle_max_rad: float
    n: int  # grid points


def scanned_arc(angle_rad: np.ndarray) -> tuple[float, float]:
    """Angular extent of contact positions (assumes the scan does not straddle +-pi)."""
    a = np.asarray(angle_rad, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        raise WeldMapError("no contact position: no scanned arc")
    return float(a.min()), float(a.max())


def weld_line_error(
    line: WeldLine, truth: WeldPlane, survey: PipeSurvey, arc: tuple[float, float], n: int = 400
) -> WeldError:
    """Distance between fitted and true weld lines over the arc (see the module docstring)."""
    th = np.linspace(arc[0], arc[1], n)
    s_true = truth.axial_at(survey, th)
    ds = line.axial_at(th) - s_true
    # Perpendicular to the true line on the unrolled surface (arc length r * theta).
    slope = np.gradient(s_true, th) / survey.radius_m if n > 1 else np.zeros(1)
    d = np.abs(ds) / np.sqrt(1.0 + slope * slope)
    return WeldError(float(np.sqrt(np.mean(d * d))), float(d.max()), arc[0], arc[1], n)
