"""``flightstack sitl``: the pipe inspection flown by the daemon on the simulated robot.

Starts ``python -m firmware_sim run`` (a separate process: the two packages share no code),
waits for its ``ready.json`` in a fresh link folder, writes the run's stack config (the
repository's ``config/stack.yaml`` with the device paths pointed at the simulator's
pseudo-terminals, the MoCap port, the bus on a free loopback port, the mission started by
itself), and runs ``flightstack run --lockstep`` on it. While it flies, the mission's phases
and events are shown (:mod:`.sitl_progress`); when the mission is over (completed or aborted)
both processes are stopped. Both are also stopped cleanly on Ctrl-C, at the ``--duration``
limit, or when either dies (then with a non-zero exit code); no process is left behind.

Everything of the run is in ``runs/<time>/``: ``log.ulg`` (the flight log with the
simulator's ground truth, :mod:`flightstack.logging.sitl_log`), ``metrics.json``
(:mod:`flightstack.analyze.metrics`), the weld map and the report with its figures
(``flightstack analyze``), the run's ``stack.yaml`` and both processes' logs. The exit code is
0 when the mission completed.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import yaml

from .daemon.realtime import cpus_besides

SIM_READY_TIMEOUT_S = 30.0
SIM_COAST_WAIT_S = 60.0  # wall s for the simulator's coast to rest after the daemon stopped
SIM_PRIORITY = 40  # SCHED_FIFO of the simulator on the wall clock: below the loop's (50)


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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


def write_run_config(
    stack_path: Path, ready: dict, out: Path, mocap_port: int, cpu: int = -1
) -> Path:
    """The run's stack.yaml in ``out``: the repository's, pointed at the simulator (and, on
    the wall clock, the loop on ``cpu``)."""
    data = yaml.safe_load(stack_path.read_text())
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


def run_sitl(opts: SitlOptions, out_dir: Path | None = None) -> int:
    run_dir = out_dir or Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    with (
        (run_dir / "firmware_sim.log").open("w") as sim_log,
        (run_dir / "flightstack.log").open("w") as stack_log,
    ):
        run = _run(opts, run_dir, sim_log, stack_log)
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


def _run(opts: SitlOptions, run_dir: Path, sim_log, stack_log) -> RunResult:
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
        cfg = write_run_config(stack_path, ready, run_dir, mocap_port, cpu)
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
