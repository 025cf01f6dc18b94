"""The IMU-free estimate on synthetic flights (truth known), and the IMU fault judge's rules.

The estimate is fed the commanded wrench whose lagged response (the propellers' time constant)
makes the synthetic motion (f = m (a - g), the torque of the angular acceleration), with a
mass and an inertia off by 10 % and the time constant by 30 %, as the robot file is off the
robot; what it must give is a state the controller can fly on: position to millimetres,
attitude to a fraction of a degree, angular velocity to hundredths of a rad/s.
"""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.config.robot import load_robot
from flightstack.estimation.health import Flag
from flightstack.estimation.imu_fault import DISAGREES, LATE, STUCK, ImuFaultJudge
from flightstack.estimation.mocap_only import MocapOnlyEstimator
from flightstack.model.robot_model import build_model
from flightstack.model.so3 import quat_error

from .runner import ROOT, load_config
from .synth import MocapModel, mocap_frames, trajectory


@pytest.fixture(scope="module")
def model():
    return build_model(load_robot(ROOT / "config" / "robot" / "othex.yaml"))


def _fly(
    model,
    mocap: MocapModel,
    seed: int,
    mass_error: float = 1.1,
    lag_error: float = 1.3,
    wrench: bool = True,
):
    cfg = load_config()
    rng = np.random.default_rng(seed)
    truth = trajectory(8.0)
    frames = mocap_frames(truth, mocap, rng)
    m, J = model.total_mass_kg, model.J_R_kg_m2
    tau_m = model.motor_time_constant_s
    alt = MocapOnlyEstimator(
        cfg.mocap_only, cfg.mocap, m * mass_error, J * mass_error, tau_m * lag_error
    )
    dt = float(truth.t_s[1] - truth.t_s[0])
    alpha = np.gradient(truth.omega_R, dt, axis=0)
    # what acts is the command through the propellers' lag: the command leads it
    f_act = m * truth.f_R
    tau_act = np.einsum("ij,kj->ki", J, alpha) + np.cross(truth.omega_R, truth.omega_R @ J.T)
    f_cmd = f_act + tau_m * np.gradient(f_act, dt, axis=0)
    tau_cmd = tau_act + tau_m * np.gradient(tau_act, dt, axis=0)
    order = np.argsort(frames.k_available, kind="stable")
    j, errs = 0, []
    for k in range(truth.t_s.size):
        t = float(truth.t_s[k])
        if wrench and k % 2 == 0:  # the controller's 500 Hz
            alt.wrench(t, f_cmd[k], tau_cmd[k])
        while j < order.size and frames.k_available[order[j]] <= k:
            i = order[j]
            alt.pose(float(truth.t_s[frames.k_capture[i]]), frames.p_W[i], frames.q_W[i])
            j += 1
        if t > 2.0:  # converged
            p, v, q, omega, _ = alt.at(t)
            errs.append(
                (
                    np.linalg.norm(p - truth.p_W[k]),
                    np.linalg.norm(v - truth.v_W[k]),
                    np.linalg.norm(quat_error(truth.q_W_R[k], q)),
                    np.linalg.norm(omega - truth.omega_R[k]),
                )
            )
        assert t < 1.5 or alt.consistent(t), f"not consistent at {t:.3f} s"
    return np.sqrt(np.mean(np.square(errs), axis=0)), alt


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_flies_on_mocap_alone_with_a_model_off_by_ten_percent(model, seed):
    rms, alt = _fly(model, MocapModel(), seed)
    p, v, att, omega = rms
    # MoCap 0.3 mm / 2 mrad: the angular velocity is the MoCap's, differentiated (the model
    # is weighted low: the elastic arm makes its inertia uncertain, docs/flight.md)
    assert p < 0.001, p
    assert v < 0.03, v
    assert np.degrees(att) < 0.3, np.degrees(att)
    assert omega < 0.25, omega
    assert alt.gated == 0


def test_at_30hz_with_latency_still_consistent(model):
    rms, _ = _fly(model, MocapModel(rate_hz=30.0, latency_s=0.02), 4)
    assert rms[0] < 0.002 and np.degrees(rms[2]) < 0.7 and rms[3] < 0.3, rms


def test_without_the_wrench_the_disturbance_state_carries_the_motion(model):
    rms, _ = _fly(model, MocapModel(), 5, wrench=False)
    assert rms[0] < 0.004 and rms[3] < 0.3, rms


def test_a_stale_estimate_is_neither_consistent_nor_fit(model):
    """The MoCap lost: no bridge to start, none to go on with (in SITL, a consistent() that
    ignored its age started a bridge every other tick after a MoCap loss)."""
    cfg = load_config().mocap_only
    _, alt = _fly(model, MocapModel(), 7)
    t_last = alt.t_s
    assert alt.consistent(t_last) and alt.fit(t_last)
    late = t_last + 1.01 * cfg.stale_s
    assert not alt.consistent(late) and not alt.fit(late)


def test_noise_far_beyond_the_configured_is_not_consistent(model):
    """The MoCap ten times noisier than configured (a wrong lab or a noisy body): never fit
    to fly on, so the judge keeps the UKF (or its inertial fallback)."""
    cfg = load_config()
    rng = np.random.default_rng(6)
    truth = trajectory(3.0)
    frames = mocap_frames(truth, MocapModel(position_std_m=0.005, attitude_std_rad=0.03), rng)
    alt = MocapOnlyEstimator(cfg.mocap_only, cfg.mocap, model.total_mass_kg, model.J_R_kg_m2, 0.04)
    consistent = []
    for i in np.argsort(frames.k_available, kind="stable"):
        t_c = float(truth.t_s[frames.k_capture[i]])
        alt.pose(t_c, frames.p_W[i], frames.q_W[i])
        consistent.append(alt.consistent(t_c))
    assert not any(consistent)


# ---- the judge ----------------------------------------------------------------------------

REJECTED, STALE = int(Flag.MOCAP_REJECTED), int(Flag.MOCAP_STALE)
GAP, COV = int(Flag.IMU_GAP), int(Flag.COVARIANCE_HIGH)


def _judge():
    return ImuFaultJudge(load_config().mocap_only)


def test_stuck_samples_latch_a_fault_only_after_the_ukf_was_healthy():
    cfg = load_config().mocap_only
    j = _judge()
    for _ in range(cfg.stuck_samples + 5):
        j.sample(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 9.81))
    assert not j.update(0.0, False, COV, True, True)  # a start-up: never judged
    j.update(0.001, True, 0, True, True)
    assert j.update(0.002, True, 0, True, True) and j.fault == STUCK
    assert j.update(10.0, True, 0, False, False)  # latched


def test_noise_never_looks_stuck():
    cfg = load_config().mocap_only
    j = _judge()
    rng = np.random.default_rng(0)
    for _ in range(10 * cfg.stuck_samples):
        g = tuple(np.round(rng.normal(0, 0.003, 3), 3))  # the board's 1e-3 rad/s LSB
        a = tuple(np.round(rng.normal([0, 0, 9.81], 0.04), 3))
        j.sample(0.0, g, a)
    assert not j.update(0.0, True, 0, True, True) and not j.fault


def _gate_poses(j, rate_hz: float, n_poses: int, t0: float = 0.01) -> float:
    """The UKF gates ``n_poses`` poses in a row at ``rate_hz`` (its flag set from the first
    until a fused one), the IMU-free estimate accepts them; ticks at 1 kHz. The last tick."""
    period = 1.0 / rate_hz
    t, gated = t0, 0
    while gated < n_poses or t < t0 + (n_poses - 1) * period:
        gated = min(n_poses, 1 + int((t - t0) / period + 1e-9))
        j.update(t, True, REJECTED, True, True, gated)
        t += 0.001
    return t


def test_gated_poses_the_alternative_accepts_latch_after_confirm():
    cfg = load_config().mocap_only
    j = _judge()
    j.update(0.0, True, 0, True, True)
    t = 0.01
    while t < cfg.confirm_s:
        j.update(t, True, REJECTED, True, True, cfg.disagree_poses)
        assert not j.fault
        t += 0.01
    j.update(t + 0.01, True, REJECTED, True, True, cfg.disagree_poses)
    assert j.fault == DISAGREES


@pytest.mark.parametrize("rate_hz", [32.0, 100.0, 120.0])
def test_a_few_gated_poses_at_any_mocap_rate_are_not_a_fault(rate_hz):
    """One pose short of ``disagree_poses`` never latches, however long the flag stays up (at
    32 Hz two gated poses kept it up 62 ms, over confirm_s: a fault before take-off)."""
    cfg = load_config().mocap_only
    j = _judge()
    j.update(0.0, True, 0, True, True)
    _gate_poses(j, rate_hz, cfg.disagree_poses - 1)
    assert not j.fault
    t = _gate_poses(j, rate_hz, cfg.disagree_poses, t0=1.0)
    assert j.fault == DISAGREES
    assert j.t_fault_s - 1.0 <= max(cfg.confirm_s, (cfg.disagree_poses - 1) / rate_hz) + 0.002
    assert j.t_fault_s < t


def test_gated_poses_both_gate_are_not_the_imu():
    j = _judge()
    j.update(0.0, True, 0, True, True)
    for i in range(100):
        j.update(0.01 * i, True, REJECTED, False, False)
    assert not j.fault


def test_an_imu_gap_bridges_without_latching_and_hands_back():
    cfg = load_config().mocap_only
    j = _judge()
    j.update(0.0, True, 0, True, True)
    assert j.update(0.1, False, GAP | REJECTED, True, True)  # absent IMU: no verdict on it
    assert j.update(0.5, False, GAP | REJECTED, False, True)  # going on while fit
    assert not j.update(0.6, False, GAP, False, False)  # unfit: back to the UKF's
    assert j.update(0.7, False, GAP, True, True)
    assert j.update(0.8, True, 0, True, True)  # healthy again, not for long enough yet
    assert j.update(0.8 + 0.5 * cfg.handback_s, True, 0, True, True)
    assert not j.update(0.8 + cfg.handback_s, True, 0, True, True) and not j.fault


def test_samples_that_arrive_late_latch_a_fault():
    # a stream delayed by 0.1 s from t = 1.0: a hole of 0.1 s, then every sample 0.1 s old
    cfg = load_config().mocap_only
    j = _judge()
    j.update(0.0, True, 0, True, True)
    for k in range(1000, 1200):
        t = 0.001 * k
        if k < 1000 or k >= 1100:
            t_sample = t if k < 1000 else t - 0.1
            j.sample(t_sample, (t_sample, 0.0, 0.0), (0.0, 0.0, 9.81))
        j.update(t, k < 1000, 0 if k < 1000 else GAP, True, True)
        if j.fault:
            break
    assert j.fault == LATE and t <= 1.1 + cfg.confirm_s + 0.002
