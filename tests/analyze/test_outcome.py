"""The run's outcome from the log: the abort reason in full, not the status's 24 characters."""

from __future__ import annotations

import numpy as np

from flightstack.flightlog.reader import ColumnLog
from othex_ground.analyze.metrics import outcome


class _Log(ColumnLog):
    def __init__(self, phases, failsafes, events=None):
        self.name = "test"
        self._topics = {"mission": {"phase": np.array(phases), "failsafe": np.array(failsafes)}}
        if events is not None:
            self._topics["events"] = {"text": np.array(events)}


def test_a_truncated_abort_reason_is_completed_from_the_mission_event():
    log = _Log(
        ["scan", "aborted"],
        ["", "flight failed: only 0 mo"],
        ["mission: scan", "mission aborted: flight failed: only 0 motors spinning"],
    )
    assert outcome(log) == "aborted: flight failed: only 0 motors spinning"


def test_the_status_reason_stands_when_no_event_continues_it():
    log = _Log(["aborted"], ["tk3 link lost"], ["mission aborted: operator abort"])
    assert outcome(log) == "aborted: tk3 link lost"
    assert outcome(_Log(["aborted"], ["battery low"])) == "aborted: battery low"


def test_completed_and_incomplete_runs():
    assert outcome(_Log(["scan", "completed"], ["", ""])) == "completed"
    assert outcome(_Log(["scan"], ["mocap lost"])) == "incomplete: scan (mocap lost)"
