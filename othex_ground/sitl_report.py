"""The end of a SITL run: the flight log with the truth, the metrics, the weld map, the summary.

``finish_run`` writes into the run folder ``log.ulg`` (:func:`othex_ground.sitl_log.
write_sitl_log`: the stack's log + ``truth`` + the scenario), ``metrics.json``
(:mod:`othex_ground.analyze.metrics`, from ``log.ulg`` alone, plus the run's scenario, seed and
wall time), the inspection report (``flightstack analyze log.ulg``: ``weld_map.json``,
``weld_points.csv``, ``report.md`` and its figures) and prints the summary table. Exit code:
0 when the mission completed, 1 otherwise.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROWS = (
    ("outcome", "{}"),
    ("sim_time_s", "{:.1f} s"),
    ("wall_time_s", "{:.1f} s"),
    ("rtf", "{:.2f}x"),
    ("contact_ratio", "{:.4f}"),
    ("max_gap_mm", "{:.2f} mm"),
    ("perpendicularity_max_deg", "{:.2f} deg"),
    ("perpendicularity_p95_deg", "{:.2f} deg"),
    ("weld_passes_detected", "{}"),
    ("weld_passes_expected", "{}"),
    ("weld_rms_error_mm", "{:.2f} mm"),
    ("weld_max_error_mm", "{:.2f} mm"),
    ("ee_tracking_rms_mm", "{:.2f} mm"),
    ("stack_cpu_per_sim_s", "{:.3f} s"),
    ("overruns", "{}"),
)


def summary_table(metrics: dict) -> str:
    width = max(len(k) for k, _ in ROWS)
    lines = [f"SITL inspection: scenario {metrics.get('scenario')}, seed {metrics.get('seed')}"]
    for key, fmt in ROWS:
        v = metrics.get(key)
        lines.append(f"  {key:<{width}}  {'-' if v is None else fmt.format(v)}")
    return "\n".join(lines)


def finish_run(opts, run_dir: Path, run, wall_s: float) -> int:
    from .analyze import analyze
    from .analyze.logsource import LogFormatError, open_log
    from .analyze.metrics import mission_metrics
    from .sitl_log import SitlLogError, resolved_scenario_text, write_sitl_log

    stack_logs = sorted(run_dir.glob("flightstack_*.ulg"))
    truth = run_dir / "truth.csv"
    if not stack_logs or not truth.exists():
        print(f"sitl: no flight log or truth in {run_dir}: no report", file=sys.stderr)
        return 1
    log = run_dir / "log.ulg"
    try:
        write_sitl_log(stack_logs[-1], truth, resolved_scenario_text(opts.scenario, run.seed), log)
        stack_logs[-1].unlink()
    except (SitlLogError, OSError) as e:
        print(f"sitl: cannot write {log}: {e}", file=sys.stderr)
        return 1
    weld_map = None
    try:
        weld_map = analyze(log, run_dir).weld_map
    except Exception as e:  # the report is a product of the run, not a condition of it
        print(f"sitl: inspection analysis failed: {type(e).__name__}: {e}", file=sys.stderr)
    try:
        m = mission_metrics(open_log(log), weld_map)
    except LogFormatError as e:
        print(f"sitl: no metrics: {e}", file=sys.stderr)
        return 1
    sim_s = m["sim_time_s"]
    metrics = {
        "outcome": m.pop("outcome"),
        "scenario": run.scenario,
        "seed": run.seed,
        "sim_time_s": sim_s,
        "wall_time_s": wall_s,
        # lockstep: simulated over wall time from the daemon's first status (its set-up is
        # not flight); wall clock: the plant's time over the whole run's, ~1 by design
        "rtf": (sim_s / wall_s if wall_s > 0 else None)
        if opts.realtime
        else (sim_s / run.flight_wall_s if run.flight_wall_s > 0 else None),
        **m,
    }
    (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    print(summary_table(metrics))
    print(f"sitl: wrote {run_dir}/ (log.ulg, metrics.json, weld_map.json, report.md)")
    return 0 if metrics["outcome"] == "completed" and run.rc == 0 else 1
