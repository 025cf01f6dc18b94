"""`tools/hil --self-test`: the daemon with every task of config/stack.yaml and the simulator
in real time over pseudo-terminals; every link at >= 95 % of its rate with no errors in the
measuring window, as judged from outside through the bus."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_hil_self_test_passes_with_the_whole_stack():
    hil = [sys.executable, str(ROOT / "tools/hil.py"), "--self-test", "--seconds", "3"]
    out = subprocess.run(hil, capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "verdict: PASS" in out.stdout
    for topic in ("imu", "motors/state", "mocap/othex", "mocap/ee", "arm/state", "ec/raw"):
        line = next(ln for ln in out.stdout.splitlines() if ln.startswith(topic + " "))
        assert line.rstrip().endswith("ok"), line
    assert "executive 1000hz" in out.stdout  # the executive's own figures are shown
