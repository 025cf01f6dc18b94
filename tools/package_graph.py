#!/usr/bin/env python3
"""Print the packages of the checkout and their imports, read from every import statement.

The units are flightstack's subpackages (``drivers/arm`` and ``drivers/tk3`` apart from the
rest of ``drivers``) and top-level modules, and the packages othex_ground and firmware_sim.
Inside flightstack each unit is printed on the layer of its longest import chain, so every
arrow points down.
README.md's "Architecture" picture is this output.

    python tools/package_graph.py
"""

from __future__ import annotations

import argparse
import ast
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("flightstack", "othex_ground", "firmware_sim")
WIDTH = 94  # characters of a line of the picture
SPLIT = ("drivers",)  # subpackages whose own subpackages are units of their own


def unit_of(module: str) -> str | None:
    """The unit a dotted module name belongs to (None: not one of ours)."""
    parts = module.split(".")
    if parts[0] not in PACKAGES:
        return None
    if parts[0] != "flightstack":
        return parts[0]
    if len(parts) == 1:
        return "flightstack"
    sub = ROOT / "flightstack" / "/".join(parts[1:3])
    if parts[1] in SPLIT and len(parts) > 2 and sub.is_dir():
        return f"{parts[1]}/{parts[2]}"
    return parts[1]


def imported(path: Path) -> set[str]:
    """Dotted names of what one file imports (relative imports resolved, any depth)."""
    rel = path.relative_to(ROOT).with_suffix("").parts
    module = list(rel[:-1]) if rel[-1] == "__init__" else list(rel)
    package = module if path.name == "__init__.py" else module[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join(base + (node.module.split(".") if node.module else []))
            else:
                name = node.module or ""
            if node.module is None or name in PACKAGES:  # from . import x / from pkg import x
                out.update(f"{name}.{a.name}" for a in node.names)
            else:
                out.add(name)
    return out


def graph() -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(
                ".__init__"
            )
            src = unit_of(module) if pkg == "flightstack" else pkg
            targets = {unit_of(n) for n in imported(path)} - {None, src}
            if pkg != "flightstack":  # the other packages: which flightstack units they use
                targets = {t if t in PACKAGES else f"flightstack.{t}" for t in targets}
            edges.setdefault(src, set()).update(targets)  # type: ignore[arg-type]
    return edges


def layers(edges: dict[str, set[str]], units: list[str]) -> dict[str, int]:
    depth: dict[str, int] = {}

    def d(u: str, seen: tuple[str, ...] = ()) -> int:
        if u in seen:
            raise SystemExit(f"import cycle: {' -> '.join((*seen, u))}")
        if u not in depth:
            below = [d(v, (*seen, u)) for v in edges.get(u, ()) if v in units]
            depth[u] = 1 + max(below, default=-1)
        return depth[u]

    for u in units:
        d(u)
    return depth


def picture() -> str:
    edges = graph()
    fs = sorted(u for u in edges if u not in PACKAGES or u == "flightstack")
    fs = [u for u in fs if u != "flightstack"]
    depth = layers(edges, fs)
    top = max(depth.values())
    lines = ["layer  unit ──> the units it imports"]
    for level in range(top, -1, -1):
        units = sorted((u for u in fs if depth[u] == level), key=lambda u: (-len(edges[u]), u))
        for i, u in enumerate(units):
            lead = f"  {level}    " if i == 0 else "       "
            targets = sorted(edges[u], key=lambda v: (-depth[v], v))
            head = f"{lead}{u} ──> " if targets else f"{lead}{u}"
            lines += textwrap.wrap(
                " ".join(targets), WIDTH, initial_indent=head, subsequent_indent=" " * len(head)
            ) or [head]
    for pkg in ("othex_ground", "firmware_sim"):
        used = sorted(t.removeprefix("flightstack.") for t in edges.get(pkg, ()) - {pkg})
        lines.append(f"{pkg} ──> " + (" ".join(used) if used else "nothing of the others"))
    return "\n".join(lines)


def main() -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    print(picture())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
