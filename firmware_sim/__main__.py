"""``python -m firmware_sim``: the simulated robot's command line.

- ``check-config PATH...``: validate scenario (and robot) files as the simulator reads them;
  prints ``ok`` or every problem as ``file: key.path: message``; exit code 0/1. The flight
  stack's ``flightstack config check`` calls this for ``kind: scenario`` files, since the two
  packages share config files, not code.
- ``run --scenario NAME|PATH --link-dir DIR --mocap-port P [...]``: run the simulated robot
  behind its links (pseudo-terminals ``DIR/tk3``, ``DIR/arm``, ``DIR/ec``, then
  ``DIR/ready.json``; NatNet frames to ``127.0.0.1:P``), in lockstep with the host (default)
  or in real time. Exit 0 when the host closes tk3, on SIGTERM/SIGINT or after
  ``--duration``; 2 on a bad scenario or unusable links; 1 on an internal error. See
  ``firmware_sim/README.md``, "Running the simulator".
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from .config import SimConfigError, load_robot, load_scenario


def check_config(paths: list[str]) -> int:
    bad = 0
    for path in paths:
        try:
            with open(path) as f:
                kind = (yaml.safe_load(f) or {}).get("kind")
            if kind == "robot":
                load_robot(path)
            else:
                load_scenario(path)
        except SimConfigError as e:
            bad += 1
            for problem in e.problems:
                print(problem)
        except (OSError, yaml.YAMLError, AttributeError) as e:
            bad += 1
            print(f"{path}: cannot read: {e}")
    if not bad:
        print("ok")
    return 1 if bad else 0


def _positive(x: str) -> float:
    v = float(x)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {x}")
    return v


def _non_negative(x: str) -> float:
    v = float(x)
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {x}")
    return v


def _port(x: str) -> int:
    v = int(x)
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"expected a UDP port 1..65535, got {x}")
    return v


def _add_run(sub) -> None:
    from .runner.session import ARM_BAUD, DEFAULT_ROBOT, EC_BAUD, TK3_BAUD

    r = sub.add_parser("run", help="run a scenario behind the device links")
    r.add_argument("--scenario", required=True, help="name in config/scenarios, or a path")
    r.add_argument("--robot", type=Path, default=DEFAULT_ROBOT, help="robot file")
    r.add_argument("--link-dir", type=Path, required=True, help="where links and ready.json go")
    r.add_argument("--mocap-port", type=_port, required=True, help="NatNet frames to this port")
    r.add_argument("--realtime", action="store_true", help="wall-clock 1 kHz, no lockstep")
    r.add_argument("--duration", type=_positive, help="stop after this simulated time (s)")
    r.add_argument("--seed", type=int, help="override the scenario's seed")
    r.add_argument("--tk3-device", help="HIL: serial device for the tk3 board (no pty)")
    r.add_argument("--arm-device", help="HIL: serial device for the servo bus")
    r.add_argument("--ec-device", help="HIL: serial device for the EC instrument")
    r.add_argument("--tk3-baud", type=int, default=TK3_BAUD)
    r.add_argument("--arm-baud", type=int, default=ARM_BAUD)
    r.add_argument("--ec-baud", type=int, default=EC_BAUD)
    r.add_argument("--record", type=Path, help="dump every link's bytes into this folder")
    r.add_argument("--truth-out", type=Path, help="ground truth CSV at 100 Hz")
    r.add_argument(
        "--coast",
        type=_non_negative,
        default=20.0,
        metavar="S",
        help="once the host closed tk3, step on (at most S simulated s, 0: not at all) until "
        "the vehicle is at rest, so that a landing or a fall is in the truth (default 20)",
    )
    r.add_argument(
        "--actuation-delay-ticks",
        type=int,
        choices=(0, 1),
        default=1,
        help="lockstep: 1 (default) steps the plant while the host computes, two ticks in "
        "flight (the host acknowledges a tick once it has read the next one's device data), "
        "so the host's answer to a tick applies one tick later; 0 = serial",
    )


def _run(args) -> int:
    from .runner import RunOptions, run

    if args.seed is not None and not 0 <= args.seed < 2**63:
        print("firmware_sim: --seed must be in [0, 2^63)", file=sys.stderr)
        return 2
    return run(
        RunOptions(
            scenario=args.scenario,
            link_dir=args.link_dir,
            mocap_port=args.mocap_port,
            robot=args.robot,
            realtime=args.realtime,
            duration_s=args.duration,
            seed=args.seed,
            tk3_device=args.tk3_device,
            arm_device=args.arm_device,
            ec_device=args.ec_device,
            tk3_baud=args.tk3_baud,
            arm_baud=args.arm_baud,
            ec_baud=args.ec_baud,
            record_dir=args.record,
            truth_out=args.truth_out,
            actuation_delay_ticks=args.actuation_delay_ticks,
            coast_max_s=args.coast,
        )
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m firmware_sim",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    chk = sub.add_parser("check-config", help="validate scenario or robot files")
    chk.add_argument("paths", nargs="+")
    _add_run(sub)
    args = p.parse_args(argv)
    if args.cmd == "check-config":
        return check_config(args.paths)
    if args.cmd == "run":
        return _run(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
