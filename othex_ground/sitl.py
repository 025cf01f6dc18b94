"""``flightstack sitl``: the pipe inspection flown by the daemon on the simulated robot.

Starts ``python -m firmware_sim run`` (a separate process: the two packages share no code),
waits for its ``ready.json`` in a fresh link folder, writes the run's stack config (the
repository's ``config/stack.yaml`` with the device paths pointed at the simulator's
pseudo-terminals, the MoCap port, the bus on a free loopback port, the mission started by
itself), and runs ``flightstack run --lockstep`` on it. While it flies, the mission's phases
and events are shown (:mod:`.sitl_progress`); when the mission is over (completed or aborted)
both processes are stopped. Both are also stopped cleanly on Ctrl-C, at the ``--duration``
limit, or when either dies (then with a non-zero exit code); no process is left behind.

**The site.** The mission file (``mission.mission_file`` of the stack config, or
``--mission``) is the one description of the site the stack flies; the scenario is the
simulated world, with its own pipe. Before anything starts, the two must agree
(:func:`site_differences`: the pipe's centre, axis, diameter and length, and the floor, within
``SITE_TOLERANCE_M`` / ``SITE_TOLERANCE_RAD``), or the run is refused with an error naming
both files and what differs; ``--survey-error`` flies anyway (a test of a survey that is
wrong on purpose), and says so.

Everything of the run is in ``runs/<time>/``: ``log.ulg`` (the flight log with the
simulator's ground truth, :mod:`othex_ground.sitl_log`, and the survey the stack flew,
``meta['survey']``), ``metrics.json`` (:mod:`othex_ground.analyze.metrics`), the weld map and
the report with its figures (``flightstack analyze``), the run's ``stack.yaml`` and
``mission.yaml`` (the copy of the mission file it flew) and both processes' logs. The exit
code is 0 when the mission completed, 2 when the run was refused before it started.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import yaml

from flightstack.daemon.realtime import cpus_besides

SIM_READY_TIMEOUT_S = 30.0
# The scenario's pipe and floor agree with the mission's within these: a survey to a
# millimetre and a milliradian (a yaw of pi/2 written 1.5707963 or 1.57079633 is one pipe).
SITE_TOLERANCE_M = 1e-3
SITE_TOLERANCE_RAD = 1e-3
SIM_FLOOR_Z_M = 0.0  # the simulated lab's floor: firmware_sim's ground plane is z = 0 in W
SIM_COAST_WAIT_S = 60.0  # wall s for the simulator's coast to rest after the daemon stopped
SIM_PRIORITY = 40  # SCHED_FIFO of the simulator on the wall clock: below the loop's (50)


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _interrupt(signum, frame) -> None:
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):  # once: the clean-up runs
        signal.signal(sig, signal.SIG_IGN)
    raise KeyboardInterrupt(f"signal {signum}")


@contextlib.contextmanager
def _signals_interrupt():
    """SIGTERM and SIGHUP end a run as Ctrl-C does (its children stopped, its folder
    written); SIGINT too where the shell started the launcher with it ignored (a background
    job). Only from the main thread (a campaign's worker threads cannot take signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)
    before = {s: signal.signal(s, _interrupt) for s in sigs}
    try:
        yield
    finally:
        for s, h in before.items():
            signal.signal(s, h)


def _stop(proc: subprocess.Popen, name: str, timeout_s: float = 10.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            print(f"sitl: {name} did not stop in {timeout_s} s: killed", file=sys.stderr)
            proc.kill()
            proc.wait()
    return proc.returncode


def loop_cpu(stack_path: Path, realtime: bool) -> int:
    """On the wall clock, the CPU kept for the daemon's loop: ``executive.cpu`` if set, else
    the last CPU this process may use when there are two or more (-1: none kept). The
    simulator then runs on the others (see :mod:`flightstack.daemon.realtime`)."""
    if not realtime:
        return -1
    cpu = int(yaml.safe_load(stack_path.read_text())["executive"].get("cpu", -1))
    allowed = sorted(os.sched_getaffinity(0))
    if cpu < 0 and len(allowed) >= 2:
        cpu = allowed[-1]
    return cpu


def plant_set_up(cpu: int, realtime: bool) -> Callable[[], None]:
    """What the simulator's process is given before exec (all its threads inherit it): the
    CPUs besides the loop's ``cpu`` (-1: any) and, on the wall clock, SCHED_FIFO
    ``SIM_PRIORITY`` where the host allows: the plant stands for hardware with its own clock,
    no thread of the daemon (its Zenoh, logger, worker, arm process) may delay a step."""
    cpus = cpus_besides(cpu) if cpu >= 0 else None

    def set_up() -> None:
        if cpus:
            os.sched_setaffinity(0, cpus)
        if realtime:
            with contextlib.suppress(OSError):  # not allowed here: it runs as it can
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(SIM_PRIORITY))

    return set_up


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


def site_differences(mission, scenario: dict) -> list[str]:
    """Where the scenario's pipe and floor (the simulated world) differ from the mission's
    (the survey the stack flies), beyond the tolerances; empty when they agree."""
    pipe, sim = mission.pipe, scenario.get("pipe") or {}
    out = []

    def num(key: str):
        try:
            v = sim[key]
            return [float(x) for x in v] if isinstance(v, list) else float(v)
        except (KeyError, TypeError, ValueError):
            out.append(f"pipe.{key}: missing or not a number in the scenario")
            return None

    c = num("center_W_m")
    if c is not None and (
        not isinstance(c, list)
        or len(c) != 3
        or max(abs(a - b) for a, b in zip(c, pipe.center_W_m, strict=True)) > SITE_TOLERANCE_M
    ):
        out.append(f"pipe.center_W_m {list(pipe.center_W_m)} vs {c}")
    for key in ("axis_yaw_rad", "axis_pitch_rad"):
        v = num(key)
        if v is not None and abs(_wrap(v - getattr(pipe, key))) > SITE_TOLERANCE_RAD:
            out.append(f"pipe.{key} {getattr(pipe, key):g} vs {v:g}")
    for key in ("diameter_m", "length_m"):
        v = num(key)
        if v is not None and abs(v - getattr(pipe, key)) > SITE_TOLERANCE_M:
            out.append(f"pipe.{key} {getattr(pipe, key):g} vs {v:g}")
    if abs(mission.site.ground_z_m - SIM_FLOOR_Z_M) > SITE_TOLERANCE_M:
        out.append(f"site.ground_z_m {mission.site.ground_z_m:g} vs the simulator's floor "
                   f"{SIM_FLOOR_Z_M:g}")  # fmt: skip
    return out


@dataclass(frozen=True)
class RunSite:
    """The mission file a run flies and its scenario, checked to describe one site."""

    mission_path: Path
    scenario_text: str  # resolved (extends merged), the seed of the run applied
    differences: tuple[str, ...]  # empty: they agree


class SiteError(ValueError):
    """The run cannot start: a bad stack config or mission file, or a scenario whose site is
    not the mission's (the message names the files and what differs)."""


def check_site(opts: SitlOptions) -> RunSite:
    """The mission file of the run (``opts.mission_path`` or the stack config's) against the
    scenario; raises :class:`SiteError` when they differ (unless ``opts.survey_error``)."""
    from flightstack.config.mission import load_mission
    from flightstack.config.stack import load_stack
    from flightstack.core.validate import ConfigError

    from .sitl_log import SitlLogError, resolved_scenario_text

    try:
        stack = load_stack(opts.stack_path)
        if stack.mission is None:
            raise SiteError(f"{opts.stack_path}: mission: missing section (SITL flies a mission)")
        path = Path(opts.mission_path or stack.mission.mission_file)
        mission = load_mission(path)
        text = resolved_scenario_text(opts.scenario, opts.seed)
    except (ConfigError, SitlLogError) as e:
        raise SiteError(str(e)) from None
    diff = site_differences(mission, yaml.safe_load(text))
    if diff and not opts.survey_error:
        raise SiteError(
            f"the scenario {opts.scenario} simulates another site than the mission file {path} "
            f"describes ({'; '.join(diff)}; mission vs scenario): the stack would fly, map and "
            "report one pipe and the simulator hold another. Make the scenario's pipe the "
            "mission's (or plan the mission for the scenario's), or pass --survey-error to fly "
            "a survey that is wrong on purpose"
        )
    return RunSite(path, text, tuple(diff))


def write_run_config(
    stack_path: Path,
    ready: dict,
    out: Path,
    mocap_port: int,
    cpu: int = -1,
    mission_path: Path | None = None,
) -> Path:
    """The run's stack.yaml in ``out``: the repository's, pointed at the simulator (and, on
    the wall clock, the loop on ``cpu``); with ``mission_path``, the mission file copied to
    ``out/mission.yaml`` and flown from there (the run's folder keeps the survey it used)."""
    data = yaml.safe_load(stack_path.read_text())
    if mission_path is not None:
        copy = out / "mission.yaml"
        if Path(mission_path).resolve() != copy.resolve():
            shutil.copyfile(mission_path, copy)
        data["mission"]["mission_file"] = str(copy)
    if cpu >= 0:
        data["executive"]["cpu"] = cpu
    links = data["links"]
    links["tk3"]["device"] = ready["tk3"]
    links["arm"]["device"] = ready["arm"]
    links["ec"]["device"] = ready["ec"]
    links["mocap"]["host"], links["mocap"]["port"] = "127.0.0.1", mocap_port
    # pipelined or serial, as the simulator runs (its ready.json; pipelined by default)
    links["tk3"]["lockstep_pipelined"] = ready.get("actuation_delay_ticks", 1) == 1
    # The SDK's packet timeout runs on the wall clock, and the simulator may be descheduled
    # between a request and its answer: a generous timeout keeps lockstep runs reproducible
    # (a timed-out read would be a missing arm sample in one run and not in another).
    links["arm"]["latency_timer_ms"] = max(links["arm"]["latency_timer_ms"], 16.0)
    data["bus"]["listen"] = [f"tcp/127.0.0.1:{_free_port(socket.SOCK_STREAM)}"]
    data["logging"]["directory"] = str(out)  # the flight log goes with the run
    data["gcs"]["link"]["bind_port"] = 0  # any free port: runs side by side do not collide
    data["flight"]["auto_takeoff"] = False  # the mission flies
    data["mission"]["auto_start"] = True
    path = out / "stack.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@dataclass(frozen=True)
class SitlOptions:
    scenario: str  # a name in config/scenarios, or a path
    seed: int | None  # None: the scenario's own seed
    duration_s: float  # simulated seconds at most; 0: until the mission ends
    realtime: bool  # wall clock instead of lockstep
    stack_path: Path  # the stack.yaml the run's config is made from
    robot_path: Path
    mission_path: Path | None = None  # None: the stack config's mission.mission_file
    survey_error: bool = False  # fly although the scenario's site is not the mission's


def run_sitl(opts: SitlOptions, out_dir: Path | None = None) -> int:
    try:
        site = check_site(opts)
    except SiteError as e:
        print(f"sitl: cannot start: {e}", file=sys.stderr)
        return 2
    if site.differences:
        print(f"sitl: --survey-error: the scenario's site differs from the mission's "
              f"({'; '.join(site.differences)})", file=sys.stderr)  # fmt: skip
    run_dir = out_dir or Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    with (
        (run_dir / "firmware_sim.log").open("w") as sim_log,
        (run_dir / "flightstack.log").open("w") as stack_log,
        _signals_interrupt(),
    ):
        run = _run(opts, run_dir, sim_log, stack_log, site.mission_path)
    wall_s = time.monotonic() - t0
    for name in ("firmware_sim.log", "flightstack.log"):
        for line in (run_dir / name).read_text().strip().splitlines()[-3:]:
            print(f"  {name}: {line}", file=sys.stderr)
    if run.rc == 130 or not run.started:
        return run.rc
    from .sitl_report import finish_run

    return finish_run(opts, run_dir, run, wall_s)


@dataclass
class RunResult:
    rc: int  # 0: both processes ended cleanly
    started: bool  # the daemon ran
    scenario: str = ""
    seed: int | None = None
    flight_wall_s: float = 0.0  # from the daemon's start to its end
    stack_cpu_s: float = 0.0  # the daemon's CPU time over that span (its set-up excluded)


def _cpu_s(pid: int) -> float | None:
    """User + system CPU time of a running process (Linux /proc), None if unavailable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _run(opts: SitlOptions, run_dir: Path, sim_log, stack_log, mission_path: Path) -> RunResult:
    from .sitl_progress import MissionWatch

    scenario, seed, duration_s, realtime = opts.scenario, opts.seed, opts.duration_s, opts.realtime
    stack_path, robot_path = opts.stack_path, opts.robot_path
    link_dir = Path(tempfile.mkdtemp(prefix="othex-sitl-"))
    mocap_port = _free_port(socket.SOCK_DGRAM)
    sim_cmd = [
        sys.executable, "-m", "firmware_sim", "run",
        "--scenario", scenario,
        "--robot", str(robot_path),
        "--link-dir", str(link_dir),
        "--mocap-port", str(mocap_port),
        "--truth-out", str(run_dir / "truth.csv"),
    ]  # fmt: skip
    if seed is not None:
        sim_cmd += ["--seed", str(seed)]
    if realtime:
        sim_cmd += ["--realtime"]
    if duration_s:
        sim_cmd += ["--duration", str(duration_s)]
    cpu = loop_cpu(stack_path, realtime)
    sim = subprocess.Popen(sim_cmd, stderr=sim_log, preexec_fn=plant_set_up(cpu, realtime))
    stack = None
    watch = None
    interrupted = False
    result = RunResult(rc=1, started=False, scenario=scenario, seed=seed)
    cpu0 = t_start = None
    try:
        ready_file = link_dir / "ready.json"
        deadline = time.monotonic() + SIM_READY_TIMEOUT_S
        while not ready_file.exists():
            if sim.poll() is not None:
                print(f"sitl: the simulator exited ({sim.returncode}) before it was ready; "
                      f"see {run_dir / 'firmware_sim.log'}", file=sys.stderr)  # fmt: skip
                return result
            if time.monotonic() > deadline:
                print("sitl: the simulator did not get ready in time", file=sys.stderr)
                return result
            time.sleep(0.05)
        ready = json.loads(ready_file.read_text())
        result.scenario = str(ready.get("scenario", scenario))
        result.seed = ready.get("seed", seed)
        cfg = write_run_config(stack_path, ready, run_dir, mocap_port, cpu, mission_path)
        run_cfg = yaml.safe_load(cfg.read_text())
        stack_cmd = [sys.executable, "-m", "flightstack.cli", "run", "--config", str(cfg)]
        if not realtime:
            stack_cmd.append("--lockstep")
        stack = subprocess.Popen(stack_cmd, stderr=stack_log)
        result.started = True
        print(f"sitl: scenario {result.scenario} seed {result.seed} "
              f"({ready.get('mode')}); logs in {run_dir}", file=sys.stderr)  # fmt: skip
        watch = MissionWatch(
            run_cfg["bus"]["listen"][0], run_cfg["vehicle"]["namespace"], wall_clock=realtime
        )
        while sim.poll() is None and stack.poll() is None:
            time.sleep(0.2)
            watch.poll()
            if cpu0 is None and watch.status is not None:  # set-up (planning) is over
                cpu0, t_start = _cpu_s(stack.pid), time.monotonic()
            if watch.finished:
                watch.poll()
                break
        if t_start is not None and stack.poll() is None:
            cpu1 = _cpu_s(stack.pid)
            result.flight_wall_s = time.monotonic() - t_start
            if cpu0 is not None and cpu1 is not None:
                result.stack_cpu_s = cpu1 - cpu0
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if watch is not None:
            watch.close()
        if stack is not None and sim.poll() is not None and not interrupted:
            # the simulator ended the run: the daemon sees the hang-up and stops by itself
            with contextlib.suppress(subprocess.TimeoutExpired):
                stack.wait(timeout=15)
        rc_stack = _stop(stack, "flightstack") if stack is not None else 0
        if stack is not None and not interrupted:
            # the daemon closed its links: the simulator steps on until the vehicle is at
            # rest (a landing or a fall goes into the truth), then stops by itself
            with contextlib.suppress(subprocess.TimeoutExpired):
                sim.wait(timeout=SIM_COAST_WAIT_S)
        rc_sim = _stop(sim, "firmware_sim")
        for p in link_dir.iterdir() if link_dir.exists() else ():
            p.unlink(missing_ok=True)
        if link_dir.exists():
            os.rmdir(link_dir)
    if interrupted:
        print("sitl: interrupted, both processes stopped", file=sys.stderr)
        result.rc = 130
        return result
    print(f"sitl: firmware_sim exit {rc_sim}, flightstack exit {rc_stack}", file=sys.stderr)
    result.rc = 0 if rc_sim == 0 and rc_stack == 0 else 1
    return result
