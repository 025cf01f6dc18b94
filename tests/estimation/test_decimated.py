"""The covariance over intervals of n IMU samples (``estimation.imu.covariance_every_n``),
the mean at every sample: the same filter as the covariance at every sample, to a fraction
of its own errors, whether the poses are captured at interval ends or between them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flightstack.estimation.process import ImuProcess
from flightstack.estimation.sigma import SigmaPoints

from .runner import load_config, simulate
from .synth import MocapModel


def test_the_mean_step_is_the_central_sigma_point() -> None:
    sigma = SigmaPoints(15, 1e-3, 2.0, 0.0)
    process = ImuProcess(sigma.n_sigma, 1e-3, 1e-2, 1e-5, 1e-4)
    rng = np.random.default_rng(3)
    for dt in (0.0002, 0.001, 0.004, 0.02):
        x = np.concatenate([rng.normal(size=6), rng.normal(size=4), 0.05 * rng.normal(size=6)])
        x[6:10] /= np.linalg.norm(x[6:10])
        gyro = tuple(2.0 * rng.normal(size=3))
        acc = tuple(3.0 * rng.normal(size=3) + [0.0, 0.0, 9.8])
        central = x.copy()
        process.propagate_factor_T(central, sigma.factor(1e-4 * np.eye(15)), sigma.gamma,
                                   gyro, acc, dt)  # fmt: skip
        mean = x.copy()
        process.propagate_mean(mean, gyro, acc, dt)
        np.testing.assert_allclose(mean, central, rtol=0, atol=1e-13)


def _with_n(cfg, n: int):
    return dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, covariance_every_n=n))


@pytest.mark.parametrize(
    ("rate_hz", "latency_s", "n"),
    [(100.0, 0.005, 5), (100.0, 0.05, 4), (30.0, 0.02, 4), (240.0, 0.004, 5)],
)
def test_interval_covariance_matches_the_per_sample_one(rate_hz, latency_s, n) -> None:
    cfg = load_config()
    mocap = MocapModel(rate_hz=rate_hz, latency_s=latency_s)
    every = simulate(_with_n(cfg, 1), mocap, 2.0, seed=31)
    inter = simulate(_with_n(cfg, n), mocap, 2.0, seed=31)
    settled = every.t_s > 0.5
    p1, a1, v1 = every.rms(0.5)
    pn, an, vn = inter.rms(0.5)
    assert pn <= 1.05 * p1 and an <= 1.05 * a1 and vn <= 1.05 * v1, ((pn, an, vn), (p1, a1, v1))
    # the largest difference far below the largest error itself
    d_p = np.abs(inter.x[settled, 0:3] - every.x[settled, 0:3]).max()
    e_p = np.abs(every.p_err_m[settled]).max()
    assert d_p < 0.1 * e_p, (d_p, e_p)
    # the covariance, at every sample (a pose fused inside an interval starts a new one:
    # otherwise each interval's end would undo the updates within it and P would jump up)
    ratio = inter.sigma[settled] / every.sigma[settled]
    assert np.abs(ratio - 1.0).max() < 0.05, np.abs(ratio - 1.0).max()
