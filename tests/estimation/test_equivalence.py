"""The ukf task gives the same outputs as the recorded reference, to rounding: a guard for
optimisations of the estimator (they must change its cost, not its behaviour).

The reference (``data/ukf_reference.npz``) holds every ``state``, ``ee`` and ``health``
message of two runs on synthetic data: a flight with a moving elastic arm and faults (late,
out-of-order, glitched, untracked and noisy MoCap poses, an IMU gap, a NaN sample and the
reset it causes, a silent IMU, both bridged by the IMU-free estimate), and the same data with
the ``replay`` late fusion. It was recorded when the task began to spread a tick's MoCap
work (the end-effector pose fused a tick after the vehicle pose: its estimate moved by 1 mm
p99 against the one before; before that, the estimator as of the IMU-free estimate's commit);
regenerate it only for an intended change of behaviour, with
``python -m tests.estimation.test_equivalence``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from flightstack.config.robot import load_robot
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.core.msgs import ArmState, Imu, MocapPose
from flightstack.model.robot_model import build_model
from flightstack.tasks.ukf import UkfTask

from .arm_synth import arm_truth, ee_frames
from .runner import ROOT, load_config
from .synth import ImuModel, MocapModel, imu_samples, mocap_frames, trajectory

REFERENCE = Path(__file__).parent / "data" / "ukf_reference.npz"
DURATION_S = 3.0

STATE_FIELDS = ("p_W_R", "v_W_R", "q_W_R", "omega_R", "a_W_R", "gyro_bias_R", "acc_bias_R")
EE_FIELDS = ("p_W_E", "q_W_E", "v_W_E", "deflection")


def _faulty_data(model, seed: int):
    """Sensor data with every kind of fault the estimator handles, on the 1 kHz grid."""
    rng = np.random.default_rng(seed)
    truth = trajectory(DURATION_S)
    at = arm_truth(model, truth)
    gyro, acc = imu_samples(truth, ImuModel(), rng)
    vf = mocap_frames(truth, MocapModel(), rng)
    ef = ee_frames(at, 100.0, 0.005, 0.0003, 0.002, rng)
    ef[2][np.searchsorted(ef[0], 1100)] += [0.0, 0.03, 0.0]  # an end-effector glitch: gated
    cap = vf.k_capture
    late = (cap >= 600) & (cap < 800)
    vf.k_available[late] = cap[late] + 100  # 100 ms late: carried over 100 stored steps
    vf.k_available[(cap >= 900) & (cap < 950)] += 30  # overtaken: out of order
    vf.p_W[np.searchsorted(cap, 1200)] += [0.01, -0.02, 0.0]  # a glitch: gated
    noisy = (cap >= 1300) & (cap < 1700)
    vf.p_W[noisy] += 0.004 * rng.standard_normal((int(noisy.sum()), 3))  # noise adaptation
    tracked = np.ones(cap.size, dtype=bool)
    tracked[(cap >= 1800) & (cap < 1850)] = False
    gyro[2000] = np.nan  # a NaN sample: reset, then re-initialised by the next pose
    skip = np.zeros(truth.t_s.size, dtype=bool)
    skip[1500:1530] = True  # a 30 ms gap: bridged in sub-steps, IMU_GAP
    skip[2500:2560] = True  # 60 ms of silence: restart from the next pose
    return truth, at, gyro, acc, vf, tracked, ef, skip


def run_task(
    late_fusion: str = "linear", seed: int = 71, kernel: str = "numpy", every_n: int = 1
) -> dict[str, np.ndarray]:
    """Every message the task published, as arrays (one row per message). The reference
    predates the interval covariance (test_decimated.py): ``every_n`` 1 for it."""
    model = build_model(load_robot(ROOT / "config" / "robot" / "othex.yaml"))
    cfg = load_config()
    cfg = dataclasses.replace(cfg, mocap=dataclasses.replace(cfg.mocap, late_fusion=late_fusion))
    cfg = dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, covariance_every_n=every_n))
    cfg = dataclasses.replace(cfg, kernel=kernel)
    truth, at, gyro, acc, vf, tracked, ef, skip = _faulty_data(model, seed)
    bus = InMemoryBus()
    task = UkfTask(TaskTiming(1000.0, 1000.0, 10), model, cfg)
    task.setup(TaskBus(bus, task))
    p_imu, p_arm = bus.publisher("imu", Imu), bus.publisher("arm/state", ArmState)
    p_v, p_e = bus.publisher("mocap/othex", MocapPose), bus.publisher("mocap/ee", MocapPose)
    out = {t: bus.queue(t, 10**5) for t in ("state", "ee", "health")}
    k_cap_e, k_av_e, pos_e, q_e = ef
    order = np.argsort(vf.k_available, kind="stable")
    j = 0
    for k in range(truth.t_s.size):
        t = float(truth.t_s[k])
        if not skip[k]:
            p_imu.publish(Imu(t, t, seq=k, gyro_R=gyro[k], acc_R=acc[k]))
        if k % 5 == 0:
            ok = not (1000 <= k < 1040)  # arm link reports errors for 40 ms
            p_arm.publish(ArmState(t, t, q_motor=at.q_motor[k], v_motor=at.v_motor[k], ok=ok))
        while j < order.size and vf.k_available[order[j]] <= k:
            i = order[j]
            t_c = float(truth.t_s[vf.k_capture[i]])
            p_v.publish(MocapPose(t, t_c, p_W=vf.p_W[i], q_W=vf.q_W[i], tracked=tracked[i]))
            j += 1
        for i in np.flatnonzero(k_av_e == k):
            t_c = float(truth.t_s[k_cap_e[i]])
            p_e.publish(MocapPose(t, t_c, p_W=pos_e[i], q_W=q_e[i], tracked=True))
        task.step(t)
    states, ees, reports = (out[t].drain() for t in ("state", "ee", "health"))
    rec = {
        "state_t": np.array([[m.t_pub_s, m.t_sample_s] for m in states]),
        "state_x": np.array(
            [np.concatenate([getattr(m, f) for f in STATE_FIELDS]) for m in states]
        ),
        "state_cov": np.array([m.cov_diag for m in states]),
        "state_flags": np.array([[m.flags, m.healthy] for m in states], dtype=np.int64),
        "ee_t": np.array([[m.t_pub_s, m.t_sample_s, m.mocap_age_s] for m in ees]),
        "ee_x": np.array([np.concatenate([getattr(m, f) for f in EE_FIELDS]) for m in ees]),
        "health": np.array(
            [[m.t_pub_s, m.level, m.flags, m.rate_hz, m.errors] for m in reports], dtype=float
        ),
    }
    return rec


def _runs() -> dict[str, dict[str, np.ndarray]]:
    return {"linear": run_task("linear"), "replay": run_task("replay")}


@pytest.fixture(scope="module")
def reference():
    with np.load(REFERENCE) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("kernel", ["numpy", "compiled"])
@pytest.mark.parametrize("late_fusion", ["linear", "replay"])
def test_outputs_equal_the_reference_to_rounding(reference, late_fusion, kernel):
    rec = run_task(late_fusion, kernel=kernel)
    ref = {k.split("/", 1)[1]: v for k, v in reference.items() if k.startswith(late_fusion)}
    assert rec.keys() == ref.keys()
    for key in ("state_t", "state_flags", "ee_t", "health"):
        np.testing.assert_array_equal(rec[key], ref[key], err_msg=key)
    # estimates: equal to rounding (a change of formula would show at 1e-6 or more)
    np.testing.assert_allclose(rec["state_x"], ref["state_x"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rec["state_cov"], ref["state_cov"], rtol=1e-8, atol=1e-20)
    np.testing.assert_allclose(rec["ee_x"], ref["ee_x"], rtol=1e-9, atol=1e-12)


def test_plain_float_arm_kinematics_equal_the_model():
    """The estimator's own forward kinematics and Jacobian are the model's, to rounding."""
    from flightstack.model import arm
    from flightstack.model.arm_floats import ArmFloats
    from flightstack.model.quat_batch import rot_to_quat_into

    model = build_model(load_robot(ROOT / "config" / "robot" / "othex.yaml"))
    kin = ArmFloats(model)
    rng = np.random.default_rng(5)
    for _ in range(50):
        q_m, v_m = rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)
        q_arm, v_arm = kin.joints(q_m.tolist()), kin.joints(v_m.tolist())
        np.testing.assert_allclose(q_arm, arm.joint_pos_from_motor(model, q_m), atol=1e-15)
        np.testing.assert_allclose(v_arm, arm.joint_vel_from_motor(model, v_m), atol=1e-15)
        p, q, twist = kin.tip(q_arm, v_arm)
        T_R_E = arm.arm_transforms(model, np.array(q_arm))[-1]
        np.testing.assert_allclose(p, T_R_E[:3, 3], atol=1e-15)
        np.testing.assert_allclose(q, rot_to_quat_into(T_R_E[:3, :3], np.empty(4)), atol=1e-15)
        J = arm.arm_jacobian_R(model, np.array(q_arm))
        np.testing.assert_allclose(twist, J @ np.array(v_arm), atol=1e-15)


def test_the_reference_run_goes_through_every_fault(reference):
    # the UKF's own bits: on the state, or on the health report while the IMU-free estimate
    # bridged its reset and gap (the state then carries that estimate's bits)
    flags = np.concatenate(
        [reference["linear/state_flags"][:, 0], reference["linear/health"][:, 2].astype(int)]
    )
    for bit in (4, 6, 7, 8, 12, 14, 16):  # IMU_GAP, NAN_RESET, REJECTED, TOO_LATE,
        # EE_REJECTED, MOCAP_NOISE_ADAPTED, MOCAP_ONLY
        assert np.any(flags & (1 << bit)), bit
    assert np.any(reference["linear/state_flags"][:, 1] == 0)  # unhealthy for a while
    assert np.any(reference["linear/state_flags"][:, 1] == 1)


if __name__ == "__main__":
    REFERENCE.parent.mkdir(exist_ok=True)
    flat = {f"{name}/{k}": v for name, rec in _runs().items() for k, v in rec.items()}
    np.savez_compressed(REFERENCE, **flat)
    print(f"wrote {REFERENCE}: " + ", ".join(f"{k} {v.shape}" for k, v in flat.items()))
