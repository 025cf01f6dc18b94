#!/usr/bin/env python3
"""Links benchmark: the per-run cost of each link task's step, and the lockstep run.

1. Steps (in this process, no simulator): ``fc_rx``, ``fc_ack``, ``fc_tx`` over a real
   pseudo-terminal with the motors running (the real-time daemon's setting, and the pipelined
   lockstep one, where ``fc_tx`` holds its bytes and ``fc_ack`` writes them), ``mocap_link``
   on a UDP socket and ``ec_link`` on a pty; each with nothing arrived and with a typical
   run's bytes. Mean and p99 per run (µs), with ``calib_us`` (``_common.calib_us``, the
   machine's speed in the same run) and the ratios figure / calib_us.
2. Lockstep (``--seconds`` > 0): CPU per tick of the tk3 link, per cycle of the arm driver,
   and the lockstep real-time factor of plant + emulators + drivers alone (the simulator
   process and the daemon's link tasks, nothing else), against the bare plant stepped in a
   child process in the same run.

Usage: python tools/bench/links.py [--steps N] [--seconds S]   (--seconds 0: steps only)
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
import tty
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _common import calib_us, pct, report

from flightstack.app import build_daemon
from flightstack.config.robot import load_robot
from flightstack.config.stack import load_stack
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.core.msgs import MotorCmd, MotorControl
from flightstack.drivers.ec_serial import EcLink, encode_command
from flightstack.drivers.tk3 import protocol as tk3
from flightstack.drivers.tk3.fc_link import FcLink
from flightstack.drivers.tk3.sequencer import Phase
from flightstack.model.robot_model import build_model
from flightstack.tasks.ec_link import EcLinkTask
from flightstack.tasks.fc_link import FcAckTask, FcRxTask, FcTxTask
from flightstack.tasks.mocap_link import MocapLinkTask, make_mocap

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


# ---- per-step cost of the link tasks, in this process, against a real pty / UDP socket ------


def _pty() -> tuple[int, int, str]:
    """A raw pseudo-terminal pair (the benchmark plays the device on the master)."""
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    os.set_blocking(master, False)
    return master, slave, os.ttyname(slave)


def _drain(fd: int) -> None:
    with contextlib.suppress(BlockingIOError):
        while os.read(fd, 65536):
            pass


def _stats(samples: list[float]) -> tuple[float, float]:
    return float(np.mean(samples)), pct(samples, 99)


def _bus_for(*tasks):
    bus = InMemoryBus()
    for task in tasks:
        task.setup(TaskBus(bus, task))
    return bus


def tk3_steps(n: int, pipelined: bool) -> dict[str, tuple[float, float]]:
    """``fc_rx``, ``fc_ack``, ``fc_tx`` (in the daemon's order) on a pty, motors running, the
    controller's ``motors/cmd`` every other tick. Even ticks bring a typical tick's bytes
    (an ``I`` frame; six ``M`` frames every 10th, a ``B`` every 100th: the stack's rates),
    odd ticks nothing. The rate watchdog is off (the IMU comes every other tick here)."""
    cfg = load_stack(ROOT / "config/stack.yaml")
    master, slave, path = _pty()
    section = replace(cfg.links.tk3, device=path, ramp_up_s=0.001, min_rate_ratio=0.0,
                      lockstep_pipelined=pipelined)  # fmt: skip
    fc = FcLink(section, lockstep=False, speed_max_hz=75.0)
    fc.link.port.open(must_open=True)
    os.write(master, tk3.frame(b"?flymu1.8"))
    fc.open(0.0)
    if pipelined:  # the lockstep clock is not measured here: only the tasks' own steps
        fc.pipelined = True
        fc.link.port.hold_writes()
    timing = TaskTiming(1000.0, 200.0, 0)
    rx, ack, tx = FcRxTask(timing, fc, cfg.links), FcAckTask(timing, fc), FcTxTask(timing, fc)
    bus = _bus_for(rx, ack, tx)
    pub_cmd = bus.publisher("motors/cmd", MotorCmd)
    bus.publisher("motors/control", MotorControl).publish(
        MotorControl(0.0, 0.0, action=MotorControl.START)
    )
    _drain(master)
    rng = np.random.default_rng(1)
    warm = 2000
    times: dict[str, list[float]] = {f"{t}_{c}": [] for t in ("fc_rx", "fc_ack", "fc_tx")
                                     for c in ("idle", "tick")}  # fmt: skip
    clock = time.perf_counter_ns
    seq = 0
    for k in range(warm + 2 * n):
        t_s = k * 1e-3
        case = "idle" if k % 2 else "tick"
        if case == "tick":
            data = b""
            if seq % 10 == 0:
                for i in range(6):
                    m = struct.pack(">cBBhhH", b"M", (seq // 10) & 0xFF, 0x20 | (i + 1),
                                    5000 + 37 * i, 400, 2000)  # fmt: skip
                    data += tk3.frame(m)
            if seq % 100 == 0:
                data += tk3.frame(struct.pack(">cBH", b"B", (seq // 100) & 0xFF, 15200))
            values = rng.integers(-3000, 3000, 6).tolist()
            data += tk3.frame(struct.pack(">cB6h", b"I", seq & 0xFF, *values))
            seq += 1
            os.write(master, data)
            select.select([slave], [], [], 0.05)  # arrived on the host side
        if k % 2 == 0:
            pub_cmd.publish(MotorCmd(t_s, t_s, prop_speed_hz=rng.uniform(50.0, 120.0, 6)))
        t0 = clock()
        rx.step(t_s)
        t1 = clock()
        ack.step(t_s)
        t2 = clock()
        tx.step(t_s)
        t3 = clock()
        _drain(master)
        if k >= warm:
            times[f"fc_rx_{case}"].append((t1 - t0) / 1e3)
            times[f"fc_ack_{case}"].append((t2 - t1) / 1e3)
            times[f"fc_tx_{case}"].append((t3 - t2) / 1e3)
    phase = fc.link.sequencer.phase
    fc.link.close()
    os.close(master)
    os.close(slave)
    if phase is not Phase.RUNNING:
        raise SystemExit(f"tk3 bench: the motors are {phase.value}, not running")
    return {k: _stats(v) for k, v in times.items()}


def _natnet_frame(number: int, now_us: int) -> bytes:
    """A NatNet 3.0 frame of data with the two bodies (docs/links.md), as the server sends."""
    body = struct.Struct("<i3f4ffh")
    parts = [struct.pack("<IIII", number, 0, 0, 2)]
    for i in (1, 2):
        parts.append(body.pack(i, 0.1 * i, 0.2, 1.0, 0.0, 0.0, 0.0, 1.0, 2e-4, 1))
    parts.append(struct.pack("<IIIIIIdQQQhi", 0, 0, 0, 0, 0, 0, now_us * 1e-6,
                             now_us - 3000, now_us - 2500, now_us, 0, 0))  # fmt: skip
    payload = b"".join(parts)
    return struct.pack("<HH", 7, len(payload)) + payload


def mocap_steps(n: int) -> dict[str, tuple[float, float]]:
    """``mocap_link`` with nothing arrived, and with one frame of data (two bodies)."""
    cfg = load_stack(ROOT / "config/stack.yaml")
    section = replace(cfg.links.mocap, port=0)
    client = make_mocap(section)
    links = replace(cfg.links, mocap=section)
    model = build_model(load_robot(ROOT / "config/robot/othex.yaml"))
    task = MocapLinkTask(TaskTiming(1000.0, 150.0, 1), client, links, model)
    _bus_for(task)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    times: dict[str, list[float]] = {"mocap_link_idle": [], "mocap_link_frame": []}
    clock = time.perf_counter_ns
    frames = 0
    for k in range(500 + 2 * n):
        case = "idle" if k % 2 else "frame"
        if case == "frame":
            sender.sendto(_natnet_frame(frames, 1_000_000 + 1000 * k), client.address)
            frames += 1
            select.select([client._sock], [], [], 0.05)
        t0 = clock()
        task.step(k * 1e-3)
        t1 = clock()
        if k >= 500:
            times[f"mocap_link_{case}"].append((t1 - t0) / 1e3)
    sender.close()
    task.shutdown()
    if client.frames != frames:
        raise SystemExit(f"mocap bench: {client.frames} of {frames} frames read")
    return {k: _stats(v) for k, v in times.items()}


def ec_steps(n: int) -> dict[str, tuple[float, float]]:
    """``ec_link`` with nothing arrived, and with one sample frame (20 bytes)."""
    cfg = load_stack(ROOT / "config/stack.yaml")
    master, slave, path = _pty()
    ec = EcLink(path, cfg.links.ec.baud)
    ec.open()
    task = EcLinkTask(TaskTiming(500.0, 150.0, 2), ec, cfg.links)
    _bus_for(task)
    times: dict[str, list[float]] = {"ec_link_idle": [], "ec_link_sample": []}
    clock = time.perf_counter_ns
    sent = 0
    for k in range(500 + 2 * n):
        case = "idle" if k % 2 else "sample"
        if case == "sample":
            payload = struct.pack("<IffB", 2000 * k, 0.5, -0.25, 0)
            os.write(master, encode_command(b"S", sent, payload))
            sent += 1
            select.select([slave], [], [], 0.05)
        t0 = clock()
        task.step(k * 2e-3)
        t1 = clock()
        if k >= 500:
            times[f"ec_link_{case}"].append((t1 - t0) / 1e3)
    ok = ec.parser.frames_ok
    ec.port.close()
    os.close(master)
    os.close(slave)
    if ok != sent:
        raise SystemExit(f"EC bench: {ok} of {sent} samples read")
    return {k: _stats(v) for k, v in times.items()}


def step_costs(n: int) -> dict[str, tuple[float, float]]:
    """Every link task's step, (mean, p99) µs per run, with and without bytes arriving."""
    out = tk3_steps(n, pipelined=False)
    lockstep = tk3_steps(n, pipelined=True)
    out.update({f"{k}_pipelined": v for k, v in lockstep.items() if k.startswith("fc_ack")})
    out.update({f"{k}_pipelined": v for k, v in lockstep.items() if k.startswith("fc_tx")})
    out.update(mocap_steps(n))
    out.update(ec_steps(n))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3000, help="runs per case of each task")
    ap.add_argument("--seconds", type=float, default=5.0, help="lockstep run (0: none)")
    args = ap.parse_args()
    calib = calib_us()
    steps = step_costs(args.steps)
    calib = min(calib, calib_us())  # before and after: the least disturbed
    res: dict = {"calib_us": calib}
    rows = [("calib_us (stock filterpy UKF step)", calib, "us")]
    for name, (mean, p99) in steps.items():
        res[f"{name}_mean_us"], res[f"{name}_p99_us"] = mean, p99
        res[f"{name}_mean_ratio"] = mean / calib
        rows.append((f"{name} mean", mean, "us"))
        rows.append((f"{name} p99", p99, "us"))
    # the hot path's share per ms: an I frame every tick
    rt = steps["fc_rx_tick"][0] + steps["fc_tx_tick"][0]
    ls = steps["fc_rx_tick"][0] + steps["fc_tx_tick_pipelined"][0]
    ls += steps["fc_ack_tick_pipelined"][0]
    res["tk3_per_ms_us"], res["tk3_per_ms_pipelined_us"] = rt, ls
    res["tk3_per_ms_ratio"], res["tk3_per_ms_pipelined_ratio"] = rt / calib, ls / calib
    rows.append(("tk3 per ms, real time (fc_rx + fc_tx)", rt, "us"))
    rows.append(("tk3 per ms, pipelined lockstep (+ fc_ack)", ls, "us"))
    rows.append(("tk3 per ms / calib_us", rt / calib, "-"))
    summary = ""
    if args.seconds > 0:
        ls_res = lockstep(args.seconds)
        ls_res["bare_plant_rtf"] = bare_plant_rtf(round(args.seconds * 1000))
        ls_res["lockstep_vs_bare_plant"] = ls_res["lockstep_rtf"] / ls_res["bare_plant_rtf"]
        summary = ls_res.pop("sim_summary")
        res.update(ls_res)
        rows += [
            ("lockstep: tk3 link per tick (fc_rx + fc_tx)", ls_res["tk3_tick_us"], "us"),
            ("lockstep: arm driver per cycle", ls_res["arm_cycle_us"], "us"),
            ("lockstep: mocap poll per tick", ls_res["mocap_poll_us"], "us"),
            ("lockstep: EC poll per run", ls_res["ec_poll_us"], "us"),
            ("lockstep: stack CPU per tick (link tasks)", ls_res["stack_cpu_per_tick_us"], "us"),
            ("lockstep real-time factor", ls_res["lockstep_rtf"], "x"),
            ("bare plant real-time factor", ls_res["bare_plant_rtf"], "x"),
            ("lockstep / bare plant", ls_res["lockstep_vs_bare_plant"], "-"),
        ]
    report("links benchmark", rows, res)
    if summary:
        print(f"# {summary}", file=sys.stderr)


if __name__ == "__main__":
    main()
