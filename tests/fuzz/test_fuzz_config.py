"""The config loaders, fuzzed from the shipped files: whatever the YAML, a loader either gives
a configuration that holds what the file says, or raises its one documented error, whose every
problem names the file and a key near the one that was broken; never another exception.

Stack side: ``load_stack``, ``load_robot``, ``load_mission``, ``load_calibration`` (one
:class:`ConfigError`). Simulator side (``firmware_sim.config``): ``load_scenario`` (with its
``extends``) and its own ``load_robot`` (one :class:`SimConfigError`).
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml
from fuzz_helpers import ROOT, dotted, fuzz_settings, mutated_bytes, mutated_document
from hypothesis import event, example, given
from hypothesis import strategies as st

import firmware_sim.config as sim_config
from flightstack.config.inspection import load_calibration
from flightstack.config.mission import load_mission
from flightstack.config.robot import load_robot
from flightstack.config.stack import load_stack
from flightstack.core.validate import ConfigError

CONFIG = ROOT / "config"
# (loader, shipped file): every kind the stack reads itself
STACK_SIDE = {
    "stack": (load_stack, CONFIG / "stack.yaml"),
    "robot": (load_robot, CONFIG / "robot" / "othex.yaml"),
    "mission": (load_mission, CONFIG / "missions" / "pipe_weld.yaml"),
    "calibration": (load_calibration, CONFIG / "ec_calibration_sim.yaml"),
}
SIM_SIDE = {
    "scenario": (sim_config.load_scenario, CONFIG / "scenarios" / "nominal.yaml"),
    "scenario_extends": (sim_config.load_scenario, CONFIG / "scenarios" / "mocap_noisy.yaml"),
    "sim_robot": (sim_config.load_robot, CONFIG / "robot" / "othex.yaml"),
}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A folder with the scenarios an ``extends`` may name (the mutated file goes beside)."""
    d = tmp_path_factory.mktemp("config")
    for f in (CONFIG / "scenarios").glob("*.yaml"):
        shutil.copy(f, d / f.name)
    return d


def _write(workdir: Path, name: str, doc: Any) -> Path:
    p = workdir / f"fuzzed_{name}.yaml"
    p.write_text(yaml.safe_dump(doc, allow_unicode=True, sort_keys=False))
    return p


# ---- what "names the key" means -----------------------------------------------------------------


def _within(key: str, path: str) -> bool:
    """``key`` is ``path`` or a key inside it."""
    return key == path or key.startswith((path + ".", path + "["))


def _related(key: str, paths: list[str]) -> bool:
    """The problem is at a broken key, inside it, or at a section that holds it (cross-field
    checks are reported by the section that makes them)."""
    return any(_within(key, p) or _within(p, key) or key == "" for p in paths)


def _broken_paths(op: str, path: tuple, doc: Any) -> list[str]:
    paths = [dotted(path)]
    if op == "rename":  # the new name is an unknown key of the same section
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        paths += [dotted((*path[:-1], k)) for k in parent if isinstance(k, str)]
    if isinstance(path[-1], int):  # a list of the wrong length is reported at the list
        paths.append(dotted(path[:-1]))
    return paths


def _resolve(obj: Any, path: tuple) -> Any:
    for k in path:
        obj = obj[k] if isinstance(obj, dict | tuple | list) else getattr(obj, k)
    return obj


def _holds(loaded: Any, raw: Any) -> bool:
    """A loaded value holds the file's value: dataclass fields, tuples for lists, numbers."""
    if dataclasses.is_dataclass(loaded):
        return isinstance(raw, dict) and all(_holds(getattr(loaded, k), v) for k, v in raw.items())
    if isinstance(loaded, dict):
        return isinstance(raw, dict) and all(_holds(loaded[str(k)], v) for k, v in raw.items())
    if isinstance(loaded, tuple):
        return isinstance(raw, list) and len(raw) == len(loaded) and all(map(_holds, loaded, raw))
    return (type(loaded) is type(raw) and loaded == raw) or (
        isinstance(loaded, float) and type(raw) is int and loaded == raw
    )


def _check_stack_side(loader, p: Path, op: str, path: tuple, doc: Any) -> None:
    try:
        loaded = loader(p)
    except ConfigError as e:
        assert e.issues, "a ConfigError lists its problems"
        for issue in e.issues:
            assert issue.file == str(p), issue
        keys = [i.key for i in e.issues]
        assert any(_related(k, _broken_paths(op, path, doc)) for k in keys), (op, path, keys)
        event(f"{op}: refused")
        return
    event(f"{op}: loaded")
    if loader is load_calibration:  # not a 1:1 dataclass of the file; accepted is enough
        return
    raw_parent = {k: v for k, v in doc.items() if k != "kind"}  # the loaders strip it
    for k in path[:-1]:
        raw_parent = raw_parent[k]
    parent = _resolve(loaded, path[:-1])
    if op == "delete" and dataclasses.is_dataclass(parent):
        # the key had a documented default, and it is what was loaded
        f = {f.name: f for f in dataclasses.fields(parent)}[path[-1]]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        assert getattr(parent, path[-1]) == default
    else:  # a value swapped in, or an entry of a list or a free-key mapping changed
        assert _holds(parent, raw_parent), (op, path, raw_parent)


# ---- stack side ---------------------------------------------------------------------------------


DOCS = {name: yaml.safe_load(path.read_text()) for name, (_, path) in STACK_SIDE.items()}
RAW = {name: path.read_bytes() for name, (_, path) in STACK_SIDE.items()}


@pytest.mark.parametrize("name", sorted(STACK_SIDE))
def test_shipped_files_load(name):
    loader, path = STACK_SIDE[name]
    assert loader(path) is not None


def _stack_side_mutations(name: str, n: int):
    loader, _ = STACK_SIDE[name]

    @fuzz_settings(n)
    @given(mutation=mutated_document(DOCS[name]))
    def run(workdir, mutation):
        doc, op, path = mutation
        _check_stack_side(loader, _write(workdir, name, doc), op, path, doc)

    return run


def _stack_side_bytes(name: str, n: int):
    loader, _ = STACK_SIDE[name]

    @fuzz_settings(n)
    @given(raw=st.binary(max_size=300) | mutated_bytes(RAW[name], max_ops=3))
    @example(raw=b"\xff\xfe" + RAW[name])  # not UTF-8
    def run(workdir, raw):
        p = workdir / f"raw_{name}.yaml"
        p.write_bytes(raw)
        try:
            loader(p)
        except ConfigError as e:
            assert e.issues and all(i.file == str(p) for i in e.issues)
            assert str(p) in str(e)

    return run


test_stack_yaml_mutations = _stack_side_mutations("stack", 90)
test_robot_yaml_mutations = _stack_side_mutations("robot", 100)
test_mission_yaml_mutations = _stack_side_mutations("mission", 100)
test_calibration_yaml_mutations = _stack_side_mutations("calibration", 60)
test_stack_yaml_bytes = _stack_side_bytes("stack", 40)
test_robot_yaml_bytes = _stack_side_bytes("robot", 30)
test_mission_yaml_bytes = _stack_side_bytes("mission", 30)
test_calibration_yaml_bytes = _stack_side_bytes("calibration", 30)


@pytest.mark.parametrize(
    "text, where",
    [
        ("executive:\n  base_hz: 1" + "0" * 400 + "\n", "executive.base_hz"),  # not a float
        ("[" * 5000, ""),  # nested deeper than the YAML parser's recursion
    ],
)
def test_stack_side_pathological_yaml(workdir, text, where):
    p = workdir / "pathological.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_stack(p)
    assert any(i.file == str(p) and i.key.startswith(where) for i in e.value.issues)


# ---- simulator side -----------------------------------------------------------------------------


def _check_sim_side(loader, p: Path, op: str, path: tuple, doc: Any) -> None:
    try:
        loader(p)
    except sim_config.SimConfigError as e:
        assert e.problems
        keys = []
        for problem in e.problems:
            assert problem.startswith(f"{p}: ") or problem.startswith(f"{p.parent}"), problem
            keys.append(problem[len(f"{p}: ") :].split(": ")[0].replace("<root>", ""))
        # an `extends` problem is reported by the file it names (a sibling of this one)
        if path[0] == "extends":  # another base, or none: any key of the file may break
            return
        assert any(_related(k, _broken_paths(op, path, doc)) for k in keys), (op, path, keys)


def _sim_side_test(name: str, n: int):
    loader, shipped = SIM_SIDE[name]

    @fuzz_settings(n)
    @given(data=st.data())
    def run(workdir, data):
        doc0 = yaml.safe_load(shipped.read_text())
        doc, op, path = data.draw(mutated_document(doc0), label="mutation")
        _check_sim_side(loader, _write(workdir, name, doc), op, path, doc)

    return run


test_scenario_mutations = _sim_side_test("scenario", 80)
test_scenario_extends_mutations = _sim_side_test("scenario_extends", 40)
test_sim_robot_mutations = _sim_side_test("sim_robot", 60)


@fuzz_settings(40)
@given(name=st.sampled_from(sorted(SIM_SIDE)), data=st.data())
def test_sim_side_random_and_mutated_bytes(workdir, name, data):
    loader, shipped = SIM_SIDE[name]
    raw = data.draw(st.binary(max_size=200) | mutated_bytes(shipped.read_bytes(), 3), label="raw")
    p = workdir / f"raw_{name}.yaml"
    p.write_bytes(raw)
    try:
        loader(p)
    except sim_config.SimConfigError as e:
        assert e.problems and all(str(p) in pr for pr in e.problems)


@pytest.mark.parametrize(
    "extends", ["../nominal", "a\0b", "nominal/x", 5, "missing", "mocap_noisy_loop"]
)
def test_scenario_extends_names_only_a_sibling(workdir, extends):
    loop = workdir / "mocap_noisy_loop.yaml"
    loop.write_text("kind: scenario\nextends: mocap_noisy_loop\n")
    p = _write(workdir, "extends", {"kind": "scenario", "extends": extends})
    with pytest.raises(sim_config.SimConfigError) as e:
        sim_config.load_scenario(p)
    assert all(str(workdir) in pr for pr in e.value.problems), e.value.problems
