"""What ``flightstack analyze`` writes: ``weld_map.json``, ``weld_points.csv``, ``report.md``."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from flightstack.inspection import clock_hours, surface_point_W

from .weld_report import InspectionAnalysis

CONVENTIONS = (
    "Frame W: world, z up. Pipe frame P (from the survey): origin at the pipe's centre on its "
    "axis, x_P along the axis, R_W_P = Rz(axis_yaw) Ry(axis_pitch). axial_m: x_P, from the "
    "pipe's centre. angle: atan2(y_P, z_P), 0 on the top (+z_P), positive towards +y_P "
    "(anticlockwise seen looking along +x_P). clock_h: seen looking along +x_P, 12 o'clock on "
    "the top, clockwise (3 o'clock is -y_P, 9 o'clock +y_P). Positions are the probe's "
    "contact point on the surveyed surface (the end-effector estimate taken back along the "
    "probe axis). Calibrated units (cal): 1/100 of the probe's air-to-contact lift-off span."
)


def _f(x) -> float | None:
    x = float(x)
    return None if not math.isfinite(x) else x


def line_samples(a: InspectionAnalysis, n: int = 9) -> list[dict]:
    """The fitted weld line at ``n`` angles over the scanned arc, in W and pipe coordinates."""
    line, arc = a.line, a.arc
    if line is None or arc is None:
        return []
    th = np.linspace(arc[0], arc[1], n)
    s = line.axial_at(th)
    sd = line.axial_std_at(th)
    p = surface_point_W(a.survey, s, th)
    out = []
    for k in range(n):
        out.append(
            {
                "angle_deg": _f(np.degrees(th[k])),
                "clock_h": _f(clock_hours(th[k])),
                "axial_m": _f(s[k]),
                "axial_std_m": _f(sd[k]),
                "p_W_m": [_f(v) for v in p[k]],
            }
        )
    return out


def weld_map(a: InspectionAnalysis) -> dict:
    pts, line, cal = a.points, a.line, a.calibration
    out: dict = {
        "log": a.log_name,
        "conventions": CONVENTIONS,
        "survey": {
            "mission_file": a.site.mission_file,
            "mission": a.site.mission,
            "center_W_m": list(a.site.pipe.center_W_m),
            "axis_yaw_rad": a.site.pipe.axis_yaw_rad,
            "axis_pitch_rad": a.site.pipe.axis_pitch_rad,
            "diameter_m": a.site.pipe.diameter_m,
            "length_m": a.site.pipe.length_m,
            "ground_z_m": a.site.site.ground_z_m,
        },
        "thresholds": {
            "liftoff_max_cal": a.thresholds.liftoff_max_cal,
            "weld_min_cal": a.thresholds.weld_min_cal,
        },
        "calibration": None
        if cal is None
        else {
            "date": cal.date,
            "source": cal.source,
            "instrument": cal.instrument.__dict__,
            "weld_from": cal.weld_from,
        },
        "samples": {
            "ec": int(a.t_ec.size),
            "contact": int(a.contact.sum()),
            "weld": int(a.weld.sum()),
            "invalid": int(np.sum(~np.isfinite(a.w_l))),
            "without_pose": int(np.sum(~a.path_valid)),
            "ee_estimates_unusable": a.n_ee_unusable,
            "features_from": a.features_from,
        },
        "weld_points": {
            "count": int(pts.t_s.size),
            "used_in_fit": int(pts.used.sum()),
            "crossings": int(np.unique(pts.crossing[pts.used]).size),
            "left_out_short_crossings": pts.n_short_runs,
            "without_pose": pts.n_no_pose,
        },
        "scanned_arc_deg": None if a.arc is None else [_f(np.degrees(x)) for x in a.arc],
        "weld_line": None,
        "weld_line_problem": a.line_problem or None,
        "error_vs_truth": None,
    }
    if line is not None:
        sd = np.sqrt(np.diag(line.cov))
        out["weld_line"] = {
            "model": "axial_m = axial_ref_m + slope_m_per_rad * (angle_rad - angle_ref_rad)",
            "angle_ref_rad": line.angle_ref_rad,
            "angle_ref_deg": float(np.degrees(line.angle_ref_rad)),
            "clock_ref_h": float(clock_hours(line.angle_ref_rad)),
            "axial_ref_m": line.axial_ref_m,
            "axial_ref_std_m": _f(sd[0]),
            "slope_m_per_rad": line.slope_m_per_rad,
            "slope_std_m_per_rad": _f(sd[1]),
            "angle_to_circumference_deg": float(
                np.degrees(line.angle_to_circumference_rad(a.survey.radius_m))
            ),
            "points": line.n_points,
            "crossings": line.n_crossings,
            "residual_rms_m": line.residual_rms_m,
            "along_arc": line_samples(a),
        }
    if a.error is not None:
        out["error_vs_truth"] = {
            "rms_m": a.error.rms_m,
            "max_m": a.error.max_m,
            "over_arc_deg": [
                float(np.degrees(a.error.angle_min_rad)),
                float(np.degrees(a.error.angle_max_rad)),
            ],
            "measure": "distance on the unrolled surface, perpendicular to the true weld line",
        }
    return out


def write_weld_map(a: InspectionAnalysis, path: Path) -> dict:
    data = weld_map(a)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return data


def write_points_csv(a: InspectionAnalysis, path: Path) -> None:
    pts = a.points
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "t_s",
                "x_W_m",
                "y_W_m",
                "z_W_m",
                "axial_m",
                "angle_deg",
                "clock_h",
                "w_l_cal",
                "w_w_cal",
                "crossing",
            ]
        )
        for k in range(pts.t_s.size):
            p = pts.p_W_m[k]
            w.writerow(
                [
                    f"{pts.t_s[k]:.4f}",
                    f"{p[0]:.5f}",
                    f"{p[1]:.5f}",
                    f"{p[2]:.5f}",
                    f"{pts.axial_m[k]:.5f}",
                    f"{np.degrees(pts.angle_rad[k]):.3f}",
                    f"{pts.clock_h[k]:.3f}",
                    f"{pts.w_l[k]:.3f}",
                    f"{pts.w_w[k]:.3f}",
                    int(pts.crossing[k]),
                ]
            )


def mm_per_deg(m_per_rad: float | None) -> float:
    return math.nan if m_per_rad is None else m_per_rad * 1e3 * math.pi / 180.0


def _mm(x) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x * 1e3:.2f} mm"


def report_markdown(
    a: InspectionAnalysis, data: dict, figures: dict[str, str], notes: list[str]
) -> str:
    s, wl = data["samples"], data["weld_line"]
    origin = "the onboard ec/features" if s["features_from"] == "log" else "recomputed (ec/raw)"
    lines = [
        f"# Inspection report: `{a.log_name}`",
        "",
        "## Result",
        "",
    ]
    if wl is None:
        lines += [f"No weld line: {a.line_problem}", ""]
    else:
        lines += [
            f"Weld line at axial position **{wl['axial_ref_m'] * 1e3:.1f} mm "
            f"± {_mm(wl['axial_ref_std_m'])}** (1σ) at angle {wl['angle_ref_deg']:.1f}° "
            f"({wl['clock_ref_h']:.1f} o'clock), slope {mm_per_deg(wl['slope_m_per_rad']):.3f} "
            f"mm/deg (± {mm_per_deg(wl['slope_std_m_per_rad']):.3f}), "
            f"{wl['angle_to_circumference_deg']:.2f}° from square to the axis; from "
            f"{wl['points']} weld samples in {wl['crossings']} crossings "
            f"(scatter about the line {wl['residual_rms_m'] * 1e3:.1f} mm RMS: the detection "
            "band's width).",
            "",
            "| angle (deg) | clock (h) | axial (mm) | 1σ (mm) |",
            "| ---: | ---: | ---: | ---: |",
        ]
        for p in wl["along_arc"]:
            lines.append(
                f"| {p['angle_deg']:.1f} | {p['clock_h']:.2f} | {p['axial_m'] * 1e3:.1f} | "
                f"{p['axial_std_m'] * 1e3:.2f} |"
            )
        lines.append("")
    e = data["error_vs_truth"]
    if e is not None:
        lines += [
            f"**Against the true weld** (simulation), over the scanned arc "
            f"{e['over_arc_deg'][0]:.1f}–{e['over_arc_deg'][1]:.1f}°: RMS {_mm(e['rms_m'])}, "
            f"max {_mm(e['max_m'])} ({e['measure']}).",
            "",
        ]
    sv = data["survey"]
    lines += [
        "## Samples",
        "",
        f"- Survey (the pipe of mission `{sv['mission']}`, `{sv['mission_file']}`): diameter "
        f"{sv['diameter_m'] * 1e3:.0f} mm, length {sv['length_m'] * 1e3:.0f} mm, centre "
        f"[{', '.join(f'{v:.3f}' for v in sv['center_W_m'])}] m, axis yaw "
        f"{math.degrees(sv['axis_yaw_rad']):.1f}°, pitch "
        f"{math.degrees(sv['axis_pitch_rad']):.1f}°.",
        f"- EC samples: {s['ec']} ({s['invalid']} invalid), in contact {s['contact']} "
        f"({100 * s['contact'] / max(s['ec'], 1):.1f} %), on the weld {s['weld']}; "
        f"decisions from {origin}.",
        f"- Thresholds: contact w_l < {a.thresholds.liftoff_max_cal:g} cal, weld w_w > "
        f"{a.thresholds.weld_min_cal:g} cal.",
    ]
    if a.calibration is not None:
        c = a.calibration
        lines.append(
            f"- Calibration {c.date} from `{c.source}` ({c.instrument.instrument}, "
            f"{c.instrument.probe}, {c.instrument.frequency_hz:g} Hz), weld direction from "
            f"the {c.weld_from}."
        )
    wp = data["weld_points"]
    lines += [
        f"- Weld points: {wp['count']}, used {wp['used_in_fit']} in {wp['crossings']} crossings "
        f"({wp['left_out_short_crossings']} in too-short crossings, {wp['without_pose']} without "
        f"a usable pose estimate; {s['ee_estimates_unusable']} end-effector estimates flagged "
        "unusable were left out).",
        "",
        "## Figures",
        "",
    ]
    for title, fname in figures.items():
        lines += [f"### {title}", "", f"![{title}]({fname})", ""]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    lines += ["## Conventions", "", CONVENTIONS, ""]
    return "\n".join(lines)
