"""Typed, validated configuration: YAML mappings into frozen dataclasses.

A schema is a frozen dataclass whose fields are declared with :func:`param` (a leaf with a
unit and a range) or with a nested schema type. Loading checks everything at once and raises
one :class:`ConfigError` listing every problem, each naming the file, the key path and what
was expected, so that a user fixes a file in one pass.

Supported field types: ``float``, ``int``, ``bool``, ``str``, ``Literal[...]``, fixed-length
float vectors (``tuple[float, ...]`` with ``shape=(n,)``) and matrices (``shape=(r, c)``,
stored as a tuple of row tuples), nested schemas, ``tuple[Schema, ...]`` and
``tuple[str, ...]`` (YAML lists) and ``dict[str, Schema]`` (a YAML mapping with free keys).

Keys are never silently defaulted: a field is optional only if its schema gives it a default
explicitly, which is then part of the documented schema.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

import yaml

T = TypeVar("T")

_MISSING = dataclasses.MISSING


@dataclass(frozen=True)
class ConfigIssue:
    file: str
    key: str  # dotted key path, list items as [i]
    message: str

    def __str__(self) -> str:
        return f"{self.file}: {self.key or '<root>'}: {self.message}"


class ConfigError(Exception):
    """One or more problems in a configuration file."""

    def __init__(self, issues: list[ConfigIssue]):
        self.issues = issues
        super().__init__("\n".join(str(i) for i in issues))


def param(
    unit: str,
    lo: float | None = None,
    hi: float | None = None,
    doc: str = "",
    shape: tuple[int, ...] | None = None,
    default: Any = _MISSING,
    lo_open: bool = False,
) -> Any:
    """Declare a leaf field: its unit ("-" for none), inclusive range [lo, hi], and shape.

    ``lo_open`` makes the lower bound exclusive (``lo < x``), for quantities that must be
    strictly positive such as masses and rates.
    """
    meta = {"unit": unit, "lo": lo, "hi": hi, "doc": doc, "shape": shape, "lo_open": lo_open}
    if default is _MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def positive(
    unit: str,
    hi: float | None,
    doc: str = "",
    shape: int | tuple[int, ...] | None = None,
    **kw: Any,
) -> Any:
    """A strictly positive leaf, ``(0, hi]`` (``shape`` an int: a vector of that length)."""
    if isinstance(shape, int):
        shape = (shape,)
    return param(unit, 0.0, hi, doc, shape=shape, lo_open=True, **kw)


def describe(meta: dict) -> str:
    """Human text for what a leaf expects: its range and unit."""
    lo, hi, unit = meta.get("lo"), meta.get("hi"), meta.get("unit", "-")
    lo_br = "(" if meta.get("lo_open") else "["
    rng = ""
    if lo is not None or hi is not None:
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        rng = f" in {lo_br}{lo_s}, {hi_s}]"
    u = "" if unit in ("-", "") else f" {unit}"
    return f"{rng}{u}".strip()


class _Loader:
    def __init__(self, file: str):
        self.file = file
        self.issues: list[ConfigIssue] = []

    def err(self, key: str, msg: str) -> None:
        self.issues.append(ConfigIssue(self.file, key, msg))

    def schema(self, cls: type, data: Any, key: str) -> Any:
        if not isinstance(data, dict):
            self.err(key, f"expected a mapping for {cls.__name__}, got {_kind(data)}")
            return None
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for k in data:
            if k not in fields:
                close = _closest(str(k), fields)
                hint = f" (did you mean '{close}'?)" if close else ""
                self.err(_join(key, k), f"unknown key{hint}")
        values: dict[str, Any] = {}
        ok = True
        for name, f in fields.items():
            sub = _join(key, name)
            if name not in data:
                if f.default is not _MISSING:
                    values[name] = f.default
                    continue
                if f.default_factory is not _MISSING:  # type: ignore[misc]
                    values[name] = f.default_factory()  # type: ignore[misc]
                    continue
                meta = dict(f.metadata)
                what = describe(meta) if meta else _type_name(hints[name])
                self.err(sub, f"missing key (expected {what or _type_name(hints[name])})")
                ok = False
                continue
            before = len(self.issues)
            v = self.value(hints[name], dict(f.metadata), data[name], sub)
            if len(self.issues) > before:
                ok = False
            values[name] = v
        if not ok:
            return None
        try:
            return cls(**values)
        except (ValueError, TypeError) as e:  # cross-field checks in __post_init__
            self.err(key, str(e))
            return None

    def value(self, tp: Any, meta: dict, v: Any, key: str) -> Any:
        origin = get_origin(tp)
        if dataclasses.is_dataclass(tp):
            return self.schema(tp, v, key)
        if origin is Literal:
            choices = get_args(tp)
            if v not in choices:
                self.err(key, f"expected one of {list(choices)}, got {v!r}")
            return v
        if origin in (typing.Union, types.UnionType):
            args = [a for a in get_args(tp) if a is not type(None)]
            if v is None:
                return None
            return self.value(args[0], meta, v, key)
        if origin is dict:
            _, vt = get_args(tp)
            if not isinstance(v, dict):
                self.err(key, f"expected a mapping, got {_kind(v)}")
                return None
            return {str(k): self.value(vt, meta, x, _join(key, k)) for k, x in v.items()}
        if tp is tuple:
            return self.array(meta, v, key)
        if origin is tuple:
            args = get_args(tp)
            elem = args[0]
            if dataclasses.is_dataclass(elem):
                if not isinstance(v, list):
                    self.err(key, f"expected a list, got {_kind(v)}")
                    return None
                return tuple(self.schema(elem, x, f"{key}[{i}]") for i, x in enumerate(v))
            if elem is str:
                if not isinstance(v, list):
                    self.err(key, f"expected a list of strings, got {_kind(v)}")
                    return None
                return tuple(self.value(str, meta, x, f"{key}[{i}]") for i, x in enumerate(v))
            return self.array(meta, v, key)
        if tp is bool:
            if not isinstance(v, bool):
                self.err(key, f"expected true or false, got {_kind(v)}")
            return v
        if tp is str:
            if not isinstance(v, str):
                self.err(key, f"expected a string, got {_kind(v)}")
            return v
        if tp in (float, int):
            return self.number(tp, meta, v, key)
        raise TypeError(f"unsupported schema type {tp!r} at {key}")

    def number(self, tp: type, meta: dict, v: Any, key: str) -> Any:
        what = describe(meta)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.err(key, f"expected a number {what}, got {_kind(v)}".rstrip())
            return None
        if tp is int and not isinstance(v, int):
            self.err(key, f"expected an integer {what}, got {v!r}".rstrip())
            return None
        try:
            finite = math.isfinite(v)
        except OverflowError:  # an integer beyond any float
            self.err(key, f"an integer of {len(str(abs(v)))} digits is out of range {what}")
            return None
        if not finite:
            self.err(key, f"expected a finite number {what}, got {v!r}".rstrip())
            return None
        lo, hi = meta.get("lo"), meta.get("hi")
        below = lo is not None and (v <= lo if meta.get("lo_open") else v < lo)
        if below or (hi is not None and v > hi):
            self.err(key, f"value {v!r} out of range: expected {what}")
        return tp(v)

    def array(self, meta: dict, v: Any, key: str) -> Any:
        shape = meta.get("shape")
        if shape is None:
            raise TypeError(f"vector field {key} declared without shape")
        if len(shape) == 1:
            return self.vector(meta, v, key, shape[0])
        if not isinstance(v, list) or len(v) != shape[0]:
            self.err(key, f"expected a {shape[0]}x{shape[1]} matrix (list of rows)")
            return None
        rows = tuple(self.vector(meta, r, f"{key}[{i}]", shape[1]) for i, r in enumerate(v))
        return None if any(r is None for r in rows) else rows

    def vector(self, meta: dict, v: Any, key: str, n: int) -> Any:
        if not isinstance(v, list) or (n >= 0 and len(v) != n):
            got = f"a list of {len(v)}" if isinstance(v, list) else _kind(v)
            self.err(key, f"expected a list of {n} numbers {describe(meta)}, got {got}".rstrip())
            return None
        out = tuple(self.number(float, meta, x, f"{key}[{i}]") for i, x in enumerate(v))
        return None if any(x is None for x in out) else out


def _join(key: str, k: Any) -> str:
    return f"{key}.{k}" if key else str(k)


def _kind(v: Any) -> str:
    if v is None:
        return "nothing (null)"
    return f"{type(v).__name__} {v!r}" if not isinstance(v, (dict, list)) else type(v).__name__


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _closest(word: str, candidates: typing.Iterable[str]) -> str | None:
    import difflib

    m = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.75)
    return m[0] if m else None


def from_mapping(cls: type[T], data: Any, file: str = "<mapping>") -> T:
    """Validate a mapping into ``cls``; raise :class:`ConfigError` listing every problem."""
    loader = _Loader(file)
    out = loader.schema(cls, data, "")
    if loader.issues:
        raise ConfigError(loader.issues)
    return out


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file, turning I/O and syntax errors into :class:`ConfigError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise ConfigError([ConfigIssue(str(p), "", f"cannot read: {e.strerror}")]) from e
    except UnicodeDecodeError as e:
        raise ConfigError([ConfigIssue(str(p), "", f"not UTF-8 text: {e}")]) from e
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else ""
        raise ConfigError([ConfigIssue(str(p), where, f"invalid YAML: {e}")]) from e
    except RecursionError as e:  # PyYAML builds nested collections recursively
        raise ConfigError([ConfigIssue(str(p), "", "invalid YAML: nested too deeply")]) from e


def load_yaml(cls: type[T], path: str | Path, strip: tuple[str, ...] = ()) -> T:
    """Load ``path`` into ``cls``; top-level keys in ``strip`` (e.g. ``kind``) are removed."""
    data = read_yaml(path)
    if isinstance(data, dict):
        data = {k: v for k, v in data.items() if k not in strip}
    return from_mapping(cls, data, str(path))


def load_section(cls: type[T], path: str | Path, key: str) -> T:
    """Load the top-level section ``key`` of ``path`` (e.g. ``control`` of stack.yaml)."""
    data = read_yaml(path)
    if not isinstance(data, dict) or key not in data:
        raise ConfigError([ConfigIssue(str(path), key, "missing section")])
    return from_mapping(cls, data[key], f"{path}: {key}")


# ---- a leaf replaced (parameters set at run time) ------------------------------------------

_TOKEN = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def _tokens(path: str) -> list[str | int]:
    tokens: list[str | int] = []
    pos = 0
    while pos < len(path):
        m = _TOKEN.match(path, pos)
        if m is None:
            raise ValueError(f"{path}: not a config path")
        tokens.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    return tokens


def replaced(cfg: Any, path: str, value: Any) -> Any:
    """A copy of the frozen config tree ``cfg`` with the leaf at ``path`` set to ``value``
    (``control.position.kp_n_per_m[1]``); the dataclasses' own checks run again (ValueError).
    A number for a bool or int leaf (a parameter message carries a float) takes the leaf's
    type: 1.0 for a bool leaf is True, 3.0 for an int leaf is 3 (2.5 is a ValueError)."""
    return _set(cfg, _tokens(path), value, path)


def _set(node: Any, tokens: list[str | int], value: Any, path: str) -> Any:
    if not tokens:
        if isinstance(node, bool) and not isinstance(value, bool):
            if value not in (0, 1):
                raise ValueError(f"{path}: {value!r} is not 0 or 1")
            return bool(value)
        if isinstance(node, int) and not isinstance(node, bool) and not isinstance(value, bool):
            if value != round(value):
                raise ValueError(f"{path}: {value!r} is not an integer")
            return round(value)
        return value
    head, rest = tokens[0], tokens[1:]
    if isinstance(head, int) and isinstance(node, tuple) and head < len(node):
        return (*node[:head], _set(node[head], rest, value, path), *node[head + 1 :])
    if isinstance(head, str) and dataclasses.is_dataclass(node) and hasattr(node, head):
        return dataclasses.replace(node, **{head: _set(getattr(node, head), rest, value, path)})
    if isinstance(head, str) and isinstance(node, dict) and head in node:
        return {**node, head: _set(node[head], rest, value, path)}
    raise ValueError(f"{path}: no such key in the configuration")
