"""``flightstack plan``: writes the trajectory file and the figures, prints the summary; an
impossible mission exits 1 naming the constraint, a bad file exits 2."""

from __future__ import annotations

import yaml
from conftest import MISSION, ROOT

from flightstack.reference.io import read_trajectory
from othex_ground.plan_cli import main


def _mission(tmp_path, region, passes=2, spacing=0.034):
    data = yaml.safe_load(MISSION.read_text())
    data["region"] = region
    data["pattern"].update(passes=passes, spacing_m=spacing)
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _args(m, out, *extra):
    return [
        "plan", "--mission", str(m), "--out", str(out),
        "--robot", str(ROOT / "config/robot/othex.yaml"),
        "--config", str(ROOT / "config/stack.yaml"),
        *extra,
    ]  # fmt: skip


def test_plan_writes_the_file_the_summary_and_plots(tmp_path, capsys):
    m = _mission(tmp_path, {"axial_range_m": [-0.03, 0.03], "angular_range_deg": [85.0, 95.0]})
    out = tmp_path / "p.traj.csv"
    assert main(_args(m, out, "--plot", str(tmp_path / "fig"))) == 0
    cap = capsys.readouterr()
    for word in ("duration", "contact time", "min input margin", "min clearance",
                 "worst perpendicularity", "planning time"):  # fmt: skip
        assert word in cap.out
    assert "control-aware check" in cap.err  # progress
    traj, meta = read_trajectory(out)
    assert traj.in_contact.any() and meta["control_check"] == "passed"
    assert "pass 1" in meta["segments"]
    for name in ("path_on_pipe", "dofs", "margins"):
        assert (tmp_path / "fig" / f"{name}.png").stat().st_size > 10_000


def test_impossible_mission_exits_1_naming_the_constraint(tmp_path, capsys):
    m = _mission(tmp_path, {"axial_range_m": [-0.03, 0.03], "angular_range_deg": [250.0, 260.0]})
    assert main(_args(m, tmp_path / "x.csv", "--no-check")) == 1
    err = capsys.readouterr().err
    assert "infeasible:" in err and "deg" in err
    assert not (tmp_path / "x.csv").exists()


def test_bad_mission_exits_2(tmp_path, capsys):
    m = _mission(tmp_path, {"axial_range_m": [-0.03, 0.9], "angular_range_deg": [85.0, 95.0]})
    assert main(_args(m, tmp_path / "x.csv")) == 2
    assert "leaves the pipe" in capsys.readouterr().err
