"""tools/experiments: the aggregation, the acceptance and the report, on hand-made metrics.

No SITL run here (each takes minutes): the runs are RunRecords with metrics dicts as
``flightstack sitl`` writes them, and the stack variant and the seeds are read from the
repository's own config files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from othex_ground import experiments as ex

ROOT = Path(__file__).resolve().parents[2]


def good(**over) -> dict:
    """A nominal run that meets every acceptance criterion."""
    m = {
        "outcome": "completed",
        "scenario": "nominal",
        "seed": 1,
        "sim_time_s": 160.0,
        "wall_time_s": 40.0,
        "rtf": 4.0,
        "contact_ratio": 0.999,
        "max_gap_mm": 0.8,
        "perpendicularity_max_deg": 6.0,
        "perpendicularity_p95_deg": 3.0,
        "weld_passes_detected": 4,
        "weld_passes_expected": 4,
        "weld_rms_error_mm": 1.5,
        "weld_max_error_mm": 3.5,
        "ee_tracking_rms_mm": 4.0,
        "stack_cpu_per_sim_s": 0.2,
        "overruns": 0,
        "scan_time_s": 110.0,
    }
    m.update(over)
    return m


def rec(exp: str, seed: int, metrics: dict | None, exit_code: int = 0, error: str = ""):
    return ex.RunRecord(exp, seed, f"out/{exp}/{seed}", exit_code, metrics, error)


def verdict_of(verdicts, key: str, op: str | None = None) -> ex.Verdict:
    hits = [v for v in verdicts if v.criterion.key == key and (op is None or v.criterion.op == op)]
    assert len(hits) == 1, hits
    return hits[0]


def test_worst_is_the_bad_direction_and_mean_is_over_the_seeds():
    runs = [
        rec("nominal", 1, good(contact_ratio=0.999, perpendicularity_max_deg=6.0, rtf=4.0)),
        rec("nominal", 2, good(contact_ratio=0.990, perpendicularity_max_deg=9.0, rtf=2.0)),
        rec("nominal", 3, good(contact_ratio=0.996, perpendicularity_max_deg=3.0, rtf=6.0)),
    ]
    s = ex.aggregate(runs)
    assert s["contact_ratio"].worst == pytest.approx(0.990)  # higher is better: min
    assert s["contact_ratio"].mean == pytest.approx((0.999 + 0.990 + 0.996) / 3)
    assert s["perpendicularity_max_deg"].worst == 9.0  # lower is better: max
    assert s["perpendicularity_max_deg"].mean == pytest.approx(6.0)
    assert s["rtf"].worst == 2.0  # higher is better
    assert s["weld_passes_detected"].direction == "min"
    assert s["stack_cpu_per_sim_s"].direction == "max"
    assert s["sim_time_s"].worst is None  # neither direction: a range
    assert (s["sim_time_s"].lo, s["sim_time_s"].hi) == (160.0, 160.0)


def test_missing_values_are_counted_not_averaged_as_zero():
    runs = [
        rec("nominal", 1, good(weld_rms_error_mm=2.0)),
        rec("nominal", 2, good(weld_rms_error_mm=None)),  # no weld line
        rec("nominal", 3, None, exit_code=-9, error="no metrics.json"),
    ]
    s = ex.aggregate(runs)["weld_rms_error_mm"]
    assert s.values == [2.0] and s.mean == 2.0 and s.missing == 2
    v = verdict_of(ex.evaluate(ex.NOMINAL_CRITERIA, runs), "weld_rms_error_mm")
    assert not v.passed  # a run without the value cannot show it holds
    assert any("seed 2: –" in f for f in v.failing)
    assert "seed 3: no metrics.json (exit code -9)" in v.failing


def test_nominal_acceptance_each_threshold():
    ok = ex.evaluate(ex.NOMINAL_CRITERIA, [rec("nominal", 1, good())])
    assert all(v.passed for v in ok)
    cases = [
        ({"outcome": "aborted: contact lost"}, "outcome"),
        ({"contact_ratio": 0.994}, "contact_ratio"),
        ({"perpendicularity_max_deg": 10.5}, "perpendicularity_max_deg"),
        ({"perpendicularity_p95_deg": 5.1}, "perpendicularity_p95_deg"),
        ({"weld_passes_detected": 3}, "weld_passes_detected"),
        ({"weld_rms_error_mm": 3.2}, "weld_rms_error_mm"),
        ({"rtf": 2.9}, "rtf"),
        ({"stack_cpu_per_sim_s": 0.36}, "stack_cpu_per_sim_s"),
    ]
    for change, key in cases:
        vs = ex.evaluate(
            ex.NOMINAL_CRITERIA, [rec("nominal", 1, good()), rec("nominal", 2, good(**change))]
        )
        failed = [v.criterion.key for v in vs if not v.passed]
        assert failed == [key], (change, failed)
        assert verdict_of(vs, key).failing[0].startswith("seed 2:")
    # the thresholds themselves pass (>= and <=)
    edge = good(contact_ratio=0.995, perpendicularity_max_deg=10.0, perpendicularity_p95_deg=5.0,
                weld_rms_error_mm=3.0, rtf=3.0, stack_cpu_per_sim_s=0.35)  # fmt: skip
    assert all(v.passed for v in ex.evaluate(ex.NOMINAL_CRITERIA, [rec("nominal", 1, edge)]))


def test_robustness_acceptance_is_looser_than_nominal():
    m = good(contact_ratio=0.985, perpendicularity_p95_deg=7.0, weld_rms_error_mm=8.0,
             weld_passes_detected=3)  # fmt: skip
    assert all(v.passed for v in ex.evaluate(ex.ROBUST_CRITERIA, [rec("wind_6mps", 1, m)]))
    vs = ex.evaluate(ex.ROBUST_CRITERIA, [rec("wind_6mps", 1, good(contact_ratio=0.97))])
    assert [v.criterion.key for v in vs if not v.passed] == ["contact_ratio"]
    vs = ex.evaluate(ex.ROBUST_CRITERIA, [rec("wind_6mps", 1, good(weld_rms_error_mm=10.5))])
    assert [v.criterion.key for v in vs if not v.passed] == ["weld_rms_error_mm"]


def test_a_crashed_run_fails_everything_and_no_runs_is_no_pass():
    vs = ex.evaluate(ex.ROBUST_CRITERIA, [rec("mocap_30hz", 1, None, exit_code=1)])
    assert not any(v.passed for v in vs)
    assert all("exit code 1" in v.failing[0] for v in vs)
    assert not any(v.passed for v in ex.evaluate(ex.ROBUST_CRITERIA, []))


def test_controller_comparison_needs_divergence_and_a_stable_displaced_twin():
    exp = ex.EXPERIMENTS["controller_comparison"]
    nominal = [rec("comparison_displaced", 1, good()), rec("comparison_displaced", 2, good())]
    diverged = [
        rec("controller_comparison", 1, good(outcome="aborted: estimator unhealthy")),
        rec("controller_comparison", 2, good(max_gap_mm=8.5)),  # completed, contact lost
        rec("controller_comparison", 3, good(perpendicularity_max_deg=23.5)),  # off the normal
    ]
    vs = ex.experiment_verdicts(
        exp, {"comparison_displaced": nominal, "controller_comparison": diverged}
    )
    assert all(v.passed for v in vs)
    assert {v.scope for v in vs} == {"end-effector PD", "displaced PD"}

    # the EE-PD kept contact in one seed: the comparison fails on that seed
    kept = [diverged[0], rec("controller_comparison", 2, good())]
    vs = ex.experiment_verdicts(
        exp, {"comparison_displaced": nominal, "controller_comparison": kept}
    )
    bad = [v for v in vs if not v.passed]
    assert len(bad) == 1 and bad[0].scope == "end-effector PD"
    assert bad[0].failing == ["seed 2: completed, max_gap_mm 0.80, perpendicularity_max_deg 6.00"]

    # the displaced PD lost contact: fails too, on the displaced side
    worse = [nominal[0], rec("comparison_displaced", 2, good(contact_ratio=0.9))]
    vs = ex.experiment_verdicts(
        exp, {"comparison_displaced": worse, "controller_comparison": diverged}
    )
    assert [v.scope for v in vs if not v.passed] == ["displaced PD"]

    # an EE-PD run that crashed shows nothing: not counted as a divergence
    crashed = [diverged[0], rec("controller_comparison", 2, None, exit_code=-11)]
    vs = ex.experiment_verdicts(
        exp, {"comparison_displaced": nominal, "controller_comparison": crashed}
    )
    assert not all(v.passed for v in vs)


def test_comparison_report_pairs_the_seeds():
    results = {
        "comparison_displaced": [rec("comparison_displaced", 5, good(sim_time_s=161.0))],
        "controller_comparison": [
            rec("controller_comparison", 5, good(outcome="aborted: contact lost",
                                                 contact_ratio=0.41, sim_time_s=48.5)),
        ],
    }  # fmt: skip
    md = ex.render_markdown(results, {})
    assert "| 5 | completed, contact 0.9990, 161.0 s | aborted: contact lost, contact " in md
    assert "| outcome | 1/1 completed | completed | 0/1 completed | aborted: contact lost |" in md
    assert "instability within seconds" in md
    assert "Overall: **pass**" in md


def test_selection_order_and_dependencies():
    assert ex.select(None) == list(ex.EXPERIMENTS)
    assert ex.select("wind_6mps,nominal") == ["nominal", "wind_6mps"]
    assert ex.select("controller_comparison") == ["comparison_displaced", "controller_comparison"]
    with pytest.raises(ValueError, match="unknown"):
        ex.select("nominal,typo")


def test_markdown_report_tables_verdicts_claims_and_missing_runs():
    results = {
        "nominal": [
            rec("nominal", 7, good(contact_ratio=0.999)),
            rec("nominal", 8, good(contact_ratio=0.997, rtf=1.0)),
        ],
        "mocap_noisy": [
            rec("mocap_noisy", 7, good(contact_ratio=0.99)),
            rec("mocap_noisy", 8, None, exit_code=1, error="no metrics.json"),
        ],
    }
    md = ex.render_markdown(results, {"created": "now", "seeds": 2, "jobs": 2})
    assert "## nominal" in md and "## mocap_noisy" in md and "## wind_6mps" not in md
    row = next(line for line in md.splitlines() if line.startswith("| contact_ratio |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "0.9980" and cells[2] == "0.9970"  # mean, worst = min
    assert cells[3] == "contact_ratio ≥ 0.995" and cells[4] == "pass"
    rtf = next(line for line in md.splitlines() if line.startswith("| rtf |"))
    assert "1.00" in rtf and "FAIL" in rtf
    assert "- rtf ≥ 3: FAIL — seed 8: 1.00" in md
    # the crashed run is reported, with its exit code, and fails its experiment
    assert "seed 8: **crashed**: no metrics.json (exit code 1)" in md
    assert "| mocap_noisy | 1/2 with metrics | FAIL |" in md
    assert "1/2 completed" in md
    # the paper's claim beside it
    assert "errors grow but the task is still done, contact kept" in md
    assert "Overall: **FAIL**" in md
    assert not ex.all_passed(results)


def test_all_passed_when_every_criterion_holds():
    results = {
        "nominal": [rec("nominal", 1, good())],
        "comparison_displaced": [rec("comparison_displaced", 1, good())],
        "controller_comparison": [rec("controller_comparison", 1, good(outcome="aborted: x"))],
    }
    assert ex.all_passed(results)
    assert "Overall: **pass**" in ex.render_markdown(results, {})


def test_write_outputs_keeps_every_run(tmp_path):
    results = {"nominal": [rec("nominal", 1, good()), rec("nominal", 2, None, exit_code=3)]}
    ex.write_outputs(tmp_path, results, {"seeds": 2})
    doc = json.loads((tmp_path / "experiments.json").read_text())
    runs = doc["experiments"]["nominal"]["runs"]
    assert [r["seed"] for r in runs] == [1, 2]
    assert runs[1]["metrics"] is None and runs[1]["exit_code"] == 3
    assert doc["experiments"]["nominal"]["passed"] is False
    assert (tmp_path / "experiments.md").read_text().startswith("# OTHex SITL experiments")
    # the report can be made again from the JSON alone
    again, header = ex.load_results(tmp_path)
    assert header == {"seeds": 2}
    assert [(r.seed, r.exit_code, r.metrics) for r in again["nominal"]] == [
        (r.seed, r.exit_code, r.metrics) for r in results["nominal"]
    ]
    md = (tmp_path / "experiments.md").read_text()
    (tmp_path / "experiments.md").unlink()
    assert ex.main(["--report", str(tmp_path)]) == 1  # a crashed run: not all passed
    assert (tmp_path / "experiments.md").read_text() == md


def test_seeds_come_from_the_scenario_files():
    scen = ROOT / "config" / "scenarios"
    base = yaml.safe_load((scen / "nominal.yaml").read_text())["seed"]
    for name in ("nominal", "mocap_30hz", "mocap_noisy", "wind_6mps"):  # extends: nominal
        assert ex.scenario_seed(name, scen) == base
    jobs, results = ex.plan_jobs(
        ["nominal", "controller_comparison"], 2, Path("out"), ROOT / "config/stack.yaml", None, scen
    )  # writes out/stack_controller_comparison.yaml: run from a temporary folder
    assert [r.seed for r in results["nominal"]] == [base, base + 1]
    assert [r.seed for r in results["controller_comparison"]] == [base, base + 1]
    assert [j.record.experiment for j in jobs] == ["nominal", "controller_comparison"] * 2
    cmd = jobs[1].cmd
    assert cmd[cmd.index("--seed") + 1] == str(base)
    assert cmd[cmd.index("--out") + 1] == str(Path("out/controller_comparison") / str(base))
    assert cmd[cmd.index("--config") + 1] == str(Path("out/stack_controller_comparison.yaml"))
    assert "--config" in jobs[0].cmd and cmd[cmd.index("sitl") - 1] == "flightstack.cli"


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    (tmp_path / "out").mkdir()
    monkeypatch.chdir(tmp_path)


def test_stack_variant_changes_one_key_only(tmp_path):
    base = ROOT / "config" / "stack.yaml"
    out = ex.write_stack_variant(
        base, [("control.position.derivative_feedback", "end_effector")], tmp_path / "v.yaml"
    )
    a, b = yaml.safe_load(base.read_text()), yaml.safe_load(out.read_text())
    assert b["control"]["position"]["derivative_feedback"] == "end_effector"
    b["control"]["position"]["derivative_feedback"] = a["control"]["position"][
        "derivative_feedback"
    ]
    assert a == b
    # comments kept: the text differs from the original in that line (and the note on top)
    got, want = out.read_text().splitlines(), base.read_text().splitlines()
    assert got[0].startswith("# tools/experiments:") and len(got) == len(want) + 1
    changed = [(g, w) for g, w in zip(got[1:], want, strict=True) if g != w]
    assert len(changed) == 1 and "derivative_feedback: end_effector" in changed[0][0]
    assert "#" in changed[0][0]  # the changed line keeps its comment
    with pytest.raises(KeyError):
        ex.write_stack_variant(base, [("control.position.no_such_key", 1)], tmp_path / "w.yaml")


def test_stack_variant_is_a_valid_stack_config(tmp_path):
    from flightstack.config import check_file

    out = ex.write_stack_variant(
        ROOT / "config" / "stack.yaml",
        [("control.position.derivative_feedback", "end_effector")],
        tmp_path / "v.yaml",
    )
    assert check_file(out) == []


def test_run_all_keeps_crashes_and_time_outs(tmp_path):
    """The scheduler on tiny real processes (not SITL): a run that writes metrics.json, one
    that crashes without it, one that outlives its time-out; two at a time."""
    import sys

    def job(name: str, code: str) -> ex.Job:
        run_dir = tmp_path / name
        return ex.Job(ex.RunRecord("nominal", len(name), str(run_dir)),
                      [sys.executable, "-c", code.replace("DIR", str(run_dir))])  # fmt: skip

    ok = job(
        "ok", "import json; json.dump({'outcome': 'completed'}, open('DIR/metrics.json', 'w'))"
    )
    crash = job("crash", "import sys; print('boom'); sys.exit(3)")
    slow = job("slow", "import time; time.sleep(60)")
    (tmp_path / "crash").mkdir()
    (tmp_path / "crash" / "metrics.json").write_text('{"outcome": "completed"}')  # stale
    lines: list[str] = []
    assert ex.run_all([ok, crash, slow], 2, tmp_path, timeout_s=2.0, grace_s=5.0, log=lines.append)
    assert ok.record.exit_code == 0 and ok.record.metrics == {"outcome": "completed"}
    assert crash.record.exit_code == 3 and crash.record.metrics is None  # the stale one is gone
    assert crash.record.error == "no metrics.json"
    assert "boom" in (tmp_path / "crash" / "console.log").read_text()
    assert slow.record.metrics is None and slow.record.exit_code != 0
    assert slow.record.error.startswith("timed out after")
    assert any("FAILED" in s and "exit code 3" in s for s in lines)
