"""The simulator's truth on a wall-clock stack's clock, through the tk3 IMU sequence numbers.

In lockstep the stack's clock is the IMU tick count and a truth row's stack time is its plant
time less one step (:mod:`.sitl_log`). On the wall clock (real-time SITL, HIL) the two clocks
are unrelated, but one stream is in both logs: the board's ``I`` frames. ``truth.csv`` says,
per row, how many the board had sent (``imu_frames``: the last one, frame number
``imu_frames - 1``, carried the state of that row), and the stack logged every frame it
received on ``imu`` with its sequence number (unwrapped from the first one it saw) and its
sample time on the stack's clock. So frame ``F`` is the stack's sample of unwrapped sequence
``u = F - 256 m``, for one unknown integer ``m`` (the wraps before the stack's first frame:
it may start reading long after the board began, and frames are lost while it plans).

``m`` is found as the shift that best lines the stack's position estimate (``state``) up with
the truth's position (a wrong ``m`` moves the truth by a multiple of 0.256 s: a vehicle that
moved at all tells them apart; one that never moved makes every ``m`` equally right). Rows
whose frame falls between two received frames are placed by linear interpolation of the
frame number; rows outside the frames the stack received are left out.
"""

from __future__ import annotations

import numpy as np

from flightstack.flightlog.reader import UlogLogSource

SEQ_WRAP = 256


class TruthClockError(ValueError):
    """The truth cannot be placed on the stack's clock (named reason)."""


def wall_clock_map(
    stack_ulog, names: list[str], rows: np.ndarray
) -> tuple[np.ndarray, np.ndarray, dict]:
    """``(t_stack, keep, meta)`` for the truth ``rows`` (columns ``names``): the stack time of
    every row (valid where ``keep``) and what the mapping found (``wraps``, ``frames_seen``,
    ``position_rms_m`` of the alignment)."""
    if "imu_frames" not in names:
        raise TruthClockError("the truth has no imu_frames column (an older simulator)")
    src = UlogLogSource(stack_ulog)
    if not src.has("imu") or not src.has("state"):
        raise TruthClockError(f"{stack_ulog}: the stack logged no imu or no state")
    imu = src.topic("imu")
    u = np.asarray(imu["seq"], dtype=np.int64)
    t_imu = np.asarray(imu["t_sample_s"], dtype=float)
    order = np.argsort(u, kind="stable")
    u, t_imu = u[order], t_imu[order]
    u, first = np.unique(u, return_index=True)  # a duplicated frame counts once
    t_imu = t_imu[first]
    frame = rows[:, names.index("imu_frames")] - 1.0  # the row's frame number
    truth_p = rows[:, [names.index(f"p_W_R_{c}") for c in "xyz"]]
    st = src.topic("state")
    t_state = np.asarray(st["t_sample_s"], dtype=float)
    p_state = np.asarray(st["p_W_R"], dtype=float)
    healthy = np.asarray(st["healthy"], dtype=bool)
    t_state, p_state = t_state[healthy], p_state[healthy]
    if len(u) < 2 or len(t_state) < 2:
        raise TruthClockError(f"{stack_ulog}: too few imu or state samples to align the truth")
    m_max = int((frame.max() - u[0]) // SEQ_WRAP) + 1
    best: tuple[float, int] | None = None
    sub = slice(None, None, max(1, len(frame) // 4000))  # a few thousand rows decide
    for m in range(0, max(m_max, 0) + 1):
        f = u + SEQ_WRAP * m
        inside = (frame[sub] >= f[0]) & (frame[sub] <= f[-1])
        if inside.sum() < 10:
            continue
        t = np.interp(frame[sub][inside], f, t_imu)
        est = np.column_stack([np.interp(t, t_state, p_state[:, i]) for i in range(3)])
        ok = (t >= t_state[0]) & (t <= t_state[-1])
        if ok.sum() < 10:
            continue
        rms = float(np.sqrt(np.mean(np.sum((est[ok] - truth_p[sub][inside][ok]) ** 2, axis=1))))
        if best is None or rms < best[0]:
            best = (rms, m)
    if best is None:
        raise TruthClockError("the truth and the stack's IMU frames do not overlap")
    rms, m = best
    f = u + SEQ_WRAP * m
    keep = (frame >= f[0]) & (frame <= f[-1])
    t_stack = np.interp(frame, f, t_imu)
    meta = {
        "clock": "wall",
        "wraps": m,
        "frames_seen": len(u),
        "frames_missing": int(f[-1] - f[0] + 1 - len(u)),
        "position_rms_m": rms,
    }
    return t_stack, keep, meta
