"""The daemon as a service: ready and watchdog notifications, a bounded stop on SIGTERM with
the log finished, a clear refusal of bad configuration; journal-friendly log lines."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from daemon_harness import HARNESS, ROOT, write_stack
from pyulog import ULog

from flightstack.daemon.journal import JournalFormatter, setup_logging, stderr_is_journal
from flightstack.daemon.notify import Notifier


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def notify_socket(tmp_path: Path) -> tuple[socket.socket, str]:
    path = str(tmp_path / "notify.sock")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    s.settimeout(0.2)
    return s, path


def read_until(sock: socket.socket, want: str, timeout_s: float, seen: list[str]) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            msg = sock.recv(4096).decode()
        except TimeoutError:
            continue
        seen.append(msg)
        if want in msg.split("\n"):
            return True
    return False


def test_daemon_reports_ready_pings_the_watchdog_and_stops_on_sigterm(tmp_path):
    logs = tmp_path / "logs"
    cfg = write_stack(tmp_path / "stack.yaml", free_port(), logs)
    sock, path = notify_socket(tmp_path)
    env = {**os.environ, "NOTIFY_SOCKET": path, "WATCHDOG_USEC": "400000"}
    proc = subprocess.Popen(
        [sys.executable, str(HARNESS), "run", "--config", str(cfg)],
        cwd=ROOT,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        seen: list[str] = []
        assert read_until(sock, "READY=1", 20, seen), seen
        t0 = time.monotonic()
        pings = 0
        while time.monotonic() - t0 < 1.5:  # and the executive reports once (1 s period)
            with contextlib.suppress(TimeoutError):
                pings += sock.recv(4096) == b"WATCHDOG=1"
        assert pings >= 5, f"{pings} watchdog pings in 1.5 s at WatchdogSec=0.4"
        t_term = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert read_until(sock, "STOPPING=1", 5, seen), seen
        assert proc.wait(10) == 0
        assert time.monotonic() - t_term < 5.0
    finally:
        if proc.poll() is None:
            proc.kill()
        sock.close()
    [path_log] = logs.glob("*.ulg")
    log = ULog(str(path_log))
    assert not log.file_corruption and log.msg_info_dict["logger_finished"] == 1
    assert log.msg_info_dict["clock"] == "wall"
    assert log.get_dataset("health_executive").data["ticks"][-1] > 500  # slips not counted
    assert log.initial_parameters["logging.flush_period_s"] == 0.5
    # The logger stops after the other tasks: the run's last event, the executive's closing
    # one (published once the service task had stopped), is in the log, as is the last CPU
    # figure of the process.
    assert log.logged_messages[-1].message == "executive: 1 task(s) stopped"
    events = log.get_dataset("events").data
    assert events["timestamp"][-1] >= log.get_dataset("health_executive").data["timestamp"][-1]
    cpu = log.get_dataset("health_process").data["cpu_s"]
    assert len(cpu) >= 2 and cpu[-1] > cpu[0] > 0.0


@pytest.mark.parametrize(
    ("change", "expect"),
    [
        ({"logging": {"flush_period_s": 0}}, "logging.flush_period_s: value 0 out of range"),
        ({"gcs": {"link": {"bind_host": "localhost"}}}, "bind_host 'localhost'"),
        ({"gcs": {"telemetry": {"attitude_hz": 1000}}}, "gcs.telemetry.attitude_hz"),
    ],
)
def test_daemon_refuses_bad_config_naming_the_key(tmp_path, change, expect):
    cfg = write_stack(tmp_path / "stack.yaml", free_port(), tmp_path / "logs")
    data = yaml.safe_load(cfg.read_text())
    for section, values in change.items():
        for k, v in values.items():
            if isinstance(v, dict):
                data[section][k].update(v)
            else:
                data[section][k] = v
    cfg.write_text(yaml.safe_dump(data))
    out = subprocess.run(
        [sys.executable, str(HARNESS), "run", "--config", str(cfg)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and expect in out.stderr, out.stderr


def test_daemon_refuses_a_key_file_others_can_read(tmp_path):
    key = tmp_path / "mavlink.key"
    key.write_bytes(bytes(32))
    key.chmod(0o644)
    cfg = write_stack(tmp_path / "stack.yaml", free_port(), tmp_path / "logs")
    data = yaml.safe_load(cfg.read_text())
    data["gcs"]["signing"]["key_file"] = str(key)
    cfg.write_text(yaml.safe_dump(data))
    out = subprocess.run(
        [sys.executable, str(HARNESS), "run", "--config", str(cfg)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2, out.stderr
    assert "cannot start: ground-station link" in out.stderr and "mode 0644" in out.stderr


def test_notifier_protocol_and_watchdog_environment(tmp_path):
    sock, path = notify_socket(tmp_path)
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
    assert n.enabled and n.watchdog_s == 2.0
    assert n.ready("up") and n.watchdog() and n.stopping()
    assert [sock.recv(100) for _ in range(3)] == [
        b"READY=1\nSTATUS=up",
        b"WATCHDOG=1",
        b"STOPPING=1",
    ]
    assert (
        Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1", "WATCHDOG_PID": "1"}).watchdog_s == 0
    )
    off = Notifier({})
    assert not off.enabled and not off.ready() and off.sent == 0
    sock.close()


def test_journal_lines_carry_a_priority_prefix_on_every_line(tmp_path):
    rec = logging.LogRecord("flightstack", logging.WARNING, __file__, 1, "a\nb", None, None)
    assert JournalFormatter(True).format(rec) == "<4>flightstack: a\n<4>flightstack: b"
    rec.levelno = logging.ERROR
    assert JournalFormatter(True).format(rec).startswith("<3>")
    assert " WARNING flightstack: a" in JournalFormatter(False).format(
        logging.LogRecord("flightstack", logging.WARNING, __file__, 1, "a", None, None)
    )
    f = (tmp_path / "stderr").open("w")
    st = os.fstat(f.fileno())
    assert stderr_is_journal({"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"}, f)
    assert not stderr_is_journal({"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino + 1}"}, f)
    assert not stderr_is_journal({}, f)
    buf = io.StringIO()
    log = setup_logging(stream=buf, journal=True, name="flightstack.test")
    log.info("ready")
    assert buf.getvalue() == "<6>flightstack.test: ready\n"


def test_the_systemd_unit_is_valid(tmp_path):
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze not installed")
    text = (ROOT / "tools/systemd/flightstack.service").read_text()
    assert "Type=notify" in text and "WatchdogSec=" in text and "Restart=on-failure" in text
    unit = tmp_path / "flightstack.service"
    # Verify the unit as shipped, with an ExecStart that exists on this machine.
    unit.write_text(
        text.replace("/opt/othex/.venv/bin/flightstack run", "/bin/true")
        .replace("User=othex", "User=root")
        .replace("Group=othex", "Group=root")
    )
    out = subprocess.run([analyze, "verify", str(unit)], capture_output=True, text=True, timeout=60)
    problems = [ln for ln in (out.stdout + out.stderr).splitlines() if "flightstack.service" in ln]
    assert out.returncode == 0 and not problems, out.stdout + out.stderr
