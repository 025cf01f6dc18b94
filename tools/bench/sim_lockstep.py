#!/usr/bin/env python3
"""The simulator's own cost in lockstep: ``python -m firmware_sim run`` against a small raw
host, its CPU per simulated step (its own summary line), as a ratio to ``calib_us`` (the
machine's speed, measured in the same run), and the real-time factor the host sees.

Two hosts, each as cheap as it can be so that the simulator's cost dominates:

- ``minimal``: raw reads of the tk3 pty, one ``w`` per ``I`` frame, nothing else (with
  ``--motor-us P`` the motor stream too);
- ``sitl`` (the default): the link load of ``flightstack sitl`` on ``config/stack.yaml``:
  ``I`` at 1 kHz, ``M`` at 100 Hz, ``B`` at 10 Hz, a ``w`` per ``I`` whose values change every
  second tick (the controller runs at 500 Hz), the EC stream at the scenario's rate, the MoCap
  frames drained from a bound UDP socket, a Dynamixel sync write of goal velocities plus a
  sync read of velocity and position every 10 ticks (the arm link at 100 Hz), waiting for
  the answer as the daemon does, and ``--truth-out`` at 100 Hz.

The plant stepped bare in this process (``Plant.run``) is the baseline. Each repeat starts a
fresh simulator; the best repeat is the least disturbed one on a shared machine, and the
calibration runs between the repeats (interleaved: both see the same load).

Usage: python tools/bench/sim_lockstep.py [--host sitl|minimal] [--steps N] [--repeats R]
       [--scenario NAME] [--motor-us P] [--profile FILE.prof] [--sim-args "..."]
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import socket
import struct
import subprocess
import sys
import tempfile
import time
import tty
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))

from _common import calib_us, report

from firmware_sim.devices.dynamixel_bus import crc16
from firmware_sim.devices.ec_instrument import ec_frame
from firmware_sim.plant import Plant

TARGET_RTF = 5.0  # the simulator alone; the stack's drivers and tasks come on top
TARGET_CPU_US = 120.0  # the simulator's CPU per step, plant included (issue 16)
_SUMMARY = re.compile(r"real-time factor ([\d.]+), cpu (\d+) us/step")
_LATENESS = re.compile(r"lateness mean (\d+) us, p99 (\d+) us, max (\d+) us; overruns (\d+)")
last_summary = ""  # the simulator's summary line of the last run_sim


# The simulator under cProfile with the thread's CPU clock as its timer: where its CPU goes
# (a wall-clock profile also counts the time it waits, preempted, inside its writes).
_PROFILE_CODE = (
    "import cProfile, runpy, sys, time\n"
    "p = cProfile.Profile(time.thread_time)\n"
    "sys.argv = ['firmware_sim', *sys.argv[1:]]\n"
    "p.enable()\n"
    "try:\n"
    "    runpy.run_module('firmware_sim', run_name='__main__')\n"
    "except SystemExit:\n"
    "    pass\n"
    "finally:\n"
    "    p.disable()\n"
    "    p.dump_stats(%r)\n"
)


def _period(kind: bytes, us: int) -> bytes:
    return b"^" + kind + struct.pack(">I", us) + b"$"  # no byte of these needs escaping


def _tk3_escape(body: bytes) -> bytes:
    out = bytearray(b"^")
    for c in body:
        out += bytes((0x5C, c ^ 0xFF)) if c in b"^$\\!" else bytes((c,))
    return bytes(out + b"$")


def _dxl(servo_id: int, inst: int, params: bytes) -> bytes:
    """A Dynamixel 2.0 instruction packet (no stuffing needed for the bench's packets)."""
    head = b"\xff\xff\xfd\x00" + struct.pack("<BHB", servo_id, len(params) + 3, inst) + params
    return head + struct.pack("<H", crc16(head))


def _open_raw(path: str) -> int:
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(fd)
    return fd


def _read_some(fd: int) -> bytes:
    try:
        return os.read(fd, 65536)
    except BlockingIOError:
        return b""


class _SitlHost:
    """The daemon's link load, at the least host cost (see the module docstring)."""

    def __init__(self, link_dir: str, mocap: socket.socket) -> None:
        self.mocap = mocap
        self.arm = _open_raw(os.path.join(link_dir, "arm"))
        self.ec = _open_raw(os.path.join(link_dir, "ec"))
        # servos: velocity mode, torque on (a goal velocity with torque off is refused)
        for sid in (1, 2):
            for addr, value in ((11, 1), (64, 1)):
                self._arm_request(_dxl(sid, 3, struct.pack("<HB", addr, value)), 11)
        os.write(self.ec, ec_frame(b"G", 0, struct.pack("<H", 0)))
        self._w = [
            _tk3_escape(b"w" + struct.pack(">6h", *(2500 + 7 * i + j for j in range(6))))
            for i in range(64)
        ]
        self._sync_read = _dxl(0xFE, 0x82, struct.pack("<HH", 128, 8) + bytes((1, 2)))
        self._sync_writes = [
            _dxl(0xFE, 0x83, struct.pack("<HH", 104, 4) + struct.pack("<BiBi", 1, v, 2, -v))
            for v in range(-50, 50)
        ]
        self.k = 0

    def _arm_request(self, packet: bytes, reply_len: int) -> None:
        os.write(self.arm, packet)
        got = b""
        t_end = time.monotonic() + 1.0
        while len(got) < reply_len and time.monotonic() < t_end:
            got += _read_some(self.arm)

    def tick(self, fd_tk3: int) -> None:
        """After reading an ``I`` frame: acknowledge it and do this tick's link I/O."""
        k = self.k
        self.k = k + 1
        os.write(fd_tk3, self._w[(k >> 1) & 63])
        _read_some(self.ec)
        try:
            while True:
                self.mocap.recv(4096)
        except BlockingIOError:
            pass
        if k % 10 == 5:
            os.write(self.arm, self._sync_writes[(k // 10) % 100])
            self._arm_request(self._sync_read, 2 * (11 + 8))

    def close(self) -> None:
        os.close(self.arm)
        os.close(self.ec)


def run_sim(
    scenario: str,
    steps: int,
    motor_us: int,
    host: str = "minimal",
    profile: str | None = None,
    sim_args: tuple[str, ...] = (),
) -> tuple[float, float]:
    """(steps per second seen by the host, the simulator's CPU µs per step)."""
    with tempfile.TemporaryDirectory() as d, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        port = s.getsockname()[1]
        prof = ["-c", _PROFILE_CODE % profile] if profile else []
        extra = list(sim_args)
        if host == "sitl":
            extra += ["--truth-out", os.path.join(d, "truth.csv")]
        proc = subprocess.Popen(
            [sys.executable, *(prof or ["-m", "firmware_sim"]), "run", "--scenario", scenario,
             "--link-dir", d, "--mocap-port", str(port), *extra],
            cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        try:
            while not os.path.exists(os.path.join(d, "ready.json")):
                if proc.poll() is not None:
                    raise RuntimeError(proc.stderr.read())
                time.sleep(0.01)
            fd = os.open(os.path.join(d, "tk3"), os.O_RDWR | os.O_NOCTTY)
            tty.setraw(fd)
            sitl = _SitlHost(d, s) if host == "sitl" else None
            w = b"^w" + bytes(12) + b"$"
            if sitl is not None:
                os.write(fd, _period(b"m", 10000) + _period(b"b", 100000))
            elif motor_us:
                os.write(fd, _period(b"m", motor_us))
            os.write(fd, _period(b"i", 1000))
            n = 0
            t0 = time.perf_counter()
            while n < steps:
                for _ in range(os.read(fd, 4096).count(b"^I")):
                    if sitl is not None:
                        sitl.tick(fd)
                    else:
                        os.write(fd, w)
                    n += 1
            rate = n / (time.perf_counter() - t0)
            os.close(fd)
            if sitl is not None:
                sitl.close()
            err = proc.communicate(timeout=30)[1]
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    global last_summary
    last_summary = next((ln for ln in err.splitlines() if "stopped" in ln), "")
    m = _SUMMARY.search(err)
    return rate, float(m.group(2)) if m else float("nan")


def bare_plant_us(scenario: str, steps: int) -> float:
    plant = Plant.from_files(
        ROOT / "config/robot/othex.yaml", ROOT / f"config/scenarios/{scenario}.yaml"
    )
    t0 = time.perf_counter()
    plant.run(steps)
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--host", choices=("sitl", "minimal"), default="sitl")
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--scenario", default="nominal")
    p.add_argument("--motor-us", type=int, default=0, help="minimal host: motor stream period")
    p.add_argument("--profile", help="run the simulator under cProfile, stats to this file")
    p.add_argument("--sim-args", default="", help="more arguments for the simulator")
    p.add_argument(
        "--realtime", action="store_true", help="the simulator in real-time mode (1 kHz wall)"
    )
    a = p.parse_args()
    sim_args = tuple(shlex.split(a.sim_args)) + (("--realtime",) if a.realtime else ())
    runs, calibs, lateness = [], [], []
    for i in range(a.repeats):
        calibs.append(calib_us(n=100, blocks=2))
        prof = a.profile if a.profile and i == 0 else None
        runs.append(run_sim(a.scenario, a.steps, a.motor_us, a.host, prof, sim_args))
        print(f"  run {i + 1}: {last_summary}")
        m = _LATENESS.search(last_summary)
        if m:
            lateness.append([int(x) for x in m.groups()])
    calibs.append(calib_us(n=100, blocks=2))
    rate = max(r for r, _ in runs)
    cpu_us = min(c for _, c in runs)
    cal = min(calibs)
    bare_us = min(bare_plant_us(a.scenario, a.steps) for _ in range(a.repeats))
    rtf = rate / 1000.0
    rows_rt, result_rt = [], {}
    if lateness:  # real time: the least disturbed run's figures (lowest mean lateness)
        mean, p99, mx, overruns = min(lateness)
        rows_rt = [
            ("step lateness mean", mean, "us"),
            ("step lateness p99", p99, "us"),
            ("step lateness max", mx, "us"),
            ("CPU per simulated second", cpu_us * 1e-3, "s"),
        ]
        result_rt = {
            "lateness_mean_us": mean,
            "lateness_p99_us": p99,
            "lateness_max_us": mx,
            "overruns": overruns,
            "cpu_s_per_sim_s": round(cpu_us * 1e-3, 4),
        }
    mode = "real time" if a.realtime else "lockstep"
    report(
        f"simulator in {mode}, {a.host} host ({a.scenario}, {a.steps} steps, best of {a.repeats})",
        [
            ("lockstep steps per second", rate, "1/s"),
            ("lockstep real-time factor", rtf, "x"),
            ("simulator CPU per step", cpu_us, "us"),
            ("calib_us", cal, "us"),
            ("simulator CPU per step / calib_us", cpu_us / cal, "-"),
            ("bare plant per step", bare_us, "us"),
            ("simulator CPU / bare plant", cpu_us / bare_us, "-"),
            *rows_rt,
        ],
        {
            "bench": "sim_lockstep",
            "mode": mode,
            **result_rt,
            "host": a.host,
            "scenario": a.scenario,
            "steps": a.steps,
            "motor_period_us": a.motor_us if a.host == "minimal" else 10000,
            "lockstep_steps_per_s": round(rate, 1),
            "lockstep_rtf": round(rtf, 2),
            "sim_cpu_us_per_step": cpu_us,
            "calib_us": round(cal, 1),
            "sim_cpu_per_step_over_calib": round(cpu_us / cal, 3),
            "bare_plant_us_per_step": round(bare_us, 1),
            "all_runs": [[round(r, 1), c] for r, c in runs],
            "all_calib_us": [round(c, 1) for c in calibs],
            "target_rtf": TARGET_RTF,
            "target_cpu_us": TARGET_CPU_US,
            "meets_target": cpu_us <= TARGET_CPU_US,
        },
    )


if __name__ == "__main__":
    main()
