"""A bound on how far the propeller speed command may lead the motors: their acceleration,
and so their current, stays below what the ESCs allow.

A propeller's current grows with its acceleration as well as its speed (the shaft power is
``2 pi |w| (c_d w^2 + J 2 pi |dw/dt|)``): a step in the speed command makes the ESC's speed
loop accelerate the rotor as hard as it can, and a step of a few tens of rev/s near full
speed draws more than the motor board allows (tk3: the board cuts that motor and reports an
emergency). A closed loop at 500 Hz never asks that; a command that jumps does (a switch to
a safe output, a loop that ran once in tens of milliseconds and finds the vehicle far off).

:class:`MotorSlew` keeps a first-order model of each motor (the robot file's
``propeller.time_constant_s``, advanced by the time between two commands, as the speed loop
follows the last command meanwhile) and holds each command within ``accel_max * tau`` of the
model's speed: the model's acceleration ``(command - w) / tau`` is then at most ``accel_max``.
A command within that band passes unchanged, bit for bit. Pure: no bus, no clock.
"""

from __future__ import annotations

import math


class MotorSlew:
    """Limits unsigned propeller speed commands (rev/s), one call per command sent."""

    def __init__(self, n: int, time_constant_s: float, accel_max_hz_s: float):
        if time_constant_s <= 0.0 or accel_max_hz_s <= 0.0:
            raise ValueError("MotorSlew needs a positive time constant and acceleration")
        self.n = n
        self.tau_s = time_constant_s
        self.lead_max_hz = accel_max_hz_s * time_constant_s
        self.limited = 0  # commands with at least one motor held back, since start
        self._t_s: float | None = None
        self._model = [0.0] * n  # the motors' speeds as the model sees them
        self._last = [0.0] * n  # the last command sent

    def reset(self) -> None:
        """Forget the motors' state: the next command passes as it is and starts the model."""
        self._t_s = None

    def limit(self, t_s: float, w_hz: list[float]) -> tuple[list[float], bool]:
        """The command to send at ``t_s`` for the desired speeds ``w_hz``, and whether any
        motor was held back."""
        if self._t_s is None:
            self._t_s = t_s
            self._model = list(w_hz)
            self._last = list(w_hz)
            return self._last, False
        dt = t_s - self._t_s
        self._t_s = t_s
        model, last = self._model, self._last
        if dt > 0.0:
            a = 1.0 - math.exp(-dt / self.tau_s)
            for i in range(self.n):
                model[i] += (last[i] - model[i]) * a
        lead, held = self.lead_max_hz, False
        out = [0.0] * self.n
        for i in range(self.n):
            w, m = w_hz[i], model[i]
            if w > m + lead:
                w, held = m + lead, True
            elif w < m - lead:
                w, held = m - lead, True
            out[i] = w
        if held:
            self.limited += 1
        self._last = out
        return out, held
