"""Parameters applied live: the controller's gains and the EC thresholds, set from the GCS.

The :class:`~.params.ParameterStore` calls a subscriber with each accepted ``(path, value)``
(range checked against the config schema). Here a subscriber makes the new configuration
section (the frozen config with that one leaf replaced, so its cross-field checks run again),
derives what the running task uses from it exactly as at start-up, and hands it over whole:

- ``control.position``, ``control.attitude``, ``control.arm`` → :func:`control_params` →
  the controller task's :meth:`~flightstack.tasks.controller.ControllerTask.set_params` (in
  force from its next cycle, every gain and derived bound at once) and the arm law of the
  ``arm_control`` task (a new :class:`~flightstack.control.arm.ArmJointLaw`, stateless,
  replaced between two of its runs);
- ``inspection.thresholds`` → :class:`~flightstack.inspection.features.Thresholds`, checked
  against the calibration in use (as at start-up: a threshold the calibration was not checked
  for is refused with the reason) → the ``ec`` task's
  :meth:`~flightstack.tasks.ec_features.EcFeaturesTask.set_thresholds` (from its next run).

Why whole objects, handed over: a vector gain is three parameters that the ground station sets
one by one, but each accepted set is one new parameter object that the task swaps in at the
start of a cycle, so a cycle never runs with part of a set applied. The subscribers run on
the executive's thread (inside the gcs task's run); the hand-over does not depend on it.

A section is live only if its task runs in this daemon: without a controller the control gains
stay read-only (:meth:`ParameterStore.set` refuses them), as accepting a gain that nothing
applies would tell the operator a lie.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

from ..control.arm import ArmJointLaw
from ..control.params import control_params
from ..inspection import limits_from, thresholds_from
from .params import Number, ParameterRejected, ParameterStore

CONTROL_SECTIONS = ("control.position", "control.attitude", "control.arm")
EC_SECTION = "inspection.thresholds"
_TOKEN = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def replaced(cfg: Any, path: str, value: Number) -> Any:
    """A copy of the frozen config tree ``cfg`` with the leaf at ``path`` set to ``value``
    (``control.position.kp_n_per_m[1]``); the dataclasses' own checks run again (ValueError)."""
    tokens: list[str | int] = []
    pos = 0
    while pos < len(path):
        m = _TOKEN.match(path, pos)
        if m is None:
            raise ValueError(f"{path}: not a config path")
        tokens.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    return _set(cfg, tokens, value, path)


def _set(node: Any, tokens: list[str | int], value: Any, path: str) -> Any:
    if not tokens:
        return value
    head, rest = tokens[0], tokens[1:]
    if isinstance(head, int) and isinstance(node, tuple) and head < len(node):
        return (*node[:head], _set(node[head], rest, value, path), *node[head + 1 :])
    if isinstance(head, str) and dataclasses.is_dataclass(node) and hasattr(node, head):
        return dataclasses.replace(node, **{head: _set(getattr(node, head), rest, value, path)})
    if isinstance(head, str) and isinstance(node, dict) and head in node:
        return {**node, head: _set(node[head], rest, value, path)}
    raise ValueError(f"{path}: no such key in the configuration")


class LiveParameters:
    """Subscribes the sections that the given running tasks apply (module docstring)."""

    def __init__(self, store: ParameterStore, cfg: Any, model: Any = None):
        self.store = store
        self.cfg = cfg  # the configuration in force (the store's values)
        self.model = model
        self.controller = None
        self.arm_control = None
        self.ec = None
        self.applied = 0

    def control(self, controller=None, arm_control=None) -> None:
        """Control gains live: ``controller`` (``set_params``), ``arm_control`` (``law``)."""
        self.controller, self.arm_control = controller, arm_control
        if controller is not None:
            for section in ("control.position", "control.attitude"):
                self.store.subscribe(section, self._on_control)
        if arm_control is not None:
            if self.model is None:
                raise ValueError("live arm gains need the robot model")
            self.store.subscribe("control.arm", self._on_control)

    def inspection(self, ec) -> None:
        """EC thresholds live: ``ec`` (``set_thresholds``, ``calibration``)."""
        self.ec = ec
        self.store.subscribe(EC_SECTION, self._on_thresholds)

    def _new_cfg(self, path: str, value: Number) -> Any:
        try:
            return replaced(self.cfg, path, value)
        except (ValueError, TypeError) as e:
            raise ParameterRejected(f"{path}: {e}") from None

    def _on_control(self, path: str, value: Number) -> None:
        cfg = self._new_cfg(path, value)
        params = control_params(cfg.control)
        if self.controller is not None:
            self.controller.set_params(params)
        if self.arm_control is not None and path.startswith("control.arm"):
            self.arm_control.law = ArmJointLaw.from_model(params.arm, self.model)
        self.cfg = cfg
        self.applied += 1

    def _on_thresholds(self, path: str, value: Number) -> None:
        cfg = self._new_cfg(path, value)
        try:
            thr = thresholds_from(cfg.inspection.thresholds)
            self.ec.calibration.validate_for(thr, limits_from(cfg.inspection.calibration))
        except ValueError as e:  # CalibrationError included
            raise ParameterRejected(f"{path}: {e}") from None
        self.ec.set_thresholds(thr)
        self.cfg = cfg
        self.applied += 1
