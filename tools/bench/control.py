#!/usr/bin/env python3
"""Control benchmark: cost of one 500 Hz control cycle and of one arm step, against a plain
numpy 6x6 solve measured in the same run.

Figures (each call timed on its own, the figures interleaved in rounds; median and p99):

- control step: the ``controller`` task's ``step`` on an in-memory bus (read four topics,
  stale checks, attitude + displaced position laws, allocation, anti-windup, publish
  ``wrench`` and ``motors/cmd``), the figure the executive's budget is about;
- the pure laws + allocation (``VehicleController.step``) with the arm still (cached arm
  terms), with the arm moving (the terms recomputed every cycle: the worst case), and with a
  saturating demand (the integrals wound up: the prioritised QP every cycle);
- allocation alone, feasible and saturated (the prioritised box QP), and the model's
  ``allocate`` on the feasible case for comparison;
- arm step: the ``arm_control`` task's ``step``, and the law alone.

Usage: python tools/bench/control.py [--samples N]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))

from _common import pct, report

from flightstack.config.control import load_control
from flightstack.config.robot import load_robot
from flightstack.control import VehicleController, VehicleRef, control_params
from flightstack.control.arm import ArmJointLaw
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.core.msgs import ArmState, EePose, Reference, State
from flightstack.model.allocation import allocate, priority_weights
from flightstack.model.arm import ee_pose_W
from flightstack.model.dynamics import static_wrench
from flightstack.model.robot_model import build_model
from flightstack.model.so3 import rot_from_rpy, rot_to_quat
from flightstack.tasks.arm_control import ArmControlTask
from flightstack.tasks.controller import ControllerTask

TARGET_CONTROL_MEDIAN_US = 80.0


def _nothing() -> None:
    pass


def interleaved_samples_us(
    fns: dict, n: int, chunk: int = 100, before_chunk: dict | None = None
) -> dict[str, np.ndarray]:
    """Cost (us) of each of ``n`` calls of every function, timed call by call, in rounds of
    ``chunk`` calls per function: a change of machine load hits every figure alike, so the
    ratios to the baseline stay meaningful on a shared machine. ``before_chunk[name]``, if
    given, runs untimed before each round of ``name`` (and before its warm-up)."""
    before_chunk = before_chunk or {}
    for name, fn in fns.items():  # warm-up
        before_chunk.get(name, _nothing)()
        for _ in range(200):
            fn()
    out = {name: np.empty(n) for name in fns}
    clock = time.perf_counter_ns
    for start in range(0, n, chunk):
        stop = min(start + chunk, n)
        for name, fn in fns.items():
            before_chunk.get(name, _nothing)()
            buf = out[name]
            for k in range(start, stop):
                t0 = clock()
                fn()
                buf[k] = (clock() - t0) * 1e-3
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=5000)
    args = ap.parse_args()
    n = args.samples

    model = build_model(load_robot(ROOT / "config" / "robot" / "othex.yaml"))
    cfg = load_control(ROOT / "config" / "stack.yaml")
    params = control_params(cfg)

    # A flight condition with every term active: tilted, moving, arm forward, small errors.
    R = rot_from_rpy(np.array([0.05, -0.08, 0.6]))
    q_arm = np.array([1.0, 0.5])
    p_R = np.array([0.2, -0.1, 1.0])
    p_E, _ = ee_pose_W(model, p_R, R, q_arm)
    ref = VehicleRef(
        R_W_R=rot_from_rpy(np.array([0.06, -0.07, 0.61])),
        v_W_R=np.array([0.1, 0.0, 0.05]),
        a_W_R=np.array([0.2, -0.1, 0.0]),
        omega_R=np.array([0.0, 0.05, 0.1]),
        domega_R=np.array([0.0, 0.1, 0.0]),
        p_W_E=p_E + 0.004,
        R_W_I=rot_from_rpy(np.array([0.0, 1.2, 0.0])),
        in_contact=True,
        q_arm=q_arm,
        dq_arm=np.array([0.1, 0.0]),
    )
    omega, v_R, v_E = np.array([0.01, 0.04, 0.09]), np.array([0.09, 0.01, 0.05]), np.zeros(3)
    ctl = VehicleController(model, params)
    # The inputs are fixed (no plant closes the loop), so the integrals and the disturbance
    # observer would wind up until every cycle saturates (the QP path): the controllers are
    # reset before each round of 100 cycles (untimed, ``restart``), and two references
    # mirrored about the state (errors of opposite signs) are alternated. The nominal
    # figures are checked to have stayed feasible.
    ref_b = replace(ref, R_W_R=rot_from_rpy(np.array([0.04, -0.09, 0.59])), p_W_E=p_E - 0.004)
    refs, k_ref = (ref, ref_b), [0]

    def law_still():
        k_ref[0] ^= 1
        ctl.step(0.002, R, omega, v_R, p_E, v_E, q_arm, refs[k_ref[0]])

    # 0.5 m of error along x_W on top of a wound-up integral: beyond the propellers' reach
    ctl_sat = VehicleController(model, params)
    ctl_sat.position.state.sigma_W[0] = params.position.sigma_max_m_s[0]
    ref_sat = replace(ref, p_W_E=p_E + np.array([0.5, 0.0, 0.0]))

    def law_saturated():
        ctl_sat.step(0.002, R, omega, v_R, p_E, v_E, q_arm, ref_sat)

    moving = [q_arm + np.array([1e-3 * k, 0.0]) for k in range(2)]
    k_mov = [0]

    def law_moving():
        k_mov[0] ^= 1
        ctl.step(0.002, R, omega, v_R, p_E, v_E, moving[k_mov[0]], refs[k_mov[0]])

    # The controller task on an in-memory bus, fed once (Latest keeps the newest value).
    bus = InMemoryBus()
    task = ControllerTask(TaskTiming(rate_hz=500, budget_us=500, order=0), model, cfg)
    task.setup(TaskBus(bus, task))
    arm_task = ArmControlTask(TaskTiming(rate_hz=200, budget_us=500, order=1), model, cfg)
    feed = {t: bus.publisher(t) for t in ("state", "ee", "ref", "arm/state")}
    arm_task.setup(TaskBus(bus, arm_task))
    q_W_R = rot_to_quat(R)
    q_motor = model.J_AM_inv @ q_arm
    t_now = [10.0]

    def publish_inputs(t):
        feed["state"].publish(
            State(t, t, p_W_R=p_R, v_W_R=v_R, q_W_R=q_W_R, omega_R=omega, healthy=True)
        )
        feed["ee"].publish(EePose(t, t, p_W_E=p_E, q_W_E=q_W_R, v_W_E=v_E))
        feed["arm/state"].publish(ArmState(t, t, q_motor=q_motor, ok=True))
        feed["ref"].publish(
            Reference(
                t,
                t,
                p_W_R=p_R,
                v_W_R=ref.v_W_R,
                a_W_R=ref.a_W_R,
                q_W_R=rot_to_quat(ref.R_W_R),
                omega_R=ref.omega_R,
                domega_R=ref.domega_R,
                q_arm=q_arm,
                dq_arm=ref.dq_arm,
                p_W_E=ref.p_W_E,
                q_W_E=q_W_R,
                q_W_I=rot_to_quat(ref.R_W_I),
                in_contact=True,
            )
        )

    publish_inputs(t_now[0])

    # Steps at a fixed time 1 ms after the inputs: they stay fresh, so every call takes the
    # nominal path (dt then clamps to half a period, which costs the same).
    def task_step():
        task.step(t_now[0] + 0.001)

    def arm_task_step():
        arm_task.step(t_now[0] + 0.001)

    arm_law = ArmJointLaw.from_model(params.arm, model)

    def arm_law_step():
        arm_law.command(q_arm, ref.dq_arm, q_motor)

    feasible = static_wrench(model, R, q_arm) + np.array([0.3, -0.2, 0.5, 0.02, -0.01, 0.01])
    saturated = static_wrench(model, R, q_arm) + np.array([9.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    W = priority_weights(model)
    A, b = np.array(model.A), feasible.copy()

    saturated_rounds = {"law": 0, "task": 0}

    def restart(name: str, c: VehicleController):
        def run() -> None:
            saturated_rounds[name] += c.saturated
            c.reset()

        return run

    figures = interleaved_samples_us(
        {
            "baseline: numpy 6x6 solve": lambda: np.linalg.solve(A, b),
            "control step (controller task)": task_step,
            "laws + allocation, arm still": law_still,
            "laws + allocation, arm moving": law_moving,
            "laws + allocation, saturated": law_saturated,
            "allocation, feasible": lambda: ctl.allocator.allocate(feasible),
            "allocation, saturated": lambda: ctl.allocator.allocate(saturated),
            "model.allocate, feasible": lambda: allocate(model, feasible, W),
            "arm step (arm_control task)": arm_task_step,
            "arm law alone": arm_law_step,
        },
        n,
        before_chunk={
            "control step (controller task)": restart("task", task.ctl),
            "laws + allocation, arm still": restart("law", ctl),
        },
    )
    assert ctl.allocator.allocate(saturated).saturated
    assert not ctl.allocator.allocate(feasible).saturated
    assert task.flags == 0 and arm_task.flags == 0  # the timed paths were the nominal ones
    assert saturated_rounds == {"law": 0, "task": 0}, saturated_rounds
    assert not ctl.saturated and not task.ctl.saturated and ctl_sat.saturated
    base = float(np.median(figures["baseline: numpy 6x6 solve"]))
    rows = []
    for name, s in figures.items():
        med = float(np.median(s))
        rows.append((f"{name}: median", med, "us"))
        rows.append((f"{name}: p99", pct(s, 99), "us"))
        rows.append((f"{name}: median / baseline", med / base, "x"))
    ctl_s = figures["control step (controller task)"]
    result = {
        "bench": "control",
        "samples": n,
        "baseline_solve6_median_us": round(base, 2),
        "control_step_median_us": round(float(np.median(ctl_s)), 2),
        "control_step_p99_us": round(pct(ctl_s, 99), 2),
        "control_law_still_median_us": round(
            float(np.median(figures["laws + allocation, arm still"])), 2
        ),
        "control_law_moving_median_us": round(
            float(np.median(figures["laws + allocation, arm moving"])), 2
        ),
        "control_law_saturated_median_us": round(
            float(np.median(figures["laws + allocation, saturated"])), 2
        ),
        "allocation_feasible_median_us": round(
            float(np.median(figures["allocation, feasible"])), 2
        ),
        "allocation_saturated_median_us": round(
            float(np.median(figures["allocation, saturated"])), 2
        ),
        "arm_step_median_us": round(float(np.median(figures["arm step (arm_control task)"])), 2),
        "control_step_ratio_to_baseline": round(float(np.median(ctl_s)) / base, 2),
        "target_control_step_median_us": TARGET_CONTROL_MEDIAN_US,
        "meets_target": float(np.median(ctl_s)) <= TARGET_CONTROL_MEDIAN_US,
    }
    report(f"control benchmark ({n} samples per figure)", rows, result)


if __name__ == "__main__":
    main()
