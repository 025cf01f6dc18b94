"""Every key of the stack, robot and mission files states its unit and range on its own line,
as the schema declares them: ``key: value  # unit, [lo, hi]: why``.

The comment is read from the YAML text (the key's line) and compared with the field's
``param`` metadata, so a comment that disagrees with what the loader enforces, or a key
without one, fails. Keys without unit and range (strings, booleans, choices) and keys inside
a flow mapping (``{rate_hz: 1000, ...}``, documented by their section's header) are not held
to it; a mapping of free keys sharing one unit and range (``logging.topics``) states it once,
on its own line.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, get_args, get_origin

import pytest
import yaml

from flightstack.config.mission import MissionConfig
from flightstack.config.robot import RobotConfig
from flightstack.config.stack import StackConfig

ROOT = Path(__file__).resolve().parents[2]
FILES = {
    "config/stack.yaml": StackConfig,
    "config/robot/othex.yaml": RobotConfig,
    "config/missions/pipe_weld.yaml": MissionConfig,
}


def _num(x: float) -> str:
    """A bound as written: 200, 0.005, 1.5708, 1e6, 4.5e6, 2^26."""
    if not float(x).is_integer() or abs(x) < 1e5:
        return f"{x:.6g}".replace("e-0", "e-")
    n = int(x)
    if n & (n - 1) == 0:
        return f"2^{n.bit_length() - 1}"
    digits = str(n).rstrip("0")
    exp = len(str(n)) - 1
    mantissa = digits[0] + ("." + digits[1:] if len(digits) > 1 else "")
    return f"{mantissa}e{exp}"


def expected(meta: dict) -> str:
    """What a key's comment starts with: its unit (none for "-") and range, as declared."""
    unit, lo, hi = meta.get("unit", "-"), meta.get("lo"), meta.get("hi")
    parts = [] if unit in ("-", "") else [unit]
    if lo is not None or hi is not None:
        lo_s = "(-inf" if lo is None else ("(" if meta.get("lo_open") else "[") + _num(lo)
        hi_s = "inf)" if hi is None else _num(hi) + "]"
        parts.append(f"{lo_s}, {hi_s}")
    return ", ".join(parts)


def _unwrap(tp: Any) -> Any:
    if get_origin(tp) in (typing.Union, types.UnionType):
        return next(a for a in get_args(tp) if a is not type(None))
    return tp


def leaves(schema: type, node: yaml.Node, key: str = "") -> list[tuple[str, int, dict]]:
    """(key path, 0-based line, metadata) of every leaf written as a block-style key."""
    out: list[tuple[str, int, dict]] = []
    if not isinstance(node, yaml.MappingNode) or node.flow_style:
        return out
    hints = typing.get_type_hints(schema)
    fields = {f.name: f for f in dataclasses.fields(schema)}
    for k_node, v_node in node.value:
        name = k_node.value
        if name not in fields:
            continue
        sub = f"{key}.{name}" if key else name
        tp, meta = _unwrap(hints[name]), dict(fields[name].metadata)
        out += _value(tp, meta, k_node, v_node, sub)
    return out


def _value(tp: Any, meta: dict, k_node: yaml.Node, v_node: yaml.Node, key: str) -> list:
    if dataclasses.is_dataclass(tp):
        return leaves(tp, v_node, key)
    origin = get_origin(tp)
    if origin is dict and isinstance(v_node, yaml.MappingNode) and not v_node.flow_style:
        _, vt = get_args(tp)
        if meta:  # free keys, one unit and range for all: stated on the mapping's line
            return [(key, k_node.start_mark.line, meta)]
        return [
            x
            for kk, vv in v_node.value
            for x in _value(_unwrap(vt), meta, kk, vv, f"{key}.{kk.value}")
        ]
    if origin is tuple and dataclasses.is_dataclass(get_args(tp)[0]):
        if not isinstance(v_node, yaml.SequenceNode):
            return []
        elem = get_args(tp)[0]
        return [x for i, it in enumerate(v_node.value) for x in leaves(elem, it, f"{key}[{i}]")]
    return [(key, k_node.start_mark.line, meta)] if meta else []


def comment_of(line: str) -> str:
    """The comment of a YAML line (a ``#`` outside quotes), stripped; "" if none."""
    quote = ""
    for i, c in enumerate(line):
        if quote:
            quote = "" if c == quote else quote
        elif c in "'\"":
            quote = c
        elif c == "#" and (i == 0 or line[i - 1] in " \t"):
            return line[i + 1 :].strip()
    return ""


def problems(text: str, schema: type) -> list[str]:
    """Every key of ``text`` whose line does not state the unit and range of its schema."""
    root = yaml.compose(text)
    lines = text.splitlines()
    out = []
    for key, line, meta in leaves(schema, root):
        want = expected(meta)
        if not want:
            continue
        got = comment_of(lines[line])
        if not (got == want or got.startswith(want + ":") or got.startswith(want + ";")):
            out.append(f"line {line + 1}: {key}: comment {got!r}, expected it to start {want!r}")
    return out


@pytest.mark.parametrize("name", sorted(FILES))
def test_every_key_states_its_unit_and_range(name):
    assert problems((ROOT / name).read_text(), FILES[name]) == []


def test_a_key_without_its_unit_or_with_another_range_is_reported():
    from flightstack.core.executive import TaskTiming

    good = (
        "rate_hz: 100  # Hz, (0, 10000]: why\n"
        "budget_us: 50  # us, (0, 1e6]\n"
        "order: 1  # [0, 1000]\n"
    )
    assert problems(good, TaskTiming) == []
    assert problems(good.replace("# Hz, ", "# "), TaskTiming) == [
        "line 1: rate_hz: comment '(0, 10000]: why', expected it to start 'Hz, (0, 10000]'"
    ]
    assert len(problems(good.replace("(0, 1e6]", "(0, 1e5]"), TaskTiming)) == 1
    assert len(problems(good.replace("  # [0, 1000]", ""), TaskTiming)) == 1
    assert problems("{rate_hz: 100, budget_us: 50, order: 1}\n", TaskTiming) == []  # flow
