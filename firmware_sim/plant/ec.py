"""Eddy-current pen probe and instrument: a complex signal from the true probe geometry.

Physics (instrument units u, coefficients in the scenario's ``ec`` section):

    g_eff = max(gap, 0) + tilt_gap_m_per_rad * tilt          tilt lifts the coil's far edge
    w_l   = liftoff_air * (1 - exp(-g_eff / liftoff_gap_scale_m))   saturates in the air
    w_w   = weld_peak * exp(-g_eff / weld_gap_scale_m) * exp(-d^2 / (2 (width/2)^2))
    w     = offset + w_l e^{i liftoff_phase} + w_w e^{i weld_phase} + drift + noise

``d`` is the distance to the weld plane, so the weld response spans about the bead width and
fades as the probe lifts off. Lift-off and weld move the signal along two different
directions of the complex plane: a PCA calibration of a recording finds them, and the
projections are the paper's ``w_l`` (contact when < 15: a gap below ~1 mm with the nominal
numbers) and ``w_w`` (weld when > 1.4, peak 4 u in contact). Drift is a slow random walk
(thermal), noise is white per sample. Samples are produced at ``rate_hz`` and become
available ``latency_s`` later (the real instrument streams over a radio link).
"""

from __future__ import annotations

import cmath
import math
from collections import deque
from typing import NamedTuple

import numpy as np

from .streams import plain

BLOCK = 256


class EcSample(NamedTuple):
    """One eddy-current instrument sample."""

    seq: int
    t_sample_s: float
    t_available_s: float
    w: complex  # instrument units


def ec_components(cfg, gap_m: float, tilt_rad: float, weld_distance_m: float, weld_width_m: float):
    """Noise-free ``(w_l, w_w)`` for a probe geometry: the model above, without drift/noise."""
    g_eff = max(gap_m, 0.0) + cfg.tilt_gap_m_per_rad * abs(tilt_rad)
    w_l = cfg.liftoff_air * (1.0 - math.exp(-g_eff / cfg.liftoff_gap_scale_m))
    sigma = 0.5 * weld_width_m
    across = math.exp(-0.5 * (weld_distance_m / sigma) ** 2)
    w_w = cfg.weld_peak * math.exp(-g_eff / cfg.weld_gap_scale_m) * across
    return w_l, w_w


class EddyCurrent:
    def __init__(self, cfg, dt_s: float, rng: np.random.Generator, weld_width_m: float) -> None:
        self._cfg = plain(cfg)  # read at every sample: plain attributes
        self._rng = rng
        self._width = weld_width_m
        self._dir_l = cmath.exp(1j * cfg.liftoff_phase_rad)
        self._dir_w = cmath.exp(1j * cfg.weld_phase_rad)
        self._offset = complex(cfg.offset[0], cfg.offset[1])
        self._drift = 0.0j
        self._drift_step = cfg.drift_walk_per_sqrt_s * math.sqrt(1.0 / cfg.rate_hz)
        self._period_steps = 1.0 / (cfg.rate_hz * dt_s)
        self._n = 0
        self.next_k = 0
        self.next_available_s = math.inf  # when the oldest queued item becomes available
        self._queue: deque[EcSample] = deque()
        self._noise: list[list[float]] = []
        self._row = 0

    def signal(self, gap_m: float, tilt_rad: float, weld_distance_m: float) -> complex:
        """Noise-free complex signal (offset included, drift and noise excluded)."""
        w_l, w_w = ec_components(self._cfg, gap_m, tilt_rad, weld_distance_m, self._width)
        return self._offset + w_l * self._dir_l + w_w * self._dir_w

    def capture(self, t_sample_s: float, gap_m: float, tilt_rad: float, weld_d_m: float) -> None:
        if self._row == len(self._noise):  # noise drawn in blocks: one draw per 256 samples
            self._noise = self._rng.standard_normal((BLOCK, 4)).tolist()
            self._row = 0
        n = self._noise[self._row]
        self._row += 1
        self._drift += self._drift_step * complex(n[2], n[3])
        noise = self._cfg.noise * complex(n[0], n[1])
        w = self.signal(gap_m, tilt_rad, weld_d_m) + self._drift + noise
        t_avail = t_sample_s + self._cfg.latency_s
        self._queue.append(EcSample(self._n, t_sample_s, t_avail, w))
        self.next_available_s = self._queue[0].t_available_s
        self._n += 1
        self.next_k = math.ceil(self._n * self._period_steps - 1e-9)

    def pop(self, t_now_s: float) -> list[EcSample]:
        out = []
        while self._queue and self._queue[0].t_available_s <= t_now_s + 1e-9:
            out.append(self._queue.popleft())
        self.next_available_s = self._queue[0].t_available_s if self._queue else math.inf
        return out
