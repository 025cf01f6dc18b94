"""The inspection mission end to end in lockstep SITL (two passes over the weld, nominal
scenario): every phase in order, contact and perpendicularity kept on the truth, the weld found
where the simulator put it, the metrics of ``metrics.json`` consistent with the log."""

from __future__ import annotations

import numpy as np
import pytest
from mission_harness import fly

pytestmark = pytest.mark.slow

PHASES = [  # (waiting lasts no cycle: the mission starts by itself in SITL)
    "preflight", "takeoff", "transfer", "approach", "contact", "scan", "detach",
    "departure", "landing", "completed",
]  # fmt: skip


def test_two_pass_inspection_completes_and_finds_the_weld(tmp_path):
    f = fly(tmp_path, passes=2)
    m = f.metrics
    assert f.rc == 0 and m["outcome"] == "completed", m
    phases = [str(p) for p in f.mission["phase"]]
    order = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert order == PHASES
    # the paper's requirements over the scan (truth)
    assert m["contact_ratio"] >= 0.995
    assert m["max_gap_mm"] <= 1.0
    assert m["perpendicularity_max_deg"] <= 10.0 and m["perpendicularity_p95_deg"] <= 5.0
    # both passes cross the weld; the line is where the simulator's weld plane is
    assert m["weld_passes_expected"] == 2 and m["weld_passes_detected"] == 2
    assert m["weld_rms_error_mm"] <= 3.0
    # the metrics are the log's: recompute the contact ratio from the truth and the phases
    t = f.truth["t_pub_s"]
    k = np.searchsorted(f.mission["t_pub_s"], t, side="right") - 1
    scan = f.mission["phase"][np.clip(k, 0, None)] == "scan"
    assert scan.sum() * 0.01 == pytest.approx(m["scan_time_s"], abs=0.05)
    assert np.mean(f.truth["gap_m"][scan] <= 1e-3) == pytest.approx(m["contact_ratio"])
    # landed where it took off from, motors stopped
    assert f.truth["feet_on_ground"][-1] >= 3
    assert abs(f.truth["p_W_R_z"][-1] - f.truth["p_W_R_z"][0]) < 0.05
