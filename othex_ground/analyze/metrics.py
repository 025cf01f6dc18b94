"""The figures of a SITL inspection, recomputed from its flight log alone (``metrics.json``).

Inputs: a :class:`~.logsource.LogSource` of the run's ``log.ulg`` (the stack's topics with the
simulator's ``truth`` beside them, :mod:`othex_ground.sitl_log`), and the weld map of
the inspection analysis (:func:`othex_ground.analyze.analyze` on the same log).

Definitions (``docs/mission.md``):

- the **scan** is the time the mission spends in its ``scan`` phase (``mission`` topic: the
  dwell after the push, the passes and the transitions between them);
- ``contact_ratio``: fraction of the scan's truth samples (100 Hz) with the true air gap
  ``gap_m`` at most 1 mm; ``max_gap_mm`` its maximum;
- ``perpendicularity_*_deg``: the true angle between the probe axis and the surface normal
  (``tilt_rad``) over the scan, maximum and 95th percentile;
- ``ee_tracking_rms_mm``: RMS over the scan of the true end-effector position (``p_W_E``)
  minus the reference's, along the surface (the component along the normal is the planned
  push: the reference is inside the surface by design);
- ``weld_passes_detected``: the crossings of the weld in the weld map; ``expected``: the passes
  the mission planned (the ``plan:`` event of the mission task);
- ``weld_rms_error_mm`` / ``weld_max_error_mm``: the weld line against the true weld plane;
- ``stack_cpu_per_sim_s``: the stack process's CPU time (``health/process``) per simulated
  second, from the first mission report to the last; ``overruns``: the executive's count;
- ``realtime``: the executive's own figures since start (``health/group/*``,
  ``health/task/*``, ``health/executive``, their last reports): per rate group the periods
  due and missed (``slip_ratio``) and the tick lateness p50/p99/max; per task its exec p99
  and max against its budget (``over_budget``: the p99 above it), the garbage
  collections, and ``stall_max_us``: the longest stall of the loop (a tick's start lateness,
  the periods it skipped included; the group lateness is counted after the skip, so it stays
  under a period). On the wall clock ``sim_time_s`` is the plant's time (the truth's ``t_s``).
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from .logsource import LogFormatError, LogSource

GAP_CONTACT_M = 1e-3
_PLAN = re.compile(r"plan: (\d+) passes")


def _phase_at(src: LogSource, t: np.ndarray) -> np.ndarray:
    """The mission phase (str) in force at each of the times ``t``."""
    m = src.topic("mission")
    tm, ph = np.asarray(m["t_pub_s"]), np.asarray(m["phase"]).astype(str)
    k = np.searchsorted(tm, t, side="right") - 1
    out = np.where(k >= 0, ph[np.clip(k, 0, None)], "")
    return out


def outcome(src: LogSource) -> str:
    m = src.topic("mission")
    phase = str(np.asarray(m["phase"])[-1])
    if phase == "completed":
        return "completed"
    reason = str(np.asarray(m["failsafe"])[-1])
    if phase == "aborted":
        reason = _full_abort_reason(src, reason)
        return f"aborted: {reason}" if reason else "aborted"
    return f"incomplete: {phase}" + (f" ({reason})" if reason else "")


_ABORTED = "mission aborted: "


def _full_abort_reason(src: LogSource, reason: str) -> str:
    """The abort reason in full: the status's ``failsafe`` field holds 24 characters ("flight
    failed: only 0 mo"), the mission's "mission aborted: ..." event the whole of it."""
    if not src.has("events"):
        return reason
    for text in reversed(np.asarray(src.topic("events")["text"]).astype(str).tolist()):
        i = text.find(_ABORTED)
        if i >= 0 and text[i + len(_ABORTED) :].startswith(reason):
            return text[i + len(_ABORTED) :]
    return reason


def passes_expected(src: LogSource) -> int | None:
    if not src.has("events"):
        return None
    for text in np.asarray(src.topic("events")["text"]).astype(str):
        hit = _PLAN.match(text)
        if hit:
            return int(hit.group(1))
    return None


def _nearest(t_ref: np.ndarray, t: np.ndarray) -> np.ndarray:
    k = np.clip(np.searchsorted(t_ref, t), 1, len(t_ref) - 1)
    return np.where(np.abs(t_ref[k - 1] - t) <= np.abs(t_ref[k] - t), k - 1, k)


def _quat_z(q: np.ndarray) -> np.ndarray:
    """Third column of the rotation of quaternions ``[w, x, y, z]`` (N, 4)."""
    w, x, y, z = q.T
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)


def scan_figures(src: LogSource) -> dict[str, Any]:
    tr = src.topic("truth")
    t = np.asarray(tr["t_pub_s"])
    scan = _phase_at(src, t) == "scan"
    n = int(scan.sum())
    out: dict[str, Any] = {"scan_time_s": n * float(np.median(np.diff(t))) if n else 0.0}
    if n == 0:
        out.update(
            contact_ratio=None, max_gap_mm=None, perpendicularity_max_deg=None,
            perpendicularity_p95_deg=None, ee_tracking_rms_mm=None,
        )  # fmt: skip
        return out
    gap = np.asarray(tr["gap_m"])[scan]
    tilt = np.degrees(np.asarray(tr["tilt_rad"])[scan])
    ref = src.topic("ref")
    k = _nearest(np.asarray(ref["t_pub_s"]), t[scan])
    p_ref = np.asarray(ref["p_W_E"])[k]
    n_in = _quat_z(np.asarray(ref["q_W_I"])[k])
    p_true = np.stack([np.asarray(tr[f"p_W_E_{a}"])[scan] for a in "xyz"], axis=1)
    e = p_true - p_ref
    e_t = e - np.sum(e * n_in, axis=1)[:, None] * n_in
    out.update(
        contact_ratio=float(np.mean(gap <= GAP_CONTACT_M)),
        max_gap_mm=float(gap.max() * 1e3),
        perpendicularity_max_deg=float(tilt.max()),
        perpendicularity_p95_deg=float(np.percentile(tilt, 95)),
        ee_tracking_rms_mm=float(np.sqrt(np.mean(np.sum(e_t**2, axis=1))) * 1e3),
    )
    return out


def timing_figures(src: LogSource) -> dict[str, Any]:
    out: dict[str, Any] = {"stack_cpu_per_sim_s": None, "overruns": None}
    if src.has("health/process") and src.has("mission"):
        p = src.topic("health/process")
        t, cpu = np.asarray(p["t_pub_s"]), np.asarray(p["cpu_s"])
        t0 = float(np.asarray(src.topic("mission")["t_pub_s"])[0])
        sel = t >= t0
        if sel.sum() >= 2 and t[sel][-1] > t[sel][0]:
            ts, cs = t[sel], cpu[sel]
            out["stack_cpu_per_sim_s"] = float((cs[-1] - cs[0]) / (ts[-1] - ts[0]))
    if src.has("health/executive"):
        out["overruns"] = int(np.asarray(src.topic("health/executive")["overruns"])[-1])
    out["realtime"] = realtime_figures(src)
    out["link_errors"] = link_errors(src)
    return out


LINKS = ("tk3", "arm", "ec", "mocap", "gcs")  # the components whose health counts link drops


def link_errors(src: LogSource) -> dict[str, int]:
    """Per device link, what it dropped and counted over the run (its last ``health``
    report's ``errors``: bad frames, implausible values, failed reads, bad datagrams)."""
    if not src.has("health"):
        return {}
    h = src.topic("health")
    comp, errors = [str(c) for c in h["component"]], np.asarray(h["errors"])
    last = {c: int(e) for c, e in zip(comp, errors, strict=True) if c in LINKS}
    return {c: last[c] for c in LINKS if c in last}


def _last(cols, name: str):
    v = np.asarray(cols[name])[-1]
    return v.item() if hasattr(v, "item") else v


def realtime_figures(src: LogSource) -> dict[str, Any]:
    """The executive's real-time figures since start, from their last reports in the log."""
    groups, tasks = {}, {}
    for topic in src.topics():
        if topic.startswith("health/group/"):
            g = src.topic(topic)
            periods, slips = int(_last(g, "periods")), int(_last(g, "slips"))
            groups[topic.rsplit("/", 1)[1]] = {
                "rate_hz": float(_last(g, "rate_hz")),
                "tasks": str(_last(g, "tasks")),
                "periods": periods,
                "slips": slips,
                "slip_ratio": slips / periods if periods else 0.0,
                "late_p50_us": float(_last(g, "late_p50_us")),
                "late_p99_us": float(_last(g, "late_p99_us")),
                "late_max_us": float(_last(g, "late_max_us")),
            }
        elif topic.startswith("health/task/"):
            t = src.topic(topic)
            if "exec_p99_run_us" not in t:  # a log from before the run-long figures
                continue
            budget, p99 = float(_last(t, "budget_us")), float(_last(t, "exec_p99_run_us"))
            tasks[topic.rsplit("/", 1)[1]] = {
                "budget_us": budget,
                "exec_p99_us": p99,
                "exec_max_us": float(_last(t, "exec_max_run_us")),
                "over_budget": p99 > budget,
                "overruns": int(_last(t, "overruns")),
                "runs": int(_last(t, "runs")),
            }
            if "driver_us" in t:  # lockstep: inline driver work, not the task's cost
                tasks[topic.rsplit("/", 1)[1]]["driver_us"] = float(_last(t, "driver_us"))
    groups = dict(sorted(groups.items(), key=lambda kv: -kv[1]["rate_hz"]))
    out: dict[str, Any] = {"groups": groups, "tasks": dict(sorted(tasks.items()))}
    if src.has("health/executive"):
        ex = src.topic("health/executive")
        out["clock"] = str(_last(ex, "clock"))
        if "gc_runs" in ex:
            out["gc_runs"] = int(_last(ex, "gc_runs"))
            out["gc_max_us"] = float(_last(ex, "gc_max_us"))
        if "stall_max_us" in ex:  # the longest stall of any report period
            out["stall_max_us"] = float(np.max(ex["stall_max_us"]))
    return out


def weld_figures(weld_map: dict | None, expected: int | None) -> dict[str, Any]:
    line = (weld_map or {}).get("weld_line")
    err = (weld_map or {}).get("error_vs_truth")
    return {
        "weld_passes_detected": int(line["crossings"]) if line else 0,
        "weld_passes_expected": expected,
        "weld_rms_error_mm": float(err["rms_m"] * 1e3) if err else None,
        "weld_max_error_mm": float(err["max_m"] * 1e3) if err else None,
    }


def mission_metrics(src: LogSource, weld_map: dict | None) -> dict[str, Any]:
    """Every figure of ``metrics.json`` that the log holds (the run's own are added by the
    caller: scenario, seed, wall time). Raises LogFormatError without ``mission``/``truth``."""
    for topic in ("mission", "truth", "ref"):
        if not src.has(topic):
            raise LogFormatError(f"{src.name}: no '{topic}' topic: not a SITL mission log")
    truth = src.topic("truth")
    clock = ((src.meta.get("truth") or {}).get("clock") or {}).get("clock", "sim")
    t_end = float(np.asarray(truth["t_s" if clock == "wall" else "t_pub_s"])[-1])
    m: dict[str, Any] = {"outcome": outcome(src), "sim_time_s": t_end}
    m.update(scan_figures(src))
    m.update(weld_figures(weld_map, passes_expected(src)))
    m.update(timing_figures(src))
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in m.items()}
