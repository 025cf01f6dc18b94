"""IMU and motion capture: what they read, at which rate, with which latency."""

from __future__ import annotations

import numpy as np
import pytest
from plant_helpers import QUIET, merge

G = 9.80665


def test_level_imu_at_rest_reads_gravity(make_plant):
    plant = make_plant(QUIET)  # landed, motors off
    plant.run(500)  # settle on the landing gear
    samples = []
    for _ in range(500):
        plant.step()
        s = plant.imu_sample()
        samples.append(np.concatenate([s.acc_R_m_s2, s.gyro_R_rad_s]))
    mean = np.mean(samples, axis=0)
    assert mean[:3] == pytest.approx([0.0, 0.0, G], abs=0.01)
    assert mean[3:] == pytest.approx([0.0, 0.0, 0.0], abs=1e-3)


def test_imu_noise_and_bias_are_the_configured_ones(make_plant):
    plant = make_plant(QUIET, {"imu": {"accel_noise_m_s2": 0.05, "accel_bias_init_m_s2": 0.1}})
    plant.run(500)
    acc, seqs, times = [], [], []
    for _ in range(2000):
        plant.step()
        s = plant.imu_sample()
        acc.append(s.acc_R_m_s2)
        seqs.append(s.seq)
        times.append(s.t_sample_s)
    acc = np.array(acc)
    bias = plant.imu.bias()[:3]
    assert np.std(acc, axis=0) == pytest.approx([0.05] * 3, rel=0.1)
    assert np.mean(acc, axis=0) - bias == pytest.approx([0.0, 0.0, G], abs=0.01)
    assert np.linalg.norm(bias) > 0.01  # a bias was drawn
    assert np.all(np.diff(seqs) == 1)  # one sample per 1 kHz tick...
    assert np.diff(times) == pytest.approx(1e-3)  # ...stamped with the state it measured
    assert times[-1] == pytest.approx(plant.t_s - plant.dt_s)


@pytest.mark.parametrize(("rate_hz", "latency_s"), [(100.0, 0.005), (30.0, 0.02)])
def test_mocap_rate_latency_and_truth(make_plant, rate_hz, latency_s):
    plant = make_plant(QUIET, {"mocap": {"rate_hz": rate_hz, "latency_s": latency_s}})
    poses = {}  # capture tick -> true pose of R and E at that tick's state
    popped = []
    for _ in range(3000):
        if plant.k == plant.mocap.next_k:  # a capture is due at this tick: note the truth
            truth = plant.truth()
            poses[plant.k] = (truth.p_W_R, truth.p_W_E)
        plant.step()
        popped += [(plant.t_s, f) for f in plant.pop_mocap_frames()]
    frames = [f for _, f in popped]
    assert len(frames) == pytest.approx(3.0 * rate_hz, abs=1)
    t_capture = np.array([f.t_capture_s for f in frames])
    assert np.mean(np.diff(t_capture)) == pytest.approx(1.0 / rate_hz, rel=0.02)
    assert np.all(np.abs(np.diff(t_capture) - 1.0 / rate_hz) <= plant.dt_s + 1e-9)
    for t_pop, f in popped:
        assert f.t_available_s - f.t_capture_s == pytest.approx(latency_s)
        assert f.t_available_s - 1e-9 <= t_pop < f.t_available_s + plant.dt_s  # not late
        p_R, p_E = poses[round(f.t_capture_s / plant.dt_s)]
        assert f.p_W_m[0] == pytest.approx(p_R, abs=1e-9)
        assert f.p_W_m[1] == pytest.approx(p_E, abs=1e-9)
        assert f.tracked == (True, True)


def test_mocap_noise_dropouts_and_glitches(make_plant):
    noisy = {
        "mocap": {
            "position_noise_m": 0.01,
            "attitude_noise_rad": 0.035,
            "dropout_prob": 0.1,
            "glitch_prob": 0.05,
        }
    }
    plant = make_plant(merge(QUIET, noisy))
    frames = []
    for _ in range(20):
        plant.run(500)
        frames += plant.pop_mocap_frames()
    p_true = plant.truth().p_W_R
    err = np.array([f.p_W_m[0] - p_true for f in frames])
    glitch = np.linalg.norm(err, axis=1) > 0.06
    assert np.mean(glitch) == pytest.approx(0.05, abs=0.02)
    assert np.std(err[~glitch], axis=0) == pytest.approx([0.01] * 3, rel=0.15)
    tracked = np.array([f.tracked for f in frames])
    assert np.mean(~tracked) == pytest.approx(0.1, abs=0.03)
    angle = [2 * np.arccos(min(1.0, abs(f.q_W[0] @ plant.truth().q_W_R))) for f in frames]
    assert np.sqrt(np.mean(np.square(angle)) / 3) == pytest.approx(0.035, rel=0.15)


def test_mocap_occlusions_hide_a_body_for_their_duration(make_plant):
    """0.2 s occlusions at 1 per second per body: runs of untracked frames 0.2 s long (20
    frames at 100 Hz), each body on its own, at about the configured rate; the other
    samples (positions, single-frame dropouts) are those of the same seed without them."""
    occl = {"mocap": {"occlusion_rate_per_s": 1.0, "occlusion_s": 0.2}}
    with_occ, without = make_plant(QUIET, occl), make_plant(QUIET)
    frames, plain_frames = [], []
    for _ in range(60):  # 30 s
        with_occ.run(500)
        without.run(500)
        frames += with_occ.pop_mocap_frames()
        plain_frames += without.pop_mocap_frames()
    assert len(frames) == len(plain_frames) == pytest.approx(3000, abs=2)
    for a, b in zip(frames, plain_frames, strict=True):
        assert np.array_equal(a.p_W_m, b.p_W_m) and np.array_equal(a.q_W, b.q_W)
    assert all(f.tracked == (True, True) for f in plain_frames)
    tracked = np.array([f.tracked for f in frames])
    for body in range(2):
        hidden = ~tracked[:, body]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], hidden.astype(int), [0]])))
        runs = edges[1::2] - edges[::2]  # lengths of the untracked runs, in frames
        # a run is one occlusion (20 frames) or back-to-back ones (an occlusion may start at
        # the first frame after the previous one ended): a multiple of 20 frames
        assert runs.size >= 10 and np.all(runs % 20 == 0), runs
        n_occ = int(np.sum(runs // 20))
        assert 15 <= n_occ <= 45  # ~30 s x 1/s (Poisson: 30 +- 5.5), less those overlapping
    # the two bodies are occluded independently
    assert not np.array_equal(tracked[:, 0], tracked[:, 1])
