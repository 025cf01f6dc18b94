"""The flight log: every bus topic recorded to a PX4 ULog file (pyulog, PlotJuggler, ...).

- :mod:`.ulog` — the file format as bytes (pure);
- :mod:`.writer` — the background writer thread and its bounded queue;
- :mod:`.recorder` — which topics, at which rates, drop accounting;
- :mod:`.reader` — the logs back as topics of column arrays (no pyulog needed).

A SITL run's log (the stack's log with the simulator's truth and scenario) is written on the
ground, by :mod:`othex_ground.sitl_log`.

The task that runs it is :class:`flightstack.tasks.logger.LoggerTask`.
"""

from .reader import LogReadError, UlogLogSource
from .recorder import FlightRecorder, RatePlan, RecorderStats, config_text
from .writer import LogFileError, UlogFileWriter, WriterStats

__all__ = [
    "FlightRecorder",
    "LogFileError",
    "LogReadError",
    "RatePlan",
    "RecorderStats",
    "UlogFileWriter",
    "UlogLogSource",
    "WriterStats",
    "config_text",
]
