"""What the mission watches: link rates over a window, and the failsafe conditions with their
persistence (injected times)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from flightstack.config.mission_run import FailsafeConfig
from flightstack.mission.monitor import FaultMonitor, LinkRates, Measured, rate_failures

CFG = FailsafeConfig(
    mocap_lost_s=0.3, estimator_unhealthy_s=0.1, tk3_lost_s=0.05, arm_lost_s=0.3,
    ec_lost_s=0.3, battery_low_v=14.0, battery_low_s=2.0, overrun_ratio_max=0.2,
    overrun_sustained_s=2.0, retreat_m=0.1, retreat_hold_s=2.0, backoff_m=0.3,
    near_surface_m=0.15,
)  # fmt: skip


def ok(t: float, **kw) -> Measured:
    base = dict(t_s=t, mocap_age_s=0.01, state_healthy=True, imu_age_s=0.0, arm_age_s=0.01,
                arm_bad=False, ec_age_s=0.005, battery_v=15.8, overrun_ratio=0.0)  # fmt: skip
    base.update(kw)
    return Measured(**base)


def test_link_rates_over_the_window():
    r = LinkRates(1.0)
    assert r.rates() is None
    for k in range(51):  # 50 Hz mission: imu 1000 Hz, ec 150 Hz
        r.update(k * 0.02, {"imu": 20 * k, "ec": 3 * k})
    rates = r.rates()
    assert rates["imu"] == pytest.approx(1000.0) and rates["ec"] == pytest.approx(150.0)
    fails = rate_failures(rates, {"imu": 1000.0, "ec": 200.0}, 0.8)
    assert fails == ["ec at 150 Hz < 80% of 200 Hz"]
    assert rate_failures(None, {"imu": 1000.0}, 0.8) == ["link rates: still measuring"]


def test_a_stream_that_stops_shows_in_the_window():
    r = LinkRates(1.0)
    for k in range(100):
        r.update(k * 0.02, {"ec": 4 * k if k < 60 else 240})
    assert r.rates()["ec"] < 0.8 * 200.0


@pytest.mark.parametrize(
    "field, limit, fault",
    [
        ("mocap_age_s", 0.3, "mocap lost"),
        ("imu_age_s", 0.05, "tk3 link lost"),
        ("ec_age_s", 0.3, "EC instrument lost"),
        ("arm_age_s", 0.3, "arm fault"),
    ],
)
def test_ages_raise_their_fault_beyond_their_limit(field, limit, fault):
    m = FaultMonitor(CFG)
    assert m.update(ok(1.0, **{field: 0.95 * limit})) == ()
    assert m.update(ok(1.02, **{field: 1.05 * limit})) == (fault,)
    never = FaultMonitor(CFG)  # never received
    assert never.update(ok(1.0, **{field: math.inf})) == (fault,)


@pytest.mark.parametrize(
    "kw, fault, hold_s",
    [
        ({"state_healthy": False}, "estimator unhealthy", 0.1),
        ({"arm_bad": True}, "arm fault", 0.3),
        ({"battery_v": 13.5}, "battery low", 2.0),
        ({"overrun_ratio": 0.5}, "executive overruns", 2.0),
    ],
)
def test_flags_must_persist_before_they_are_faults(kw, fault, hold_s):
    m = FaultMonitor(CFG)
    m.update(ok(10.0, **kw))
    assert m.update(ok(10.0 + 0.9 * hold_s, **kw)) == ()
    m.update(ok(10.0 + 0.95 * hold_s))  # a good sample restarts the persistence
    assert m.update(ok(10.0 + 1.5 * hold_s, **kw)) == ()
    assert m.update(ok(10.0 + 3.0 * hold_s, **kw)) == (fault,)
    # once raised, it stays (the failsafe does not undo itself)
    assert m.update(ok(20.0)) == (fault,)


def test_an_unknown_battery_voltage_is_not_low_and_faults_keep_their_order():
    m = FaultMonitor(replace(CFG, battery_low_s=0.1))
    assert m.update(ok(0.0, battery_v=0.0)) == ()
    m.update(ok(1.0, ec_age_s=1.0))
    assert m.update(ok(1.1, mocap_age_s=1.0, ec_age_s=1.0)) == ("EC instrument lost", "mocap lost")
