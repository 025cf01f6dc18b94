"""Sensors that keep talking but lie, in lockstep SITL, in the scan (in contact): a servo whose
readings freeze while it still turns, and the end-effector's MoCap body turned to noise while
reported tracked. Each must end in a failsafe that names it, clear of the pipe, with a soft
touchdown (the fault matrix's criteria: tools/fault_matrix.py ``judge``).

Before their detectors (fault matrix, seed 20190521): the frozen servo touched down at
1.2 m/s 23 s after the fault; the noisy ee body lost the contact and the mission said "no
contact" 11 s later, the propellers 4.5 cm from the pipe.
"""

from __future__ import annotations

import numpy as np
import pytest
from mission_harness import Flight, fly
from test_failsafes import MIN_CLEARANCE_M, T_FAULT_S, assert_safe_landing, fault, phase_at

pytestmark = pytest.mark.slow

MAX_TOUCHDOWN_M_S = 1.0  # the fault matrix's
FROZEN_MOTION_RAD = 0.05  # config/stack.yaml links.arm.frozen_motion_rad
ARM_LOST_S = 0.3  # mission.failsafe.arm_lost_s
MOCAP_LOST_S = 0.3  # mission.failsafe.mocap_lost_s


def touchdown_speed(f: Flight, t_from: float) -> float:
    """The largest downward speed in the 50 ms before the first touchdown after ``t_from``."""
    tr = f.truth_after(t_from)
    t, feet, vz = tr["t_pub_s"], tr["feet_on_ground"], tr["v_W_R_z"]
    airborne = np.flatnonzero(feet == 0)
    assert airborne.size, "never airborne after the fault"
    down = np.flatnonzero((np.arange(t.size) > airborne[0]) & (feet > 0))
    assert down.size, "no touchdown"
    k = down[0]
    return float(max(0.0, -vz[(t >= t[k] - 0.05) & (t <= t[k])].min()))


def test_a_servo_read_frozen_while_it_turns_is_an_arm_fault(tmp_path):
    f = fly(tmp_path, faults=[fault("servos", kind="stuck", index=1)])
    t_frozen = f.event_time("servo 2 reading frozen")
    t = f.event_time("failsafe: arm fault")
    assert t_frozen > T_FAULT_S and ARM_LOST_S <= t - t_frozen <= ARM_LOST_S + 0.05
    # judged on the commands: by then the servo's shaft had turned by about frozen_motion_rad
    # since its reading froze (the error the controller had believed), not more
    tr = f.truth
    q = tr["q_motor_rad_2"]
    k0, k1 = np.searchsorted(tr["t_pub_s"], [T_FAULT_S, t_frozen])
    assert abs(q[k1] - q[k0]) <= FROZEN_MOTION_RAD + 0.01
    assert f.metrics["outcome"] == "aborted: arm fault", f.metrics
    assert tr["clearance_m"].min() > MIN_CLEARANCE_M
    assert touchdown_speed(f, t) <= MAX_TOUCHDOWN_M_S
    after = f.truth_after(t)
    off = np.flatnonzero(after["contact_force_n"] == 0.0)
    assert off.size and after["t_pub_s"][off[0]] - t < 5.0, "the probe never left the surface"
    later = after["t_pub_s"] > after["t_pub_s"][off[0]] + 0.5
    assert np.all(after["contact_force_n"][later] == 0.0), "the probe touched the pipe again"
    # down, motors stopped (on its feet or, the arm not folded after an arm fault, partly on
    # the arm: the fault matrix judges the touchdown, not the feet)
    w_end = np.stack([after[f"w_hz_{i}"][-1] for i in range(1, 7)])
    assert np.abs(w_end).max() < 15.0
    assert after["p_W_R_z"][-1] < tr["p_W_R_z"][0] + 0.05


@pytest.mark.extended  # a fault matrix row (mocap ee noisy): see pyproject.toml
def test_an_end_effector_body_turned_to_noise_is_end_effector_mocap_lost(tmp_path):
    # 1000 x the scenario's 0.3 mm and 2 mrad, as the fault matrix: ~0.3 m and 2 rad per pose
    noisy = dict(fault("mocap", kind="noisy", index=1), magnitude=1000.0)
    f = fly(tmp_path, faults=[noisy])
    t_judged = f.event_time("ee body inconsistent")
    assert 0.0 < t_judged - T_FAULT_S <= 0.06  # half of the 10-frame window at 100 Hz
    t = f.event_time("failsafe: end-effector mocap lost")
    assert phase_at(f, t - 0.05) == "scan"
    assert MOCAP_LOST_S <= t - T_FAULT_S <= MOCAP_LOST_S + 0.1
    assert_safe_landing(f, "end-effector mocap lost", t)
    assert touchdown_speed(f, t) <= MAX_TOUCHDOWN_M_S
