#!/usr/bin/env python3
"""Links benchmark: CPU per tick of the tk3 link (parse + send), per cycle of the arm driver,
and the lockstep real-time factor of plant + emulators + drivers alone (the simulator process
and the daemon's link tasks, nothing else), against the bare plant stepped in this process in
the same run.

Usage: python tools/bench/links.py [--seconds S]
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import report

from flightstack.app import build_daemon
from flightstack.config.stack import load_stack

LINK_TASKS = ("fc_rx", "mocap_link", "ec_link", "fc_ack", "arm_link", "fc_tx")


def port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bare_plant_rtf(steps: int) -> float:
    """The plant alone, in a child process (this one must not import the simulator's code
    into the stack's process: the benchmark keeps the stack's side honest)."""
    code = (
        "import time; from firmware_sim.plant import Plant\n"
        f"p = Plant.from_files('{ROOT}/config/robot/othex.yaml', "
        f"'{ROOT}/config/scenarios/nominal.yaml')\n"
        f"t = time.perf_counter(); p.run({steps}); dt = time.perf_counter() - t\n"
        f"print({steps} * p.dt_s / dt)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def lockstep(seconds: float) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="othex-bench-links-"))
    mocap_port = port(socket.SOCK_DGRAM)
    sim = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim", "run", "--scenario", "nominal",
         "--link-dir", str(tmp), "--mocap-port", str(mocap_port)],
        cwd=ROOT, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    while not (tmp / "ready.json").exists():
        if sim.poll() is not None:
            raise SystemExit(f"simulator failed: {sim.stderr.read()}")
        time.sleep(0.05)
    ready = json.loads((tmp / "ready.json").read_text())
    cfg = load_stack(ROOT / "config/stack.yaml")
    links = replace(
        cfg.links,
        tk3=replace(cfg.links.tk3, device=ready["tk3"]),
        arm=replace(cfg.links.arm, device=ready["arm"], latency_timer_ms=16.0),
        ec=replace(cfg.links.ec, device=ready["ec"]),
        mocap=replace(cfg.links.mocap, port=mocap_port),
    )
    tasks = {k: v for k, v in cfg.tasks.items() if k in LINK_TASKS}
    bus = replace(
        cfg.bus,
        listen=(f"tcp/127.0.0.1:{port(socket.SOCK_STREAM)}",),
        external_inputs=("motors/cmd", "motors/control", "arm/cmd"),
    )
    daemon = build_daemon(replace(cfg, links=links, tasks=tasks, bus=bus), lockstep=True)
    ex = daemon.executive
    n = round(seconds * 1000)
    try:
        ex.run(max_ticks=200)  # warm up: streams flowing, caches hot
        t0, cpu0 = time.perf_counter(), time.process_time()
        ex.run(max_ticks=n)
        wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
        runs = {r.task.name: r for r in ex.task_runs()}
        mean = {k: r.sum_us / max(r.n_window, 1) for k, r in runs.items()}
    finally:
        daemon.close()
        sim.send_signal(signal.SIGTERM)
        _, err = sim.communicate(timeout=20)
    return {
        "lockstep_rtf": seconds / wall,
        "stack_cpu_per_tick_us": cpu / n * 1e6,
        "tk3_tick_us": mean["fc_rx"] + mean["fc_tx"],
        "arm_cycle_us": mean["arm_link"],
        "mocap_poll_us": mean["mocap_link"],
        "ec_poll_us": mean["ec_link"],
        "sim_summary": err.strip().splitlines()[-1] if err.strip() else "",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    res = lockstep(args.seconds)
    res["bare_plant_rtf"] = bare_plant_rtf(round(args.seconds * 1000))
    res["lockstep_vs_bare_plant"] = res["lockstep_rtf"] / res["bare_plant_rtf"]
    rows = [
        ("tk3 link per tick (fc_rx + fc_tx)", res["tk3_tick_us"], "us"),
        ("arm driver per cycle (sync write + read)", res["arm_cycle_us"], "us"),
        ("mocap poll per tick", res["mocap_poll_us"], "us"),
        ("EC poll per run", res["ec_poll_us"], "us"),
        ("stack CPU per tick (all link tasks)", res["stack_cpu_per_tick_us"], "us"),
        ("lockstep real-time factor", res["lockstep_rtf"], "x"),
        ("bare plant real-time factor", res["bare_plant_rtf"], "x"),
        ("lockstep / bare plant", res["lockstep_vs_bare_plant"], "-"),
    ]
    summary = res.pop("sim_summary")
    report("links benchmark", rows, res)
    print(f"# {summary}", file=sys.stderr)


if __name__ == "__main__":
    main()
