"""Schema of ``config/stack.yaml``: how the stack runs (executive, bus, task rates).

Later parts of the stack add their own sections (links, estimation, control, ...) as
schemas of their own, referenced from :class:`StackConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from ..core.executive import TaskTiming
from ..core.validate import ConfigError, from_mapping, param, read_yaml
from ..core.zenoh_session import EndpointError, check_endpoint
from .control import ControlConfig
from .estimation import EstimationConfig
from .flight import FlightConfig
from .gcs import GcsConfig
from .inspection import SITE_KEYS, InspectionConfig, site_issues
from .links import LinksConfig
from .logging import LoggingConfig
from .mission_run import MissionRunConfig


@dataclass(frozen=True)
class VehicleNaming:
    namespace: str = param("-", doc="prefix of every bus key, e.g. othex -> othex/imu")

    def __post_init__(self) -> None:
        ns = self.namespace
        if not ns or any(c in ns for c in "*$?# ") or ns.startswith("/") or ns.endswith("/"):
            raise ValueError(f"namespace '{ns}': expected a plain key prefix like 'othex'")


@dataclass(frozen=True)
class ExecutiveConfig:
    base_hz: float = param("Hz", 100, 10000, "base tick rate; every task rate divides it")
    report_period_s: float = param("s", 0.1, 60, "period of the health statistics")
    spin_us: float = param("us", 0, 5000, "wall clock: spin this long before a tick")
    gc_min_slack_us: float = param(
        "us", 0, 1e6, "collect garbage after a tick only if this much is left", default=300.0
    )
    switch_interval_us: float = param(
        "us",
        50,
        5000,
        "Python's GIL switch interval: the longest a thread holds the loop up",
        default=200.0,
    )
    cpu: int = param("-", -1, 1023, "wall clock: pin the loop's thread to this CPU (-1: no)",
                     default=-1)  # fmt: skip
    sched_policy: Literal["other", "fifo", "rr"] = param(
        "-",
        doc="wall clock: the loop thread's scheduling policy, where the host allows",
        default="other",
    )
    sched_priority: int = param("-", 1, 99, "real-time priority (fifo, rr)", default=50)
    lock_memory: bool = param("-", doc="wall clock: mlockall, where the host allows",
                              default=False)  # fmt: skip
    jobs: Literal["process", "thread"] = param(
        "-",
        doc="where trajectory jobs run: a child process (never holds the loop's GIL) or a "
        "thread of the daemon",
        default="process",
    )
    jobs_nice: int = param("-", 0, 19, "nice value added to the jobs' process", default=10)


@dataclass(frozen=True)
class BusConfig:
    listen: tuple[str, ...] = param("-", doc="Zenoh endpoints to listen on")
    connect: tuple[str, ...] = param("-", doc="Zenoh endpoints to connect to")
    external_inputs: tuple[str, ...] = param(
        "-", doc="topics read by tasks but published by other processes"
    )
    handoff_dir: str = param(
        "-",
        doc="directory of the trajectory hand-off files (traj/*); empty: a temporary one per "
        "process, removed at exit",
        default="",
    )

    def __post_init__(self) -> None:
        for ep in (*self.listen, *self.connect):
            try:
                check_endpoint(ep)
            except EndpointError as e:
                raise ValueError(str(e)) from None


@dataclass(frozen=True)
class StackConfig:
    vehicle: VehicleNaming
    executive: ExecutiveConfig
    bus: BusConfig
    links: LinksConfig
    estimation: EstimationConfig
    control: ControlConfig
    flight: FlightConfig
    inspection: InspectionConfig
    logging: LoggingConfig
    gcs: GcsConfig
    tasks: dict[str, TaskTiming]
    # Optional: a daemon without a mission task (bench rigs, the link tests) has none.
    mission: MissionRunConfig | None = None


def load_stack(path: str | Path) -> StackConfig:
    """Load and check ``config/stack.yaml``; raise ConfigError naming the file and every bad
    key. The site (the pipe) is the mission file's: ``inspection.pipe`` here is an error
    naming both files (:func:`.inspection.site_issues`)."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        return from_mapping(StackConfig, data, str(path))
    data = {k: v for k, v in data.items() if k != "kind"}
    issues = site_issues(data, str(path))
    if not issues:
        return from_mapping(StackConfig, data, str(path))
    rest = {k: v for k, v in data["inspection"].items() if k not in SITE_KEYS}
    try:
        from_mapping(StackConfig, {**data, "inspection": rest}, str(path))
    except ConfigError as e:
        issues += e.issues
    raise ConfigError(issues)
