#!/usr/bin/env python3
"""Planner benchmark: planning time of the paper's case, against one simulated second of the
nominal closed loop measured in the same run.

The paper's case is config/missions/pipe_weld.yaml: the 0.4 m x 0.5 m pipe, a raster of 4
axial passes crossing a girth weld, ~110 s of contact (the paper planned its 110 s in ~9 s).
Each round plans it from scratch (path, global redundancy resolution, free-space motions,
timing, validation of every knot, the control-aware closed-loop check); the figures are the
median and the best of the rounds, with the time of every stage.

Baselines, same run: the wall time of one second of the check's closed loop on its Python
reference (the stack's laws at the check's control rate on the nominal elastic plant, no
fast-forward, ``kernels=False``) on a hover, so the planning time reads as "so many simulated
seconds"; and ``calib_us`` (_common.calib_us), the yardstick every benchmark shares.

The planner runs serially (its default); ``--parallel`` measures the check forked beside the
validation instead.

Usage: python tools/bench/planner.py [--rounds N] [--mission PATH] [--parallel]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))

from _common import calib_us, report

from flightstack.config.control import load_control
from flightstack.config.mission import load_mission
from flightstack.config.robot import load_robot
from flightstack.control.params import control_params
from flightstack.model.arm import ee_pose_W
from flightstack.model.elastic import motor_side_joints
from flightstack.model.planar import arm_gravity_torque, arm_plane
from flightstack.model.robot_model import build_model
from flightstack.model.so3 import rot_to_quat
from flightstack.planning import check as chk
from flightstack.planning.pipe import Pipe
from flightstack.planning.planner import Planner
from flightstack.reference.trajectory import Trajectory

TARGET_PLAN_S = 1.0


def sim_second_s(model, control, mission, seconds: float = 10.0) -> float:
    """Wall time of one simulated second of the check's closed loop (a hover, no skipping)."""
    q = np.array([1.6, -0.3])
    R = np.eye(3)
    q_s = motor_side_joints(model, q, arm_gravity_torque(arm_plane(model), R, q))
    n = int(seconds * 100) + 1
    p = np.array([0.5, 0.0, 1.5])
    p_E, R_E = ee_pose_W(model, p, R, q)
    one, z3 = np.ones((n, 1)), np.zeros((n, 3))
    traj = Trajectory(
        t_s=np.linspace(0, seconds, n), p_W_R=one * p, v_W_R=z3, a_W_R=z3,
        q_W_R=one * rot_to_quat(R), omega_R=z3, domega_R=z3, q_arm=one * q_s,
        dq_arm=np.zeros((n, 2)), p_W_E=one * p_E, q_W_E=one * rot_to_quat(R_E),
        q_W_I=one * [1.0, 0, 0, 0], in_contact=np.zeros(n, bool), segment=np.zeros(n, int),
    )  # fmt: skip
    pp = mission.pipe
    pipe = Pipe.from_survey(
        pp.center_W_m, pp.axis_yaw_rad, pp.axis_pitch_rad, pp.diameter_m, pp.length_m
    )
    cc = mission.planner.check
    t0 = time.perf_counter()
    chk.simulate(
        model, control_params(control), pipe, 0.3, traj, q, cc.control_rate_hz,
        cc.physics_rate_hz, False, np.array([], int), np.array([0]), kernels=False,
    )  # fmt: skip
    return (time.perf_counter() - t0) / seconds


def plan_once(model, robot, control, mission, run_check=True, parallel=False):
    stamps: list[tuple[str, float]] = []
    t0 = time.perf_counter()
    plan = Planner(
        model,
        robot,
        control,
        mission,
        lambda s: stamps.append((s, time.perf_counter() - t0)),
        parallel=parallel,
    ).plan(run_check=run_check)
    return plan, time.perf_counter() - t0, stamps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--mission", default=str(ROOT / "config/missions/pipe_weld.yaml"))
    ap.add_argument(
        "--parallel",
        action="store_true",
        help="run the check in a forked child beside the validation (Planner(parallel=True))",
    )
    args = ap.parse_args()
    robot = load_robot(ROOT / "config/robot/othex.yaml")
    model = build_model(robot)
    control = load_control(ROOT / "config/stack.yaml")
    mission = load_mission(args.mission)

    plan_once(model, robot, control, mission)  # warm-up (imports, caches)
    base, full, nocheck, stage, calib = [], [], [], {}, []
    for _ in range(args.rounds):
        calib.append(calib_us())
        base.append(sim_second_s(model, control, mission))
        plan, dt, stamps = plan_once(model, robot, control, mission, parallel=args.parallel)
        full.append(dt)
        nocheck.append(plan_once(model, robot, control, mission, run_check=False)[1])
        names = [s.split(":")[0] for s, _ in stamps] + ["end"]
        times = [t for _, t in stamps] + [dt]
        for i in range(len(stamps)):
            stage.setdefault(names[i], []).append(times[i + 1] - times[i])
    s = plan.summary
    med, best = statistics.median(full), min(full)
    sim_s = statistics.median(base)
    rows = [
        ("plan time, median (full pipeline)", med, "s"),
        ("plan time, best", best, "s"),
        ("plan time without the check, median", statistics.median(nocheck), "s"),
    ]
    rows += [(f"  stage: {n}", statistics.median(v), "s") for n, v in stage.items()]
    rows += [
        ("baseline: one closed-loop simulated second", 1e3 * sim_s, "ms"),
        ("plan time / baseline", med / sim_s, "sim-s"),
        ("calib_us (stock filterpy UKF step)", statistics.median(calib), "us"),
        ("plan time / calib_us", med / (statistics.median(calib) * 1e-6), "calib"),
        (
            "check: simulated / fast-forwarded",
            s["check_simulated_s"],
            f"s / {s['check_skipped_s']:.0f} s",
        ),
        ("trajectory duration", s["duration_s"], "s"),
        ("contact duration", s["contact_s"], "s"),
        ("min input margin (planned)", s["min_input_margin"], ""),
        ("min input margin (predicted)", s["predicted_min_input_margin"], ""),
        ("worst perpendicularity (planned or predicted)", s["worst_perpendicularity_deg"], "deg"),
        ("min vehicle clearance", 1e3 * s["min_clearance_m"], "mm"),
    ]
    result = {
        "plan_time_s": round(med, 4),
        "plan_time_best_s": round(best, 4),
        "plan_time_without_check_s": round(statistics.median(nocheck), 4),
        "contact_duration_s": round(s["contact_s"], 3),
        "min_input_margin": round(s["min_input_margin"], 4),
        "predicted_min_input_margin": round(s["predicted_min_input_margin"], 4),
        "worst_perpendicularity_deg": round(s["worst_perpendicularity_deg"], 3),
        "baseline_sim_second_s": round(sim_s, 5),
        "plan_time_in_sim_seconds": round(med / sim_s, 2),
        "calib_us": round(statistics.median(calib), 1),
        "plan_time_in_calib": round(med / (statistics.median(calib) * 1e-6), 0),
        "check_simulated_s": round(s["check_simulated_s"], 2),
        "target_plan_time_s": TARGET_PLAN_S,
        "target_met": bool(med <= TARGET_PLAN_S),
        "rounds": args.rounds,
        "parallel": args.parallel,
    }
    report(f"planner benchmark: {Path(args.mission).name} ({args.rounds} rounds)", rows, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
