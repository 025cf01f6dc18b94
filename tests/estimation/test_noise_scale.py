"""The MoCap noise adaptation's statistics: its median is numpy's, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.estimation.noise_scale import NoiseScale, _median0


@pytest.mark.parametrize("n", [1, 2, 7, 49, 50])
def test_the_fast_median_is_numpys_bit_for_bit(n):
    rng = np.random.default_rng(n)
    for scale in (1e-9, 1.0, 1e6):
        a = rng.normal(0.0, scale, (n, 6))
        a[rng.integers(0, n)] = a[0]  # ties
        assert np.array_equal(_median0(a), np.median(a, axis=0))


def test_a_noisier_mocap_raises_the_scales_and_garbage_is_beyond_them():
    R = np.full(6, 1e-6)  # 1 mm, 1 mrad
    ns = NoiseScale(50, 100.0, R)
    rng = np.random.default_rng(0)
    S = R * 1.5  # the prior adds half the measurement's variance
    for _ in range(50):  # 5 mm of noise: 25x the variance
        ns.observe(rng.normal(0.0, 5e-3, 6), S, R)
    assert 15.0 < ns.scale_p < 35.0 and 15.0 < ns.scale_a < 35.0 and not ns.beyond
    for _ in range(50):  # 5 cm: 2500x, beyond the largest scale
        ns.observe(rng.normal(0.0, 5e-2, 6), S, R)
    assert ns.beyond and ns.scale_p == 100.0
