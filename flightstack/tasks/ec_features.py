"""The ``ec`` task: every EC sample's lift-off and weld features and decisions.

Reads ``ec/raw`` as a queue (no sample is lost between runs, up to ``raw_queue_depth``; the
bus counts what a full queue drops) and publishes one ``ec/features`` per raw sample, with the
raw sample's ``t_sample_s``, computed on the unfiltered DC-coupled signal with a calibration
loaded at start-up (:mod:`flightstack.inspection.features`).

A sample whose instrument status says over-range, probe disconnected or settling is not a
measurement: it is published with ``w_l = w_w = NaN``, not in contact, not on the weld, and
counted in :attr:`EcFeaturesTask.invalid` (``ec/features`` has no status field; the overrun
bit only says samples were lost *before* this one, which stays valid).

``params/set`` under ``inspection.thresholds`` (the ground station) gives new thresholds,
checked against the calibration in use as at start-up, from the next run on
(:mod:`flightstack.tasks.live_params`).
"""

from __future__ import annotations

import math

from ..config.inspection import InspectionConfig, load_checked_calibration
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import EcFeatures, EcRaw, Event, ParameterUpdate
from ..inspection import limits_from
from ..inspection.calibration import Calibration
from ..inspection.features import FeatureExtractor, Thresholds, thresholds_from
from .live_params import SectionUpdates

OVERRANGE, DISCONNECTED, SETTLING = 0x01, 0x02, 0x04  # EC instrument status bits
INVALID_STATUS = OVERRANGE | DISCONNECTED | SETTLING
_NAN = math.nan


class EcFeaturesTask(Task):
    name = "ec"
    inputs = ("ec/raw",)
    requests = ("params/set",)
    outputs = ("ec/features", "events")

    def __init__(
        self,
        timing: TaskTiming,
        calibration: Calibration,
        thresholds: Thresholds,
        raw_queue_depth: int,
        name: str | None = None,
        cfg: InspectionConfig | None = None,
    ):
        """``cfg``: the section the thresholds came from (None: none are set live)."""
        super().__init__(timing, name)
        self.live = SectionUpdates("inspection", cfg, ("inspection.thresholds",)) if cfg else None
        self.calibration = calibration
        self.thresholds = thresholds
        self.depth = raw_queue_depth
        self._fx = FeatureExtractor(calibration, thresholds)
        self._new_thresholds: Thresholds | None = None  # from the ground station
        self.samples = 0  # raw samples processed
        self.invalid = 0  # of which invalid (instrument status)

    def setup(self, bus: TaskBus) -> None:
        self.q_raw = bus.queue("ec/raw", self.depth, EcRaw)
        self.pub = bus.publisher("ec/features", EcFeatures)
        self.pub_event = bus.publisher("events", Event)
        self.q_params = bus.queue("params/set", 64, ParameterUpdate)

    def _thresholds_of(self, cfg: InspectionConfig) -> Thresholds:
        thr = thresholds_from(cfg.thresholds)
        self.calibration.validate_for(thr, limits_from(cfg.calibration))  # CalibrationError
        return thr

    def _take_params(self, t_s: float) -> None:
        ups = self.q_params.drain()
        if not ups or self.live is None:
            return
        thr, errors = self.live.take(ups, self._thresholds_of)
        for e in errors:
            self.pub_event.publish(
                Event(t_s, t_s, severity=Event.WARNING, source=self.name, text=e[:96])
            )
        if thr is not None:
            self.set_thresholds(thr)

    def set_thresholds(self, thresholds: Thresholds) -> None:
        """New thresholds (ground station), checked by the caller: from the next run on."""
        self._new_thresholds = thresholds

    def step(self, t_s: float) -> None:
        self._take_params(t_s)
        if self._new_thresholds is not None:
            self.thresholds, self._new_thresholds = self._new_thresholds, None
            self._fx = FeatureExtractor(self.calibration, self.thresholds)
        sample, publish = self._fx.sample, self.pub.publish
        for m in self.q_raw.drain():
            self.samples += 1
            if m.status & INVALID_STATUS:
                self.invalid += 1
                w_l, w_w, contact, weld = _NAN, _NAN, False, False
            else:
                w_l, w_w, contact, weld = sample(m.w_re, m.w_im)
            publish(EcFeatures(t_s, m.t_sample_s, w_l=w_l, w_w=w_w, contact=contact, weld=weld))


def make_ec_features_task(timing: TaskTiming, cfg: InspectionConfig) -> EcFeaturesTask:
    """The task from the ``inspection`` config section: loads and checks the calibration
    file (a :class:`~flightstack.core.validate.ConfigError` names it if it is bad)."""
    cal = load_checked_calibration(cfg.calibration_file, cfg)
    return EcFeaturesTask(
        timing, cal, thresholds_from(cfg.thresholds), cfg.raw_queue_depth, cfg=cfg
    )
