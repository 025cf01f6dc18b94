"""The arm link: goal velocities out (sync write), motor positions and velocities in (sync read).

Each bus cycle (``links.arm.cycle_hz``) writes the latest ``arm/cmd`` (zero velocity when the
command is missing, disabled or stale — the servos hold position against gravity with torque
on) and reads the present state, published on ``arm/state``; every ``health_period_s`` one
servo's error status, voltage and temperature is read too. A bus that stops answering is
reported on ``health``.

On the wall clock the cycles run in the driver's process
(:class:`~flightstack.drivers.arm.process.ArmBusProcess`): the task, at a multiple of the
cycle rate, publishes each finished cycle as soon as it sees it (stamped when the answer
arrived) and asks for the next, and never waits for the servos nor shares the GIL with their
driver. In lockstep SITL the cycle runs inside
the task, at a fixed tick (reproducible: the simulator answers from the step the tick's
acknowledgement made); the time spent waiting for its answer is declared as ``wait_s`` and
the cycle's CPU (the bus process's work on the wall clock) as ``driver_s``: neither counts
against the budget.

**Frozen readings.** A servo whose present position stays the same while the commands written
to it must have turned it by more than ``links.arm.frozen_motion_rad``
(:class:`~flightstack.drivers.arm.judge.FrozenServoJudge`) answers with values that are not
its shaft's: the state is published not ``ok`` (as when a servo does not answer) until that
reading changes again, flagged on ``health`` and told once on ``events``. Believed, a frozen
reading made the joint law drive the arm on and on towards a target it never saw reached, and
the controller fly the vehicle on a tip that was not there (into the pipe in the fault matrix).
"""

from __future__ import annotations

import math
import sys
import time

from ..config.links import ArmSection, LinksConfig
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ArmCmd, ArmState, ComponentHealth, Event
from ..drivers.arm.dynamixel import MX28_2, MX64_2, ArmConfig, DynamixelArm
from ..drivers.arm.judge import FrozenServoJudge
from ..drivers.arm.process import ArmBusProcess, ArmCycle

SERVO_IDS = (1, 2)  # joint 1: MX-64 (2.0), joint 2: MX-28 (2.0)
COMMAND_STALE_S = 0.5
HEALTH_PERIOD_S = 0.1
SILENT, HW_ERROR, FROZEN = 1, 2, 4  # health flags


def arm_config(section: ArmSection) -> ArmConfig:
    return ArmConfig(
        path=section.device,
        baud=section.baud,
        servo_ids=SERVO_IDS,
        model_numbers=(MX64_2, MX28_2),
        velocity_limit_rad_s=section.velocity_limit_rad_s,
        latency_timer_ms=section.latency_timer_ms,
        health_period_s=section.health_period_s,
    )


def make_arm(section: ArmSection) -> DynamixelArm:
    return DynamixelArm(arm_config(section))


class ArmLinkTask(Task):
    inputs = ("arm/cmd",)
    outputs = ("arm/state", "health", "events")

    def __init__(
        self,
        timing: TaskTiming,
        driver: DynamixelArm | ArmBusProcess,
        links: LinksConfig,
        accel_rad_s2: tuple[float, ...],
    ):
        """``driver``: an opened arm, cycled inside the task (lockstep), or the arm's process
        (wall clock); ``accel_rad_s2``: the servos' profile accelerations (the robot model's
        ``a_motor_max_rad_s2``), for the frozen-reading judge."""
        super().__init__(timing, "arm_link")
        self.arm = driver if isinstance(driver, DynamixelArm) else None
        self.bus_process = driver if isinstance(driver, ArmBusProcess) else None
        self.silent_after_s = links.silent_after_s
        ratio = timing.rate_hz / links.arm.cycle_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"tasks.arm_link.rate_hz {timing.rate_hz:g} is not a multiple of "
                f"links.arm.cycle_hz {links.arm.cycle_hz:g}"
            )
        self._every = round(ratio)
        self._runs = 0
        self._voltage = [0.0, 0.0]
        self._temperature = [0.0, 0.0]
        self._hw_error = [0, 0]
        self._last_ok_s = -math.inf
        self._next_health_s = 0.0
        self.cycle_errors = 0  # cycles that raised (a bus gone): reported, retried
        a = links.arm
        self.judge = FrozenServoJudge(
            len(SERVO_IDS), a.frozen_motion_rad, accel_rad_s2, a.velocity_limit_rad_s
        )
        self._frozen = [False] * len(SERVO_IDS)

    def setup(self, bus: TaskBus) -> None:
        self.sub_cmd = bus.latest("arm/cmd", ArmCmd)
        self.pub_state = bus.publisher("arm/state", ArmState)
        self.pub_health = bus.publisher("health", ComponentHealth)
        self.pub_event = bus.publisher("events", Event)

    def _command(self, t_s: float) -> list[float]:
        cmd = self.sub_cmd.get()
        fresh = cmd is not None and cmd.enable and t_s - cmd.t_pub_s <= COMMAND_STALE_S
        return cmd.v_motor.tolist() if fresh else [0.0, 0.0]

    def step(self, t_s: float) -> None:
        due = self._runs % self._every == 0
        self._runs += 1
        if self.bus_process is not None:
            cycle = self.bus_process.take()
            if cycle is not None:
                self._on_cycle(cycle, t_s)
            if due:
                v = self._command(t_s)
                self._judge_command(t_s, v)
                self.bus_process.request(v, t_s)
        elif due:
            blocked = self.arm.blocked_s
            v = self._command(t_s)
            self._judge_command(t_s, v)
            c0 = time.thread_time()
            self.arm.write_velocities(v)
            reading = self.arm.read_state()
            health = self.arm.poll_health(t_s)
            self.driver_s = time.thread_time() - c0  # the bus process's work on the wall clock
            self.wait_s = self.arm.blocked_s - blocked
            self._on_cycle(ArmCycle(t_s, t_s, reading, health, 0.0), t_s)
        if t_s >= self._next_health_s:
            self._next_health_s = t_s + HEALTH_PERIOD_S
            self._publish_health(t_s)

    def _judge_command(self, t_s: float, v: list[float]) -> None:
        # a servo with a hardware error has switched its torque off: commands do not turn it
        # (its error is the fault already; a judge counting them would flap on its swinging)
        self.judge.command(t_s, [0.0 if e else x for x, e in zip(v, self._hw_error, strict=True)])

    def _on_cycle(self, c: ArmCycle, t_s: float) -> None:
        if c.error:
            self.cycle_errors += 1
        h = c.health
        if h is not None:
            j = SERVO_IDS.index(h.servo_id)
            self._voltage[j], self._temperature[j] = h.voltage_v, h.temperature_c
            self._hw_error[j] = h.hardware_error
        if c.reading is not None:
            self._last_ok_s = t_s
            frozen = self.judge.reading(c.t_sample_s, c.reading.position_rad)
            if frozen != self._frozen:
                self._report_frozen(t_s, frozen)
            self.pub_state.publish(
                ArmState(
                    t_s,
                    c.t_sample_s,
                    q_motor=c.reading.position_rad,
                    v_motor=c.reading.velocity_rad_s,
                    voltage_v=self._voltage,
                    temperature_c=self._temperature,
                    hw_error=self._hw_error,
                    ok=not any(frozen),
                )
            )

    def _report_frozen(self, t_s: float, frozen: list[bool]) -> None:
        for j, (was, now) in enumerate(zip(self._frozen, frozen, strict=True)):
            if was == now:
                continue
            if now:
                sev, text = (
                    Event.ERROR,
                    (
                        f"servo {SERVO_IDS[j]} reading frozen: {self.judge.expected_rad[j]:+.3f} "
                        "rad commanded since it changed: arm state not ok"
                    ),
                )
            else:
                sev, text = Event.INFO, f"servo {SERVO_IDS[j]} reading moves again"
            self.pub_event.publish(Event(t_s, t_s, severity=sev, source=self.name, text=text))
        self._frozen = list(frozen)

    def _publish_health(self, t_s: float) -> None:
        silent = t_s - self._last_ok_s > self.silent_after_s
        frozen = any(self._frozen)
        bad = silent or any(self._hw_error) or frozen
        driver = self.bus_process if self.bus_process is not None else self.arm
        c = driver.counters()
        skips = self.bus_process.busy_skips if self.bus_process is not None else 0
        self.pub_health.publish(
            ComponentHealth(
                t_s,
                t_s,
                component="arm",
                level=ComponentHealth.FAILED if bad else ComponentHealth.OK,
                flags=SILENT * silent + HW_ERROR * any(self._hw_error) + FROZEN * frozen,
                rate_hz=self.timing.rate_hz / self._every if not silent else 0.0,
                errors=c.get("write_failures", 0)
                + c.get("read_failures", 0)
                + c.get("health_failures", 0)
                + self.cycle_errors
                + self.judge.judged,
                text="silent"
                if silent
                else f"hw_error {self._hw_error} frozen {self._frozen} busy {skips}",
            )
        )

    def shutdown(self) -> None:
        if self.bus_process is not None:
            self.bus_process.stop()  # zero velocity, close, in the process
            return
        try:
            self.arm.close()  # zero velocity, then close
        except Exception as e:  # the bus is already gone (cable pulled, simulator ended)
            print(f"arm_link: could not stop the servos, the bus is gone: {e}", file=sys.stderr)
