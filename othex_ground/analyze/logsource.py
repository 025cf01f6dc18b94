"""Reading flight logs for analysis: topics as column arrays, whatever the file format.

A :class:`LogSource` gives, per bus topic (its name without the vehicle namespace, e.g.
``ec/raw``), a mapping field name → numpy array with one row per message, in publication
order: every message field of :mod:`flightstack.core.msgs` under its own name (vectors as
(N, count) arrays), plus ``t_pub_s`` and ``t_sample_s``. ``meta`` holds what is not a topic:
the config sections the run used (``inspection``: the section mapping; ``calibration``: the
calibration file's mapping) and, in simulation, ``truth`` (``weld_plane``: ``point_W_m``,
``normal_W``). Topics a simulator adds beside the estimates follow the same rule (``truth``:
``Plant.truth()`` fields).

Implemented here: :class:`NpzLogSource`, the recordings the tests and tools write with
:func:`write_npz_log` (keys ``<topic>::<field>``, ``__meta__`` a JSON string). A ULog source
(the flight logger's format) provides the same interface: map each logged message format
back to its topic name, join ``field[i]`` columns into (N, count) arrays, and read ``meta``
from the log's info/parameter messages; :func:`open_log` then dispatches on the suffix.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from flightstack.core.msgs import Message
from flightstack.flightlog.reader import ColumnLog, LogReadError, UlogLogSource

_SEP = "::"
_META = "__meta__"


# One error for a log that cannot be read, whatever its format (the ULog reader's).
LogFormatError = LogReadError


class LogSource(Protocol):
    name: str
    meta: Mapping[str, Any]

    def topics(self) -> tuple[str, ...]: ...

    def has(self, topic: str) -> bool: ...

    def topic(self, topic: str) -> Mapping[str, np.ndarray]:
        """Columns of a topic; raises :class:`LogFormatError` if it is not in the log."""
        ...


class NpzLogSource(ColumnLog):
    """A ``.npz`` recording written by :func:`write_npz_log`."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.name = self.path.name
        try:
            with np.load(self.path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:
            raise LogFormatError(f"{self.path}: not a readable .npz recording ({e})") from e
        meta = arrays.pop(_META, None)
        try:
            self.meta: Mapping[str, Any] = json.loads(str(meta)) if meta is not None else {}
        except ValueError as e:
            raise LogFormatError(f"{self.path}: {_META} is not JSON ({e})") from e
        self._topics: dict[str, dict[str, np.ndarray]] = {}
        for key, a in arrays.items():
            topic, sep, field = key.rpartition(_SEP)
            if not sep:
                raise LogFormatError(f"{self.path}: key {key!r} is not <topic>{_SEP}<field>")
            self._topics.setdefault(topic, {})[field] = a


def open_log(path: str | Path) -> LogSource:
    p = Path(path)
    if not p.exists():
        raise LogFormatError(f"{p}: no such file")
    if p.suffix == ".npz":
        return NpzLogSource(p)
    if p.suffix == ".ulg":
        return UlogLogSource(p)
    raise LogFormatError(f"{p}: unknown log format '{p.suffix}' (expected .npz or .ulg)")


def columns(messages: Iterable[Message]) -> dict[str, np.ndarray]:
    """Messages of one type to the column arrays of a topic."""
    msgs = list(messages)
    if not msgs:
        return {}
    cls = type(msgs[0])
    out = {
        "t_pub_s": np.array([m.t_pub_s for m in msgs]),
        "t_sample_s": np.array([m.t_sample_s for m in msgs]),
    }
    for f in cls.FIELDS:
        out[f.name] = np.array([getattr(m, f.name) for m in msgs])
    return out


def write_npz_log(
    path: str | Path, topics: Mapping[str, Mapping[str, np.ndarray]], meta: Mapping[str, Any]
) -> None:
    """Write topics (name → columns) and meta (JSON-able) as an ``.npz`` recording."""
    arrays: dict[str, np.ndarray] = {_META: np.array(json.dumps(meta))}
    for topic, cols in topics.items():
        for field, a in cols.items():
            arrays[f"{topic}{_SEP}{field}"] = np.asarray(a)
    np.savez_compressed(Path(path), **arrays)
