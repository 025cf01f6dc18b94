"""The report's figures (matplotlib, Agg backend: no display needed), after the paper's.

- :func:`path_figure` (paper Fig. 3): the probe's path over the pipe, in 3-D and on the
  unrolled surface, with the weld detections and the estimated (and true) weld line;
- :func:`variables_figure` (Fig. 4): ``w_l``, ``w_w`` with their thresholds and the main
  variables against their nominal values;
- :func:`raw_figure` (Fig. 5): the raw ``w`` against time and in the complex plane, coloured
  by time, with the calibrated axes and decision regions.

Throughout, samples out of contact are marked red and samples on the weld purple.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from flightstack.inspection import clock_hours, contact_points_W, pipe_coordinates, surface_point_W
from flightstack.model.so3 import quat_to_rot, rpy_from_rot

from .logsource import LogSource
from .weld_report import InspectionAnalysis

RED, PURPLE, PATH, NOMINAL = "#d62728", "#8e44ad", "#1f77b4", "0.35"
EST, TRUE = "#2ca02c", "#145a14"
AXIS_W = "#3b1252"  # the weld axis: darker than the weld samples it is drawn over
DPI = 130


def _shade(ax, t, no_contact, weld) -> None:
    tr = ax.get_xaxis_transform()
    ax.fill_between(
        t, 0, 1, where=no_contact, transform=tr, color=RED, alpha=0.13, lw=0, step="mid"
    )
    ax.fill_between(t, 0, 1, where=weld, transform=tr, color=PURPLE, alpha=0.35, lw=0, step="mid")


def _break(mask: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``a`` with rows outside ``mask`` set to NaN (a line plot then breaks there)."""
    out = np.array(a, dtype=float)
    out[~mask] = np.nan
    return out


def _clock_label(h: float) -> str:
    hh = int(np.floor(h + 1e-9))
    mm = round((h - hh) * 60)
    if mm == 60:
        hh, mm = hh + 1, 0
    return f"{hh if hh else 12}:{mm:02d}"


# ---- Fig. 3 --------------------------------------------------------------------------------


def _pipe_mesh(a: InspectionAnalysis, th_lo: float, th_hi: float):
    s = np.linspace(-0.5 * a.survey.length_m, 0.5 * a.survey.length_m, 11)
    th = np.linspace(th_lo, th_hi, 13)
    S, T = np.meshgrid(s, th)
    p = surface_point_W(a.survey, S.ravel(), T.ravel()).reshape(*S.shape, 3)
    return p[..., 0], p[..., 1], p[..., 2]


def path_figure(a: InspectionAnalysis, source: LogSource, path: Path) -> None:
    fig = plt.figure(figsize=(13.5, 6.2))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax = fig.add_subplot(1, 2, 2)
    c = a.contact & a.path_valid
    arc = (
        a.arc
        if a.arc is not None
        else (float(np.nanmin(a.path_angle_rad)), float(np.nanmax(a.path_angle_rad)))
    )
    th_grid = np.linspace(arc[0], arc[1], 200)
    pad = np.radians(15.0)
    X, Y, Z = _pipe_mesh(a, arc[0] - pad, arc[1] + pad)
    ax3.plot_wireframe(X, Y, Z, color="0.75", lw=0.5)
    ref_s = ref_th = None
    if source.has("ref"):
        ref = source.topic("ref")
        z_ref = quat_to_rot(ref["q_W_E"])[:, :, 2]
        p_ref = contact_points_W(a.survey, ref["p_W_E"], z_ref)
        ref_s, ref_th = pipe_coordinates(a.survey, p_ref)
        ax3.plot(*p_ref.T, color=NOMINAL, lw=0.8, ls="--", label="nominal path")
    air = a.path_valid & ~a.contact
    ax3.plot(*_break(air, a.path_E_W).T, color=RED, lw=0.8, label="probe out of contact")
    ax3.plot(*_break(c, a.path_p_W).T, color=PATH, lw=1.0, label="probe path in contact")
    pts = a.points
    ax3.scatter(*pts.p_W_m.T, color=PURPLE, s=6, depthshade=False, label="weld detected")
    if a.truth is not None:
        ax3.plot(
            *surface_point_W(a.survey, a.truth.axial_at(a.survey, th_grid), th_grid).T,
            color=TRUE,
            lw=1.2,
            label="weld, true",
        )
    if a.line is not None:
        ax3.plot(
            *surface_point_W(a.survey, a.line.axial_at(th_grid), th_grid).T,
            color=EST,
            lw=2.4,
            ls=(0, (4, 3)),
            label="weld, estimated",
        )
    ax3.set_xlabel("x_W (m)")
    ax3.set_ylabel("y_W (m)")
    ax3.set_zlabel("z_W (m)")
    P = np.concatenate([X.ravel(), Y.ravel(), Z.ravel()]).reshape(3, -1)
    ax3.set_box_aspect(np.ptp(P, axis=1))
    ax3.view_init(elev=15, azim=195)
    ax3.xaxis.set_major_locator(MaxNLocator(2))
    ax3.set_title("Probe over the pipe (world frame, seen from the robot's side)", fontsize=10)
    ax3.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=3, fontsize=8)

    deg = np.degrees
    if ref_s is not None:
        ax.plot(deg(ref_th), ref_s * 1e3, color=NOMINAL, lw=0.8, ls="--", label="nominal path")
    ax.plot(
        deg(_break(c, a.path_angle_rad[:, None])[:, 0]),
        _break(c, a.path_axial_m[:, None])[:, 0] * 1e3,
        color=PATH,
        lw=0.9,
        label="probe in contact",
    )
    ax.plot(
        deg(_break(air, a.path_angle_rad[:, None])[:, 0]),
        _break(air, a.path_axial_m[:, None])[:, 0] * 1e3,
        color=RED,
        lw=1.4,
        label="probe out of contact",
    )
    ax.scatter(
        deg(pts.angle_rad), pts.axial_m * 1e3, color=PURPLE, s=5, zorder=3, label="weld detected"
    )
    if a.line is not None:
        s_hat, sd = a.line.axial_at(th_grid), a.line.axial_std_at(th_grid)
        ax.fill_between(
            deg(th_grid),
            (s_hat - 2 * sd) * 1e3,
            (s_hat + 2 * sd) * 1e3,
            color=EST,
            alpha=0.25,
            lw=0,
            label="estimated ±2σ",
        )
        ax.plot(deg(th_grid), s_hat * 1e3, color=EST, lw=2.2, ls="--", label="weld, estimated")
    if a.truth is not None:
        ax.plot(
            deg(th_grid),
            a.truth.axial_at(a.survey, th_grid) * 1e3,
            color=TRUE,
            lw=1.4,
            label="weld, true",
        )
    ax.set_xlabel("angle around the axis (deg; 0 = top, + towards +y_P)")
    ax.set_ylabel("axial position from the pipe centre (mm)")
    ax.set_aspect(1.0 / (a.survey.radius_m * np.pi / 180.0 * 1e3), adjustable="datalim")
    ax.grid(alpha=0.3)
    top = ax.secondary_xaxis("top")
    ticks = ax.get_xticks()
    top.set_xticks(ticks)
    top.set_xticklabels([_clock_label(h) for h in clock_hours(np.radians(ticks))])
    top.set_xlabel("clock position (seen looking along +x_P)")
    title = "Unrolled pipe surface (1 mm = 1 mm)"
    if a.error is not None:
        title += f": weld error RMS {a.error.rms_m * 1e3:.2f} mm, max {a.error.max_m * 1e3:.2f} mm"
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)


# ---- Fig. 4 --------------------------------------------------------------------------------


_MAX_LINE_POINTS = 5000  # a 1 kHz topic over minutes, drawn at ~1000 px: decimate


def _window(cols, t0: float, t1: float) -> dict:
    """The rows of a topic's columns sampled in [t0, t1], decimated for drawing."""
    t = cols["t_sample_s"]
    idx = np.flatnonzero((t >= t0) & (t <= t1))
    idx = idx[:: max(1, idx.size // _MAX_LINE_POINTS)]
    return {k: np.asarray(v)[idx] for k, v in cols.items() if np.ndim(v) >= 1 and len(v) == t.size}


def _interp_rows(t_q, t, a):
    return np.stack([np.interp(t_q, t, a[:, i]) for i in range(a.shape[1])], axis=1)


def _tilt_deg(a: InspectionAnalysis, p_W_E, q_W_E) -> np.ndarray:
    """Angle of the probe axis to the inward surface normal under it (deg)."""
    z = quat_to_rot(q_W_E)[:, :, 2]
    rel = (p_W_E - a.survey.center_W_m) @ a.survey.R_W_P
    n_P = np.stack([np.zeros(len(rel)), rel[:, 1], rel[:, 2]], axis=1)
    n_P /= np.linalg.norm(n_P, axis=1, keepdims=True)
    cos = -np.sum((z @ a.survey.R_W_P) * n_P, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def variables_figure(a: InspectionAnalysis, source: LogSource, path: Path) -> list[str]:
    """The figure; returns notes on what the log lacked."""
    notes: list[str] = []
    t = a.t_ec
    t0, t1 = float(t.min()), float(t.max())
    ee = _window(source.topic("ee"), t0, t1)
    te, pe, qe = ee["t_sample_s"], ee["p_W_E"], ee["q_W_E"]
    ref = _window(source.topic("ref"), t0, t1) if source.has("ref") else None
    state = _window(source.topic("state"), t0, t1) if source.has("state") else None
    if ref is None:
        notes.append("no `ref` topic in the log: nominal values are not drawn")
    if state is None:
        notes.append("no `state` topic in the log: the vehicle panels are left out")
    rows = [
        ("w_l", "w_l (cal)"),
        ("w_w", "w_w (cal)"),
        ("ee", "end-effector\nposition (m)"),
        ("ee_err", "end-effector\nerror (mm)"),
        ("tilt", "probe tilt from\nthe normal (deg)"),
    ]
    if state is not None:
        rows += [("veh", "vehicle\nposition (m)"), ("att", "vehicle attitude\nZ-Y-X (deg)")]
    fig, axes = plt.subplots(len(rows), 1, figsize=(11, 1.9 * len(rows) + 0.6), sharex=True)
    no_contact, on_weld = ~a.contact, a.weld
    xyz = ("x", "y", "z")
    cols = ("#1f77b4", "#ff7f0e", "#2ca02c")
    for ax, (key, label) in zip(axes, rows, strict=True):
        _shade(ax, t, no_contact, on_weld)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
        if key == "w_l":
            ax.plot(t, a.w_l, color="k", lw=0.7)
            ax.axhline(
                a.thresholds.liftoff_max_cal,
                color=RED,
                lw=1.0,
                ls="--",
                label=f"contact threshold {a.thresholds.liftoff_max_cal:g}",
            )
            ax.set_ylim(-5, 105)
            ax.legend(loc="upper right", fontsize=8)
        elif key == "w_w":
            ax.plot(t, a.w_w, color="k", lw=0.7)
            ax.axhline(
                a.thresholds.weld_min_cal,
                color=PURPLE,
                lw=1.0,
                ls="--",
                label=f"weld threshold {a.thresholds.weld_min_cal:g}",
            )
            ax.set_ylim(-1.0, max(5.0, float(np.nanpercentile(a.w_w, 99.9)) + 0.5))
            ax.legend(loc="upper right", fontsize=8)
        elif key == "ee":
            for i in range(3):
                ax.plot(te, pe[:, i], color=cols[i], lw=1.0, label=f"{xyz[i]}_W")
                if ref is not None:
                    ax.plot(ref["t_sample_s"], ref["p_W_E"][:, i], color=cols[i], lw=0.9, ls="--")
            ax.legend(
                loc="upper right",
                fontsize=8,
                ncol=3,
                title="solid: estimate, dashed: nominal",
                title_fontsize=7,
            )
        elif key == "ee_err":
            if ref is not None:
                pr = _interp_rows(te, ref["t_sample_s"], ref["p_W_E"])
                for i in range(3):
                    ax.plot(
                        te,
                        (pr[:, i] - pe[:, i]) * 1e3,
                        color=cols[i],
                        lw=0.8,
                        label=f"e_E {xyz[i]}",
                    )
                ax.legend(
                    loc="upper right",
                    fontsize=8,
                    ncol=3,
                    title="nominal − estimate",
                    title_fontsize=7,
                )
        elif key == "tilt":
            ax.plot(te, _tilt_deg(a, pe, qe), color="k", lw=0.9, label="estimate")
            if ref is not None:
                ax.plot(
                    ref["t_sample_s"],
                    _tilt_deg(a, ref["p_W_E"], ref["q_W_E"]),
                    color=NOMINAL,
                    lw=0.9,
                    ls="--",
                    label="nominal",
                )
            ax.axhline(10.0, color=RED, lw=1.0, ls=":", label="task limit 10°")
            ax.set_ylim(0, 15)
            ax.legend(loc="upper right", fontsize=8, ncol=3)
        elif key == "veh":
            ts = state["t_sample_s"]
            for i in range(3):
                ax.plot(ts, state["p_W_R"][:, i], color=cols[i], lw=1.0, label=f"{xyz[i]}_W")
                if ref is not None:
                    ax.plot(ref["t_sample_s"], ref["p_W_R"][:, i], color=cols[i], lw=0.9, ls="--")
            ax.legend(loc="upper right", fontsize=8, ncol=3)
        elif key == "att":
            ts = state["t_sample_s"]
            e = np.degrees(rpy_from_rot(quat_to_rot(state["q_W_R"])))
            names = ("roll φ", "pitch θ", "yaw ψ")
            for i in range(3):
                ax.plot(ts, e[:, i], color=cols[i], lw=1.0, label=names[i])
            if ref is not None:
                er = np.degrees(rpy_from_rot(quat_to_rot(ref["q_W_R"])))
                for i in range(3):
                    ax.plot(ref["t_sample_s"], er[:, i], color=cols[i], lw=0.9, ls="--")
            ax.legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(t0, t1)
    axes[0].set_title(
        "Main variables (red: no contact, purple: on the weld; dashed: nominal)", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return notes


# ---- Fig. 5 --------------------------------------------------------------------------------


def _axes_overlay(ax, a: InspectionAnalysis, span_cal: float, weld_cal: float) -> None:
    cal = a.calibration
    if cal is None:
        return
    n, k, dl, dw = cal.null_v, cal.scale_v_per_cal, cal.liftoff_dir, cal.weld_dir
    ax.plot(n.real, n.imag, "k+", ms=12, mew=2, zorder=5, label="null (contact, base metal)")
    box = dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8)
    for d, size, color, name in ((dl, span_cal, RED, "lift-off"), (dw, weld_cal, AXIS_W, "weld")):
        tip = n + size * k * d
        ax.annotate(
            "",
            xy=(tip.real, tip.imag),
            xytext=(n.real, n.imag),
            arrowprops=dict(arrowstyle="->", color=color, lw=1.6),
            zorder=6,
        )
        ax.text(
            tip.real,
            tip.imag,
            f" {name} axis ({size:g} cal)",
            color=color,
            fontsize=8,
            bbox=box,
            zorder=7,
        )


def _plane(a: InspectionAnalysis, wl, ww) -> np.ndarray:
    """Instrument-plane points (complex) of calibrated coordinates."""
    cal = a.calibration
    return cal.null_v + cal.scale_v_per_cal * (
        np.asarray(wl) * cal.liftoff_dir + np.asarray(ww) * cal.weld_dir
    )


def _regions(ax, a: InspectionAnalysis, wl_lo: float, ww_hi: float) -> None:
    """Contact and weld decision regions in the instrument plane."""
    L, W = a.thresholds.liftoff_max_cal, a.thresholds.weld_min_cal
    c = _plane(a, [wl_lo, L, L, wl_lo], [W, W, ww_hi, ww_hi])
    ax.fill(c.real, c.imag, color=PURPLE, alpha=0.10, lw=0, label=f"weld: w_l < {L:g}, w_w > {W:g}")
    b = _plane(a, [L, L], [-ww_hi, ww_hi])
    ax.plot(
        b.real, b.imag, color=RED, ls="--", lw=1.0, label=f"w_l = {L:g}: contact on the null side"
    )


def _limits(ax, z: np.ndarray, margin: float = 0.08) -> None:
    x0, x1 = float(np.min(z.real)), float(np.max(z.real))
    y0, y1 = float(np.min(z.imag)), float(np.max(z.imag))
    m = margin * max(x1 - x0, y1 - y0)
    ax.set_xlim(x0 - m, x1 + m)
    ax.set_ylim(y0 - m, y1 + m)
    ax.set_aspect("equal", adjustable="box")


def raw_figure(a: InspectionAnalysis, path: Path) -> None:
    w, t = a.w, a.t_ec
    fig = plt.figure(figsize=(14, 8.5))
    g = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.25))
    ax_re, ax_im = fig.add_subplot(g[0, 0]), fig.add_subplot(g[1, 0])
    ax_c, ax_z = fig.add_subplot(g[0, 1]), fig.add_subplot(g[1, 1])
    for ax, comp, name in ((ax_re, w.real, "Re w"), (ax_im, w.imag, "Im w")):
        _shade(ax, t, ~a.contact, a.weld)
        ax.plot(t, comp, color="k", lw=0.6)
        ax.set_ylabel(f"{name} (instrument units)")
        ax.grid(alpha=0.3)
        ax.set_xlim(float(t.min()), float(t.max()))
    ax_re.set_title("Raw signal (red band: no contact, purple band: on the weld)", fontsize=10)
    ax_im.set_xlabel("time (s)")
    kw = dict(c=t, s=2, cmap="cividis", vmin=float(t.min()), vmax=float(t.max()), rasterized=True)
    sc = ax_c.scatter(w.real, w.imag, **kw)
    ax_c.set_title("w in the complex plane (colour: time)", fontsize=10)
    if a.calibration is not None:
        _axes_overlay(ax_c, a, 100.0, 25.0)
        _limits(ax_c, np.concatenate([w, _plane(a, [0.0, 0.0], [0.0, 30.0])]))
    ax_c.set_ylabel("Im w")
    ax_c.grid(alpha=0.3)
    ax_c.legend(loc="lower right", fontsize=8)
    fig.colorbar(sc, ax=[ax_c, ax_z], label="time (s)", shrink=0.6)
    # Zoom on the contact region: the weld response is a few % of the lift-off span.
    ax_z.set_title("Zoom on the contact region, with the decision regions", fontsize=10)
    if a.calibration is not None:
        L = a.thresholds.liftoff_max_cal
        hi = (
            max(6.0, float(np.nanpercentile(a.w_w[a.contact], 99.9)) + 1.5)
            if a.contact.any()
            else 6.0
        )
        corners = _plane(a, [-3.0, 1.3 * L, 1.3 * L, -3.0], [-2.0, -2.0, hi, hi])
        _regions(ax_z, a, -3.0, hi)
        _axes_overlay(ax_z, a, L, 4.0)
        _limits(ax_z, corners, 0.02)
    ax_z.scatter(w.real, w.imag, **kw)
    if a.weld.any():
        ww = w[a.weld]
        ax_z.scatter(
            ww.real,
            ww.imag,
            facecolors="none",
            edgecolors=PURPLE,
            s=10,
            lw=0.5,
            label="classified weld",
        )
    ax_z.set_xlabel("Re w")
    ax_z.set_ylabel("Im w")
    ax_z.grid(alpha=0.3)
    ax_z.legend(loc="lower right", fontsize=8, framealpha=0.9)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
