"""The tk3 stream parser against a frozen copy of its earlier implementation.

:class:`ReferenceTk3Parser` is ``Tk3Parser`` as it was before its fast path for whole frames
read back to back (and its reordered length checks) — kept here unchanged as the reference:
on any stream, however it is chunked and corrupted, the parser must return the same bodies
from every ``feed`` and end with the same counters.
"""

from __future__ import annotations

import itertools
import random

from hypothesis import given, settings
from hypothesis import strategies as st

from flightstack.drivers.tk3 import protocol as tk3
from flightstack.drivers.tk3.protocol import LENGTHS, MAX_BODY, REORDER_WINDOW, TEXT_TYPES

_MAX_RAW = 2 * MAX_BODY + 1


class ReferenceTk3Parser:
    """The earlier ``Tk3Parser`` (framing by ``bytes.find``), verbatim but for the name."""

    def __init__(self, filter_sequences: bool = True) -> None:
        self._buf = bytearray()
        self._filter = filter_sequences
        self._last_seq: dict[int, int] = {}
        self.frames_ok = 0
        self.garbage_bytes = 0
        self.truncated = 0
        self.aborted = 0
        self.oversize = 0
        self.bad_escape = 0
        self.bad_length = 0
        self.unknown_type = 0
        self.duplicates = 0
        self.reordered = 0
        self.lost = 0

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._buf
        buf += data
        out: list[bytes] = []
        pos = 0
        n = len(buf)
        while pos < n:
            start = buf.find(b"^", pos)
            if start < 0:
                self.garbage_bytes += n - pos
                pos = n
                break
            self.garbage_bytes += start - pos
            end = buf.find(b"$", start + 1)
            if end < 0:
                restart = buf.find(b"^", start + 1)
                if restart >= 0:
                    self.truncated += 1
                    pos = restart
                    continue
                if n - start > _MAX_RAW:
                    self.oversize += 1
                    pos = n
                    continue
                pos = start
                break
            pos = end + 1
            restart = buf.rfind(b"^", start + 1, end)
            if restart >= 0:
                self.truncated += 1
                start = restart
            body = bytes(buf[start + 1 : end])
            if b"!" in body:
                self.aborted += 1
                continue
            if b"\\" in body:
                body = self._unescape(body)
                if body is None:
                    self.bad_escape += 1
                    continue
            if self._accept(body):
                out.append(body)
        del buf[:pos]
        return out

    def _unescape(self, body: bytes) -> bytes | None:
        parts = body.split(b"\\")
        out = bytearray(parts[0])
        for p in parts[1:]:
            if not p:
                return None
            out.append(p[0] ^ 0xFF)
            out += p[1:]
        return bytes(out)

    def _accept(self, body: bytes) -> bool:
        size = len(body)
        if size == 0:
            self.bad_length += 1
            return False
        if size > MAX_BODY:
            self.oversize += 1
            return False
        kind = body[0]
        expected = LENGTHS.get(kind)
        if expected is None:
            if kind in TEXT_TYPES:
                self.frames_ok += 1
                return True
            self.unknown_type += 1
            return False
        if size != expected:
            self.bad_length += 1
            return False
        if not self._filter:
            self.frames_ok += 1
            return True
        key = kind if kind != 0x4D else 0x100 | (body[2] & 0x0F)
        seq = body[1]
        last = self._last_seq.get(key)
        if last is not None:
            ds = (seq - last) & 0xFF
            if ds == 0:
                self.duplicates += 1
                return False
            if ds > 256 - REORDER_WINDOW:
                self.reordered += 1
                return False
            if ds <= REORDER_WINDOW:
                self.lost += ds - 1
        self._last_seq[key] = seq
        self.frames_ok += 1
        return True


COUNTERS = tuple(tk3.Tk3Parser().counters())
SPECIALS = b"^$\\!"


def _counters(p) -> dict[str, int]:
    return {k: getattr(p, k) for k in COUNTERS}


def _same(stream: bytes, cuts: list[int], filter_sequences: bool = True) -> None:
    new, ref = tk3.Tk3Parser(filter_sequences), ReferenceTk3Parser(filter_sequences)
    bounds = [0, *sorted(c for c in cuts if 0 < c < len(stream)), len(stream)]
    for a, b in itertools.pairwise(bounds):
        chunk = stream[a:b]
        assert new.feed(chunk) == ref.feed(chunk), (stream, a, b)
        assert _counters(new) == _counters(ref), (stream, a, b)
    assert bytes(new._buf) == bytes(ref._buf)


def _stream_frame(rng: random.Random, seqs: dict[bytes, int]) -> bytes:
    """A body the board could send (the stream seq mostly in order), or some text."""
    kind = rng.choice([b"I", b"I", b"I", b"M", b"B", b"C", b"N", b"?", b"Z"])
    if kind in (b"N", b"?"):
        return kind + bytes(rng.choice(b"abc^$\\!") for _ in range(rng.randint(0, 12)))
    if kind == b"Z":
        return kind + bytes(rng.randrange(256) for _ in range(rng.randint(0, 8)))
    seq = seqs.get(kind, 0)
    seqs[kind] = (seq + rng.choice([1, 1, 1, 1, 0, 2, 5, -1, 40])) & 0xFF
    n = LENGTHS[kind[0]] - 2
    rest = bytes(rng.choice([rng.randrange(256), rng.choice(SPECIALS)]) for _ in range(n))
    if kind == b"M":
        rest = bytes((rng.choice([0x21, 0x22, 0x23, 0x2F]),)) + rest[1:]
    return kind + bytes((seq,)) + rest


def _corrupt(rng: random.Random, stream: bytearray) -> None:
    op = rng.choice(["flip", "cut", "insert", "special", "dup"])
    i = rng.randrange(len(stream)) if stream else 0
    if op == "flip" and stream:
        stream[i] ^= 1 << rng.randrange(8)
    elif op == "cut":
        del stream[i : i + rng.randint(1, 20)]
    elif op == "insert":
        stream[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 150)))
    elif op == "special":
        stream[i:i] = bytes((rng.choice(SPECIALS),))
    else:
        stream[i:i] = stream[i : i + rng.randint(1, 40)]


def test_same_frames_and_counters_on_random_corrupt_streams() -> None:
    rng = random.Random(20261224)
    for _ in range(3000):
        seqs: dict[bytes, int] = {}
        stream = bytearray(
            b"".join(tk3.frame(_stream_frame(rng, seqs)) for _ in range(rng.randint(1, 30)))
        )
        for _ in range(rng.choice([0, 0, 1, 2, 5])):
            _corrupt(rng, stream)
        data = bytes(stream)
        # chunked as reads come: frame by frame, at random places, or all at once
        frame_ends = [i + 1 for i, c in enumerate(data) if c == 0x24]
        cuts = rng.choice(
            [
                [],
                frame_ends,
                rng.sample(frame_ends, min(3, len(frame_ends))),
                [rng.randrange(len(data) + 1) for _ in range(rng.randint(1, 10))],
            ]
        )
        _same(data, cuts, filter_sequences=rng.random() < 0.8)


@settings(max_examples=400)
@given(
    st.lists(
        st.one_of(st.binary(max_size=40), st.sampled_from([b"^", b"$", b"!", b"\\", b"^$"])),
        max_size=20,
    ),
    st.lists(st.integers(0, 400), max_size=8),
)
def test_same_frames_and_counters_on_arbitrary_bytes(pieces, cuts) -> None:
    _same(b"".join(pieces), cuts)


def test_same_on_a_long_clean_stream_read_tick_by_tick() -> None:
    rng = random.Random(7)
    seqs: dict[bytes, int] = {}
    ticks = [
        b"".join(tk3.frame(_stream_frame(rng, seqs)) for _ in range(rng.randint(1, 8)))
        for _ in range(2000)
    ]
    stream = b"".join(ticks)
    cuts, pos = [], 0
    for t in ticks:
        pos += len(t)
        cuts.append(pos)
    _same(stream, cuts)
