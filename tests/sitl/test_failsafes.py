"""Each failsafe in lockstep SITL: the fault is injected by the simulator during the scan, in
contact; the vehicle must reach the defined safe behaviour (the probe off the surface, a hold,
the landing, the motors stopped) without striking the pipe, and the run says why it aborted.

What "without striking the pipe" means here, from the simulator's truth: the propeller discs
stay clear of the pipe (``clearance_m``), and once the probe has left the surface it does not
touch it again (``contact_force_n``).
"""

from __future__ import annotations

import importlib.util
import socket
import sys
import threading
import time

import numpy as np
import pytest
from mission_harness import ROOT, Flight, fly
from pymavlink import mavutil

# the fault matrix's own judge of the touchdown (tools/fault_matrix.py)
_spec = importlib.util.spec_from_file_location("fault_matrix", ROOT / "tools" / "fault_matrix.py")
_fault_matrix = sys.modules.setdefault("fault_matrix", importlib.util.module_from_spec(_spec))
if not hasattr(_fault_matrix, "touchdown_speed"):  # (dataclasses look their module up)
    _spec.loader.exec_module(_fault_matrix)
touchdown_speed = _fault_matrix.touchdown_speed
MAX_TOUCHDOWN_M_S = _fault_matrix.MAX_TOUCHDOWN_M_S

pytestmark = pytest.mark.slow

SPEED_MIN_HZ = 15.0  # config/robot/othex.yaml motors.speed_min_hz: a running motor's idle
T_FAULT_S = 31.0  # in the scan of the short mission (contact from ~21.8 s, scan from ~30.8 s)
MIN_CLEARANCE_M = 0.05  # the plan keeps >= 0.05 m (mission tolerances.min_clearance_m)


def fault(device: str, kind: str = "off", index: int = 0, duration_s: float = 1000.0) -> dict:
    return dict(
        device=device, kind=kind, index=index, start_s=T_FAULT_S, duration_s=duration_s,
        magnitude=0.0,
    )  # fmt: skip


def phase_at(f: Flight, t_s: float) -> str:
    k = np.searchsorted(f.mission["t_pub_s"], t_s, side="right") - 1
    return str(f.mission["phase"][k])


def assert_down_clear_and_soft(f: Flight, t_failsafe: float) -> None:
    """The propellers never near the pipe, the touchdown after the failsafe soft."""
    tr = f.truth
    assert tr["clearance_m"].min() > MIN_CLEARANCE_M, "a propeller came close to the pipe"
    v_down = touchdown_speed(tr, t_failsafe)
    assert v_down is not None and v_down <= MAX_TOUCHDOWN_M_S, f"touchdown at {v_down} m/s"


def assert_safe_landing(f: Flight, reason: str, t_failsafe: float) -> None:
    assert f.metrics["outcome"] == f"aborted: {reason}", f.metrics
    tr = f.truth
    assert_down_clear_and_soft(f, t_failsafe)
    after = f.truth_after(t_failsafe)
    # the probe leaves the surface within a few seconds and never touches it again
    off = np.flatnonzero(after["contact_force_n"] == 0.0)
    assert off.size, "the probe never left the surface"
    t_off = after["t_pub_s"][off[0]]
    assert t_off - t_failsafe < 5.0
    later = after["t_pub_s"] > t_off + 0.5
    assert np.all(after["contact_force_n"][later] == 0.0), "the probe touched the pipe again"
    # on the ground, on its feet, motors stopped (coasting below any running speed: the run
    # ends once the board reports every motor stopped)
    assert after["feet_on_ground"][-1] >= 3
    w_end = np.stack([after[f"w_hz_{i}"][-1] for i in range(1, 7)])
    assert np.abs(w_end).max() < SPEED_MIN_HZ
    assert after["p_W_R_z"][-1] < tr["p_W_R_z"][0] + 0.05


def test_mocap_lost_in_contact_retreats_holds_and_lands(tmp_path):
    f = fly(tmp_path, faults=[fault("mocap", index=0), fault("mocap", index=1)])
    t = f.event_time("failsafe: mocap lost")
    assert phase_at(f, t - 0.05) == "scan"
    # raised after the configured 0.3 s of silence, not before, not much later
    assert 0.3 <= t - T_FAULT_S <= 0.45
    assert_safe_landing(f, "mocap lost", t)


@pytest.mark.extended  # fault matrix rows: see pyproject.toml
def test_a_frozen_mocap_pose_is_mocap_lost(tmp_path):
    # The vehicle's body keeps coming, reported tracked, with its pose frozen: the link
    # publishes it untracked after links.mocap.stuck_frames (5) identical frames, then the
    # usual 0.3 s. (Believed, it held the vehicle on a frozen estimate while it drifted into
    # the pipe: the estimator noticed 4 s later.)
    f = fly(tmp_path, faults=[fault("mocap", kind="stuck", index=0)])
    t = f.event_time("failsafe: mocap lost")
    assert phase_at(f, t - 0.05) == "scan"
    assert 0.3 <= t - T_FAULT_S <= 0.45
    assert_safe_landing(f, "mocap lost", t)


@pytest.mark.extended  # fault matrix rows: see pyproject.toml
def test_ec_instrument_lost_aborts_and_lands(tmp_path):
    f = fly(tmp_path, faults=[fault("ec")])
    t = f.event_time("failsafe: EC instrument lost")
    assert phase_at(f, t - 0.05) == "scan"
    assert 0.3 <= t - T_FAULT_S <= 0.45
    assert_safe_landing(f, "EC instrument lost", t)


@pytest.mark.extended  # fault matrix rows: see pyproject.toml
def test_a_stuck_ec_instrument_is_lost(tmp_path):
    # The instrument repeats its last value (fresh sequence numbers): the link drops a run of
    # links.ec.frozen_samples (20, 0.1 s) identical samples as frozen, then the usual 0.3 s.
    # (Before, the mission completed on the rest of the scan's data, all one value.)
    f = fly(tmp_path, faults=[fault("ec", kind="stuck")])
    t = f.event_time("failsafe: EC instrument lost")
    assert phase_at(f, t - 0.05) == "scan"
    assert 0.4 <= t - T_FAULT_S <= 0.55
    assert_safe_landing(f, "EC instrument lost", t)


@pytest.mark.extended  # fault matrix rows: see pyproject.toml
def test_a_stalled_motor_in_contact_goes_down_at_once_and_clear(tmp_path):
    # Five rotors cannot hold the static wrench: the retreat's descend variant, no hold (held
    # for 2 s, the swinging position loop landed the vehicle at 2.4 m/s here, and on the pipe
    # from the approach in the fault matrix).
    f = fly(tmp_path, faults=[fault("motors", kind="stall")])
    t = f.event_time("failsafe: motor lost")
    assert phase_at(f, t - 0.05) == "scan" and t - T_FAULT_S <= 0.2
    assert f.metrics["outcome"] == "aborted: motor lost", f.metrics
    assert_down_clear_and_soft(f, t)
    assert f.truth_after(t)["p_W_R_z"][-1] < f.truth["p_W_R_z"][0] + 0.05


@pytest.mark.extended  # fault matrix rows: see pyproject.toml
def test_arm_fault_aborts_and_lands(tmp_path):
    f = fly(tmp_path, faults=[fault("servos", index=1)])
    t = f.event_time("failsafe: arm fault")
    assert phase_at(f, t - 0.05) == "scan"
    assert 0.3 <= t - T_FAULT_S <= 0.45
    assert_safe_landing(f, "arm fault", t)


@pytest.mark.extended  # fault matrix rows: see pyproject.toml
def test_estimator_unhealthy_aborts_and_lands(tmp_path):
    # The vehicle's MoCap body turns to noise (1000x its 0.3 mm: ~0.3 m per axis) while it
    # keeps reporting it as tracked: the poses are gated out and, since they do not move as
    # one body, never re-initialise the filter (estimation.mocap.reinit_consistency_m); the
    # noise adaptation lets a few in with the covariance they deserve. (A 1 s
    # frozen IMU is not enough: the filter re-initialises and is healthy again within 30 ms,
    # under the 0.1 s the failsafe waits, and the scan goes on.)
    bad_pose = dict(fault("mocap", kind="noisy", index=0), magnitude=1000.0)
    f = fly(tmp_path, faults=[bad_pose])
    t = f.event_time("failsafe: estimator unhealthy")
    assert phase_at(f, t - 0.05) == "scan"
    assert t - T_FAULT_S <= 1.5
    assert_safe_landing(f, "estimator unhealthy", t)


def test_a_stuck_imu_in_contact_lands_on_the_mocap(tmp_path):
    # The UKF is driven by the IMU: the estimator judges it (estimation/imu_fault.py: frozen
    # values, 20 samples) and the state comes from the IMU-free estimate for the retreat and
    # the landing. (The IMU off, noisy and delayed, in every phase: tools/fault_matrix.)
    f = fly(tmp_path, faults=[fault("imu", kind="stuck")])
    t = f.event_time("failsafe: imu fault")
    assert phase_at(f, t - 0.01) == "scan"
    assert t - T_FAULT_S <= 0.1
    assert_safe_landing(f, "imu fault", t)


@pytest.mark.extended  # fault matrix rows: see pyproject.toml
def test_tk3_link_lost_aborts_and_lands(tmp_path):
    # 0.2 s without IMU frames: the board keeps its last command (its own timeout is 0.5 s);
    # the stack sees the hole in the board's sequence numbers when the link comes back.
    f = fly(tmp_path, faults=[fault("imu", duration_s=0.2)])
    t = f.event_time("failsafe: tk3 link lost")
    assert phase_at(f, t - 0.05) == "scan"
    assert_safe_landing(f, "tk3 link lost", t)


def test_contact_lost_reapproaches_once_then_aborts(tmp_path):
    # The true pipe is 8 mm farther than surveyed and its axis turned by -0.1 rad, away from
    # the robot along the pass (+x_P): 1 cm further along the pass the surface has receded
    # beyond the planned 1 cm push. (Turned the other way, towards the robot, the compliant
    # holder and the dead-zone integral keep the contact: the pass ends in contact.)
    true_pipe = {"center_W_m": [1.808, 0.0, 1.2], "axis_yaw_rad": 1.4708}
    f = fly(tmp_path, scenario={"pipe": true_pipe}, survey_error=True)
    t_re = f.event_time("re-approach 1/1")
    assert phase_at(f, t_re - 0.05) == "scan"
    reason = f.metrics["outcome"].removeprefix("aborted: ")
    assert reason in ("contact lost", "no contact"), f.metrics
    assert_safe_landing(f, reason, f.event_time(f"failsafe: {reason}"))


def test_a_draining_battery_lands(tmp_path):
    # The simulated 5 Ah 4S pack starts with 4.38 Ah used: 14.30 V at rest, above the shipped
    # threshold (mission.failsafe.battery_low_v, 14.0 V), so preflight passes; under the
    # flight's load and as it drains it crosses the threshold in the air, and after its 2 s of
    # persistence the failsafe lands the vehicle.
    f = fly(tmp_path, scenario={"battery": {"charge_used_ah": 4.38}})
    t = f.event_time("failsafe: battery low")
    assert phase_at(f, t - 0.05) == "scan"  # in contact, 7 s into the scan (38.1 s)
    assert_safe_landing(f, "battery low", t)
    assert np.min(f.truth_after(t)["v_W_R_z"]) > -0.6  # came down under control


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.extended  # fault matrix rows: see pyproject.toml
def test_ground_station_abort_in_contact(tmp_path):
    """A pymavlink ground station sends the abort (MAV_CMD_NAV_RETURN_TO_LAUNCH) in the scan."""
    port = _free_udp_port()
    acks: list[int] = []
    stop = threading.Event()

    def ground_station() -> None:
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        try:
            while not stop.is_set():
                m = gcs.recv_match(type=["HEARTBEAT", "LOCAL_POSITION_NED", "COMMAND_ACK"],
                                   blocking=True, timeout=0.5)  # fmt: skip
                if m is None:
                    continue
                if m.get_type() == "COMMAND_ACK":
                    acks.append(m.result)
                    return
                # the vehicle's clock (time_boot_ms) is the simulated time
                if m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms >= T_FAULT_S * 1e3:
                    gcs.mav.command_long_send(
                        1, 1, mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0
                    )
                    time.sleep(0.2)
        finally:
            gcs.close()

    th = threading.Thread(target=ground_station, daemon=True)
    th.start()
    try:
        f = fly(tmp_path, stack={"gcs": {"link": {"remote_port": port}}})
    finally:
        stop.set()
        th.join(timeout=5)
    assert acks == [mavutil.mavlink.MAV_RESULT_ACCEPTED]
    t = f.event_time("failsafe: operator abort")
    assert phase_at(f, t - 0.05) == "scan"
    assert_safe_landing(f, "operator abort", t)
