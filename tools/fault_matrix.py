"""``tools/fault_matrix``: every fault the simulator has, in every phase of the inspection, in
lockstep SITL, with what the vehicle did about it.

Per seed, a fault-free reference flight of the short mission (one pass of
``config/missions/pipe_weld.yaml``, as ``tests/sitl``) gives the phases' start and end times;
lockstep is reproducible for a seed, so a fault scheduled at a phase's time lands in that phase
(the table says where it did land, from the run's own ``mission`` topic). Then one flight per
fault x phase x seed: ``flightstack sitl`` with the scenario ``nominal`` plus the fault, starting
``PHASE_OFFSET`` of the way into the phase.

Per run it reads the run's ``log.ulg`` (truth, events, mission) and ``metrics.json`` and writes
one row: outcome, the safe state reached, the detection latency (the first failsafe after the
fault), the smallest propeller clearance to the pipe, the touchdown's vertical speed, whether
the probe touched the pipe again after the failsafe, whether the log reads to the end. A row
passes when: no propeller came within ``MIN_CLEARANCE_M`` of the pipe; the touchdown was at most
``MAX_TOUCHDOWN_M_S`` (or the fault is one where the motors are cut by design, ``MOTOR_CUT``);
the outcome names the fault (``Fault.reasons``) or, for a fault the stack must ride through
(``Fault.ride_through``), the mission completed (a completed mission passes otherwise only
where ``completion_accepted`` allows it: a burst, the landing, a contact-only sensor after
the scan); the log is complete. Output:
``DIR/fault_matrix.md`` and ``.json``, printed too; exit 0 when every row passes.

Not in the matrix, and why (listed in the output): executive overruns (in lockstep the clock
waits for the stack: there are none; ``tests/sitl/test_realtime_overrun.py`` is the wall-clock
case), a battery draining to its threshold (its charge, not a start time, sets the phase: one
SITL test, ``test_a_draining_battery_lands``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import socket
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from othex_ground.analyze.logsource import open_log  # noqa: E402
from othex_ground.experiments import Job, RunRecord, run_all  # noqa: E402
from othex_ground.sitl_log import resolved_scenario_text  # noqa: E402

RUN_ORDER = ("scan", "push", "detach", "takeoff", "approach", "landing")
MIN_CLEARANCE_M = 0.05  # the mission's tolerances.min_clearance_m
MAX_TOUCHDOWN_M_S = 1.0
PHASE_OFFSET = 0.4  # the fault starts this fraction of the way into its phase...
# ...but for the take-off, whose first half is the motor start on the ground: the climb
PHASE_OFFSETS = {"takeoff": 0.75}
BURST_S = 1.0  # a garbage burst: the stack must ride it through
SUSTAINED_S = 1000.0

# The inspection's phases as the fault matrix names them -> the mission phases they span
PHASES: dict[str, tuple[str, ...]] = {
    "takeoff": ("takeoff",),
    "approach": ("approach",),
    "push": ("contact",),
    "scan": ("scan",),
    "detach": ("detach",),
    "landing": ("landing",),
}

# Magnitudes: noisy x the scenario's own std; delayed in s; thrust_loss a fraction
NOISY = {"imu": 50.0, "mocap": 1000.0, "ec": 50.0, "motors": 50.0, "servos": 50.0}
DELAY_S = 0.2
KINDS = ("off", "stuck", "noisy", "delayed", "garbage")


@dataclass(frozen=True)
class Fault:
    name: str
    device: str = ""  # "" for the faults that are not the simulator's (gcs, log)
    kind: str = ""
    index: int = 0
    magnitude: float = 0.0
    duration_s: float = SUSTAINED_S
    reasons: tuple[str, ...] = ()  # outcomes that name it ("aborted: <reason>"; "x:" a prefix)
    ride_through: bool = False  # must complete
    motor_cut: str = ""  # why a controlled landing is impossible, when it is (not judged)
    log_cut: bool = False  # the fault is the log's: it reads to the failure, not to the end

    def scenario_faults(self, t0: float) -> list[dict]:
        if not self.device:
            return []
        return [
            dict(device=self.device, kind=self.kind, index=self.index, start_s=round(t0, 3),
                 duration_s=self.duration_s, magnitude=self.magnitude)
        ]  # fmt: skip


_LINK_REASONS = {
    "imu": ("imu fault", "tk3 link lost", "estimator unhealthy"),
    "mocap": ("mocap lost", "end-effector mocap lost", "estimator unhealthy"),
    "ec": ("EC instrument lost", "no contact", "contact lost"),
    "motors": ("motor lost", "motor telemetry lost", "tk3 link lost", "estimator unhealthy"),
    "servos": ("arm fault",),
}


FIVE_ROTORS = (
    "no controlled landing on five rotors: with any one rotor at zero thrust, the other five "
    "cannot hold the static wrench at the hover pose (A[:, others] u = g(q) has no solution "
    "with u in [15^2, 75^2] (rev/s)^2 at any roll and pitch within 30 deg: a linear program on "
    "flightstack.model for each of the six), so the vehicle comes down as it can; the "
    "touchdown is not judged, the clearance and the outcome are"
)


def catalogue() -> list[Fault]:
    out: list[Fault] = []
    parts = [("imu", 0, "imu"), ("mocap", 0, "mocap_othex"), ("mocap", 1, "mocap_ee"),
             ("ec", 0, "ec"), ("motors", 0, "motors"), ("servos", 1, "servos")]  # fmt: skip
    for device, index, label in parts:
        for kind in KINDS:
            if label == "mocap_ee" and kind in ("delayed", "garbage"):
                continue  # they act on the whole stream: the rows of mocap_othex
            mag = {"noisy": NOISY[device], "delayed": DELAY_S, "garbage": 1.0}.get(kind, 0.0)
            out.append(
                Fault(
                    f"{label}_{kind}", device, kind, index, mag,
                    duration_s=BURST_S if kind == "garbage" else SUSTAINED_S,
                    reasons=_LINK_REASONS[device],
                    # tk3 frames keep their framing under garbage (the judge sees the
                    # values); on the other links p = 1 is the link lost for a second,
                    # which their loss failsafe (0.3 s) answers
                    ride_through=kind == "garbage" and device in ("imu", "motors"),
                )
            )  # fmt: skip
    out.append(Fault("motor_stall", "motors", "stall", 0, reasons=("motor lost",),
                     motor_cut=FIVE_ROTORS))  # fmt: skip
    out.append(Fault("rotor_lost", "motors", "thrust_loss", 2, 1.0, reasons=("motor lost",),
                     motor_cut=FIVE_ROTORS))  # fmt: skip
    out.append(Fault("servo_stall", "servos", "stall", 1, reasons=("arm fault",)))
    out.append(Fault("gcs_abort", reasons=("operator abort",)))
    out.append(Fault("log_write_failure", reasons=("log write failed",), log_cut=True))
    return out


NOT_IN_MATRIX = {
    "executive overruns": "lockstep waits for the stack: no slips by construction; the "
    "wall-clock case is tests/sitl/test_realtime_overrun.py",
    "battery draining": "one row, not one per phase: the pack's charge sets when it crosses "
    "the threshold (tests/sitl/test_failsafes.py test_a_draining_battery_lands: a pack with "
    "4.38 of its 5 Ah used passes preflight at 14.30 V and trips 7 s into the scan)",
}


# ---- the runs -------------------------------------------------------------------------------


def short_mission(path: Path) -> Path:
    m = yaml.safe_load((ROOT / "config/missions/pipe_weld.yaml").read_text())
    m["pattern"]["passes"] = 1
    m["region"]["axial_range_m"] = [-0.02, 0.10]
    m["region"]["angular_range_deg"] = [90.0, 90.0]
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    return path


def _set(d: dict, dotted: str, value: Any) -> None:
    *head, last = dotted.split(".")
    for k in head:
        d = d[k]
    d[last] = value


def write_inputs(run_dir: Path, faults: list[dict], stack_changes: dict[str, Any]) -> list[str]:
    run_dir.mkdir(parents=True, exist_ok=True)
    sc = yaml.safe_load(resolved_scenario_text("nominal"))
    sc["faults"] = faults
    (run_dir / "scenario_in.yaml").write_text(yaml.safe_dump(sc, sort_keys=False))
    st = yaml.safe_load((ROOT / "config/stack.yaml").read_text())
    st["mission"]["mission_file"] = str(short_mission(run_dir / "mission_in.yaml"))
    for k, v in stack_changes.items():
        _set(st, k, v)
    (run_dir / "stack_in.yaml").write_text(yaml.safe_dump(st, sort_keys=False))
    return [
        sys.executable, "-m", "flightstack.cli", "sitl",
        "--scenario", str(run_dir / "scenario_in.yaml"),
        "--config", str(run_dir / "stack_in.yaml"),
        "--out", str(run_dir / "run"), "--duration", "150",  # (its console.log goes there)
    ]  # fmt: skip


class GroundStation(threading.Thread):
    """Sends the abort (MAV_CMD_NAV_RETURN_TO_LAUNCH) once the vehicle's clock passes
    ``t_abort_s``, as a pymavlink ground station on 127.0.0.1 would."""

    def __init__(self, t_abort_s: float):
        super().__init__(daemon=True)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.t_abort_s = t_abort_s
        self.stop = threading.Event()
        self.acked: list[int] = []

    def run(self) -> None:
        from pymavlink import mavutil

        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=255)
        try:
            while not self.stop.is_set():
                m = gcs.recv_match(type=["LOCAL_POSITION_NED", "COMMAND_ACK"], blocking=True,
                                   timeout=0.5)  # fmt: skip
                if m is None:
                    continue
                if m.get_type() == "COMMAND_ACK":
                    self.acked.append(m.result)
                    return
                if m.time_boot_ms >= self.t_abort_s * 1e3:
                    gcs.mav.command_long_send(
                        1, 1, mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0
                    )
                    time.sleep(0.2)
        finally:
            gcs.close()


# ---- reading a run --------------------------------------------------------------------------


@dataclass
class Flight:
    metrics: dict
    truth: dict[str, np.ndarray]
    events: list[tuple[float, str, str]]
    mission: dict[str, np.ndarray]
    log_complete: bool
    log_error: str = ""


def console_outcome(run: Path) -> str:
    """The mission's last word as the SITL console saw it on the bus (a cut log lacks it)."""
    try:
        text = (run / "console.log").read_text()
    except OSError:
        return ""
    found = ""
    for line in text.splitlines():
        if "mission aborted: " in line:
            found = "aborted: " + line.split("mission aborted: ", 1)[1].strip()
        elif "mission: landing -> completed" in line:
            found = "completed"
    return found


def read_flight(run: Path) -> Flight | None:
    try:
        metrics = json.loads((run / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    try:
        log = open_log(run / "log.ulg")
        ev = log.topic("events")
        cols = zip(ev["t_pub_s"], ev["source"], ev["text"], strict=True)
        events = [(float(t), str(s), str(x)) for t, s, x in cols]
        truth = {k: np.asarray(v) for k, v in log.topic("truth").items()}
        mission = {k: np.asarray(v) for k, v in log.topic("mission").items()}
    except Exception as e:  # a log that does not read is the finding
        return Flight(metrics, {}, [], {}, False, f"{type(e).__name__}: {e}")
    # complete: the executive's last words (its tasks stopped) are in it
    complete = any("task(s) stopped" in x for _, _, x in events)
    return Flight(metrics, truth, events, mission, complete, "" if complete else "no stop event")


def phase_spans(f: Flight) -> dict[str, tuple[float, float]]:
    t, ph = f.mission["t_pub_s"], [str(p) for p in f.mission["phase"]]
    spans: dict[str, tuple[float, float]] = {}
    for name, mission_phases in PHASES.items():
        idx = [i for i, p in enumerate(ph) if p in mission_phases]
        if idx:
            spans[name] = (float(t[idx[0]]), float(t[min(idx[-1] + 1, len(t) - 1)]))
    return spans


def phase_at(f: Flight, t_s: float) -> str:
    k = int(np.searchsorted(f.mission["t_pub_s"], t_s, side="right")) - 1
    return str(f.mission["phase"][max(k, 0)])


def touchdown_speed(truth: dict[str, np.ndarray], t_from: float) -> float | None:
    """The vertical speed at the first touchdown after ``t_from`` (feet reaching the ground
    after the vehicle was airborne): the largest downward speed in the 50 ms before it."""
    t, feet, vz = truth["t_pub_s"], truth["feet_on_ground"], truth["v_W_R_z"]
    after = t >= t_from
    airborne = np.flatnonzero(after & (feet == 0))
    if not airborne.size:
        return None
    down = np.flatnonzero((np.arange(len(t)) > airborne[0]) & (feet > 0))
    if not down.size:
        return None
    k = down[0]
    win = (t >= t[k] - 0.05) & (t <= t[k])
    return float(max(0.0, -vz[win].min()))


@dataclass
class Row:
    fault: str
    phase: str
    seed: int
    run_dir: str
    t_fault_s: float
    phase_at_fault: str = ""
    outcome: str = "no run"
    safe_state: str = ""
    detection_s: float | None = None
    clearance_m: float | None = None
    touchdown_m_s: float | None = None
    touched_again: bool | None = None
    log_complete: bool = False
    passed: bool = False
    why: list[str] = field(default_factory=list)


def judge(row: Row, fault: Fault, f: Flight | None) -> Row:
    if f is None:
        row.why.append("no metrics.json")
        return row
    row.outcome = str(f.metrics.get("outcome"))
    row.log_complete = f.log_complete
    if fault.log_cut and f.truth:  # read (to its failure); the outcome went out on the bus
        row.log_complete = True
        row.outcome = console_outcome(Path(row.run_dir)) or row.outcome
    if not row.log_complete:
        row.why.append(f"log incomplete ({f.log_error})")
    if not f.truth:
        return row
    tr = f.truth
    row.phase_at_fault = phase_at(f, row.t_fault_s) if f.mission else ""
    row.clearance_m = float(tr["clearance_m"].min())
    row.touchdown_m_s = touchdown_speed(tr, row.t_fault_s)
    failsafes = [t for t, _, x in f.events if t >= row.t_fault_s - 0.01 and "failsafe" in x]
    t_fs = failsafes[0] if failsafes else None
    row.detection_s = None if t_fs is None else t_fs - row.t_fault_s
    if t_fs is not None:
        sel = tr["t_pub_s"] >= t_fs
        force, t = tr["contact_force_n"][sel], tr["t_pub_s"][sel]
        off = np.flatnonzero(force == 0.0)
        row.touched_again = bool(off.size and np.any(force[t > t[off[0]] + 0.5] > 0.0))
    w_end = max(abs(float(tr[f"w_hz_{i}"][-1])) for i in range(1, 7))
    on_feet = tr["feet_on_ground"][-1] >= 3
    row.safe_state = ("on its feet" if on_feet else "on the ground, not on its feet") + (
        ", motors stopped" if w_end < 2.0 else f", props at {w_end:.0f} rev/s"
    )
    if row.clearance_m < MIN_CLEARANCE_M:
        row.why.append(f"propeller {row.clearance_m:.3f} m from the pipe")
    hard = row.touchdown_m_s is not None and row.touchdown_m_s > MAX_TOUCHDOWN_M_S
    if hard and not fault.motor_cut:
        row.why.append(f"touchdown at {row.touchdown_m_s:.2f} m/s")
    if row.touched_again:
        row.why.append("the probe touched the pipe again")
    reason = row.outcome.removeprefix("aborted: ")
    if fault.ride_through:
        if row.outcome != "completed":
            row.why.append(f"a short {fault.kind} burst must be ridden through: {row.outcome}")
    elif row.outcome == "completed":
        if not completion_accepted(fault, row.phase_at_fault or row.phase):
            row.why.append("completed without naming the fault")
    elif not any(
        reason == r or (r.endswith(":") and row.outcome.startswith(r)) for r in fault.reasons
    ):
        row.why.append(f"the outcome does not name the fault ({row.outcome})")
    row.passed = not row.why
    return row


# Sensors only the contact needs: the EC instrument and the end-effector's MoCap body.
_CONTACT_ONLY = {("ec", 0), ("mocap", 1)}
_AFTER_SCAN = ("detach", "landing")


def completion_accepted(fault: Fault, phase: str) -> bool:
    """Whether a completed mission is a right outcome for a fault (not ridden through by
    definition) that started in ``phase`` (a mission phase): a burst (the stack may ride a
    short one through, or abort naming it); any fault in the landing (the inspection is over:
    it can only ask for the landing already flown); a sensor only the contact needs, after the
    scan. Anything else must be named by the outcome."""
    if fault.duration_s <= BURST_S or phase == "landing":
        return True
    return (fault.device, fault.index) in _CONTACT_ONLY and phase in _AFTER_SCAN


# ---- the matrix -----------------------------------------------------------------------------


def _fmt(v: Any, f: str = "{:.2f}") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f.format(v) if isinstance(v, float) else str(v)


def render(rows: list[Row], header: dict) -> str:
    n_pass = sum(r.passed for r in rows)
    lines = [
        "# Fault matrix (lockstep SITL, short mission)",
        "",
        f"{header['when']}; seeds {header['seeds']}; {n_pass}/{len(rows)} rows pass. "
        f"Command: `{header['command']}`.",
        "",
        "| fault | phase | seed | at | outcome | safe state | detect s | clearance m | "
        "touchdown m/s | probe again | log | pass |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r.fault} | {r.phase} | {r.seed} | {r.phase_at_fault or '-'} | {r.outcome} | "
            f"{r.safe_state or '-'} | {_fmt(r.detection_s)} | {_fmt(r.clearance_m, '{:.3f}')} | "
            f"{_fmt(r.touchdown_m_s)} | {_fmt(r.touched_again)} | "
            f"{'complete' if r.log_complete else 'INCOMPLETE'} | "
            f"{'yes' if r.passed else 'NO: ' + '; '.join(r.why)} |"
        )
    cuts = {f.name: f.motor_cut for f in catalogue() if f.motor_cut}
    lines += ["", "No controlled landing possible (touchdown not judged):", ""]
    lines += [f"- `{k}`: {v}" for k, v in cuts.items()]
    lines += ["", "Not in the matrix:", ""]
    lines += [f"- {k}: {v}" for k, v in NOT_IN_MATRIX.items()]
    return "\n".join(lines)


def write_report(out: Path, judged: list[Row], header: dict) -> str:
    md = render(judged, header)
    (out / "fault_matrix.md").write_text(md + "\n")
    (out / "fault_matrix.json").write_text(
        json.dumps({**header, "rows": [r.__dict__ for r in judged]}, indent=1, default=str)
    )
    print(md)
    print(f"fault_matrix: wrote {out / 'fault_matrix.md'}", file=sys.stderr)
    return md


def rejudge(out: Path, argv: list[str] | None) -> int:
    doc = json.loads((out / "fault_matrix.json").read_text())
    by_name = {f.name: f for f in catalogue()}
    ran = [
        r
        for r in doc["rows"]
        if (Path(r["run_dir"]) / "metrics.json").exists() and r["fault"] in by_name
    ]  # (a fault no longer in the catalogue is left out too)
    judged = [
        judge(Row(r["fault"], r["phase"], r["seed"], r["run_dir"], r["t_fault_s"]),
              by_name[r["fault"]], read_flight(Path(r["run_dir"])))
        for r in ran
    ]  # fmt: skip
    if len(ran) < len(doc["rows"]):
        print(f"fault_matrix: {len(doc['rows']) - len(ran)} of {len(doc['rows'])} rows not "
              "run (a matrix stopped early): left out", file=sys.stderr)  # fmt: skip
    header = {k: v for k, v in doc.items() if k != "rows"}
    md = render(judged, header)
    (out / "fault_matrix.md").write_text(md + "\n")
    # the json keeps the rows not run (a matrix stopped early can be judged again later)
    judged_dirs = {r.run_dir: r.__dict__ for r in judged}
    rows = [judged_dirs.get(r["run_dir"], r) for r in doc["rows"]]
    (out / "fault_matrix.json").write_text(
        json.dumps({**header, "rows": rows}, indent=1, default=str)
    )
    print(md)
    return 0 if all(r.passed for r in judged) else 1


def main(argv: list[str] | None = None) -> int:
    names = [f.name for f in catalogue()]
    p = argparse.ArgumentParser(prog="tools/fault_matrix", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--seeds", type=int, default=2, help="seeds per fault and phase (default 2)")
    p.add_argument("--seed-from", type=int, default=0, metavar="K",
                   help="the first seed is the scenario's plus K (default 0)")  # fmt: skip
    p.add_argument("--phases", default=",".join(PHASES), help=f"of {','.join(PHASES)}")
    p.add_argument("--faults", default="", help=f"comma-separated, of {','.join(names)} (all)")
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2)")
    p.add_argument("--out", type=Path, help="folder (runs/faults-<time>)")
    p.add_argument("--timeout", type=float, default=900.0, help="wall s per run")
    p.add_argument(
        "--reference-from",
        type=Path,
        metavar="DIR",
        help="take the fault-free reference flights from an earlier matrix's DIR "
        "instead of flying them (valid while the nominal flight is unchanged)",
    )
    p.add_argument("--rejudge", type=Path, metavar="DIR",
                   help="judge the runs of an earlier matrix in DIR again (no flight)")  # fmt: skip
    a = p.parse_args(argv)
    if a.rejudge is not None:
        return rejudge(a.rejudge, argv)
    phases = [x for x in a.phases.split(",") if x]
    chosen = [x for x in a.faults.split(",") if x] or names
    bad = [x for x in phases if x not in PHASES] + [x for x in chosen if x not in names]
    if bad or a.seeds < 1 or a.jobs < 1:
        p.error(f"unknown phase or fault: {bad}" if bad else "--seeds and --jobs must be >= 1")
    faults = [f for f in catalogue() if f.name in chosen]
    out = a.out or ROOT / "runs" / time.strftime("faults-%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    base_seed = int(yaml.safe_load(resolved_scenario_text("nominal"))["seed"])
    seeds = [base_seed + a.seed_from + i for i in range(a.seeds)]

    # the references: where each phase is, per seed
    ref_jobs, spans = [], {}
    for s in seeds:
        if a.reference_from is not None:
            src = a.reference_from / "reference" / str(s)
            if not (src / "run" / "log.ulg").exists():
                p.error(f"--reference-from: no reference flight of seed {s} in {src}")
            shutil.copytree(src, out / "reference" / str(s), dirs_exist_ok=True)
        d = out / "reference" / str(s)
        cmd = [*write_inputs(d, [], {}), "--seed", str(s)]
        ref_jobs.append(Job(RunRecord("reference", s, str(d / "run")), cmd))
    if a.reference_from is None and not run_all(ref_jobs, a.jobs, ROOT, a.timeout):
        return 130
    for job in ref_jobs:
        f = read_flight(Path(job.record.run_dir))
        if f is None or f.metrics.get("outcome") != "completed":
            print(f"fault_matrix: the reference flight of seed {job.record.seed} did not "
                  f"complete: see {job.record.run_dir}", file=sys.stderr)  # fmt: skip
            return 1
        spans[job.record.seed] = (phase_spans(f), f)

    jobs, rows, stations = [], [], {}
    # phase by phase (the scan first): a matrix stopped early has whole phases
    for ph in sorted(phases, key=RUN_ORDER.index):
        for fault in faults:
            for s in seeds:
                (t0, t1), ref = spans[s][0][ph], spans[s][1]
                t_fault = t0 + PHASE_OFFSETS.get(ph, PHASE_OFFSET) * (t1 - t0)
                d = out / fault.name / ph / str(s)
                changes: dict[str, Any] = {}
                if fault.name == "gcs_abort":
                    gs = GroundStation(t_fault)
                    stations[str(d)] = gs
                    changes["gcs.link.remote_port"] = gs.port
                if fault.name == "log_write_failure":
                    # the log grows about linearly: fail once it is as long as the
                    # reference's was at the fault's time
                    ref_log = out / "reference" / str(s) / "run" / "log.ulg"
                    t_end = float(ref.mission["t_pub_s"][-1])
                    changes["logging.fail_after_bytes"] = int(
                        ref_log.stat().st_size * t_fault / t_end
                    )
                cmd = write_inputs(d, fault.scenario_faults(t_fault), changes)
                rec = RunRecord(f"{fault.name}/{ph}", s, str(d / "run"))
                jobs.append(Job(rec, [*cmd, "--seed", str(s)]))
                rows.append((Row(fault.name, ph, s, str(d / "run"), t_fault), fault))
    header = {
        "when": time.strftime("%Y-%m-%d %H:%M"),
        "seeds": seeds,
        "command": "tools/fault_matrix " + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    # the plan first: --rejudge reads a matrix stopped before its end
    (out / "fault_matrix.json").write_text(
        json.dumps({**header, "rows": [r.__dict__ for r, _ in rows]}, indent=1, default=str)
    )
    for gs in stations.values():
        gs.start()
    try:
        finished = run_all(jobs, a.jobs, ROOT, a.timeout)
    finally:
        for gs in stations.values():
            gs.stop.set()
    judged = [judge(r, f, read_flight(Path(r.run_dir))) for r, f in rows]
    write_report(out, judged, header)
    if not finished:
        return 130
    return 0 if all(r.passed for r in judged) else 1


if __name__ == "__main__":
    sys.exit(main())
