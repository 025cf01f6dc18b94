"""Shared pieces of the parser fuzz tests: one reproducible settings profile, byte mutations
of a valid input, and mutations of a parsed YAML document (delete a key, swap a value).

Every test starts from a real input (a shipped config file, a log the project's writer wrote,
an encoded bus message, a packet the real client library built) and mutates it, besides
feeding pure random bytes: a random input is rejected at the first byte, a mutated one
reaches the deep branches of a parser.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]


def fuzz_settings(max_examples: int) -> settings:
    """Reproducible (derandomized, no example database) and without a deadline: the parsers
    run on a machine shared with other jobs, and a slow example is not a failure here."""
    return settings(
        max_examples=max_examples,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# ---- bytes ------------------------------------------------------------------------------------


@st.composite
def mutated_bytes(draw: st.DrawFn, valid: bytes, max_ops: int = 4) -> bytes:
    """``valid`` with 1..max_ops edits: bit flips, byte overwrites, insertions, deletions,
    a duplicated or a cut span."""
    data = bytearray(valid)
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(("flip", "set", "insert", "delete", "duplicate", "truncate")))
        n = len(data)
        if op == "insert" or n == 0:
            at = draw(st.integers(0, n))
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
            continue
        i = draw(st.integers(0, n - 1))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "set":
            data[i] = draw(st.integers(0, 255))
        elif op == "delete":
            del data[i : i + draw(st.integers(1, 8))]
        elif op == "duplicate":
            data[i:i] = data[i : i + draw(st.integers(1, 16))]
        else:
            del data[i:]
    return bytes(data)


@st.composite
def bit_flip(draw: st.DrawFn, valid: bytes, lo: int = 0, hi: int | None = None) -> bytes:
    """``valid`` with exactly one bit flipped, in bytes ``lo`` .. ``hi - 1``."""
    hi = len(valid) if hi is None else hi
    i = draw(st.integers(lo, hi - 1))
    data = bytearray(valid)
    data[i] ^= 1 << draw(st.integers(0, 7))
    return bytes(data)


# ---- YAML documents -----------------------------------------------------------------------------

# Values YAML can hold, for swapping into a document: every scalar type the loader may meet
# (huge integers, non-finite floats, text that looks like a number) and small nested ones.
_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=10**300, max_value=10**400),
    st.floats(),
    st.text(max_size=12),
    st.sampled_from(["1e3", "0x10", ".inf", "-.nan", "~", "yes", "", "a/b", "../x", "a\0b"]),
)
yaml_values = st.recursive(
    _scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)


def key_paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path into a parsed document: mapping keys and list indices, leaves included."""
    out = []
    items = (
        doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    )
    for k, v in items:
        out.append((*prefix, k))
        out += key_paths(v, (*prefix, k))
    return out


def dotted(path: tuple) -> str:
    """A path as the loaders name keys: ``links.tk3.baud``, list items as ``rotors[2]``."""
    s = ""
    for k in path:
        s += f"[{k}]" if isinstance(k, int) else (f".{k}" if s else str(k))
    return s


def _parent(doc: Any, path: tuple) -> Any:
    for k in path[:-1]:
        doc = doc[k]
    return doc


@st.composite
def mutated_document(
    draw: st.DrawFn, doc: Any, protect: tuple = ("kind",)
) -> tuple[Any, str, tuple]:
    """A deep copy of ``doc`` with one key deleted, one value swapped for a random YAML value,
    one number nudged to a plausible other or one key renamed; returns ``(document,
    operation, path)``. Top-level keys in ``protect`` (the file's ``kind``) are left alone:
    they select the loader, they are not its input."""
    import copy

    doc = copy.deepcopy(doc)
    paths = [p for p in key_paths(doc) if p[0] not in protect]
    path = draw(st.sampled_from(paths))
    parent = _parent(doc, path)
    op = draw(st.sampled_from(("delete", "swap", "swap", "rename")))
    value = parent[path[-1]]
    if isinstance(value, int | float) and not isinstance(value, bool) and draw(st.booleans()):
        op = "nudge"  # a plausible number, often in range: the loader must then keep it
    if op == "nudge":
        parent[path[-1]] = draw(st.sampled_from((0, 1, -value, 2 * value, value / 2, value + 1)))
    elif op == "delete":
        del parent[path[-1]]
    elif op == "swap":
        parent[path[-1]] = draw(yaml_values)
    elif isinstance(parent, dict):
        new = draw(st.text(min_size=1, max_size=8).filter(lambda k: k not in parent))
        parent[new] = parent.pop(path[-1])
    else:  # a list item cannot be renamed: duplicate it instead
        parent.insert(path[-1], copy.deepcopy(parent[path[-1]]))
        op = "duplicate"
    return doc, op, path
