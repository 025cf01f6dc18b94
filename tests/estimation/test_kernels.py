"""The building blocks agree with their references: so3.py, filterpy, finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, unscented_transform

from flightstack.estimation import layout as L
from flightstack.estimation.process import G_W, ImuProcess
from flightstack.estimation.sigma import NotPositiveDefinite, SigmaPoints
from flightstack.estimation.ukf import ErrorStateUkf
from flightstack.model import so3
from flightstack.model.quat_batch import (
    QuatBatch,
    conj_mul_into,
    exp_small_into,
    log_into,
    mul_into,
    normalize_into,
    rot_into,
)


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def random_quats(rng, n):
    return so3.quat_normalize(rng.standard_normal((n, 4)))


def test_batched_quaternion_kernels_match_so3(rng):
    qb = QuatBatch(40)
    phi = rng.standard_normal((31, 3)) * 0.8
    phi[0] = 0.0  # the identity must come out exactly
    q = qb.exp(phi, np.empty((31, 4)))
    np.testing.assert_allclose(q, so3.quat_exp(phi), atol=1e-14)
    np.testing.assert_allclose(qb.log(q, np.empty((31, 3))), phi, atol=1e-12)
    p, r = random_quats(rng, 31), random_quats(rng, 31)
    np.testing.assert_allclose(qb.mul(p, r, np.empty((31, 4))), so3.quat_mul(p, r), atol=1e-14)
    np.testing.assert_allclose(qb.rot(p, np.empty((31, 3, 3))), so3.quat_to_rot(p), atol=1e-14)


def test_single_quaternion_helpers_match_so3(rng):
    p, r = random_quats(rng, 2)
    np.testing.assert_allclose(mul_into(p, r, np.empty(4)), so3.quat_mul(p, r), atol=1e-15)
    for phi in (np.zeros(3), np.array([1e-12, 0, 0]), np.array([0.3, -2.0, 1.0])):
        np.testing.assert_allclose(exp_small_into(phi, np.empty(4)), so3.quat_exp(phi), atol=1e-15)
    np.testing.assert_allclose(rot_into(p, np.empty((3, 3))), so3.quat_to_rot(p), atol=1e-15)
    np.testing.assert_allclose(normalize_into(-3.0 * p), so3.quat_normalize(p), atol=1e-15)
    rel = so3.quat_mul(so3.quat_conj(p), r)
    np.testing.assert_allclose(conj_mul_into(p, r, np.empty(4)), rel, atol=1e-15)
    for q in (p, -p, np.array([1.0, 0, 0, 0]), so3.quat_exp(np.array([0.0, 3.1, 0.0]))):
        np.testing.assert_allclose(log_into(q, np.empty(3)), so3.quat_log(q), atol=1e-12)


def test_sigma_points_and_weights_are_filterpys(rng):
    A = rng.standard_normal((15, 15))
    P = A @ A.T + 0.1 * np.eye(15)
    sp = SigmaPoints(15, alpha=0.5, beta=2.0, kappa=0.0)
    ref = MerweScaledSigmaPoints(15, alpha=0.5, beta=2.0, kappa=0.0)
    np.testing.assert_allclose(sp.generate(P), ref.sigma_points(np.zeros(15), P), atol=1e-12)
    np.testing.assert_array_equal(sp.Wm, ref.Wm)
    np.testing.assert_array_equal(sp.Wc, ref.Wc)
    with pytest.raises(NotPositiveDefinite):
        sp.generate(-P)


def make_ukf(P):
    sp = SigmaPoints(15, 0.5, 2.0, 0.0)
    proc = ImuProcess(sp.n_sigma, 1e-4, 2e-3, 5e-4, 5e-3)
    ukf = ErrorStateUkf(sp, proc)
    x = np.zeros(16)
    x[L.X_Q] = so3.quat_exp(np.array([0.2, -0.1, 0.7]))
    x[L.X_V] = [0.3, -0.2, 0.1]
    x[L.X_BG] = [0.01, 0.0, -0.02]
    ukf.set_state(x, P)
    return ukf


def test_prediction_matches_filterpy_unscented_transform_of_the_same_points(rng):
    A = rng.standard_normal((15, 15)) * 1e-2
    P = A @ A.T + 1e-6 * np.eye(15)
    ukf = make_ukf(P)
    gyro, acc, dt = np.array([0.3, -0.2, 0.5]), np.array([0.2, 0.1, 9.9]), 1e-3
    chi = ukf.sigma.generate(P).copy()
    X = np.empty((31, 15))
    x = ukf.x.copy()
    ukf.process.propagate(x, chi, gyro, acc, dt, X)
    mean_ref, P_ref = unscented_transform(X, ukf.sigma.Wm, ukf.sigma.Wc)
    ukf.predict(gyro, acc, dt, transition=True)
    Q = np.zeros((15, 15))
    ukf.process.add_noise(Q, dt)
    np.testing.assert_allclose(ukf.P, P_ref + Q, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(ukf.x[L.X_P], x[L.X_P] + mean_ref[L.E_P], atol=1e-15)  # reset
    # the regressed transition: position integrates velocity, velocity the tilted force
    F = ukf.F
    np.testing.assert_allclose(F[L.E_P, L.E_V], dt * np.eye(3), atol=1e-9)
    np.testing.assert_allclose(F[L.E_V, L.E_BA], -dt * so3.quat_to_rot(x[L.X_Q]), atol=1e-5)
    np.testing.assert_allclose(F[L.E_TH, L.E_BG], -dt * np.eye(3), atol=1e-5)


def test_hover_prediction_keeps_a_resting_vehicle_at_rest():
    """Specific force +g up and zero rate: the state must not move (gravity sign, frames)."""
    ukf = make_ukf(1e-6 * np.eye(15))
    ukf.x[:] = 0.0
    ukf.x[L.X_Q] = [1, 0, 0, 0]
    acc = -G_W  # reads +g along z_R at rest, level
    for _ in range(1000):
        ukf.predict(np.zeros(3), acc, 1e-3)
    # Only the second-order mean of an uncertain tilt remains: E[R f] is shorter than f by
    # ~ g var(theta) = 1e-5 m/s^2 with var(theta) ~ 1e-6 rad^2; over 1 s that is ~1e-5 m/s.
    np.testing.assert_allclose(ukf.x[L.X_P], 0.0, atol=1e-5)
    np.testing.assert_allclose(ukf.x[L.X_V], 0.0, atol=2e-5)
    assert ukf.x[5] < 0.0  # and it is a loss of lift, not a gain
    # The covariance grows as the linearised error dynamics say (an independent model):
    # dp' = dv, dv' = -R hat(f) dtheta - R db_a, dtheta' = -db_g, plus the same noise.
    F = np.zeros((15, 15))
    F[L.E_P, L.E_V] = np.eye(3)
    F[L.E_V, L.E_TH] = -so3.hat(acc)
    F[L.E_V, L.E_BA] = -np.eye(3)
    F[L.E_TH, L.E_BG] = -np.eye(3)
    Phi = np.eye(15) + 1e-3 * F
    Q = np.zeros((15, 15))
    ukf.process.add_noise(Q, 1e-3)
    P = 1e-6 * np.eye(15)
    for _ in range(1000):
        P = Phi @ P @ Phi.T + Q
    np.testing.assert_allclose(np.diagonal(ukf.P), np.diagonal(P), rtol=0.02)
    assert P[3, 3] > 20 * (1e-6 + (2e-3) ** 2)  # dominated by tilt x gravity, not by noise


def test_prediction_integrates_a_constant_rotation_exactly():
    ukf = make_ukf(1e-8 * np.eye(15))
    ukf.x[:] = 0.0
    ukf.x[L.X_Q] = [1, 0, 0, 0]
    w = np.array([0.0, 0.0, 1.0])  # 1 rad/s yaw, gravity along z stays along z
    for _ in range(1000):
        ukf.predict(w, -G_W, 1e-3)
    np.testing.assert_allclose(ukf.x[L.X_Q], so3.quat_exp(w * 1.0), atol=1e-12)
    np.testing.assert_allclose(ukf.x[L.X_V], 0.0, atol=1e-6)  # tilt-variance term as above
