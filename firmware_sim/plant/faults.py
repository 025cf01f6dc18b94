"""Faults on a schedule, as data.

A fault names a device (``imu``, ``mocap``, ``ec``, ``motors``, ``servos``), a kind, an index
(motor 0-5, servo 0-1, MoCap body 0 ``othex`` / 1 ``ee``), a start, a duration and a
magnitude. ``stall`` and ``thrust_loss`` act on the physics and the plant applies them
(a stalled motor stops with its emergency flag; a stalled servo shuts its torque off with an
overload error; ``thrust_loss`` scales a propeller's thrust and drag by ``1 - magnitude``:
the shaft load, and the current it draws, go with it). The other kinds change what a device
emits, so the device emulators apply them, reading which faults are active from the plant:
``off`` (nothing sent), ``stuck`` (the last value repeated), ``noisy`` (extra noise,
``magnitude`` times the configured std), ``delayed`` (``magnitude`` seconds more latency) and
``garbage`` (corrupted bytes on the wire).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PHYSICAL_KINDS = ("stall", "thrust_loss")


@dataclass(frozen=True)
class Fault:
    device: str
    kind: str
    index: int
    start_s: float
    end_s: float
    magnitude: float


class FaultSchedule:
    def __init__(self, entries, dt_s: float) -> None:
        self.faults = tuple(
            Fault(e.device, e.kind, e.index, e.start_s, e.start_s + e.duration_s, e.magnitude)
            for e in entries
        )
        events = []
        for n, f in enumerate(self.faults):
            events.append((math.ceil(f.start_s / dt_s - 1e-9), 1, n))
            events.append((math.ceil(f.end_s / dt_s - 1e-9), 0, n))
        # At one tick, ends before starts, then in file order: deterministic.
        self._events = sorted(events)
        self._next = 0
        self._active: set[int] = set()
        self.active: tuple[Fault, ...] = ()
        self.next_k = self._events[0][0] if self._events else math.inf

    def advance(self, k: int) -> list[tuple[Fault, bool]]:
        """Events due at tick ``k``: ``(fault, started)`` pairs, in order."""
        changes = []
        while self._next < len(self._events) and self._events[self._next][0] <= k:
            _, started, n = self._events[self._next]
            self._next += 1
            (self._active.add if started else self._active.discard)(n)
            changes.append((self.faults[n], bool(started)))
        self.active = tuple(self.faults[n] for n in sorted(self._active))
        self.next_k = self._events[self._next][0] if self._next < len(self._events) else math.inf
        return changes
