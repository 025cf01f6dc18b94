"""SIGTERM to a flying daemon lands the vehicle before it stops (lockstep SITL, plant truth)."""

from __future__ import annotations

import csv
import json
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flightstack.sitl import write_run_config

ROOT = Path(__file__).resolve().parents[2]


def truth_rows(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as f:
        rows = list(csv.reader(f))
    if not rows:
        return [], np.zeros((0, 0))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:] if len(r) == len(rows[0])])


@pytest.mark.slow
def test_sigterm_in_the_air_lands_then_stops(tmp_path):
    links = tmp_path / "links"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        mocap_port = s.getsockname()[1]
    truth = tmp_path / "truth.csv"
    sim = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim", "run", "--scenario", "nominal",
         "--link-dir", str(links), "--mocap-port", str(mocap_port), "--truth-out", str(truth)],
        cwd=ROOT, stderr=(tmp_path / "sim.log").open("w"),
    )  # fmt: skip
    daemon = None
    try:
        deadline = time.monotonic() + 30
        while not (links / "ready.json").exists():
            assert sim.poll() is None and time.monotonic() < deadline, "simulator not ready"
            time.sleep(0.05)
        ready = json.loads((links / "ready.json").read_text())
        cfg = write_run_config(ROOT / "config/stack.yaml", ready, tmp_path, mocap_port)
        daemon = subprocess.Popen(
            [sys.executable, "-m", "flightstack.cli", "run", "--lockstep", "--config", str(cfg)],
            cwd=ROOT, stderr=(tmp_path / "stack.log").open("w"),
        )  # fmt: skip
        # wait until it hovers (1 m above the ground pose), then ask it to stop
        deadline = time.monotonic() + 120
        z0 = None
        while True:
            assert daemon.poll() is None, (tmp_path / "stack.log").read_text()[-2000:]
            assert time.monotonic() < deadline, "never reached the hover"
            time.sleep(0.5)
            if not truth.exists():
                continue
            head, t = truth_rows(truth)
            if len(t) < 2:
                continue
            z = t[:, head.index("p_W_R_z[m]")]
            z0 = z[0] if z0 is None else z0
            if z[-1] > z0 + 0.9:
                break
        t_signal = t[-1, 0]
        daemon.send_signal(signal.SIGTERM)
        assert daemon.wait(timeout=120) == 0
    finally:
        if daemon is not None and daemon.poll() is None:
            daemon.kill()
        sim.send_signal(signal.SIGTERM)
        sim.wait(timeout=30)
    head, t = truth_rows(truth)
    after = t[t[:, 0] >= t_signal]
    z = after[:, head.index("p_W_R_z[m]")]
    vz = after[:, head.index("v_W_R_z[m/s]")]
    w = np.abs(after[:, [head.index(f"w_hz_{i}[rev/s]") for i in range(1, 7)]])
    # it came down under control, not by a fall (a 1 m fall hits the ground at 4.4 m/s) ...
    assert z[-1] == pytest.approx(z0, abs=0.03)
    assert np.min(vz) > -0.6
    # ... the daemon said why it kept flying, and it stopped the motors once down: at the end
    # the feet are on the ground and the propellers are spinning down from hover speed
    log = (tmp_path / "stack.log").read_text()
    # (with the mission flying, the stop is the mission's abort: retreat from the pipe, land)
    assert re.search(
        r"stop requested in (takeoff|hover): landing first"
        r"|stop requested in (takeoff|transfer|approach): mission abort",
        log,
    ), log
    assert after[-1, head.index("feet_on_ground[count]")] >= 3
    assert np.max(w[-1]) < 0.7 * np.min(w[0])
