"""The IMU-free vehicle estimate: MoCap poses and the controller's wrench, no IMU.

The flight stack's second source of the vehicle's state, kept warm beside the UKF and flown
only when the IMU is judged faulty (:mod:`.imu_fault`). It predicts with the wrench the
allocation achieved (``wrench`` topic: ``f_R_achieved``, ``tau_R_achieved``) through the
rigid-body model (total mass, airframe inertia) and corrects with every tracked vehicle pose
at its capture time. What the model does not know (the contact's reaction, wind, the arm's
gravity torque, a thrust spread) is a slowly varying disturbance state per axis.

Per axis, one linear Kalman filter of three states: position, velocity, unmodelled
acceleration (white acceleration noise and a random-walk disturbance); the same for the
attitude error (a body rotation vector), the angular velocity and the unmodelled angular
acceleration. The three axes of a group share one covariance (same model, same noise), so an
update is a few scalar operations per axis. The attitude is kept as a quaternion; each
pose's rotation error is applied multiplicatively.

The wrench reaches the vehicle through the propellers' speed lag (``motor_time_constant_s``
of the robot file), modelled as a first-order lag on the commanded wrench.

Contract: :meth:`MocapOnlyEstimator.pose` fuses a pose (capture time in the stack's clock,
MoCap body pose in W) and says whether it passed the gate; :meth:`at` extrapolates the last
fused state to a time with the latest wrench (never backwards, at most ``horizon_s`` ahead);
:meth:`consistent` is true once the filter has converged, has a fresh pose, and its last
``window`` poses all
passed with a mean normalised innovation within ``nis_mean_max``: the MoCap agrees with
itself and with the model, which is what makes it fit to fly on. Pure: no clock, no I/O.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..config.estimation import MocapConfig, MocapOnlyConfig
from ..model.so3 import quat_conj, quat_exp, quat_log, quat_mul, quat_to_rot

_G_W = np.array([0.0, 0.0, -9.81])
_FIT_REJECTS = 3  # poses gated in a row before the estimate is no longer flown


def _transition(dt: float) -> np.ndarray:
    return np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])


def _process_noise(dt: float, white: float, walk: float) -> np.ndarray:
    """Discrete noise of [x, v, d] for a white acceleration of density ``white`` on v and a
    random walk of density ``walk`` on d, over ``dt``."""
    d2, d3, d4, d5 = dt * dt, dt**3, dt**4, dt**5
    a = white * white * np.array([[d3 / 3, d2 / 2, 0.0], [d2 / 2, dt, 0.0], [0.0, 0.0, 0.0]])
    b = (
        walk
        * walk
        * np.array([[d5 / 20, d4 / 8, d3 / 6], [d4 / 8, d3 / 3, d2 / 2], [d3 / 6, d2 / 2, dt]])
    )
    return a + b


class _AxisFilter:
    """The shared 3x3 covariance of one group's axes and its gain for one measurement."""

    def __init__(self, p0: tuple[float, float, float], white: float, walk: float, std: float):
        self.P0 = np.diag(np.square(p0))
        self.P = self.P0.copy()
        self.white, self.walk, self.var = white, walk, std * std

    def reset(self) -> None:
        self.P = self.P0.copy()

    def predict(self, dt: float) -> None:
        F = _transition(dt)
        self.P = F @ self.P @ F.T + _process_noise(dt, self.white, self.walk)

    def gain(self) -> tuple[np.ndarray, float]:
        """The gain for a measurement of the first state, and the innovation variance."""
        S = float(self.P[0, 0]) + self.var
        return self.P[:, 0] / S, S

    def correct(self, K: np.ndarray) -> None:
        self.P = self.P - np.outer(K, self.P[0, :])
        self.P = 0.5 * (self.P + self.P.T)


class MocapOnlyEstimator:
    """See the module. ``mass_kg`` and ``J_R`` are the robot's total mass and the airframe's
    inertia: the elastic arm (its mode near 3 Hz) hardly follows the attitude loop's motion
    (7 Hz when it oscillates), and the arm-included inertia, 2.7 times the airframe's in
    pitch, made the prediction lag and the vehicle tumble in SITL. The MoCap body's origin in
    R is ``mocap.offset_R_m`` (as the UKF's)."""

    def __init__(
        self,
        cfg: MocapOnlyConfig,
        mocap: MocapConfig,
        mass_kg: float,
        J_R,
        motor_time_constant_s: float,
    ):
        self.cfg = cfg
        self.tau_motor = float(motor_time_constant_s)
        self.mass = float(mass_kg)
        self.J = np.asarray(J_R, dtype=float)
        self.J_inv = np.linalg.inv(self.J)
        self.offset = np.asarray(mocap.offset_R_m, dtype=float)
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
        self.f_R = np.zeros(3)  # the wrench acting now: the commanded one through the motor lag
        self.tau_R = np.zeros(3)
        self.t_wrench_s = math.nan
        self._wrench_known = False
        self._nis: deque[float] = deque(maxlen=cfg.window)
        self.reset()

    def reset(self) -> None:
        self.initialised = False
        self.t_s = -math.inf  # capture time of the last fused pose
        self.p, self.v, self.d = np.zeros(3), np.zeros(3), np.zeros(3)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.w, self.dw = np.zeros(3), np.zeros(3)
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
        f, tau = np.asarray(f_R, dtype=float), np.asarray(tau_R, dtype=float)
        if not self._wrench_known:
            self.f_R, self.tau_R = f, tau
            self._wrench_known = True
        elif t_s > self.t_wrench_s:
            k = 1.0 - math.exp(-(t_s - self.t_wrench_s) / self.tau_motor)
            self.f_R = self.f_R + k * (self._f_cmd - self.f_R)
            self.tau_R = self.tau_R + k * (self._tau_cmd - self.tau_R)
        self._f_cmd, self._tau_cmd = f, tau
        self.t_wrench_s = t_s

    def pose(self, t_s: float, p_W_M, q_W_M) -> bool:
        """Fuse a tracked vehicle pose captured at ``t_s``; False if it was gated out (or out
        of order, or not finite)."""
        p_m, q_m = np.asarray(p_W_M, dtype=float), np.asarray(q_W_M, dtype=float)
        qn = float(np.linalg.norm(q_m))
        if not (math.isfinite(t_s) and np.all(np.isfinite(p_m)) and math.isfinite(qn)):
            return False
        if qn < 0.5 or t_s <= self.t_s:
            return False
        q_m = q_m / qn
        dt = t_s - self.t_s
        if not self.initialised or dt > self.cfg.restart_gap_s:
            self._start(t_s, p_m, q_m)
            return True
        self._propagate(dt)
        self.pos.predict(dt)
        self.att.predict(dt)
        R = quat_to_rot(self.q)
        y_p = p_m - R @ self.offset - self.p
        y_a = quat_log(quat_mul(quat_conj(self.q), q_m))
        K_p, S_p = self.pos.gain()
        K_a, S_a = self.att.gain()
        nis = float(y_p @ y_p) / S_p + float(y_a @ y_a) / S_a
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
        self.p = self.p + K_p[0] * y_p
        self.v = self.v + K_p[1] * y_p
        self.d = self.d + K_p[2] * y_p
        self.q = quat_mul(self.q, quat_exp(K_a[0] * y_a))
        self.q = self.q / np.linalg.norm(self.q)
        self.w = self.w + K_a[1] * y_a
        self.dw = self.dw + K_a[2] * y_a
        self.pos.correct(K_p)
        self.att.correct(K_a)
        self.t_s = t_s
        self.fused += 1
        return True

    def _start(self, t_s: float, p_m: np.ndarray, q_m: np.ndarray) -> None:
        fused = self.fused
        self.reset()
        self.fused = fused
        self.initialised = True
        self.t_s = t_s
        self.q = q_m
        self.p = p_m - quat_to_rot(q_m) @ self.offset
        self._converged_after = self.fused + self.cfg.window

    # ---- outputs ------------------------------------------------------------------------------

    def _accelerations(self, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a_W = R @ self.f_R / self.mass + _G_W + self.d if self._wrench_known else self.d.copy()
        w = self.w
        alpha = self.J_inv @ (self.tau_R - np.cross(w, self.J @ w)) if self._wrench_known else 0.0
        return a_W, alpha + self.dw

    def _propagate(self, dt: float) -> None:
        a_W, alpha = self._accelerations(quat_to_rot(self.q))
        self.p = self.p + self.v * dt + 0.5 * a_W * dt * dt
        self.v = self.v + a_W * dt
        self.q = quat_mul(self.q, quat_exp(self.w * dt + 0.5 * alpha * dt * dt))
        self.q = self.q / np.linalg.norm(self.q)
        self.w = self.w + alpha * dt

    def at(self, t_s: float):
        """(p_W, v_W, q_W_R, omega_R, a_W without gravity) extrapolated to ``t_s``."""
        dt = min(max(t_s - self.t_s, 0.0), self.cfg.horizon_s)
        R = quat_to_rot(self.q)
        a_W, alpha = self._accelerations(R)
        p = self.p + self.v * dt + 0.5 * a_W * dt * dt
        v = self.v + a_W * dt
        q = quat_mul(self.q, quat_exp(self.w * dt + 0.5 * alpha * dt * dt))
        return p, v, q / np.linalg.norm(q), self.w + alpha * dt, a_W - _G_W

    def variances(self) -> tuple[float, float, float]:
        """1-sigma squared of position, velocity and attitude (per axis)."""
        return float(self.pos.P[0, 0]), float(self.pos.P[1, 1]), float(self.att.P[0, 0])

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
