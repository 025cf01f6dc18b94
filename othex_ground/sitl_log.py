"""The flight log of a SITL run: the stack's ULog with the simulator's ground truth beside it.

:func:`write_sitl_log` makes one ULog file (the run's ``log.ulg``) out of

- the stack's own flight log (``flightstack_*.ulg``), copied record for record: every topic,
  parameter, information and logged string stays as it was, byte for byte;
- the simulator's ground truth (``truth.csv``, ``firmware_sim/runner/truth_log.py``, 100 Hz),
  as the topic ``truth``: one ``double`` field per CSV column, named as the column without
  its unit (``p_W_R_x[m]`` → ``p_W_R_x``, ``t_s[s]`` → ``t_s``, the plant's own time), after
  ``timestamp`` (µs), ``t_pub_s`` and ``t_sample_s`` on the **stack's clock**, as every bus
  topic has them; the truth records are merged into the data section in time order;
- the resolved scenario YAML as the multi-information ``sim.scenario``, and under
  ``meta_json.truth`` what the analysis reads (:mod:`othex_ground.analyze`): the true weld plane
  (``weld_plane``: ``point_W_m``, ``normal_W``), the pipe (centre, axis, diameter, length), the
  unit of every truth field, and the clock offset used.

**The clock.** In lockstep the stack's clock is the IMU tick count (``t = k dt``, the first
IMU frame is tick 0), and the IMU frame of tick ``k`` carries the plant state after its step
``k + 1``: the stack time of a truth row is its plant time minus one physics step,
``t_stack = t_s - PLANT_MINUS_STACK_S`` (README, lockstep; ``tests/flightlog/test_sitl_log.py``
checks it on a real run: the truth and the estimate agree to a fraction of a millimetre at
matched stamps, and worse one tick either side). On the wall clock (real-time SITL, HIL) the
truth is placed on the stack's clock through the tk3 IMU frames' sequence numbers
(:mod:`.truth_clock`); ``meta_json.truth.clock`` says how (its ``wraps``, the frames seen and
the alignment's residual), and the rows outside the frames the stack received are left out.

:func:`resolved_scenario_text` gives the scenario YAML with ``extends`` merged and the seed of
the run, for the caller that has only the scenario's name.
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flightstack.flightlog import ulog

from .truth_clock import TruthClockError, wall_clock_map

PLANT_MINUS_STACK_S = 1e-3  # one physics step (1 kHz): see the module docstring
TRUTH_FORMAT = "truth"
SCENARIO_INFO = "sim.scenario"
SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"

_HEAD = struct.Struct("<HB")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*$")
_COLUMN = re.compile(r"\s*([^\[\s]+)\s*(?:\[([^\]]*)\])?\s*$")


class SitlLogError(ValueError):
    """The SITL log cannot be written: a bad input file, named with what is wrong."""


def write_sitl_log(
    stack_ulog: Path,
    truth_csv: Path,
    scenario_text: str,
    out: Path,
    *,
    plant_minus_stack_s: float = PLANT_MINUS_STACK_S,
) -> Path:
    """Write ``out``: ``stack_ulog`` + topic ``truth`` from ``truth_csv`` + the scenario.

    ``out`` is written under a temporary name and renamed when complete (it may be
    ``stack_ulog`` itself). Returns ``out``. Raises :class:`SitlLogError` naming the file and
    the problem: not a ULog, a wall-clock log, a log that already has a truth topic, a truth
    file without rows or with a bad row, a scenario that is not a resolved scenario mapping.
    """
    stack_ulog, truth_csv, out = Path(stack_ulog), Path(truth_csv), Path(out)
    scenario = _scenario(scenario_text)
    log = _StackLog(stack_ulog)
    names, units, rows = read_truth_csv(truth_csv)
    clock: dict[str, Any] = {"clock": "sim", "plant_minus_stack_s": plant_minus_stack_s}
    if log.clock == "sim":
        t_stack = rows[:, 0] - plant_minus_stack_s
    else:
        try:
            t_stack, keep, clock = wall_clock_map(stack_ulog, names, rows)
        except TruthClockError as e:
            raise SitlLogError(f"{truth_csv}: on the {log.clock} clock: {e}") from None
        rows, t_stack = rows[keep], t_stack[keep]
        if not np.all(np.diff(t_stack) > 0.0):
            raise SitlLogError(f"{truth_csv}: the mapped truth times do not increase")
    stamps = np.rint(t_stack * 1e6).astype(np.int64)
    if stamps[0] < 0:
        raise SitlLogError(f"{truth_csv}: first row at t_s = {rows[0, 0]:g} s is before the stack")
    sub_id = log.next_sub_id()
    truth_meta = {
        "weld_plane": _weld_plane(scenario),
        "pipe": _pipe(scenario),
        "units": dict(zip(names, units, strict=True)),
        "rate_hz": _rate_hz(rows[:, 0]),
        "plant_minus_stack_s": plant_minus_stack_s if log.clock == "sim" else None,
        "clock": clock,
        "source": truth_csv.name,
    }
    fields = ["uint64_t timestamp", "double t_pub_s", "double t_sample_s"]
    fields += [f"double {n}" for n in names]
    definitions = b"".join(
        [
            ulog.record("F", (f"{TRUTH_FORMAT}:" + "".join(f + ";" for f in fields)).encode()),
            ulog.info_multiple(SCENARIO_INFO, scenario_text),
            ulog.info_multiple("meta_json.truth", json.dumps(truth_meta)),
        ]
    )
    subscription = ulog.add_logged(sub_id, 0, TRUTH_FORMAT) + ulog.info(
        f"log_rate_hz.{TRUTH_FORMAT}.0", float(truth_meta["rate_hz"])
    )
    pack = struct.Struct(f"<HBHQ{2 + len(names)}d").pack
    size = 2 + 8 + 8 * (2 + len(names))
    records = [
        pack(size, 68, sub_id, int(u), t, t, *row)
        for u, t, row in zip(stamps.tolist(), t_stack.tolist(), rows.tolist(), strict=True)
    ]
    tmp = out.with_name(out.name + ".part")
    try:
        with tmp.open("wb") as f:
            f.write(log.data[: log.data_start])  # header and definitions
            f.write(definitions)
            f.write(subscription)
            pos = log.data_start
            for cut, rec in zip(log.insertion_offsets(stamps), records, strict=True):
                if cut > pos:
                    f.write(log.data[pos:cut])
                    pos = cut
                f.write(rec)
            f.write(log.data[pos : log.end])
        os.replace(tmp, out)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise SitlLogError(f"{out}: cannot write the SITL log: {e.strerror or e}") from e
    return out


# ---- the stack's log ----------------------------------------------------------------------


class _StackLog:
    """The stack's ULog as records: where the definitions end, the data records' stamps."""

    def __init__(self, path: Path):
        try:
            self.data = data = path.read_bytes()
        except OSError as e:
            raise SitlLogError(f"{path}: cannot read the stack's log: {e.strerror}") from e
        if len(data) < 16 or data[:7] != ulog.MAGIC:
            raise SitlLogError(f"{path}: not a ULog file")
        self.path = path
        self.data_start = -1  # first record of the data section (after the definitions)
        self.max_sub = -1
        clock = None
        offsets: list[int] = []  # data section: each record's offset
        stamps: list[int] = []  # and its time (a D record's stamp, else the one before)
        last_t = 0
        pos, n = 16, len(data)
        while pos + 3 <= n:
            size, kind = _HEAD.unpack_from(data, pos)
            if pos + 3 + size > n:
                break  # cut short (SIGKILL): the last record is incomplete
            k = chr(kind)
            if self.data_start < 0 and k in "AL":
                self.data_start = pos
            if k == "F":
                name = data[pos + 3 : pos + 3 + size].split(b":", 1)[0].decode(errors="replace")
                if name == TRUTH_FORMAT:
                    raise SitlLogError(f"{path}: already has a '{TRUTH_FORMAT}' topic")
            elif k == "I":
                key_len = data[pos + 3]
                key = data[pos + 4 : pos + 4 + key_len].decode(errors="replace")
                if key.endswith(" clock"):
                    clock = data[pos + 4 + key_len : pos + 3 + size].decode(errors="replace")
            elif k == "A":
                self.max_sub = max(self.max_sub, struct.unpack_from("<H", data, pos + 4)[0])
            if self.data_start >= 0:
                if k == "D":
                    last_t = max(last_t, struct.unpack_from("<Q", data, pos + 5)[0])
                offsets.append(pos)
                stamps.append(last_t)
            pos += 3 + size
        self.end = pos
        if self.data_start < 0:
            raise SitlLogError(f"{path}: no data section (the stack logged nothing)")
        if clock not in ("sim", "wall"):
            raise SitlLogError(f"{path}: logged on the {clock or 'unknown'} clock")
        self.clock = clock
        self._offsets = np.array([*offsets, self.end], dtype=np.int64)
        self._stamps = np.array(stamps, dtype=np.int64)  # non-decreasing

    def next_sub_id(self) -> int:
        return self.max_sub + 1

    def insertion_offsets(self, stamps_us: np.ndarray) -> np.ndarray:
        """Where each truth record goes: after every record stamped at or before it."""
        i = np.searchsorted(self._stamps, stamps_us, side="right")
        return self._offsets[i]


# ---- the truth file -----------------------------------------------------------------------


def read_truth_csv(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    """``(field names, units, rows)`` of the simulator's truth CSV (``t_s`` first).

    A last line cut short (the simulator killed mid-write) is left out; any other bad line
    is an error naming it.
    """
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as e:
        raise SitlLogError(f"{path}: cannot read the truth file: {e.strerror}") from e
    except UnicodeDecodeError as e:
        raise SitlLogError(f"{path}: not a text file") from e
    if not lines:
        raise SitlLogError(f"{path}: empty truth file (no header)")
    names, units = [], []
    for col in lines[0].split(","):
        m = _COLUMN.match(col)
        if m is None or not _NAME.match(m.group(1)):
            raise SitlLogError(f"{path}: header column {col!r} is not name[unit]")
        names.append(m.group(1))
        units.append(m.group(2) or "-")
    if names[0] != "t_s":
        raise SitlLogError(f"{path}: the first column is {names[0]!r}, expected 't_s'")
    taken = {"timestamp", "t_pub_s", "t_sample_s"}
    dup = sorted({n for n in names if names.count(n) > 1} | (taken & set(names)))
    if dup:
        raise SitlLogError(f"{path}: columns {dup} are repeated or reserved")
    rows = []
    body = [ln for ln in lines[1:] if ln.strip()]
    for i, line in enumerate(body):
        cells = line.split(",")
        try:
            if len(cells) != len(names):
                raise ValueError(f"{len(cells)} values, expected {len(names)}")
            rows.append([float(c) for c in cells])
        except ValueError as e:
            if i == len(body) - 1:
                break  # the simulator stopped mid-line
            raise SitlLogError(f"{path}: line {i + 2}: {e}") from None
    if not rows:
        raise SitlLogError(f"{path}: no truth rows")
    arr = np.array(rows, dtype=float)
    if not np.all(np.diff(arr[:, 0]) > 0.0):
        raise SitlLogError(f"{path}: t_s does not increase row by row")
    return names, units, arr


def _rate_hz(t_s: np.ndarray) -> float:
    if len(t_s) < 2:
        return 0.0
    return round(1.0 / float(np.median(np.diff(t_s))), 6)


# ---- the scenario -------------------------------------------------------------------------


def _scenario(text: str) -> dict:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise SitlLogError(f"scenario: invalid YAML: {e}") from None
    if not isinstance(data, dict):
        raise SitlLogError("scenario: expected a YAML mapping (the resolved scenario file)")
    if "extends" in data:
        raise SitlLogError(
            "scenario: 'extends' is not resolved (give the merged scenario: resolved_scenario_text)"
        )
    for key in ("pipe", "weld"):
        if not isinstance(data.get(key), dict):
            raise SitlLogError(f"scenario: no '{key}' section (the true geometry goes in the log)")
    return data


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _num(section: dict, key: str, where: str) -> Any:
    try:
        v = section[key]
        return [float(x) for x in v] if isinstance(v, list) else float(v)
    except (KeyError, TypeError, ValueError):
        raise SitlLogError(f"scenario: {where}.{key}: missing or not a number") from None


def _pipe(s: dict) -> dict:
    p = s["pipe"]
    return {
        k: _num(p, k, "pipe")
        for k in ("center_W_m", "axis_yaw_rad", "axis_pitch_rad", "diameter_m", "length_m")
    }


def _weld_plane(s: dict) -> dict:
    """The weld plane in W: ``R_W_P = Rz(axis_yaw) Ry(axis_pitch)`` (x_P along the axis), the
    plane through the axis point at ``axial_position_m`` with normal ``Rz(normal_yaw)
    Ry(normal_pitch) x_P``, as the scenario file and the planner's pipe define them."""
    p, w = _pipe(s), s["weld"]
    R_W_P = _rot_z(p["axis_yaw_rad"]) @ _rot_y(p["axis_pitch_rad"])
    n_P = _rot_z(_num(w, "normal_yaw_rad", "weld")) @ _rot_y(_num(w, "normal_pitch_rad", "weld"))
    point = np.array(p["center_W_m"]) + R_W_P @ [_num(w, "axial_position_m", "weld"), 0.0, 0.0]
    return {
        "point_W_m": point.tolist(),
        "normal_W": (R_W_P @ n_P[:, 0]).tolist(),
        "width_m": _num(w, "width_m", "weld"),
    }


def resolved_scenario_text(name_or_path: str | Path, seed: int | None = None) -> str:
    """The scenario as the simulator ran it: ``extends`` merged, ``seed`` if given.

    ``NAME`` is ``config/scenarios/NAME.yaml``; anything with a ``/`` or ending in ``.yaml``
    is a path (as ``firmware_sim run --scenario``).
    """
    s = str(name_or_path)
    path = Path(s) if "/" in s or s.endswith((".yaml", ".yml")) else SCENARIOS / f"{s}.yaml"
    data = _load_resolved(path, 0)
    if seed is not None:
        data["seed"] = int(seed)
    return yaml.safe_dump(data, sort_keys=False)


def _load_resolved(path: Path, depth: int) -> dict:
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as e:
        raise SitlLogError(f"{path}: cannot read the scenario: {e.strerror}") from e
    except yaml.YAMLError as e:
        raise SitlLogError(f"{path}: invalid YAML: {e}") from None
    if not isinstance(data, dict):
        raise SitlLogError(f"{path}: expected a scenario mapping")
    base = data.pop("extends", None)
    if base is None:
        return data
    if not isinstance(base, str) or depth > 4:
        raise SitlLogError(f"{path}: extends: expected a scenario name (at most 4 levels)")
    return _merge(_load_resolved(path.with_name(f"{base}.yaml"), depth + 1), data)


def _merge(base: Any, over: Any) -> Any:
    if not isinstance(base, dict) or not isinstance(over, dict):
        return over
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base.get(k), v)
    return out
