"""The inspection analysis of a flight log: decisions, the weld map, the error against truth.

Inputs, from the log (:mod:`.logsource`): ``ec/raw`` (the instrument's samples), ``ec/features``
(the onboard decisions; recomputed from ``ec/raw`` with the calibration when absent), ``ee``
(the end-effector estimate), optionally ``ref`` and ``state`` (the figures), ``truth`` and
``meta['truth']['weld_plane']`` (simulation). The inspection section (thresholds, weld-map
parameters), the calibration and the survey (the pipe whose coordinates the weld map is in:
the mission file's, ``meta['survey']``, :func:`site_survey`) come from the log's ``meta``
unless given.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flightstack.config.inspection import (
    SITE_KEYS,
    InspectionConfig,
    calibration_from_mapping,
    inspection_from_mapping,
    load_calibration,
    load_inspection,
)
from flightstack.config.mission import (
    SurveyRecord,
    load_mission,
    survey_from_mapping,
    survey_record,
)
from flightstack.estimation.health import UNHEALTHY, Flag
from flightstack.inspection import (
    Calibration,
    PipeSurvey,
    Thresholds,
    WeldError,
    WeldLine,
    WeldMapError,
    WeldPlane,
    WeldPoints,
    classify,
    contact_points_W,
    features,
    fit_weld_line,
    interpolate_poses,
    pipe_coordinates,
    pipe_survey,
    scanned_arc,
    thresholds_from,
    weld_line_error,
    weld_map_params,
    weld_points,
)

from .logsource import LogFormatError, LogSource

# End-effector estimates not used for positions: the vehicle state is unhealthy, or the tip
# is rigid kinematics only (no end-effector MoCap yet, or none for too long).
EE_UNUSABLE = int(UNHEALTHY | Flag.EE_NOT_INITIALISED | Flag.EE_STALE)


@dataclass(eq=False)
class InspectionAnalysis:
    log_name: str
    cfg: InspectionConfig
    site: SurveyRecord  # the survey as recorded (mission file, pipe, site)
    survey: PipeSurvey
    thresholds: Thresholds
    calibration: Calibration | None
    features_from: str  # "log" (onboard ec/features) or "recomputed"
    t_ec: np.ndarray  # EC sample times
    w: np.ndarray | None  # raw complex samples (None if the log has no ec/raw)
    w_l: np.ndarray
    w_w: np.ndarray
    contact: np.ndarray
    weld: np.ndarray
    path_valid: np.ndarray  # EC samples with a pose estimate around them
    path_p_W: np.ndarray  # (N, 3) probe contact point on the surveyed surface
    path_E_W: np.ndarray  # (N, 3) the end-effector estimate itself
    path_axial_m: np.ndarray
    path_angle_rad: np.ndarray
    n_ee_unusable: int  # end-effector estimates left out (flags, see EE_UNUSABLE)
    points: WeldPoints
    line: WeldLine | None
    line_problem: str  # why there is no line ("" if there is one)
    arc: tuple[float, float] | None  # scanned arc (contact), rad
    truth: WeldPlane | None
    error: WeldError | None


def inspection_settings(
    source: LogSource, config_path: Path | None, calibration_path: Path | None
) -> tuple[InspectionConfig, Calibration | None]:
    """The inspection section and calibration: given files first, else the log's meta."""
    if config_path is not None:
        cfg = load_inspection(config_path)
    elif "inspection" in source.meta:
        section = source.meta["inspection"]
        if isinstance(section, dict):  # a log from before the site moved to the mission file
            section = {k: v for k, v in section.items() if k not in SITE_KEYS}
        cfg = inspection_from_mapping(section, f"{source.name}: meta.inspection")
    else:
        raise LogFormatError(
            f"{source.name}: the log carries no inspection section; pass --config with one"
        )
    if calibration_path is not None:
        cal = load_calibration(calibration_path)
    elif "calibration" in source.meta:
        cal = calibration_from_mapping(
            source.meta["calibration"], f"{source.name}: meta.calibration"
        )
    elif Path(cfg.calibration_file).exists():
        cal = load_calibration(cfg.calibration_file)
    else:
        cal = None
    return cfg, cal


def site_survey(source: LogSource, mission_path: Path | None = None) -> SurveyRecord:
    """The survey the weld map's coordinates are taken in: the pipe of the mission file given,
    else of the log's ``meta['survey']`` (the mission file the run flew, as the logger kept
    it). Raises :class:`LogFormatError` for a log without one, ConfigError for a bad one."""
    if mission_path is not None:
        return survey_from_mapping(
            survey_record(load_mission(mission_path), mission_path), str(mission_path)
        )
    if "survey" in source.meta:
        return survey_from_mapping(source.meta["survey"], f"{source.name}: meta.survey")
    raise LogFormatError(
        f"{source.name}: the log carries no survey (the mission file's pipe, logged by a "
        "daemon that runs the mission task); pass --mission with the mission file it flew"
    )


def _truth_plane(source: LogSource) -> WeldPlane | None:
    t = source.meta.get("truth", {}).get("weld_plane")
    if t is None:
        return None
    return WeldPlane(np.asarray(t["point_W_m"], float), np.asarray(t["normal_W"], float))


def _decisions(source: LogSource, cal: Calibration | None, thr: Thresholds):
    raw = source.topic("ec/raw") if source.has("ec/raw") else None
    w = None if raw is None else raw["w_re"] + 1j * raw["w_im"]
    if source.has("ec/features"):
        f = source.topic("ec/features")
        t, w_l, w_w = f["t_sample_s"], f["w_l"], f["w_w"]
        if w is not None and raw["t_sample_s"].shape != t.shape:
            w = None  # not one feature per raw sample: the raw plot is skipped
        return t, w, w_l, w_w, f["contact"].astype(bool), f["weld"].astype(bool), "log"
    if raw is None:
        raise LogFormatError(f"{source.name}: neither ec/features nor ec/raw in the log")
    if cal is None:
        raise LogFormatError(
            f"{source.name}: no ec/features in the log and no calibration to compute them; "
            "pass --calibration"
        )
    w_l, w_w = features(cal, w)
    bad = (raw["status"].astype(int) & 0x07) != 0
    w_l, w_w = np.where(bad, np.nan, w_l), np.where(bad, np.nan, w_w)
    contact, weld = classify(w_l, w_w, thr)
    return raw["t_sample_s"], w, w_l, w_w, contact, weld, "recomputed"


def analyze_inspection(
    source: LogSource,
    cfg: InspectionConfig,
    cal: Calibration | None,
    site: SurveyRecord | None = None,
) -> InspectionAnalysis:
    """The analysis; ``site`` None: the log's own survey (:func:`site_survey`)."""
    site = site_survey(source) if site is None else site
    thr = thresholds_from(cfg.thresholds)
    survey = pipe_survey(site.pipe)
    params = weld_map_params(cfg.weld_map)
    t, w, w_l, w_w, contact, weld, origin = _decisions(source, cal, thr)
    order = np.argsort(t, kind="stable")
    t, w_l, w_w, contact, weld = t[order], w_l[order], w_w[order], contact[order], weld[order]
    w = None if w is None else w[order]
    ee = source.topic("ee")
    usable = np.ones(ee["t_sample_s"].size, bool)
    if "flags" in ee:
        usable = (np.asarray(ee["flags"]).astype(np.int64) & EE_UNUSABLE) == 0
    t_ee, p_ee, q_ee = ee["t_sample_s"][usable], ee["p_W_E"][usable], ee["q_W_E"][usable]
    p, z, valid = interpolate_poses(t, t_ee, p_ee, q_ee, params.max_pose_gap_s)
    path = np.full((t.size, 3), np.nan)
    if valid.any():
        path[valid] = contact_points_W(survey, p[valid], z[valid])
    s, th = pipe_coordinates(survey, path)
    pts = weld_points(t, w_l, w_w, weld, t_ee, p_ee, q_ee, survey, params)
    truth = _truth_plane(source)
    line, problem, arc, err = None, "", None, None
    try:
        arc = scanned_arc(th[contact & valid])
        line = fit_weld_line(pts, params)
        if truth is not None:
            err = weld_line_error(line, truth, survey, arc)
    except WeldMapError as e:
        problem = str(e)
    return InspectionAnalysis(
        log_name=source.name,
        cfg=cfg,
        site=site,
        survey=survey,
        thresholds=thr,
        calibration=cal,
        features_from=origin,
        t_ec=t,
        w=w,
        w_l=w_l,
        w_w=w_w,
        contact=contact,
        weld=weld,
        path_valid=valid,
        path_p_W=path,
        path_E_W=np.where(valid[:, None], p, np.nan),
        path_axial_m=s,
        path_angle_rad=th,
        n_ee_unusable=int((~usable).sum()),
        points=pts,
        line=line,
        line_problem=problem,
        arc=arc,
        truth=truth,
        error=err,
    )
