"""What SIGTERM and SIGINT do to a running daemon: a safe stop, not a drop.

First signal: if the vehicle is airborne, the flight sequence is told to land and the daemon
keeps running until the motors are stopped (landing, then the tk3 link's ramp-down); with the
motors on but on the ground, they are stopped; otherwise the daemon stops at once. A second
signal, or ``timeout_s`` of stack time without reaching the ground, stops the daemon at once:
its tk3 link then sends the stop frame (the motors stop wherever the vehicle is), which is the
operator's explicit choice or the last resort.

With a mission flying, the first signal is the mission's abort instead (the failsafe's
retreat from the pipe, then the landing: :mod:`flightstack.mission.machine`): a plain landing
would first play the plan to its end.
"""

from __future__ import annotations

import sys

from ..control.flight_sequence import AIRBORNE, MOTORS_ON, Command, Phase


class SafeStop:
    def __init__(self, executive, flight=None, timeout_s: float = 60.0, mission=None):
        self.executive = executive
        self.flight = flight  # the FlightTask, or None when the daemon runs without one
        self.mission = mission  # the MissionTask, or None
        self.timeout_s = timeout_s
        self.requests = 0
        self._deadline_s: float | None = None

    def request(self) -> None:
        """From the signal handler: only flags are set here; ``done`` does the work."""
        self.requests += 1

    def done(self) -> bool:
        """After every tick: True when the executive should stop now."""
        if self.requests == 0:
            return False
        if self.requests > 1 or self.flight is None:
            return True
        phase = self.flight.phase
        now = self.executive.clock.now()
        if self._deadline_s is None:
            self._deadline_s = now + self.timeout_s
            if self.mission is not None and self.mission.flying:
                self._say(f"stop requested in {self.mission.phase.value}: mission abort")
                self.mission.abort("stop requested")
            elif phase in AIRBORNE:
                self._say(f"stop requested in {phase.value}: landing first")
                self.flight.command(Command.LAND)
            elif phase in MOTORS_ON:
                self._say(f"stop requested in {phase.value}: stopping the motors")
                self.flight.command(Command.STOP)
        if phase not in MOTORS_ON or phase is Phase.FAILED:
            return True
        if now > self._deadline_s:
            self._say(f"not on the ground after {self.timeout_s:g} s: stopping now")
            return True
        return False

    @staticmethod
    def _say(text: str) -> None:
        print(f"flightstack: {text}", file=sys.stderr, flush=True)
