"""Whether a propeller is gone while its motor spins on: judged from the motors' currents.

A motor's shaft power is its propeller's drag, c_d w^2 times 2 pi w, so its current is
proportional to |w|^3 (plus an idle current); a motor whose propeller broke off or slipped
draws little more than idle at any speed, while its speed telemetry looks normal (the ESC
holds the commanded speed). No constant of the motor is needed: each motor's current per
|w|^3 is compared with the median of the other running ones, and a motor below
``current_ratio`` of it for ``hold_s`` has lost its propeller. Only motors above
``speed_min_hz`` are judged (near idle the idle current dominates).

Pure: :meth:`PropellerLossJudge.update` takes the measured speeds and currents and their time,
and returns the motor (1-based) judged to have lost its propeller, or 0; the verdict latches.
"""

from __future__ import annotations

import math


class PropellerLossJudge:
    def __init__(self, current_ratio: float, hold_s: float, speed_min_hz: float):
        self.current_ratio = current_ratio
        self.hold_s = hold_s
        self.speed_min_hz = speed_min_hz
        self.lost = 0  # the latched verdict (motor number, 1-based)
        self._since: dict[int, float] = {}

    def update(self, t_s: float, speed_hz, current_a) -> int:
        if self.lost:
            return self.lost
        k = []
        for w, c in zip(speed_hz, current_a, strict=True):
            w = abs(float(w))
            k.append(float(c) / w**3 if w >= self.speed_min_hz and math.isfinite(c) else None)
        for i, ki in enumerate(k):
            others = sorted(x for j, x in enumerate(k) if j != i and x is not None)
            if ki is None or len(others) < 3:
                self._since.pop(i, None)
                continue
            ref = others[len(others) // 2]
            if ki < self.current_ratio * ref:
                t0 = self._since.setdefault(i, t_s)
                if t_s - t0 >= self.hold_s:
                    self.lost = i + 1
                    return self.lost
            else:
                self._since.pop(i, None)
        return 0
