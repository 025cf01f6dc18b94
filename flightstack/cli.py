"""The ``flightstack`` command.

The onboard commands (``run``, ``config check``) are defined here. The ground commands
(``status``, ``sitl``, ``analyze``, ``plan``: :data:`GROUND_COMMANDS`) live in the ground
package ``othex_ground``; :func:`main` forwards them to ``othex_ground.cli.main``, imported
only then, so the daemon (``flightstack run``) never loads a ground module.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
from pathlib import Path

DEFAULT_STACK = "config/stack.yaml"

# The ground commands and their one-line help (shown here and by othex_ground.cli's parsers,
# which define their arguments).
GROUND_COMMANDS = {
    "status": "task monitor of a running stack",
    "sitl": "fly the pipe inspection in software-in-the-loop",
    "analyze": "inspection report of a flight log: weld map, points, figures",
    "plan": "plan a contact inspection: mission -> trajectory file",
}
GROUND_CLI = "othex_ground.cli"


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


def load_stack_or_exit(path: str):
    from .config.stack import load_stack
    from .core.validate import ConfigError

    try:
        return load_stack(path)
    except ConfigError as e:
        print(f"flightstack: bad configuration:\n{e}", file=sys.stderr)
        raise SystemExit(2) from None


def _cmd_run(args: argparse.Namespace) -> int:
    import zenoh

    from .app import DeviceError, UnknownTaskError, build_daemon
    from .core.executive import TaskTiming, WiringError
    from .core.validate import ConfigError
    from .drivers.tk3.fc_link import LockstepTimeout
    from .tasks.mission import MissionSetupError

    cfg = load_stack_or_exit(args.config)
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


def _add_ground_stub(sub, name: str) -> None:
    """List a ground command in ``flightstack --help``; :func:`main` forwards it before parsing."""
    sub.add_parser(name, help=GROUND_COMMANDS[name], add_help=False)


def _ground_main(argv: list[str]) -> int:
    try:
        ground = importlib.import_module(GROUND_CLI)
    except ModuleNotFoundError as e:
        if e.name not in (GROUND_CLI, GROUND_CLI.partition(".")[0]):
            raise
        print(
            f"flightstack: '{argv[0]}' is a ground command and the ground package "
            f"({GROUND_CLI.partition('.')[0]}) is not installed here",
            file=sys.stderr,
        )
        return 2
    return ground.main(argv)


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flightstack", description=__doc__.partition("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)

    cfg = sub.add_parser("config", help="configuration tools")
    cfg_sub = cfg.add_subparsers(dest="config_cmd", required=True)
    chk = cfg_sub.add_parser("check", help="validate config files: prints ok or every error")
    chk.add_argument("paths", nargs="+", type=Path)
    chk.set_defaults(func=_cmd_config_check)

    _add_ground_stub(sub, "status")

    run = sub.add_parser("run", help="run the onboard daemon")
    run.add_argument("--config", default=DEFAULT_STACK)
    run.add_argument("--duration", type=float, default=0.0, help="s, 0 = until stopped")
    run.add_argument(
        "--lockstep", action="store_true", help="SITL: the tk3 IMU stream is the clock"
    )
    run.set_defaults(func=_cmd_run)

    for name in ("sitl", "analyze", "plan"):
        _add_ground_stub(sub, name)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in GROUND_COMMANDS:
        return _ground_main(argv)
    args = make_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
