"""The arm bus on a thread of its own: the executive hands a command over and takes the newest
reading back, and never waits for the servos.

A bus cycle (sync write of the goal velocities, sync read of positions and velocities, now and
then one servo's health) takes 0.5-2 ms, most of it waiting for the servos' answers; inside a
1 kHz tick it would hold the loop for that long. :class:`ArmBusThread` runs the cycles of one
:class:`~flightstack.drivers.arm_dynamixel.DynamixelArm` on a daemon thread: :meth:`request`
(non-blocking) asks for one cycle with a command, :meth:`take` (non-blocking) returns the
newest finished cycle once. The reading is stamped when its answer arrived (``clock()``, the
stack's clock on the wall: ``time.perf_counter``). A request made while a cycle still runs
replaces the pending command (``busy_skips`` counts it): commands are states, not events.
A fault on the bus ends no thread: the cycle reports it (``error``) and the next one retries.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from ..core.os_thread import name_os_thread
from .arm_dynamixel import ArmReading, DynamixelArm, ServoHealth


@dataclass(slots=True)
class ArmCycle:
    """One finished bus cycle."""

    t_request_s: float  # stack time of the request
    t_sample_s: float  # when the answer arrived (stack clock)
    reading: ArmReading | None  # None: the read failed (counted by the driver)
    health: ServoHealth | None
    duration_s: float  # wall time of the cycle
    error: str = ""  # an exception the cycle raised, if any


class ArmBusThread:
    """Runs the bus cycles of ``arm`` on a daemon thread (see the module docstring)."""

    def __init__(self, arm: DynamixelArm, clock: Callable[[], float] = time.perf_counter):
        self.arm = arm
        self.clock = clock
        self.busy_skips = 0  # requests that found the previous cycle still running
        self.cycles = 0
        self.max_cycle_s = 0.0
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._command: tuple[list[float], float] | None = None
        self._result: ArmCycle | None = None
        self._busy = False
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="arm-bus", daemon=True)
        self._thread.start()

    def request(self, v_motor_rad_s: list[float], t_s: float) -> None:
        """Ask for one cycle writing ``v_motor_rad_s`` (returns at once)."""
        with self._lock:
            if self._busy or self._command is not None:
                self.busy_skips += 1
            self._command = (v_motor_rad_s, t_s)
        self._wake.set()

    def take(self) -> ArmCycle | None:
        """The newest finished cycle, once (None if none finished since the last take)."""
        with self._lock:
            r, self._result = self._result, None
        return r

    def stop(self, timeout_s: float = 1.0) -> None:
        """End the thread after its current cycle (the caller then closes the arm)."""
        self._stop = True
        self._wake.set()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        name_os_thread("arm-bus")
        while True:
            self._wake.wait()
            self._wake.clear()
            if self._stop:
                return
            with self._lock:
                job, self._command = self._command, None
                self._busy = job is not None
            if job is None:
                continue
            v, t_req = job
            t0 = time.perf_counter()
            reading = health = None
            error = ""
            try:
                self.arm.write_velocities(v)
                reading = self.arm.read_state()
                health = self.arm.poll_health(t_req)
            except Exception as e:  # a bus gone (cable pulled): reported, retried next cycle
                error = f"{type(e).__name__}: {e}"
            t1 = time.perf_counter()
            cycle = ArmCycle(t_req, self.clock(), reading, health, t1 - t0, error)
            with self._lock:
                self._result = cycle
                self._busy = False
                self.cycles += 1
                self.max_cycle_s = max(self.max_cycle_s, t1 - t0)
