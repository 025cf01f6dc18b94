"""Reading the flight logs this stack writes, without pyulog: topics as column arrays.

:class:`UlogLogSource` offers the interface of ``othex_ground.analyze.logsource.LogSource``:
per bus topic (name without namespace), a mapping field name -> numpy array with one row per
message in publication order (``t_pub_s``, ``t_sample_s``, then every message field; vectors
as (N, count) arrays, text as str arrays), and ``meta``: the sections of the configuration the
run used (``meta['inspection']``, ``meta['control']``, ...), any extra mapping the logger was
given (``meta['calibration']``), and under ``meta['ulog']`` the information records,
parameters (initial and changed), dropouts and the log's own counters.

Because each data record carries the bus message's exact encoding (:mod:`.ulog`), values are
decoded with the message schema and are bit-identical to what was published. A log cut short
(SIGKILL, power loss) is read up to its last whole record. Topics whose schema id or version
this build does not know are listed in ``skipped`` rather than guessed at.

Formats that are not bus messages (no ``schema_id`` after the timestamp: the simulator's
``truth`` that :mod:`othex_ground.sitl_log` adds) are decoded from their own ULog format
definition, as any ULog reader would, and named after the format. Their columns are the fields
by name (``timestamp`` in µs included) and, for groups of scalar fields that are the components
of one vector (``p_W_R_x _y _z``, ``q_W_R_w _x _y _z``, ``w_hz_1 .. _6``, as the simulator's
truth names them), the vector as one (N, count) array under the group's name (``p_W_R``).
The scenario of a SITL log (information ``sim.scenario``) is ``meta['scenario']``.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..core.msgs import F, Message, message_class
from . import ulog

_NP = {"d": "<f8", "I": "<u4", "Q": "<u8", "B": "u1", "?": "?"}
_ULOG_NP = {
    "int8_t": "i1",
    "uint8_t": "u1",
    "int16_t": "<i2",
    "uint16_t": "<u2",
    "int32_t": "<i4",
    "uint32_t": "<u4",
    "int64_t": "<i8",
    "uint64_t": "<u8",
    "float": "<f4",
    "double": "<f8",
    "bool": "?",
    "char": "S1",
}
_BUS_HEAD = ("uint64_t timestamp", "uint16_t schema_id", "uint16_t schema_version")
_COMPONENTS = (tuple("wxyz"), tuple("xyz"))


class LogReadError(ValueError):
    """Not a ULog file of this stack."""


def _dtype(cls: type[Message]) -> np.dtype:
    """The bus encoding of ``cls`` as a numpy record: msgs.HEADER, then the fields."""
    fields = [("_id", "<u2"), ("_ver", "<u2"), ("t_pub_s", "<f8"), ("t_sample_s", "<f8")]
    for f in cls.FIELDS:
        if f.kind == "s":
            fields.append((f.name, f"S{f.count}"))
        elif f.is_vector:
            fields.append((f.name, _NP[f.kind], (f.count,)))
        else:
            fields.append((f.name, _NP[f.kind]))
    return np.dtype(fields)


def _typed(type_key: str, raw: bytes) -> tuple[str, Any]:
    t, _, key = type_key.partition(" ")
    if t.startswith("char["):
        return key, raw.decode(errors="replace")
    fmt = {"int32_t": "<i", "float": "<f", "double": "<d", "uint64_t": "<Q"}.get(t)
    if fmt is None or len(raw) != struct.calcsize(fmt):
        return key, raw
    return key, struct.unpack(fmt, raw)[0]


class ColumnLog:
    """Topics of column arrays by name: what every log source offers (``_topics``, ``name``)."""

    name: str
    _topics: dict[str, Mapping[str, np.ndarray]]

    def topics(self) -> tuple[str, ...]:
        return tuple(sorted(self._topics))

    def has(self, topic: str) -> bool:
        return topic in self._topics

    def topic(self, topic: str) -> Mapping[str, np.ndarray]:
        try:
            return self._topics[topic]
        except KeyError:
            raise LogReadError(
                f"{self.name}: no topic '{topic}' in the log (it has: {', '.join(self.topics())})"
            ) from None


class UlogLogSource(ColumnLog):
    """A ``.ulg`` flight log of this stack, as topics of column arrays."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.name = self.path.name
        try:
            data = self.path.read_bytes()
        except OSError as e:
            raise LogReadError(f"{self.path}: cannot read: {e.strerror}") from e
        if len(data) < 16 or data[:7] != ulog.MAGIC:
            raise LogReadError(f"{self.path}: not a ULog file")
        try:
            self._parse(data)
        except (struct.error, IndexError, ValueError, yaml.YAMLError) as e:
            # a whole record whose body does not fit its type: the file is damaged
            raise LogReadError(f"{self.path}: damaged log: {type(e).__name__}: {e}") from e

    def _parse(self, data: bytes) -> None:
        self.start_us = struct.unpack_from("<Q", data, 8)[0]
        infos: dict[str, Any] = {}
        multi: dict[str, list[str]] = {}
        params: dict[str, Any] = {}
        changed: list[tuple[str, Any]] = []
        subs: dict[int, tuple[str, int]] = {}
        formats: dict[str, list[str]] = {}
        raw: dict[int, list[bytes]] = {}
        dropouts_ms: list[int] = []
        in_data = False
        pos, n = 16, len(data)
        while pos + 3 <= n:
            size, kind = struct.unpack_from("<HB", data, pos)
            body = data[pos + 3 : pos + 3 + size]
            if len(body) < size:
                break  # cut short: the last record is incomplete
            pos += 3 + size
            k = chr(kind)
            if k == "D":
                raw.setdefault(struct.unpack_from("<H", body)[0], []).append(body[2:])
            elif k == "A":
                multi_id, sub = struct.unpack_from("<BH", body)
                subs[sub] = (body[3:].decode(), multi_id)
                in_data = True
            elif k in "IP":
                key, value = _typed(body[1 : 1 + body[0]].decode(), body[1 + body[0] :])
                if k == "I":
                    infos[key] = value
                elif in_data:
                    changed.append((key, value))
                else:
                    params[key] = value
            elif k == "M":
                key, value = _typed(body[2 : 2 + body[1]].decode(), body[2 + body[1] :])
                if body[0] and key in multi:
                    multi[key][-1] += value
                else:
                    multi.setdefault(key, []).append(value)
            elif k == "F":
                name, _, fields = body.decode(errors="replace").partition(":")
                formats[name] = [f for f in fields.split(";") if f]
            elif k == "O":
                dropouts_ms.append(struct.unpack_from("<H", body)[0])
            elif k == "L":
                in_data = True
        self.skipped: list[str] = []
        self._topics: dict[str, dict[str, np.ndarray]] = {}
        for sub, (fmt, multi_id) in subs.items():
            fields = formats.get(fmt, [])
            records = raw.get(sub, [])
            if tuple(fields[:3]) == _BUS_HEAD or not fields:
                topic = infos.get(f"bus_topic.{fmt}.{multi_id}", f"{fmt}.{multi_id}")
                cols = self._decode(topic, records)
            else:
                topic = fmt if multi_id == 0 else f"{fmt}.{multi_id}"
                cols = self._decode_format(topic, fields, records)
            if cols is not None:
                self._topics[topic] = cols
        meta: dict[str, Any] = {}
        for text in multi.get("config_yaml", []):
            sections = yaml.safe_load(text)
            if isinstance(sections, dict):
                meta.update(sections)
        for key, texts in multi.items():
            if key.startswith("meta_json."):
                meta[key[len("meta_json.") :]] = json.loads(texts[-1])
        if "sim.scenario" in multi:
            meta["scenario"] = yaml.safe_load(multi["sim.scenario"][-1])
        meta["ulog"] = {
            "info": infos,
            "parameters": params,
            "changed_parameters": changed,
            "dropouts_ms": dropouts_ms,
            "finished": infos.get("logger_finished") == 1,
        }
        self.meta: Mapping[str, Any] = meta

    def _decode(self, topic: str, records: list[bytes]) -> dict[str, np.ndarray] | None:
        """A bus message topic: the message's own encoding behind each µs timestamp."""
        if not records:
            return None
        records = [r[8:] for r in records]
        msg_id, version = struct.unpack_from("<HH", records[0])
        try:
            cls = message_class(msg_id)
        except KeyError:
            self.skipped.append(f"{topic}: unknown message id {msg_id}")
            return None
        if version != cls.VERSION or any(len(r) != cls.SIZE for r in records):
            self.skipped.append(f"{topic}: {cls.__name__} version {version} != {cls.VERSION}")
            return None
        arr = np.frombuffer(b"".join(records), dtype=_dtype(cls))
        out = {"t_pub_s": arr["t_pub_s"].copy(), "t_sample_s": arr["t_sample_s"].copy()}
        for f in cls.FIELDS:
            out[f.name] = _column(arr, f)
        return out

    def _decode_format(
        self, topic: str, fields: list[str], records: list[bytes]
    ) -> dict[str, np.ndarray] | None:
        """A topic of a plain ULog format (not a bus message): decoded from its definition."""
        if not records:
            return None
        dtype = _format_dtype(fields)
        if dtype is None or any(len(r) != dtype.itemsize for r in records):
            self.skipped.append(f"{topic}: format {';'.join(fields)} not readable here")
            return None
        arr = np.frombuffer(b"".join(records), dtype=dtype)
        out = {name: arr[name].copy() for name in arr.dtype.names if not name.startswith("_")}
        out.update(_vectors(out))
        return out


def _format_dtype(fields: list[str]) -> np.dtype | None:
    """The record of a ULog format: ``type name`` or ``type[n] name`` (no nested formats)."""
    out = []
    for decl in fields:
        t, _, name = decl.strip().partition(" ")
        count = 1
        if t.endswith("]"):
            t, _, n = t[:-1].partition("[")
            count = int(n)
        np_t = _ULOG_NP.get(t)
        if np_t is None:
            return None
        if t == "char":
            out.append((name, f"S{count}"))
        else:
            out.append((name, np_t, (count,)) if count > 1 else (name, np_t))
    return np.dtype(out)


def _vectors(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """(N, count) arrays of scalar columns named ``<base>_x/_y/_z``, ``_w.._z``, ``_1.._n``."""
    out: dict[str, np.ndarray] = {}
    names = set(cols)
    for name in cols:
        base, _, comp = name.rpartition("_")
        if not base or base in out or base in names:
            continue
        if comp in ("w", "x"):
            for parts in _COMPONENTS:
                keys = [f"{base}_{c}" for c in parts]
                if parts[0] == comp and all(k in names for k in keys):
                    out[base] = np.stack([cols[k] for k in keys], axis=1)
                    break
        elif comp == "1":
            keys = []
            while f"{base}_{len(keys) + 1}" in names:
                keys.append(f"{base}_{len(keys) + 1}")
            if len(keys) > 1:
                out[base] = np.stack([cols[k] for k in keys], axis=1)
    return out


def _column(arr: np.ndarray, f: F) -> np.ndarray:
    a = arr[f.name]
    if f.kind == "s":
        return np.array([b.rstrip(b"\0").decode(errors="replace") for b in a])
    return a.copy()
