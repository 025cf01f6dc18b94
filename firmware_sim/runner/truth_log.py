"""Ground truth for metrics: ``Plant.truth()`` at 100 Hz of simulated time, as CSV.

One header line names every column with its unit, ``name[unit]`` (vectors get a component
suffix: ``_x _y _z`` for 3-vectors, ``_w _x _y _z`` for quaternions, ``_1 _2 ...`` otherwise),
then one row per 10 ms of simulated time. The columns are whatever :class:`Truth` offers (its
fields, in order), so new truth fields appear without a change here, then ``imu_frames``;
units come from the table below, or from the field name's suffix. The file is flushed every
simulated second and every wall-clock second, and closed cleanly on stop.
"""

from __future__ import annotations

import dataclasses
import operator
import time
from pathlib import Path

import numpy as np

RATE_HZ = 100.0

_UNITS = {
    "t_s": "s",
    "p_W_R": "m",
    "q_W_R": "1",
    "v_W_R": "m/s",
    "omega_R": "rad/s",
    "p_W_com": "m",
    "p_W_E": "m",
    "q_W_E": "1",
    "p_W_tip": "m",
    "w_hz": "rev/s",
    "wind_W_m_s": "m/s",
    "feet_on_ground": "count",
}
_SUFFIX_UNITS = (
    ("_m_s", "m/s"),
    ("_rad_s", "rad/s"),
    ("_m", "m"),
    ("_rad", "rad"),
    ("_n", "N"),
    ("_nm", "N m"),
    ("_hz", "Hz"),
    ("_s", "s"),
    ("_a", "A"),
    ("_v", "V"),
)


def unit_of(name: str, size: int) -> str:
    if name in _UNITS:
        return _UNITS[name]
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    if name.startswith("p_"):
        return "m"
    if name.startswith("q_") and size == 4:
        return "1"
    return "-"


def _components(name: str, size: int) -> list[str]:
    if size == 1:
        return [name]
    if size == 3:
        return [f"{name}_{c}" for c in "xyz"]
    if size == 4 and name.startswith("q_"):
        return [f"{name}_{c}" for c in "wxyz"]
    return [f"{name}_{i + 1}" for i in range(size)]


def _flat(value) -> list[float]:
    if isinstance(value, np.ndarray):
        return value.ravel().tolist()
    if isinstance(value, (tuple, list)):
        return [float(v) for v in value]
    return [float(value)]


class TruthLog:
    """Writes rows when :meth:`due`; call :meth:`write` with ``plant.truth()`` then."""

    def __init__(self, path: Path, dt_s: float) -> None:
        self.path = path
        self.stride = max(1, round(1.0 / (RATE_HZ * dt_s)))
        self._file = open(path, "w")  # noqa: SIM115 - closed in close()
        self._fields: list[str] | None = None
        self._get_fields = None  # every field at once (an attrgetter of the field names)
        self._row_format = ""
        self._rows_per_flush = round(RATE_HZ)
        self._rows = 0
        self._last_flush_wall = time.monotonic()
        self.rows_written = 0

    def due(self, k: int) -> bool:
        """After step ``k`` (``plant.k``, steps done): at every 10 ms of simulated time."""
        return k % self.stride == 0

    def _header(self, truth) -> None:
        cols = []
        self._fields = [f.name for f in dataclasses.fields(truth)]
        for name in self._fields:
            size = len(_flat(getattr(truth, name)))
            unit = unit_of(name, size)
            cols += [f"{c}[{unit}]" for c in _components(name, size)]
        cols.append("imu_frames[count]")
        self._get_fields = operator.attrgetter(*self._fields)
        self._file.write(",".join(cols) + "\n")
        self._row_format = ",".join(["%.9g"] * len(cols)) + "\n"  # (as f"{v:.9g}", at once)

    def write(self, truth, imu_frames: int = 0) -> None:
        """One row: ``truth``'s fields, then ``imu_frames`` (the tk3 board's I frames sent
        so far: the last one carried seq ``(imu_frames - 1) & 0xFF``)."""
        if self._fields is None:
            self._header(truth)
        values = []
        ndarray = np.ndarray
        for v in self._get_fields(truth):
            if type(v) is ndarray:
                values += v.ravel().tolist()
            elif type(v) is float:
                values.append(v)
            else:
                values += _flat(v)
        values.append(imu_frames)
        self._file.write(self._row_format % tuple(values))
        self._rows += 1
        self.rows_written += 1
        now = time.monotonic()
        if self._rows >= self._rows_per_flush or now - self._last_flush_wall >= 1.0:
            self._file.flush()
            self._rows = 0
            self._last_flush_wall = now

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()
