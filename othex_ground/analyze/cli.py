"""``flightstack analyze``: the sub-command (kept light: matplotlib loads only when it runs)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_analyze_parser(sub) -> None:
    from flightstack.cli import GROUND_COMMANDS

    p = sub.add_parser("analyze", help=GROUND_COMMANDS["analyze"])
    p.add_argument("log", type=Path, help="flight log (.npz recording; .ulg later)")
    p.add_argument("--out", type=Path, required=True, help="output folder (created)")
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="YAML with the inspection section (config/stack.yaml); default: the log's own",
    )
    p.add_argument(
        "--calibration", type=Path, default=None, help="EC calibration file; default: the log's"
    )
    p.add_argument(
        "--mission",
        type=Path,
        default=None,
        help="mission file whose pipe is the survey (kind: mission); default: the log's",
    )
    p.set_defaults(func=run_analyze)


def run_analyze(args: argparse.Namespace) -> int:
    from flightstack.core.validate import ConfigError

    from . import LogFormatError, analyze

    try:
        result = analyze(args.log, args.out, args.config, args.calibration, args.mission)
    except (LogFormatError, ConfigError) as e:
        print(f"flightstack analyze: {e}", file=sys.stderr)
        return 2
    line = result.weld_map["weld_line"]
    err = result.weld_map["error_vs_truth"]
    summary = (
        "no weld line"
        if line is None
        else (
            f"weld at {line['axial_ref_m'] * 1e3:.1f} mm "
            f"(1 sigma {line['axial_ref_std_m'] * 1e3:.2f} mm) at {line['angle_ref_deg']:.1f} deg, "
            f"{line['crossings']} crossings"
        )
    )
    if err is not None:
        summary += f"; vs truth RMS {err['rms_m'] * 1e3:.2f} mm, max {err['max_m'] * 1e3:.2f} mm"
    print(f"flightstack analyze: {summary}; wrote {len(result.files)} files to {result.out_dir}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="flightstack-analyze")
    sub = p.add_subparsers(dest="cmd", required=True)
    add_analyze_parser(sub)
    args = p.parse_args(["analyze", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)
