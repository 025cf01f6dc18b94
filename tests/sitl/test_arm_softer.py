"""An arm 20 % softer than its robot file, flown in lockstep SITL: the plan pre-compensates the
elastic sag with the file's stiffness, so the probe starts the scan under-rotated; the arm
task's probe-tilt correction (control/probe_tilt.py) must turn it back to the surface normal
while the contact is kept (docs/perpendicularity.md has the figures with and without it)."""

from __future__ import annotations

import numpy as np
import pytest
from mission_harness import fly

from flightstack.analyze.logsource import open_log
from flightstack.analyze.metrics import _nearest

pytestmark = pytest.mark.slow


def test_a_softer_arm_is_flown_perpendicular_in_contact(tmp_path):
    f = fly(tmp_path, scenario={"perturbations": {"arm_stiffness_scale": [0.8, 0.8]}})
    m = f.metrics
    assert f.rc == 0 and m["outcome"] == "completed", m
    assert m["contact_ratio"] >= 0.98 and m["max_gap_mm"] <= 1.0, m
    assert m["perpendicularity_max_deg"] <= 10.0, m

    # The scan's second half, on the truth: uncorrected, this arm holds the probe ~4.5 deg off
    # the normal there (docs/perpendicularity.md), corrected well under 1.5 deg; and it is the
    # correction that holds it: motor 2 is turned away from the plan's servo-side joints
    # (motor 2 = q1 + q2 with the belt) by the sag the plan missed, motor 1 follows the plan.
    tr = f.truth
    t = tr["t_pub_s"]
    sel = (t >= f.event_time("contact -> scan")) & (t <= f.event_time("scan -> detach"))
    half = sel & (t >= 0.5 * (t[sel][0] + t[sel][-1]))
    assert np.degrees(np.median(tr["tilt_rad"][half])) <= 1.5
    ref = open_log(f.run_dir / "log.ulg").topic("ref")
    q_ref = np.asarray(ref["q_arm"])[_nearest(np.asarray(ref["t_pub_s"]), t[half])]
    c1 = np.degrees(np.median(tr["q_motor_rad_1"][half] - q_ref[:, 0]))
    c2 = np.degrees(np.median(tr["q_motor_rad_2"][half] - q_ref[:, 0] - q_ref[:, 1]))
    assert abs(c2) >= 2.0 and abs(c1) <= 0.5, (c1, c2)
