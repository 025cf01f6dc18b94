"""What flies imports nothing of the ground: the daemon's import closure, and every import line.

``flightstack run`` is started in a fresh interpreter (up to the point where it reads its
config) and its ``sys.modules`` must hold no module of the ground package ``othex_ground``, no
matplotlib, no MuJoCo and no ``firmware_sim``. The same entry asked for a ground command must
load the ground package (the check sees a module when there is one). Every import statement
of ``flightstack/`` (function-level ones included) is read too: none names those packages, and
``firmware_sim`` imports neither ``flightstack`` nor ``othex_ground``.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GROUND = ("othex_ground", "matplotlib", "mujoco", "firmware_sim")

# Runs the daemon's entry as `flightstack run` does, with a config that does not exist: every
# import of the command happens before the config is read (exit code 2 after it). Then the
# modules the daemon imports once it flies (safe stop, real-time set-up).
_DAEMON = """
import json, sys
from flightstack import cli
try:
    rc = cli.main(sys.argv[1:])
except SystemExit as e:
    rc = e.code
import flightstack.daemon.realtime, flightstack.daemon.safe_stop
print(json.dumps({"rc": rc, "modules": sorted(sys.modules)}))
"""


def _modules_of(argv: list[str]) -> tuple[int, list[str]]:
    out = subprocess.run(
        [sys.executable, "-c", _DAEMON, *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    return got["rc"], got["modules"]


def _of(modules: list[str], packages: tuple[str, ...]) -> list[str]:
    return [m for m in modules if m.split(".")[0] in packages]


def test_daemon_closure_holds_no_ground_module(tmp_path):
    rc, modules = _modules_of(["run", "--lockstep", "--config", str(tmp_path / "none.yaml")])
    assert rc == 2  # it got as far as reading the config: the command's imports are done
    assert {"flightstack.app", "flightstack.tasks.logger", "flightstack.flightlog.writer"} <= set(
        modules
    )
    assert _of(modules, GROUND) == []


def test_ground_command_loads_the_ground_package():
    rc, modules = _modules_of(["analyze", "--help"])
    assert rc == 0
    assert "othex_ground.cli" in modules and "othex_ground.analyze.cli" in modules
    assert _of(modules, ("matplotlib",)) == []  # only drawing the figures loads it


def _imports(package: str) -> list[tuple[str, int, str]]:
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            found += [(str(path.relative_to(ROOT)), node.lineno, n) for n in names]
    return found


def test_onboard_package_imports_no_ground_module():
    bad = [i for i in _imports("flightstack") if i[2].split(".")[0] in GROUND]
    assert bad == []


def test_simulator_imports_neither_stack_nor_ground():
    bad = [
        i
        for i in _imports("firmware_sim")
        if i[2].split(".")[0] in ("flightstack", "othex_ground", "matplotlib")
    ]
    assert bad == []


def test_ground_commands_listed_by_the_onboard_command_are_the_ground_parsers():
    from flightstack import cli
    from othex_ground import cli as ground_cli

    def commands(parser):
        (sub,) = (a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
        return {a.dest: a.help for a in sub._choices_actions}

    onboard, ground = commands(cli.make_parser()), commands(ground_cli.make_parser())
    assert ground == {name: onboard[name] for name in cli.GROUND_COMMANDS}
