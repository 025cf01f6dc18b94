#!/usr/bin/env python3
"""Control benchmark: cost of one 500 Hz control cycle and of one arm step, on the compiled
kernels and on the Python reference, against a plain numpy 6x6 solve and ``calib_us`` measured
in the same run.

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

The controller task and the laws are timed twice, interleaved in the same rounds: on the
kernels (the default, :class:`~flightstack.control.kernel_controller.KernelController`) and
on the Python laws (``kernels=False``, the reference). ``calib_us`` (tools/bench/_common.py)
is measured before and after the rounds; the JSON line has every figure, the ratios of kernel
to reference and of each figure to ``calib_us``.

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

from _common import calib_us, pct, report

from flightstack.config.control import load_control
from flightstack.config.robot import load_robot
from flightstack.control import VehicleController, VehicleRef, control_params
from flightstack.control.arm import ArmJointLaw
from flightstack.control.kernel_controller import KernelController
from flightstack.control.kernels import warm_up
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.core.msgs import ArmState, EePose, Reference, State
from flightstack.model.allocation import allocate, priority_weights
from flightstack.model.arm import ee_pose_W
from flightstack.model.dynamics import static_wrench
from flightstack.model.robot_model import build_model
from flightstack.model.so3 import rot_from_rpy, rot_to_quat
from flightstack.reference import generators as gen
from flightstack.tasks.arm_control import ArmControlTask
from flightstack.tasks.controller import ControllerTask
from flightstack.tasks.reference_player import ReferencePlayerTask

TARGET_CONTROL_MEDIAN_US = 80.0  # the Python reference's budget (before the kernels)
TARGET_KERNEL_MEAN_US, TARGET_KERNEL_P99_US = 30.0, 80.0  # the controller task on kernels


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
    t0 = time.perf_counter()
    warm_s = warm_up()
    warm_s_total = time.perf_counter() - t0
    calib_before = calib_us()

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
    ctl_k = KernelController(model, params)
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

    k_ref_k = [0]

    def law_still_k():
        k_ref_k[0] ^= 1
        ctl_k.step(0.002, R, omega, v_R, p_E, v_E, q_arm, refs[k_ref_k[0]])

    # 0.5 m of error along x_W on top of a wound-up integral: beyond the propellers' reach
    ctl_sat = VehicleController(model, params)
    ctl_sat.position.state.sigma_W[0] = params.position.sigma_max_m_s[0]
    ref_sat = replace(ref, p_W_E=p_E + np.array([0.5, 0.0, 0.0]))

    def law_saturated():
        ctl_sat.step(0.002, R, omega, v_R, p_E, v_E, q_arm, ref_sat)

    ctl_sat_k = KernelController(model, params)
    ctl_sat_k.position.state.sigma_W[0] = params.position.sigma_max_m_s[0]

    def law_saturated_k():
        ctl_sat_k.step(0.002, R, omega, v_R, p_E, v_E, q_arm, ref_sat)

    moving = [q_arm + np.array([1e-3 * k, 0.0]) for k in range(2)]
    k_mov = [0]

    def law_moving():
        k_mov[0] ^= 1
        ctl.step(0.002, R, omega, v_R, p_E, v_E, moving[k_mov[0]], refs[k_mov[0]])

    k_mov_k = [0]

    def law_moving_k():
        k_mov_k[0] ^= 1
        ctl_k.step(0.002, R, omega, v_R, p_E, v_E, moving[k_mov_k[0]], refs[k_mov_k[0]])

    # The controller task on an in-memory bus, fed once (Latest keeps the newest value).
    bus = InMemoryBus()
    task = ControllerTask(TaskTiming(rate_hz=500, budget_us=500, order=0), model, cfg)
    task.setup(TaskBus(bus, task))
    task_py = ControllerTask(
        TaskTiming(rate_hz=500, budget_us=500, order=0), model, cfg, "controller_py", kernels=False
    )
    task_py.setup(TaskBus(bus, task_py))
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

    def task_step_py():
        task_py.step(t_now[0] + 0.001)

    def arm_task_step():
        arm_task.step(t_now[0] + 0.001)

    arm_law = ArmJointLaw.from_model(params.arm, model)

    def arm_law_step():
        arm_law.command(q_arm, ref.dq_arm, q_motor)

    # The reference player on a generated 6 s move (turning the vehicle and the arm), at
    # times that walk through it; the Python figure is Trajectory.sample + the message.
    limits = gen.MotionLimits.from_config(cfg.reference)
    a_wp = gen.Waypoint.of((0.0, 0.0, 1.0), q_arm=(0.3, 0.2))
    b_wp = gen.Waypoint.of((0.6, -0.4, 1.3), rot_to_quat(rot_from_rpy(np.array([0, 0, 1.2]))))
    traj = gen.goto(model, a_wp, b_wp, limits, 100.0)
    player = ReferencePlayerTask(TaskTiming(rate_hz=500, budget_us=500, order=0), model, cfg)
    player.setup(TaskBus(InMemoryBus(), player))  # its own bus: the controllers' ref stays
    player.play(traj, t_start_s=0.0)
    pub_ref_py = InMemoryBus().publisher("ref", Reference)
    t_play = [0.0, 0.0]
    span = traj.duration_s

    def player_step():
        t_play[0] = (t_play[0] + 0.00137) % span
        player.step(t_play[0])

    def player_step_py():
        t_play[1] = (t_play[1] + 0.00137) % span
        p = traj.sample(t_play[1] + traj.t0_s)
        pub_ref_py.publish(
            Reference(
                t_play[1], t_play[1], p_W_R=p.p_W_R, v_W_R=p.v_W_R, a_W_R=p.a_W_R,
                q_W_R=p.q_W_R, omega_R=p.omega_R, domega_R=p.domega_R, q_arm=p.q_arm,
                dq_arm=p.dq_arm, p_W_E=p.p_W_E, q_W_E=p.q_W_E, q_W_I=p.q_W_I,
                in_contact=p.in_contact, segment=p.segment,
            )
        )  # fmt: skip

    feasible = static_wrench(model, R, q_arm) + np.array([0.3, -0.2, 0.5, 0.02, -0.01, 0.01])
    saturated = static_wrench(model, R, q_arm) + np.array([9.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    W = priority_weights(model)
    A, b = np.array(model.A), feasible.copy()

    saturated_rounds = {"law": 0, "task": 0, "law_k": 0, "task_py": 0}

    def restart(name: str, c):
        def run() -> None:
            saturated_rounds[name] += c.saturated
            c.reset()

        return run

    figures = interleaved_samples_us(
        {
            "baseline: numpy 6x6 solve": lambda: np.linalg.solve(A, b),
            "control step (controller task)": task_step,
            "control step (controller task, Python)": task_step_py,
            "reference player": player_step,
            "reference player, Python": player_step_py,
            "laws + allocation, arm still": law_still_k,
            "laws + allocation, arm still, Python": law_still,
            "laws + allocation, arm moving": law_moving_k,
            "laws + allocation, arm moving, Python": law_moving,
            "laws + allocation, saturated": law_saturated_k,
            "laws + allocation, saturated, Python": law_saturated,
            "allocation, feasible": lambda: ctl.allocator.allocate(feasible),
            "allocation, saturated": lambda: ctl.allocator.allocate(saturated),
            "model.allocate, feasible": lambda: allocate(model, feasible, W),
            "arm step (arm_control task)": arm_task_step,
            "arm law alone": arm_law_step,
        },
        n,
        before_chunk={
            "control step (controller task)": restart("task", task.ctl),
            "control step (controller task, Python)": restart("task_py", task_py.ctl),
            "laws + allocation, arm still": restart("law_k", ctl_k),
            "laws + allocation, arm still, Python": restart("law", ctl),
        },
    )
    assert ctl.allocator.allocate(saturated).saturated
    assert not ctl.allocator.allocate(feasible).saturated
    assert task.flags == 0 and task_py.flags == 0 and arm_task.flags == 0  # nominal paths
    assert not any(saturated_rounds.values()), saturated_rounds
    assert not ctl.saturated and not task.ctl.saturated and ctl_sat.saturated
    assert ctl_sat_k.saturated and not ctl_k.saturated
    calib = min(calib_before, calib_us())
    base = float(np.median(figures["baseline: numpy 6x6 solve"]))
    rows = []
    for name, s in figures.items():
        med = float(np.median(s))
        rows.append((f"{name}: mean", float(np.mean(s)), "us"))
        rows.append((f"{name}: median", med, "us"))
        rows.append((f"{name}: p99", pct(s, 99), "us"))
        rows.append((f"{name}: median / baseline", med / base, "x"))
    ctl_s = figures["control step (controller task)"]
    kernel_vs_python = {}
    for name in (
        "control step (controller task)",
        "reference player",
        "laws + allocation, arm still",
        "laws + allocation, arm moving",
        "laws + allocation, saturated",
    ):
        k_s = figures[name]
        p_s = figures[name.replace(")", ", Python)") if name.endswith(")") else name + ", Python"]
        key = name.split(" (")[0].replace("laws + allocation, ", "law ").replace(" ", "_")
        kernel_vs_python[key] = {
            "kernel_mean_us": round(float(np.mean(k_s)), 2),
            "kernel_p99_us": round(pct(k_s, 99), 2),
            "python_mean_us": round(float(np.mean(p_s)), 2),
            "python_p99_us": round(pct(p_s, 99), 2),
            "mean_ratio": round(float(np.mean(k_s) / np.mean(p_s)), 3),
            "kernel_mean_over_calib": round(float(np.mean(k_s)) / calib, 4),
        }
        rows.append((f"{name}: kernel mean / Python mean", np.mean(k_s) / np.mean(p_s), "x"))
    rows.append(("calib_us (stock filterpy UKF predict+update)", calib, "us"))
    rows.append(("kernels warm-up (this process)", warm_s, "s"))
    task_mean, task_p99 = float(np.mean(ctl_s)), pct(ctl_s, 99)
    result = {
        "bench": "control",
        "calib_us": round(calib, 1),
        "warm_up_s": round(warm_s, 3),
        "warm_up_with_import_s": round(warm_s_total, 3),
        "kernel_vs_python": kernel_vs_python,
        "control_step_mean_us": round(task_mean, 2),
        "target_kernel_mean_us": TARGET_KERNEL_MEAN_US,
        "target_kernel_p99_us": TARGET_KERNEL_P99_US,
        "meets_kernel_target": task_mean <= TARGET_KERNEL_MEAN_US
        and task_p99 <= TARGET_KERNEL_P99_US,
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
