"""The ULog encoding of every bus message reads back exactly with pyulog."""

from __future__ import annotations

import numpy as np
import pytest
from pyulog import ULog

from flightstack.core.msgs import ALL_MESSAGES, F, Message, decode_any
from flightstack.flightlog import ulog


def sample(cls: type[Message], k: int) -> Message:
    """A message with a distinct, exactly representable value in every field."""
    values = {}
    for i, f in enumerate(cls.FIELDS):
        base = 1 + i + 10 * k
        if f.kind == "s":
            values[f.name] = f"{f.name[:4]}{k}"
        elif f.kind == "?":
            values[f.name] = (base % 2) == 0
        elif f.is_vector:
            dtype = np.uint8 if f.kind == "B" else float
            values[f.name] = np.arange(base, base + f.count, dtype=dtype) * (
                1 if f.kind == "B" else 0.25
            )
        elif f.kind == "d":
            values[f.name] = base * 0.125
        else:
            values[f.name] = base * (2**33 if f.kind == "Q" else 7)
    return cls(0.5 + k * 0.01, 0.49 + k * 0.01, **values)


def column(data: dict, f: F, n: int) -> list:
    if f.kind == "s":
        raw = np.stack([data[f"{f.name}[{j}]"] for j in range(f.count)], axis=1).astype(np.uint8)
        return [bytes(r).rstrip(b"\0").decode() for r in raw]
    if f.is_vector:
        return [np.array([data[f"{f.name}[{j}]"][i] for j in range(f.count)]) for i in range(n)]
    return list(data[f.name])


def test_every_message_class_round_trips_through_pyulog(tmp_path):
    n = 3
    sent = {cls: [sample(cls, k) for k in range(n)] for cls in ALL_MESSAGES}
    parts = [ulog.definitions(500000, ALL_MESSAGES, [("sys_name", "test")], [], [("a.b", 1.5)])]
    for sub, cls in enumerate(ALL_MESSAGES):
        parts.append(ulog.add_logged(sub, 0, ulog.format_name(cls)))
    for k in range(n):
        for sub, cls in enumerate(ALL_MESSAGES):
            parts.append(ulog.data_record(sub, sent[cls][k]))
    path = tmp_path / "all.ulg"
    path.write_bytes(b"".join(parts))

    log = ULog(str(path))
    assert not log.file_corruption
    assert log.initial_parameters == {"a.b": 1.5} and log.msg_info_dict["sys_name"] == "test"
    for cls in ALL_MESSAGES:
        ds = log.get_dataset(ulog.format_name(cls))
        d = ds.data
        assert list(d["timestamp"]) == [round(m.t_pub_s * 1e6) for m in sent[cls]]
        assert list(d["t_sample_s"]) == [m.t_sample_s for m in sent[cls]]
        assert set(d["schema_id"]) == {cls.MSG_ID} and set(d["schema_version"]) == {cls.VERSION}
        for f in cls.FIELDS:
            got = column(d, f, n)
            for m, g in zip(sent[cls], got, strict=True):
                want = getattr(m, f.name)
                if f.is_vector:
                    np.testing.assert_array_equal(g, want, err_msg=f"{cls.__name__}.{f.name}")
                else:
                    assert g == want, f"{cls.__name__}.{f.name}"


def test_a_data_record_carries_the_bus_encoding_byte_for_byte():
    m = sample(ALL_MESSAGES[0], 1)
    rec = ulog.data_record(7, m)
    size, kind, sub = int.from_bytes(rec[0:2], "little"), rec[2], int.from_bytes(rec[3:5], "little")
    assert (size, chr(kind), sub) == (len(rec) - 3, "D", 7)
    assert decode_any(rec[ulog.DATA_OVERHEAD :]) == m


def test_long_text_is_split_on_character_boundaries(tmp_path):
    text = "é" * 40000 + "fin"  # 80003 bytes: three continued records
    path = tmp_path / "m.ulg"
    path.write_bytes(ulog.definitions(0, [], [], [("config_yaml", text)], []))
    chunks = ULog(str(path)).msg_info_multiple_dict["config_yaml"]
    assert len(chunks) == 1 and len(chunks[0]) == 3 and "".join(chunks[0]) == text


def test_records_beyond_the_ulog_size_limit_are_refused():
    with pytest.raises(ulog.UlogError):
        ulog.record("I", bytes(70000))
    with pytest.raises(ulog.UlogError):
        ulog.info("two words", 1)
