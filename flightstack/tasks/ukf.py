"""The ``ukf`` task: the vehicle estimator and the end-effector estimate at 1 kHz.

Reads (queues, so that no sample is lost when a tick is late): ``imu`` (every sample is one
prediction, ``dt`` from the sample times), ``arm/state`` (motor positions to joints through
``J_AM``), ``mocap/othex`` (fused at its capture time ``t_sample_s``, however late, within the
history) and ``mocap/ee`` (the tip offset, against the vehicle state at the same capture
time). Untracked MoCap frames are counted and skipped.

Publishes every tick, once the estimator was initialised by a first pose: ``state`` (at the
newest IMU sample time, ``healthy`` and ``flags`` per :mod:`flightstack.estimation.health`;
after a reset the last values with ``healthy`` false, so no consumer keeps using an old
state), ``ee`` (when arm samples exist), and every ``health.report_period_s`` a
``ComponentHealth`` of component "ukf" (level, flags, measured IMU rate, counted errors).

Start-up: with ``estimation.kernel: compiled`` the constructor compiles (or loads from the
cache) every kernel (:func:`flightstack.estimation.kernels.warm_up`), before the daemon can
arm: no compilation ever happens in flight.
"""

from __future__ import annotations

import math

import numpy as np

from ..config.estimation import EstimationConfig
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ArmState, ComponentHealth, EePose, Imu, MocapPose, State
from ..estimation import health, kernels
from ..estimation.end_effector import EndEffectorEstimator
from ..estimation.vehicle import VehicleEstimator
from ..model.robot_model import RobotModel

_IMU_DEPTH = 64  # 64 ms of samples if the executive falls behind
_MOCAP_DEPTH = 16
_ARM_DEPTH = 16
_X_NONE = [0.0] * 6 + [1.0] + [0.0] * 9  # published, unhealthy, when there is no state
_COV_NONE = np.full(15, np.inf)


class UkfTask(Task):
    name = "ukf"
    inputs = ("imu", "mocap/othex", "mocap/ee", "arm/state")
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
        self.untracked = 0  # MoCap frames reported untracked
        self.arm_invalid = 0  # arm states not ok or not finite
        self._published_once = False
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
        self.pub_state = bus.publisher("state", State)
        self.pub_ee = bus.publisher("ee", EePose)
        self.pub_health = bus.publisher("health", ComponentHealth)

    def step(self, t_s: float) -> None:
        v, ee = self.vehicle, self.ee
        for m in self.q_imu.drain():
            v.imu(m.t_sample_s, m.gyro_R, m.acc_R)
            self._imu_count += 1
        for m in self.q_arm.drain():
            if not (m.ok and ee.arm_sample(m.t_sample_s, m.q_motor, m.v_motor)):
                self.arm_invalid += 1
        for m in self.q_mocap.drain():
            if m.tracked:
                v.mocap(m.t_sample_s, m.p_W, m.q_W)
            else:
                self.untracked += 1
        for m in self.q_mocap_ee.drain():
            if m.tracked:
                self._fuse_ee(m)
            else:
                self.untracked += 1
        flags = v.flag_bits(t_s) | ee.flag_bits(t_s)
        if v.initialised or self._published_once:
            self._publish(t_s, flags)
        if t_s >= self._next_report_s:
            self._report(t_s, flags)

    def _fuse_ee(self, m: MocapPose) -> None:
        v = self.vehicle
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
                text=health.describe(flags)[:64],
            )
        )
