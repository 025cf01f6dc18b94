"""``decode_any``, the bus's decoder for other processes and the log, fuzzed: a valid encoding
decodes to the same message; anything else either raises :class:`MessageFormatError` or
decodes to a message of the class its header names, which the stack can encode again."""

from __future__ import annotations

import struct

import pytest
from fuzz_helpers import fuzz_settings, mutated_bytes
from hypothesis import example, given
from hypothesis import strategies as st

from flightstack.core import msgs
from flightstack.core.msgs import HEADER, MessageFormatError, decode_any

CLASSES = sorted(msgs._REGISTRY.values(), key=lambda c: c.MSG_ID)


def _value(f: msgs.F) -> st.SearchStrategy:
    """A value of field ``f`` that its binary layout holds exactly."""
    if f.kind == "s":  # at most ``count`` bytes of UTF-8, no NUL (the padding)
        text = st.text(st.characters(blacklist_characters="\0", codec="utf-8"), max_size=f.count)
        return text.filter(lambda s: len(s.encode()) <= f.count)
    one = {
        "d": st.floats(allow_nan=False),
        "I": st.integers(0, 2**32 - 1),
        "Q": st.integers(0, 2**64 - 1),
        "B": st.integers(0, 255),
        "?": st.booleans(),
    }[f.kind]
    return st.lists(one, min_size=f.count, max_size=f.count) if f.is_vector else one


@st.composite
def messages(draw: st.DrawFn) -> msgs.Message:
    cls = draw(st.sampled_from(CLASSES))
    values = {f.name: draw(_value(f)) for f in cls.FIELDS}
    t = st.floats(allow_nan=False)
    return cls(draw(t), draw(t), **values)


@fuzz_settings(300)
@given(messages())
def test_valid_encodings_round_trip_exactly(m):
    payload = m.encode()
    back = decode_any(payload)
    assert type(back) is type(m) and back == m
    assert back.encode() == payload


def _check(payload: bytes) -> None:
    """The contract for any payload."""
    try:
        m = decode_any(payload)
    except MessageFormatError:  # refused only for a reason: size, id or version
        if len(payload) >= HEADER.size:
            msg_id, version = struct.unpack_from("<HH", payload)
            cls = msgs._REGISTRY.get(msg_id)
            assert cls is None or len(payload) != cls.SIZE or version != cls.VERSION
        return
    msg_id, version = HEADER.unpack_from(payload)[:2]
    assert msg_id == type(m).MSG_ID and version == type(m).VERSION
    assert len(payload) == type(m).SIZE
    # whatever was accepted can be encoded again (the logger does), and a second pass is stable
    once = m.encode()
    assert decode_any(once).encode() == once


@fuzz_settings(300)
@given(st.binary(max_size=300))
@example(b"")
@example(bytes(HEADER.size - 1))
def test_random_bytes(payload):
    _check(payload)


@st.composite
def mutated_encodings(draw: st.DrawFn) -> bytes:
    return draw(mutated_bytes(draw(messages()).encode()))


@fuzz_settings(300)
@given(mutated_encodings())
def test_mutated_encodings(payload):
    _check(payload)


@fuzz_settings(200)
@given(m=messages(), data=st.data())
def test_any_body_of_the_right_size_decodes(m, data):
    """Within a valid header any body decodes (text that is not UTF-8 is replaced, a bool
    byte > 1 is true) and the result encodes again."""
    head = m.encode()[: HEADER.size]
    body = data.draw(st.binary(min_size=m.SIZE - HEADER.size, max_size=m.SIZE - HEADER.size))
    _check(head + body)
    assert type(decode_any(head + body)) is type(m)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_wrong_length_is_refused(cls):
    good = cls().encode()
    for n in (0, HEADER.size - 1, HEADER.size, len(good) - 1, len(good) + 1):
        payload = (good + b"\0")[:n]
        with pytest.raises(MessageFormatError):
            decode_any(payload)
