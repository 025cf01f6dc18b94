"""Schema of the ``logging`` section of ``config/stack.yaml``: the ULog flight log.

Which topics are recorded and how often: ``topics`` maps a topic name or a shell pattern
(``health/task/*``) to a rate; a topic takes the rate of its exact entry, else of the longest
matching pattern, else ``default_rate_hz``. A rate of 0 does not record the topic; a rate at
or above the executive's base rate records every message; anything between keeps at most
that many messages per second of the stack's clock (evenly, from the publish times).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..core.validate import param


@dataclass(frozen=True)
class LoggingConfig:
    directory: str = param("-", doc="folder of the .ulg files (created; relative to the cwd)")
    file_prefix: str = param("-", doc="file names are <prefix><UTC date-time>.ulg")
    default_rate_hz: float = param("Hz", 0, 100000, "rate of topics matched by no entry")
    topics: dict[str, float] = param("Hz", 0, 100000, "topic or pattern -> rate (0: off)")
    flush_period_s: float = param(
        "s", 0.05, 60, "data reach the file at least this often (what SIGKILL can lose)"
    )
    write_bytes: int = param("B", 4096, 64 * 2**20, "write sooner once this much is waiting")
    queue_bytes: int = param(
        "B", 65536, 2**30, "bounded queue to the writer thread; when full, data are dropped"
    )
    fsync: bool = param(
        "-", doc="fsync at every flush: a power cut loses at most one flush period (I/O cost)"
    )
    min_free_mb: float = param(
        "MB", 0, 1e6, "preflight refuses a start with less free space than this for the log"
    )
    fail_after_bytes: int = param(
        "B", 0, 2**40, "test hook: writes fail (ENOSPC) once the file would pass this (0: off)"
    )
    bus_queue_periods: float = param(
        "-", 1, 1000, "bus queue depth, in logger periods of a topic at the base rate"
    )
    rescan_period_s: float = param("s", 0.1, 60, "period of the search for new topics")
    health_period_s: float = param("s", 0.1, 60, "period of the logger's report on 'health'")
    close_timeout_s: float = param("s", 0.1, 60, "at stop, time allowed to write what is queued")

    def __post_init__(self) -> None:
        if not self.directory:
            raise ValueError("logging.directory: expected a folder name")
        if any(c in self.file_prefix for c in "/\\\0"):
            raise ValueError(f"logging.file_prefix '{self.file_prefix}': no path separators")
        for pattern in self.topics:
            if not pattern or pattern.startswith("/") or " " in pattern:
                raise ValueError(
                    f"logging.topics: '{pattern}' is not a topic name or pattern (no namespace)"
                )
