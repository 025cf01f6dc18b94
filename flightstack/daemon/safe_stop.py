"""What SIGTERM and SIGINT do to a running daemon: a safe stop, not a drop.

**First signal**: if the vehicle is airborne, the flight sequence is told to land and the
daemon keeps running until the motors are stopped (landing, then the tk3 link's ramp-down);
with the motors on but on the ground, they are stopped; otherwise the daemon stops at once.
With a mission flying, the first signal is the mission's abort instead (the failsafe's
retreat from the pipe, then the landing: :mod:`flightstack.mission.machine`): a plain landing
would first play the plan to its end.

**A second (or later) signal** stops the daemon at once only where that is safe: motors off,
or motors on with the vehicle on the ground (motor start, ramp-down): its tk3 link then sends
the stop frame. In the air it changes nothing and says so: the landing goes on. Why: stopping
the daemon in the air stops the motors wherever the vehicle is (a fall from ~1 m is 4.4 m/s at
the ground, beside a pipe), and a repeated Ctrl-C or ``systemctl stop`` is impatience, not a
decision to drop the vehicle. That decision has its own commands: the ground station's forced
disarm (MAV_CMD_COMPONENT_ARM_DISARM, param2 21196: the emergency stop) or SIGKILL (the
board's watchdog then drops the motors to their slowest speed after 0.5 s).

**The timeout**: ``timeout_s`` of stack time after the first signal without reaching the
ground (``flight.stop_timeout_s``), the daemon stops at once: the last resort of a landing that
does not end (the motors stop where the vehicle is).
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
        self._handled = 0  # requests acted upon
        self._deadline_s: float | None = None

    def request(self) -> None:
        """From the signal handler: only flags are set here; ``done`` does the work."""
        self.requests += 1

    def done(self) -> bool:
        """After every tick: True when the executive should stop now."""
        if self.requests == 0:
            return False
        if self.flight is None:
            return True
        phase = self.flight.phase
        now = self.executive.clock.now()
        if self._deadline_s is None:
            self._handled = 1
            self._deadline_s = now + self.timeout_s
            self._first(phase)
        if self.requests > self._handled:  # another signal since the last tick
            self._handled = self.requests
            if phase in AIRBORNE:
                self._say(
                    f"stop requested again in {phase.value}: still landing (the ground "
                    "station's forced disarm or SIGKILL cuts the motors)"
                )
            else:
                self._say(f"stop requested again in {phase.value}: stopping now")
                return True
        if now > self._deadline_s:
            if phase in MOTORS_ON:
                self._say(f"not on the ground after {self.timeout_s:g} s: stopping now")
            return True
        if phase not in MOTORS_ON or phase is Phase.FAILED:
            # motors off: a mission still flying ends at its next run (its outcome, in
            # the log and on the ground station, is "aborted: stop requested")
            return self.mission is None or not self.mission.flying
        return False

    def _first(self, phase: Phase) -> None:
        if self.mission is not None and self.mission.flying:
            self._say(f"stop requested in {self.mission.phase.value}: mission abort")
            self.mission.abort("stop requested")
        elif phase in AIRBORNE:
            self._say(f"stop requested in {phase.value}: landing first")
            self.flight.command(Command.LAND)
        elif phase in MOTORS_ON:
            self._say(f"stop requested in {phase.value}: stopping the motors")
            self.flight.command(Command.STOP)

    @staticmethod
    def _say(text: str) -> None:
        print(f"flightstack: {text}", file=sys.stderr, flush=True)
