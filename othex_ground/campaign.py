"""``tools/experiments --random N [--seed S]``: the randomized robustness campaign (issue 18).

Each draw is a scenario + mission pair made from the seed and the draw's index alone
(:func:`make_draw`): a site (the pipe, the scan region, the weld), a true robot against the
robot file, and a lab (MoCap, wind, the EC instrument), each parameter drawn uniformly from
its range in :data:`RANGES` (docs/campaign.md). The scenario is ``config/scenarios/nominal.yaml``
with the drawn keys set; the mission is ``config/missions/pipe_weld.yaml`` for the drawn pipe
(the same pipe, region and hover poses the scenario simulates). Draw ``K`` of seed ``S`` is the
same whatever ``N``: ``tools/experiments --random 1 --seed S --draw K`` replays it exactly,
and so does ``--replay DIR/draw-K`` (the folder's ``draw.json``, checked against a new draw).

A draw's run (:func:`run_draw`, one task): its files written into its folder, the mission
planned by the stack's own planner (``flightstack plan``, control-aware check included); a
draw the planner refuses (exit 1) is *refused* with the planner's reason and counts apart; a
planned draw is flown by ``flightstack sitl`` in lockstep (``DIR/draw-K/run``), the daemon
planning the same mission at start-up. Its result is
``metrics.json`` plus the smallest propeller-to-pipe clearance of the ground truth.

Runs go ``--jobs`` at a time on this machine, or to a Dask distributed scheduler with
``--cluster tcp://HOST:8786`` (:func:`run_on_cluster`; each draw one task, its folder shipped
back as a tar archive; the worker needs this repository installed with ``.[cluster]``). At the
end: ``DIR/campaign.md`` (success rate per acceptance criterion of issue 18 item 3 over the
planned draws, the refused draws, every draw's figures, the worst draws with their parameters
and replay commands, the throughput) and ``DIR/campaign.json``. Exit code 0 when every
planned draw meets every criterion, 1 otherwise, 2 on bad arguments, 130 when interrupted.

This module is offboard tooling: the daemon never imports it; it never imports
``firmware_sim`` (the scenario is written as YAML; the simulator validates it when it starts).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
NOMINAL_SCENARIO = Path("config/scenarios/nominal.yaml")
BASE_MISSION = Path("config/missions/pipe_weld.yaml")
BASE_STACK = Path("config/stack.yaml")
DEG = math.pi / 180.0

# ---------------------------------------------------------------------------------------------
# The ranges (issue 18 item 2). name -> (lo, hi, unit, what). Every draw is uniform in [lo, hi].
# The ranges that depend on an earlier draw (the region's place on the pipe, the weld's axial
# position in the region) are drawn within what that draw leaves; they are in DERIVED.

RANGES: dict[str, tuple[float, float, str, str]] = {
    # site
    "pipe.diameter_m": (0.15, 0.6, "m", "outer diameter"),
    "pipe.length_m": (0.4, 1.5, "m", "accessible length"),
    "pipe.axis_yaw_rad": (-math.pi, math.pi, "rad", "axis direction, any"),
    "pipe.axis_pitch_rad": (-10 * DEG, 10 * DEG, "rad", "axis slope"),
    "pipe.height_m": (0.8, 2.0, "m", "axis height above the floor at the pipe's centre"),
    "region.passes": (2, 4, "-", "axial passes, 3.4 cm apart on the surface (integer)"),
    "region.pass_length_m": (0.10, 0.23, "m", "length of a pass (the paper's: 0.23 m)"),
    "weld.obliquity_rad": (0.0, 15 * DEG, "rad", "weld plane normal to the pipe axis"),
    "weld.obliquity_azimuth_rad": (-math.pi, math.pi, "rad", "which way the weld leans"),
    # robot: the true robot against the robot file
    "robot.vehicle_mass_scale": (0.9, 1.1, "-", "airframe mass"),
    "robot.com_offset_m": (-0.01, 0.01, "m", "airframe CoM offset, per axis of R"),
    "robot.vehicle_inertia_scale": (0.9, 1.1, "-", "airframe inertia"),
    "robot.arm_stiffness_scale": (0.8, 1.2, "-", "each arm joint's elasticity"),
    "robot.holder_stiffness_scale": (0.85, 1.15, "-", "the holder's spring"),
    "robot.thrust_coeff_scale": (0.95, 1.05, "-", "per rotor"),
    "robot.motor_time_constant_scale": (0.7, 1.3, "-", "propeller speed time constant"),
    "robot.tip_friction": (0.2, 0.5, "-", "Coulomb coefficient, tip on the pipe"),
    # lab
    "lab.mocap_rate_hz": (30, 120, "Hz", "MoCap frame rate (integer)"),
    "lab.mocap_position_noise_m": (0.0003, 0.015, "m", "std per axis"),
    "lab.mocap_attitude_noise_rad": (0.002, 3 * DEG, "rad", "std per axis"),
    "lab.mocap_latency_s": (0.0, 0.025, "s", "capture to availability"),
    "lab.mocap_dropout_prob": (0.0, 0.05, "-", "single frames lost, per body"),
    "lab.mocap_occlusion_rate_per_s": (0.0, 1.0 / 30.0, "1/s", "0.2 s occlusions, per body"),
    "lab.wind_mean_m_s": (0.0, 6.0, "m/s", "mean wind"),
    "lab.wind_azimuth_rad": (-math.pi, math.pi, "rad", "towards which it blows, any"),
    "lab.wind_gust_std_m_s": (0.0, 2.0, "m/s", "gusts"),
    "lab.ec_weld_ratio": (1.6, 4.0 / 1.4, "-", "weld signature / weld threshold (nominal 2.86)"),
    "lab.ec_noise_scale": (1.0, 3.0, "-", "EC noise, times nominal"),
    "lab.ec_drift_scale": (1.0, 3.0, "-", "EC drift, times nominal"),
}
DERIVED = {
    "region.angle_center_deg": "the region's middle angle, so that the region stays between the "
    "top (0 deg) and the side facing the robot (90 deg)",
    "region.axial_center_m": "the region's middle, the region 5 cm or more from the pipe's ends",
    "weld.axial_position_m": "the weld plane on the axis, its line 2 cm or more inside the region's"
    " axial range at every angle of the region",
}
# The site's fixed layout (not drawn): the pipe's side facing the take-off point, its surface
# 1.6 m away (the paper's lab: 1.8 m to the axis of a 0.4 m pipe); the hover poses 0.8 m from
# the surface, 0.1 m above the axis, facing it (the paper's mission).
TAKEOFF_TO_SURFACE_M = 1.6
HOVER_FROM_SURFACE_M = 0.8
HOVER_ABOVE_AXIS_M = 0.1
PIPE_END_MARGIN_M = 0.05
WELD_REGION_MARGIN_M = 0.02
PASS_SPACING_M = 0.034  # the mission's pattern.spacing_m


@dataclass(frozen=True)
class Draw:
    """One scenario + mission pair: ``params`` the drawn values (names of :data:`RANGES` and
    :data:`DERIVED`, plus ``sim_seed``), ``scenario`` and ``mission`` the files' mappings."""

    seed: int
    index: int
    params: dict[str, Any]
    scenario: dict[str, Any]
    mission: dict[str, Any]

    @property
    def name(self) -> str:
        return f"draw-{self.index:03d}"


def _r(x: float, nd: int = 6) -> float:
    return round(float(x), nd)


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


def weld_line_axial(a: float, yaw: float, pitch: float, radius: float, th: np.ndarray):
    """Axial position of the weld plane (through (a, 0, 0)_P, normal Rz(yaw) Ry(pitch) x_P) on
    the surface at angles ``th`` (atan2(y_P, z_P)), as the simulator's plane meets it."""
    n = np.array(
        [math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), -math.sin(pitch)]
    )
    return a - radius * (n[1] * np.sin(th) + n[2] * np.cos(th)) / n[0]


def base_files(root: Path = REPO) -> tuple[dict, dict, float]:
    """The nominal scenario (resolved), the base mission, and the weld threshold in the
    simulated instrument's units (stack.yaml's calibrated threshold x liftoff_air / span)."""
    from .sitl_log import resolved_scenario_text

    scenario = yaml.safe_load(resolved_scenario_text(root / NOMINAL_SCENARIO))
    mission = yaml.safe_load((root / BASE_MISSION).read_text())
    insp = yaml.safe_load((root / BASE_STACK).read_text())["inspection"]
    threshold_cal = float(insp["thresholds"]["weld_min_cal"])
    u_per_cal = float(scenario["ec"]["liftoff_air"]) / float(insp["calibration"]["air_span_cal"])
    return scenario, mission, threshold_cal * u_per_cal


def make_draw(seed: int, index: int, base: tuple[dict, dict, float] | None = None) -> Draw:
    """Draw ``index`` of campaign ``seed``: its own random stream (``SeedSequence(seed,
    spawn_key=(index,))``), so a draw does not depend on how many come before it."""
    if seed < 0 or index < 0:
        raise ValueError("the seed and the draw index are non-negative integers")
    scenario0, mission0, weld_threshold_u = base or base_files()
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(index,))))

    def u(name: str, size: int | None = None):
        lo, hi = RANGES[name][:2]
        return rng.uniform(lo, hi, size)

    p: dict[str, Any] = {}
    # -- the site
    d, length = _r(u("pipe.diameter_m"), 4), _r(u("pipe.length_m"), 4)
    yaw, pitch = _r(u("pipe.axis_yaw_rad")), _r(u("pipe.axis_pitch_rad"))
    height = _r(u("pipe.height_m"), 4)
    r = 0.5 * d
    lo, hi = RANGES["region.passes"][:2]
    passes = int(rng.integers(int(lo), int(hi) + 1))
    span_deg = math.degrees((passes - 1) * PASS_SPACING_M / r)
    center_deg = _r(rng.uniform(0.5 * span_deg, 90.0 - 0.5 * span_deg), 3)
    # rounded outwards: the region covers the passes' span (the mission's check)
    angles = [
        math.floor(1e3 * (center_deg - 0.5 * span_deg)) / 1e3,
        math.ceil(1e3 * (center_deg + 0.5 * span_deg)) / 1e3,
    ]
    pass_len = _r(min(u("region.pass_length_m"), length - 2 * PIPE_END_MARGIN_M), 4)
    room = 0.5 * length - PIPE_END_MARGIN_M - 0.5 * pass_len
    axial_center = _r(rng.uniform(-room, room), 4)
    axial = [_r(axial_center - 0.5 * pass_len, 4), _r(axial_center + 0.5 * pass_len, 4)]
    th = np.radians(np.linspace(angles[0], angles[1], 91))
    for _ in range(100):  # a weld whose line fits in the region (always at the first try
        tilt, az = u("weld.obliquity_rad"), u("weld.obliquity_azimuth_rad")  # with these ranges)
        n = (math.cos(tilt), math.sin(tilt) * math.sin(az), math.sin(tilt) * math.cos(az))
        w_yaw, w_pitch = _r(math.atan2(n[1], n[0])), _r(-math.asin(n[2]))
        offs = weld_line_axial(0.0, w_yaw, w_pitch, r, th)
        a_lo = axial[0] + WELD_REGION_MARGIN_M - offs.min()
        a_hi = axial[1] - WELD_REGION_MARGIN_M - offs.max()
        if a_lo < a_hi:
            break
    else:  # pragma: no cover - the ranges above always leave room
        raise RuntimeError(f"draw {index}: no weld fits in the region")
    weld_axial = _r(rng.uniform(a_lo, a_hi), 5)
    y_p = (-math.sin(yaw), math.cos(yaw))  # the side facing the take-off point (horizontal)
    dist = r + TAKEOFF_TO_SURFACE_M
    center = [_r(-dist * y_p[0], 4), _r(-dist * y_p[1], 4), height]
    hover_d = r + HOVER_FROM_SURFACE_M
    hover = {
        "p_W_R_m": [
            _r(center[0] + hover_d * y_p[0], 4),
            _r(center[1] + hover_d * y_p[1], 4),
            _r(height + HOVER_ABOVE_AXIS_M, 4),
        ],
        "yaw_rad": _r(_wrap(yaw - 0.5 * math.pi)),
    }
    pipe = {
        "center_W_m": center,
        "axis_yaw_rad": yaw,
        "axis_pitch_rad": pitch,
        "diameter_m": d,
        "length_m": length,
    }
    p.update(
        {
            "pipe.diameter_m": d,
            "pipe.length_m": length,
            "pipe.axis_yaw_rad": yaw,
            "pipe.axis_pitch_rad": pitch,
            "pipe.height_m": height,
            "region.passes": passes,
            "region.pass_length_m": pass_len,
            "region.angle_center_deg": center_deg,
            "region.axial_center_m": axial_center,
            "weld.obliquity_rad": _r(tilt),
            "weld.obliquity_azimuth_rad": _r(az),
            "weld.axial_position_m": weld_axial,
        }
    )
    # -- the robot
    rob = {
        "robot.vehicle_mass_scale": _r(u("robot.vehicle_mass_scale")),
        "robot.com_offset_m": [_r(x) for x in u("robot.com_offset_m", 3)],
        "robot.vehicle_inertia_scale": _r(u("robot.vehicle_inertia_scale")),
        "robot.arm_stiffness_scale": [_r(x) for x in u("robot.arm_stiffness_scale", 2)],
        "robot.holder_stiffness_scale": _r(u("robot.holder_stiffness_scale")),
        "robot.thrust_coeff_scale": [_r(x) for x in u("robot.thrust_coeff_scale", 6)],
        "robot.motor_time_constant_scale": _r(u("robot.motor_time_constant_scale")),
        "robot.tip_friction": _r(u("robot.tip_friction")),
    }
    p.update(rob)
    # -- the lab
    lab = {
        "lab.mocap_rate_hz": float(rng.integers(30, 121)),
        "lab.mocap_position_noise_m": _r(u("lab.mocap_position_noise_m")),
        "lab.mocap_attitude_noise_rad": _r(u("lab.mocap_attitude_noise_rad")),
        "lab.mocap_latency_s": _r(u("lab.mocap_latency_s")),
        "lab.mocap_dropout_prob": _r(u("lab.mocap_dropout_prob")),
        "lab.mocap_occlusion_rate_per_s": _r(u("lab.mocap_occlusion_rate_per_s")),
        "lab.wind_mean_m_s": _r(u("lab.wind_mean_m_s"), 4),
        "lab.wind_azimuth_rad": _r(u("lab.wind_azimuth_rad")),
        "lab.wind_gust_std_m_s": _r(u("lab.wind_gust_std_m_s"), 4),
        "lab.ec_weld_ratio": _r(u("lab.ec_weld_ratio"), 4),
        "lab.ec_noise_scale": _r(u("lab.ec_noise_scale"), 4),
        "lab.ec_drift_scale": _r(u("lab.ec_drift_scale"), 4),
    }
    p.update(lab)
    p["sim_seed"] = int(rng.integers(0, 2**31 - 1))

    sc = json.loads(json.dumps(scenario0))  # a deep copy of plain data
    sc["seed"] = p["sim_seed"]
    sc["pipe"] = dict(pipe)
    sc["weld"].update(axial_position_m=weld_axial, normal_yaw_rad=w_yaw, normal_pitch_rad=w_pitch)
    sc["perturbations"].update(
        vehicle_mass_scale=rob["robot.vehicle_mass_scale"],
        vehicle_com_offset_R_m=rob["robot.com_offset_m"],
        vehicle_inertia_scale=rob["robot.vehicle_inertia_scale"],
        thrust_coeff_scale=rob["robot.thrust_coeff_scale"],
        motor_time_constant_scale=rob["robot.motor_time_constant_scale"],
        arm_stiffness_scale=rob["robot.arm_stiffness_scale"],
        holder_stiffness_scale=rob["robot.holder_stiffness_scale"],
        tip_friction=rob["robot.tip_friction"],
    )
    sc["mocap"].update(
        rate_hz=lab["lab.mocap_rate_hz"],
        latency_s=lab["lab.mocap_latency_s"],
        position_noise_m=lab["lab.mocap_position_noise_m"],
        attitude_noise_rad=lab["lab.mocap_attitude_noise_rad"],
        dropout_prob=lab["lab.mocap_dropout_prob"],
        occlusion_rate_per_s=lab["lab.mocap_occlusion_rate_per_s"],
        occlusion_s=0.2,
    )
    sc["wind"].update(
        mean_speed_m_s=lab["lab.wind_mean_m_s"],
        blow_azimuth_rad=lab["lab.wind_azimuth_rad"],
        gust_std_m_s=lab["lab.wind_gust_std_m_s"],
    )
    ec0 = scenario0["ec"]
    sc["ec"].update(
        weld_peak=_r(lab["lab.ec_weld_ratio"] * weld_threshold_u, 4),
        noise=_r(lab["lab.ec_noise_scale"] * float(ec0["noise"])),
        drift_walk_per_sqrt_s=_r(lab["lab.ec_drift_scale"] * float(ec0["drift_walk_per_sqrt_s"])),
    )
    sc["faults"] = []

    mi = json.loads(json.dumps(mission0))
    mi["name"] = f"campaign_s{seed}_d{index}"
    mi["pipe"] = dict(pipe)
    mi["region"] = {"axial_range_m": axial, "angular_range_deg": angles}
    mi["pattern"].update(passes=passes, spacing_m=PASS_SPACING_M, direction="axial")
    mi["approach"].update(hover)
    mi["departure"].update(hover)
    return Draw(seed, index, p, sc, mi)


# ---------------------------------------------------------------------------------------------
# Acceptance (issue 18 item 3) on one draw's result


@dataclass(frozen=True)
class Criterion:
    key: str
    text: str
    holds: Callable[[dict], bool]


def _num(m: dict, key: str) -> float | None:
    v = m.get(key)
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    return float(v) if ok else None


def _le(key: str, lim: float) -> Callable[[dict], bool]:
    return lambda m: (v := _num(m, key)) is not None and v <= lim


CRITERIA: tuple[Criterion, ...] = (
    Criterion("completed", "outcome = completed", lambda m: m.get("outcome") == "completed"),
    Criterion(
        "contact",
        "contact_ratio ≥ 0.98",
        lambda m: (v := _num(m, "contact_ratio")) is not None and v >= 0.98,
    ),
    Criterion(
        "perpendicularity", "perpendicularity_max_deg ≤ 10", _le("perpendicularity_max_deg", 10.0)
    ),
    Criterion(
        "weld_crossings",
        "the weld found in every crossing, no spurious one "
        "(weld_passes_detected = weld_passes_expected)",
        lambda m: (
            m.get("weld_passes_expected") is not None
            and m.get("weld_passes_detected") == m.get("weld_passes_expected")
        ),
    ),
    Criterion("weld_rms", "weld_rms_error_mm ≤ 5", _le("weld_rms_error_mm", 5.0)),
    Criterion(
        "no_strike",
        "no propeller strikes the pipe (min_clearance_mm > 0, truth)",
        lambda m: (v := _num(m, "min_clearance_mm")) is not None and v > 0.0,
    ),
)


def failed_criteria(metrics: dict | None) -> list[str]:
    if metrics is None:
        return [c.key for c in CRITERIA]
    return [c.key for c in CRITERIA if not c.holds(metrics)]


# ---------------------------------------------------------------------------------------------
# One draw's run (a task: locally in a thread, or on a Dask worker)


def draw_files(draw: Draw, stack_text: str) -> dict[str, str]:
    """The texts a run needs: the scenario, the mission, the base stack config, draw.json."""
    head = f"# tools/experiments --random 1 --seed {draw.seed} --draw {draw.index}\n"
    return {
        "scenario.yaml": head
        + yaml.safe_dump({"kind": "scenario", **draw.scenario}, sort_keys=False),
        "mission.yaml": head + yaml.safe_dump(draw.mission, sort_keys=False),
        "stack_base.yaml": stack_text,
        "draw.json": json.dumps(
            {"seed": draw.seed, "index": draw.index, "params": draw.params}, indent=1
        )
        + "\n",
    }


def _run_cmd(cmd: list[str], cwd: Path, log: Path, timeout_s: float, grace_s: float = 30.0):
    """Runs ``cmd`` in its own session (a time-out ends its whole process group: SIGINT, then
    SIGKILL after ``grace_s``). Returns (exit code, timed out)."""
    with log.open("w") as f:
        proc = subprocess.Popen(
            cmd, cwd=cwd, stdout=f, stderr=subprocess.STDOUT, start_new_session=True
        )
        _RUNNING.add(proc)
        try:
            return proc.wait(timeout=timeout_s), False
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            return proc.returncode, True
        except BaseException:  # interrupted: stop the run and its children, then re-raise
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=grace_s)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            raise
        finally:
            _RUNNING.discard(proc)


# the runs under way in this process (their own sessions: Ctrl-C does not reach them)
_RUNNING: set[subprocess.Popen] = set()
_STOP = threading.Event()  # set when interrupted: no draw starts another step


def interrupt_running() -> None:
    """SIGINT to every run under way (``flightstack sitl`` stops its two processes cleanly)."""
    _STOP.set()
    for proc in list(_RUNNING):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)


def _refusal(log: Path) -> str:
    lines = [s for s in log.read_text(errors="replace").splitlines() if s.strip()]
    for s in reversed(lines):
        if s.startswith("flightstack plan:"):
            return s.removeprefix("flightstack plan:").strip()
    return lines[-1] if lines else "no output"


def min_clearance_mm(truth_csv: Path) -> float | None:
    """The smallest propeller-disc to pipe-surface distance of the run's ground truth."""
    from .sitl_log import read_truth_csv

    if not truth_csv.exists():
        return None
    names, _, rows = read_truth_csv(truth_csv)
    if "clearance_m" not in names or rows.size == 0:
        return None
    return float(np.min(rows[:, names.index("clearance_m")]) * 1e3)


def run_draw(task: dict, folder: Path, repo: Path = REPO) -> dict:
    """Plans and flies one draw in ``folder`` (from the repository ``repo``): ``task`` holds
    ``name``, ``files`` (:func:`draw_files`), ``duration`` (simulated s, None: sitl's
    default) and ``timeout`` (wall s per step). Returns the draw's result (plain data)."""
    t0 = time.monotonic()
    folder = folder.resolve()
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in task["files"].items():
        (folder / name).write_text(text)
    stack = yaml.safe_load(task["files"]["stack_base.yaml"])
    stack["mission"]["mission_file"] = str((folder / "mission.yaml").resolve())
    # The flight plans the same mission again at start-up (the planner is seeded: the same
    # plan). Flying plan.traj.csv itself (mission.plan_file) is what the tool should do, but
    # the reference player's compiled kernel rejects a trajectory read from a file (read-only
    # arrays: TypeError at every tick), so the file is the planner's verdict and record.
    stack["mission"]["plan_file"] = ""
    (folder / "stack.yaml").write_text(yaml.safe_dump(stack, sort_keys=False))
    py = sys.executable
    res: dict[str, Any] = {"name": task["name"], "status": "error", "reason": "", "metrics": None}
    plan_cmd = [
        py,
        "-m",
        "flightstack.cli",
        "plan",
        "--mission",
        str(folder / "mission.yaml"),
        "--out",
        str(folder / "plan.traj.csv"),
        "--config",
        str(folder / "stack.yaml"),
    ]
    if task.get("no_plan_check"):
        plan_cmd.append("--no-check")
    tp = time.monotonic()
    rc, late = _run_cmd(plan_cmd, repo, folder / "plan.log", task["timeout"])
    res["plan_wall_s"] = time.monotonic() - tp
    if late or rc not in (0, 1):
        res["reason"] = (
            f"planner timed out after {task['timeout']:g} s"
            if late
            else f"planner exit {rc}: {_refusal(folder / 'plan.log')}"
        )
    elif _STOP.is_set():
        res["reason"] = "interrupted"
    elif rc == 1:
        res.update(status="refused", reason=_refusal(folder / "plan.log"))
    else:
        run_dir = folder / "run"
        cmd = [
            py,
            "-m",
            "flightstack.cli",
            "sitl",
            "--scenario",
            str(folder / "scenario.yaml"),
            "--out",
            str(run_dir),
            "--config",
            str(folder / "stack.yaml"),
        ]
        if task.get("duration") is not None:
            cmd += ["--duration", str(task["duration"])]
        rc, late = _run_cmd(cmd, repo, folder / "console.log", task["timeout"])
        res["exit_code"] = rc
        metrics = None
        with contextlib.suppress(OSError, ValueError):
            metrics = json.loads((run_dir / "metrics.json").read_text())
        if metrics is None:
            res["reason"] = ("sitl timed out" if late else f"sitl exit {rc}") + ", no metrics.json"
        else:
            metrics["min_clearance_mm"] = min_clearance_mm(run_dir / "truth.csv")
            failed = failed_criteria(metrics)
            res.update(
                status="passed" if not failed else "failed",
                metrics=metrics,
                failed=failed,
                reason=", ".join(failed),
            )
    res["wall_s"] = time.monotonic() - t0
    (folder / "result.json").write_text(json.dumps(res, indent=1) + "\n")
    return res


def _pack(folder: Path) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        tar.add(folder, arcname=".")
    return buf.getvalue()


def run_draw_packed(task: dict) -> tuple[dict, bytes, str]:
    """The cluster task: :func:`run_draw` in a temporary folder of the worker, from the
    repository this module was imported from; returns the result, the folder as a tar.gz and
    the worker's host name."""
    import socket

    tmp = Path(tempfile.mkdtemp(prefix="othex-campaign-"))
    try:
        res = run_draw(task, tmp / task["name"])
        return res, _pack(tmp / task["name"]), socket.gethostname()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def unpack(data: bytes, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(folder, filter="data")


def run_locally(tasks: list[dict], out: Path, jobs: int, log=print) -> tuple[list[dict], int]:
    results = []
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futs = {pool.submit(run_draw, t, out / t["name"]): t for t in tasks}
        try:
            for f in as_completed(futs):
                results.append(f.result())
                log(_progress(results[-1], len(results), len(tasks)))
        except KeyboardInterrupt:
            for f in futs:
                f.cancel()
            interrupt_running()
            raise
    return results, jobs


def run_on_cluster(tasks: list[dict], out: Path, address: str, log=print):
    """Each task on the Dask scheduler at ``address`` (``tcp://HOST:8786``, or a
    ``distributed.LocalCluster``); the folders come back into ``out``. Returns the results
    and the number of workers."""
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as e:  # pragma: no cover - the optional extra is missing
        raise RuntimeError("--cluster needs Dask: pip install '.[cluster]'") from e
    with Client(address) as client:
        workers = len(client.scheduler_info()["workers"])
        log(f"campaign: {workers} worker(s) at {address}")
        futs = client.map(run_draw_packed, tasks, pure=False)
        results = []
        for fut in dask_completed(futs):
            res, data, host = fut.result()
            unpack(data, out / res["name"])
            res["worker"] = host
            (out / res["name"] / "result.json").write_text(json.dumps(res, indent=1) + "\n")
            results.append(res)
            log(_progress(res, len(results), len(tasks)))
    return results, workers


def _progress(res: dict, k: int, n: int) -> str:
    m = res.get("metrics") or {}
    what = res["status"]
    if m:
        what += f" ({m.get('outcome')}, contact {_f(m.get('contact_ratio'), '{:.4f}')})"
    if res.get("reason"):
        what += f": {res['reason'][:200]}"
    return f"campaign: [{k}/{n}] {res['name']}: {what} in {res['wall_s']:.0f} s"


# ---------------------------------------------------------------------------------------------
# The report


def replay_command(seed: int, index: int) -> str:
    return f"tools/experiments --random 1 --seed {seed} --draw {index}"


def _f(v: Any, fmt: str = "{:.3g}") -> str:
    if v is None:
        return "–"
    if isinstance(v, list):
        return "[" + ", ".join(_f(x, fmt) for x in v) + "]"
    if isinstance(v, float):
        return fmt.format(v)
    return str(v)


def render(draws: dict[int, Draw], results: dict[int, dict], header: dict) -> str:
    flown = sorted(k for k, r in results.items() if r["status"] in ("passed", "failed"))
    refused = sorted(k for k, r in results.items() if r["status"] == "refused")
    errors = sorted(k for k, r in results.items() if r["status"] == "error")
    planned = sorted(set(flown) | set(errors))
    n = len(planned)
    lines = [f"# Randomized campaign: seed {header['seed']}, {len(results)} draw(s)", ""]
    lines += [
        f"- command: `{header['command']}`",
        f"- created: {header['created']}",
        f"- where: {header['where']}",
        "",
    ]
    lines += [
        f"Planned {n} of {len(results)}; refused by the planner {len(refused)} (apart); "
        f"of the planned, {len(errors)} ended without metrics (counted as failing).",
        "",
    ]
    lines += ["| criterion (issue 18 item 3) | draws meeting it | rate |", "|---|---|---|"]
    ok_all = 0
    for c in CRITERIA:
        k = sum(1 for i in planned if c.key not in failed_criteria(results[i].get("metrics")))
        lines.append(
            f"| {c.text} | {k}/{n} | {100.0 * k / n:.0f} % |" if n else f"| {c.text} | 0/0 | – |"
        )
    ok_all = sum(1 for i in planned if not failed_criteria(results[i].get("metrics")))
    lines.append(
        f"| **all of them** | **{ok_all}/{n}** | **{(100.0 * ok_all / n) if n else 0:.0f} %** |"
    )
    thr = header.get("throughput")
    if thr:
        lines += [
            "",
            f"Throughput: {thr['runs']} run(s) in {thr['wall_s']:.0f} s wall: "
            f"{thr['runs_per_hour']:.2f} runs/hour, {thr['runs_per_hour_per_worker']:.2f} "
            f"runs/hour per worker ({thr['workers']} worker(s)); a planned draw "
            f"{thr['mean_flown_wall_s']:.0f} s, a refused one "
            f"{thr['mean_refused_wall_s']:.0f} s on average.",
        ]
    lines += [
        "",
        "## Draws",
        "",
        "| draw | status | outcome | contact | perp. max ° | crossings | weld RMS mm "
        "| clearance mm | D m | L m | pitch ° | region ° | MoCap Hz | noise mm/° "
        "| wind m/s | gust | weld/thr | failing |",
        "|" + "---|" * 18,
    ]
    for k in sorted(results):
        r, p = results[k], draws[k].params
        m = r.get("metrics") or {}
        lines.append(
            f"| {k} | {r['status']} | {m.get('outcome', '–')} "
            f"| {_f(m.get('contact_ratio'), '{:.4f}')} "
            f"| {_f(m.get('perpendicularity_max_deg'), '{:.1f}')} "
            f"| {m.get('weld_passes_detected', '–')}/{m.get('weld_passes_expected', '–')} "
            f"| {_f(m.get('weld_rms_error_mm'), '{:.1f}')} "
            f"| {_f(m.get('min_clearance_mm'), '{:.0f}')} "
            f"| {p['pipe.diameter_m']:.2f} | {p['pipe.length_m']:.2f} "
            f"| {math.degrees(p['pipe.axis_pitch_rad']):.1f} | {p['region.angle_center_deg']:.0f} "
            f"| {p['lab.mocap_rate_hz']:.0f} | {1e3 * p['lab.mocap_position_noise_m']:.1f}/"
            f"{math.degrees(p['lab.mocap_attitude_noise_rad']):.1f} | {p['lab.wind_mean_m_s']:.1f} "
            f"| {p['lab.wind_gust_std_m_s']:.1f} | {p['lab.ec_weld_ratio']:.2f} "
            f"| {r.get('reason', '')[:160] if r['status'] != 'passed' else ''} |"
        )
    if refused:
        lines += ["", "## Refused by the planner", ""]
        lines += [f"- draw {k}: {results[k]['reason']}" for k in refused]

    def badness(k: int) -> tuple:
        m = results[k].get("metrics") or {}
        return (-len(failed_criteria(m or None)), _num(m, "contact_ratio") or 0.0)

    worst = sorted(planned, key=badness)[:5]
    worst = [k for k in worst if failed_criteria(results[k].get("metrics"))] or worst[:1]
    lines += ["", "## Worst draws", ""]
    for k in worst:
        r = results[k]
        lines += [
            f"### draw {k}: {r['status']} ({r.get('reason') or 'all criteria met'})",
            "",
            f"replay: `{replay_command(draws[k].seed, k)}`",
            "",
        ]
        m = r.get("metrics") or {}
        if m:
            keys = (
                "outcome",
                "contact_ratio",
                "max_gap_mm",
                "perpendicularity_max_deg",
                "perpendicularity_p95_deg",
                "weld_passes_detected",
                "weld_passes_expected",
                "weld_rms_error_mm",
                "ee_tracking_rms_mm",
                "min_clearance_mm",
                "sim_time_s",
            )
            lines.append("metrics: " + ", ".join(f"{x} {_f(m.get(x))}" for x in keys))
            lines.append("")
        lines.append("parameters: " + ", ".join(f"{x} {_f(v)}" for x, v in draws[k].params.items()))
        lines.append("")
    lines += [
        "",
        "Replay any draw K of seed S: `tools/experiments --random 1 --seed S --draw K`, or "
        "`tools/experiments --replay DIR/draw-K` (its folder).",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# The command


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tools/experiments --random",
        description="The randomized robustness campaign (docs/campaign.md): N scenario + "
        "mission pairs drawn from documented ranges, planned by the stack's planner, flown in "
        "lockstep SITL: campaign.md and campaign.json.",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--random", type=int, metavar="N", help="draws 0..N-1 of --seed")
    g.add_argument("--replay", type=Path, metavar="DRAW_DIR", help="fly a draw's folder again")
    g.add_argument(
        "--report-campaign",
        type=Path,
        metavar="DIR",
        help="no runs: rebuild DIR/campaign.md from the draws' folders in DIR",
    )
    p.add_argument("--seed", type=int, default=1, help="campaign seed (default 1)")
    p.add_argument(
        "--draw",
        type=int,
        default=None,
        metavar="K",
        help="with --random 1: draw K of --seed alone (the replay of a draw)",
    )
    p.add_argument("--jobs", type=int, default=1, help="draws at a time on this machine")
    p.add_argument(
        "--cluster",
        default=None,
        metavar="tcp://HOST:8786",
        help="run every draw on this Dask scheduler instead",
    )
    p.add_argument("--out", type=Path, default=None, help="default runs/campaign-<time>")
    p.add_argument("--duration", type=float, default=None, help="simulated s per run at most")
    p.add_argument("--timeout", type=float, default=3600.0, help="wall s per step of a draw")
    p.add_argument(
        "--no-plan-check",
        action="store_true",
        help="plan without the control-aware closed-loop check (a quick look: the check "
        "refuses draws the stack would not fly well; the campaign's figures need it)",
    )
    p.add_argument("--dry-run", action="store_true", help="write the draws' files, fly nothing")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = make_parser().parse_args(argv)
    if args.jobs < 1 or args.seed < 0 or (args.random is not None and args.random < 1):
        print("experiments: --random N and --jobs need N >= 1, --seed >= 0", file=sys.stderr)
        return 2
    if args.report_campaign is not None:
        try:
            print(report_from_folders(args.report_campaign))
        except (OSError, ValueError, KeyError) as e:
            print(f"experiments: {e}", file=sys.stderr)
            return 2
        return 0
    base = base_files()
    if args.replay is not None:
        try:
            info = json.loads((args.replay / "draw.json").read_text())
            seed, indices = int(info["seed"]), [int(info["index"])]
        except (OSError, ValueError, KeyError) as e:
            print(f"experiments: {args.replay}: not a draw's folder: {e}", file=sys.stderr)
            return 2
        again = make_draw(seed, indices[0], base)
        if json.loads(json.dumps(again.params)) != info["params"]:
            print(
                f"experiments: {args.replay}: the draw's parameters are not those this "
                "version draws (other code or ranges): not the same draw",
                file=sys.stderr,
            )
            return 2
    elif args.draw is not None:
        if args.random != 1 or args.draw < 0:
            print("experiments: --draw K replays one draw: give --random 1", file=sys.stderr)
            return 2
        seed, indices = args.seed, [args.draw]
    else:
        seed, indices = args.seed, list(range(args.random))
    out = args.out or Path("runs") / f"campaign-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    stack_text = (REPO / BASE_STACK).read_text()
    draws = {k: make_draw(seed, k, base) for k in indices}
    tasks = [
        {
            "name": d.name,
            "files": draw_files(d, stack_text),
            "duration": args.duration,
            "timeout": args.timeout,
            "no_plan_check": args.no_plan_check,
        }
        for d in draws.values()
    ]
    if args.dry_run:
        for t in tasks:
            (out / t["name"]).mkdir(exist_ok=True)
            for name, text in t["files"].items():
                (out / t["name"] / name).write_text(text)
        print(f"experiments: wrote {len(tasks)} draw(s) in {out}")
        return 0
    where = f"Dask scheduler {args.cluster}" if args.cluster else f"local, {args.jobs} at a time"
    print(f"campaign: {len(tasks)} draw(s) of seed {seed}, {where}, in {out}", flush=True)
    header = {
        "seed": seed,
        "draws": indices,
        "created": time.strftime("%Y-%m-%d %H:%M:%S"),
        "where": where,
        "command": " ".join(["tools/experiments", *argv]),
        "throughput": None,
    }
    done: list[dict] = []

    def log(line: str) -> None:  # after each draw: its line, and the report so far
        print(line, flush=True)
        done[:] = [json.loads(f.read_text()) for f in sorted(out.glob("draw-*/result.json"))
                   if f.parent.name in names]  # fmt: skip
        if done:
            write_report(out, draws, done, header)

    names = {t["name"] for t in tasks}
    t0 = time.monotonic()
    try:
        if args.cluster:
            results, workers = run_on_cluster(tasks, out, args.cluster, log)
        else:
            results, workers = run_locally(tasks, out, args.jobs, log)
    except KeyboardInterrupt:
        print("campaign: interrupted", file=sys.stderr)
        return 130
    except RuntimeError as e:
        print(f"experiments: {e}", file=sys.stderr)
        return 2
    wall = time.monotonic() - t0
    header["throughput"] = throughput(results, wall, workers)
    md = write_report(out, draws, results, header)
    print(md)
    print(f"campaign: wrote {out}/campaign.md and campaign.json")
    return 0 if all(r["status"] in ("passed", "refused") for r in results) else 1


def write_report(out: Path, draws: dict[int, Draw], results: Sequence[dict], header: dict) -> str:
    """``out/campaign.md`` and ``out/campaign.json`` over ``results`` (those done so far)."""
    by_index = {int(r["name"].split("-")[1]): r for r in results}
    md = render(draws, by_index, header)
    (out / "campaign.md").write_text(md + "\n")
    doc = {
        **header,
        "ranges": {k: list(v) for k, v in RANGES.items()},
        "results": [
            {**by_index[k], "params": draws[k].params, "replay": replay_command(draws[k].seed, k)}
            for k in sorted(by_index)
        ],
    }
    (out / "campaign.json").write_text(json.dumps(doc, indent=1) + "\n")
    return md


def report_from_folders(out: Path) -> str:
    """The report rebuilt from the draws' folders in ``out`` (``draw.json``, ``result.json``):
    a campaign stopped early, or folders gathered from several runs. The throughput is then
    the draws' own wall times run one after the other (one worker)."""
    draws, results = {}, []
    for f in sorted(out.glob("draw-*/result.json")):
        info = json.loads((f.parent / "draw.json").read_text())
        res = json.loads(f.read_text())
        k = int(res["name"].split("-")[1])
        draws[k] = Draw(int(info["seed"]), k, info["params"], {}, {})
        results.append(res)
    if not results:
        raise ValueError(f"{out}: no draw-*/result.json")
    seeds = sorted({d.seed for d in draws.values()})
    header = {
        "seed": seeds[0] if len(seeds) == 1 else seeds,
        "draws": sorted(draws),
        "created": time.strftime("%Y-%m-%d %H:%M:%S"),
        "where": f"rebuilt from the draws' folders in {out}",
        "command": f"tools/experiments --report-campaign {out}",
        "throughput": throughput(results, sum(r["wall_s"] for r in results), 1),
    }
    return write_report(out, draws, results, header)


def throughput(results: Sequence[dict], wall_s: float, workers: int) -> dict:
    flown = [r["wall_s"] for r in results if r["status"] != "refused"]
    refused = [r["wall_s"] for r in results if r["status"] == "refused"]
    rph = len(results) / wall_s * 3600.0 if wall_s > 0 else 0.0
    return {
        "runs": len(results),
        "wall_s": wall_s,
        "workers": workers,
        "runs_per_hour": rph,
        "runs_per_hour_per_worker": rph / max(1, workers),
        "mean_flown_wall_s": float(np.mean(flown)) if flown else 0.0,
        "mean_refused_wall_s": float(np.mean(refused)) if refused else 0.0,
    }


if __name__ == "__main__":
    sys.exit(main())
