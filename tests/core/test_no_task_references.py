"""No task holds a reference to another: tasks talk only through the bus.

Every task of the shipped ``config/stack.yaml`` is built by the daemon's own factories
(``flightstack.app``), the device drivers stood in for (no device is opened: what a task does
with its driver is not the question here), and the object graph each task holds is walked:
its attributes, containers, bound methods and closures, through every object of this
package. Another task found anywhere in it fails the test, naming the path to it. The
executive's wiring check then sees every link: each topic a task reads is one it declared.
"""

from __future__ import annotations

import ast
import inspect
import socket
import typing
from dataclasses import replace
from pathlib import Path

import pytest

from flightstack import app
from flightstack.app import BuildContext, build_tasks
from flightstack.config.stack import load_stack
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import Executive, Task

ROOT = Path(__file__).resolve().parents[2]


class _Device:
    """Stands for an opened device driver: every attribute and call is another stand-in."""

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _Device()

    def __call__(self, *a, **kw):
        return _Device()

    def __float__(self):
        return 1.0

    def __iter__(self):
        return iter(())


def _walk(obj, path: str, seen: set[int], found: list[str], depth: int = 0) -> None:
    if id(obj) in seen or depth > 12:
        return
    seen.add(id(obj))
    if isinstance(obj, Task) and depth > 0:
        found.append(f"{path} is the task '{obj.name}'")
        return
    if isinstance(obj, dict):
        for k, v in list(obj.items()):
            _walk(v, f"{path}[{k!r}]", seen, found, depth + 1)
        return
    if isinstance(obj, list | tuple | set | frozenset):
        for i, v in enumerate(list(obj)):
            _walk(v, f"{path}[{i}]", seen, found, depth + 1)
        return
    if inspect.ismethod(obj):
        _walk(obj.__self__, f"{path}.__self__", seen, found, depth + 1)
        return
    if inspect.isfunction(obj):
        for i, cell in enumerate(obj.__closure__ or ()):
            try:
                v = cell.cell_contents
            except ValueError:
                continue
            _walk(v, f"{path}.<closure {i}>", seen, found, depth + 1)
        return
    mod = type(obj).__module__ or ""
    if isinstance(obj, _Device) or not (mod.startswith("flightstack") or isinstance(obj, Task)):
        return  # numpy, zenoh, threads: they hold no task
    attrs = dict(getattr(obj, "__dict__", {}))
    for cls in type(obj).__mro__:
        for slot in getattr(cls, "__slots__", ()):
            if hasattr(obj, slot):
                attrs[slot] = getattr(obj, slot)
    for k, v in attrs.items():
        _walk(v, f"{path}.{k}", seen, found, depth + 1)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("refs")
    cfg = load_stack(ROOT / "config/stack.yaml")
    cfg = replace(
        cfg,
        logging=replace(cfg.logging, directory=str(tmp)),
        gcs=replace(cfg.gcs, link=replace(cfg.gcs.link, bind_port=0, remote_port=_free_port())),
    )
    bus = InMemoryBus()
    ctx = BuildContext(cfg, lockstep=True, bus=bus)
    for name in (
        f"tk3 link ({cfg.links.tk3.device})",
        f"arm bus ({cfg.links.arm.device})",
        f"mocap ({cfg.links.mocap.host}:{cfg.links.mocap.port})",
        f"EC instrument ({cfg.links.ec.device})",
    ):
        ctx.drivers[name] = _Device()
    tasks = build_tasks(ctx)
    yield cfg, tasks, bus
    for t in tasks:
        if t.name in ("gcs", "logger"):
            t.shutdown()
    ctx.close()


def test_every_configured_task_is_built_and_none_holds_another(built):
    cfg, tasks, _ = built
    assert sorted(t.name for t in tasks) == sorted(cfg.tasks)
    problems: list[str] = []
    for t in tasks:
        found: list[str] = []
        _walk(t, t.name, set(), found)
        problems += found
    assert not problems, "tasks hold other tasks:\n" + "\n".join(problems)


def test_the_walk_finds_a_task_held_anywhere():
    """The check itself: a task kept in an attribute, a list, a closure or a bound method."""

    class Holder(Task):
        def __init__(self, other, how):
            super().__init__(None, "holder")
            if how == "attribute":
                self.other = other
            elif how == "list":
                self.others = [1, {"x": other}]
            elif how == "closure":
                self.fn = lambda: other.step(0.0)
            else:
                self.cb = other.step

    other = Task(None, "other")
    for how in ("attribute", "list", "closure", "method"):
        found: list[str] = []
        _walk(Holder(other, how), "holder", set(), found)
        assert found and "'other'" in found[0], how


def test_no_task_constructor_takes_a_task():
    """No parameter of a task's constructor is annotated as a task (the static side)."""
    import flightstack.daemon.safe_stop as safe_stop
    import flightstack.tasks as pkg

    modules = [safe_stop]
    for p in Path(pkg.__file__).parent.glob("*.py"):
        modules.append(__import__(f"flightstack.tasks.{p.stem}", fromlist=["_"]))
    checked = 0
    for mod in modules:
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if not (issubclass(cls, Task) and cls.__module__ == mod.__name__):
                continue
            hints = typing.get_type_hints(cls.__init__)
            for name, tp in hints.items():
                args = typing.get_args(tp) or (tp,)
                bad = [a for a in args if isinstance(a, type) and issubclass(a, Task)]
                assert not bad, f"{cls.__name__}.__init__({name}: {tp}) takes a task"
            checked += 1
    assert checked >= 15


def test_only_build_tasks_asks_the_context_for_a_task():
    """Factories are given the context, never another task (the wiring side)."""
    sources = [Path(app.__file__), *Path(app.__file__).parent.joinpath("tasks").glob("*.py")]
    calls = []
    for path in sources:
        tree = ast.parse(path.read_text())
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef | ast.Lambda):
                continue
            for node in ast.walk(fn):
                if (
                    isinstance(node, ast.Call)
                    and isinstance(node.func, ast.Attribute)
                    and node.func.attr in ("task", "built")
                ):
                    calls.append((path.name, getattr(fn, "name", "<lambda>")))
    assert set(calls) <= {("app.py", "build_tasks")}, calls


def test_the_wiring_check_sees_every_link(built):
    """Every topic a task reads is declared (inputs or requests), and every request has a
    message: the executive starts the whole daemon's tasks on a bus of their own."""
    cfg, tasks, bus = built
    ex = Executive(bus, app.SimClock(), tasks, base_hz=cfg.executive.base_hz)
    ex.check_wiring()
    links = {(t.name, r) for t in tasks for r in t.requests}
    for want in [
        ("flight", "flight/cmd"),
        ("flight", "traj/fly"),
        ("reference_player", "traj/play"),
        ("controller", "control/cmd"),
        ("controller", "params/set"),
        ("arm_control", "params/set"),
        ("ec", "params/set"),
        ("mission", "mission/cmd"),
        ("supervisor", "mission/cmd"),
        ("supervisor", "mission"),
    ]:
        assert want in links, want
    topics = ("flight/cmd", "traj/fly", "traj/play", "control/cmd", "params/set", "mission/cmd")
    senders = {o: sorted(t.name for t in tasks if o in t.outputs) for o in topics}
    assert senders == {
        "flight/cmd": ["gcs", "mission", "supervisor"],
        "traj/fly": ["mission"],
        "traj/play": ["flight"],
        "control/cmd": ["flight"],
        "params/set": ["gcs"],
        "mission/cmd": ["gcs", "safe_stop"],
    }
