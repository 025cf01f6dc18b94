"""The ``ukf`` task: the vehicle estimator and the end-effector estimate at 1 kHz.

Reads queues of ``imu``, ``arm/state``, ``mocap/othex``, ``mocap/ee`` and ``wrench`` (no
sample lost when a tick is late); publishes ``state`` and ``ee`` every tick once initialised,
and ``health`` (component "ukf"). ``state`` comes from the IMU-free estimate, with the
MOCAP_ONLY bit, while :class:`~flightstack.estimation.imu_fault.ImuFaultJudge` says so. With
``estimation.kernel: compiled`` the constructor compiles every kernel: none compiles in
flight. Details: docs/estimation.md.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..config.estimation import EstimationConfig
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ArmState, ComponentHealth, EePose, Imu, MocapPose, State, Wrench
from ..estimation import health, kernels
from ..estimation.end_effector import EndEffectorEstimator
from ..estimation.imu_fault import ImuFaultJudge
from ..estimation.mocap_only import MocapOnlyEstimator
from ..estimation.vehicle import VehicleEstimator
from ..model.robot_model import RobotModel

_IMU_DEPTH = 64  # 64 ms of samples if the executive falls behind
_MOCAP_DEPTH = 16
_ARM_DEPTH = 16
_X_NONE = [0.0] * 6 + [1.0] + [0.0] * 9  # published, unhealthy, when there is no state
_COV_NONE = np.full(15, np.inf)
_IMU_FAULT = int(health.Flag.IMU_FAULT)
_MOCAP_ONLY = int(health.Flag.MOCAP_ONLY)
_EE_BITS = int(
    health.Flag.EE_NOT_INITIALISED | health.Flag.EE_STALE | health.Flag.EE_REJECTED
    | health.Flag.ARM_STALE
)  # fmt: skip


class UkfTask(Task):
    name = "ukf"
    inputs = ("imu", "mocap/othex", "mocap/ee", "arm/state", "wrench")
    outputs = ("state", "ee", "health")

    def __init__(
        self,
        timing: TaskTiming,
        model: RobotModel,
        cfg: EstimationConfig,
        name: str | None = None,
    ):
        super().__init__(timing, name)
        self.cfg = cfg
        if cfg.kernel == "compiled":
            kernels.warm_up()
        self.vehicle = VehicleEstimator(cfg)
        self.ee = EndEffectorEstimator(model, cfg.end_effector)
        self.alt = MocapOnlyEstimator(
            cfg.mocap_only,
            cfg.mocap,
            model.total_mass_kg,
            model.J_R_kg_m2,
            model.motor_time_constant_s,
        )
        self.imu_judge = ImuFaultJudge(cfg.mocap_only)
        self._t_alt_s = -math.inf  # the last tick the IMU-free state was published
        lim = cfg.health
        self._alt_var_max = (
            lim.position_std_max_m**2, lim.velocity_std_max_m_s**2, lim.attitude_std_max_rad**2
        )  # fmt: skip
        self.untracked = 0  # MoCap frames reported untracked
        self.arm_invalid = 0  # arm states not ok or not finite
        self.imu_bursts = 0  # ticks whose IMU samples were averaged (more than allowed)
        self._predicts_max = cfg.imu.predicts_per_tick_max
        self._dt_max_s = cfg.imu.dt_max_s
        self._published_once = False
        self._alt_pending: list[MocapPose] = []  # vehicle poses the IMU-free estimate awaits
        self._alt_waits = 0  # ticks they have waited
        self._ee_waited = False  # the end-effector poses waited a tick already
        self._flying_alt = False  # the IMU-free estimate was the published state last tick
        self._next_report_s = -math.inf
        self._imu_count = 0
        self._rate_window = (0.0, 0)  # (time, imu count) at the last report
        self._rate_hz = 0.0
        x = self.vehicle.x  # allocated once: views of it stay valid
        self._x_parts = (x[0:3], x[3:6], x[6:10], x[10:13], x[13:16])
        self._x_none = tuple(_X_NONE[i:j] for i, j in ((0, 3), (3, 6), (6, 10), (10, 13), (13, 16)))

    def setup(self, bus: TaskBus) -> None:
        self.q_imu = bus.queue("imu", _IMU_DEPTH, Imu)
        self.q_mocap = bus.queue("mocap/othex", _MOCAP_DEPTH, MocapPose)
        self.q_mocap_ee = bus.queue("mocap/ee", _MOCAP_DEPTH, MocapPose)
        self.q_arm = bus.queue("arm/state", _ARM_DEPTH, ArmState)
        self.sub_wrench = bus.latest("wrench", Wrench)
        self.pub_state = bus.publisher("state", State)
        self.pub_ee = bus.publisher("ee", EePose)
        self.pub_health = bus.publisher("health", ComponentHealth)

    def step(self, t_s: float) -> None:
        v, ee, alt, judge = self.vehicle, self.ee, self.alt, self.imu_judge
        samples = self.q_imu.drain()
        for m in samples:
            judge.sample(m.t_sample_s, m.gyro_R, m.acc_R)
        self._imu_count += len(samples)
        if len(samples) <= self._predicts_max:
            for m in samples:
                v.imu(m.t_sample_s, m.gyro_R, m.acc_R)
        else:
            self._imu_burst(samples)
        w = self.sub_wrench.get()
        if w is not None and w.t_sample_s != alt.t_wrench_s:  # (500 Hz: new every other tick)
            alt.wrench(w.t_sample_s, w.f_R_achieved, w.tau_R_achieved)
        for m in self.q_arm.drain():
            if not (m.ok and ee.arm_sample(m.t_sample_s, m.q_motor, m.v_motor)):
                self.arm_invalid += 1

        self._mocap(alt, judge.fault or self._flying_alt)
        flags = v.flag_bits(t_s) | ee.flag_bits(t_s)
        healthy = health.is_healthy(flags)
        fit = alt.fit(t_s)
        use_alt = judge.update(t_s, healthy, flags, alt.consistent(t_s), fit, v.consecutive_rejects)
        # back to the UKF only once it has caught up: a state's sample time never decreases
        self._flying_alt = use_alt or (self._t_alt_s > v.t_s and fit)
        if self._flying_alt:
            self._publish_alt(t_s, flags & _EE_BITS)
        elif v.initialised or self._published_once:
            self._publish(t_s, flags)
        if t_s >= self._next_report_s:
            self._report(t_s, flags | (_IMU_FAULT if judge.fault else 0))

    def _mocap(self, alt: MocapOnlyEstimator, alt_is_state: bool) -> None:
        """The MoCap work of this tick, spread: a tick with a vehicle pose fuses only that one
        in the vehicle filter (the state the controller needs next); the end-effector pose
        waits one tick and the IMU-free estimate's pose up to two. Each estimator takes a pose
        at its capture time, so the wait only delays its correction by 1-2 ms; together in one
        tick they were the 1 kHz loop's long ticks (docs/executive.md). While the IMU-free
        estimate is the published state (the IMU judged faulty, or silent) its poses do not
        wait."""
        busy = False
        pending = self._alt_pending
        for m in self.q_mocap.drain():
            if m.tracked:
                self.vehicle.mocap(m.t_sample_s, m.p_W, m.q_W)
                pending.append(m)
                busy = True
            else:
                self.untracked += 1
        if busy and not self._ee_waited:
            self._ee_waited = True
        else:
            self._ee_waited = False
            for m in self.q_mocap_ee.drain():
                busy = True
                if m.tracked:
                    self._fuse_ee(m)
                else:
                    self.untracked += 1
        if pending and (alt_is_state or not busy or self._alt_waits >= 2):
            for m in pending:
                alt.pose(m.t_sample_s, m.p_W, m.q_W)
            pending.clear()
            self._alt_waits = 0
        elif pending:
            self._alt_waits += 1

    def _imu_burst(self, samples: list) -> None:
        """More samples than predictions allowed in one tick (they came in a burst: the link
        was late): consecutive groups averaged, each fed as one sample at its last time
        (every measurement counts; each group spans at most ``dt_max_s``)."""
        self.imu_bursts += 1
        span = samples[-1].t_sample_s - samples[0].t_sample_s
        n_groups = max(self._predicts_max, math.ceil(span / self._dt_max_s - 1e-9))
        bounds = np.linspace(0, len(samples), min(n_groups, len(samples)) + 1).round().astype(int)
        for i, j in itertools.pairwise(bounds.tolist()):
            group = samples[i:j]
            gyro = np.mean([m.gyro_R for m in group], axis=0)
            acc = np.mean([m.acc_R for m in group], axis=0)
            self.vehicle.imu(group[-1].t_sample_s, gyro, acc)

    def _fuse_ee(self, m: MocapPose) -> None:
        v = self.vehicle
        if self.imu_judge.fault:
            p, vel, q, _, _ = self.alt.at(m.t_sample_s)
            pv, _, av = self.alt.variances()
            x_c = np.concatenate([p, vel, q, np.zeros(6)])
            self.ee.mocap(m.t_sample_s, m.p_W, m.q_W, x_c, pv, av)
            return
        x_c = v.state_at(m.t_sample_s)
        if v.initialised:
            d = v.P_diag.tolist()
            pos_var, att_var = max(d[0:3]), max(d[6:9])
        else:
            pos_var = att_var = 0.0
        self.ee.mocap(m.t_sample_s, m.p_W, m.q_W, x_c, pos_var, att_var)

    def _publish(self, t_s: float, flags: int) -> None:
        # The state as plain floats: at 1 kHz numpy's per-call cost on 3-vectors would exceed
        # the arithmetic (the messages copy what they are given).
        v = self.vehicle
        X = v.x.tolist()
        ok = v.initialised and all(map(math.isfinite, X))
        if ok:
            omega, a_W = v.rates_floats(X)
            p, vel, q, b_g, b_a = self._x_parts
        else:
            X = _X_NONE
            omega = a_W = (0.0, 0.0, 0.0)
            p, vel, q, b_g, b_a = self._x_none
        t_sample = v.t_s if math.isfinite(v.t_s) else t_s
        self.pub_state.publish(
            State(
                t_s,
                t_sample,
                p_W_R=p,
                v_W_R=vel,
                q_W_R=q,
                omega_R=omega,
                a_W_R=a_W,
                gyro_bias_R=b_g,
                acc_bias_R=b_a,
                cov_diag=v.P_diag if ok else _COV_NONE,
                healthy=ok and health.is_healthy(flags),
                flags=flags,
            )
        )
        self._published_once = True
        if not ok:
            return
        est = self.ee.estimate_floats(t_sample, X, omega)
        if est is not None:
            p, q, v_W_E, d_W, age = est
            self.pub_ee.publish(
                EePose(
                    t_s,
                    t_sample,
                    p_W_E=p,
                    q_W_E=q,
                    v_W_E=v_W_E,
                    deflection=d_W,
                    mocap_age_s=age,
                )
            )

    def _publish_alt(self, t_s: float, ee_flags: int) -> None:
        """The IMU-free estimate as ``state`` (see the module), and the tip against it."""
        alt = self.alt
        p, vel, q, omega, a_W = alt.at(t_s)
        var_p, var_v, var_a = alt.variances()
        self._t_alt_s = t_s
        flags = _MOCAP_ONLY | ee_flags | (_IMU_FAULT if self.imu_judge.fault else 0)
        if not alt.converged():
            flags |= int(health.Flag.CONVERGING)
        if not alt.fresh(t_s):
            flags |= int(health.Flag.MOCAP_STALE)
        vp, vv, va = self._alt_var_max
        if var_p > vp or var_v > vv or var_a > va:
            flags |= int(health.Flag.COVARIANCE_HIGH)
        cov = np.array([var_p] * 3 + [var_v] * 3 + [var_a] * 3 + [0.0] * 6)
        pl, vl, ql, wl = list(p), list(vel), list(q), list(omega)
        self.pub_state.publish(
            State(
                t_s,
                t_s,
                p_W_R=pl,
                v_W_R=vl,
                q_W_R=ql,
                omega_R=wl,
                a_W_R=a_W,
                gyro_bias_R=(0.0, 0.0, 0.0),
                acc_bias_R=(0.0, 0.0, 0.0),
                cov_diag=cov,
                healthy=health.is_healthy(flags),
                flags=flags,
            )
        )
        self._published_once = True
        est = self.ee.estimate_floats(t_s, pl + vl + ql + [0.0] * 6, omega)
        if est is not None:
            pe, qe, v_W_E, d_W, age = est
            self.pub_ee.publish(
                EePose(t_s, t_s, p_W_E=pe, q_W_E=qe, v_W_E=v_W_E, deflection=d_W, mocap_age_s=age)
            )

    def _report(self, t_s: float, flags: int) -> None:
        t0, n0 = self._rate_window
        if t_s > t0 and n0 > 0:
            self._rate_hz = (self._imu_count - n0) / (t_s - t0)
        self._rate_window = (t_s, self._imu_count)
        self._next_report_s = t_s + self.cfg.health.report_period_s
        c = self.vehicle.counters
        self.pub_health.publish(
            ComponentHealth(
                t_s,
                t_s,
                component="ukf",
                level=health.level(flags),
                flags=flags,
                rate_hz=self._rate_hz,
                errors=c.errors + self.ee.gated + self.untracked + self.arm_invalid,
                text=(
                    f"{self.imu_judge.fault}: flying on mocap"
                    if self.imu_judge.fault
                    else health.describe(flags)
                )[:64],
            )
        )
