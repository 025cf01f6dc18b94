"""The IMU-free vehicle estimate: MoCap poses and the controller's wrench, no IMU.

Kept warm beside the UKF, flown only when the IMU is judged faulty (:mod:`.imu_fault`):
per axis a linear Kalman filter (position, velocity, unmodelled acceleration; the same for
attitude), predicted with the achieved wrench through the rigid-body model and a first-order
propeller lag, corrected by every tracked pose. :meth:`MocapOnlyEstimator.pose` fuses a pose
and says whether it passed the gate; :meth:`at` extrapolates (never backwards, at most
``horizon_s``); :meth:`consistent` says it is fit to fly on. Pure floats, no clock, no I/O.
Details: docs/estimation.md.
"""

from __future__ import annotations

import math
from collections import deque

from ..config.estimation import MocapConfig, MocapOnlyConfig
from ..model.quat_floats import cross, mat_vec, qconj, qexp, qlog, qmul, qnormalize, qrot

_G_Z = -9.81  # gravity along W z
_FIT_REJECTS = 3  # poses gated in a row before the estimate is no longer flown
_ZERO3 = (0.0, 0.0, 0.0)


class _AxisFilter:
    """The shared covariance of one group's axes (states x, v, d; symmetric, six floats) and
    its gain for a measurement of x."""

    def __init__(self, p0: tuple[float, float, float], white: float, walk: float, std: float):
        self.P0 = (p0[0] ** 2, 0.0, 0.0, p0[1] ** 2, 0.0, p0[2] ** 2)
        self.P = self.P0
        self.white2, self.walk2, self.var = white * white, walk * walk, std * std

    def reset(self) -> None:
        self.P = self.P0

    def predict(self, dt: float) -> None:
        """``F P F' + Q`` for ``F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]`` and the
        discrete noise of a white acceleration (density ``white``) on v and a random walk
        (density ``walk``) on d."""
        p00, p01, p02, p11, p12, p22 = self.P
        h = 0.5 * dt * dt
        a00, a01, a02 = p00 + dt * p01 + h * p02, p01 + dt * p11 + h * p12, p02 + dt * p12 + h * p22
        a11, a12 = p11 + dt * p12, p12 + dt * p22
        d2, d3 = dt * dt, dt**3
        d4, d5 = d2 * d2, d3 * d2
        w, r = self.white2, self.walk2
        self.P = (
            a00 + dt * a01 + h * a02 + w * d3 / 3.0 + r * d5 / 20.0,
            a01 + dt * a02 + w * d2 / 2.0 + r * d4 / 8.0,
            a02 + r * d3 / 6.0,
            a11 + dt * a12 + w * dt + r * d3 / 3.0,
            a12 + r * d2 / 2.0,
            p22 + r * dt,
        )

    def gain(self) -> tuple[tuple[float, float, float], float]:
        """The gain for a measurement of the first state, and the innovation variance."""
        p00, p01, p02 = self.P[0], self.P[1], self.P[2]
        S = p00 + self.var
        return (p00 / S, p01 / S, p02 / S), S

    def correct(self, S: float) -> None:
        """``P - K P[0, :]`` with ``K = P[:, 0] / S`` (symmetric as written)."""
        p00, p01, p02, p11, p12, p22 = self.P
        self.P = (
            p00 - p00 * p00 / S,
            p01 - p00 * p01 / S,
            p02 - p00 * p02 / S,
            p11 - p01 * p01 / S,
            p12 - p01 * p02 / S,
            p22 - p02 * p02 / S,
        )


def _add(a, b, k: float = 1.0) -> tuple[float, float, float]:
    return (a[0] + k * b[0], a[1] + k * b[1], a[2] + k * b[2])


def _toward(a, b, k: float) -> tuple[float, float, float]:
    return (a[0] + k * (b[0] - a[0]), a[1] + k * (b[1] - a[1]), a[2] + k * (b[2] - a[2]))


def _finite(xs) -> bool:
    return all(map(math.isfinite, xs))


class MocapOnlyEstimator:
    """See the module. ``mass_kg`` and ``J_R`` are the robot's total mass and the airframe's
    inertia: the elastic arm (its mode near 3 Hz) hardly follows the attitude loop's motion
    (7 Hz when it oscillates), and the arm-included inertia, 2.7 times the airframe's in
    pitch, made the prediction lag and the vehicle tumble in SITL. The MoCap body's origin in
    R is ``mocap.offset_R_m`` (as the UKF's). Vectors are float tuples (``at`` returns them)."""

    def __init__(
        self,
        cfg: MocapOnlyConfig,
        mocap: MocapConfig,
        mass_kg: float,
        J_R,
        motor_time_constant_s: float,
    ):
        import numpy as np  # (set-up only: the inverse of J)

        self.cfg = cfg
        self.tau_motor = float(motor_time_constant_s)
        self.mass = float(mass_kg)
        J = np.asarray(J_R, dtype=float)
        self.J = tuple(tuple(r) for r in J.tolist())
        self.J_inv = tuple(tuple(r) for r in np.linalg.inv(J).tolist())
        self.offset = tuple(float(c) for c in mocap.offset_R_m)
        self.pos = _AxisFilter(
            (mocap.position_std_m, 1.0, 2.0),
            cfg.acc_noise_m_s2_sqrt_hz,
            cfg.acc_disturbance_walk_m_s3_sqrt_hz,
            mocap.position_std_m,
        )
        self.att = _AxisFilter(
            (mocap.attitude_std_rad, 1.0, 5.0),
            cfg.ang_acc_noise_rad_s2_sqrt_hz,
            cfg.ang_acc_disturbance_walk_rad_s3_sqrt_hz,
            mocap.attitude_std_rad,
        )
        self.f_R = self.tau_R = _ZERO3  # the wrench acting now: the command through the lag
        self._f_cmd = self._tau_cmd = _ZERO3
        self.t_wrench_s = math.nan
        self._wrench_known = False
        self._nis: deque[float] = deque(maxlen=cfg.window)
        self.reset()

    def reset(self) -> None:
        self.initialised = False
        self.t_s = -math.inf  # capture time of the last fused pose
        self.p = self.v = self.d = _ZERO3
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.w = self.dw = _ZERO3
        self.fused = 0
        self.rejected_in_row = 0
        self.gated = 0
        self._nis.clear()
        self.pos.reset()
        self.att.reset()

    # ---- inputs -------------------------------------------------------------------------------

    def wrench(self, t_s: float, f_R, tau_R) -> None:
        """The body wrench the allocation achieved at ``t_s``: the propellers follow it with
        their time constant (a first-order lag; 40 ms is 62 degrees at 7 Hz, the attitude
        loop's band: without it the prediction leads the vehicle and the loop oscillates)."""
        f, tau = tuple(map(float, f_R)), tuple(map(float, tau_R))
        if not self._wrench_known:
            self.f_R, self.tau_R = f, tau
            self._wrench_known = True
        elif t_s > self.t_wrench_s:
            k = 1.0 - math.exp(-(t_s - self.t_wrench_s) / self.tau_motor)
            self.f_R = _toward(self.f_R, self._f_cmd, k)
            self.tau_R = _toward(self.tau_R, self._tau_cmd, k)
        self._f_cmd, self._tau_cmd = f, tau
        self.t_wrench_s = t_s

    def pose(self, t_s: float, p_W_M, q_W_M) -> bool:
        """Fuse a tracked vehicle pose captured at ``t_s``; False if it was gated out (or out
        of order, or not finite)."""
        p_m, q_m = tuple(map(float, p_W_M)), tuple(map(float, q_W_M))
        if not (math.isfinite(t_s) and _finite(p_m) and _finite(q_m)):
            return False
        qn = math.sqrt(sum(c * c for c in q_m))
        if qn < 0.5 or t_s <= self.t_s:
            return False
        q_m = (q_m[0] / qn, q_m[1] / qn, q_m[2] / qn, q_m[3] / qn)
        dt = t_s - self.t_s
        if not self.initialised or dt > self.cfg.restart_gap_s:
            self._start(t_s, p_m, q_m)
            return True
        self._propagate(dt)
        self.pos.predict(dt)
        self.att.predict(dt)
        o = qrot(self.q, self.offset)
        y_p = (p_m[0] - o[0] - self.p[0], p_m[1] - o[1] - self.p[1], p_m[2] - o[2] - self.p[2])
        y_a = qlog(qmul(qconj(self.q), q_m))
        K_p, S_p = self.pos.gain()
        K_a, S_a = self.att.gain()
        nis = sum(c * c for c in y_p) / S_p + sum(c * c for c in y_a) / S_a
        if nis > self.cfg.gate_chi2:
            self.gated += 1
            self.rejected_in_row += 1
            self._nis.append(self.cfg.gate_chi2)
            self.t_s = t_s  # the prediction stands as the state at this time
            if self.rejected_in_row >= self.cfg.window:
                self._start(t_s, p_m, q_m)  # lost: start over from the poses
            return False
        self.rejected_in_row = 0
        self._nis.append(nis)
        self.p = _add(self.p, y_p, K_p[0])
        self.v = _add(self.v, y_p, K_p[1])
        self.d = _add(self.d, y_p, K_p[2])
        k0 = K_a[0]
        self.q = qnormalize(qmul(self.q, qexp(k0 * y_a[0], k0 * y_a[1], k0 * y_a[2])))
        self.w = _add(self.w, y_a, K_a[1])
        self.dw = _add(self.dw, y_a, K_a[2])
        self.pos.correct(S_p)
        self.att.correct(S_a)
        self.t_s = t_s
        self.fused += 1
        return True

    def _start(self, t_s: float, p_m, q_m) -> None:
        fused = self.fused
        self.reset()
        self.fused = fused
        self.initialised = True
        self.t_s = t_s
        self.q = q_m
        self.p = _add(p_m, qrot(q_m, self.offset), -1.0)
        self._converged_after = self.fused + self.cfg.window

    # ---- outputs ------------------------------------------------------------------------------

    def _accelerations(self):
        """(a_W with gravity, angular acceleration in R): the model's and the disturbance."""
        if not self._wrench_known:
            return self.d, self.dw
        f = qrot(self.q, self.f_R)
        m, d = self.mass, self.d
        a_W = (f[0] / m + d[0], f[1] / m + d[1], f[2] / m + _G_Z + d[2])
        w = self.w
        gyro = cross(w, mat_vec(self.J, w))
        t = self.tau_R
        alpha = mat_vec(self.J_inv, (t[0] - gyro[0], t[1] - gyro[1], t[2] - gyro[2]))
        return a_W, _add(alpha, self.dw)

    def _extrapolated(self, dt: float):
        a, al = self._accelerations()
        h = 0.5 * dt * dt
        p = (
            self.p[0] + self.v[0] * dt + h * a[0],
            self.p[1] + self.v[1] * dt + h * a[1],
            self.p[2] + self.v[2] * dt + h * a[2],
        )
        w = self.w
        r = (w[0] * dt + h * al[0], w[1] * dt + h * al[1], w[2] * dt + h * al[2])
        q = qnormalize(qmul(self.q, qexp(*r)))
        return p, _add(self.v, a, dt), q, _add(w, al, dt), a

    def _propagate(self, dt: float) -> None:
        self.p, self.v, self.q, self.w, _ = self._extrapolated(dt)

    def at(self, t_s: float):
        """(p_W, v_W, q_W_R, omega_R, a_W without gravity) extrapolated to ``t_s``."""
        dt = min(max(t_s - self.t_s, 0.0), self.cfg.horizon_s)
        p, v, q, w, a = self._extrapolated(dt)
        return p, v, q, w, (a[0], a[1], a[2] - _G_Z)

    def variances(self) -> tuple[float, float, float]:
        """1-sigma squared of position, velocity and attitude (per axis)."""
        return self.pos.P[0], self.pos.P[3], self.att.P[0]

    def converged(self) -> bool:
        return self.initialised and self.fused >= self._converged_after

    def consistent(self, t_s: float) -> bool:
        """Converged, fresh at ``t_s``, and the last ``window`` poses all passed with a mean
        normalised innovation (6 degrees of freedom) within ``nis_mean_max``."""
        n = self._nis
        if not (self.converged() and self.fresh(t_s)) or len(n) < n.maxlen or self.rejected_in_row:
            return False
        return sum(n) / len(n) <= self.cfg.nis_mean_max

    def fit(self, t_s: float) -> bool:
        """Fit to go on flying: converged, fresh, and not gating poses in a row."""
        return self.converged() and self.fresh(t_s) and self.rejected_in_row < _FIT_REJECTS

    def fresh(self, t_s: float) -> bool:
        return self.initialised and t_s - self.t_s <= self.cfg.stale_s
