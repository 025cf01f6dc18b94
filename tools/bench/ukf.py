#!/usr/bin/env python3
"""UKF benchmark: cost of one 1 kHz prediction (all sigma points at once) against filterpy's
stock ``UnscentedKalmanFilter.predict`` on the same 15-D model in the same run; cost of a
MoCap update 5 ms late and 100 ms late (linear carry, the default, and full replay); mean
cost of a ``ukf`` task tick with a 100 Hz MoCap at both latencies (wall and CPU time, and
against the stock prediction: a whole tick in a fraction of one filterpy predict), and in the
same run the tick with the covariance at every sample (``estimation.imu.covariance_every_n``
1 against the configured one; the first figures are of the configured kernel).

Kernels (``estimation.kernel``): the ukf task tick with a 100 Hz MoCap 5 ms late, per tick
mean and p99, with the compiled kernels and with the numpy reference, interleaved in the same
run (and the compiled tick with the other ``covariance_every_n``, 1 or 5); every figure also
as a ratio to ``calib_us`` (tools/bench/_common.py), measured in the same run.

Usage: python tools/bench/ukf.py [--steps N] [--updates N] [--rounds N]
"""

from __future__ import annotations

import sys
from pathlib import Path

# This folder holds modules named like standard ones (logging.py): put it after the standard
# library on the path, or scipy's `import logging` would load the benchmark instead.
_BENCH = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _BENCH] + [str(_BENCH)]
ROOT = _BENCH.parents[1]

import argparse
import dataclasses
import os
import time

import numpy as np
from _common import calib_us, pct, report
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from flightstack.config.estimation import load_estimation_file
from flightstack.estimation.vehicle import FUSED, VehicleEstimator
from flightstack.model import so3
from flightstack.model.quat_batch import exp_small_into, mul_into, rot_into

G_W = np.array([0.0, 0.0, -9.80665])
GYRO = np.array([0.1, -0.2, 0.3])
ACC = np.array([0.2, 0.1, 9.9])


def load_config():
    """The estimation section of config/stack.yaml."""
    return load_estimation_file(ROOT / "config" / "stack.yaml")


def timed(fn, n: int, blocks: int = 3) -> np.ndarray:
    """Per-call times (µs) of the least disturbed of ``blocks`` blocks of ``n`` calls (the
    machine is shared: the block with the lowest median is the one measuring the code)."""
    best = None
    for _ in range(blocks):
        out = np.empty(n)
        for i in range(n):
            t0 = time.perf_counter()
            fn()
            out[i] = time.perf_counter() - t0
        if best is None or np.median(out) < np.median(best):
            best = out
    return best * 1e6


def running_estimator(cfg) -> tuple[VehicleEstimator, list[float]]:
    est = VehicleEstimator(cfg)
    t = [0.0]
    est.imu(0.0, GYRO, ACC)
    est.mocap(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    for _ in range(300):  # fill the history
        t[0] += 1e-3
        est.imu(t[0], GYRO, ACC)
    return est, t


def bench_predict_vs_stock(cfg, n: int, pairs: int = 5):
    """Per-call µs of one full 1 kHz estimator step, of the bare vectorised prediction and of
    filterpy's stock prediction, in interleaved blocks (the machine is shared: each block pair
    sees the same load), and the median over the pairs of the stock/vectorised ratio."""
    est, t = running_estimator(cfg)
    stock = stock_filterpy(cfg)

    def step():
        t[0] += 1e-3
        est.imu(t[0], GYRO, ACC)

    steps, bares, stocks, ratios = [], [], [], []
    for _ in range(pairs):
        bares.append(timed(lambda: est.ukf.predict(GYRO, ACC, 1e-3, transition=True), n, 1))
        stocks.append(timed(stock.predict, max(n // 20, 20), 1))
        steps.append(timed(step, n, 1))
        ratios.append(np.median(stocks[-1]) / np.median(bares[-1]))
    least = min(range(pairs), key=lambda i: np.median(bares[i]))
    return (
        min(steps, key=np.median),
        bares[least],
        min(stocks, key=np.median),
        float(np.median(ratios)),
    )


def stock_filterpy(cfg) -> UnscentedKalmanFilter:
    """filterpy's own UKF on the same error state and process model, one point at a time.

    The per-point model uses the same plain-float quaternion helpers as the nominal state
    (the cheapest single-point form), so the difference measured is the per-point loop.
    """
    sp = cfg.sigma_points
    points = MerweScaledSigmaPoints(15, alpha=sp.alpha, beta=sp.beta, kappa=sp.kappa)
    q_ref = so3.quat_exp(np.array([0.1, 0.2, 0.3]))
    R_ref = so3.quat_to_rot(q_ref)
    dq_ref = so3.quat_exp(GYRO * 1e-3)
    a_ref = R_ref @ (0.5 * (ACC + so3.quat_to_rot(dq_ref) @ ACC)) + G_W
    q_ref_next_conj = so3.quat_conj(so3.quat_mul(q_ref, dq_ref))
    q, dq, q_e, tmp, R, R_dq = (np.empty(4), np.empty(4), np.empty(4), np.empty(4),
                                np.empty((3, 3)), np.empty((3, 3)))  # fmt: skip

    def fx(dx, dt):
        exp_small_into(dx[6:9], q_e)
        mul_into(q_ref, q_e, q)
        exp_small_into((GYRO - dx[9:12]) * dt, dq)
        f = ACC - dx[12:15]
        a_W = rot_into(q, R) @ (0.5 * (f + rot_into(dq, R_dq) @ f)) + G_W
        out = dx.copy()
        out[0:3] += dt * (dx[3:6] + 0.5 * dt * (a_W - a_ref))
        out[3:6] += dt * (a_W - a_ref)
        mul_into(q_ref_next_conj, mul_into(q, dq, tmp), tmp)
        out[6:9] = so3.quat_log(tmp)
        return out

    ukf = UnscentedKalmanFilter(15, 6, 1e-3, hx=lambda x: x[[0, 1, 2, 6, 7, 8]], fx=fx,
                                points=points)  # fmt: skip
    ukf.P = np.eye(15) * 1e-4
    ukf.Q = np.eye(15) * 1e-9
    return ukf


def bench_update(cfg, latency_s: float, n: int, blocks: int = 3) -> np.ndarray:
    """Cost (µs) of fusing a pose captured ``latency_s`` ago, every 10 IMU steps (least
    disturbed of ``blocks`` blocks)."""
    runs = [_update_block(cfg, latency_s, n) for _ in range(blocks)]
    return min(runs, key=np.median)


def _update_block(cfg, latency_s: float, n: int) -> np.ndarray:
    est, t = running_estimator(cfg)
    out = np.empty(n)
    for i in range(n):
        for _ in range(10):
            t[0] += 1e-3
            est.imu(t[0], GYRO, ACC)
        t_c = t[0] - latency_s
        x_c = est.state_at(t_c)  # a pose consistent with the state then: fused, not gated
        p, q = x_c[0:3].copy(), x_c[6:10].copy()
        t0 = time.perf_counter()
        code = est.mocap(t_c, p, q)
        out[i] = time.perf_counter() - t0
        if code != FUSED:
            raise RuntimeError(f"benchmark pose not fused (code {code})")
    return out * 1e6


def bench_task_tick(cfg, latency_s: float, seconds: float) -> tuple[float, float]:
    """:func:`task_ticks`' wall mean and CPU mean (µs)."""
    wall, cpu = task_ticks(cfg, latency_s, seconds)
    return float(wall.mean()), cpu


def task_ticks(cfg, latency_s: float, seconds: float) -> tuple[np.ndarray, float]:
    """µs of every ukf task tick (wall) and the CPU mean per tick, with IMU at 1 kHz, both
    MoCap bodies at 100 Hz, arm at 200 Hz (the whole task: queues, both estimators,
    messages); the machine is shared: wall times also count the time others ran."""
    from flightstack.config.robot import load_robot
    from flightstack.core.bus import InMemoryBus
    from flightstack.core.executive import TaskBus, TaskTiming
    from flightstack.core.msgs import ArmState, Imu, MocapPose
    from flightstack.model.robot_model import build_model
    from flightstack.tasks.ukf import UkfTask

    model = build_model(load_robot(ROOT / "config" / "robot" / "othex.yaml"))
    bus = InMemoryBus()
    task = UkfTask(TaskTiming(1000.0, 1000.0, 10), model, cfg)
    task.setup(TaskBus(bus, task))
    p_imu, p_arm = bus.publisher("imu", Imu), bus.publisher("arm/state", ArmState)
    p_v, p_e = bus.publisher("mocap/othex", MocapPose), bus.publisher("mocap/ee", MocapPose)
    lag = round(latency_s * 1000)
    q1 = np.array([1.0, 0.0, 0.0, 0.0])
    p_tip = model.T_R_B[:3, 3] - np.array([0.0, 0.0, 0.67])
    cpu, n = 0.0, round(seconds * 1000)
    wall = np.empty(n - 500)
    # a real IMU's noise: bit-identical samples are judged a stuck IMU (the stack then flies
    # the IMU-free estimate, another path than the one measured here)
    noise = np.random.default_rng(0).normal(0.0, 1e-3, (n, 6))
    for k in range(n):
        t = k * 1e-3
        p_imu.publish(Imu(t, t, seq=k, gyro_R=noise[k, :3], acc_R=-G_W + noise[k, 3:]))
        if k % 5 == 0:
            p_arm.publish(ArmState(t, t, ok=True))
        if k >= lag and (k - lag) % 10 == 0:
            tc = (k - lag) * 1e-3
            p_v.publish(MocapPose(t, tc, p_W=np.zeros(3), q_W=q1, tracked=True))
            p_e.publish(MocapPose(t, tc, p_W=p_tip, q_W=q1, tracked=True))
        c0, t0 = time.process_time(), time.perf_counter()
        task.step(t)
        t1, c1 = time.perf_counter(), time.process_time()
        if k >= 500:  # after the start-up
            wall[k - 500] = t1 - t0
            cpu += c1 - c0
    return wall * 1e6, cpu / (n - 500) * 1e6


def bench_kernels(cfg, rounds: int, seconds: float) -> dict[str, tuple[float, float]]:
    """``{variant: (mean, p99)}`` µs per ukf task tick (MoCap 100 Hz, 5 ms late) of the
    compiled kernels, the numpy reference and the compiled kernels with the other
    ``covariance_every_n``, interleaved over ``rounds`` (each variant: the round with the
    lowest mean, the least disturbed)."""
    other_n = 5 if cfg.imu.covariance_every_n == 1 else 1
    variants = {
        "compiled": dataclasses.replace(cfg, kernel="compiled"),
        "numpy": dataclasses.replace(cfg, kernel="numpy"),
        f"compiled_n{other_n}": dataclasses.replace(
            cfg, kernel="compiled", imu=dataclasses.replace(cfg.imu, covariance_every_n=other_n)
        ),
    }
    best: dict[str, np.ndarray] = {}
    for _ in range(rounds):
        for name, c in variants.items():
            wall, _ = task_ticks(c, 0.005, seconds)
            if name not in best or wall.mean() < best[name].mean():
                best[name] = wall
    return {k: (float(w.mean()), pct(w, 99)) for k, w in best.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=1000, help="predictions timed per block")
    ap.add_argument("--updates", type=int, default=100, help="late updates timed")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the kernels")
    args = ap.parse_args()
    cfg = load_config()
    calib = calib_us()
    kern = bench_kernels(cfg, args.rounds, 2.5)
    calib = min(calib, calib_us())  # before and after: the least disturbed
    replay = dataclasses.replace(cfg, mocap=dataclasses.replace(cfg.mocap, late_fusion="replay"))

    step_us, bare_us, stock_us, ratio = bench_predict_vs_stock(cfg, args.steps)
    upd5 = bench_update(cfg, 0.005, args.updates)
    upd100 = bench_update(cfg, 0.1, args.updates)
    upd100_replay = bench_update(replay, 0.1, max(args.updates // 4, 10), blocks=1)
    # the covariance at every sample, in the same run (interleaved): the interval
    # covariance's baseline (estimation.imu.covariance_every_n, config/stack.yaml)
    every = dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, covariance_every_n=1))
    ticks5, ticks5_every = [], []
    for _ in range(3):
        ticks5.append(bench_task_tick(cfg, 0.005, 2.0))
        ticks5_every.append(bench_task_tick(every, 0.005, 2.0))
    tick5_every_cpu = min(c for _, c in ticks5_every)
    ticks100 = [bench_task_tick(cfg, 0.1, 2.0) for _ in range(2)]
    tick5, tick5_cpu = min(w for w, _ in ticks5), min(c for _, c in ticks5)
    tick100, tick100_cpu = min(w for w, _ in ticks100), min(c for _, c in ticks100)

    predict_med = float(np.median(bare_us))
    stock_med = float(np.median(stock_us))
    rows = [
        ("predict (vectorised UKF), median", predict_med, "us"),
        ("predict (vectorised UKF), p99", pct(bare_us, 99), "us"),
        ("estimator 1 kHz step (+ guards, history), median", float(np.median(step_us)), "us"),
        ("filterpy stock UnscentedKalmanFilter.predict, median", stock_med, "us"),
        ("speed-up vs stock filterpy (median of paired blocks)", ratio, "x"),
        ("MoCap update 5 ms late, median", float(np.median(upd5)), "us"),
        ("MoCap update 100 ms late (linear carry), median", float(np.median(upd100)), "us"),
        ("MoCap update 100 ms late (linear carry), p99", pct(upd100, 99), "us"),
        ("MoCap update 100 ms late (full replay), median", float(np.median(upd100_replay)), "us"),
        ("ukf task tick, MoCap 100 Hz 5 ms late, mean", tick5, "us"),
        ("ukf task tick, MoCap 100 Hz 5 ms late, mean CPU time", tick5_cpu, "us"),
        ("ukf task tick, MoCap 100 Hz 100 ms late, mean", tick100, "us"),
        ("ukf task tick, MoCap 100 Hz 100 ms late, mean CPU time", tick100_cpu, "us"),
        ("ukf task tick (5 ms late, CPU) / one stock filterpy predict", tick5_cpu / stock_med, "x"),
        (f"ukf task tick, covariance every sample (not every {cfg.imu.covariance_every_n}), "
         "mean CPU time", tick5_every_cpu, "us"),
        ("ukf task tick CPU, interval covariance / every sample", tick5_cpu / tick5_every_cpu,
         "x"),
    ]  # fmt: skip
    result = {
        "predict_us": predict_med,
        "predict_median_us": predict_med,
        "predict_p99_us": pct(bare_us, 99),
        "step_median_us": float(np.median(step_us)),
        "filterpy_stock_predict_us": stock_med,
        "stock_filterpy_predict_median_us": stock_med,
        "ratio": ratio,
        "speedup_vs_filterpy": ratio,
        "update_median_us": float(np.median(upd5)),
        "late_update_us": float(np.median(upd100)),
        "late_update_p99_us": pct(upd100, 99),
        "late_update_replay_us": float(np.median(upd100_replay)),
        "task_tick_mean_us": tick5,
        "task_tick_cpu_mean_us": tick5_cpu,
        "covariance_every_n": cfg.imu.covariance_every_n,
        "task_tick_every_sample_cpu_mean_us": tick5_every_cpu,
        "task_tick_cpu_vs_every_sample": tick5_cpu / tick5_every_cpu,
        "task_tick_late100_mean_us": tick100,
        "task_tick_late100_cpu_mean_us": tick100_cpu,
        "task_tick_cpu_vs_stock_predict": tick5_cpu / stock_med,
        "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
    }
    n_cfg = cfg.imu.covariance_every_n
    (k_mean, k_p99), (r_mean, r_p99) = kern["compiled"], kern["numpy"]
    other = next(k for k in kern if k.startswith("compiled_n"))
    rows += [
        ("calib_us (stock filterpy predict + update)", calib, "us"),
        (f"ukf tick, compiled kernels (n={n_cfg}), mean", k_mean, "us"),
        (f"ukf tick, compiled kernels (n={n_cfg}), p99", k_p99, "us"),
        (f"ukf tick, numpy reference (n={n_cfg}), mean", r_mean, "us"),
        (f"ukf tick, numpy reference (n={n_cfg}), p99", r_p99, "us"),
        (f"ukf tick, compiled kernels (n={other[10:]}), mean", kern[other][0], "us"),
        (f"ukf tick, compiled kernels (n={other[10:]}), p99", kern[other][1], "us"),
        ("ukf tick mean, numpy / compiled", r_mean / k_mean, "x"),
        ("ukf tick p99, numpy / compiled", r_p99 / k_p99, "x"),
        ("ukf tick mean compiled / calib_us", k_mean / calib, "x"),
        ("ukf tick p99 compiled / calib_us", k_p99 / calib, "x"),
    ]
    result.update(
        calib_us=calib,
        kernel=cfg.kernel,
        kernel_tick_mean_us=k_mean,
        kernel_tick_p99_us=k_p99,
        numpy_tick_mean_us=r_mean,
        numpy_tick_p99_us=r_p99,
        kernel_other_n=int(other[10:]),
        kernel_other_n_tick_mean_us=kern[other][0],
        kernel_other_n_tick_p99_us=kern[other][1],
        kernel_speedup_mean=r_mean / k_mean,
        kernel_speedup_p99=r_p99 / k_p99,
        kernel_tick_mean_per_calib=k_mean / calib,
        kernel_tick_p99_per_calib=k_p99 / calib,
    )
    report("UKF (15-D error state, 31 sigma points)", rows, result)


if __name__ == "__main__":
    main()
