"""Faults: glitches are gated and counted, silence raises the stale flag, a NaN resets the
filter cleanly and it recovers, IMU gaps are flagged, a lost track re-initialises."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.estimation.health import Flag, is_healthy
from flightstack.estimation.vehicle import GATED, INVALID

from .runner import load_config, simulate
from .synth import MocapModel

K_FAULT = 2000  # the fault happens at t = 2 s (1 kHz ticks), after convergence


@pytest.fixture(scope="module")
def cfg():
    return load_config()


def frame_at(frames, k):
    return int(np.searchsorted(frames.k_capture, k))


def test_a_half_metre_glitch_is_gated_counted_and_harmless(cfg):
    hit = {}

    def glitch(frames):
        i = frame_at(frames, K_FAULT)
        hit["k"] = int(frames.k_available[i])
        frames.p_W[i] += 0.5 * np.array([0.6, -0.8, 0.0])

    r = simulate(cfg, MocapModel(), 3.0, seed=31, edit_frames=glitch)
    assert dict(r.results)[hit["k"]] == GATED
    assert r.est.counters.poses_gated == 1
    assert r.flags[hit["k"]] & Flag.MOCAP_REJECTED
    assert not r.flags[-1] & Flag.MOCAP_REJECTED  # cleared by the next good pose
    after = r.t_s > 1.0
    assert np.max(np.linalg.norm(r.p_err_m[after], axis=1)) < 0.002


def test_half_a_second_without_mocap_raises_the_stale_flag(cfg):
    def silence(frames):  # captured in [2.0, 2.7) s: never delivered
        lost = (frames.k_capture >= K_FAULT) & (frames.k_capture < K_FAULT + 700)
        frames.k_available[lost] = 10**9

    r = simulate(cfg, MocapModel(), 3.5, seed=32, edit_frames=silence)
    t_last = 1.99  # capture time of the last pose before the silence
    stale = (r.flags & Flag.MOCAP_STALE) != 0
    t_stale = r.t_s[np.argmax(stale)]
    assert t_last + 0.5 <= t_stale <= t_last + 0.5 + 0.002
    assert not is_healthy(int(r.flags[int(2.6 * 1000)]))
    assert not stale[-1] and is_healthy(int(r.flags[-1]))  # fresh again after the silence
    assert np.linalg.norm(r.p_err_m[-1]) < 0.002


def test_a_300ms_dropout_in_hover_keeps_the_position_within_2cm(cfg):
    def dropout(frames):
        lost = (frames.k_capture >= K_FAULT) & (frames.k_capture < K_FAULT + 300)
        frames.k_available[lost] = 10**9

    r = simulate(cfg, MocapModel(), 3.0, seed=33, hover=True, edit_frames=dropout)
    during = (r.t_s >= 2.0) & (r.t_s < 2.3)
    assert np.max(np.linalg.norm(r.p_err_m[during], axis=1)) <= 0.02


def test_a_nan_imu_sample_resets_cleanly_and_the_filter_recovers(cfg):
    def nan(gyro, acc):
        gyro[K_FAULT, 1] = np.nan
        return None

    r = simulate(cfg, MocapModel(), 4.0, seed=34, edit_imu=nan)
    c = r.est.counters
    assert c.imu_invalid == 1 and c.resets == 1
    assert r.flags[K_FAULT] & Flag.NOT_INITIALISED and r.flags[K_FAULT] & Flag.NAN_RESET
    assert np.isnan(r.x[K_FAULT, 0])  # no state is given out while waiting
    t_back = r.t_s[K_FAULT + np.argmax(np.isfinite(r.x[K_FAULT:, 0]))]
    assert t_back <= 2.0 + 0.01 + 0.006  # the next pose (100 Hz, 5 ms late) re-initialised
    healthy = np.array([is_healthy(int(f)) for f in r.flags])
    t_healthy = r.t_s[K_FAULT + np.argmax(healthy[K_FAULT:])]
    assert t_healthy < 2.5  # converged again: NAN_RESET cleared after min_updates poses
    assert healthy[-1] and not r.flags[-1] & Flag.NAN_RESET
    p, a, v = r.rms(3.0)
    assert p <= 0.002 and np.degrees(a) <= 0.3 and v <= 0.02
    # the biases survived the reset (they were finite and sane)
    assert np.all(np.abs(r.dx[K_FAULT + 20, 9:12]) < 0.002)


def test_an_imu_gap_is_flagged_until_the_next_pose(cfg):
    def gap(gyro, acc):
        skip = np.zeros(gyro.shape[0], dtype=bool)
        skip[K_FAULT : K_FAULT + 30] = True  # 30 ms of samples lost
        return skip

    r = simulate(cfg, MocapModel(), 3.0, seed=35, edit_imu=gap)
    assert r.est.counters.imu_gaps == 1
    assert r.flags[K_FAULT + 30] & Flag.IMU_GAP
    assert not r.flags[K_FAULT + 60] & Flag.IMU_GAP
    assert np.linalg.norm(r.p_err_m[-1]) < 0.002


def test_a_lasting_jump_of_the_mocap_reinitialises_after_the_configured_rejections(cfg):
    jump = np.array([0.3, 0.0, 0.0])

    def shift(frames):
        frames.p_W[frames.k_capture >= K_FAULT] += jump

    r = simulate(cfg, MocapModel(), 3.0, seed=36, edit_frames=shift)
    c = r.est.counters
    assert c.poses_gated == cfg.mocap.max_consecutive_rejects and c.resets == 1
    err_new = np.linalg.norm(r.p_err_m[-1] + jump)  # now tracking the shifted frame
    assert err_new < 0.002


def test_a_mocap_reporting_noise_as_tracked_is_not_fused_and_goes_stale(cfg):
    """30 cm of noise per frame, still 'tracked': the gated poses are not one motion, so none
    is fused (not through the noise adaptation either) and the filter is not re-initialised on
    them; it coasts on the IMU, and MOCAP_STALE makes the state unhealthy after stale_s."""
    rng = np.random.default_rng(5)

    def garbage(frames):
        bad = frames.k_capture >= K_FAULT
        frames.p_W[bad] += rng.normal(0.0, 0.3, (int(bad.sum()), 3))

    r = simulate(cfg, MocapModel(), 3.0, seed=38, edit_frames=garbage)
    c = r.est.counters
    assert c.resets == 0 and c.reinits_refused > 0 and c.poses_scattered > 0
    assert c.poses_gated > 2 * cfg.mocap.max_consecutive_rejects
    stale = ((r.flags & Flag.MOCAP_STALE) != 0) & (r.t_s > 1.0)  # (stale before the first)
    t_stale = r.t_s[np.argmax(stale)]
    assert 2.0 + cfg.mocap.stale_s - 0.02 <= t_stale <= 2.0 + cfg.mocap.stale_s + 0.02
    assert not any(is_healthy(int(f)) for f in r.flags[r.t_s >= t_stale])
    assert np.linalg.norm(r.p_err_m[-1]) < 0.005  # 1 s on the IMU alone, no garbage in it


def test_invalid_poses_are_counted_not_fused(cfg):
    def corrupt(frames):
        frames.p_W[frame_at(frames, K_FAULT)] = np.nan
        frames.q_W[frame_at(frames, K_FAULT) + 1] *= 2.0

    r = simulate(cfg, MocapModel(), 2.5, seed=37, edit_frames=corrupt)
    assert [c for _, c in r.results].count(INVALID) == 2
    assert r.est.counters.poses_invalid == 2 and r.est.counters.resets == 0


def test_an_imu_silence_longer_than_stale_restarts_from_the_next_pose(cfg):
    def silence(gyro, acc):
        skip = np.zeros(gyro.shape[0], dtype=bool)
        skip[K_FAULT : K_FAULT + 100] = True  # 100 ms without IMU
        return skip

    r = simulate(cfg, MocapModel(), 3.0, seed=38, edit_imu=silence)
    assert r.flags[K_FAULT + 60] & Flag.IMU_STALE
    assert r.est.counters.resets == 1
    assert is_healthy(int(r.flags[-1])) and np.linalg.norm(r.p_err_m[-1]) < 0.002
