"""The propeller-loss judge on the plant's current law (current ~ |w|^3 + idle)."""

from __future__ import annotations

import numpy as np

from flightstack.control.propeller_loss import PropellerLossJudge

IDLE_A = 0.3


def currents(w_hz, k=4.2e-5, scale=(1.0,) * 6, noise=0.0, rng=None):
    w = np.abs(np.asarray(w_hz, dtype=float))
    c = k * np.asarray(scale) * w**3 + IDLE_A
    if noise:
        c = c + noise * rng.standard_normal(6)
    return c


def judge():
    return PropellerLossJudge(current_ratio=0.3, hold_s=0.2, speed_min_hz=30.0)


def test_six_motors_at_spread_speeds_with_noise_are_never_judged():
    # a tilted hexarotor in contact and wind: speeds 35-70 rev/s, telemetry noise 0.05 A
    rng = np.random.default_rng(1)
    j = judge()
    for k in range(3000):
        w = 52.0 + 17.0 * np.sin(0.01 * k + np.arange(6))
        assert j.update(0.01 * k, w, currents(w, noise=0.05, rng=rng)) == 0


def test_a_propeller_gone_is_found_after_the_hold_and_latches():
    rng = np.random.default_rng(2)
    j = judge()
    w = np.array([48.0, 55.0, 62.0, 50.0, 45.0, 58.0])
    scale = (1.0, 1.0, 0.0, 1.0, 1.0, 1.0)  # motor 3: drag gone, the ESC keeps its speed
    t, found = 0.0, 0
    while not found:
        found = j.update(t, w, currents(w, scale=scale, noise=0.05, rng=rng))
        t += 0.01
    assert found == 3 and 0.2 <= t <= 0.22
    assert j.update(t + 1.0, w, currents(w, noise=0.05, rng=rng)) == 3


def test_slow_motors_and_a_short_dip_are_not_judged():
    j = judge()
    w = np.array([20.0, 20.0, 20.0, 20.0, 20.0, 20.0])  # on the ground, idling
    assert j.update(0.0, w, currents(w, scale=(1, 1, 0, 1, 1, 1))) == 0
    assert j.update(1.0, w, currents(w, scale=(1, 1, 0, 1, 1, 1))) == 0
    w = np.full(6, 50.0)
    j.update(2.0, w, currents(w, scale=(1, 1, 0, 1, 1, 1)))
    assert j.update(2.1, w, currents(w)) == 0  # the dip was 0.1 s
    assert j.update(2.5, w, currents(w)) == 0
