"""The compiled kernels (``estimation.kernel: compiled``) are the numpy reference to rounding:
kernel by kernel on random inputs, and the whole estimator on real sequences (IMU at 1 kHz,
MoCap at 100 and 30 Hz, 5 and 50 ms late, gated poses, resets), with the covariance at every
sample and over intervals. The recorded-reference test (test_equivalence.py) runs both too.

Tolerances: the scalar loops round differently from numpy's products; over these runs the
state differs by at most 1.4e-11 (5e-13 with poses 5 ms late; 50 ms late the carry chains 50
products) and the standard deviations by 1.3e-10 relative. The bounds (1e-9, 1e-7) leave a
margin of ~70 and are far below what a formula change gives: an accelerometer noise density
0.1 % larger moves the state by 7e-7 (:func:`test_a_wrong_kernel_is_caught`); a wrong sign,
index or weight moves it by millimetres.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flightstack.estimation import kernels as K
from flightstack.estimation import layout as L
from flightstack.estimation.history import History
from flightstack.estimation.late_fusion import carry_linear
from flightstack.estimation.pose_update import PoseUpdater
from flightstack.estimation.process import ImuProcess
from flightstack.estimation.sigma import SigmaPoints
from flightstack.estimation.ukf import ErrorStateUkf
from flightstack.estimation.vehicle import FUSED, GATED, VehicleEstimator
from flightstack.model import so3

from .runner import load_config, simulate
from .synth import MocapModel
from .test_equivalence import run_task

STATE_ATOL = 1e-9  # m, m/s, quaternion components, biases
SIGMA_RTOL = 1e-7  # relative, on the reported standard deviations


def _cfg(kernel: str, every_n: int):
    cfg = load_config()
    cfg = dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, covariance_every_n=every_n))
    return dataclasses.replace(cfg, kernel=kernel)


def _pair(every_n: int, mocap: MocapModel, seed: int, **kw):
    ref = simulate(_cfg("numpy", every_n), mocap, 2.0, seed=seed, **kw)
    com = simulate(_cfg("compiled", every_n), mocap, 2.0, seed=seed, **kw)
    return ref, com


def _assert_same(ref, com):
    assert com.results == ref.results  # every pose: fused, gated, too late ... alike
    assert com.est.counters == ref.est.counters
    np.testing.assert_array_equal(com.flags, ref.flags)
    ok = np.isfinite(ref.x[:, 0])
    np.testing.assert_array_equal(np.isfinite(com.x[:, 0]), ok)
    np.testing.assert_allclose(com.x[ok], ref.x[ok], rtol=0, atol=STATE_ATOL)
    np.testing.assert_allclose(com.sigma[ok], ref.sigma[ok], rtol=SIGMA_RTOL, atol=0)
    return float(np.abs(com.x[ok] - ref.x[ok]).max())


@pytest.mark.parametrize("every_n", [1, 5])
@pytest.mark.parametrize(
    ("rate_hz", "latency_s"), [(100.0, 0.005), (100.0, 0.05), (30.0, 0.005), (30.0, 0.05)]
)
def test_the_estimator_equals_the_reference_on_flights(every_n, rate_hz, latency_s):
    ref, com = _pair(every_n, MocapModel(rate_hz=rate_hz, latency_s=latency_s), seed=41)
    assert ref.est.counters.poses_fused > 0.9 * rate_hz * 2.0
    _assert_same(ref, com)


@pytest.mark.parametrize("every_n", [1, 5])
def test_gated_poses_and_resets_alike(every_n):
    """Glitches (gated), a run of jumped poses (lost track: re-initialised), a NaN sample
    (reset), an IMU gap bridged in sub-steps and a silence that restarts the filter."""

    def frames(f):
        f.p_W[60] += [0.02, 0.0, 0.0]
        f.p_W[100:125] += [0.2, 0.0, 0.0]  # 25 poses 20 cm away: re-initialised from them

    def imu(gyro, acc):
        gyro[1500] = np.nan
        skip = np.zeros(gyro.shape[0], dtype=bool)
        skip[800:830] = True  # a 30 ms gap
        skip[1700:1760] = True  # 60 ms: restart
        return skip

    ref, com = _pair(every_n, MocapModel(), seed=42, edit_frames=frames, edit_imu=imu)
    c = ref.est.counters
    assert c.resets >= 3 and c.poses_gated >= 20 and c.imu_gaps >= 1 and c.imu_invalid == 1
    assert GATED in [r for _, r in ref.results] and FUSED in [r for _, r in ref.results]
    _assert_same(ref, com)


@pytest.mark.parametrize("late_fusion", ["linear", "replay"])
def test_the_task_with_faults_equals_the_reference_with_intervals(late_fusion):
    """The ukf task over the recorded reference's faulty data (test_equivalence.py), with the
    covariance over intervals: every message alike."""
    ref = run_task(late_fusion, kernel="numpy", every_n=5)
    com = run_task(late_fusion, kernel="compiled", every_n=5)
    for key in ("state_t", "state_flags", "ee_t", "health"):
        np.testing.assert_array_equal(com[key], ref[key], err_msg=key)
    np.testing.assert_allclose(com["state_x"], ref["state_x"], rtol=0, atol=STATE_ATOL)
    np.testing.assert_allclose(com["state_cov"], ref["state_cov"], rtol=1e-7, atol=1e-20)
    np.testing.assert_allclose(com["ee_x"], ref["ee_x"], rtol=0, atol=STATE_ATOL)


# ---- kernel by kernel --------------------------------------------------------------------------


def _filter(rng, P_scale=1e-2):
    sp = SigmaPoints(15, 0.5, 2.0, 0.0)
    proc = ImuProcess(sp.n_sigma, 1e-4, 2e-3, 5e-4, 5e-3)
    ukf = ErrorStateUkf(sp, proc)
    A = rng.standard_normal((15, 15)) * P_scale
    x = np.concatenate([rng.normal(size=6), so3.quat_exp(rng.normal(size=3)),
                        0.02 * rng.normal(size=6)])  # fmt: skip
    ukf.set_state(x, A @ A.T + 1e-6 * np.eye(15))
    return ukf


def _model(ukf, offset=(0.0, 0.0, 0.0)):
    p = ukf.process
    return K.make_model(ukf.sigma.Wm, ukf.sigma.Wc, ukf.sigma.gamma, p._Q1, p._Q2, p._Q3, offset)


@pytest.mark.parametrize("dt", [2e-4, 1e-3, 5e-3])
def test_one_prediction_equals_the_numpy_one(dt):
    rng = np.random.default_rng(int(dt * 1e5))
    ref = _filter(rng)
    com = _filter(np.random.default_rng(int(dt * 1e5)))
    model = _model(com)
    iv, work, hist = np.zeros(K.INTERVAL_SIZE), np.zeros(K.WORK_SIZE), np.zeros(4 * K.H_ENTRY)
    g, a = (0.4, -0.3, 1.2), (0.5, -0.2, 9.6)
    ref.predict(g, a, dt, transition=True)
    status = K.predict(model, com.buf, iv, hist, work, 2, 0.5, *g, *a, dt, 1, True)
    assert status == K.OK
    np.testing.assert_allclose(com.x, ref.x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(com.P, ref.P, rtol=1e-11, atol=1e-18)
    np.testing.assert_allclose(com.F, ref.F, rtol=0, atol=1e-11)
    t, x, P, F, u = K.history_views(hist, 4)  # the step went to entry 2
    assert t[2] == 0.5 and np.array_equal(x[2], com.x) and np.array_equal(P[2], com.P)
    np.testing.assert_array_equal(F[2], com.F)
    np.testing.assert_array_equal(u[2], [*g, *a, dt])
    # a covariance that is not positive definite is reported, not used
    com.P[3, 3] = -1.0
    assert K.predict(model, com.buf, iv, hist, work, 3, 0.6, *g, *a, dt, 1, True) == (
        K.NOT_POSITIVE_DEFINITE
    )


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.05, -0.03, 0.12)])
def test_the_pose_correction_equals_the_numpy_one(offset):
    rng = np.random.default_rng(8)
    ukf = _filter(rng, P_scale=3e-3)
    hist = History(4)
    hist.push(0.1, ukf.x, ukf.P, ukf.F, (0.0,) * 3, (0.0,) * 3, 1e-3)
    R = np.diag([4e-6] * 3 + [1e-5] * 3)
    upd = PoseUpdater(ukf.sigma, np.array(offset), R)
    upd.set_noise_scale(2.0, 3.0)
    p = ukf.x[0:3] + np.array([0.003, -0.002, 0.001])
    q = so3.quat_mul(ukf.x[6:10], so3.quat_exp(np.array([0.004, 0.002, -0.003])))
    ref = upd.correction(hist.x[0], hist.P[0], p, q, 40.0)
    model, work, out = _model(ukf, np.array(offset)), np.zeros(K.WORK_SIZE), np.zeros(K.OUT_SIZE)
    status = K.pose_correction(model, hist.buf, 0, upd.R_meas, *p.tolist(), *q.tolist(), work,
                               out)  # fmt: skip
    assert status == K.OK
    assert out[K.O_D2] == pytest.approx(ref.d2, rel=1e-10)
    np.testing.assert_allclose(out[K.O_Y : K.O_Y + 6], ref.innovation, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[K.O_DX : K.O_DX + 15], ref.dx, rtol=0, atol=1e-14)
    B = out[K.O_B : K.O_B + 90].reshape(15, 6)
    np.testing.assert_allclose(B, ref.B, rtol=0, atol=1e-14)
    np.testing.assert_allclose(out[K.O_W : K.O_W + 6], ref.w, rtol=0, atol=1e-10)
    np.testing.assert_allclose(out[K.O_SD : K.O_SD + 6], ref.S_diag, rtol=1e-12)
    assert np.abs(ref.dx).max() > 1e-4  # a real correction was compared


@pytest.mark.parametrize("wrap", [False, True])
def test_the_linear_carry_equals_the_numpy_one(wrap):
    rng = np.random.default_rng(9)
    ukf = _filter(rng, P_scale=3e-3)
    refs = []
    for _ in range(2):
        h = History(16)
        for k in range(27 if wrap else 9):  # 27: the carried entries wrap around the ring
            F = np.eye(15) + 1e-3 * rng.standard_normal((15, 15))
            h.push(k * 1e-3, ukf.x, ukf.P * (1.0 + 0.01 * k), F, (0.0,) * 3, (0.0,) * 3, 1e-3)
        refs.append(h)
    ref, com = refs
    com.F[:] = ref.F  # the same transitions (drawn twice above)
    com.buf[:] = ref.buf
    s = ref.head - 7
    B = 1e-3 * rng.standard_normal((15, 6))
    w = rng.standard_normal(6)
    carry_linear(ref, s, B, w)
    out, work = np.zeros(K.OUT_SIZE), np.zeros(K.WORK_SIZE)
    out[K.O_B : K.O_B + 90] = B.ravel()
    out[K.O_W : K.O_W + 6] = w
    st, iv = np.zeros(K.STATE_SIZE), np.zeros(K.INTERVAL_SIZE)
    K.carry_linear(st, iv, com.buf, s, com.head, out, work)
    idx = ref.slots(s)
    np.testing.assert_allclose(com.x[idx], ref.x[idx], rtol=0, atol=1e-14)
    np.testing.assert_allclose(com.P[idx], ref.P[idx], rtol=0, atol=1e-16)
    assert not np.allclose(ref.x[idx], ukf.x)  # the entries were corrected
    untouched = np.setdiff1d(np.arange(16), idx)
    np.testing.assert_array_equal(com.P[untouched], ref.P[untouched])
    # the filter's state from the head entry, a new interval from it
    head = ref.slot(ref.head)
    np.testing.assert_array_equal(st[K.S_X : K.S_X + 16], com.x[head])
    np.testing.assert_array_equal(iv[K.I_P0 : K.I_P0 + 225], com.P[head].ravel())


def test_warm_up_compiles_every_kernel_once_and_then_never():
    K.warm_up()
    for kernel in K.KERNELS:
        assert len(kernel.signatures) == 1, kernel
    # a call with other types would compile in flight: it fails instead
    st = np.zeros(K.STATE_SIZE, dtype=np.float32)
    with pytest.raises(TypeError):
        K.start_interval(st, np.zeros(K.INTERVAL_SIZE))


def test_a_wrong_kernel_is_caught():
    """The sequence comparison sees a change far below the filter's own errors: the
    reference with a 0.1 % larger accelerometer noise density is beyond the tolerance."""
    cfg = _cfg("numpy", 1)
    imu = cfg.imu
    off = dataclasses.replace(
        cfg, imu=dataclasses.replace(imu, acc_noise_m_s2_sqrt_hz=imu.acc_noise_m_s2_sqrt_hz * 1.001)
    )
    mocap = MocapModel()
    a = simulate(cfg, mocap, 1.0, seed=43)
    b = simulate(off, mocap, 1.0, seed=43)
    ok = np.isfinite(a.x[:, 0])
    assert np.abs(a.x[ok] - b.x[ok]).max() > 100 * STATE_ATOL


def test_the_estimator_rejects_an_unknown_kernel():
    with pytest.raises(ValueError, match="kernel"):
        VehicleEstimator(load_config(), kernel="fortran")


def test_layout_sizes_match_the_filter():
    assert L.N_ERROR == K.N and L.N_NOMINAL == K.NX
