"""Signals to a flying daemon (lockstep SITL, real processes, the plant's truth).

SIGTERM lands the vehicle before the daemon stops (at hover; in contact, through the mission's
abort: the probe off the surface, the retreat, the landing); a second SIGTERM in the air
changes nothing (the landing goes on); ``flight.stop_timeout_s`` after the first signal
without reaching the ground, the daemon stops where the vehicle is; SIGKILL in contact leaves
the vehicle to the motor board's watchdog and the flight log readable to its last flush.
The rules themselves (which signal does what in which phase) are unit-tested at the end.
"""

from __future__ import annotations

import csv
import json
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog
from signal_harness import SignalRun, after, fly_and_signal, in_contact_scan

from flightstack.config.stack import load_stack
from flightstack.control.flight_sequence import Command, Phase
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.core.msgs import FlightStatus, MissionCommand, MissionStatus
from flightstack.daemon.safe_stop import SafeStopTask
from flightstack.mission.machine import MissionPhase
from flightstack.tasks.supervisor import SupervisorTask
from othex_ground.sitl import write_run_config

ROOT = Path(__file__).resolve().parents[2]


def truth_rows(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as f:
        rows = list(csv.reader(f))
    if not rows:
        return [], np.zeros((0, 0))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:] if len(r) == len(rows[0])])


@pytest.mark.slow
@pytest.mark.extended  # the in-contact SIGTERM lands too; see pyproject.toml
def test_sigterm_in_the_air_lands_then_stops(tmp_path):
    links = tmp_path / "links"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        mocap_port = s.getsockname()[1]
    truth = tmp_path / "truth.csv"
    sim = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim", "run", "--scenario", "nominal",
         "--link-dir", str(links), "--mocap-port", str(mocap_port), "--truth-out", str(truth)],
        cwd=ROOT, stderr=(tmp_path / "sim.log").open("w"),
    )  # fmt: skip
    daemon = None
    try:
        deadline = time.monotonic() + 30
        while not (links / "ready.json").exists():
            assert sim.poll() is None and time.monotonic() < deadline, "simulator not ready"
            time.sleep(0.05)
        ready = json.loads((links / "ready.json").read_text())
        cfg = write_run_config(ROOT / "config/stack.yaml", ready, tmp_path, mocap_port)
        daemon = subprocess.Popen(
            [sys.executable, "-m", "flightstack.cli", "run", "--lockstep", "--config", str(cfg)],
            cwd=ROOT, stderr=(tmp_path / "stack.log").open("w"),
        )  # fmt: skip
        # wait until it hovers (1 m above the ground pose), then ask it to stop
        deadline = time.monotonic() + 120
        z0 = None
        while True:
            assert daemon.poll() is None, (tmp_path / "stack.log").read_text()[-2000:]
            assert time.monotonic() < deadline, "never reached the hover"
            time.sleep(0.5)
            if not truth.exists():
                continue
            head, t = truth_rows(truth)
            if len(t) < 2:
                continue
            z = t[:, head.index("p_W_R_z[m]")]
            z0 = z[0] if z0 is None else z0
            if z[-1] > z0 + 0.9:
                break
        t_signal = t[-1, 0]
        daemon.send_signal(signal.SIGTERM)
        assert daemon.wait(timeout=120) == 0
    finally:
        if daemon is not None and daemon.poll() is None:
            daemon.kill()
        sim.send_signal(signal.SIGTERM)
        sim.wait(timeout=30)
    head, t = truth_rows(truth)
    after = t[t[:, 0] >= t_signal]
    z = after[:, head.index("p_W_R_z[m]")]
    vz = after[:, head.index("v_W_R_z[m/s]")]
    w = np.abs(after[:, [head.index(f"w_hz_{i}[rev/s]") for i in range(1, 7)]])
    # it came down under control, not by a fall (a 1 m fall hits the ground at 4.4 m/s) ...
    assert z[-1] == pytest.approx(z0, abs=0.03)
    assert np.min(vz) > -0.6
    # ... the daemon said why it kept flying, and it stopped the motors once down: at the end
    # the feet are on the ground and the propellers are spinning down from hover speed
    log = (tmp_path / "stack.log").read_text()
    # (the supervisor decides: with the mission flying, its retreat from the pipe, then land)
    assert re.search(
        r"stop requested in (takeoff|hover|transfer|approach): reported to the supervisor", log
    ), log
    assert after[-1, head.index("feet_on_ground[count]")] >= 3
    assert np.max(w[-1]) < 0.7 * np.min(w[0])


# ---- in contact: SIGTERM twice, the timeout, SIGKILL ------------------------------------------

SPEED_MIN_HZ = 15.0  # config/robot/othex.yaml: a running motor's idle (the board's slowest)


def _props(tr) -> np.ndarray:
    return np.abs(np.stack([tr[f"w_hz_{i}"] for i in range(1, 7)], axis=1))


def _flight_log(run: SignalRun) -> ULog:
    assert run.flight_log is not None, "no flight log"
    return ULog(str(run.flight_log))


def _event_time(log: ULog, text: str) -> float:
    for m in log.logged_messages:
        if text in m.message:
            return m.timestamp * 1e-6
    raise AssertionError(f"no event {text!r}")


@pytest.mark.slow
def test_sigterm_in_contact_detaches_and_lands_a_second_one_changes_nothing(tmp_path):
    run = fly_and_signal(
        tmp_path,
        [(in_contact_scan(), signal.SIGTERM), (after(1.5), signal.SIGTERM)],
    )
    assert run.rc == 0, run.stderr[-3000:]
    assert "stop requested in scan: reported to the supervisor" in run.stderr
    assert "stop requested again in maneuver: still landing" in run.stderr, run.stderr[-2000:]
    tr, (t1, t2) = run.truth, run.t_signals
    assert tr["contact_force_n"][np.searchsorted(tr["t_s"], t1)] > 0.5  # it was pressing
    post = run.truth_after(t1)
    # the probe leaves the surface within a few seconds and does not touch it again
    off = np.flatnonzero(post["contact_force_n"] == 0.0)
    assert off.size and post["t_s"][off[0]] - t1 < 5.0, "the probe never left the surface"
    t_off = post["t_s"][off[0]]
    assert np.all(post["contact_force_n"][post["t_s"] > t_off + 0.5] == 0.0)
    # the second signal came in the air and the vehicle kept flying: airborne well after it
    z0 = tr["p_W_R_z"][0]
    assert post["p_W_R_z"][np.searchsorted(post["t_s"], t2 + 1.0)] > z0 + 0.3
    # ... down under control (a 1 m fall lands at 4.4 m/s), on its feet, motors stopped
    assert np.min(post["v_W_R_z"]) > -0.6
    assert post["feet_on_ground"][-1] >= 3 and post["p_W_R_z"][-1] < z0 + 0.05
    assert _props(post)[-1].max() < SPEED_MIN_HZ
    log = _flight_log(run)
    assert not log.file_corruption and log.msg_info_dict["logger_finished"] == 1
    said = [m.message for m in log.logged_messages]
    assert "mission: mission aborted: stop requested" in said, said[-20:]
    info = log.msg_info_dict
    print(
        f"fsync per flush: p50 {info['logger_fsync_p50_us']:.0f} us, "
        f"p99 {info['logger_fsync_p99_us']:.0f} us, max {info['logger_fsync_max_us']:.0f} us "
        f"over {info['logger_flushes']} flushes; log {run.flight_log.stat().st_size / 1e6:.1f} MB"
    )


@pytest.mark.slow
def test_not_on_the_ground_by_the_timeout_the_daemon_stops_where_it_is(tmp_path):
    run = fly_and_signal(
        tmp_path, [(in_contact_scan(), signal.SIGTERM)], stack={"flight": {"stop_timeout_s": 2.0}}
    )
    assert run.rc == 0, run.stderr[-3000:]
    assert "not on the ground after 2 s: stopping now" in run.stderr
    log = _flight_log(run)
    t_abort = _event_time(log, "failsafe: stop requested")  # (the mission's next run, <= 20 ms)
    t_end = _event_time(log, "task(s) stopped")
    assert 1.95 <= t_end - t_abort <= 2.05  # the stack's clock: the timeout, no later
    # still in the air at the stop (the retreat holds 2 s off the pipe): the motors stop there,
    # and the vehicle falls (the simulator steps on after the daemon left)
    tr = run.truth_after(t_end)
    z0 = run.truth["p_W_R_z"][0]
    assert tr["p_W_R_z"][0] > z0 + 0.3
    assert _props(tr)[-1].max() < 2.0 and tr["p_W_R_z"][-1] < z0 + 0.1
    assert np.min(tr["v_W_R_z"]) < -1.5  # a fall, not a landing


@pytest.mark.slow
def test_sigkill_in_contact_leaves_the_board_watchdog_and_a_log_to_its_last_flush(tmp_path):
    run = fly_and_signal(tmp_path, [(in_contact_scan(), signal.SIGKILL)])
    assert run.rc == -signal.SIGKILL
    assert "host closed tk3: coasting" in run.sim_stderr, run.sim_stderr
    (t_kill,) = run.t_signals
    tr = run.truth_after(t_kill - 0.5)
    t, w = tr["t_s"], _props(tr)
    # the board's watchdog (protocols.md: the slowest speed when commands stop): the last
    # command holds for 0.5 s, then every motor drops to the slowest speed
    drop = np.flatnonzero(w.max(axis=1) < 30.0)
    assert drop.size, "the propellers never slowed down"
    t_drop = t[drop[0]]
    t_last_cmd = t_drop - 0.5  # (the speed loop takes ~50 ms to get there: within a step)
    assert t_kill - 0.05 <= t_last_cmd <= t_kill + 0.3
    assert w[(t > t_kill) & (t < t_last_cmd + 0.45)].min() > 30.0  # flight speed held
    slow = (t > t_drop + 0.15) & (t < t_last_cmd + 0.95)
    assert np.all((w[slow] > 12.0) & (w[slow] < 25.0)), "not at the slowest speed"
    # ... and the vehicle comes down (not on a controlled descent: it falls from the pipe)
    z0 = run.truth["p_W_R_z"][0]
    assert tr["p_W_R_z"][-1] < z0 + 0.1
    # the flight log: readable, every IMU sample up to its last flush, no end record
    log = _flight_log(run)
    assert not log.file_corruption and "logger_finished" not in log.msg_info_dict
    t_imu = log.get_dataset("imu").data["t_pub_s"]
    flying = t_imu[t_imu > 1.0]  # (the stream's first frames come as the link starts)
    assert np.all(np.abs(np.diff(flying) - 1e-3) < 1e-6), "an IMU sample missing or corrupt"
    print(f"SIGKILL: last command {t_last_cmd:.3f} s, last logged IMU {t_imu[-1]:.3f} s")
    # lockstep: 0.5 s flush period of wall time is ~0.8 s of simulated time at 1.6x
    assert 0.0 <= t_last_cmd - t_imu[-1] < 1.2, (t_last_cmd, t_imu[-1])


# ---- the rules, on the bus ------------------------------------------------------------------


class _Stop:
    """The safe stop task and the supervisor on an in-memory bus, the flight and mission
    phases published by the test as their tasks would, the commands sent collected."""

    def __init__(self, timeout_s=60.0, phase=None, mission=None):
        self.bus = InMemoryBus()
        self.task = SafeStopTask(TaskTiming(100.0, 50.0, 230), timeout_s=timeout_s)
        self.task.setup(TaskBus(self.bus, self.task))
        failsafe = load_stack(ROOT / "config" / "stack.yaml").mission.failsafe
        self.sup = SupervisorTask(TaskTiming(50.0, 500.0, 14), failsafe, self.bus, 1000.0, 0.5)
        self.sup.setup(TaskBus(self.bus, self.sup))
        self.flight_cmd = self.bus.queue("flight/cmd", 16)
        self.mission_cmd = self.bus.queue("mission/cmd", 16)
        self._flight = self.bus.publisher("flight", FlightStatus)
        self._mission = self.bus.publisher("mission", MissionStatus)
        self.t = 0.0
        if phase is not None:
            self.flight(phase)
        if mission is not None:
            self.mission(mission)

    def flight(self, phase):
        self._flight.publish(FlightStatus(self.t, self.t, phase=phase.value))

    def mission(self, phase):
        self._mission.publish(MissionStatus(self.t, self.t, phase=phase.value))

    def done(self, t=None):
        self.t = self.t if t is None else t
        self.task.step(self.t)
        self.sup.step(self.t)  # (in the daemon: its next run)
        return self.task.done()

    def commands(self):
        return [Command(c.action) for c in self.flight_cmd.drain()]


def test_a_second_signal_in_the_air_changes_nothing_on_the_ground_it_stops():
    s = _Stop(phase=Phase.MANEUVER, mission=MissionPhase.SCAN)
    assert not s.done()
    s.task.request()
    assert not s.done()
    sent = s.mission_cmd.drain()
    assert [(c.action, c.source) for c in sent] == [(MissionCommand.STOP, "safe_stop")]
    s.task.request()
    assert not s.done(5.0) and s.commands() == []  # in the air: the landing goes on
    s.flight(Phase.MOTOR_STOP)  # down, the link ramping down
    assert not s.done()
    s.task.request()
    assert s.done()  # on the ground: stop now (the link's stop frame)


def test_with_the_motors_off_the_mission_ends_before_the_daemon_stops():
    s = _Stop(phase=Phase.LANDING, mission=MissionPhase.LANDING)
    s.task.request()
    assert not s.done()
    s.flight(Phase.IDLE)
    assert not s.done()  # the mission records its outcome first
    s.mission(MissionPhase.ABORTED)
    assert s.done()


def test_the_timeout_stops_the_daemon_in_the_air_and_a_plain_flight_lands():
    s = _Stop(timeout_s=3.0, phase=Phase.HOVER)
    s.task.request()
    assert not s.done() and s.commands() == [Command.LAND]
    assert not s.done(3.0)
    assert s.done(3.001)
    ground = _Stop(phase=Phase.MOTOR_START)
    ground.task.request()
    assert not ground.done() and ground.commands() == [Command.STOP]
    idle = _Stop(phase=Phase.IDLE)
    idle.task.request()
    assert idle.done()
    alone = _Stop()  # no flight task on the bus: nothing was started
    alone.task.request()
    assert alone.done()
