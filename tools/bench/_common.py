"""Helpers shared by the benchmarks: timing loops, percentiles, the report format.

Importing it puts this checkout's root first on ``sys.path``: a benchmark measures the code
beside it, not whatever copy an editable install of another checkout points at (every
benchmark imports this module before ``flightstack``)."""

from __future__ import annotations

import json
import math
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parents[2])
if _ROOT not in sys.path[:1]:
    sys.path.insert(0, _ROOT)

import numpy as np


def per_call_us(fn: Callable[[], object], n: int, repeats: int = 5) -> float:
    """Best-of-``repeats`` mean cost of ``fn`` in microseconds (best: least disturbed)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def pct(a, q: float) -> float:
    return float(np.percentile(np.asarray(a), q)) if len(a) else float("nan")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def report(title: str, rows: list[tuple[str, float, str]], result: dict) -> None:
    """Print a table of (figure, value, unit) rows, then the JSON line for machines."""
    print(title)
    width = max(len(r[0]) for r in rows)
    for name, value, unit in rows:
        print(f"  {name:<{width}}  {value:>12.3f} {unit}")
    print(json.dumps(result, sort_keys=True))


# ---- the machine's speed, measured in the same run ------------------------------------------
#
# A frozen copy of the stock-filterpy baseline of tools/bench/ukf.py (the stack's 15-D error
# state and process model, one sigma point at a time, plain-float quaternion helpers), so that
# the yardstick does not move when the stack's own helpers do.

_G_W = np.array([0.0, 0.0, -9.80665])


def _mul(p: np.ndarray, q: np.ndarray, out: np.ndarray) -> np.ndarray:
    pw, px, py, pz = p.tolist()
    qw, qx, qy, qz = q.tolist()
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw
    return out


def _exp(phi: np.ndarray, out: np.ndarray) -> np.ndarray:
    x, y, z = phi.tolist()
    th = math.sqrt(x * x + y * y + z * z)
    s = math.sin(0.5 * th) / th if th > 1e-9 else 0.5 - th * th / 48.0
    out[0] = math.cos(0.5 * th)
    out[1], out[2], out[3] = s * x, s * y, s * z
    return out


def _rot(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    w, x, y, z = q.tolist()
    out[0, 0], out[0, 1], out[0, 2] = (
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
    )
    out[1, 0], out[1, 1], out[1, 2] = (
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
    )
    out[2, 0], out[2, 1], out[2, 2] = (
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
    )
    return out


def _log(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    w, x, y, z = q.tolist()
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    k = 2.0 * math.atan2(n, w) / n if n > 1e-12 else 2.0 / max(w, 1e-300)
    out[0], out[1], out[2] = k * x, k * y, k * z
    return out


def calib_filter():
    """filterpy's stock ``UnscentedKalmanFilter`` on the stack's 15-D error state (position,
    velocity, rotation vector, gyro and accelerometer biases) and IMU process model, with a
    6-D pose measurement."""
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    gyro, acc = np.array([0.1, -0.2, 0.3]), np.array([0.2, 0.1, 9.9])
    q_ref, dq_ref, R_ref, R_dq = np.empty(4), np.empty(4), np.empty((3, 3)), np.empty((3, 3))
    _exp(np.array([0.1, 0.2, 0.3]), q_ref)
    _exp(gyro * 1e-3, dq_ref)
    a_ref = _rot(q_ref, R_ref) @ (0.5 * (acc + _rot(dq_ref, R_dq) @ acc)) + _G_W
    q_next = _mul(q_ref, dq_ref, np.empty(4))
    q_ref_next_conj = np.array([q_next[0], -q_next[1], -q_next[2], -q_next[3]])
    q, dq, q_e, tmp, R = np.empty(4), np.empty(4), np.empty(4), np.empty(4), np.empty((3, 3))

    def fx(dx, dt):
        _exp(dx[6:9], q_e)
        _mul(q_ref, q_e, q)
        _exp((gyro - dx[9:12]) * dt, dq)
        f = acc - dx[12:15]
        a_W = _rot(q, R) @ (0.5 * (f + _rot(dq, R_dq) @ f)) + _G_W
        out = dx.copy()
        out[0:3] += dt * (dx[3:6] + 0.5 * dt * (a_W - a_ref))
        out[3:6] += dt * (a_W - a_ref)
        _mul(q_ref_next_conj, _mul(q, dq, tmp), tmp)
        out[6:9] = _log(tmp, np.empty(3))
        return out

    points = MerweScaledSigmaPoints(15, alpha=0.5, beta=2.0, kappa=0.0)
    ukf = UnscentedKalmanFilter(
        15, 6, 1e-3, hx=lambda x: x[[0, 1, 2, 6, 7, 8]], fx=fx, points=points
    )
    ukf.P = np.eye(15) * 1e-4
    ukf.Q = np.eye(15) * 1e-9
    ukf.R = np.eye(6) * 1e-6
    return ukf


def calib_us(n: int = 200, blocks: int = 3) -> float:
    """``calib_us``: the median time (µs) of one stock-filterpy UKF predict + update of the
    stack's 15-state model (:func:`calib_filter`), least disturbed of ``blocks`` blocks of n.

    Every benchmark that reports a speed prints it from the same run, so that figures from
    hours when the machine runs at different speeds compare as ratios (figure ÷ calib_us).
    """
    ukf = calib_filter()
    z = np.zeros(6)
    best = float("inf")
    for _ in range(blocks):
        times = np.empty(n)
        for i in range(n):
            t0 = time.perf_counter()
            ukf.predict()
            ukf.update(z)
            times[i] = time.perf_counter() - t0
            ukf.P = np.eye(15) * 1e-4  # the same work every call: no convergence drift
            ukf.x = np.zeros(15)
        best = min(best, float(np.median(times)))
    return best * 1e6
