"""The ukf task on an in-memory bus: 1 kHz state and ee, health reports, only declared topics."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from flightstack.config.robot import load_robot
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming, WiringError
from flightstack.core.msgs import ArmState, ComponentHealth, EePose, Imu, MocapPose, State
from flightstack.estimation.health import Flag
from flightstack.model.robot_model import build_model
from flightstack.model.so3 import quat_error
from flightstack.tasks.ukf import UkfTask

from .arm_synth import arm_truth, ee_frames
from .runner import ROOT, load_config
from .synth import ImuModel, MocapModel, imu_samples, mocap_frames, trajectory

DURATION_S = 2.5


@pytest.fixture(scope="module")
def model():
    return build_model(load_robot(ROOT / "config" / "robot" / "othex.yaml"))


@pytest.fixture(scope="module")
def flown(model):
    """Run the task over a synthetic flight; return what it published and the truth."""
    rng = np.random.default_rng(51)
    truth = trajectory(DURATION_S)
    at = arm_truth(model, truth)
    gyro, acc = imu_samples(truth, ImuModel(), rng)
    vf = mocap_frames(truth, MocapModel(), rng)
    ef = ee_frames(at, 100.0, 0.005, 0.0003, 0.002, rng)
    bus = InMemoryBus()
    task = UkfTask(TaskTiming(1000.0, 1000.0, 10), model, load_config())
    task.setup(TaskBus(bus, task))
    pub = {
        "imu": bus.publisher("imu", Imu),
        "othex": bus.publisher("mocap/othex", MocapPose),
        "ee": bus.publisher("mocap/ee", MocapPose),
        "arm": bus.publisher("arm/state", ArmState),
    }
    out = {t: bus.queue(t, 10**5) for t in ("state", "ee", "health")}
    k_cap_e, k_av_e, p_e, q_e = ef
    n = truth.t_s.size
    for k in range(n):
        t = float(truth.t_s[k])
        pub["imu"].publish(Imu(t, t, seq=k, gyro_R=gyro[k], acc_R=acc[k]))
        if k % 5 == 0:
            pub["arm"].publish(
                ArmState(t, t, q_motor=at.q_motor[k], v_motor=at.v_motor[k], ok=True)
            )
        for i in np.flatnonzero(vf.k_available == k):
            t_c = float(truth.t_s[vf.k_capture[i]])
            pub["othex"].publish(MocapPose(t, t_c, p_W=vf.p_W[i], q_W=vf.q_W[i], tracked=True))
        for i in np.flatnonzero(k_av_e == k):
            t_c = float(truth.t_s[k_cap_e[i]])
            pub["ee"].publish(MocapPose(t, t_c, p_W=p_e[i], q_W=q_e[i], tracked=True))
        task.step(t)
    return SimpleNamespace(out={t: q.drain() for t, q in out.items()}, truth=truth, at=at)


def test_state_and_ee_every_tick_once_initialised(flown):
    out, truth = flown.out, flown.truth
    states, ees = out["state"], out["ee"]
    first = round(states[0].t_pub_s * 1000)
    assert first <= 10  # the first pose (captured at 0, 5 ms late) initialised it
    assert len(states) == truth.t_s.size - first  # one per 1 kHz tick from then on
    assert len(ees) == len(states)
    assert all(isinstance(m, State) for m in states) and all(isinstance(m, EePose) for m in ees)
    assert np.allclose(np.diff([m.t_sample_s for m in states]), 1e-3)


def test_published_estimates_are_accurate_and_healthy(flown):
    out, truth, at = flown.out, flown.truth, flown.at
    s, e = out["state"][-1], out["ee"][-1]
    assert s.healthy and s.flags & ~int(Flag.MOCAP_NOISE_ADAPTED) == 0
    assert np.linalg.norm(s.p_W_R - truth.p_W[-1]) < 0.002
    assert np.degrees(np.linalg.norm(quat_error(truth.q_W_R[-1], s.q_W_R))) < 0.3
    np.testing.assert_allclose(s.omega_R, truth.omega_R[-1], atol=0.02)  # gyro noise 3e-3
    np.testing.assert_allclose(s.a_W_R, truth.a_W[-1], atol=0.3)  # accel noise 4e-2
    assert np.all(s.cov_diag > 0)
    # the tip: deflection seen (cm) and the estimate within a few mm, at the newest tick
    assert np.linalg.norm(e.deflection) > 0.02
    assert np.linalg.norm(e.p_W_E - at.p_W_E[-1]) < 0.003
    assert e.mocap_age_s < 0.02


def test_health_reports_at_10hz_for_component_ukf(flown):
    reports = flown.out["health"]
    assert all(isinstance(m, ComponentHealth) and m.component == "ukf" for m in reports)
    assert abs(len(reports) - DURATION_S * 10) <= 2
    last = reports[-1]
    assert last.level == ComponentHealth.OK or last.flags == int(Flag.MOCAP_NOISE_ADAPTED)
    assert last.rate_hz == pytest.approx(1000.0, rel=0.01)
    assert reports[0].level == ComponentHealth.FAILED  # before the first pose


def test_the_task_only_touches_its_declared_topics(model):
    task = UkfTask(TaskTiming(1000.0, 1000.0, 10), model, load_config())
    assert task.inputs == ("imu", "mocap/othex", "mocap/ee", "arm/state", "wrench")
    assert task.outputs == ("state", "ee", "health")
    tb = TaskBus(InMemoryBus(), task)
    with pytest.raises(WiringError):
        tb.publisher("wrench")


def _fly(model, burst: tuple[float, float] | None, every_k: int = 10):
    """The synthetic flight through the task; inside ``burst`` (s) the task runs every
    ``every_k`` ticks only (a late link: the samples come ``every_k`` at a time)."""
    rng = np.random.default_rng(52)
    truth = trajectory(DURATION_S)
    gyro, acc = imu_samples(truth, ImuModel(), rng)
    vf = mocap_frames(truth, MocapModel(), rng)
    bus = InMemoryBus()
    task = UkfTask(TaskTiming(1000.0, 1000.0, 10), model, load_config())
    task.setup(TaskBus(bus, task))
    p_imu = bus.publisher("imu", Imu)
    p_mocap = bus.publisher("mocap/othex", MocapPose)
    states = bus.queue("state", 10**5)
    predicts = []  # per run inside the burst: predictions made
    for k in range(truth.t_s.size):
        t = float(truth.t_s[k])
        p_imu.publish(Imu(t, t, seq=k, gyro_R=gyro[k], acc_R=acc[k]))
        for i in np.flatnonzero(vf.k_available == k):
            t_c = float(truth.t_s[vf.k_capture[i]])
            p_mocap.publish(MocapPose(t, t_c, p_W=vf.p_W[i], q_W=vf.q_W[i], tracked=True))
        inside = burst is not None and burst[0] <= t < burst[1]
        if inside and k % every_k:
            continue
        n0 = task.vehicle.counters.imu_samples
        task.step(t)
        if inside:
            predicts.append(task.vehicle.counters.imu_samples - n0)
    return task, states.drain(), truth, predicts


def test_a_burst_of_imu_samples_costs_two_predictions_and_the_estimate_holds(model):
    """A late link hands the task 10 samples at a time for 0.5 s: each run predicts twice
    (the samples averaged in two groups), not ten times, and the estimate stays where the
    sample-by-sample one is."""
    ref_task, ref, truth, _ = _fly(model, None)
    task, got, _, predicts = _fly(model, (1.0, 1.5))
    assert task.imu_bursts >= 45 and max(predicts) == 2
    assert ref_task.imu_bursts == 0
    last_ref, last = ref[-1], got[-1]
    assert last.t_sample_s == last_ref.t_sample_s
    assert np.linalg.norm(last.p_W_R - last_ref.p_W_R) < 2e-3
    assert np.degrees(np.linalg.norm(quat_error(last.q_W_R, last_ref.q_W_R))) < 0.2
    assert last.healthy
    # ... and during the burst the estimate tracked the truth as well as it does otherwise
    k = np.searchsorted(truth.t_s, 1.49)
    by_t = {round(m.t_sample_s * 1000): m for m in got}
    m = by_t[round(float(truth.t_s[k]) * 1000)]
    assert np.linalg.norm(m.p_W_R - truth.p_W[k]) < 0.01


def test_a_ticks_mocap_work_is_spread_over_three_ticks(flown_spread):
    """A vehicle pose and an end-effector pose that arrive in the same tick: that tick fuses
    the vehicle pose only, the next the end-effector pose, the one after the IMU-free
    estimate's pose (the MoCap ticks were the 1 kHz loop's long ones)."""
    assert flown_spread, "no tick took both poses at once"
    for fused in flown_spread:
        vehicle, ee, alt = (np.diff(fused[:, i]) for i in range(3))
        assert list(vehicle) == [1, 0, 0]
        assert list(ee) == [0, 1, 0]
        assert list(alt) == [0, 0, 1]


@pytest.fixture(scope="module")
def flown_spread(model):
    """Per tick that received both poses: the (vehicle, ee, IMU-free) fused counts before it
    and after it and the two ticks after (4 rows)."""
    rng = np.random.default_rng(53)
    truth = trajectory(1.0)
    at = arm_truth(model, truth)
    gyro, acc = imu_samples(truth, ImuModel(), rng)
    vf = mocap_frames(truth, MocapModel(), rng)
    bus = InMemoryBus()
    task = UkfTask(TaskTiming(1000.0, 1000.0, 10), model, load_config())
    task.setup(TaskBus(bus, task))
    p_imu, p_arm = bus.publisher("imu", Imu), bus.publisher("arm/state", ArmState)
    p_v, p_e = bus.publisher("mocap/othex", MocapPose), bus.publisher("mocap/ee", MocapPose)
    tip = ee_frames(at, 1000.0, 0.0, 0.0, 0.0, rng)  # the true tip at every tick
    counts, both = [], []
    for k in range(truth.t_s.size):
        t = float(truth.t_s[k])
        p_imu.publish(Imu(t, t, seq=k, gyro_R=gyro[k], acc_R=acc[k]))
        if k % 5 == 0:
            p_arm.publish(ArmState(t, t, q_motor=at.q_motor[k], v_motor=at.v_motor[k], ok=True))
        for i in np.flatnonzero(vf.k_available == k):
            t_c = float(truth.t_s[vf.k_capture[i]])
            p_v.publish(MocapPose(t, t_c, p_W=vf.p_W[i], q_W=vf.q_W[i], tracked=True))
            j = int(np.flatnonzero(tip[0] == vf.k_capture[i])[0])
            p_e.publish(MocapPose(t, t_c, p_W=tip[2][j], q_W=tip[3][j], tracked=True))
            if k > 300:  # all three initialised and converged
                both.append(k)
        counts.append((task.vehicle.counters.poses_fused, task.ee.fused, task.alt.fused))
        task.step(t)
    counts.append((task.vehicle.counters.poses_fused, task.ee.fused, task.alt.fused))
    c = np.array(counts)
    return [c[k : k + 4] for k in both if k + 4 <= len(c) - 1]
