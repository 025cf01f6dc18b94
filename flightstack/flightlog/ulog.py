"""The PX4 ULog file format, as bytes: header, definitions and data records (pure, no I/O).

A ULog file is a 16-byte header (magic, version 1, start time in µs) followed by records
``u16 payload size, u8 type, payload``. The *definitions* section comes first and holds the
flag bits (which must be the first record), information (``I``, ``M``), parameters (``P``)
and message formats (``F``); the *data* section starts with the first subscription (``A``)
or logged string (``L``) and holds data (``D``), more subscriptions, changed parameters,
dropouts (``O``) and sync markers (``S``). Readers (pyulog, PlotJuggler, Flight Review) read
formats only in the definitions, so every format is written there, once per bus message
class, before any data.

**Mapping of the bus messages** (:mod:`flightstack.core.msgs`): one format per message class,
named after its topic (``motors/state`` → ``motors_state``, the family ``mocap/*`` →
``mocap``, ``health/task/*`` → ``health_task``). The fields are::

    uint64_t timestamp        t_pub_s in µs, rounded (the ULog time axis, stack clock)
    uint16_t schema_id        the message's MSG_ID   \\
    uint16_t schema_version   its VERSION             |  the message's own encoding,
    double t_pub_s            exact publish time      |  byte for byte
    double t_sample_s         exact sample time       |
    <fields>                  in declaration order   /

so a data record is ``D`` + subscription id + the µs timestamp + ``Message.encode()``, and the
exact bus message can be recovered from the log with ``decode_any``. Field kinds map to
``double``, ``uint32_t``, ``uint64_t``, ``uint8_t``, ``bool`` and ``char[n]``; vectors become
arrays (``double[3] p_W_R``, read by pyulog as ``p_W_R[0..2]``). Each concrete topic is one
subscription: a family's members are its multi-instances (``mocap`` 0 and 1), and an
information record ``bus_topic.<format>.<multi_id>`` names the topic of each.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable, Iterable

from ..core.msgs import F, Message

MAGIC = b"ULog\x01\x12\x35"
FILE_VERSION = 1
SYNC_MAGIC = b"\x2f\x73\x13\x20\x25\x0c\xbb\x12"
MAX_PAYLOAD = 0xFFFF  # u16 record size

_REC = struct.Struct("<HB")
_DATA_HEAD = struct.Struct("<HBHQ")  # size, 'D', subscription id, timestamp µs
DATA_OVERHEAD = _DATA_HEAD.size  # bytes of a data record before the message's encoding

_KIND_TYPES = {"d": "double", "I": "uint32_t", "Q": "uint64_t", "B": "uint8_t", "?": "bool"}

# Syslog-like levels of logged strings, as pyulog decodes them (ASCII digits).
LEVEL_ERROR, LEVEL_WARNING, LEVEL_INFO = ord("3"), ord("4"), ord("6")


class UlogError(ValueError):
    """Something that cannot be written as ULog (a too-long record, an unknown type)."""


def record(kind: str, payload: bytes) -> bytes:
    if len(payload) > MAX_PAYLOAD:
        raise UlogError(f"ULog '{kind}' record of {len(payload)} bytes (at most {MAX_PAYLOAD})")
    return _REC.pack(len(payload), ord(kind)) + payload


def file_header(t0_us: int) -> bytes:
    return MAGIC + bytes([FILE_VERSION]) + struct.pack("<Q", max(0, t0_us))


def flag_bits() -> bytes:
    """Compat and incompat flags all clear (no appended data): any reader may read the file."""
    return record("B", bytes(16) + struct.pack("<QQQ", 0, 0, 0))


def format_name(cls: type[Message]) -> str:
    """ULog format name of a bus message class, from its topic (see module docstring)."""
    topic = cls.TOPIC[:-2] if cls.TOPIC.endswith("/*") else cls.TOPIC
    return re.sub(r"[^A-Za-z0-9_]", "_", topic)


def _field_decl(f: F) -> str:
    if f.kind == "s":
        return f"char[{f.count}] {f.name}"
    t = _KIND_TYPES.get(f.kind)
    if t is None:
        raise UlogError(f"field {f.name}: kind {f.kind!r} has no ULog type")
    return f"{t}[{f.count}] {f.name}" if f.is_vector else f"{t} {f.name}"


def format_fields(cls: type[Message]) -> list[str]:
    head = [
        "uint64_t timestamp",
        "uint16_t schema_id",
        "uint16_t schema_version",
        "double t_pub_s",
        "double t_sample_s",
    ]
    return head + [_field_decl(f) for f in cls.FIELDS]


def format_record(cls: type[Message]) -> bytes:
    text = f"{format_name(cls)}:" + "".join(d + ";" for d in format_fields(cls))
    return record("F", text.encode())


def _typed_value(value: bool | int | float | str) -> tuple[str, bytes]:
    if isinstance(value, str):
        b = value.encode()
        return f"char[{len(b)}]", b
    if isinstance(value, bool):
        return "int32_t", struct.pack("<i", int(value))
    if isinstance(value, int) and -(2**31) <= value < 2**31:
        return "int32_t", struct.pack("<i", value)
    if isinstance(value, int | float):
        return "float", struct.pack("<f", float(value))
    raise UlogError(f"value {value!r} has no ULog type")


def _key_value(key: str, value: bool | int | float | str) -> bytes:
    t, v = _typed_value(value)
    k = f"{t} {key}".encode()
    if len(k) > 255 or " " in key:
        raise UlogError(f"ULog key '{key}' is too long or contains a space")
    return bytes([len(k)]) + k + v


def info(key: str, value: bool | int | float | str) -> bytes:
    """An information record: text, int32 or float."""
    return record("I", _key_value(key, value))


def info_multiple(key: str, text: str, chunk_bytes: int = 32768) -> bytes:
    """A long text as continued ``M`` records (pyulog joins them back with ``''.join``)."""
    data = text.encode()
    chunks, pos = [], 0
    while True:  # never cut a UTF-8 character: shorten a chunk until it decodes
        piece = data[pos : pos + chunk_bytes]
        while piece and not _decodes(piece):
            piece = piece[:-1]
        chunks.append(piece)
        pos += len(piece)
        if pos >= len(data) or not piece:
            break
    recs = []
    for i, piece in enumerate(chunks):
        k = f"char[{len(piece)}] {key}".encode()
        recs.append(record("M", bytes([1 if i else 0, len(k)]) + k + piece))
    return b"".join(recs)


def _decodes(b: bytes) -> bool:
    try:
        b.decode()
    except UnicodeDecodeError:
        return False
    return True


def parameter(name: str, value: bool | int | float) -> bytes:
    """A parameter (``int32_t`` for integers and booleans, ``float`` otherwise)."""
    if isinstance(value, str):
        raise UlogError(f"parameter {name}: text is not a ULog parameter")
    return record("P", _key_value(name, value))


def add_logged(sub_id: int, multi_id: int, fmt: str) -> bytes:
    return record("A", struct.pack("<BH", multi_id, sub_id) + fmt.encode())


def data_record(sub_id: int, msg: Message) -> bytes:
    """One data record: the message's own encoding behind the µs timestamp."""
    enc = msg.encode()
    t_us = int(msg.t_pub_s * 1e6 + 0.5) if msg.t_pub_s > 0.0 else 0
    return _DATA_HEAD.pack(len(enc) + 10, 68, sub_id, t_us) + enc


Encoder = Callable[[int, Message], bytes]
_ENCODERS: dict[type[Message], Encoder] = {}


def record_encoder(cls: type[Message]) -> Encoder:
    """A function ``(sub_id, msg) -> bytes`` equal to :func:`data_record`, ~2x faster.

    Message.encode walks the field table for every message; here the walk is done once per
    class, into one ``struct.pack`` call with the fields in order (generated source), which
    is what the logger pays ~7000 times per second. Classes with text fields (low-rate
    health, events, mission) keep :func:`data_record`, whose text truncation is exact.
    """
    enc = _ENCODERS.get(cls)
    if enc is not None:
        return enc
    if any(f.kind == "s" for f in cls.FIELDS):
        enc = data_record
    else:
        fmt = "<HBHQHHdd" + "".join(f"{f.count}{f.kind}" for f in cls.FIELDS)
        size = struct.calcsize(fmt) - 3
        args = ", ".join(
            f"*m.{f.name}.tolist()" if f.is_vector else f"m.{f.name}" for f in cls.FIELDS
        )
        src = (
            "def enc(sub, m):\n"
            "    t = m.t_pub_s\n"
            f"    return _pack({size}, 68, sub, int(t * 1e6 + 0.5) if t > 0.0 else 0, "
            f"{cls.MSG_ID}, {cls.VERSION}, t, m.t_sample_s, {args})\n"
        )
        scope: dict = {"_pack": struct.Struct(fmt).pack}
        exec(compile(src, f"<ulog encoder {cls.__name__}>", "exec"), scope)
        enc = scope["enc"]
    _ENCODERS[cls] = enc
    return enc


def logged_string(level: int, t_us: int, text: str) -> bytes:
    return record("L", struct.pack("<BQ", level, max(0, t_us)) + text.encode()[:2000])


def dropout(duration_ms: float) -> bytes:
    return record("O", struct.pack("<H", min(0xFFFF, max(1, round(duration_ms)))))


def sync() -> bytes:
    return record("S", SYNC_MAGIC)


def definitions_body(
    classes: Iterable[type[Message]],
    infos: Iterable[tuple[str, bool | int | float | str]],
    multi_infos: Iterable[tuple[str, str]],
    params: Iterable[tuple[str, bool | int | float]],
) -> bytes:
    """The definitions section, in the order readers require (flag bits first)."""
    parts = [flag_bits()]
    parts += [info(k, v) for k, v in infos]
    parts += [info_multiple(k, v) for k, v in multi_infos]
    parts += [parameter(k, v) for k, v in params]
    parts += [format_record(c) for c in classes]
    return b"".join(parts)


def definitions(
    t0_us: int,
    classes: Iterable[type[Message]],
    infos: Iterable[tuple[str, bool | int | float | str]],
    multi_infos: Iterable[tuple[str, str]],
    params: Iterable[tuple[str, bool | int | float]],
) -> bytes:
    """File header and definitions section."""
    return file_header(t0_us) + definitions_body(classes, infos, multi_infos, params)
