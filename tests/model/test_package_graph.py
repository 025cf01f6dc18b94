"""The subpackages of flightstack import each other without a cycle, and the model imports
none of them (it is the one place the robot's math lives; everything else builds on it)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "flightstack"


def _unit(path: Path) -> str:
    """The subpackage (or top-level module) of flightstack a file belongs to."""
    parts = path.relative_to(PACKAGE).parts
    return parts[0] if len(parts) > 1 else parts[0].removesuffix(".py")


def _imported_units(path: Path) -> set[str]:
    """The flightstack units a file imports (relative and absolute imports, any depth)."""
    module = ["flightstack", *path.relative_to(PACKAGE).with_suffix("").parts]
    if module[-1] == "__init__":
        module = module[:-1]
    package = module if path.name == "__init__.py" else module[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = base + (node.module.split(".") if node.module else [])
            else:
                name = (node.module or "").split(".")
            if name[0] != "flightstack":
                continue
            if len(name) > 1:
                out.add(name[1])
            else:  # from flightstack import x
                out.update(a.name for a in node.names)
        elif isinstance(node, ast.Import):
            for a in node.names:
                name = a.name.split(".")
                if name[0] == "flightstack" and len(name) > 1:
                    out.add(name[1])
    return out


def import_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        unit = _unit(path)
        graph.setdefault(unit, set()).update(_imported_units(path) - {unit})
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as a path ``[a, b, ..., a]``, or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(u: str) -> list[str] | None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, ())):
            if state.get(v) == 1:
                return [*stack[stack.index(v) :], v]
            if v not in state and (found := visit(v)):
                return found
        stack.pop()
        state[u] = 2
        return None

    for u in sorted(graph):
        if u not in state and (found := visit(u)):
            return found
    return None


def test_the_graph_is_read_from_the_sources():
    g = import_graph()
    assert {"model", "control", "planning", "estimation", "reference", "core"} <= set(g)
    assert "model" in g["control"] and "model" in g["planning"]  # the parser sees imports


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_subpackages_import_each_other_without_a_cycle():
    assert _cycle(import_graph()) is None


def test_the_model_imports_nothing_else_of_flightstack():
    g = import_graph()
    assert g["model"] == set(), f"flightstack.model imports {sorted(g['model'])}"
    assert not g["model"] & {"control", "planning", "estimation", "reference"}
