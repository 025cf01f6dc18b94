"""The arm bus in a process of its own: the executive hands a command over and takes the
newest reading back, and never waits for the servos nor shares Python's GIL with their driver.

A bus cycle (sync write of the goal velocities, sync read of positions and velocities, now and
then one servo's health) takes 0.5-2 ms, most of it waiting for the servos' answers, and
~0.4 ms of pure-Python packet work in ``dynamixel-sdk``. On a thread of the daemon that work
holds the GIL in 200 µs slices against the 1 kHz loop (measured: 0.5-2 ms stalls of the loop
in 3-8 GIL hand-overs, 20 missed periods a second); in a process it costs the loop only the
hand-over (a pipe write and a poll, ~30 µs per cycle).

:class:`ArmBusProcess` starts the process (``spawn``: a fresh interpreter, no copy of the
daemon's threads), which opens the bus (:meth:`DynamixelArm.open`: pings, velocity mode,
torque on) and reports whether it could; then :meth:`request` (non-blocking) asks for one
cycle with a command and :meth:`take` (non-blocking) returns the newest finished cycle once.
A request sent while a cycle runs is merged with any later one (the process keeps the newest
and counts the others in ``busy_skips``): commands are states, not events. The reading is
stamped when its answer arrived on ``time.perf_counter`` (CLOCK_MONOTONIC on Linux: the same
clock in both processes, the stack's clock on the wall). A fault on the bus ends nothing: the
cycle reports it (``error``) and the next retries. A process that died is reported by
:meth:`take` as a cycle with an error and no reading, every time it is asked (the arm's health
then goes silent, which the mission treats as an arm fault).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import time
from dataclasses import dataclass, field

from .dynamixel import ArmConfig, ArmError, ArmReading, DynamixelArm, ServoHealth

START_TIMEOUT_S = 20.0  # the child imports the SDK and pings both servos (three tries each)


@dataclass(slots=True)
class ArmCycle:
    """One finished bus cycle."""

    t_request_s: float  # stack time of the request
    t_sample_s: float  # when the answer arrived (stack clock)
    reading: ArmReading | None  # None: the read failed (counted by the driver)
    health: ServoHealth | None
    duration_s: float  # wall time of the cycle
    error: str = ""  # an exception the cycle raised, if any
    counters: dict[str, int] = field(default_factory=dict)  # the driver's, after the cycle


class ArmProcessError(ArmError):
    """The arm's process could not open the bus (the reason is the child's)."""


class ArmBusProcess:
    """Runs the bus cycles of one arm in a child process (see the module docstring)."""

    def __init__(self, config: ArmConfig):
        self.config = config
        self.busy_skips = 0  # requests replaced by a newer one before their cycle ran
        self.cycles = 0
        self.max_cycle_s = 0.0
        self._counters: dict[str, int] = {}
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=_serve, args=(config, child), name="arm-bus", daemon=True)
        self._proc.start()
        child.close()
        self._dead = ""
        if not self._conn.poll(START_TIMEOUT_S):
            self.stop()
            raise ArmProcessError(f"the arm process did not open {config.path} in time")
        status = self._conn.recv()
        if status != "ok":
            self.stop()
            raise ArmProcessError(status)

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def request(self, v_motor_rad_s: list[float], t_s: float) -> None:
        """Ask for one cycle writing ``v_motor_rad_s`` (returns at once)."""
        if self._dead:
            return
        try:
            self._conn.send((list(v_motor_rad_s), t_s))
        except (OSError, EOFError) as e:
            self._dead = f"arm process gone: {e}"

    def take(self) -> ArmCycle | None:
        """The newest finished cycle, once (None if none finished since the last take)."""
        newest = None
        try:
            while not self._dead and self._conn.poll(0):
                newest = self._conn.recv()
        except (OSError, EOFError):
            self._dead = f"arm process gone (exit code {self._proc.exitcode})"
        if newest is not None:
            c: ArmCycle = newest
            self.cycles += 1
            self.max_cycle_s = max(self.max_cycle_s, c.duration_s)
            self.busy_skips = c.counters.get("busy_skips", self.busy_skips)
            self._counters = c.counters
            return c
        if self._dead:
            now = time.perf_counter()
            return ArmCycle(now, now, None, None, 0.0, self._dead, self._counters)
        return None

    def counters(self) -> dict[str, int]:
        """The driver's counters as of the newest cycle taken (``DynamixelArm.counters``)."""
        return dict(self._counters)

    def stop(self, timeout_s: float = 2.0) -> None:
        """Zero velocity on the servos, close the bus, end the process (then killed)."""
        with contextlib.suppress(OSError, EOFError):
            self._conn.send(None)
        self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(1.0)
        self._conn.close()
        self._dead = self._dead or "arm process stopped"


def _serve(config: ArmConfig, conn) -> None:
    """The child: open the arm, then one cycle per request (the newest of those waiting)."""
    from ...core.os_thread import name_os_thread

    name_os_thread("arm-bus")
    arm = DynamixelArm(config)
    try:
        arm.open()
    except Exception as e:  # ArmError, or the port itself
        conn.send(f"{type(e).__name__}: {e}")
        return
    conn.send("ok")
    skips = 0
    try:
        while True:
            job = conn.recv()
            while job is not None and conn.poll(0):  # keep only the newest command
                job = conn.recv()
                skips += 1
            if job is None:
                break
            v, t_req = job
            t0 = time.perf_counter()
            reading = health = None
            error = ""
            try:
                arm.write_velocities(v)
                reading = arm.read_state()
                health = arm.poll_health(t_req)
            except Exception as e:  # a bus gone (cable pulled): reported, retried next cycle
                error = f"{type(e).__name__}: {e}"
            t1 = time.perf_counter()
            counters = arm.counters() | {"busy_skips": skips}
            conn.send(ArmCycle(t_req, t1, reading, health, t1 - t0, error, counters))
    except (EOFError, OSError):  # the daemon is gone: stop the servos below
        pass
    finally:
        try:
            arm.close()  # zero velocity, then close
        except Exception as e:  # the bus is already gone (cable pulled, simulator ended)
            print(f"arm-bus: could not stop the servos, the bus is gone: {e}", flush=True)
        os._exit(0)  # no interpreter teardown: nothing else of the daemon lives here
