"""MAVProxy, a real ground station, run headless against the real daemon, detects the vehicle
and fetches its parameters. Skipped when MAVProxy is not installed (pip extra: mavproxy)."""

from __future__ import annotations

import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
_spec = importlib.util.spec_from_file_location(
    "daemon_harness", ROOT / "tests/flightlog/daemon_harness.py"
)
harness = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(harness)


def free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy not installed (pip install MAVProxy)")
def test_mavproxy_detects_the_vehicle_and_reads_its_parameters(tmp_path):
    gcs_port = free_port(socket.SOCK_DGRAM)
    cfg = harness.write_stack(
        tmp_path / "stack.yaml",
        free_port(),
        tmp_path / "logs",
        gcs_link={"remote_port": gcs_port},
    )
    work = tmp_path / "mavproxy"  # it writes mav.tlog into its working folder
    work.mkdir()
    out = work / "out.txt"
    mp = subprocess.Popen(
        [
            sys.executable,
            str(MAVPROXY),
            f"--master=udpin:127.0.0.1:{gcs_port}",
            "--non-interactive",
        ],
        cwd=work,
        stdout=out.open("w"),
        stderr=subprocess.STDOUT,
        env={**os.environ, "HOME": str(work)},
    )
    daemon = subprocess.Popen(
        [sys.executable, str(harness.HARNESS), "run", "--config", str(cfg)], cwd=ROOT
    )
    text = ""
    try:
        end = time.monotonic() + 40
        while time.monotonic() < end and "Detected vehicle 1:1" not in text:
            time.sleep(0.2)
            text = out.read_text(errors="replace")
    finally:
        daemon.send_signal(signal.SIGTERM)
        mp.terminate()
        daemon.wait(15)
        try:
            mp.wait(10)
        except subprocess.TimeoutExpired:
            mp.kill()
    assert "Detected vehicle 1:1" in text, text
    assert (work / "mav.tlog").exists()
    assert daemon.returncode == 0
