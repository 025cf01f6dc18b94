"""Reader and writer of the trajectory file format, version 1 (docs/trajectory_format.md).

A UTF-8 CSV file: ``# key: value`` metadata lines (``format: othex-trajectory`` and
``version: 1`` are required), one header line naming the columns, then one line per knot.
Columns are matched by name (any order on reading, the canonical order on writing), and every
column must be present exactly once. Values are written with 17 significant digits, so a
write-read round trip gives back exactly the same float64 values.

Everything that :class:`~flightstack.reference.trajectory.Trajectory` checks (increasing time,
finite values, unit quaternions, 0/1 contact flags, integer segments) is checked on reading,
with errors that name the file, and the line or the column.
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

from .trajectory import FIELDS, Trajectory, TrajectoryError

FORMAT_NAME = "othex-trajectory"
VERSION = 1
_SUFFIX = {2: ("1", "2"), 3: ("x", "y", "z"), 4: ("w", "x", "y", "z")}
_META = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_]*)\s*:\s*(.*?)\s*$")


class TrajectoryFormatError(TrajectoryError):
    """A file that is not a valid trajectory file of a version this build reads."""


def column_names() -> list[str]:
    """The canonical column order of version 1."""
    cols = ["t_s"]
    for name, width in FIELDS:
        cols += [f"{name}.{s}" for s in _SUFFIX[width]]
    return [*cols, "in_contact", "segment"]


def write_trajectory(path: str | Path, traj: Trajectory, metadata: dict[str, str]) -> None:
    """Write ``traj`` with ``metadata`` (free ``key: value`` pairs, e.g. robot and source)."""
    meta = {"format": FORMAT_NAME, "version": str(VERSION), **metadata}
    for k, v in meta.items():
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", k) or "\n" in str(v):
            raise ValueError(f"metadata key {k!r} must be an identifier and its value one line")
    cols = [traj.t_s[:, None]] + [getattr(traj, name) for name, _ in FIELDS]
    data = np.hstack(cols)
    buf = io.StringIO()
    for k, v in meta.items():
        buf.write(f"# {k}: {v}\n")
    buf.write(",".join(column_names()) + "\n")
    # Python floats' repr: the shortest text that reads back to the same double
    for row, c, s in zip(data.tolist(), traj.in_contact.tolist(), traj.segment.tolist(),
                         strict=True):  # fmt: skip
        buf.write(",".join(map(repr, row)) + f",{int(c)},{int(s)}\n")
    Path(path).write_text(buf.getvalue(), encoding="utf-8")


def read_trajectory(path: str | Path) -> tuple[Trajectory, dict[str, str]]:
    """``(trajectory, metadata)`` of a file; raises :class:`TrajectoryFormatError`."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise TrajectoryFormatError(f"{p}: cannot read: {e}") from e
    meta: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].startswith("#"):
        m = _META.match(lines[i])
        if m:
            meta[m.group(1)] = m.group(2)
        i += 1
    if meta.get("format") != FORMAT_NAME:
        raise TrajectoryFormatError(f"{p}: missing '# format: {FORMAT_NAME}' line")
    if meta.get("version") != str(VERSION):
        raise TrajectoryFormatError(
            f"{p}: version {meta.get('version')!r}, this build reads version {VERSION}"
        )
    if i >= len(lines):
        raise TrajectoryFormatError(f"{p}: no header line")
    header = [c.strip() for c in lines[i].split(",")]
    want = column_names()
    missing = [c for c in want if c not in header]
    extra = [c for c in header if c not in want]
    dup = sorted({c for c in header if header.count(c) > 1})
    if missing or extra or dup:
        raise TrajectoryFormatError(
            f"{p}: line {i + 1}: columns missing {missing}, unknown {extra}, repeated {dup}"
        )
    rows = []
    for k, line in enumerate(lines[i + 1 :], start=i + 2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(header):
            raise TrajectoryFormatError(
                f"{p}: line {k}: {len(cells)} values, expected {len(header)}"
            )
        try:
            rows.append([float(c) for c in cells])
        except ValueError as e:
            raise TrajectoryFormatError(f"{p}: line {k}: {e}") from None
    if len(rows) < 2:
        raise TrajectoryFormatError(f"{p}: {len(rows)} knot(s), at least 2 are needed")
    data = np.array(rows)
    col = {c: j for j, c in enumerate(header)}
    fields = {}
    for name, width in FIELDS:
        idx = [col[f"{name}.{s}"] for s in _SUFFIX[width]]
        fields[name] = data[:, idx]
    try:
        traj = Trajectory(
            t_s=data[:, col["t_s"]],
            **fields,
            in_contact=data[:, col["in_contact"]],
            segment=data[:, col["segment"]],
        )
    except TrajectoryError as e:
        raise TrajectoryFormatError(f"{p}: {e}") from None
    return traj, meta
