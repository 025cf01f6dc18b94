"""What SIGTERM and SIGINT do to a running daemon: a safe stop, not a drop.

**First signal**: with the motors on or a mission flying, it is reported to the supervisor
(``mission/cmd`` STOP), which decides what it means where the vehicle is
(:mod:`flightstack.safety.supervisor`, rule ``mission.stop``): a mission's retreat from the
pipe then its landing, a plain flight's landing, the motors stopped on the ground; the daemon
keeps running until the motors are stopped. Otherwise the daemon stops at once.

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

**On the bus.** The safe stop is a task (``tasks.safe_stop``): the signal handler only counts
(:meth:`SafeStopTask.request`); its run reads the flight sequence's phase on ``flight`` and
the mission's on ``mission`` (either absent: no such task, or not run yet), reports the stop
on ``mission/cmd`` (STOP, "stop requested"), and sets :meth:`SafeStopTask.done`, which
``flightstack run`` asks after every tick. A signal is acted upon at the task's first run
after it; the supervisor decides at its first run after that.
"""

from __future__ import annotations

import sys

from ..control.flight_sequence import AIRBORNE, MOTORS_ON, Phase
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import FlightStatus, MissionCommand, MissionStatus
from ..mission.machine import FINAL, MissionPhase

NOT_FLYING = (MissionPhase.WAITING, MissionPhase.PREFLIGHT, *FINAL)


class SafeStopTask(Task):
    name = "safe_stop"
    requests = ("flight", "mission")  # read when present (module docstring)
    outputs = ("mission/cmd",)

    def __init__(self, timing: TaskTiming, timeout_s: float = 60.0, name: str | None = None):
        super().__init__(timing, name)
        self.timeout_s = timeout_s
        self.requests_seen = 0  # signals counted
        self._handled = 0  # requests acted upon
        self._deadline_s: float | None = None
        self._done = False
        self._seq = 0

    def setup(self, bus: TaskBus) -> None:
        self.sub_flight = bus.latest("flight", FlightStatus)
        self.sub_mission = bus.latest("mission", MissionStatus)
        self.pub_mission = bus.publisher("mission/cmd", MissionCommand)

    def request(self) -> None:
        """From the signal handler: only a count here; the next run does the work."""
        self.requests_seen += 1

    def done(self) -> bool:
        """After every tick: True when the executive should stop now."""
        return self._done

    def _mission_flying(self) -> MissionPhase | None:
        m = self.sub_mission.get()
        if m is None:
            return None
        phase = MissionPhase(m.phase)
        return None if phase in NOT_FLYING else phase

    def step(self, t_s: float) -> None:
        if self.requests_seen == 0 or self._done:
            return
        f = self.sub_flight.get()
        if f is None:  # no flight task (or it never ran): no motor was started
            self._done = True
            return
        phase = Phase(f.phase)
        if self._deadline_s is None:
            self._handled = 1
            self._deadline_s = t_s + self.timeout_s
            self._first(t_s, phase)
        if self.requests_seen > self._handled:  # another signal since the last run
            self._handled = self.requests_seen
            if phase in AIRBORNE:
                self._say(
                    f"stop requested again in {phase.value}: still landing (the ground "
                    "station's forced disarm or SIGKILL cuts the motors)"
                )
            else:
                self._say(f"stop requested again in {phase.value}: stopping now")
                self._done = True
                return
        if t_s > self._deadline_s:
            if phase in MOTORS_ON:
                self._say(f"not on the ground after {self.timeout_s:g} s: stopping now")
            self._done = True
            return
        if phase not in MOTORS_ON or phase is Phase.FAILED:
            # motors off: a mission still flying ends at its next run (its outcome, in
            # the log and on the ground station, is "aborted: stop requested")
            self._done = self._mission_flying() is None

    def _first(self, t_s: float, phase: Phase) -> None:
        mission = self._mission_flying()
        if mission is None and phase not in MOTORS_ON:
            return
        where = mission.value if mission is not None else phase.value
        self._say(f"stop requested in {where}: reported to the supervisor")
        self._seq += 1
        self.pub_mission.publish(
            MissionCommand(t_s, t_s, action=MissionCommand.STOP, seq=self._seq, source=self.name)
        )

    @staticmethod
    def _say(text: str) -> None:
        print(f"flightstack: {text}", file=sys.stderr, flush=True)
