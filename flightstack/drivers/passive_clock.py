"""Time stamps on the host clock for samples stamped by a sensor (sequence numbers or times).

:class:`PassiveClock` implements the passive synchronisation of E. Olson, "A passive solution
to the sensor synchronization problem" (IROS 2010), as the LAAS rotorcraft component does: the
sensor's own clock is reconstructed from the sequence numbers (``ds / rate``); the offset to the
host clock is the smallest transport delay seen so far, relaxed by a small drift allowance per
sample, so that a late (jittered) arrival does not move the stamps while a sensor clock that
runs slow is still followed. The offset is reset after a large loss (the 8-bit sequence may
have wrapped) or when the stamp falls more than ``reset_s`` behind the arrival (the sensor is
not sending at the rate it was asked for).

The stamps of a stream never go back: after a reset on a late sample (stamped at its arrival),
the next samples can bring a smaller delay, and so an earlier stamp, than the late one had;
such a stamp is held a hair (``min_step`` of a period) after the previous one, so that the
estimator does not drop it as out of order, and the stamps rejoin the model within a few
samples. In lockstep the stamps are one period apart and the hold never acts.

:class:`RemoteClock` applies the same estimator to a sensor that sends its own time stamps
(the EC instrument): the offset is the smallest ``remote - arrival`` seen, relaxed by the drift
allowance, reset when the stamps fall ``reset_s`` behind the arrivals or jump backwards.

In lockstep SITL the arrival times are the simulated times at which the plant emitted the
samples, so the stamps equal them exactly and the stack's clock follows the IMU sequence.
"""

from __future__ import annotations

import math


class PassiveClock:
    def __init__(
        self,
        rate_hz: float,
        drift: float = 1e-3,
        max_gap: int = 16,
        reset_s: float = 0.005,
        min_step: float = 1e-3,
    ) -> None:
        if rate_hz <= 0.0:
            raise ValueError(f"PassiveClock needs a positive rate, got {rate_hz}")
        self.period_s = 1.0 / rate_hz
        self.min_step_s = min_step * self.period_s
        self.drift = drift
        self.max_gap = max_gap
        self.reset_s = reset_s
        self.resets = 0  # offset resets (large loss, or stamps behind the arrivals)
        self.held = 0  # stamps held after the previous one instead of going back
        self.reset()

    def reset(self) -> None:
        self._seq: int | None = None
        self._remote_s = 0.0
        self._offset_s = -math.inf
        self._last_t_s = -math.inf

    def stamp(self, seq: int, arrival_s: float) -> float:
        """Sample time on the host clock of the sample ``seq`` that arrived at ``arrival_s``."""
        period_s = self.period_s
        if self._seq is None:
            ds = 0
        else:
            ds = (seq - self._seq) & 0xFF
            if ds > self.max_gap:
                self._offset_s = -math.inf
                self.resets += 1
            else:
                self._offset_s -= self.drift * ds * period_s
        self._seq = seq
        remote_s = self._remote_s = self._remote_s + ds * period_s
        delay_bound = remote_s - arrival_s
        offset_s = self._offset_s
        if delay_bound > offset_s:
            offset_s = self._offset_s = delay_bound
        t_s = remote_s - offset_s
        if arrival_s - t_s > self.reset_s:
            self._offset_s = delay_bound
            self.resets += 1
            t_s = arrival_s
        if t_s < self._last_t_s + self.min_step_s:
            self.held += 1
            t_s = self._last_t_s + self.min_step_s
        self._last_t_s = t_s
        return t_s


class RemoteClock:
    """Host time of samples that carry the sensor's own time stamp (s, unwrapped)."""

    def __init__(self, drift: float = 1e-3, reset_s: float = 0.005) -> None:
        self.drift = drift
        self.reset_s = reset_s
        self.resets = 0
        self.reset()

    def reset(self) -> None:
        self._remote_s: float | None = None
        self._offset_s = -math.inf

    def stamp(self, remote_s: float, arrival_s: float) -> float:
        if self._remote_s is not None:
            dt = remote_s - self._remote_s
            if dt < 0.0:  # the sensor's clock restarted
                self._offset_s = -math.inf
                self.resets += 1
            else:
                self._offset_s -= self.drift * dt
        self._remote_s = remote_s
        delay_bound = remote_s - arrival_s
        if delay_bound > self._offset_s:
            self._offset_s = delay_bound
        t_s = remote_s - self._offset_s
        if arrival_s - t_s > self.reset_s:
            self._offset_s = delay_bound
            self.resets += 1
            t_s = arrival_s
        return t_s


class RateMeter:
    """Measured rate of a stream over consecutive windows of ``window_s`` (host clock)."""

    def __init__(self, window_s: float = 0.25) -> None:
        self.window_s = window_s
        self.reset(-math.inf)

    def reset(self, now_s: float) -> None:
        self._start_s = now_s
        self._count = 0
        self.rate_hz = math.nan  # nan until a first full window has elapsed
        self.last_s = -math.inf  # arrival of the latest sample

    def tick(self, now_s: float) -> None:
        self._count += 1
        self.last_s = now_s

    def update(self, now_s: float) -> float:
        """Close the window if it has elapsed; returns the latest measured rate."""
        if self._start_s == -math.inf:
            self._start_s = now_s
        elapsed = now_s - self._start_s
        if elapsed >= self.window_s:
            self.rate_hz = self._count / elapsed
            self._start_s = now_s
            self._count = 0
        return self.rate_hz
