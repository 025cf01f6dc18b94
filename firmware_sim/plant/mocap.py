"""Motion capture of the rigid bodies ``othex`` (frame R) and ``ee`` (frame E on the holder).

A frame is captured at the first physics step at or after each multiple of the period (so
30 Hz on a 1 ms step alternates 33 and 34 ms, with the exact mean rate) and becomes
available ``latency_s`` after its capture. Per body and frame: white position noise, a small
random rotation as attitude noise, a dropout (the body is reported untracked) and a glitch
(the position jumps by ``glitch_position_m`` in a random direction). All draws are made for
every frame whatever the settings, so the stream does not depend on them.

Occlusions (a marker hidden for a while, not a lost frame): per body, an occlusion starts at a
frame with probability ``occlusion_rate_per_s / rate_hz`` (a Poisson process of that rate,
sampled at the frames) and the body is untracked in every frame captured during the next
``occlusion_s`` (an occlusion cannot start inside another). Its draws come from a stream of
their own (``occlusion_rng``), one per body and frame whatever the settings, so turning them
on changes no other sample.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import mujoco
import numpy as np

from .streams import plain

BLOCK = 256
MOCAP_BODIES = ("othex", "ee")


class MocapFrame(NamedTuple):
    """One motion-capture frame with both rigid bodies."""

    frame_number: int
    t_capture_s: float  # when the cameras saw the bodies (plant time)
    t_available_s: float  # when the frame can be sent (capture + latency)
    p_W_m: np.ndarray  # (2, 3) positions of MOCAP_BODIES in W
    q_W: np.ndarray  # (2, 4) orientations [w, x, y, z] of their frames in W
    tracked: tuple[bool, bool]


class Mocap:
    def __init__(
        self,
        cfg,
        dt_s: float,
        rng: np.random.Generator,
        data,
        body_id: int,
        site_id: int,
        occlusion_rng: np.random.Generator | None = None,
    ) -> None:
        self._cfg = plain(cfg)  # read at every frame: plain attributes
        self._rng = rng
        self._occ_rng = occlusion_rng
        self._occ_p = cfg.occlusion_rate_per_s / cfg.rate_hz  # start probability per frame
        self._occ_until = [-math.inf, -math.inf]  # per body: occluded while t_capture < this
        self._occ_uniform = np.zeros(0)
        self._data = data
        self._body, self._site = body_id, site_id
        self._period_steps = 1.0 / (cfg.rate_hz * dt_s)
        self._n = 0
        self.next_k = 0
        self.next_available_s = math.inf  # when the oldest queued item becomes available
        self._queue: deque[MocapFrame] = deque()
        self._row = BLOCK
        self._normal = self._uniform = np.zeros(0)

    def capture(self, t_capture_s: float) -> None:
        cfg, d = self._cfg, self._data
        if self._row == BLOCK:  # noise drawn in blocks, the same draws whatever the settings
            self._normal = self._rng.standard_normal((BLOCK, 18))
            self._uniform = self._rng.random((BLOCK, 4))
            if self._occ_rng is not None:
                self._occ_uniform = self._occ_rng.random((BLOCK, 2))
            self._row = 0
        n, u = self._normal[self._row], self._uniform[self._row]
        occ = self._occ_uniform[self._row] if self._occ_rng is not None else None
        self._row += 1
        p = np.empty((2, 3))
        q = np.empty((2, 4))
        p[0], p[1] = d.xpos[self._body], d.site_xpos[self._site]
        q[0] = d.xquat[self._body]
        mujoco.mju_mat2Quat(q[1], d.site_xmat[self._site])
        p += cfg.position_noise_m * n[:6].reshape(2, 3)
        tracked = (bool(u[0] >= cfg.dropout_prob), bool(u[1] >= cfg.dropout_prob))
        if occ is not None and self._occ_p > 0.0:
            # 1e-9 s: the capture times are sums of float steps (0.2 s is 20 frames at 100 Hz)
            until = self._occ_until
            for b in range(2):
                if t_capture_s >= until[b] and occ[b] < self._occ_p:
                    until[b] = t_capture_s + cfg.occlusion_s - 1e-9
            if t_capture_s < until[0] or t_capture_s < until[1]:
                tracked = (tracked[0] and t_capture_s >= until[0],
                           tracked[1] and t_capture_s >= until[1])  # fmt: skip
        for b in range(2):
            if cfg.attitude_noise_rad > 0.0:  # a small rotation in the body frame
                mujoco.mju_quatIntegrate(q[b], n[6 + 3 * b : 9 + 3 * b], cfg.attitude_noise_rad)
            if u[2 + b] < cfg.glitch_prob:
                jump = n[12 + 3 * b : 15 + 3 * b]
                p[b] += cfg.glitch_position_m * jump / max(float(np.linalg.norm(jump)), 1e-12)
        self._queue.append(
            MocapFrame(self._n, t_capture_s, t_capture_s + cfg.latency_s, p, q, tracked)
        )
        self.next_available_s = self._queue[0].t_available_s
        self._n += 1
        self.next_k = math.ceil(self._n * self._period_steps - 1e-9)

    def pop(self, t_now_s: float) -> list[MocapFrame]:
        out = []
        while self._queue and self._queue[0].t_available_s <= t_now_s + 1e-9:
            out.append(self._queue.popleft())
        self.next_available_s = self._queue[0].t_available_s if self._queue else math.inf
        return out
