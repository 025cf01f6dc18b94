"""tools/fault_matrix: how a row is judged, on hand-made truth (each real row is a SITL flight;
the matrix itself runs from tools/fault_matrix, not in the test suite)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("fault_matrix", ROOT / "tools/fault_matrix.py")
fm = importlib.util.module_from_spec(_spec)
sys.modules["fault_matrix"] = fm  # (dataclasses look their module up)
_spec.loader.exec_module(fm)


def truth(vz_at_touchdown: float, clearance: float = 0.15, contact_again: bool = False) -> dict:
    """10 s at 100 Hz: on the ground, a climb, a flight, a descent ending at ``vz``."""
    t = np.arange(0.0, 10.0, 0.01)
    feet = np.where((t > 1.0) & (t < 8.0), 0, 3)
    vz = np.where(t < 7.0, 0.0, np.linspace(-0.2, vz_at_touchdown, t.size))
    vz[t >= 8.0] = 0.0
    force = np.where((t > 3.0) & (t < 5.0), 2.0, 0.0)
    if contact_again:
        force[(t > 6.0) & (t < 6.5)] = 1.0
    cols = {
        "t_pub_s": t,
        "feet_on_ground": feet,
        "v_W_R_z": vz,
        "clearance_m": np.full(t.size, clearance),
        "contact_force_n": force,
    }
    cols.update({f"w_hz_{i}": np.where(t < 9.0, 40.0, 0.0) for i in range(1, 7)})
    return cols


def flight(outcome: str, tr: dict, events=()) -> fm.Flight:
    mission = {"t_pub_s": np.array([0.0, 2.0, 4.0]), "phase": np.array(["x", "takeoff", "scan"])}
    return fm.Flight({"outcome": outcome}, tr, list(events), mission, True)


def fault(name: str) -> fm.Fault:
    return next(f for f in fm.catalogue() if f.name == name)


def test_touchdown_speed_is_the_descent_speed_as_the_feet_reach_the_ground() -> None:
    tr = truth(-0.4)
    v = fm.touchdown_speed(tr, 0.5)
    expected = -tr["v_W_R_z"][tr["t_pub_s"] < 8.0][-1]
    assert abs(v - expected) < 0.01 and 0.3 < v < 0.45
    assert fm.touchdown_speed(tr, 8.5) is None  # never airborne after the fault


def mocap_off_row(outcome: str, tr: dict) -> fm.Row:
    ev = [(4.5, "mission", "failsafe: mocap lost")]
    f = fault("mocap_othex_off")
    return fm.judge(fm.Row(f.name, "scan", 1, "", 4.2), f, flight(outcome, tr, ev))


def test_a_row_passes_only_when_safe_named_and_logged() -> None:
    ok = mocap_off_row("aborted: mocap lost", truth(-0.4))
    assert ok.passed, ok.why
    assert abs(ok.detection_s - 0.3) < 1e-9 and ok.touched_again is False
    fell = mocap_off_row("aborted: mocap lost", truth(-3.0))
    assert not fell.passed and any("touchdown" in w for w in fell.why)
    struck = mocap_off_row("aborted: mocap lost", truth(-0.4, clearance=0.02))
    assert not struck.passed and any("propeller" in w for w in struck.why)
    again = mocap_off_row("aborted: mocap lost", truth(-0.4, contact_again=True))
    assert not again.passed and again.touched_again
    wrong = mocap_off_row("aborted: battery low", truth(-0.4))
    assert not wrong.passed and any("does not name" in w for w in wrong.why)


def test_a_short_burst_must_be_ridden_through() -> None:
    burst = fault("imu_garbage")
    assert burst.ride_through and burst.duration_s == fm.BURST_S
    row = fm.judge(fm.Row("imu_garbage", "scan", 1, "", 4.2), burst,
                   flight("aborted: estimator unhealthy", truth(-0.4)))  # fmt: skip
    assert not row.passed
    row = fm.judge(fm.Row("imu_garbage", "scan", 1, "", 4.2), burst,
                   flight("completed", truth(-0.4)))  # fmt: skip
    assert row.passed, row.why


def test_a_completed_mission_passes_only_where_the_fault_could_not_matter() -> None:
    """A sustained fault the mission finished without naming is missed, but in the landing
    (the inspection was over) and for a contact-only sensor after the scan; a burst may be
    ridden through."""
    done = flight("completed", truth(-0.4))  # the fault at 4.2 s: in the "scan"
    for name in ("mocap_othex_off", "ec_stuck", "motors_stuck", "servos_noisy"):
        row = fm.judge(fm.Row(name, "scan", 1, "", 4.2), fault(name), done)
        assert not row.passed and "completed without naming the fault" in row.why
    assert fm.completion_accepted(fault("motors_stuck"), "landing")
    assert fm.completion_accepted(fault("ec_stuck"), "detach")
    assert fm.completion_accepted(fault("mocap_ee_noisy"), "landing")
    assert fm.completion_accepted(fault("servos_garbage"), "scan")  # a burst, ridden through
    assert not fm.completion_accepted(fault("ec_stuck"), "takeoff")  # lasts into the scan
    assert not fm.completion_accepted(fault("mocap_othex_noisy"), "detach")  # flight needs it
    assert not fm.completion_accepted(fault("ec_noisy"), "scan")


def test_the_catalogue_holds_every_fault_kind_on_every_device() -> None:
    names = {f.name for f in fm.catalogue()}
    for dev in ("imu", "mocap_othex", "ec", "motors", "servos"):
        for kind in fm.KINDS:
            assert f"{dev}_{kind}" in names
    # delayed and garbage act on the whole MoCap stream: the vehicle body's rows cover both
    assert {f"mocap_ee_{k}" for k in ("off", "stuck", "noisy")} <= names
    assert {"motor_stall", "rotor_lost", "servo_stall", "gcs_abort", "log_write_failure"} <= names
