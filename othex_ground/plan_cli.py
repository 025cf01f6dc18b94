"""``flightstack plan --mission M --out F [--plot DIR]``: plan an inspection, write its trajectory.

Loads the mission (``kind: mission``), the robot file and the ``control`` section of the
stack's configuration (the check simulates the stack's own controller with those gains),
runs the planner (:mod:`flightstack.planning.planner`) with progress on stderr, writes the
trajectory file the reference player reads (docs/trajectory_format.md) and prints a
summary. ``--plot DIR`` writes PNG figures (matplotlib, Agg): the end-effector path on the
pipe, every DoF against time, the margins. Exit codes: 0 planned, 1 infeasible (the error
names the constraint and where), 2 bad configuration.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

DEFAULT_ROBOT = "config/robot/othex.yaml"
DEFAULT_STACK = "config/stack.yaml"


def add_plan_parser(sub) -> None:
    """Register ``plan`` on the ``flightstack`` sub-command parser."""
    from flightstack.cli import GROUND_COMMANDS

    p = sub.add_parser("plan", help=GROUND_COMMANDS["plan"])
    p.add_argument("--mission", required=True, type=Path, help="mission file (kind: mission)")
    p.add_argument("--out", required=True, type=Path, help="trajectory file to write")
    p.add_argument("--plot", type=Path, default=None, help="folder for PNG figures")
    p.add_argument("--config", type=Path, default=Path(DEFAULT_STACK), help="stack config")
    p.add_argument("--robot", type=Path, default=Path(DEFAULT_ROBOT), help="robot file")
    p.add_argument(
        "--no-check", action="store_true", help="skip the control-aware closed-loop check"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from flightstack.config.control import load_control
    from flightstack.config.mission import load_mission
    from flightstack.config.robot import load_robot
    from flightstack.core.validate import ConfigError
    from flightstack.model.robot_model import build_model
    from flightstack.planning.errors import PlanningError
    from flightstack.planning.planner import Planner
    from flightstack.reference.io import write_trajectory

    t0 = time.perf_counter()

    def progress(stage: str) -> None:
        print(f"[{time.perf_counter() - t0:6.2f} s] {stage}", file=sys.stderr, flush=True)

    try:
        mission = load_mission(args.mission)
        robot_cfg = load_robot(args.robot)
        control = load_control(args.config)
    except ConfigError as e:
        print(f"flightstack plan: bad configuration:\n{e}", file=sys.stderr)
        return 2
    model = build_model(robot_cfg)
    progress(f"mission {mission.name}: {mission.pattern.passes} {mission.pattern.direction} passes")
    try:
        plan = Planner(model, robot_cfg, control, mission, progress).plan(
            run_check=not args.no_check
        )
    except PlanningError as e:
        print(f"flightstack plan: {e}", file=sys.stderr)
        return 1
    plan_s = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_trajectory(args.out, plan.trajectory, _metadata(plan, mission, model, plan_s))
    progress(f"wrote {args.out} ({plan.trajectory.n} knots)")
    print(summary_text(plan, plan_s))
    if args.plot is not None:
        files = write_plots(plan, args.plot)
        progress(f"plots: {', '.join(str(f) for f in files)}")
    return 0


def _metadata(plan, mission, model, plan_s: float) -> dict[str, str]:
    from flightstack.config.mission import pipe_text

    s = plan.summary
    return {
        "robot": model.name,
        "source": "flightstack.planning",
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "mission": mission.name,
        "pipe": pipe_text(mission.pipe),
        "segments": ";".join(f"{i}={n}" for i, n in enumerate(plan.segment_names)),
        "arm_joints": "servo side: the elastic sag under gravity and the expected contact "
        "force is pre-compensated; p_W_E and q_W_E are the deflected arm's",
        "contact_s": f"{s['contact_s']:.2f}",
        "min_input_margin": f"{s['min_input_margin']:.4f}",
        "min_clearance_m": f"{s['min_clearance_m']:.4f}",
        "worst_perpendicularity_deg": f"{s['worst_perpendicularity_deg']:.3f}",
        "control_check": "passed" if plan.check is not None else "not run",
        "repairs": " | ".join(plan.repairs) if plan.repairs else "none",
        "plan_time_s": f"{plan_s:.3f}",
    }


def summary_text(plan, plan_s: float) -> str:
    """The summary table printed after planning."""
    s = plan.summary
    rows = [
        ("duration", f"{s['duration_s']:.1f} s ({s['knots']} knots)"),
        ("contact time", f"{s['contact_s']:.1f} s"),
        ("min input margin", f"{s['min_input_margin']:.3f} (planned, quasi-static)"),
        ("min clearance", f"{s['min_clearance_m'] * 1e3:.0f} mm vehicle, "
         f"{s['min_link_clearance_m'] * 1e3:.0f} mm links, "
         f"{s['min_ground_clearance_m'] * 1e3:.0f} mm ground"),
        ("worst perpendicularity", f"{s['worst_perpendicularity_deg']:.2f} deg"),
    ]  # fmt: skip
    if plan.check is not None:
        f_lo, f_hi = s["predicted_contact_force_n"]
        rows += [
            ("predicted (closed loop)",
             f"perpendicularity {s['predicted_worst_perpendicularity_deg']:.2f} deg, "
             f"gap {s['predicted_max_gap_mm']:.2f} mm, "
             f"tracking {s['predicted_max_tracking_mm']:.1f} mm "
             f"(free space {s['predicted_max_free_tracking_mm']:.1f} mm)"),
            ("", f"input margin {s['predicted_min_input_margin']:.3f}, saturated steps "
             f"{s['predicted_saturated_steps']}, contact force {f_lo:.2f}-{f_hi:.2f} N"),
            ("check", f"{s['check_simulated_s']:.0f} s simulated, {s['check_skipped_s']:.0f} s "
             "fast-forwarded (settled rigid translations)"),
        ]  # fmt: skip
    rows.append(("repairs", "; ".join(plan.repairs) if plan.repairs else "none"))
    rows.append(("planning time", f"{plan_s:.2f} s"))
    width = max(len(r[0]) for r in rows)
    lines = ["plan summary"] + [f"  {k:<{width}}  {v}" for k, v in rows]
    return "\n".join(lines)


# -- figures ------------------------------------------------------------------------------


def write_plots(plan, out_dir: Path) -> list[Path]:
    """PNG figures of a plan (matplotlib, Agg backend): the path on the pipe, every DoF, the
    margins. Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for name, draw in (
        ("path_on_pipe", _plot_path),
        ("dofs", _plot_dofs),
        ("margins", _plot_margins),
    ):
        fig = draw(plt, plan)
        f = out_dir / f"{name}.png"
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    return files


def _shade_contact(ax, k) -> None:
    import numpy as np

    c = k.in_contact.astype(int)
    edges = np.flatnonzero(np.diff(c)) + 1
    bounds = np.concatenate([[0], edges, [c.size]])
    for a, b in itertools.pairwise(bounds):
        if c[a]:
            ax.axvspan(k.t[a], k.t[b - 1], color="tab:green", alpha=0.08, lw=0)


def _plot_path(plt, plan):
    import numpy as np

    from flightstack.model.planar import arm_points_R

    k, pipe = plan.knots, plan.pipe
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.5))

    def P(x):  # world -> (y_P, z_P): the cross-section plane seen along +x_P
        q = (np.asarray(x) - pipe.center_W_m) @ pipe.R_W_P
        return q[..., 1], q[..., 2]

    # (a) the cross-section: the pipe, the desired tip, the robot in the middle of each pass
    th = np.linspace(0, 2 * np.pi, 200)
    ax1.fill(pipe.radius_m * np.sin(th), pipe.radius_m * np.cos(th), color="0.85", label="pipe")
    y, z = P(k.tip)
    ax1.plot(y, z, "-", color="tab:red", lw=1, label="desired tip")
    picks = []
    for i, n in enumerate(plan.segment_names):
        if n.startswith("pass") or n == "approach hover":
            idx = np.flatnonzero(k.segment == i)
            picks.append(int(idx[idx.size // 2]))
    for j, i in enumerate(picks):
        pts = arm_points_R(plan.arm, k.q_link[i])
        chain = np.array([pts["base"], pts["elbow"], pts["wrist"], pts["tip"]])
        col = plt.cm.viridis(j / max(1, len(picks) - 1))
        ax1.plot(*P(k.p[i] + chain @ k.R[i].T), "o-", color=col, lw=2, ms=3)
        ax1.plot(*P(k.p[i] + plan.rotors_R @ k.R[i].T), "s", color=col, ms=4)
        ax1.plot(*P(k.p[i]), "P", color=col, ms=9, label=plan.segment_names[int(k.segment[i])])
    ax1.set_aspect("equal")
    ax1.set_xlabel("y_P (m)   (+y_P: the side the robot comes from)")
    ax1.set_ylabel("z_P (m)")
    ax1.set_title("cross-section: the robot in each pass (arm, rotor centres, CoM +)")
    ax1.legend(fontsize=7, loc="lower left")
    # (b) the unrolled surface: axial position against angle
    s, ang, _ = pipe.coordinates(k.tip)
    msk = k.in_contact
    ax2.plot(s[msk], np.degrees(ang[msk]) % 360, ".", ms=1.5, color="tab:red", label="desired tip")
    st = plan.stages
    ax2.plot(st.s_m, np.degrees(st.theta_rad) % 360, "k+", ms=5, label="redundancy stages")
    ax2.set_xlabel("axial position (m)")
    ax2.set_ylabel("angle (deg; 0 top, 90 the side facing the robot)")
    ax2.set_title("end-effector path on the pipe (unrolled)")
    ax2.invert_yaxis()
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _plot_dofs(plt, plan):
    import numpy as np

    from flightstack.model.so3 import rpy_from_rot

    k, tr = plan.knots, plan.trajectory
    fig, axs = plt.subplots(4, 1, figsize=(12, 10), sharex=True)
    for j, lab in enumerate("xyz"):
        axs[0].plot(k.t, k.p[:, j], label=f"p_W_R.{lab}")
    axs[0].set_ylabel("vehicle position (m)")
    rpy = np.degrees(rpy_from_rot(k.R))
    for j, lab in enumerate(("roll", "pitch", "yaw")):
        axs[1].plot(k.t, rpy[:, j], label=lab)
    axs[1].set_ylabel("vehicle attitude (deg)")
    for j in range(2):
        axs[2].plot(k.t, np.degrees(tr.q_arm[:, j]), label=f"q_arm.{j + 1} (servo side)")
        axs[2].plot(k.t, np.degrees(k.q_link[:, j]), "--", label=f"q{j + 1} link side")
    axs[2].set_ylabel("arm joints (deg)")
    speed = np.linalg.norm(k.v, axis=1)
    axs[3].plot(k.t, speed, label="|v_W_R| (m/s)")
    axs[3].plot(k.t, np.linalg.norm(tr.omega_R, axis=1), label="|omega_R| (rad/s)")
    axs[3].plot(k.t, np.abs(tr.dq_arm).max(axis=1), label="max |dq_arm| (rad/s)")
    axs[3].set_ylabel("rates")
    axs[3].set_yscale("symlog", linthresh=1e-2)
    axs[3].set_xlabel("t (s)   [green: in contact]")
    for ax in axs:
        _shade_contact(ax, k)
        ax.legend(fontsize=7, ncol=4, loc="upper right")
        ax.grid(alpha=0.3)
    axs[0].set_title("nominal trajectory of every DoF")
    fig.tight_layout()
    return fig


def _plot_margins(plt, plan):
    import numpy as np

    k, f = plan.knots, plan.figures
    n = 3 if plan.check is not None else 2
    fig, axs = plt.subplots(n, 1, figsize=(12, 3.2 * n), sharex=True)
    planned = "planned (quasi-static, contact force 0 to the spring's at the planned depth)"
    axs[0].plot(k.t, f.margin, label=planned)
    if plan.check is not None:
        c = plan.check
        axs[0].plot(c.t_s, c.margin, lw=0.8, label="predicted (closed loop, commanded speeds)")
    axs[0].axhline(plan.requirements.min_input_margin, color="r", ls=":", label="required")
    axs[0].set_ylabel("input margin")
    axs[1].plot(k.t, f.clearance, label="vehicle - pipe")
    axs[1].plot(k.t, f.link_clearance, label="links - pipe (probe excluded)")
    axs[1].plot(k.t, np.minimum(f.ground_clearance, 1.0), label="vehicle - ground (clipped at 1 m)")
    axs[1].axhline(plan.requirements.min_clearance_m, color="r", ls=":", label="required (vehicle)")
    axs[1].set_ylabel("clearance (m)")
    if plan.check is not None:
        c = plan.check
        sc = c.scan
        ax = axs[2]
        ax.plot(
            c.t_s,
            np.where(sc, np.degrees(c.perpendicularity_rad), np.nan),
            label="perpendicularity (deg)",
        )
        ax.plot(
            c.t_s,
            np.where(sc | c.free_space, 1e3 * c.tracking_m, np.nan),
            label="tip tracking (mm)",
        )
        ax.plot(c.t_s, np.where(sc, 1e3 * c.gap_m, np.nan), label="air gap (mm)")
        ax.plot(
            c.t_s, np.where(c.in_contact, 10 * c.force_n, np.nan), label="contact force x10 (N)"
        )
        for a, b in c.skipped:
            ax.axvspan(a, b, color="0.5", alpha=0.15, lw=0)
        ax.set_ylabel("predicted")
        ax.set_title("control-aware check (grey: fast-forwarded, settled)", fontsize=9)
    axs[-1].set_xlabel("t (s)   [green: in contact]")
    for ax in axs:
        _shade_contact(ax, k)
        ax.legend(fontsize=7, ncol=3, loc="upper right")
        ax.grid(alpha=0.3)
    axs[0].set_title("input margins")
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:  # pragma: no cover - for python -m use
    p = argparse.ArgumentParser(prog="flightstack")
    add_plan_parser(p.add_subparsers(dest="cmd", required=True))
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
