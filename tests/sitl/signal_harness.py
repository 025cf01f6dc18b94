"""Fly the short mission (``mission_harness.short_mission``) in lockstep SITL with the real
processes (``python -m firmware_sim run`` and ``flightstack run --lockstep``) and send the
daemon signals when the simulator's truth says so: in contact during the scan, a while later.

``fly_and_signal`` returns the truth (``truth.csv``, which the simulator keeps writing while
it coasts after the daemon has stopped or died), the daemon's exit code and stderr, its own
flight log (``flightstack_*.ulg``, read with pyulog: no repair, no merge) and the truth time
of each signal (the last truth row seen before it was sent: the plant cannot be more than a
few steps ahead of the daemon in lockstep).
"""

from __future__ import annotations

import csv
import json
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from mission_harness import ROOT, _merge, short_mission

from othex_ground.sitl import write_run_config

Truth = dict[str, np.ndarray]


def read_truth(path: Path) -> Truth:
    """Columns by name without the unit (``p_W_R_z[m]`` -> ``p_W_R_z``); cut last line dropped."""
    if not path.exists():
        return {}
    with path.open() as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        return {}
    head = [h.split("[")[0] for h in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:] if len(r) == len(head)])
    return {h: data[:, i] for i, h in enumerate(head)}


def in_contact_scan(t_min_s: float = 31.5) -> Callable[[Truth, float], bool]:
    """In the scan of the short mission, probe pressed: the contact phase from ~21.8 s presses
    in until ~30.8 s (0.5 N is reached at ~30.5 s, still in it), then the scan."""
    return lambda tr, _t_prev: tr["t_s"][-1] >= t_min_s and tr["contact_force_n"][-1] > 0.5


def after(dt_s: float) -> Callable[[Truth, float], bool]:
    """``dt_s`` of simulated time after the previous signal."""
    return lambda tr, t_prev: tr["t_s"][-1] >= t_prev + dt_s


@dataclass
class SignalRun:
    rc: int | None  # the daemon's exit code (negative: the signal that killed it)
    stderr: str
    truth: Truth
    t_signals: list[float]  # truth time at each signal sent
    flight_log: Path | None
    sim_stderr: str

    def truth_after(self, t_s: float) -> Truth:
        sel = self.truth["t_s"] >= t_s
        return {k: v[sel] for k, v in self.truth.items()}


def fly_and_signal(
    out: Path,
    actions: list[tuple[Callable[[Truth, float], bool], signal.Signals]],
    stack: dict | None = None,
    timeout_s: float = 240.0,
) -> SignalRun:
    out.mkdir(parents=True, exist_ok=True)
    mission = short_mission(out / "mission.yaml")
    st = yaml.safe_load((ROOT / "config/stack.yaml").read_text())
    st = _merge(st, {"mission": {"mission_file": str(mission)}})
    st = _merge(st, stack or {})
    (out / "stack_in.yaml").write_text(yaml.safe_dump(st, sort_keys=False))
    links, truth_path = out / "links", out / "truth.csv"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        mocap_port = s.getsockname()[1]
    sim_log, stack_log = out / "sim.log", out / "stack.log"
    sim = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim", "run", "--scenario", "nominal",
         "--link-dir", str(links), "--mocap-port", str(mocap_port),
         "--truth-out", str(truth_path)],
        cwd=ROOT, stderr=sim_log.open("w"),
    )  # fmt: skip
    daemon = None
    t_signals: list[float] = []
    try:
        deadline = time.monotonic() + 30
        while not (links / "ready.json").exists():
            assert sim.poll() is None and time.monotonic() < deadline, "simulator not ready"
            time.sleep(0.05)
        ready = json.loads((links / "ready.json").read_text())
        cfg = write_run_config(out / "stack_in.yaml", ready, out, mocap_port)
        daemon = subprocess.Popen(
            [sys.executable, "-m", "flightstack.cli", "run", "--lockstep", "--config", str(cfg)],
            cwd=ROOT, stderr=stack_log.open("w"),
        )  # fmt: skip
        deadline = time.monotonic() + timeout_s
        pending = list(actions)
        t_prev = 0.0
        while pending and daemon.poll() is None:
            assert time.monotonic() < deadline, "the signal conditions never came"
            time.sleep(0.2)
            tr = read_truth(truth_path)
            if not tr:
                continue
            cond, sig = pending[0]
            if cond(tr, t_prev):
                daemon.send_signal(sig)
                t_prev = float(tr["t_s"][-1])
                t_signals.append(t_prev)
                pending.pop(0)
        assert not pending, (
            "the daemon stopped before every signal was sent: " + (stack_log.read_text()[-3000:])
        )
        daemon.wait(timeout=max(5.0, deadline - time.monotonic()))
        # the simulator coasts to rest after the host left, then exits by itself
        sim.wait(timeout=90)
    finally:
        if daemon is not None and daemon.poll() is None:
            daemon.kill()
            daemon.wait()
        if sim.poll() is None:
            sim.send_signal(signal.SIGTERM)
            sim.wait(timeout=30)
    logs = sorted(out.glob("flightstack_*.ulg"))
    return SignalRun(
        rc=daemon.returncode if daemon is not None else None,
        stderr=stack_log.read_text(),
        truth=read_truth(truth_path),
        t_signals=t_signals,
        flight_log=logs[-1] if logs else None,
        sim_stderr=sim_log.read_text(),
    )
