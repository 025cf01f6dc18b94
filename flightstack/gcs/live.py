"""Parameters applied live: the controller's gains and the EC thresholds, set from the GCS.

The :class:`~.params.ParameterStore` calls a subscriber with each accepted ``(path, value)``
(range checked against the config schema). Here a subscriber makes the new configuration
(the frozen config with that one leaf replaced, so its cross-field checks run again) and
derives from it what the running task would use, exactly as at start-up, to check it:

- ``control.position``, ``control.attitude``, ``control.arm`` → :func:`control_params`
  (and for ``control.arm`` the arm law, :class:`~flightstack.control.arm.ArmJointLaw`);
- ``inspection.thresholds`` → :class:`~flightstack.inspection.features.Thresholds`,
  checked against the calibration the ``ec`` task loads (as at start-up: a threshold the
  calibration was not checked for is refused with the reason).

A value that passes goes into :attr:`LiveParameters.outbox`, which the ground-station task
publishes on ``params/set`` in the same run; a refusal raises ParameterRejected (the
operator is told, nothing is sent). The tasks that apply a section (controller,
arm_control, ec) take the update from the bus at their next run and derive the same
objects again (:mod:`flightstack.tasks.live_params`): a vector gain is three parameters that
the ground station sets one by one, each accepted set a message, and a task swaps in what a
run's messages give at the start of that run, never part of a set.

A section is live only if its task runs in this daemon (``tasks``): without a controller the
control gains stay read-only (:meth:`ParameterStore.set` refuses them), as accepting a gain
that nothing applies would tell the operator a lie.
"""

from __future__ import annotations

from typing import Any

from ..control.arm import ArmJointLaw
from ..control.params import control_params
from ..core.validate import replaced
from ..inspection import limits_from, thresholds_from
from .params import Number, ParameterRejected, ParameterStore

PATH_MAX = 64  # ParameterUpdate.path

CONTROL_SECTIONS = ("control.position", "control.attitude", "control.arm")
EC_SECTION = "inspection.thresholds"


class LiveParameters:
    """Subscribes the sections that the tasks of this daemon apply (module docstring)."""

    def __init__(self, store: ParameterStore, cfg: Any, model: Any = None):
        self.store = store
        self.cfg = cfg  # the configuration in force (the store's values)
        self.model = model
        self.calibration = None  # the ec task's, for checking thresholds
        self.outbox: list[tuple[str, Number]] = []  # accepted, to publish on params/set
        self.applied = 0

    def control(self, controller: bool = False, arm_control: bool = False) -> None:
        """Control gains live: position and attitude if a ``controller`` runs, the arm's
        if an ``arm_control`` does."""
        if controller:
            for section in ("control.position", "control.attitude"):
                self.store.subscribe(section, self._on_control)
        if arm_control:
            if self.model is None:
                raise ValueError("live arm gains need the robot model")
            self.store.subscribe("control.arm", self._on_control)

    def inspection(self, calibration) -> None:
        """EC thresholds live, checked against ``calibration`` (the ec task's)."""
        self.calibration = calibration
        self.store.subscribe(EC_SECTION, self._on_thresholds)

    def _new_cfg(self, path: str, value: Number) -> Any:
        if len(path.encode()) > PATH_MAX:
            raise ParameterRejected(f"{path}: longer than {PATH_MAX} bytes (params/set)")
        try:
            return replaced(self.cfg, path, value)
        except (ValueError, TypeError) as e:
            raise ParameterRejected(f"{path}: {e}") from None

    def _send(self, cfg: Any, path: str, value: Number) -> None:
        self.outbox.append((path, value))
        self.cfg = cfg
        self.applied += 1

    def _on_control(self, path: str, value: Number) -> None:
        cfg = self._new_cfg(path, value)
        try:
            params = control_params(cfg.control)
            if path.startswith("control.arm"):
                ArmJointLaw.from_model(params.arm, self.model)
        except ValueError as e:
            raise ParameterRejected(f"{path}: {e}") from None
        self._send(cfg, path, value)

    def _on_thresholds(self, path: str, value: Number) -> None:
        cfg = self._new_cfg(path, value)
        try:
            thr = thresholds_from(cfg.inspection.thresholds)
            self.calibration.validate_for(thr, limits_from(cfg.inspection.calibration))
        except ValueError as e:  # CalibrationError included
            raise ParameterRejected(f"{path}: {e}") from None
        self._send(cfg, path, value)
