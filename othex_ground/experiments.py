"""``tools/experiments``: the paper's experiments flown in lockstep SITL over several seeds.

Experiments (issue 10; ``--only`` selects some of them by name; ``--random N`` runs the
randomized campaign of :mod:`othex_ground.campaign` instead):

- ``nominal``, ``mocap_30hz``, ``mocap_noisy``, ``wind_6mps``: the scenario of that name in
  ``config/scenarios/`` flown with the repository's ``config/stack.yaml``;
- ``controller_comparison``: the nominal scenario flown with the *end-effector PD* (a copy of
  ``config/stack.yaml`` with ``control.position.derivative_feedback: end_effector``, written to
  ``DIR/stack_ee_pd.yaml``), against the displaced PD of the ``nominal`` runs (selecting the
  comparison also runs ``nominal``: it is one half of it). Both fly the same plan, made with
  the displaced PD (``DIR/plan_displaced_pd.traj.csv``): the planner's control-aware check
  simulates the configured controller and refuses to plan for the end-effector PD (its
  predicted air gap diverges), which is itself the comparison's first result.

Seeds: run ``i`` (``0 <= i < --seeds``) of an experiment uses ``seed(scenario) + i``, the
scenario file's ``seed`` (``extends`` followed) plus ``i``; the comparison uses the nominal
scenario's seeds, so each end-effector-PD run has a displaced-PD twin with the same seed.

Each run is ``flightstack sitl --scenario S --seed N --out DIR/<experiment>/<seed>`` in its
own process (itself the simulator and the daemon: two processes), ``--jobs`` of them at a
time; its console output goes to ``DIR/<experiment>/<seed>/console.log``. A run that leaves no
``metrics.json`` (crash, time-out) is kept as a failed run with its exit code. At the end:
``DIR/experiments.json`` (every run's metrics) and ``DIR/experiments.md`` (per experiment,
mean and worst over the seeds of each metric, the acceptance of issue 10 and the paper's
claims, from ``seed-facts.md``), printed too. Exit code 0 when every acceptance criterion
holds, 1 otherwise, 130 when interrupted.

The pure part (:func:`aggregate`, :func:`evaluate`, :func:`render_markdown`) takes plain
metrics dicts; only :func:`run_all` starts processes. This module never imports
``firmware_sim``: the scenario seed is read from the YAML file.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

# ---------------------------------------------------------------------------------------------
# What is measured, and which direction is bad

# (key, format, direction): "min" = higher is better (the worst is the minimum), "max" = lower
# is better (the worst is the maximum), None = neither (the range is shown).
METRICS: tuple[tuple[str, str, str | None], ...] = (
    ("contact_ratio", "{:.4f}", "min"),
    ("max_gap_mm", "{:.2f}", "max"),
    ("perpendicularity_max_deg", "{:.2f}", "max"),
    ("perpendicularity_p95_deg", "{:.2f}", "max"),
    ("weld_passes_detected", "{:g}", "min"),
    ("weld_passes_expected", "{:g}", None),
    ("weld_rms_error_mm", "{:.2f}", "max"),
    ("weld_max_error_mm", "{:.2f}", "max"),
    ("ee_tracking_rms_mm", "{:.2f}", "max"),
    ("scan_time_s", "{:.1f}", None),
    ("sim_time_s", "{:.1f}", None),
    ("wall_time_s", "{:.1f}", "max"),
    ("rtf", "{:.2f}", "min"),
    ("stack_cpu_per_sim_s", "{:.3f}", "max"),
    ("overruns", "{:g}", "max"),
)
_FORMAT = {k: f for k, f, _ in METRICS}

# The end-effector PD "loses contact" when it breaks the paper's task requirements (section
# II): an air gap above 1 mm anywhere in the scan, or the probe more than 10 deg off the normal.
LOST_CONTACT_GAP_MM = 1.0
LOST_PERPENDICULARITY_DEG = 10.0


@dataclass(frozen=True)
class Criterion:
    """One acceptance line: ``key op threshold`` must hold in every run.

    ``op``: ``>=``, ``<=``; ``completed`` (outcome is "completed"); ``diverged`` (the mission
    did not complete, or it broke the task: a gap above :data:`LOST_CONTACT_GAP_MM` or a
    perpendicularity error above :data:`LOST_PERPENDICULARITY_DEG`)."""

    key: str
    op: str
    threshold: float | None = None

    @property
    def text(self) -> str:
        if self.op == "completed":
            return "outcome = completed"
        if self.op == "diverged":
            return (
                f"not completed, or max_gap_mm > {LOST_CONTACT_GAP_MM:g}, or "
                f"perpendicularity_max_deg > {LOST_PERPENDICULARITY_DEG:g}"
            )
        return f"{self.key} {'≥' if self.op == '>=' else '≤'} {self.threshold:g}"

    def holds(self, metrics: dict[str, Any] | None) -> bool:
        """False for a run without metrics or without this value (it cannot show it holds)."""
        if metrics is None:
            return False
        if self.op == "completed":
            return metrics.get("outcome") == "completed"
        if self.op == "diverged":
            if metrics.get("outcome") not in (None, "completed"):
                return True
            gap, perp = metrics.get("max_gap_mm"), metrics.get("perpendicularity_max_deg")
            return (_is_number(gap) and gap > LOST_CONTACT_GAP_MM) or (
                _is_number(perp) and perp > LOST_PERPENDICULARITY_DEG
            )
        v = metrics.get(self.key)
        if not _is_number(v):
            return False
        return v >= self.threshold if self.op == ">=" else v <= self.threshold


COMPLETED = Criterion("outcome", "completed")
TIMING = (Criterion("rtf", ">=", 3.0), Criterion("stack_cpu_per_sim_s", "<=", 0.35))
NOMINAL_CRITERIA = (
    COMPLETED,
    Criterion("contact_ratio", ">=", 0.995),
    Criterion("perpendicularity_max_deg", "<=", 10.0),
    Criterion("perpendicularity_p95_deg", "<=", 5.0),
    Criterion("weld_passes_detected", ">=", 4),
    Criterion("weld_rms_error_mm", "<=", 3.0),
    *TIMING,
)
ROBUST_CRITERIA = (
    COMPLETED,
    Criterion("contact_ratio", ">=", 0.98),
    Criterion("perpendicularity_max_deg", "<=", 10.0),
    Criterion("weld_rms_error_mm", "<=", 10.0),
    *TIMING,
)
EE_PD_CRITERIA = (Criterion("outcome", "diverged"),)
# what the displaced PD (the nominal runs) must show in the comparison
DISPLACED_CRITERIA = (
    COMPLETED,
    Criterion("contact_ratio", ">=", 0.995),
    Criterion("max_gap_mm", "<=", LOST_CONTACT_GAP_MM),
    Criterion("perpendicularity_max_deg", "<=", LOST_PERPENDICULARITY_DEG),
)


# Both halves of the controller comparison fly with a ~20 rad/s roll/pitch attitude loop
# (K_R^P = J w^2 with J = 0.17 kg m^2 arm forward, K_R^D for zeta ~0.8: the gains of
# tests/sitl/test_closed_loop.py's comparison), the arm's elastic modes then within reach of
# the loop; with a ~6 rad/s loop both controllers kept the contact (docs/mission.md). Yaw and
# the rest are the shipped ones.
STIFF_ATTITUDE = (
    ("control.attitude.kp_nm_per_rad", [68.0, 68.0, 8.0]),
    ("control.attitude.kd_nm_s_per_rad", [5.4, 5.4, 1.9]),
)


@dataclass(frozen=True)
class Experiment:
    name: str
    scenario: str
    criteria: tuple[Criterion, ...]
    claims: tuple[str, ...]  # quoted from seed-facts.md
    stack_variant: tuple[tuple[str, Any], ...] = ()  # dotted key -> value in stack.yaml
    needs: tuple[str, ...] = ()  # experiments it is compared with


_TIMING_CLAIM = (
    "Real-time factor and CPU: no figure in the paper (its rates: UKF at 1 kHz, controllers "
    "at 500 Hz, motion capture 30–100 Hz)."
)
EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        Experiment(
            "nominal",
            "nominal",
            NOMINAL_CRITERIA,
            (
                "Probe perpendicular to the surface within about 10°.",
                "Air gap always below 1 mm (keep contact).",
                "Raster scan passing over the weld 4 times; contact phase lasts 110 s.",
                "The weld position is estimated all along the scanned surface by linear "
                "regression of the probe positions where the weld is detected, and compared "
                "with the real weld (no error figure is given).",
                _TIMING_CLAIM,
            ),
        ),
        Experiment(
            "mocap_30hz",
            "mocap_30hz",
            ROBUST_CRITERIA,
            ("MoCap rate reduced to 30 Hz: no substantial difference from 100 Hz.",),
        ),
        Experiment(
            "mocap_noisy",
            "mocap_noisy",
            ROBUST_CRITERIA,
            (
                "MoCap white noise of 0.01 m and 2° (comparable to GPS + cameras): errors grow "
                "but the task is still done, contact kept.",
            ),
        ),
        Experiment(
            "wind_6mps",
            "wind_6mps",
            ROBUST_CRITERIA,
            (
                "Wind of about 6 m/s from a fan, from the worst direction (pushing the robot "
                "away from the pipe): almost no effect.",
            ),
        ),
        Experiment(
            "comparison_displaced",
            "nominal",
            DISPLACED_CRITERIA,
            ("The displaced PD (derivative on the vehicle velocity error) is stable.",),
            stack_variant=STIFF_ATTITUDE,
        ),
        Experiment(
            "controller_comparison",
            "nominal",
            EE_PD_CRITERIA,
            (
                "The end-effector PD (derivative on the end-effector velocity error) drives "
                "the system towards instability within seconds; the displaced PD (derivative "
                "on the vehicle velocity error) is stable.",
                "For a 1-DoF elastic joint, full end-effector feedback is unstable whatever "
                "the gains; mixed feedback is stable if the P gain is below the stiffness.",
            ),
            stack_variant=(
                *STIFF_ATTITUDE,
                ("control.position.derivative_feedback", "end_effector"),
            ),
            needs=("comparison_displaced",),
        ),
    )
}


# ---------------------------------------------------------------------------------------------
# Runs and their aggregation (pure)


@dataclass
class RunRecord:
    experiment: str
    seed: int
    run_dir: str
    exit_code: int | None = None  # None: not run (interrupted before it started)
    metrics: dict[str, Any] | None = None  # None: no metrics.json
    error: str = ""  # why there are no metrics (or why the run ended badly)
    wall_s: float = 0.0

    @property
    def label(self) -> str:
        return f"seed {self.seed}"


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


@dataclass
class Stat:
    """A metric over the runs of one experiment."""

    key: str
    direction: str | None
    n_runs: int
    values: list[float] = field(default_factory=list)  # from the runs that have it
    mean: float | None = None
    worst: float | None = None
    lo: float | None = None
    hi: float | None = None

    @property
    def missing(self) -> int:
        return self.n_runs - len(self.values)


def metric_stat(key: str, direction: str | None, runs: Sequence[RunRecord]) -> Stat:
    vals = [float(r.metrics[key]) for r in runs if r.metrics and _is_number(r.metrics.get(key))]
    s = Stat(key, direction, len(runs), vals)
    if vals:
        s.mean = sum(vals) / len(vals)
        s.lo, s.hi = min(vals), max(vals)
        s.worst = s.lo if direction == "min" else s.hi if direction == "max" else None
    return s


def aggregate(runs: Sequence[RunRecord]) -> dict[str, Stat]:
    return {k: metric_stat(k, d, runs) for k, _, d in METRICS}


@dataclass
class Verdict:
    criterion: Criterion
    passed: bool
    failing: list[str]  # "seed N: value" for each run where it does not hold
    scope: str = ""  # whose runs (the comparison has two)


def _no_metrics(r: RunRecord) -> str:
    if r.exit_code is None:
        return "not run"
    extra = f"; {r.error}" if r.error and r.error != "no metrics.json" else ""
    return f"no metrics.json (exit code {r.exit_code}{extra})"


def _shown(r: RunRecord, c: Criterion) -> str:
    if r.metrics is None:
        return f"{r.label}: {_no_metrics(r)}"
    if c.op in ("completed", "diverged"):
        v = r.metrics.get("outcome")
        if c.op == "diverged":
            gap = _fmt("max_gap_mm", r.metrics.get("max_gap_mm"))
            perp = _fmt("perpendicularity_max_deg", r.metrics.get("perpendicularity_max_deg"))
            return f"{r.label}: {v}, max_gap_mm {gap}, perpendicularity_max_deg {perp}"
        return f"{r.label}: {v}"
    return f"{r.label}: {_fmt(c.key, r.metrics.get(c.key))}"


def evaluate(
    criteria: Sequence[Criterion], runs: Sequence[RunRecord], scope: str = ""
) -> list[Verdict]:
    """Each criterion over the runs: it passes when it holds in every run (and there is at
    least one run). A run without metrics fails every criterion."""
    out = []
    for c in criteria:
        failing = [_shown(r, c) for r in runs if not c.holds(r.metrics)]
        if not runs:
            failing = ["no runs"]
        out.append(Verdict(c, not failing, failing, scope))
    return out


def experiment_verdicts(exp: Experiment, results: dict[str, list[RunRecord]]) -> list[Verdict]:
    runs = results.get(exp.name, [])
    verdicts = evaluate(exp.criteria, runs, "end-effector PD" if exp.needs else "")
    if exp.name == "controller_comparison":
        twins = results.get(exp.needs[0], [])
        verdicts += evaluate(DISPLACED_CRITERIA, twins, "displaced PD")
    return verdicts


# ---------------------------------------------------------------------------------------------
# The report (pure)


def _fmt(key: str, v: Any) -> str:
    if v is None:
        return "–"
    if not _is_number(v):
        return str(v)
    return _FORMAT.get(key, "{:.3g}").format(v)


def _stat_cells(s: Stat) -> tuple[str, str]:
    note = f" ({s.missing} n/a)" if s.missing and s.values else ""
    if not s.values:
        return "–", "–"
    mean = _fmt(s.key, s.mean)
    if s.direction is None:
        worst = f"{_fmt(s.key, s.lo)} … {_fmt(s.key, s.hi)}"
    else:
        worst = _fmt(s.key, s.worst)
    return mean, worst + note


def _outcome_cells(runs: Sequence[RunRecord]) -> tuple[str, str]:
    n_done = sum(1 for r in runs if r.metrics and r.metrics.get("outcome") == "completed")
    bad = [
        (r.metrics.get("outcome") if r.metrics else f"no metrics (exit code {r.exit_code})")
        for r in runs
        if not (r.metrics and r.metrics.get("outcome") == "completed")
    ]
    return f"{n_done}/{len(runs)} completed", (bad[0] if bad else "completed")


def _brief(r: RunRecord | None) -> str:
    """Outcome, contact ratio and simulated time of one run."""
    if r is None:
        return "–"
    if r.metrics is None:
        return _no_metrics(r)
    m = r.metrics
    return (f"{m.get('outcome')}, contact {_fmt('contact_ratio', m.get('contact_ratio'))}, "
            f"{_fmt('sim_time_s', m.get('sim_time_s'))} s")  # fmt: skip


def _criteria_for(key: str, criteria: Sequence[Criterion]) -> list[Criterion]:
    return [c for c in criteria if c.key == key]


def _metric_table(exp: Experiment, results: dict[str, list[RunRecord]]) -> list[str]:
    runs = results.get(exp.name, [])
    if exp.name == "controller_comparison":
        twins = results.get(exp.needs[0], [])
        a, b = aggregate(twins), aggregate(runs)
        lines = [
            "| metric | displaced PD mean | displaced PD worst | end-effector PD mean "
            "| end-effector PD worst |",
            "| --- | --- | --- | --- | --- |",
            "| outcome | {} | {} | {} | {} |".format(*_outcome_cells(twins), *_outcome_cells(runs)),
        ]
        for key, _, _ in METRICS:
            lines.append(f"| {key} | {' | '.join(_stat_cells(a[key]))} | "
                         f"{' | '.join(_stat_cells(b[key]))} |")  # fmt: skip
        lines += ["", "| seed | displaced PD | end-effector PD |", "| --- | --- | --- |"]
        by_seed = {r.seed: r for r in twins}
        for r in runs:
            lines.append(f"| {r.seed} | {_brief(by_seed.get(r.seed))} | {_brief(r)} |")
        return lines
    stats = aggregate(runs)
    verdicts = {id(v.criterion): v for v in evaluate(exp.criteria, runs)}
    lines = [
        "| metric | mean | worst | acceptance | verdict |",
        "| --- | --- | --- | --- | --- |",
    ]

    def acc(key: str) -> tuple[str, str]:
        cs = _criteria_for(key, exp.criteria)
        if not cs:
            return "", ""
        vs = [verdicts[id(c)] for c in cs]
        return "; ".join(c.text for c in cs), ("pass" if all(v.passed for v in vs) else "FAIL")

    lines.append("| outcome | {} | {} | {} | {} |".format(*_outcome_cells(runs), *acc("outcome")))
    for key, _, _ in METRICS:
        mean, worst = _stat_cells(stats[key])
        lines.append(f"| {key} | {mean} | {worst} | {' | '.join(acc(key))} |")
    return lines


def _run_lines(runs: Sequence[RunRecord]) -> list[str]:
    out = []
    for r in runs:
        if r.exit_code is None:
            what = "not run"
        elif r.metrics is None:
            what = f"**crashed**: {_no_metrics(r)}"
        else:
            what = f"{r.metrics.get('outcome')} (exit code {r.exit_code})"
            if r.error:
                what += f"; {r.error}"
        out.append(f"- {r.label}: {what} — `{r.run_dir}`")
    return out


def render_markdown(results: dict[str, list[RunRecord]], header: dict[str, Any]) -> str:
    """experiments.md: a summary, then per experiment its metrics table, its acceptance and the
    paper's claims. ``results``: experiment name -> its runs (in seed order)."""
    names = [n for n in EXPERIMENTS if n in results]
    lines = [
        "# OTHex SITL experiments",
        "",
        f"{header.get('created', '')}: lockstep SITL, {header.get('seeds')} seed(s) per "
        f"experiment (scenario seed + i), {header.get('jobs')} run(s) at a time, on "
        f"{header.get('host', 'this machine')}. Acceptance: issue 10; claims: seed-facts.md "
        "(the paper and its technical report). Mean and worst over the seeds (worst: the "
        "minimum of what should be high, the maximum of what should be low; a range where "
        "neither). A criterion passes when it holds in every seed; a run without metrics "
        "fails all.",
        "",
        "| experiment | runs | acceptance | failing criteria |",
        "| --- | --- | --- | --- |",
    ]
    all_pass = True
    for n in names:
        runs = results[n]
        vs = experiment_verdicts(EXPERIMENTS[n], results)
        ok = all(v.passed for v in vs)
        all_pass &= ok
        n_metrics = sum(1 for r in runs if r.metrics is not None)
        failing = ", ".join(
            (f"{v.scope}: " if v.scope else "") + v.criterion.text for v in vs if not v.passed
        )
        lines.append(
            f"| {n} | {n_metrics}/{len(runs)} with metrics | {'pass' if ok else 'FAIL'} "
            f"| {failing or '–'} |"
        )
    lines += ["", f"Overall: **{'pass' if all_pass else 'FAIL'}**", ""]
    for n in names:
        exp = EXPERIMENTS[n]
        title = f"## {n}"
        if exp.stack_variant:
            change = ", ".join(f"`{k}: {v}`" for k, v in exp.stack_variant)
            title += f" (scenario {exp.scenario}, stack with {change})"
        elif exp.scenario != n:
            title += f" (scenario {exp.scenario})"
        lines += [title, "", *_metric_table(exp, results), ""]
        lines.append("Acceptance:")
        lines.append("")
        for v in experiment_verdicts(exp, results):
            scope = f"{v.scope}: " if v.scope else ""
            mark = "pass" if v.passed else "FAIL — " + "; ".join(v.failing)
            lines.append(f"- {scope}{v.criterion.text}: {mark}")
        lines += ["", "Paper:", ""]
        lines += [f"- {c}" for c in exp.claims]
        lines += ["", "Runs:", ""]
        lines += _run_lines(results[n])
        if exp.needs:
            lines.append(f"- displaced PD: the runs of {', '.join(exp.needs)} above")
        lines.append("")
    return "\n".join(lines)


def all_passed(results: dict[str, list[RunRecord]]) -> bool:
    exps = [EXPERIMENTS[n] for n in results if n in EXPERIMENTS]
    return all(v.passed for e in exps for v in experiment_verdicts(e, results))


# ---------------------------------------------------------------------------------------------
# Selection, seeds, the stack variant


def select(only: str | None) -> list[str]:
    """Experiment names in their fixed order; unknown names raise ValueError."""
    if not only:
        return list(EXPERIMENTS)
    wanted = [s.strip() for s in only.split(",") if s.strip()]
    unknown = [w for w in wanted if w not in EXPERIMENTS]
    if unknown:
        raise ValueError(f"unknown experiment(s) {unknown}; known: {', '.join(EXPERIMENTS)}")
    chosen = set(wanted)
    for w in wanted:
        chosen.update(EXPERIMENTS[w].needs)
    return [n for n in EXPERIMENTS if n in chosen]


def scenario_seed(scenario: str, scenarios_dir: Path = Path("config/scenarios")) -> int:
    """The ``seed`` of a scenario file (a name in ``scenarios_dir`` or a path), ``extends``
    followed as the simulator does (a sibling file of that name)."""
    is_path = scenario.endswith((".yaml", ".yml"))
    path = Path(scenario) if is_path else scenarios_dir / f"{scenario}.yaml"
    for _ in range(6):
        data = yaml.safe_load(path.read_text()) or {}
        if "seed" in data:
            return int(data["seed"])
        base = data.get("extends")
        if not isinstance(base, str):
            break
        path = path.with_name(f"{base}.yaml")
    raise ValueError(f"{scenario}: no seed in the scenario or what it extends")


PLAN_FILE = "plan_displaced_pd.traj.csv"


def write_plan(stack: Path, out: Path) -> Path:
    """The mission of ``stack`` planned with its own (displaced-PD) controller, for the
    comparison's end-effector-PD runs. Raises RuntimeError if the planner fails."""
    mission = yaml.safe_load(stack.read_text())["mission"]["mission_file"]
    path = out / PLAN_FILE
    cmd = [sys.executable, "-m", "flightstack.cli", "plan", "--mission", mission,
           "--out", str(path), "--config", str(stack)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"planning {mission} failed: {done.stderr.strip()[-500:]}")
    return path


def write_stack_variant(base: Path, changes: Sequence[tuple[str, Any]], out: Path) -> Path:
    """A copy of ``base`` with the dotted keys in ``changes`` set. The text is kept (comments
    too) when each key's line can be edited in place, and checked by parsing: the result must
    differ from ``base`` in exactly those keys; otherwise it is written by PyYAML."""
    text = base.read_text()
    want = yaml.safe_load(text)
    for dotted, value in changes:
        node = want
        *parents, leaf = dotted.split(".")
        for p in parents:
            node = node[p]
        if leaf not in node:
            raise KeyError(f"{base}: no key {dotted}")
        node[leaf] = value
    edited = text
    for dotted, value in changes:
        leaf = dotted.rsplit(".", 1)[-1]
        pattern = re.compile(rf"^(\s*{re.escape(leaf)}:\s*)(\[[^\]\n]*\]|\S+)", re.M)
        if len(pattern.findall(edited)) != 1:
            edited = None
            break
        edited = pattern.sub(lambda m, v=value: m.group(1) + str(v), edited)
    note = "".join(f"# tools/experiments: config/stack.yaml with {k}: {v}\n" for k, v in changes)
    if edited is not None and yaml.safe_load(edited) == want:
        out.write_text(note + edited)
    else:
        out.write_text(note + yaml.safe_dump(want, sort_keys=False))
    return out


# ---------------------------------------------------------------------------------------------
# Running (processes)


@dataclass
class Job:
    record: RunRecord
    cmd: list[str]
    proc: subprocess.Popen | None = None
    t0: float = 0.0
    interrupted_at: float | None = None
    timed_out: bool = False


def _read_metrics(run_dir: Path) -> tuple[dict | None, str]:
    path = run_dir / "metrics.json"
    if not path.exists():
        return None, "no metrics.json"
    try:
        return json.loads(path.read_text()), ""
    except (OSError, ValueError) as e:
        return None, f"unreadable metrics.json: {e}"


def _start(job: Job, cwd: Path) -> None:
    run_dir = Path(job.record.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "metrics.json").unlink(missing_ok=True)  # a reused folder: never a stale result
    with (run_dir / "console.log").open("w") as log:
        # its own session: a time-out can end the run's whole process group (its simulator and
        # daemon); Ctrl-C is forwarded to it by run_all
        job.proc = subprocess.Popen(
            job.cmd, cwd=cwd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
    job.t0 = time.monotonic()


def _finish(job: Job) -> None:
    r = job.record
    r.exit_code = job.proc.returncode
    r.wall_s = time.monotonic() - job.t0
    r.metrics, err = _read_metrics(Path(r.run_dir))
    if job.timed_out:
        err = f"timed out after {r.wall_s:.0f} s" + (f"; {err}" if err else "")
    r.error = err


def _interrupt(job: Job) -> None:
    if job.proc is not None and job.proc.poll() is None and job.interrupted_at is None:
        job.proc.send_signal(signal.SIGINT)  # sitl stops its simulator and daemon cleanly
        job.interrupted_at = time.monotonic()


def _kill_group(job: Job) -> None:
    if job.proc is not None and job.proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(job.proc.pid, signal.SIGKILL)
        job.proc.wait()


def run_all(
    jobs: list[Job], parallel: int, cwd: Path, timeout_s: float, grace_s: float = 30.0, log=print
) -> bool:
    """Runs the jobs, ``parallel`` at a time. Returns False when interrupted (the runs not
    started keep ``exit_code None``)."""
    pending = list(jobs)
    running: list[Job] = []
    done = 0
    try:
        while pending or running:
            while pending and len(running) < parallel:
                job = pending.pop(0)
                _start(job, cwd)
                running.append(job)
                log(f"experiments: started {job.record.experiment} {job.record.label} "
                    f"-> {job.record.run_dir}")  # fmt: skip
            time.sleep(0.5)
            now = time.monotonic()
            for job in list(running):
                if job.proc.poll() is None:
                    if now - job.t0 > timeout_s and job.interrupted_at is None:
                        job.timed_out = True
                        _interrupt(job)
                    elif job.interrupted_at is not None and now - job.interrupted_at > grace_s:
                        _kill_group(job)
                    continue
                running.remove(job)
                _finish(job)
                done += 1
                r = job.record
                m = r.metrics
                what = (
                    f"{m.get('outcome')}, contact {_fmt('contact_ratio', m.get('contact_ratio'))}"
                    if m
                    else f"FAILED: {r.error} (exit code {r.exit_code})"
                )
                log(f"experiments: [{done}/{len(jobs)}] {r.experiment} {r.label}: {what} "
                    f"in {r.wall_s:.0f} s")  # fmt: skip
    except KeyboardInterrupt:
        log("experiments: interrupted: stopping the running runs")
        for job in running:
            _interrupt(job)
        deadline = time.monotonic() + grace_s
        for job in running:
            try:
                job.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _kill_group(job)
            _finish(job)
        return False
    return True


def plan_jobs(
    names: Sequence[str],
    seeds: int,
    out: Path,
    stack: Path,
    duration: float | None,
    scenarios_dir: Path = Path("config/scenarios"),
) -> tuple[list[Job], dict[str, list[RunRecord]]]:
    results: dict[str, list[RunRecord]] = {n: [] for n in names}
    per_exp: dict[str, list[Job]] = {n: [] for n in names}
    for n in names:
        exp = EXPERIMENTS[n]
        config = stack
        if exp.stack_variant:
            # The same plan as the displaced PD's: the planner's control-aware check simulates
            # the configured controller, and with the end-effector PD it refuses to plan.
            changes = (*exp.stack_variant, ("mission.plan_file", str(out / PLAN_FILE)))
            config = write_stack_variant(stack, changes, out / f"stack_{n}.yaml")
        base = scenario_seed(exp.scenario, scenarios_dir)
        for i in range(seeds):
            seed = base + i
            run_dir = out / n / str(seed)
            cmd = [
                sys.executable, "-m", "flightstack.cli", "sitl",
                "--scenario", exp.scenario, "--seed", str(seed),
                "--out", str(run_dir), "--config", str(config),
            ]  # fmt: skip
            if duration is not None:
                cmd += ["--duration", str(duration)]
            rec = RunRecord(n, seed, str(run_dir))
            results[n].append(rec)
            per_exp[n].append(Job(rec, cmd))
    # seed 0 of every experiment first, then seed 1, ...: an early look at each
    order = [per_exp[n][i] for i in range(seeds) for n in names]
    return order, results


def write_outputs(out: Path, results: dict[str, list[RunRecord]], header: dict) -> str:
    md = render_markdown(results, header)
    (out / "experiments.md").write_text(md + "\n")
    doc = {
        **header,
        "experiments": {
            n: {
                "scenario": EXPERIMENTS[n].scenario,
                "stack_variant": dict(EXPERIMENTS[n].stack_variant),
                "passed": all(v.passed for v in experiment_verdicts(EXPERIMENTS[n], results)),
                "runs": [
                    {
                        "seed": r.seed,
                        "run_dir": r.run_dir,
                        "exit_code": r.exit_code,
                        "wall_s": r.wall_s,
                        "error": r.error,
                        "metrics": r.metrics,
                    }
                    for r in runs
                ],
            }
            for n, runs in results.items()
        },
    }
    (out / "experiments.json").write_text(json.dumps(doc, indent=1) + "\n")
    return md


def load_results(out: Path) -> tuple[dict[str, list[RunRecord]], dict]:
    """The runs and the header of an ``experiments.json`` written by :func:`write_outputs`."""
    doc = json.loads((out / "experiments.json").read_text())
    exps = doc.pop("experiments")
    results = {
        n: [
            RunRecord(n, r["seed"], r["run_dir"], r["exit_code"], r["metrics"], r["error"],
                      r["wall_s"])
            for r in e["runs"]
        ]
        for n, e in exps.items()
        if n in EXPERIMENTS
    }  # fmt: skip
    return results, doc


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tools/experiments",
        description="The paper's experiments in lockstep SITL over several seeds: "
        "experiments.md (mean/worst, acceptance, the paper's claims) and experiments.json.",
    )
    p.add_argument("--seeds", type=int, default=3, help="seeds per experiment (default 3)")
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="runs at a time (default 1: a run is 2 processes, pipelined on 2 cores; its speed "
        "figures, the real-time factor and the stack's CPU, are a run's own only alone)",
    )
    p.add_argument("--out", type=Path, default=None, help="default runs/experiments-<time>")
    p.add_argument("--only", default=None, help=f"comma-separated: {', '.join(EXPERIMENTS)}")
    p.add_argument("--config", type=Path, default=Path("config/stack.yaml"), help="base stack")
    p.add_argument(
        "--duration", type=float, default=None, help="simulated s per run at most (sitl's default)"
    )
    p.add_argument("--timeout", type=float, default=1800.0, help="wall s per run, then stopped")
    p.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="DIR",
        help="no runs: rewrite DIR/experiments.md from DIR/experiments.json",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    given = sys.argv[1:] if argv is None else argv
    if any(a.split("=")[0] in ("--random", "--replay", "--report-campaign") for a in given):
        from .campaign import main as campaign_main  # the randomized campaign (issue 18)

        return campaign_main(list(given))
    args = make_parser().parse_args(argv)
    if args.report is not None:
        results, header = load_results(args.report)
        print(write_outputs(args.report, results, header))
        return 0 if all_passed(results) else 1
    try:
        names = select(args.only)
    except ValueError as e:
        print(f"experiments: {e}", file=sys.stderr)
        return 2
    if args.seeds < 1 or args.jobs < 1:
        print("experiments: --seeds and --jobs must be at least 1", file=sys.stderr)
        return 2
    if not args.config.exists():
        print(f"experiments: {args.config} not found (run from the repository)", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"experiments-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    jobs, results = plan_jobs(names, args.seeds, out, args.config, args.duration)
    if any(EXPERIMENTS[n].stack_variant for n in names):
        try:
            write_plan(args.config, out)
        except RuntimeError as e:
            print(f"experiments: {e}", file=sys.stderr)
            return 2
    header = {
        "created": time.strftime("%Y-%m-%d %H:%M:%S"),
        "seeds": args.seeds,
        "jobs": args.jobs,
        "host": f"{os.uname().nodename} ({os.cpu_count()} CPUs)",
        "command": " ".join(["tools/experiments", *(argv if argv is not None else sys.argv[1:])]),
    }
    print(f"experiments: {len(jobs)} run(s) of {', '.join(names)}, {args.jobs} at a time, "
          f"in {out}", flush=True)  # fmt: skip
    complete = run_all(
        jobs, args.jobs, Path.cwd(), args.timeout, log=lambda s: print(s, flush=True)
    )
    md = write_outputs(out, results, header)
    print(md)
    print(f"experiments: wrote {out}/experiments.md and experiments.json")
    if not complete:
        return 130
    return 0 if all_passed(results) else 1


if __name__ == "__main__":
    sys.exit(main())
