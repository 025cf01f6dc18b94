"""Messages: exact round trips, typed errors on bad payloads, one id per message."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flightstack.core import msgs
from flightstack.core.msgs import (
    ALL_MESSAGES,
    HEADER,
    Event,
    Imu,
    MessageFormatError,
    decode_any,
    topic_class,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


def random_message(cls, rng):
    m = cls(float(rng.normal()), float(rng.normal()))
    for f in cls.FIELDS:
        if f.kind == "s":
            setattr(m, f.name, "ab" * (f.count // 4))
        elif f.is_vector:
            v = getattr(m, f.name)
            v[:] = (
                rng.integers(0, 200, v.size) if v.dtype != np.float64 else rng.normal(size=v.size)
            )
        elif f.kind == "?":
            setattr(m, f.name, True)
        elif f.kind == "d":
            setattr(m, f.name, float(rng.normal()))
        else:
            top = {"B": 2**8, "I": 2**32, "Q": 2**63}[f.kind]
            setattr(m, f.name, int(rng.integers(0, top)))
    return m


@pytest.mark.parametrize("cls", ALL_MESSAGES, ids=lambda c: c.__name__)
def test_every_message_round_trips_exactly(cls):
    rng = np.random.default_rng(cls.MSG_ID)
    m = random_message(cls, rng)
    b = m.encode()
    assert len(b) == cls.SIZE
    back = cls.decode(b)
    assert back == m and back.encode() == b
    assert decode_any(b) == m
    for f in cls.FIELDS:
        assert f.unit and f.frame, f"{cls.__name__}.{f.name} lacks unit/frame"


@given(st.lists(finite, min_size=3, max_size=3), st.lists(finite, min_size=3, max_size=3))
def test_imu_round_trip_any_floats(g, a):
    m = Imu(1.5, 1.25, seq=7, gyro_R=g, acc_R=a)
    back = Imu.decode(m.encode())
    assert np.array_equal(back.gyro_R, np.array(g)) and np.array_equal(back.acc_R, np.array(a))


def test_wrong_size_id_and_version_raise_typed_errors():
    b = Imu(seq=1).encode()
    with pytest.raises(MessageFormatError, match="bytes"):
        Imu.decode(b[:-1])
    with pytest.raises(MessageFormatError, match="message id"):
        Event.decode(b[: Event.SIZE].ljust(Event.SIZE, b"\0"))
    bumped = HEADER.pack(Imu.MSG_ID, Imu.VERSION + 1, 0.0, 0.0) + b[HEADER.size :]
    with pytest.raises(MessageFormatError, match="version"):
        Imu.decode(bumped)
    with pytest.raises(MessageFormatError):
        decode_any(b"\x01")


def test_text_is_cut_on_a_character_boundary():
    e = Event(text="é" * 80)  # 160 bytes of UTF-8 into 96
    back = Event.decode(e.encode())
    assert back.text == "é" * 48


def test_topic_families_and_unknown_topics():
    assert topic_class("mocap/othex") is msgs.MocapPose
    assert topic_class("health/task/ukf") is msgs.TaskStats
    with pytest.raises(KeyError):
        topic_class("mocap/")
    with pytest.raises(KeyError):
        topic_class("nonsense")


def test_unknown_field_is_an_error():
    with pytest.raises(TypeError, match="no field"):
        Imu(gyro=[1, 2, 3])


def _generic(cls, *args, **values):
    """``cls`` built by the generic constructor (the reference of the generated ones)."""
    m = cls.__new__(cls)
    msgs._GENERIC_INIT(m, *args, **values)
    return m


@pytest.mark.parametrize("cls", ALL_MESSAGES, ids=lambda c: c.__name__)
def test_generated_constructor_equals_the_generic_one(cls):
    rng = np.random.default_rng(100 + cls.MSG_ID)
    values = {f.name: getattr(random_message(cls, rng), f.name) for f in cls.FIELDS}
    for f in cls.FIELDS:  # every way a vector may come: array, list, tuple, wrong dtype
        if f.is_vector:
            v = values[f.name]
            values[f.name] = [v, v.tolist(), tuple(v.tolist()), v.astype(np.float32)][f.count % 4]
    for args, kw in (((), {}), ((1.5,), {}), ((1.5, 2.5), values)):
        a, b = cls(*args, **kw), _generic(cls, *args, **kw)
        assert a == b and a.encode() == b.encode()
        for f in cls.FIELDS:
            x, y = getattr(a, f.name), getattr(b, f.name)
            assert type(x) is type(y)
            if f.is_vector:
                assert x.dtype == y.dtype and x.shape == y.shape
                src = kw.get(f.name)
                assert x is not src  # a copy: the caller's array may change afterwards
    if any(f.is_vector for f in cls.FIELDS):
        name = next(f.name for f in cls.FIELDS if f.is_vector)
        with pytest.raises(ValueError, match="expected"):
            cls(**{name: [1.0] * 17})
        with pytest.raises(ValueError, match="expected"):
            _generic(cls, **{name: [1.0] * 17})
