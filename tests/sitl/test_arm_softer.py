"""An arm 20 % softer than its robot file, flown in lockstep SITL: the plan pre-compensates the
elastic sag with the file's stiffness, so the probe starts the scan under-rotated; the arm
task's probe-tilt correction (control/probe_tilt.py) must turn it back to the surface normal
while the contact is kept (docs/perpendicularity.md has the figures with and without it)."""

from __future__ import annotations

import numpy as np
import pytest
from mission_harness import fly

from othex_ground.analyze.logsource import open_log
from othex_ground.analyze.metrics import _nearest

pytestmark = pytest.mark.slow


def test_a_softer_arm_is_flown_perpendicular_in_contact(tmp_path):
    f = fly(tmp_path, scenario={"perturbations": {"arm_stiffness_scale": [0.8, 0.8]}})
    m = f.metrics
    assert f.rc == 0 and m["outcome"] == "completed", m
    assert m["contact_ratio"] >= 0.98 and m["max_gap_mm"] <= 1.0, m
    assert m["perpendicularity_max_deg"] <= 10.0, m

    # On the truth: uncorrected, this arm holds the probe ~4.4 deg off the normal on this side
    # of the pipe all pass long (docs/perpendicularity.md); the correction turns it back at its
    # rate limit, so the scan's last 2 s are within 2 deg and at most half its first second's.
    # It is the correction that does it: motor 2 is turned away from the plan's servo-side
    # joints (motor 2 = q1 + q2 with the belt) by the sag the plan missed, motor 1 is not.
    tr = f.truth
    t = tr["t_pub_s"]
    t0, t1 = f.event_time("contact -> scan"), f.event_time("scan -> detach")
    first = (t >= t0) & (t <= t0 + 1.0)
    last = (t >= t1 - 2.0) & (t <= t1)
    tilt_first = np.degrees(np.median(tr["tilt_rad"][first]))
    tilt_last = np.degrees(np.median(tr["tilt_rad"][last]))
    assert tilt_last <= 2.0 and tilt_last <= 0.5 * tilt_first, (tilt_first, tilt_last)
    ref = open_log(f.run_dir / "log.ulg").topic("ref")
    q_ref = np.asarray(ref["q_arm"])[_nearest(np.asarray(ref["t_pub_s"]), t[last])]
    c1 = np.degrees(np.median(tr["q_motor_rad_1"][last] - q_ref[:, 0]))
    c2 = np.degrees(np.median(tr["q_motor_rad_2"][last] - q_ref[:, 0] - q_ref[:, 1]))
    assert c2 >= 2.0 and abs(c1) <= 0.5, (c1, c2)
