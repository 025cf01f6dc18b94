"""Frozen servo readings: a servo commanded to move whose reported position does not change.

A Dynamixel's status packet carries no sequence number: a servo (or an adapter, or a firmware)
that keeps answering with the same present position while the shaft turns is, on the bus, a
healthy servo. An encoder at rest legitimately repeats its reading, so repetition alone proves
nothing; what proves it is the command. :class:`FrozenServoJudge` follows, per servo, the
displacement the velocity commands written to it must have produced since its reading last
changed, and judges the reading frozen once that displacement exceeds ``motion_rad``.

The expected displacement is the servo's own command shaping applied to what was written: the
velocity the servo receives (clamped to the driver's limit and rounded to the 0.229 rev/min
register unit, below half of which it does not turn at all), slewed at the servo's profile
acceleration (it does not jump to a new speed), integrated over time. That acceleration is the
robot file's estimate, not a measurement: the judge integrates the profile at half and at twice
it (``ACCEL_RANGE``) and counts only the displacement both agree on (the smaller, when they
have the same sign; none while one has turned back and the other not yet: around a reversal a
servo legitimately dwells on one tick). A servo that tracks its profile within ``motion_rad``
must change its reading: one encoder tick is 2 pi / 4096 = 1.5 mrad. A reading that changes
clears the count (and the verdict): frozen means "frozen until it moves again".

Pure: commands and readings with their times in, verdicts out. No clock, no I/O.
"""

from __future__ import annotations

import math

from .dynamixel import rad_s_to_units, units_to_rad_s

ACCEL_RANGE = (0.5, 2.0)  # the servo's true profile acceleration, times the robot file's


class FrozenServoJudge:
    """Per servo: is its reported position frozen while its commands say it moves?"""

    def __init__(
        self, n_servos: int, motion_rad: float, accel_rad_s2: tuple[float, ...], v_limit_rad_s
    ):
        """``motion_rad``: the commanded displacement (motor side) beyond which an unchanged
        reading is frozen; ``accel_rad_s2``: each servo's profile acceleration;
        ``v_limit_rad_s``: the driver's clamp on the commands."""
        if motion_rad <= 0.0 or len(accel_rad_s2) != n_servos or min(accel_rad_s2) <= 0.0:
            raise ValueError("FrozenServoJudge: motion_rad and accelerations must be > 0")
        self.motion_rad = motion_rad
        lo, hi = ACCEL_RANGE
        self.accel = tuple((lo * float(a), hi * float(a)) for a in accel_rad_s2)
        self.v_limit = float(v_limit_rad_s)
        n = n_servos
        self._v_cmd = [0.0] * n  # the velocity the servo was last given (rad/s)
        # per servo, at the slowest and the fastest acceleration: the slewed velocity (rad/s)
        # and the displacement since the reading last changed (rad)
        self._v_profile = [[0.0, 0.0] for _ in range(n)]
        self._moved = [[0.0, 0.0] for _ in range(n)]
        self._t_cmd = -math.inf  # when the expected motion was last integrated
        self._position: list[float | None] = [None] * n  # the last reading
        self.expected_rad = [0.0] * n  # the displacement both profiles agree on
        self.frozen = [False] * n
        self.judged = 0  # readings judged frozen (counted once per episode)

    def command(self, t_s: float, v_motor_rad_s) -> None:
        """The velocities written to the servos at ``t_s`` (before the driver's clamp)."""
        self._advance(t_s)
        lim = self.v_limit
        for j, v in enumerate(v_motor_rad_s):
            v = 0.0 if math.isnan(v) else max(-lim, min(lim, v))
            self._v_cmd[j] = units_to_rad_s(rad_s_to_units(v))  # what the servo receives

    def reading(self, t_s: float, position_rad) -> list[bool]:
        """A reading of every servo's present position at ``t_s``: which are frozen."""
        self._advance(t_s)
        for j, p in enumerate(position_rad):
            if p != self._position[j]:  # integer ticks times the unit: exact comparison
                self._position[j] = p
                self._moved[j] = [0.0, 0.0]
                self.expected_rad[j] = 0.0
                self.frozen[j] = False
            elif not self.frozen[j] and abs(self.expected_rad[j]) > self.motion_rad:
                self.frozen[j] = True
                self.judged += 1
        return self.frozen

    def _advance(self, t_s: float) -> None:
        """The expected motion from the last call to ``t_s`` (the slewed commands, integrated
        exactly: a trapezoid while slewing, then constant)."""
        dt = t_s - self._t_cmd
        self._t_cmd = max(self._t_cmd, t_s)
        if not dt > 0.0 or math.isinf(dt):
            return
        for j, target in enumerate(self._v_cmd):
            moved, vp = self._moved[j], self._v_profile[j]
            for i, a in enumerate(self.accel[j]):
                v0 = vp[i]
                dv = target - v0
                t_slew = min(abs(dv) / a, dt)
                v1 = v0 + math.copysign(a * t_slew, dv)
                moved[i] += 0.5 * (v0 + v1) * t_slew + v1 * (dt - t_slew)
                vp[i] = v1
            slow, fast = moved
            agree = slow * fast > 0.0
            self.expected_rad[j] = min(slow, fast, key=abs) if agree else 0.0
