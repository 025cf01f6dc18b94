"""The vehicle estimator: the UKF driven by IMU samples, corrected by MoCap poses at their
capture times, with its guards (NaN, gaps, gating, re-initialisation) and counters.

Pure: samples in (times on the stack's clock), state out. Not initialised until the first
valid pose; then one prediction per IMU sample (long intervals bridged in sub-steps, IMU_GAP
and a restart past ``gap_s`` / ``stale_s``) and every pose fused at its capture time unless
gated; a NaN, a broken covariance or a run of consistent gated poses resets it. The life
cycle in full: docs/estimation.md.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from ..config.estimation import EstimationConfig
from ..model.quat_batch import rot_into
from . import kernels as K
from . import layout as L
from .compiled import KernelSteps
from .health import Flag
from .history import History
from .late_fusion import carry_linear, replay
from .noise_scale import NoiseScale
from .pose_update import PoseUpdater, apply_correction
from .process import G_W, ImuProcess
from .sigma import NotPositiveDefinite, SigmaPoints
from .ukf import ErrorStateUkf

_dot = np.dot  # called with positional outputs

FUSED, GATED, TOO_LATE, OUT_OF_ORDER, INVALID, INITIALISED = range(6)


@dataclass
class Counters:
    imu_samples: int = 0
    imu_gaps: int = 0
    imu_out_of_order: int = 0
    imu_invalid: int = 0
    poses_fused: int = 0
    poses_gated: int = 0
    poses_too_late: int = 0
    poses_out_of_order: int = 0
    poses_invalid: int = 0
    resets: int = 0  # re-initialisations after NaN, broken covariance or lost track
    reinits_refused: int = 0  # lost track, but the gated poses were not one motion: kept
    poses_beyond_noise: int = 0  # gated: their spread is beyond noise_scale_max (garbage)
    poses_scattered: int = 0  # gated: the poses gated before them were not one motion
    reopened: int = 0  # covariance re-opened after the MoCap noise scale jumped
    last_delay_steps: int = 0  # how many stored steps the last fused pose went back

    @property
    def errors(self) -> int:
        return (
            self.imu_out_of_order
            + self.imu_invalid
            + self.poses_gated
            + self.poses_too_late
            + self.poses_out_of_order
            + self.poses_invalid
            + self.resets
        )


def initial_covariance(cfg: EstimationConfig) -> np.ndarray:
    c = cfg.init
    std = np.repeat(
        [
            c.position_std_m,
            c.velocity_std_m_s,
            c.attitude_std_rad,
            c.gyro_bias_std_rad_s,
            c.acc_bias_std_m_s2,
        ],
        3,
    )
    return np.diag(std**2)


class VehicleEstimator:
    def __init__(self, cfg: EstimationConfig, kernel: str | None = None):
        """``kernel``: "compiled" or "numpy" (default: ``cfg.kernel``)."""
        self.cfg = cfg
        self.kernel = cfg.kernel if kernel is None else kernel
        if self.kernel not in ("compiled", "numpy"):
            raise ValueError(f"kernel must be 'compiled' or 'numpy', not {self.kernel!r}")
        sp = cfg.sigma_points
        self.sigma = SigmaPoints(L.N_ERROR, sp.alpha, sp.beta, sp.kappa)
        imu = cfg.imu
        process = ImuProcess(
            self.sigma.n_sigma,
            imu.gyro_noise_rad_s_sqrt_hz,
            imu.acc_noise_m_s2_sqrt_hz,
            imu.gyro_bias_walk_rad_s_sqrt_s,
            imu.acc_bias_walk_m_s2_sqrt_s,
        )
        self.ukf = ErrorStateUkf(self.sigma, process)
        mc = cfg.mocap
        R_meas = np.diag(np.repeat([mc.position_std_m**2, mc.attitude_std_rad**2], 3))
        self.updater = PoseUpdater(self.sigma, np.array(mc.offset_R_m), R_meas)
        self.noise = NoiseScale(mc.noise_adapt_window, mc.noise_scale_max, np.diagonal(R_meas))
        capacity = math.ceil(mc.history_s / imu.dt_min_s) + 2  # covers history_s at any dt
        self.history = History(capacity)
        self.P0 = initial_covariance(cfg)
        h = cfg.health
        self._var_max = (
            h.position_std_max_m**2,
            h.velocity_std_max_m_s**2,
            h.attitude_std_max_rad**2,
        )
        self._linear = mc.late_fusion == "linear"
        # The covariance over every n samples at once (the mean at every sample); the
        # reference late fusion (replay) re-predicts every stored sample in full: n = 1 there.
        self._every = imu.covariance_every_n if self._linear else 1
        n = L.N_ERROR
        self._iv_x = np.zeros(L.N_NOMINAL)  # the interval's start: nominal state ...
        self._iv_P = np.zeros((n, n))  # ... and covariance
        self._iv_n = 0  # samples in the interval so far
        self._iv_dt = 0.0
        self._iv_u = (0.0,) * 6  # sum of the step inputs times their dt: gyro (3), acc (3)
        self._eye = np.eye(n)
        self._eye.flags.writeable = False
        self._A = np.zeros((n, n))  # (F - I) / T of the last interval: the error dynamics
        self._F_step = np.eye(n)  # I + A dt: the transition of one step inside an interval
        self._G, self._G_tmp = np.eye(n), np.eye(n)  # product of an interval's F_step so far
        self._limits = SimpleNamespace(  # what flag_bits reads at 1 kHz, looked up once
            imu_stale_s=imu.stale_s,
            mocap_stale_s=mc.stale_s,
            min_updates=cfg.init.min_updates,
            gyro_bias_max=imu.gyro_bias_max_rad_s,
            acc_bias_max=imu.acc_bias_max_m_s2,
        )
        self._P_diag = self.ukf.P.reshape(-1)[:: L.N_ERROR + 1]  # a view: P's diagonal
        self.counters = Counters()
        self.initialised = False
        self.t_s = -math.inf  # time of the newest IMU sample
        self.t_pose_s = -math.inf  # capture time of the newest fused pose
        self.updates_since_init = 0
        self.consecutive_rejects = 0
        self._rejected: deque[tuple[float, list[float]]] = deque(
            maxlen=mc.max_consecutive_rejects
        )  # (capture time, position) of the poses gated in a row
        self._scattered = False  # ... they do not move as one body (see mocap())
        self.sticky = 0  # bits NAN_RESET, IMU_GAP, MOCAP_REJECTED, MOCAP_TOO_LATE (an int)
        self.last_reset_reason = ""
        self._gyro_l = [0.0, 0.0, 0.0]  # newest IMU sample (plain floats)
        self._acc_l = [0.0, 0.0, 0.0]
        self._have_sample = False
        self._u_gyro = (0.0, 0.0, 0.0)  # step-averaged input
        self._u_acc = (0.0, 0.0, 0.0)
        self._R = np.eye(3)
        self._f = np.zeros(3)
        self._a = np.zeros(3)
        self._biases = np.zeros(6)  # kept across a reset when sane
        self._k = None
        if self.kernel == "compiled":
            self._k = KernelSteps(self.ukf, self.history, self.updater)

    # ---- IMU -------------------------------------------------------------------------------

    def imu(self, t_s: float, gyro_R: np.ndarray, acc_R: np.ndarray) -> None:
        """One IMU sample (rad/s, m/s^2, in R) taken at ``t_s``."""
        g, a = gyro_R.tolist(), acc_R.tolist()
        if not (math.isfinite(t_s) and all(map(math.isfinite, g + a))):
            self.counters.imu_invalid += 1
            if self.initialised:
                self._reset("non-finite IMU sample")
            return
        if self._have_sample and t_s <= self.t_s:
            self.counters.imu_out_of_order += 1
            return
        self.counters.imu_samples += 1
        if not self._have_sample or not self.initialised:
            self._take_sample(t_s, g, a)
            return
        cfg = self.cfg.imu
        dt_raw = t_s - self.t_s
        if dt_raw > cfg.stale_s:
            # The stream broke for longer than the state can be trusted: start again from
            # the next pose rather than dead-reckon across the hole.
            self._take_sample(t_s, g, a)
            self._reset("IMU silent for longer than imu.stale_s", nan=False)
            return
        if dt_raw > cfg.gap_s:
            self.counters.imu_gaps += 1
            self.sticky |= _IMU_GAP
        (g0, g1, g2), (a0, a1, a2) = self._gyro_l, self._acc_l
        self._u_gyro = ((g0 + g[0]) * 0.5, (g1 + g[1]) * 0.5, (g2 + g[2]) * 0.5)
        self._u_acc = ((a0 + a[0]) * 0.5, (a1 + a[1]) * 0.5, (a2 + a[2]) * 0.5)
        t_prev = self.t_s
        self._take_sample(t_s, g, a)
        # A gap longer than one step is bridged in equal sub-steps with the input held, so
        # that the state and its covariance cover the real interval.
        n_sub = math.ceil(dt_raw / cfg.dt_max_s - 1e-9) if dt_raw > cfg.dt_max_s else 1
        dt = max(dt_raw / n_sub, cfg.dt_min_s)
        for j in range(1, n_sub + 1):
            if not self._predict(t_prev + j * dt if j < n_sub else t_s, dt):
                return

    def _predict(self, t_s: float, dt: float) -> bool:
        if self._k is not None:
            status = self._k.predict(t_s, dt, self._u_gyro, self._u_acc, self._every,
                                     self._linear)  # fmt: skip
            if status == K.OK:
                return True
            if status == K.NOT_POSITIVE_DEFINITE:
                self._reset("covariance not positive definite")
            else:
                self._reset("non-finite state")
            return False
        ukf = self.ukf
        F = ukf.F
        try:
            if self._every == 1:
                ukf.predict(self._u_gyro, self._u_acc, dt, transition=self._linear)
            else:
                F = self._predict_in_interval(dt)
        except NotPositiveDefinite:
            self._reset("covariance not positive definite")
            return False
        if not self._finite():
            self._reset("non-finite state")
            return False
        self.history.push(t_s, ukf.x, ukf.P, F, self._u_gyro, self._u_acc, dt)
        return True

    def _predict_in_interval(self, dt: float) -> np.ndarray:
        """``covariance_every_n`` > 1: the mean over this step, the covariance by the
        linear transition ``F = I + A dt`` of the last interval's error dynamics; at the
        interval's last step, the covariance over the whole interval from its start, by the
        unscented transform with the interval's mean input, and ``A`` regressed from it.
        Returns the step's transition, which the late fusion carries corrections with: over
        an interval their product is the unscented one (the last step's is
        ``F_interval G^-1``, ``G`` the product of the others), so that a correction carried
        across an interval's end meets the covariance the transform made there.

        A pose fused, a reset or a re-opened covariance starts a new interval
        (:meth:`_start_interval`), so the interval's start always holds what they did.
        Against the covariance at every sample (tests/estimation/test_decimated.py): the
        same errors to 5 %, the estimates within 0.1 mm during the first convergence and
        micrometres after.
        """
        g, a = self._u_gyro, self._u_acc
        F = self._F_step
        np.multiply(self._A, dt, out=F)
        F += self._eye
        self.ukf.predict_mean(g, a, dt, F)
        ug0, ug1, ug2, ua0, ua1, ua2 = self._iv_u
        self._iv_u = (
            ug0 + g[0] * dt, ug1 + g[1] * dt, ug2 + g[2] * dt,
            ua0 + a[0] * dt, ua1 + a[1] * dt, ua2 + a[2] * dt,
        )  # fmt: skip
        self._iv_dt += dt
        self._iv_n += 1
        if self._iv_n < self._every:
            _dot(F, self._G, self._G_tmp)  # G = F G: the interval's transition so far
            self._G, self._G_tmp = self._G_tmp, self._G
            return F
        T = self._iv_dt
        u = [v / T for v in self._iv_u]
        ukf = self.ukf
        ukf.predict_interval(self._iv_x, self._iv_P, u[0:3], u[3:6], T, transition=True)
        np.subtract(ukf.F, self._eye, out=self._A)
        self._A *= 1.0 / T
        _dot(ukf.F, np.linalg.inv(self._G), F)  # this step's share of the interval's transition
        self._start_interval()
        return F

    def _start_interval(self) -> None:
        """The covariance's next interval starts from the current state."""
        if self._k is not None:
            self._k.start_interval()
            return
        self._iv_x[:] = self.ukf.x
        self._iv_P[:] = self.ukf.P
        self._G[:] = self._eye
        self._iv_n = 0
        self._iv_dt = 0.0
        self._iv_u = (0.0,) * 6

    def _take_sample(self, t_s: float, gyro_R: list[float], acc_R: list[float]) -> None:
        self.t_s = t_s
        self._gyro_l = gyro_R
        self._acc_l = acc_R
        self._have_sample = True

    def _finite(self) -> bool:
        """The state and the covariance's trace are finite (plain floats: cheaper at 1 kHz)."""
        return all(map(math.isfinite, self.ukf.x.tolist())) and math.isfinite(
            sum(self._P_diag.tolist())
        )

    # ---- MoCap -----------------------------------------------------------------------------

    def mocap(self, t_capture_s: float, p_W_M: np.ndarray, q_W_M: np.ndarray) -> int:
        """Fuse the vehicle pose captured at ``t_capture_s``; returns FUSED, GATED, ..."""
        c = self.counters
        q_l, p_l = q_W_M.tolist(), p_W_M.tolist()
        qn = math.sqrt(sum(v * v for v in q_l)) if all(map(math.isfinite, q_l)) else math.nan
        if not (all(map(math.isfinite, p_l)) and math.isfinite(t_capture_s)) or abs(qn - 1) > 1e-3:
            c.poses_invalid += 1
            return INVALID
        if not self.initialised:
            self._initialise(t_capture_s, p_W_M, q_W_M / qn)
            return INITIALISED
        if t_capture_s < self.t_pose_s:
            c.poses_out_of_order += 1
            return OUT_OF_ORDER
        mc = self.cfg.mocap
        too_old = self.t_s - t_capture_s > mc.history_s
        s = None if too_old else self.history.find(t_capture_s, mc.future_tolerance_s)
        if s is None:
            c.poses_too_late += 1
            self.sticky |= _MOCAP_TOO_LATE
            return TOO_LATE
        self.sticky &= ~_MOCAP_TOO_LATE
        i = self.history.slot(s)
        if self._k is not None:
            corr = self._k.correction(i, p_l, [v / qn for v in q_l], mc.gate_chi2)
        else:
            x_c, P_c = self.history.x[i], self.history.P[i]
            corr = self.updater.correction(x_c, P_c, p_W_M, q_W_M / qn, mc.gate_chi2)
        R_used = np.diagonal(self.updater.R_meas)
        old_scale = max(self.noise.scale_p, self.noise.scale_a)
        # The poses gated in a row so far scatter more than a body can move: the MoCap reports
        # noise as tracked. Then no pose is fused, and the noise adaptation (which follows the
        # garbage up) may not re-open the covariance: with it re-opened, one garbage pose in
        # the gate moved the state by 25 cm, and the velocity with it.
        scattered = self._scattered
        if corr.S_diag is not None and self.noise.observe(corr.innovation, corr.S_diag, R_used):
            self.updater.set_noise_scale(self.noise.scale_p, self.noise.scale_a)
            if not scattered and max(self.noise.scale_p, self.noise.scale_a) > 2.0 * old_scale:
                self._reopen()
        if self.noise.beyond:
            c.poses_beyond_noise += 1
        if scattered:
            c.poses_scattered += 1
        if not corr.accepted or self.noise.beyond or scattered:
            c.poses_gated += 1
            self.consecutive_rejects += 1
            self.sticky |= _MOCAP_REJECTED
            self._rejected.append((t_capture_s, p_l))
            one_motion = _one_motion(self._rejected, mc.reinit_consistency_m)
            self._scattered = len(self._rejected) >= _SCATTER_MIN_POSES and not one_motion
            if self.consecutive_rejects >= mc.max_consecutive_rejects:
                if not scattered and one_motion:
                    self._reset("lost track: poses gated in a row", nan=False)
                    self._initialise(t_capture_s, p_W_M, q_W_M / qn)
                else:
                    c.reinits_refused += 1
            return GATED
        if self._linear and self._k is not None:
            self._k.carry(s)  # and the filter's state from the head, a new interval
        elif self._linear:
            carry_linear(self.history, s, corr.B, corr.w)
        else:
            replay(
                self.history,
                s,
                self.ukf,
                lambda x, P: apply_correction(x, P, corr.dx, corr.B),
                transition=False,
            )
        if not (self._linear and self._k is not None):
            h = self.history.slot(self.history.head)
            self.ukf.set_state(self.history.x[h], self.history.P[h])
            self._start_interval()
        if not self._finite():
            self._reset("non-finite state after an update")
            return INVALID
        c.poses_fused += 1
        c.last_delay_steps = self.history.head - s
        self.consecutive_rejects = 0
        self._rejected.clear()
        self._scattered = False
        self.updates_since_init += 1
        if self.updates_since_init >= self.cfg.init.min_updates:
            self.sticky &= ~_NAN_RESET  # converged again after a reset
        self.t_pose_s = t_capture_s
        self.sticky &= ~(_MOCAP_REJECTED | _IMU_GAP)
        return FUSED

    def _reopen(self) -> None:
        """The MoCap turned out much noisier than assumed: the poses fused under the too
        small noise made the filter over-confident (its errors are those of the MoCap, its
        covariance that of the configuration). Give every variance back at least its initial
        value, in the current state and every stored step (late poses use those), so that
        the filter re-converges under the new noise instead of ignoring it."""
        var0 = np.diagonal(self.P0)
        k = np.arange(L.N_ERROR)
        self.ukf.P[k, k] = np.maximum(np.diagonal(self.ukf.P), var0)
        idx = self.history.slots(self.history.oldest)
        P = self.history.P[idx]
        P[:, k, k] = np.maximum(P[:, k, k], var0)
        self.history.P[idx] = P
        self._start_interval()
        self.counters.reopened += 1

    # ---- initialisation and reset ----------------------------------------------------------

    def _initialise(self, t_capture_s: float, p_W_M: np.ndarray, q_W_M: np.ndarray) -> None:
        x = np.zeros(L.N_NOMINAL)
        x[L.X_Q] = q_W_M if q_W_M[0] >= 0 else -q_W_M
        rot_into(x[L.X_Q], self._R)
        x[L.X_P] = p_W_M - self._R @ np.array(self.cfg.mocap.offset_R_m)
        x[10:16] = self._biases
        t0 = self.t_s if self._have_sample else t_capture_s
        # The pose is placed at the newest IMU time: the unknown velocity during its age
        # adds to the position uncertainty.
        P0 = self.P0.copy()
        age = max(t0 - t_capture_s, 0.0)
        P0[0:3, 0:3] += np.eye(3) * (self.cfg.init.velocity_std_m_s * age) ** 2
        self.ukf.set_state(x, P0)
        self.ukf.F[:] = np.eye(L.N_ERROR)
        self._start_interval()
        self.t_s = t0
        self.history.clear()
        self.history.push(t0, self.ukf.x, self.ukf.P, self.ukf.F, self._gyro_l, self._acc_l, 0.0)
        self.initialised = True
        self.updates_since_init = 1
        self.consecutive_rejects = 0
        self._rejected.clear()
        self._scattered = False
        self.t_pose_s = t_capture_s
        self.sticky &= ~(_IMU_GAP | _MOCAP_REJECTED | _MOCAP_TOO_LATE)

    def _reset(self, reason: str, nan: bool = True) -> None:
        """Drop the state; the next valid pose re-initialises. Biases survive if sane.

        The newest valid IMU sample is kept: it was checked before it was stored, and the
        next sample steps from it."""
        b = self.ukf.x[10:16]
        imu = self.cfg.imu
        sane = (
            self.initialised
            and np.isfinite(b).all()
            and np.all(np.abs(b[:3]) <= imu.gyro_bias_max_rad_s)
            and np.all(np.abs(b[3:]) <= imu.acc_bias_max_m_s2)
        )
        self._biases[:] = b if sane else 0.0
        self.counters.resets += 1
        self.last_reset_reason = reason
        self.initialised = False
        self.history.clear()
        if nan:
            self.sticky |= _NAN_RESET

    # ---- outputs ---------------------------------------------------------------------------

    @property
    def x(self) -> np.ndarray:
        return self.ukf.x

    @property
    def P(self) -> np.ndarray:
        return self.ukf.P

    def omega_R(self) -> np.ndarray:
        """Angular velocity (rad/s, R): the newest gyro sample minus the bias estimate."""
        return np.array(self._gyro_l) - self.ukf.x[L.X_BG]

    def a_W(self) -> np.ndarray:
        """Acceleration (m/s^2, W), gravity removed: R (acc - b_a) + g."""
        rot_into(self.ukf.x[L.X_Q], self._R)
        np.subtract(self._acc_l, self.ukf.x[L.X_BA], out=self._f)
        np.matmul(self._R, self._f, out=self._a)
        return self._a + G_W

    @property
    def P_diag(self) -> np.ndarray:
        """The variances (a view of ``P``'s diagonal)."""
        return self._P_diag

    def rates_floats(self, X: list[float]) -> tuple[tuple, tuple]:
        """``(omega_R, a_W)`` as :meth:`omega_R` and :meth:`a_W`, from the state ``X`` as 16
        plain floats (the 1 kHz output: numpy's per-call cost exceeds the arithmetic)."""
        g0, g1, g2 = self._gyro_l
        a0, a1, a2 = self._acc_l
        f0, f1, f2 = a0 - X[13], a1 - X[14], a2 - X[15]
        w, x, y, z = X[6:10]
        omega = (g0 - X[10], g1 - X[11], g2 - X[12])
        a_W = (
            (1 - 2 * (y * y + z * z)) * f0 + 2 * (x * y - w * z) * f1 + 2 * (x * z + w * y) * f2,
            2 * (x * y + w * z) * f0 + (1 - 2 * (x * x + z * z)) * f1 + 2 * (y * z - w * x) * f2,
            2 * (x * z - w * y) * f0
            + 2 * (y * z + w * x) * f1
            + (1 - 2 * (x * x + y * y)) * f2
            - _G,
        )
        return omega, a_W

    def state_at(self, t_s: float) -> np.ndarray | None:
        """Nominal state of the stored step nearest ``t_s`` (a view), None if not stored."""
        if not self.initialised:
            return None
        s = self.history.find(t_s, self.cfg.mocap.future_tolerance_s)
        return None if s is None else self.history.x[self.history.slot(s)]

    def flags(self, t_now_s: float) -> Flag:
        """Vehicle status bits at ``t_now_s`` (see :mod:`.health`)."""
        return Flag(self.flag_bits(t_now_s))

    def flag_bits(self, t_now_s: float) -> int:
        """:meth:`flags` as a plain int (cheaper at 1 kHz than the enum's operators)."""
        lim = self._limits
        f = self.sticky
        if t_now_s - self.t_s > lim.imu_stale_s:
            f |= _IMU_STALE
        if not self.initialised:
            return f | _NOT_INITIALISED
        if self.updates_since_init < lim.min_updates:
            f |= _CONVERGING
        if t_now_s - self.t_pose_s > lim.mocap_stale_s:
            f |= _MOCAP_STALE
        d = self._P_diag.tolist()
        var_p, var_v, var_a = self._var_max
        if max(d[0:3]) > var_p or max(d[3:6]) > var_v or max(d[6:9]) > var_a:
            f |= _COVARIANCE_HIGH
        if self.noise.adapted:
            f |= _MOCAP_NOISE_ADAPTED
        b = self.ukf.x.tolist()
        b_g, b_a = max(map(abs, b[10:13])), max(map(abs, b[13:16]))
        if b_g > lim.gyro_bias_max or b_a > lim.acc_bias_max:
            f |= _BIAS_LIMIT
        return f


_G = -float(G_W[2])
(_NOT_INITIALISED, _CONVERGING, _MOCAP_STALE, _IMU_STALE, _IMU_GAP, _COVARIANCE_HIGH, _NAN_RESET,
 _MOCAP_REJECTED, _MOCAP_TOO_LATE, _BIAS_LIMIT, _MOCAP_NOISE_ADAPTED) = (
    int(f) for f in (
        Flag.NOT_INITIALISED, Flag.CONVERGING, Flag.MOCAP_STALE, Flag.IMU_STALE, Flag.IMU_GAP,
        Flag.COVARIANCE_HIGH, Flag.NAN_RESET, Flag.MOCAP_REJECTED, Flag.MOCAP_TOO_LATE,
        Flag.BIAS_LIMIT, Flag.MOCAP_NOISE_ADAPTED,
    )
)  # fmt: skip


_SCATTER_MIN_POSES = 5  # gated poses in a row before their scatter is judged


def _one_motion(poses: deque[tuple[float, list[float]]], rms_max_m: float) -> bool:
    """The poses' positions lie within ``rms_max_m`` RMS of one constant-velocity line: a
    body the filter lost, not a MoCap reporting noise as a tracked body."""
    t = np.array([tp[0] for tp in poses])
    p = np.array([tp[1] for tp in poses])
    A = np.stack([np.ones_like(t), t - t.mean()], axis=1)
    coef = np.linalg.lstsq(A, p, rcond=None)[0]
    r = p - A @ coef
    return float(np.sqrt(np.mean(np.sum(r * r, axis=1)))) <= rms_max_m
