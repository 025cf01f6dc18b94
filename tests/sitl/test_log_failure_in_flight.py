"""The flight log fails in flight (lockstep SITL): the ground station is told, and the vehicle
lands per ``mission.failsafe.log_failure: land`` with the outcome naming it.

The failure is injected in the daemon's writer (``logging.fail_after_bytes``: ENOSPC once the
file would pass that size, the kernel's behaviour on a full disk, checked against a real
``/dev/full`` and a real RLIMIT_FSIZE in ``tests/flightlog/test_log_failure.py``). The log is
~0.35 MB per simulated second in this mission: 11.5 MB is reached in the scan, in contact.
What happened after the failure is not in the flight log (that is the point): the ground
station's STATUSTEXTs (a real pymavlink client) and the simulator's truth say it.
"""

from __future__ import annotations

import socket
import threading

import numpy as np
import pytest
from mission_harness import fly
from pymavlink import mavutil

pytestmark = pytest.mark.slow

FAIL_AFTER_B = 11_500_000
SPEED_MIN_HZ = 15.0  # config/robot/othex.yaml: a running motor's idle
MIN_CLEARANCE_M = 0.05


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class GroundStation:
    """A pymavlink client on the vehicle's remote port: STATUSTEXTs (chunks joined by id)
    with the vehicle's clock (the last time_boot_ms seen, s)."""

    def __init__(self, port: int):
        self.texts: list[tuple[float, str]] = []
        self._chunks: dict[int, list[str]] = {}
        self._t_s = 0.0
        self._stop = threading.Event()
        self._conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            m = self._conn.recv_match(
                type=["STATUSTEXT", "LOCAL_POSITION_NED"], blocking=True, timeout=0.2
            )
            if m is None:
                continue
            if m.get_type() == "LOCAL_POSITION_NED":
                self._t_s = m.time_boot_ms * 1e-3
                continue
            parts = self._chunks.setdefault(m.id, [])
            parts.append(m.text)
            if len(m.text) < 50 or m.id == 0:  # the last chunk of this text
                self.texts.append((self._t_s, "".join(self._chunks.pop(m.id))))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._conn.close()

    def first(self, prefix: str) -> float:
        for t, x in self.texts:
            if x.startswith(prefix):
                return t
        raise AssertionError(f"no STATUSTEXT {prefix!r}: {[x for _, x in self.texts][-30:]}")


def test_a_log_write_failure_in_contact_warns_the_ground_station_and_lands(tmp_path):
    port = _free_udp_port()
    gcs = GroundStation(port)
    try:
        f = fly(
            tmp_path,
            stack={
                "logging": {"fail_after_bytes": FAIL_AFTER_B},
                "gcs": {"link": {"remote_port": port}},
            },
        )
    finally:
        gcs.close()
    # the warning, the failsafe and the outcome reached the ground station, in that order
    t_fail = gcs.first("logger: flight log write failed: No space left")
    t_fs = gcs.first("mission: failsafe: log write failed")
    t_end = gcs.first("mission: mission aborted: log write failed")
    assert 20.0 < t_fail <= t_fs < t_end, gcs.texts  # in flight, from the contact on
    assert t_fs - t_fail < 0.2  # the mission acts at once (the error is final)
    # the log is the file up to its last whole flush: readable, and it ends before the failure
    assert f.truth["t_pub_s"][-1] > t_end  # (the truth comes from the simulator)
    log_end = float(f.mission["t_pub_s"][-1])
    # what is lost is the last flush period (logging.flush_period_s, 0.5 s) of *wall* time:
    # in simulated seconds that is the period times the run's real-time factor (1.6 s was
    # lost at a loaded hour, 1.5 s was the bound): x 1.5 for the factor's swing in the run
    lost_max_s = 0.5 * f.metrics["rtf"] * 1.5
    assert t_fail - lost_max_s < log_end <= t_fail, (t_fail - log_end, f.metrics["rtf"])
    # in contact when it failed; then the probe off the surface, never back, and a landing
    tr = f.truth
    k = np.searchsorted(tr["t_pub_s"], t_fail)
    assert tr["contact_force_n"][k] > 0.5, "not in contact at the failure"
    after = f.truth_after(t_fs)
    off = np.flatnonzero(after["contact_force_n"] == 0.0)
    assert off.size and after["t_pub_s"][off[0]] - t_fs < 5.0
    later = after["t_pub_s"] > after["t_pub_s"][off[0]] + 0.5
    assert np.all(after["contact_force_n"][later] == 0.0), "the probe touched the pipe again"
    assert tr["clearance_m"].min() > MIN_CLEARANCE_M
    assert np.min(after["v_W_R_z"]) > -0.6  # under control, not a fall
    assert after["feet_on_ground"][-1] >= 3 and after["p_W_R_z"][-1] < tr["p_W_R_z"][0] + 0.05
    assert np.abs(np.stack([after[f"w_hz_{i}"][-1] for i in range(1, 7)])).max() < SPEED_MIN_HZ
