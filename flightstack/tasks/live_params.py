"""A task's side of the parameters set at run time: ``params/set`` into its config section.

A task that applies a section live (the controller and the arm law: ``control.position``,
``control.attitude``, ``control.arm``; the ``ec`` task: ``inspection.thresholds``) keeps the
section it was built from, reads ``params/set`` (declared in its ``requests``), and at the
start of a run takes every update under its prefixes in the order sent, each on the section as
the previous ones left it: the key's range is checked, then the leaf replaced
(:func:`flightstack.core.validate.replaced`: the dataclasses' checks run again). What the task
runs is derived after each (the check) and the last is swapped in: a cycle never runs with part
of a run's updates applied. An update that does not apply (not a path of the section, refused
by a check) changes nothing and is returned as an error for the task's event; the sender (the
ground-station link) has checked the same things before it accepted the value, so this is a
message from something else.
"""

from __future__ import annotations

from typing import Any

from ..core.msgs import ParameterUpdate
from ..core.validate import replaced
from ..gcs.params import flatten


class SectionUpdates:
    """The section ``root`` (``"control"``) of the config, updated from ``params/set``."""

    def __init__(self, root: str, section: Any, prefixes: tuple[str, ...]):
        self.root = root
        self.section = section
        self.prefixes = prefixes
        self.specs = {spec.path: spec for spec, _ in flatten(section, root)}  # unit, range
        self.applied = 0

    def wants(self, path: str) -> bool:
        return any(path == p or path.startswith((p + ".", p + "[")) for p in self.prefixes)

    def take(self, updates: list[ParameterUpdate], derive) -> tuple[Any, list[str]]:
        """``(derive(new section), errors)``, or ``(None, errors)`` if no update applied;
        ``derive(section)`` builds what the task runs (ValueError: the update is refused)."""
        section, derived, errors = self.section, None, []
        for u in updates:
            if not self.wants(u.path):
                continue
            try:
                spec = self.specs.get(u.path)
                if spec is None:
                    raise ValueError("no such parameter")
                value = spec.check(u.value)  # the schema's range (ParameterError)
                new = replaced(section, u.path[len(self.root) + 1 :], value)
                derived = derive(new)
            except (ValueError, TypeError) as e:
                errors.append(f"{u.path} = {u.value:g} refused: {e}")
                continue
            section = new
            self.applied += 1
        self.section = section
        return derived, errors
