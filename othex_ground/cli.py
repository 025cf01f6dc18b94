"""The ground commands of ``flightstack``: ``status``, ``sitl``, ``analyze``, ``plan``.

``flightstack <command>`` forwards them here (:func:`flightstack.cli.main`); so does
``python -m othex_ground <command>``. Each command's module is imported only when it runs
(matplotlib only when figures are drawn). Arguments, help and exit codes are those the
commands had in ``flightstack.cli``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flightstack import cli as onboard_cli
from flightstack.cli import DEFAULT_STACK, GROUND_COMMANDS, load_stack_or_exit

from .analyze.cli import add_analyze_parser
from .plan_cli import add_plan_parser


def _cmd_status(args: argparse.Namespace) -> int:
    from .status import run_status

    cfg = load_stack_or_exit(args.config)
    connect = args.connect or list(cfg.bus.listen)
    return run_status(connect, cfg.vehicle.namespace, args.timeout, args.watch, args.topics)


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


def add_status_parser(sub) -> None:
    st = sub.add_parser("status", help=GROUND_COMMANDS["status"])
    st.add_argument("--config", default=DEFAULT_STACK)
    st.add_argument("--connect", action="append", help="Zenoh endpoint of the stack")
    st.add_argument("--timeout", type=float, default=5.0, help="s to wait for an answer")
    st.add_argument("--watch", action="store_true", help="refresh every second")
    st.add_argument("--topics", action="store_true", help="also print per-topic counters")
    st.set_defaults(func=_cmd_status)


def add_sitl_parser(sub) -> None:
    sitl = sub.add_parser("sitl", help=GROUND_COMMANDS["sitl"])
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


def _all_commands_metavar() -> str:
    onboard = onboard_cli.make_parser()
    (commands,) = (a for a in onboard._actions if isinstance(a, argparse._SubParsersAction))
    return "{" + ",".join(commands.choices) + "}"


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flightstack", description="the ground commands")
    # usage lines name every command of ``flightstack``, as the onboard parser's do
    sub = p.add_subparsers(dest="cmd", required=True, metavar=_all_commands_metavar())
    add_status_parser(sub)
    add_sitl_parser(sub)
    add_analyze_parser(sub)
    add_plan_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
