"""The ``flightstack`` command."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

DEFAULT_STACK = "config/stack.yaml"


def _cmd_config_check(args: argparse.Namespace) -> int:
    from .config import check_file

    n_bad = 0
    for path in args.paths:
        issues = check_file(path)
        for issue in issues:
            print(issue)
        n_bad += bool(issues)
    if n_bad == 0:
        print("ok")
        return 0
    print(f"{n_bad} of {len(args.paths)} file(s) have errors", file=sys.stderr)
    return 1


def _load_stack_or_exit(path: str):
    from .config.stack import load_stack
    from .core.validate import ConfigError

    try:
        return load_stack(path)
    except ConfigError as e:
        print(f"flightstack: bad configuration:\n{e}", file=sys.stderr)
        raise SystemExit(2) from None


def _cmd_status(args: argparse.Namespace) -> int:
    from .status import run_status

    cfg = _load_stack_or_exit(args.config)
    connect = args.connect or list(cfg.bus.listen)
    return run_status(connect, cfg.vehicle.namespace, args.timeout, args.watch, args.topics)


def _cmd_run(args: argparse.Namespace) -> int:
    import zenoh

    from .app import DeviceError, UnknownTaskError, build_daemon
    from .core.executive import TaskTiming, WiringError
    from .core.validate import ConfigError
    from .tasks.fc_link import LockstepTimeout
    from .tasks.mission import MissionSetupError

    cfg = _load_stack_or_exit(args.config)
    try:
        daemon = build_daemon(cfg, lockstep=args.lockstep)
    except (UnknownTaskError, DeviceError, WiringError, ConfigError, MissionSetupError) as e:
        print(f"flightstack: cannot start: {e}", file=sys.stderr)
        return 2
    except zenoh.ZError as e:  # e.g. a listen endpoint already in use by another process
        print(f"flightstack: cannot start: bus {list(cfg.bus.listen)}: {e}", file=sys.stderr)
        return 2
    ex = daemon.executive
    from .daemon.realtime import apply_realtime
    from .daemon.safe_stop import SafeStopTask

    rt = apply_realtime(cfg.executive, wall_clock=not args.lockstep)
    print(f"flightstack: {rt.line()}", file=sys.stderr, flush=True)

    safe_stop = daemon.context.built.get("safe_stop")
    if not isinstance(safe_stop, SafeStopTask):  # not in tasks: a signal stops at once
        print("flightstack: no safe_stop task: a signal stops the daemon at once", file=sys.stderr)
        safe_stop = SafeStopTask(TaskTiming(1.0, 1.0, 0))
        safe_stop.done = lambda: safe_stop.requests_seen > 0  # type: ignore[method-assign]

    def on_signal(signum, frame):  # acted upon at the safe stop's next run (its module)
        safe_stop.request()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    print(
        f"flightstack: running {len(ex.tasks)} task(s) at base {cfg.executive.base_hz:g} Hz, "
        f"bus {cfg.vehicle.namespace} on {list(cfg.bus.listen)}",
        file=sys.stderr,
        flush=True,
    )
    try:
        ex.run(
            max_ticks=round(args.duration * ex.base_hz) if args.duration else None,
            until=safe_stop.done,
        )
    except LockstepTimeout as e:
        print(f"flightstack: the simulator stopped: {e}", file=sys.stderr)
    finally:
        daemon.close()
    print("flightstack: stopped", file=sys.stderr)
    return 0


def _cmd_sitl(args: argparse.Namespace) -> int:
    from .sitl import SitlOptions, run_sitl

    opts = SitlOptions(
        scenario=args.scenario,
        seed=args.seed,
        duration_s=args.duration,
        realtime=args.realtime,
        stack_path=Path(args.config),
        robot_path=Path(args.robot),
        mission_path=args.mission,
        survey_error=args.survey_error,
    )
    return run_sitl(opts, args.out)


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flightstack", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)

    cfg = sub.add_parser("config", help="configuration tools")
    cfg_sub = cfg.add_subparsers(dest="config_cmd", required=True)
    chk = cfg_sub.add_parser("check", help="validate config files: prints ok or every error")
    chk.add_argument("paths", nargs="+", type=Path)
    chk.set_defaults(func=_cmd_config_check)

    st = sub.add_parser("status", help="task monitor of a running stack")
    st.add_argument("--config", default=DEFAULT_STACK)
    st.add_argument("--connect", action="append", help="Zenoh endpoint of the stack")
    st.add_argument("--timeout", type=float, default=5.0, help="s to wait for an answer")
    st.add_argument("--watch", action="store_true", help="refresh every second")
    st.add_argument("--topics", action="store_true", help="also print per-topic counters")
    st.set_defaults(func=_cmd_status)

    run = sub.add_parser("run", help="run the onboard daemon")
    run.add_argument("--config", default=DEFAULT_STACK)
    run.add_argument("--duration", type=float, default=0.0, help="s, 0 = until stopped")
    run.add_argument(
        "--lockstep", action="store_true", help="SITL: the tk3 IMU stream is the clock"
    )
    run.set_defaults(func=_cmd_run)

    sitl = sub.add_parser("sitl", help="fly the pipe inspection in software-in-the-loop")
    sitl.add_argument("--scenario", default="nominal", help="name in config/scenarios or path")
    sitl.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    sitl.add_argument(
        "--duration", type=float, default=400.0, help="simulated s at most (0: no limit)"
    )
    sitl.add_argument("--realtime", action="store_true", help="wall clock instead of lockstep")
    sitl.add_argument("--out", type=Path, default=None, help="run folder (runs/<time>)")
    sitl.add_argument("--config", default=DEFAULT_STACK)
    sitl.add_argument("--robot", default="config/robot/othex.yaml")
    sitl.add_argument(
        "--mission",
        type=Path,
        default=None,
        help="mission file to fly (kind: mission); default: the stack config's",
    )
    sitl.add_argument(
        "--survey-error",
        action="store_true",
        help="fly although the scenario's pipe is not the mission's (a wrong survey on purpose)",
    )
    sitl.set_defaults(func=_cmd_sitl)

    from .analyze.cli import add_analyze_parser
    from .plan_cli import add_plan_parser

    add_analyze_parser(sub)
    add_plan_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
