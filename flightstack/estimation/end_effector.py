"""End-effector (probe tip, frame E) estimate: rigid kinematics on the vehicle estimate,
corrected by the end-effector MoCap body for the arm's unmeasured elastic deflection.

``p_W_E = p_W_R + R_W_R (p_R_E(q_arm) + d_R)``, ``q_W_E = q_W_R * q_R_E(q_arm) * exp(phi_E)``:
the offsets ``d_R`` (m, in R) and ``phi_E`` (rad, in E) are estimated from each ``ee`` pose
(one gated scalar Kalman filter per axis, random walk) and held between poses, so the tip
follows the vehicle and the joints at 1 kHz. ``v_W_E`` includes the offset's rate. Plain
Python floats. The model, velocity, correction and joint extrapolation: docs/estimation.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config.estimation import EndEffectorConfig
from ..model.arm_floats import ArmFloats
from ..model.quat_floats import qexp, qlog, qmul, qnormalize, quat_to_rot_rows
from ..model.robot_model import RobotModel
from .health import Flag

FUSED, GATED, NO_ARM, NO_VEHICLE, INVALID = range(5)


@dataclass
class EeEstimate:
    p_W_E: np.ndarray
    q_W_E: np.ndarray
    v_W_E: np.ndarray
    deflection_W: np.ndarray  # R_W_R d_R
    mocap_age_s: float  # inf before the first fused pose


class _ArmRing:
    """Recent arm samples with their kinematics, for the tip at any recent time."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self.t_s = [-math.inf] * capacity
        # per sample: p_R_E (3), q_R_E (4), twist [v_E; omega_E] relative to R, in R (6)
        self.tip: list[tuple] = [((0.0,) * 3, (1.0, 0.0, 0.0, 0.0), (0.0,) * 6)] * capacity
        self.head = -1

    def push(self, t_s: float, tip: tuple) -> None:
        self.head += 1
        i = self.head % self.capacity
        self.t_s[i] = t_s
        self.tip[i] = tip

    def at_or_before(self, t_s: float) -> int | None:
        """Ring index of the newest sample taken at or before ``t_s`` (or the oldest held)."""
        if self.head < 0:
            return None
        ts, cap = self.t_s, self.capacity
        for s in range(self.head, max(self.head - cap, -1), -1):
            i = s % cap
            if ts[i] <= t_s:
                return i
        return (self.head + 1) % cap if self.head >= cap else 0


class EndEffectorEstimator:
    def __init__(self, model: RobotModel, cfg: EndEffectorConfig):
        self.model = model
        self.cfg = cfg
        self._kin = ArmFloats(model)
        self._arm = _ArmRing(64)
        self.t_arm_s = -math.inf
        # the offsets' filter, per axis in plain floats
        self.d_R = [0.0, 0.0, 0.0]  # tip offset (m, R)
        self.s_d = [0.0, 0.0, 0.0]  # its variance per axis
        self.phi_E = [0.0, 0.0, 0.0]  # orientation offset (rad, E)
        self.s_phi = [0.0, 0.0, 0.0]
        self.d_rate_R = [0.0, 0.0, 0.0]  # d_R's rate (m/s, R), low-passed
        self.initialised = False
        self.t_fused_s = -math.inf
        self.fused = 0
        self.gated = 0
        self.last_rejected = False
        self._phi_q = (1.0, 0.0, 0.0, 0.0)  # exp(phi_E), kept with phi_E

    # ---- inputs ----------------------------------------------------------------------------

    def arm_sample(self, t_s: float, q_motor: np.ndarray, v_motor: np.ndarray) -> bool:
        """One arm state (motor side); False if not finite (ignored)."""
        q_m, v_m = q_motor.tolist(), v_motor.tolist()
        if not all(map(math.isfinite, q_m + v_m)):
            return False
        kin = self._kin
        self._arm.push(t_s, kin.tip(kin.joints(q_m), kin.joints(v_m)))
        self.t_arm_s = t_s
        return True

    def _tip_R(self, t_s: float):
        """Nominal ``(p_R_E, q_R_E, twist)`` at ``t_s`` (tuples; the twist relative to R, in
        R), or None without arm samples."""
        r = self._arm
        i = r.at_or_before(t_s)
        if i is None:
            return None
        h = min(max(t_s - r.t_s[i], 0.0), self.cfg.arm_extrapolation_max_s)
        (px, py, pz), q_RE, twist = r.tip[i]
        tvx, tvy, tvz, twx, twy, twz = twist
        p = (tvx * h + px, tvy * h + py, tvz * h + pz)
        return p, qmul(qexp(twx * h, twy * h, twz * h), q_RE), twist

    # ---- correction ------------------------------------------------------------------------

    def mocap(
        self,
        t_capture_s: float,
        p_W_E: np.ndarray,
        q_W_E: np.ndarray,
        x_vehicle: np.ndarray | None,
        pos_var_m2: float,
        att_var_rad2: float,
    ) -> int:
        """Fuse the end-effector pose captured at ``t_capture_s``; ``x_vehicle`` is the
        vehicle's nominal state at that time (None if unknown), the variances its pose's."""
        p_meas, q_meas = p_W_E.tolist(), q_W_E.tolist()
        if not all(map(math.isfinite, p_meas + q_meas)):
            return INVALID
        if x_vehicle is None:
            return NO_VEHICLE
        tip = self._tip_R(t_capture_s)
        if tip is None:
            return NO_ARM
        (px, py, pz), q_R_E, _ = tip
        cfg = self.cfg
        X = x_vehicle.tolist()
        q_WR = X[6:10]
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = quat_to_rot_rows(q_WR)
        ex, ey, ez = (a - b for a, b in zip(p_meas, X[0:3], strict=True))
        y_d = (  # R_W_R^T (p_W_E - p_W_R) - p_R_E
            r00 * ex + r10 * ey + r20 * ez - px,
            r01 * ex + r11 * ey + r21 * ez - py,
            r02 * ex + r12 * ey + r22 * ez - pz,
        )
        qw, qx, qy, qz = qmul(q_WR, q_R_E)  # the nominal q_W_E
        y_phi = qlog(qmul((qw, -qx, -qy, -qz), qnormalize(q_meas)))
        lever2 = px * px + py * py + pz * pz
        r_d = cfg.position_std_m**2 + pos_var_m2 + lever2 * att_var_rad2
        r_phi = cfg.attitude_std_rad**2 + att_var_rad2
        if max(map(abs, y_d)) > cfg.deflection_max_m:
            return self._reject()
        if not self.initialised:
            self.d_R, self.s_d = list(y_d), [r_d] * 3
            self.phi_E, self.s_phi = list(y_phi), [r_phi] * 3
            self._phi_q = qexp(*y_phi)
            self.d_rate_R = [0.0, 0.0, 0.0]
            self.initialised = True
            return self._accept(t_capture_s)
        age = max(t_capture_s - self.t_fused_s, 0.0)
        walk_d = cfg.deflection_walk_m_sqrt_s**2 * age
        walk_phi = cfg.rotation_walk_rad_sqrt_s**2 * age
        s_d = [v + walk_d for v in self.s_d]
        s_phi = [v + walk_phi for v in self.s_phi]
        e_d = [y - d for y, d in zip(y_d, self.d_R, strict=True)]
        if sum(e * e / (s + r_d) for e, s in zip(e_d, s_d, strict=True)) > cfg.gate_chi2:
            return self._reject()
        k = [s / (s + r_d) for s in s_d]
        step = [ki * e for ki, e in zip(k, e_d, strict=True)]
        self.d_R = [d + st for d, st in zip(self.d_R, step, strict=True)]
        self.s_d = [(1.0 - ki) * s for ki, s in zip(k, s_d, strict=True)]
        if age > 0.0:  # a late pose (captured before the last fused one) says nothing of it
            a = age / (cfg.deflection_rate_tau_s + age)
            self.d_rate_R = [
                dr + a * (st / age - dr) for dr, st in zip(self.d_rate_R, step, strict=True)
            ]
        k = [s / (s + r_phi) for s in s_phi]
        self.phi_E = [ph + ki * (y - ph) for ph, ki, y in zip(self.phi_E, k, y_phi, strict=True)]
        self.s_phi = [(1.0 - ki) * s for ki, s in zip(k, s_phi, strict=True)]
        self._phi_q = qexp(*self.phi_E)
        return self._accept(t_capture_s)

    def _accept(self, t_capture_s: float) -> int:
        self.t_fused_s = max(self.t_fused_s, t_capture_s)
        self.fused += 1
        self.last_rejected = False
        return FUSED

    def _reject(self) -> int:
        self.gated += 1
        self.last_rejected = True
        return GATED

    # ---- output ----------------------------------------------------------------------------

    def estimate(self, t_s: float, x_vehicle: np.ndarray, omega_R: np.ndarray) -> EeEstimate | None:
        """The tip at ``t_s`` from the vehicle state then; None without arm samples."""
        est = self.estimate_floats(t_s, x_vehicle.tolist(), omega_R.tolist())
        if est is None:
            return None
        p, q, v, d_W, age = est
        return EeEstimate(np.array(p), np.array(q), np.array(v), np.array(d_W), age)

    def estimate_floats(self, t_s: float, X: list[float], omega_R) -> tuple | None:
        """:meth:`estimate` from the vehicle state ``X`` (16 floats) and ``omega_R`` (3), as
        tuples ``(p_W_E, q_W_E, v_W_E, deflection_W, mocap_age_s)``.

        Plain floats throughout (3-vectors and one rotation: numpy's per-call cost would be
        most of the 1 kHz budget); the same formulas as :meth:`_tip_R` and the module doc."""
        r = self._arm
        i = r.at_or_before(t_s)
        if i is None:
            return None
        h = min(max(t_s - r.t_s[i], 0.0), self.cfg.arm_extrapolation_max_s)
        (px, py, pz), q_RE, (tvx, tvy, tvz, twx, twy, twz) = r.tip[i]
        # nominal tip in R, extrapolated with the joint rates, plus the estimated offset
        dx, dy, dz = self.d_R
        rx, ry, rz = px + tvx * h + dx, py + tvy * h + dy, pz + tvz * h + dz
        q_WR = X[6:10]
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = quat_to_rot_rows(q_WR)
        p = (
            X[0] + r00 * rx + r01 * ry + r02 * rz,
            X[1] + r10 * rx + r11 * ry + r12 * rz,
            X[2] + r20 * rx + r21 * ry + r22 * rz,
        )
        q = qmul(qmul(q_WR, qmul(qexp(twx * h, twy * h, twz * h), q_RE)), self._phi_q)
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        if q[0] < 0.0:
            n = -n
        wx, wy, wz = omega_R
        ddx, ddy, ddz = self.d_rate_R
        ux = wy * rz - wz * ry + tvx + ddx  # omega x r + J_A v_arm + d_R_dot, in R
        uy = wz * rx - wx * rz + tvy + ddy
        uz = wx * ry - wy * rx + tvz + ddz
        v = (
            X[3] + r00 * ux + r01 * uy + r02 * uz,
            X[4] + r10 * ux + r11 * uy + r12 * uz,
            X[5] + r20 * ux + r21 * uy + r22 * uz,
        )
        d_W = (
            r00 * dx + r01 * dy + r02 * dz,
            r10 * dx + r11 * dy + r12 * dz,
            r20 * dx + r21 * dy + r22 * dz,
        )
        return p, (q[0] / n, q[1] / n, q[2] / n, q[3] / n), v, d_W, t_s - self.t_fused_s

    def flags(self, t_now_s: float) -> Flag:
        """End-effector status bits at ``t_now_s`` (see :mod:`.health`)."""
        return Flag(self.flag_bits(t_now_s))

    def flag_bits(self, t_now_s: float) -> int:
        """:meth:`flags` as a plain int (cheaper at 1 kHz than the enum's operators)."""
        f = 0
        if not self.initialised:
            f |= _EE_NOT_INITIALISED
        elif t_now_s - self.t_fused_s > self.cfg.stale_s:
            f |= _EE_STALE
        if self.last_rejected:
            f |= _EE_REJECTED
        if t_now_s - self.t_arm_s > self.cfg.arm_stale_s:
            f |= _ARM_STALE
        return f


_EE_NOT_INITIALISED = int(Flag.EE_NOT_INITIALISED)
_EE_STALE = int(Flag.EE_STALE)
_EE_REJECTED = int(Flag.EE_REJECTED)
_ARM_STALE = int(Flag.ARM_STALE)
