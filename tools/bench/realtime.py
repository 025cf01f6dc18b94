#!/usr/bin/env python3
"""The daemon on the wall clock: does it hold its rates beside the simulator?

Flies ``flightstack sitl --realtime`` (the daemon with every task of ``config/stack.yaml`` and
the simulator, both on the wall clock, on this machine) on the nominal inspection for
``--duration`` plant seconds (default 75: ~10 s on the ground, ~10 s airborne before the
contact, the rest in contact), and reads the run's own log: the executive's figures since
start (``metrics.json`` ``realtime``: per rate group the share of periods missed and the tick
lateness, each task's exec p99 against its budget), per window (airborne / contact) the
periods missed, the hot path's cost per millisecond (``fc_rx``, ``ukf``, ``reference_player``,
``controller``, ``fc_tx``: mean exec x rate) and the daemon's CPU per wall second.

In the same run it measures ``calib_us`` (tools/bench/_common.py: one stock-filterpy UKF
predict+update of the 15-state model), before and after the flight (the smaller is kept), so
that figures of different hours compare as ratios (figure / calib_us).

The periods missed are counted while the plant ran (the simulator stops at ``--duration``;
the daemon then lands without a plant, which is not measured); the lateness percentiles are
the run's since start.

Targets (issue 16): slip_ratio_1khz <= 0.001, lateness_p99_us_1khz <= 300, slip_ratio_500hz <=
0.001, no task's p99 over its budget; hot path <= 150 us per ms.

Usage: python tools/bench/realtime.py [--duration S] [--scenario NAME] [--keep DIR] [--config F]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))

from _common import calib_us, report

from othex_ground.analyze.logsource import open_log

HOT_PATH = ("fc_rx", "ukf", "reference_player", "controller", "fc_tx")
TARGETS = {
    "slip_ratio_1khz": 0.001,
    "lateness_p99_us_1khz": 300.0,
    "slip_ratio_500hz": 0.001,
    "hot_path_us_per_ms": 150.0,
}


def _plant_end(src) -> float:
    """The last IMU sample's publication: after it the simulator has stopped (at the
    benchmark's ``--duration``) and what the daemon does without a plant is not measured."""
    end = float(np.asarray(src.topic("health/executive")["t_pub_s"])[-1])
    if src.has("imu"):
        end = min(end, float(np.asarray(src.topic("imu")["t_pub_s"])[-1]))
    return end


def _windows(src) -> dict[str, tuple[float, float]]:
    """(start, end) on the stack's clock of the airborne-before-contact and contact parts."""
    m = src.topic("mission")
    t, phase = np.asarray(m["t_pub_s"]), [str(p) for p in m["phase"]]
    end = _plant_end(src)

    def first(names: tuple[str, ...]) -> float | None:
        for ti, p in zip(t, phase, strict=True):
            if p in names:
                return float(ti)
        return None

    takeoff, contact = first(("takeoff",)), first(("contact", "scan"))
    out = {}
    if takeoff is not None:
        out["airborne"] = (takeoff, contact if contact is not None else end)
    if contact is not None:
        out["contact"] = (contact, end)
    return out


def _between(cols, t0: float, t1: float, name: str) -> float:
    """Increase of a since-start counter over [t0, t1] (its last reports either side; 0
    before the first report, so that a window from the start counts the first second)."""
    t, v = np.asarray(cols["t_pub_s"]), np.asarray(cols[name], dtype=float)
    i0 = int(np.searchsorted(t, t0)) - 1
    i1 = max(0, int(np.searchsorted(t, t1, side="right")) - 1)
    return float(v[i1] - (v[i0] if i0 >= 0 else 0.0))


def hot_path_us_per_ms(src, t0: float, t1: float) -> float:
    """Mean cost of the hot path per millisecond over [t0, t1]: per task, mean exec weighted
    by runs, times runs per ms."""
    total = 0.0
    for name in HOT_PATH:
        topic = f"health/task/{name}"
        if not src.has(topic):
            continue
        c = src.topic(topic)
        t = np.asarray(c["t_pub_s"])
        sel = (t > t0) & (t <= t1)
        runs = np.diff(np.asarray(c["runs"], dtype=float), prepend=0.0)[sel]
        mean = np.asarray(c["exec_mean_us"], dtype=float)[sel]
        if runs.sum() > 0:
            total += float((mean * runs).sum() / runs.sum()) * float(c["rate_hz"][-1]) / 1000.0
    return total


def figures(run: Path) -> dict:
    metrics = json.loads((run / "metrics.json").read_text())
    src = open_log(run / "log.ulg")
    rt = metrics["realtime"]
    g1k = rt["groups"]["1000hz"]
    over = sorted(n for n, t in rt["tasks"].items() if t["over_budget"])
    grp = src.topic("health/group/1000hz")
    g500_log = src.topic("health/group/500hz")
    t_all = (float(np.asarray(grp["t_pub_s"])[0]) - 1.0, _plant_end(src))  # from tick 0

    def ratio(cols) -> float:
        periods = _between(cols, *t_all, "periods")
        return _between(cols, *t_all, "slips") / periods if periods else 0.0

    out = {
        "outcome": metrics["outcome"],
        # while the plant ran (the whole run's, since start, are in metrics.json)
        "slip_ratio_1khz": ratio(grp),
        "slip_ratio_1khz_whole_run": g1k["slip_ratio"],
        "lateness_p50_us_1khz": g1k["late_p50_us"],
        "lateness_p99_us_1khz": g1k["late_p99_us"],
        "lateness_max_us_1khz": g1k["late_max_us"],
        "slip_ratio_500hz": ratio(g500_log),
        "tasks_over_budget": over,
        "gc_runs": rt.get("gc_runs"),
        "gc_max_us": rt.get("gc_max_us"),
    }
    proc = src.topic("health/process")
    for name, (t0, t1) in _windows(src).items():
        periods = _between(grp, t0, t1, "periods")
        out[f"{name}_s"] = t1 - t0
        out[f"{name}_slip_ratio_1khz"] = _between(grp, t0, t1, "slips") / periods if periods else 0
        out[f"{name}_hot_path_us_per_ms"] = hot_path_us_per_ms(src, t0, t1)
        cpu = _between(proc, t0, t1, "cpu_s")
        wall = _between(proc, t0, t1, "wall_s")
        out[f"{name}_stack_cpu_us_per_ms"] = cpu / wall * 1e3 if wall > 0 else None
    out["hot_path_us_per_ms"] = hot_path_us_per_ms(src, *t_all)
    cpu, wall = _between(proc, *t_all, "cpu_s"), _between(proc, *t_all, "wall_s")
    out["stack_cpu_per_s"] = cpu / wall * 1e3 if wall > 0 else None  # µs of CPU per ms
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--duration", type=float, default=75.0, help="plant seconds flown")
    ap.add_argument("--scenario", default="nominal")
    ap.add_argument("--keep", help="keep the run folder here")
    ap.add_argument("--config", help="stack config to fly (default config/stack.yaml)")
    args = ap.parse_args()
    calib0 = calib_us()
    run = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="othex-rt-bench-"))
    cmd = [sys.executable, "-m", "flightstack.cli", "sitl", "--realtime", "--scenario",
           args.scenario, "--duration", str(args.duration), "--out", str(run)]  # fmt: skip
    if args.config:
        cmd += ["--config", str(Path(args.config).resolve())]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if not (run / "metrics.json").exists():
        print(proc.stderr[-3000:], file=sys.stderr)
        print("realtime: the run left no metrics.json", file=sys.stderr)
        return 1
    calib = min(calib0, calib_us())
    f = figures(run)
    f["calib_us"] = calib
    f["hot_path_per_calib"] = f["hot_path_us_per_ms"] / calib
    f["stack_cpu_per_calib"] = (f["stack_cpu_per_s"] or 0.0) / calib
    rows = [
        ("calib_us (stock filterpy UKF predict+update)", calib, "us"),
        ("1 kHz group: periods missed", f["slip_ratio_1khz"] * 100, "%"),
        ("1 kHz group: tick lateness p50", f["lateness_p50_us_1khz"], "us"),
        ("1 kHz group: tick lateness p99", f["lateness_p99_us_1khz"], "us"),
        ("1 kHz group: tick lateness max", f["lateness_max_us_1khz"], "us"),
        ("500 Hz group: periods missed", f["slip_ratio_500hz"] * 100, "%"),
        ("hot path per ms", f["hot_path_us_per_ms"], "us"),
        ("hot path / calib_us", f["hot_path_per_calib"], "-"),
        ("stack CPU per ms of wall time", f["stack_cpu_per_s"] or 0.0, "us"),
        ("stack CPU / calib_us", f["stack_cpu_per_calib"], "-"),
    ]
    for w in ("airborne", "contact"):
        if f"{w}_s" in f:
            rows += [
                (f"{w} ({f[f'{w}_s']:.0f} s): 1 kHz periods missed",
                 f[f"{w}_slip_ratio_1khz"] * 100, "%"),
                (f"{w}: hot path per ms", f[f"{w}_hot_path_us_per_ms"], "us"),
            ]  # fmt: skip
    print(f"outcome {f['outcome']}; tasks over budget (p99): {f['tasks_over_budget'] or 'none'}")
    result = {k: v for k, v in f.items() if not isinstance(v, list)}
    result["tasks_over_budget"] = ",".join(f["tasks_over_budget"])
    result["targets_met"] = bool(
        f["slip_ratio_1khz"] <= TARGETS["slip_ratio_1khz"]
        and f["lateness_p99_us_1khz"] <= TARGETS["lateness_p99_us_1khz"]
        and f["slip_ratio_500hz"] <= TARGETS["slip_ratio_500hz"]
        and f["hot_path_us_per_ms"] <= TARGETS["hot_path_us_per_ms"]
        and not f["tasks_over_budget"]
    )
    report("realtime: the daemon on the wall clock beside the simulator", rows, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
