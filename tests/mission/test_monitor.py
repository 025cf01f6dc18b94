"""What the mission watches: link rates over a window, and the failsafe conditions with their
persistence (injected times)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from flightstack.config.mission_run import FailsafeConfig
from flightstack.config.stack import load_stack
from flightstack.core.msgs import ComponentHealth
from flightstack.core.validate import ConfigError
from flightstack.mission.monitor import (
    LOG_LOW_SPACE,
    LOG_WRITE_ERROR,
    FaultMonitor,
    LinkRates,
    LogReport,
    Measured,
    log_failed,
    log_failures,
    rate_failures,
)
from flightstack.tasks import logger as logger_task

ROOT = Path(__file__).resolve().parents[2]

CFG = FailsafeConfig(
    mocap_lost_s=0.3, estimator_unhealthy_s=0.1, tk3_lost_s=0.05, arm_lost_s=0.3,
    ec_lost_s=0.3, battery_low_v=14.0, battery_low_s=2.0, motor_telemetry_s=1.0,
    overrun_ratio_max=0.2, overrun_stall_max_s=0.02,
    overrun_sustained_s=2.0, retreat_m=0.1, retreat_hold_s=2.0, backoff_m=0.3,
    near_surface_m=0.15, landing_clearance_m=0.15, log_failure="land",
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


def test_long_stalls_are_overruns_even_when_few_periods_are_missed():
    # one 40 ms stall a second misses 4 % of the periods: the share alone never sees it
    m = FaultMonitor(CFG)
    for k in range(3):
        r = ok(10.0 + k, overrun_ratio=0.04, stall_s=0.04, exec_report_t_s=10.0 + k)
        assert m.update(r) == (() if k < 2 else ("executive overruns",))
    # a stall under the limit with few periods missed is no overrun
    m = FaultMonitor(CFG)
    for k in range(10):
        r = ok(10.0 + k, overrun_ratio=0.04, stall_s=0.015, exec_report_t_s=10.0 + k)
        assert m.update(r) == ()


def test_overruns_are_timed_on_the_executive_reports():
    """A burst seen in two reports (1 s apart) never lasts the 2 s hold, however long the
    mission waits for the report after them; three reports in a row do."""
    m = FaultMonitor(CFG)
    bad = dict(overrun_ratio=0.5, stall_s=0.006)
    assert m.update(ok(10.02, exec_report_t_s=10.0, **bad)) == ()
    assert m.update(ok(11.02, exec_report_t_s=11.0, **bad)) == ()
    # the next report is late (its tick was skipped): the mission still holds the last one
    assert m.update(ok(12.3, exec_report_t_s=11.0, **bad)) == ()
    assert m.update(ok(12.32, exec_report_t_s=12.3)) == ()  # the load ended
    # sustained: three overloaded reports spanning the hold
    for k in range(3):
        out = m.update(ok(20.02 + k, exec_report_t_s=20.0 + k, **bad))
    assert out == ("executive overruns",)


def test_an_unknown_battery_voltage_is_not_low_and_faults_keep_their_order():
    m = FaultMonitor(replace(CFG, battery_low_s=0.1))
    assert m.update(ok(0.0, battery_v=0.0)) == ()
    m.update(ok(1.0, ec_age_s=1.0))
    assert m.update(ok(1.1, mocap_age_s=1.0, ec_age_s=1.0)) == ("EC instrument lost", "mocap lost")


def test_a_motor_telemetry_gap_must_last_before_it_lands():
    m = FaultMonitor(CFG)
    assert m.update(ok(5.0, motor_stream_low=True)) == ()
    assert m.update(ok(5.9, motor_stream_low=True)) == ()
    assert m.update(ok(6.0, motor_stream_low=True)) == ("motor telemetry lost",)


def test_the_tk3_flag_is_the_links():
    from flightstack.mission.monitor import TK3_MOTOR_STREAM_LOW
    from flightstack.tasks.fc_link import MOTOR_STREAM_LOW

    assert TK3_MOTOR_STREAM_LOW == MOTOR_STREAM_LOW


def test_a_motor_lost_in_the_air_is_a_fault_at_once_and_stays():
    m = FaultMonitor(CFG)
    assert m.update(ok(5.0)) == ()
    assert m.update(ok(5.02, motor_fault="motor emergency")) == ("motor lost",)
    assert m.update(ok(5.04)) == ("motor lost",)


# ---- the flight log ---------------------------------------------------------------------------


def test_a_log_write_failure_lands_or_is_flown_through_as_configured():
    land = FaultMonitor(CFG)
    assert land.update(ok(10.0)) == ()
    # the writer's error is final: the fault is raised at the first cycle, no persistence
    assert land.update(ok(10.02, log_failed=True)) == ("log write failed",)
    assert land.update(ok(10.04)) == ("log write failed",)  # and stays raised
    flown = FaultMonitor(replace(CFG, log_failure="continue"))
    assert flown.update(ok(10.02, log_failed=True)) == ()


def test_preflight_refuses_a_log_that_cannot_be_written_or_a_full_disk():
    failed = LogReport(ComponentHealth.FAILED, LOG_WRITE_ERROR, "No space left on device")
    low = LogReport(ComponentHealth.DEGRADED, LOG_LOW_SPACE, "120 MB free < 500 MB")
    drops = LogReport(ComponentHealth.DEGRADED, 1, "3.1 MB, 40 topics, 12 dropped")
    assert log_failures(None, expected=True) == ["flight log: no report from the logger yet"]
    assert log_failures(failed, True) == ["flight log cannot be written: No space left on device"]
    assert log_failures(low, True) == ["flight log: disk nearly full (120 MB free < 500 MB)"]
    assert log_failures(drops, True) == []  # dropped data are counted, not a refusal
    assert log_failures(None, expected=False) == []  # a daemon without a logger
    assert log_failed(failed) and not log_failed(low) and not log_failed(None)


def test_the_log_flags_are_the_loggers():
    assert (LOG_WRITE_ERROR, LOG_LOW_SPACE) == (logger_task.WRITE_ERROR, logger_task.LOW_SPACE)


def test_log_failure_policy_is_validated_at_load(tmp_path):
    data = yaml.safe_load((ROOT / "config/stack.yaml").read_text())
    data["mission"]["failsafe"]["log_failure"] = "hover"
    path = tmp_path / "stack.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"mission\.failsafe\.log_failure"):
        load_stack(path)
