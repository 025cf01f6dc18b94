"""End-effector (probe tip, frame E) estimate: rigid kinematics on the vehicle estimate,
corrected by the end-effector MoCap body for the arm's unmeasured elastic deflection.

Model. The encoders see the motors, not the links: belt and tensegrity bars deflect under
gravity and contact (seed-facts: 4-9 deg at the joints for a 4.5 N tip force). The estimate
is the nominal kinematics plus an offset that is *estimated*::

    p_W_E = p_W_R + R_W_R (p_R_E(q_arm) + d_R)        q_W_E = q_W_R * q_R_E(q_arm) * exp(phi_E)

``d_R`` (m) is the tip offset in the vehicle frame R (the arm's base is fixed in R, so this is
the arm frame up to a constant rotation) and ``phi_E`` (rad) the probe's orientation offset in
E. Between MoCap samples the offsets are held and the kinematics moves the tip with the
vehicle and the joints at every tick, so the controller sees the deflection at 1 kHz, not
only at the MoCap rate.

Velocity. ``v_W_E = v_W_R + R_W_R (omega_R x (p_R_E + d_R) + J_A v_arm + d_R_dot)``: the tip's
velocity includes the arm's elastic motion ``d_R_dot``, the differences of successive fused
offsets over their capture times, low-passed (``deflection_rate_tau_s``). Without it the
"tip velocity" would be the rigid arm's, and the end-effector-PD comparison variant of the
controller (which feeds it back) would not be one.

Correction. A pose of the MoCap body ``ee`` (captured at ``t_c``) is compared with the
nominal tip at ``t_c`` (vehicle state from the estimator's history, joints from the arm
samples): the measured offset ``y_R = R_W_R^T (p_meas - p_W_R) - p_R_E`` feeds one scalar
Kalman filter per axis with a random-walk model (``deflection_walk``), measurement noise =
MoCap noise + the vehicle's position and lever-arm attitude uncertainty, a Mahalanobis gate
and a size limit (glitches). The same for ``phi_E``.

Joints. ``q_arm = J_AM q_motor`` (zero stretched down); FK and its Jacobian are evaluated once
per arm sample (100-200 Hz, ~50 µs) and extrapolated to any time with the joint rates, at
most ``arm_extrapolation_max_s`` (first order: ~30 µm for 1 rad/s over 10 ms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config.estimation import EndEffectorConfig
from ..model import arm
from ..model.robot_model import RobotModel
from .health import Flag
from .quat_batch import exp_small_into, log_into, mul_into, rot_to_quat_into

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
        self.t_s = np.full(capacity, -math.inf)
        self.v_arm = np.zeros((capacity, 2))
        self.p_R_E = np.zeros((capacity, 3))
        self.q_R_E = np.zeros((capacity, 4))
        self.J = np.zeros((capacity, 6, 2))  # [v_E; omega_E] (R) per joint rate
        self.twist = np.zeros((capacity, 6))  # J @ v_arm: [v_E; omega_E] relative to R, in R
        # the same in plain floats, for the 1 kHz output (numpy's per-call cost dominates)
        self.fast: list[tuple] = [((0.0,) * 3, (1.0, 0.0, 0.0, 0.0), (0.0,) * 6)] * capacity
        self.head = -1

    def push(self, t_s, v_arm, p_R_E, q_R_E, J) -> None:
        self.head += 1
        i = self.head % self.capacity
        self.t_s[i], self.v_arm[i], self.p_R_E[i], self.q_R_E[i], self.J[i] = (
            t_s,
            v_arm,
            p_R_E,
            q_R_E,
            J,
        )
        np.matmul(self.J[i], self.v_arm[i], out=self.twist[i])
        self.fast[i] = (
            tuple(self.p_R_E[i].tolist()),
            tuple(self.q_R_E[i].tolist()),
            tuple(self.twist[i].tolist()),
        )

    def at_or_before(self, t_s: float) -> int | None:
        """Ring index of the newest sample taken at or before ``t_s`` (or the oldest held)."""
        if self.head < 0:
            return None
        for s in range(self.head, max(self.head - self.capacity, -1), -1):
            i = s % self.capacity
            if self.t_s[i] <= t_s:
                return i
        return (self.head + 1) % self.capacity if self.head >= self.capacity else 0


class EndEffectorEstimator:
    def __init__(self, model: RobotModel, cfg: EndEffectorConfig):
        self.model = model
        self.cfg = cfg
        self._arm = _ArmRing(64)
        self.t_arm_s = -math.inf
        self.d_R = np.zeros(3)  # tip offset (m, R)
        self.s_d = np.zeros(3)  # its variance per axis
        self.phi_E = np.zeros(3)  # orientation offset (rad, E)
        self.s_phi = np.zeros(3)
        self.d_rate_R = np.zeros(3)  # d_R's rate (m/s, R), low-passed
        self.initialised = False
        self.t_fused_s = -math.inf
        self.fused = 0
        self.gated = 0
        self.last_rejected = False
        self._qtmp = np.zeros(4)
        self._R = np.eye(3)
        self._phi_key: list[float] = [0.0, 0.0, 0.0]
        self._phi_q = (1.0, 0.0, 0.0, 0.0)

    # ---- inputs ----------------------------------------------------------------------------

    def arm_sample(self, t_s: float, q_motor: np.ndarray, v_motor: np.ndarray) -> bool:
        """One arm state (motor side); False if not finite (ignored)."""
        if not (np.isfinite(q_motor).all() and np.isfinite(v_motor).all()):
            return False
        m = self.model
        q_arm = arm.joint_pos_from_motor(m, q_motor)
        v_arm = arm.joint_vel_from_motor(m, v_motor)
        T = arm.arm_transforms(m, q_arm)
        J = arm.arm_jacobian_R(m, q_arm)
        self._arm.push(t_s, v_arm, T[-1][:3, 3], rot_to_quat_into(T[-1][:3, :3], self._qtmp), J)
        self.t_arm_s = t_s
        return True

    def _tip_R(self, t_s: float, p_out: np.ndarray, q_out: np.ndarray) -> np.ndarray | None:
        """Nominal ``(p_R_E, q_R_E)`` at ``t_s`` into the outputs; returns the tip velocity
        relative to R (in R), or None without arm samples."""
        i = self._arm.at_or_before(t_s)
        if i is None:
            return None
        r = self._arm
        h = min(max(t_s - r.t_s[i], 0.0), self.cfg.arm_extrapolation_max_s)
        twist = r.twist[i]  # [v_E; omega_E] in R
        np.multiply(twist[:3], h, out=p_out)
        p_out += r.p_R_E[i]
        mul_into(exp_small_into(twist[3:] * h, self._qtmp), r.q_R_E[i], q_out)
        return twist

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
        if not (np.isfinite(p_W_E).all() and np.isfinite(q_W_E).all()):
            return INVALID
        if x_vehicle is None:
            return NO_VEHICLE
        p_R_E, q_R_E = np.empty(3), np.empty(4)
        if self._tip_R(t_capture_s, p_R_E, q_R_E) is None:
            return NO_ARM
        cfg = self.cfg
        X = x_vehicle.tolist()
        q_WR = X[6:10]
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = _rot(q_WR)
        ex, ey, ez = (a - b for a, b in zip(p_W_E.tolist(), X[0:3], strict=True))
        px, py, pz = p_R_E.tolist()
        y_d = np.array(  # R_W_R^T (p_W_E - p_W_R) - p_R_E
            (
                r00 * ex + r10 * ey + r20 * ez - px,
                r01 * ex + r11 * ey + r21 * ez - py,
                r02 * ex + r12 * ey + r22 * ez - pz,
            )
        )
        qw, qx, qy, qz = _qmul(q_WR, q_R_E.tolist())  # the nominal q_W_E
        n = math.sqrt(sum(c * c for c in q_W_E.tolist()))
        q_rel = _qmul((qw, -qx, -qy, -qz), [c / n for c in q_W_E.tolist()])
        y_phi = log_into(np.array(q_rel), np.empty(3))
        lever2 = float(p_R_E @ p_R_E)
        r_d = cfg.position_std_m**2 + pos_var_m2 + lever2 * att_var_rad2
        r_phi = cfg.attitude_std_rad**2 + att_var_rad2
        if float(np.max(np.abs(y_d))) > cfg.deflection_max_m:
            return self._reject()
        if not self.initialised:
            self.d_R[:], self.s_d[:] = y_d, r_d
            self.phi_E[:], self.s_phi[:] = y_phi, r_phi
            self.d_rate_R[:] = 0.0
            self.initialised = True
            return self._accept(t_capture_s)
        age = max(t_capture_s - self.t_fused_s, 0.0)
        s_d = self.s_d + cfg.deflection_walk_m_sqrt_s**2 * age
        s_phi = self.s_phi + cfg.rotation_walk_rad_sqrt_s**2 * age
        e_d = y_d - self.d_R
        if float(np.sum(e_d**2 / (s_d + r_d))) > cfg.gate_chi2:
            return self._reject()
        k = s_d / (s_d + r_d)
        step = k * e_d
        self.d_R += step
        self.s_d[:] = (1.0 - k) * s_d
        if age > 0.0:  # a late pose (captured before the last fused one) says nothing of it
            a = age / (cfg.deflection_rate_tau_s + age)
            self.d_rate_R += a * (step / age - self.d_rate_R)
        k = s_phi / (s_phi + r_phi)
        self.phi_E += k * (y_phi - self.phi_E)
        self.s_phi[:] = (1.0 - k) * s_phi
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
        """The tip at ``t_s`` from the vehicle state then; None without arm samples.

        Plain floats throughout (3-vectors and one rotation: numpy's per-call cost would be
        most of the 1 kHz budget); the same formulas as :meth:`_tip_R` and the module doc."""
        r = self._arm
        i = r.at_or_before(t_s)
        if i is None:
            return None
        h = min(max(t_s - float(r.t_s[i]), 0.0), self.cfg.arm_extrapolation_max_s)
        (px, py, pz), q_RE, (tvx, tvy, tvz, twx, twy, twz) = r.fast[i]
        # nominal tip in R, extrapolated with the joint rates, plus the estimated offset
        dx, dy, dz = self.d_R.tolist()
        rx, ry, rz = px + tvx * h + dx, py + tvy * h + dy, pz + tvz * h + dz
        X = x_vehicle.tolist()
        q_WR = X[6:10]
        R = _rot(q_WR)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
        p = (
            X[0] + r00 * rx + r01 * ry + r02 * rz,
            X[1] + r10 * rx + r11 * ry + r12 * rz,
            X[2] + r20 * rx + r21 * ry + r22 * rz,
        )
        q = _qmul(_qmul(q_WR, _qmul(_qexp(twx * h, twy * h, twz * h), q_RE)), self._q_phi())
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        if q[0] < 0.0:
            n = -n
        wx, wy, wz = omega_R.tolist()
        ddx, ddy, ddz = self.d_rate_R.tolist()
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
        return EeEstimate(
            np.array(p),
            np.array((q[0] / n, q[1] / n, q[2] / n, q[3] / n)),
            np.array(v),
            np.array(d_W),
            t_s - self.t_fused_s,
        )

    def _q_phi(self) -> tuple[float, float, float, float]:
        """``exp(phi_E)``, recomputed only when ``phi_E`` changed (at a fused pose)."""
        key = self.phi_E.tolist()
        if key != self._phi_key:
            self._phi_key = key
            self._phi_q = _qexp(*key)
        return self._phi_q

    def flags(self, t_now_s: float) -> Flag:
        """End-effector status bits at ``t_now_s`` (see :mod:`.health`)."""
        f = Flag(0)
        if not self.initialised:
            f |= Flag.EE_NOT_INITIALISED
        elif t_now_s - self.t_fused_s > self.cfg.stale_s:
            f |= Flag.EE_STALE
        if self.last_rejected:
            f |= Flag.EE_REJECTED
        if t_now_s - self.t_arm_s > self.cfg.arm_stale_s:
            f |= Flag.ARM_STALE
        return f


# ---- one quaternion / rotation in plain floats (tuples), for the 1 kHz output -------------


def _qmul(p, q) -> tuple[float, float, float, float]:
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def _qexp(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """As :func:`.quat_batch.exp_small_into`."""
    th = math.sqrt(x * x + y * y + z * z)
    s = math.sin(0.5 * th) / th if th > 1e-9 else 0.5 - th * th / 48.0
    return (math.cos(0.5 * th), s * x, s * y, s * z)


def _rot(q) -> tuple[tuple[float, float, float], ...]:
    """As :func:`.quat_batch.rot_into`."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
