#!/usr/bin/env python3
"""Whole-mission lockstep speed: the real daemon (``flightstack run --lockstep``, every task of
``config/stack.yaml``) against the real simulator, as ``flightstack sitl`` flies it (motor
start, take-off, hover, landing).

Figures, per run: the simulator's real-time factor and CPU per step (its own summary line),
the daemon's CPU per simulated second (``wait4`` rusage of the daemon, and the steady part:
from its "running" line to its exit, so that imports and start-up are left out), and in the
same run, as the baseline, the simulator against the smallest possible host
(``sim_lockstep.run_sim``: raw tk3 reads, one ``w`` per ``I``): the ratio says how much of the
simulator's speed the stack leaves. The machine is shared: ``--repeats`` runs, best reported.

Targets (issue 10): real-time factor >= 3, daemon CPU <= 0.35 s per simulated second.

Usage: python tools/bench/sitl_rtf.py [--duration S] [--repeats R] [--scenario NAME]
       [--keep DIR]   (keep the run folders: logs, ULog, truth)
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))

from _common import report
from sim_lockstep import run_sim

from othex_ground.sitl import write_run_config

TARGET_RTF = 3.0
TARGET_CPU_S_PER_SIM_S = 0.35
_SUMMARY = re.compile(r"real-time factor ([\d.]+), cpu (\d+) us/step")


def _proc_cpu_s(pid: int) -> float | None:
    """utime + stime of a live process (s), from /proc."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_sitl(scenario: str, duration_s: float, out: Path, delay_ticks: int = 1) -> dict:
    """One daemon SITL run (``--actuation-delay-ticks delay_ticks``); the figures of it."""
    out.mkdir(parents=True, exist_ok=True)
    link_dir = Path(tempfile.mkdtemp(prefix="othex-bench-"))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        mocap_port = s.getsockname()[1]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    sim_log = (out / "firmware_sim.log").open("w")
    stack_log_path = out / "flightstack.log"
    sim = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim", "run", "--scenario", scenario,
         "--link-dir", str(link_dir), "--mocap-port", str(mocap_port),
         "--duration", str(duration_s), "--truth-out", str(out / "truth.csv"),
         "--actuation-delay-ticks", str(delay_ticks)],
        cwd=ROOT, env=env, stderr=sim_log,
    )  # fmt: skip
    stack = None
    try:
        ready_file = link_dir / "ready.json"
        deadline = time.monotonic() + 30.0
        while not ready_file.exists():
            if sim.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"simulator not ready: {(out / 'firmware_sim.log').read_text()}")
            time.sleep(0.02)
        ready = json.loads(ready_file.read_text())
        cfg = write_run_config(ROOT / "config" / "stack.yaml", ready, out, mocap_port)
        with stack_log_path.open("w") as stack_log:
            stack = subprocess.Popen(
                [sys.executable, "-m", "flightstack.cli", "run", "--config", str(cfg),
                 "--lockstep"],
                cwd=ROOT, env=env, stderr=stack_log,
            )  # fmt: skip
            cpu_at_run = None
            t_end = time.monotonic() + duration_s * 20 + 60
            while True:  # reaped here (not by Popen) for its rusage
                pid, status, ru = os.wait4(stack.pid, os.WNOHANG)
                if pid:
                    break
                if time.monotonic() > t_end:
                    stack.kill()
                if cpu_at_run is None and "running" in stack_log_path.read_text():
                    cpu_at_run = _proc_cpu_s(stack.pid)
                time.sleep(0.02)
            stack.returncode = os.waitstatus_to_exitcode(status)
        sim_rc = sim.wait(30)
    finally:
        for p in (stack, sim):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        sim_log.close()
        for p in link_dir.iterdir() if link_dir.exists() else ():
            p.unlink(missing_ok=True)
        if link_dir.exists():
            os.rmdir(link_dir)
    summary = (out / "firmware_sim.log").read_text()
    m = _SUMMARY.search(summary)
    if m is None or sim_rc != 0 or stack.returncode != 0:
        raise RuntimeError(f"run failed (sim {sim_rc}, stack {stack.returncode}):\n{summary}")
    cpu_total = ru.ru_utime + ru.ru_stime
    steady = cpu_total - cpu_at_run if cpu_at_run is not None else float("nan")
    return {
        "rtf": float(m.group(1)),
        "sim_cpu_us_per_step": float(m.group(2)),
        "stack_cpu_s_per_sim_s": steady / duration_s,
        "stack_cpu_total_s": cpu_total,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--scenario", default="nominal")
    p.add_argument("--baseline-steps", type=int, default=5000)
    p.add_argument("--no-serial", action="store_true", help="skip the serial-lockstep runs")
    p.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    a = p.parse_args()
    runs, serial, bases = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        root = a.keep or Path(tmp)
        for i in range(a.repeats):  # interleaved: each kind sees the same load
            bases.append(run_sim(a.scenario, a.baseline_steps, 0)[0] / 1000.0)
            runs.append(run_sitl(a.scenario, a.duration, root / f"run{i}"))
            if not a.no_serial:
                serial.append(run_sitl(a.scenario, a.duration, root / f"serial{i}", 0))
    best = max(runs, key=lambda r: r["rtf"])
    cpu = min(r["stack_cpu_s_per_sim_s"] for r in runs)
    base = max(bases)
    rows = [
        ("real-time factor (pipelined lockstep, the default)", best["rtf"], "x"),
        ("simulator CPU per step", best["sim_cpu_us_per_step"], "us"),
        ("daemon CPU per simulated second (steady)", cpu, "s"),
        ("simulator alone, minimal host: real-time factor", base, "x"),
        ("SITL / simulator alone", best["rtf"] / base, "-"),
    ]
    result = {
        "bench": "sitl_rtf",
        "scenario": a.scenario,
        "duration_s": a.duration,
        "rtf": best["rtf"],
        "sim_cpu_us_per_step": best["sim_cpu_us_per_step"],
        "stack_cpu_s_per_sim_s": round(cpu, 4),
        "baseline_sim_alone_rtf": round(base, 2),
        "ratio_to_sim_alone": round(best["rtf"] / base, 3),
        "all_rtf": [r["rtf"] for r in runs],
        "all_stack_cpu_s_per_sim_s": [round(r["stack_cpu_s_per_sim_s"], 4) for r in runs],
        "target_rtf": TARGET_RTF,
        "target_stack_cpu_s_per_sim_s": TARGET_CPU_S_PER_SIM_S,
        "meets_target": best["rtf"] >= TARGET_RTF and cpu <= TARGET_CPU_S_PER_SIM_S,
    }
    if serial:
        sbest = max(r["rtf"] for r in serial)
        rows += [
            ("real-time factor, serial lockstep (--actuation-delay-ticks 0)", sbest, "x"),
            ("pipelined / serial", best["rtf"] / sbest, "-"),
        ]
        result.update(serial_rtf=sbest, ratio_to_serial=round(best["rtf"] / sbest, 3),
                      all_serial_rtf=[r["rtf"] for r in serial])  # fmt: skip
    report(
        f"lockstep SITL, daemon + simulator ({a.scenario}, {a.duration:g} s simulated, "
        f"best of {a.repeats})",
        rows,
        result,
    )


if __name__ == "__main__":
    main()
