"""Wiring of the daemon: which tasks run, at which rates, on which bus, with which devices.

Each task is built from its section of ``config/stack.yaml``; a task listed under ``tasks``
that this build does not know is a configuration error, not a silent omission. Device drivers
are opened once, when the first task that needs them is built, and shared (the tk3 link serves
``fc_rx``, ``fc_tx`` and, in lockstep SITL, the clock). A device that cannot be opened stops
the start-up with a message naming it. No task is given another: tasks talk only through
the bus, each its declared ``inputs``, ``requests`` and ``outputs`` (commands on
``flight/cmd``, ``control/cmd``, ``mission/cmd``; parameters on ``params/set``; trajectories
on ``traj/fly`` and ``traj/play``), so that the executive's wiring check sees every link and
any task could run in another process (tests/core/test_no_task_references.py).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .config.mission import load_mission
from .config.robot import load_robot
from .config.stack import StackConfig
from .core.bus import Bus, ZenohBus
from .core.clock import Clock, SimClock, WallClock
from .core.executive import Executive, Task, TaskTiming, WiringError
from .core.worker import ProcessWorker, Worker
from .core.zenoh_session import open_session
from .daemon.realtime import cpus_besides
from .daemon.safe_stop import SafeStopTask
from .drivers.arm.process import ArmBusProcess
from .drivers.serial_port import SerialPort
from .drivers.tk3.fc_link import FcLink
from .model import build_model
from .tasks.arm_control import ArmControlTask
from .tasks.arm_link import ArmLinkTask, arm_config, make_arm
from .tasks.controller import ControllerTask
from .tasks.ec_features import make_ec_features_task
from .tasks.ec_link import EcLinkTask, make_ec
from .tasks.fc_link import FcAckTask, FcRxTask, FcTxTask
from .tasks.flight import FlightTask
from .tasks.gcs import make_gcs_task
from .tasks.logger import make_logger_task
from .tasks.mission import make_mission_task
from .tasks.mocap_link import MocapLinkTask, make_mocap
from .tasks.reference_player import ReferencePlayerTask
from .tasks.service import make_service_task
from .tasks.supervisor import make_supervisor_task
from .tasks.ukf import UkfTask


class UnknownTaskError(ValueError):
    pass


class DeviceError(RuntimeError):
    """A device named in the config could not be opened or did not answer."""


@dataclass
class BuildContext:
    """What task factories need: the config, the run mode, and the shared, opened drivers."""

    cfg: StackConfig
    lockstep: bool
    robot_path: str = "config/robot/othex.yaml"
    bus: Bus | None = None  # the daemon's bus, for tasks that observe every topic (logger, gcs)
    drivers: dict[str, Any] = field(default_factory=dict)
    built: dict[str, Task] = field(default_factory=dict)
    _model: Any = None
    _worker: Worker | ProcessWorker | None = None
    _mission: Any = None

    def model(self):
        """The nominal robot model, built once from the robot file."""
        if self._model is None:
            self._model = build_model(load_robot(self.robot_path))
        return self._model

    def mission(self):
        """The mission file (``mission.mission_file``), read once: the one description of the
        site that the mission task flies and the logger keeps. None without a mission
        section. Raises ConfigError naming the file and key."""
        if self._mission is None and self.cfg.mission is not None:
            self._mission = load_mission(self.cfg.mission.mission_file)
        return self._mission

    def task(self, name: str) -> Task:
        """The task ``name`` of ``cfg.tasks``, built once (only :func:`build_tasks` calls
        this: a task is never given another)."""
        if name not in self.built:
            timing = self.cfg.tasks[name]
            factory = TASK_FACTORIES.get(name)
            if factory is None:
                raise UnknownTaskError(
                    f"config tasks.{name}: no such task in this build "
                    f"(known: {sorted(TASK_FACTORIES)})"
                )
            self.built[name] = factory(self, timing)
        return self.built[name]

    def _driver(self, name: str, make: Callable[[], Any]) -> Any:
        if name not in self.drivers:
            try:
                self.drivers[name] = make()
            except Exception as e:  # name the device: the user has to fix a cable or a path
                raise DeviceError(f"{name}: {type(e).__name__}: {e}") from e
        return self.drivers[name]

    def fc(self) -> FcLink:
        def make() -> FcLink:
            fc = FcLink(self.cfg.links.tk3, self.lockstep, self.model().w_max_hz)
            fc.open(0.0)
            return fc

        return self._driver(f"tk3 link ({self.cfg.links.tk3.device})", make)

    def arm(self):
        """Lockstep: the opened arm, cycled in the task (reproducible). Wall clock: the arm's
        own process, which opens it (its SDK work never holds the loop's GIL)."""

        def make():
            if not self.lockstep:
                return ArmBusProcess(arm_config(self.cfg.links.arm))
            arm = make_arm(self.cfg.links.arm)
            arm.open()
            return arm

        return self._driver(f"arm bus ({self.cfg.links.arm.device})", make)

    def mocap(self):
        s = self.cfg.links.mocap
        return self._driver(f"mocap ({s.host}:{s.port})", lambda: make_mocap(s))

    def ec(self):
        def make():
            ec = make_ec(self.cfg.links.ec)
            ec.open()
            ec.identify()
            ec.start(self.cfg.links.ec.rate_hz)
            return ec

        return self._driver(f"EC instrument ({self.cfg.links.ec.device})", make)

    def worker(self) -> Worker | ProcessWorker:
        """The daemon's worker for one-shot heavy jobs (trajectories), made once: a child
        process (``executive.jobs``), off the loop's CPU when the loop is pinned."""
        if self._worker is None:
            ex = self.cfg.executive
            if ex.jobs == "thread":
                self._worker = Worker("jobs")
            else:
                cpus = cpus_besides(ex.cpu) if ex.cpu >= 0 and not self.lockstep else None
                self._worker = ProcessWorker("jobs", nice=ex.jobs_nice, cpus=cpus)
        return self._worker

    def warm_worker(self) -> float:
        """Warm the worker's process up (its kernels), before arming; its seconds."""
        return self._worker.warm() if self._worker is not None else 0.0

    def close(self) -> None:
        self.drivers.clear()
        if self._worker is not None:
            self._worker.stop()
            self._worker = None


TaskFactory = Callable[[BuildContext, TaskTiming], Task]
TASK_FACTORIES: dict[str, TaskFactory] = {
    "fc_rx": lambda ctx, t: FcRxTask(t, ctx.fc(), ctx.cfg.links),
    "fc_tx": lambda ctx, t: FcTxTask(t, ctx.fc()),
    "fc_ack": lambda ctx, t: FcAckTask(t, ctx.fc()),
    "arm_link": lambda ctx, t: ArmLinkTask(
        t, ctx.arm(), ctx.cfg.links, tuple(ctx.model().a_motor_max_rad_s2.tolist())
    ),
    "mocap_link": lambda ctx, t: MocapLinkTask(t, ctx.mocap(), ctx.cfg.links, ctx.model()),
    "ec_link": lambda ctx, t: EcLinkTask(t, ctx.ec(), ctx.cfg.links),
    "ec": lambda ctx, t: make_ec_features_task(t, ctx.cfg.inspection),
    "logger": make_logger_task,
    "gcs": make_gcs_task,
    "service": make_service_task,
    "ukf": lambda ctx, t: UkfTask(t, ctx.model(), ctx.cfg.estimation),
    "controller": lambda ctx, t: ControllerTask(t, ctx.model(), ctx.cfg.control),
    "arm_control": lambda ctx, t: ArmControlTask(
        t, ctx.model(), ctx.cfg.control, pipe=getattr(ctx.mission(), "pipe", None)
    ),
    "reference_player": lambda ctx, t: ReferencePlayerTask(
        t, ctx.model(), ctx.cfg.control, lockstep=ctx.lockstep
    ),
    "supervisor": make_supervisor_task,
    "mission": make_mission_task,
    "flight": lambda ctx, t: FlightTask(
        t,
        ctx.model(),
        ctx.cfg.flight,
        ctx.cfg.control,
        ctx.cfg.links.tk3.ramp_up_s,
        ctx.worker(),
        ctx.lockstep,
        ctx.cfg.bus.handoff_dir,
    ),
    "safe_stop": lambda ctx, t: SafeStopTask(t, ctx.cfg.flight.stop_timeout_s),
}


def build_tasks(ctx: BuildContext) -> list[Task]:
    return [ctx.task(name) for name in ctx.cfg.tasks]


@dataclass
class Daemon:
    executive: Executive
    bus: Bus
    session: object
    context: BuildContext

    def close(self) -> None:
        self.executive.shutdown()
        self.bus.close()
        self.session.close()  # type: ignore[attr-defined]
        self.context.close()


_DEVICE_READERS = ("fc_rx", "mocap_link", "ec_link")  # read what devices sent, no requests
_DEVICE_REQUESTERS = ("arm_link",)  # requests answered from the simulator's current step


def check_lockstep_tasks(cfg: StackConfig) -> None:
    """Pipelined lockstep: ``fc_ack`` must run after the device readers and before the
    requesters (firmware_sim/runner/lockstep.py), or the run is not reproducible, or stalls."""
    tasks = cfg.tasks
    if "fc_tx" not in tasks:
        return
    if "fc_ack" not in tasks:
        raise WiringError(
            "links.tk3.lockstep_pipelined is true but the task fc_ack is not in tasks: "
            "nothing would acknowledge the simulator's ticks"
        )
    order = tasks["fc_ack"].order
    early = [n for n in _DEVICE_READERS if n in tasks and tasks[n].order >= order]
    late = [n for n in _DEVICE_REQUESTERS if n in tasks and tasks[n].order <= order]
    if early or late:
        raise WiringError(
            f"tasks.fc_ack.order {order}: it must come after {', '.join(_DEVICE_READERS)} "
            f"and before {', '.join(_DEVICE_REQUESTERS)} (out of place: "
            f"{', '.join(early + late)})"
        )


def build_daemon(cfg: StackConfig, lockstep: bool = False, clock: Clock | None = None) -> Daemon:
    """Open the bus and the devices, build the tasks. Raises DeviceError, UnknownTaskError,
    WiringError."""
    if lockstep and cfg.links.tk3.lockstep_pipelined:
        check_lockstep_tasks(cfg)
    session = open_session(cfg.bus.listen, cfg.bus.connect)
    bus = ZenohBus(session, cfg.vehicle.namespace)
    SerialPort.ask_first = not lockstep  # lockstep reads wait for the tty's work: reproducible
    ctx = BuildContext(cfg, lockstep, bus=bus)
    try:
        tasks = build_tasks(ctx)
        ctx.warm_worker()  # the kernels are warm here (the tasks' builds): the child loads them
        if clock is None:
            if lockstep:
                clock = SimClock(tick_source=ctx.fc().wait_for_tick)
            else:
                clock = WallClock(spin_s=cfg.executive.spin_us * 1e-6)
        ex = Executive(
            bus,
            clock,
            tasks,
            base_hz=cfg.executive.base_hz,
            report_period_s=cfg.executive.report_period_s,
            external_inputs=cfg.bus.external_inputs,
        )
        ex.start()
    except BaseException:
        # close what was opened before the failure: the tasks built so far own their devices
        for task in reversed(list(ctx.built.values())):
            with contextlib.suppress(Exception):
                task.shutdown()
        bus.close()
        session.close()
        raise
    return Daemon(ex, bus, session, ctx)
