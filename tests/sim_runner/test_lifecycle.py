"""Start, stop and clean-up of ``python -m firmware_sim run``: the link dir contract, signals,
--duration, bad scenarios, the ground-truth CSV, and the real-time mode."""

from __future__ import annotations

import csv
import os
import select
import signal
import struct
import subprocess
import time
import tty

import numpy as np
import pytest
from host import PYTHON, ROOT, W_ZERO, Host, free_udp_port, period, tk3_frame

pytestmark = pytest.mark.slow


def _cleaned(d) -> bool:
    return not (d / "ready.json").exists() and not any(
        os.path.lexists(d / n) for n in ("tk3", "arm", "ec")
    )


def test_link_dir_and_sigterm_while_waiting_for_the_host(start_sim) -> None:
    sim = start_sim("--scenario", "nominal", "--seed", "42")
    d = sim.link_dir
    ready = sim.ready
    assert ready["seed"] == 42 and ready["mocap"].startswith("127.0.0.1:")
    for name in ("tk3", "arm", "ec"):
        assert ready[name] == str(d / name)
        assert os.path.realpath(d / name).startswith("/dev/pts/")
    assert not any(p.name.endswith(".tmp") for p in d.iterdir())
    time.sleep(0.3)  # nobody opened tk3 yet: the simulator waits, it does not exit
    assert sim.proc.poll() is None
    sim.proc.send_signal(signal.SIGTERM)
    assert sim.wait(10) == 0
    assert "stopped (SIGTERM)" in sim.stderr() and _cleaned(d)


def test_duration_of_simulated_time_and_sigint(start_sim) -> None:
    sim = start_sim("--scenario", "nominal", "--duration", "0.25")
    host = Host(sim.ready, sim.sock)
    host.start_streams()
    n = 0
    try:
        while True:
            host.tick()
            host.ack()
            n += 1
    except (TimeoutError, OSError):
        pass  # the simulator stopped by itself: the link went away
    assert n == 250
    assert sim.wait(10) == 0
    err = sim.stderr()
    assert "stopped (duration reached)" in err and "250 steps" in err
    assert _cleaned(sim.link_dir)
    host.close()

    sim = start_sim("--scenario", "nominal")
    sim.proc.send_signal(signal.SIGINT)
    assert sim.wait(10) == 0 and "stopped (SIGINT)" in sim.stderr()


def test_bad_scenario_exits_non_zero_with_a_message(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        (ROOT / "config/scenarios/nominal.yaml")
        .read_text()
        .replace("rate_hz: 100.0", "rate_hz: -3")
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for scenario, expect in (("no_such_scenario", "cannot read"), (str(bad), "mocap.rate_hz")):
        p = subprocess.run(
            [PYTHON, "-m", "firmware_sim", "run", "--scenario", scenario,
             "--link-dir", str(tmp_path / "links"), "--mocap-port", str(free_udp_port())],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=30,
        )  # fmt: skip
        assert p.returncode == 2 and "bad configuration" in p.stderr and expect in p.stderr
        assert not (tmp_path / "links" / "ready.json").exists()


def test_a_second_simulator_on_the_same_dir_is_refused(start_sim) -> None:
    first = start_sim("--scenario", "nominal")
    p = subprocess.run(
        [PYTHON, "-m", "firmware_sim", "run", "--scenario", "nominal",
         "--link-dir", str(first.link_dir), "--mocap-port", str(free_udp_port())],
        cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True,
        timeout=30,
    )  # fmt: skip
    assert p.returncode == 2 and "another simulator" in p.stderr
    assert (first.link_dir / "ready.json").exists()  # the first one's links are untouched
    assert os.path.realpath(first.link_dir / "tk3") == os.path.realpath(first.ready["tk3"])
    first.proc.send_signal(signal.SIGTERM)
    assert first.wait(10) == 0


def test_truth_csv_at_100_hz(start_sim, tmp_path) -> None:
    out = tmp_path / "truth.csv"
    sim = start_sim("--scenario", "nominal", "--truth-out", str(out))
    host = Host(sim.ready, sim.sock)
    host.start_streams()
    for _ in range(500):
        host.tick()
        host.ack()
    host.close()
    assert sim.wait(10) == 0
    rows = list(csv.reader(out.open()))
    header, data = rows[0], rows[1:]
    for col in (
        "t_s[s]",
        "p_W_R_x[m]",
        "q_W_R_w[1]",
        "gap_m[m]",
        "contact_force_n[N]",
        "spring_compression_m[m]",
        "weld_distance_m[m]",
        "deflection_rad_1[rad]",
    ):
        assert col in header
    t = [float(r[0]) for r in data]
    host_rows = [r for r in data if float(r[0]) <= 0.5 + 1e-9]  # then the coast to rest
    assert len(host_rows) == 50 and t[:3] == pytest.approx([0.01, 0.02, 0.03])
    z = float(data[-1][header.index("p_W_R_z[m]")])
    assert 0.0 < z < 1.0  # landed, motors off
    assert all(len(r) == len(header) for r in data)


SPIN = (1, -1, 1, -1, 1, -1)


def test_the_plant_steps_on_after_the_host_left_until_at_rest(start_sim, tmp_path) -> None:
    """A host lifts the vehicle open-loop and closes its ports in the air: the truth goes on
    through the board's command watchdog (slowest speed after 0.5 s, motors stopped after 1 s)
    and the fall, to the vehicle at rest on the ground with its propellers stopped."""
    out = tmp_path / "truth.csv"
    sim = start_sim("--scenario", "nominal", "--truth-out", str(out))
    host = Host(sim.ready, sim.sock)
    host.start_streams()
    fast = tk3_frame(b"w" + struct.pack(">6h", *(round(1e6 / (2 * s * 62.0)) for s in SPIN)))
    n_ticks = 3300  # start at 0.1 s, spin up ~3 s, ~0.2 s above the weight
    for n in range(n_ticks):
        host.tick()
        if n == 100:
            host.tk3.send(tk3_frame(b"g"))  # start every motor
        host.tk3.send(fast if n >= 200 else W_ZERO)
    host.close()
    assert sim.wait(30) == 0
    err = sim.stderr()
    assert "host closed tk3: coasting" in err and "coast: at rest after" in err, err
    rows = list(csv.reader(out.open()))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    col = {name.split("[")[0]: i for i, name in enumerate(header)}
    t, z = data[:, col["t_s"]], data[:, col["p_W_R_z"]]
    w = np.abs(data[:, [col[f"w_hz_{i}"] for i in range(1, 7)]])
    t_close = n_ticks * 1e-3
    assert z[t <= t_close].max() > z[0] + 0.05, "the vehicle never left the ground"
    assert t[-1] > t_close + 1.5  # the truth goes on after the host
    # the watchdog: full speed until 0.5 s of silence, the slowest speed, then stopped at 1 s
    slow = (t > t_close + 0.8) & (t < t_close + 0.95)
    assert w[(t > t_close) & (t < t_close + 0.45)].min() > 50.0
    assert np.all((w[slow] > 12.0) & (w[slow] < 25.0))
    assert w[-1].max() < 2.0
    # it fell back (open loop it tumbles: on its side, maybe) and lies still on the ground
    assert z[-1] < z[0] + 0.2
    v = np.linalg.norm(data[:, [col["v_W_R_x"], col["v_W_R_y"], col["v_W_R_z"]]], axis=1)
    assert v[t > t[-1] - 0.45].max() < 0.02


def test_realtime_mode_runs_on_the_wall_clock(start_sim) -> None:
    sim = start_sim("--scenario", "nominal", "--realtime", "--duration", "0.6")
    assert sim.ready["mode"] == "realtime"
    host = Host(sim.ready, sim.sock)
    host.tk3.send(tk3_frame(b"?") + period(b"i", 1000))
    seqs = []
    t0 = time.monotonic()
    try:
        while True:
            frames = host.tk3.read_until_imu()  # no acknowledgements: the plant does not wait
            seqs.append(frames[-1][1])
    except (TimeoutError, OSError):
        pass
    wall = time.monotonic() - t0
    assert sim.wait(10) == 0
    err = sim.stderr()
    assert "realtime" in err and "lateness" in err and "overruns" in err
    assert 0.4 < wall < 3.0
    assert 250 < len(seqs) <= 600  # ~1 kHz for what was left of the 0.6 s
    host.close()


@pytest.mark.parametrize("delay", [1, 0])
def test_hil_serial_device_instead_of_a_pty(start_sim, delay) -> None:
    """``--tk3-device``: the board is served on a given serial device (here one end of a pty
    pair standing for a null-modem cable; the host holds the other end). With the pipelined
    lockstep (delay 1) the plant is one step ahead of the host's acknowledgements, with the
    serial one (0) it is not."""
    master, slave = os.openpty()
    tty.setraw(master)
    device = os.ttyname(slave)
    os.close(slave)
    args = ("--scenario", "nominal", "--tk3-device", device, "--actuation-delay-ticks")
    sim = start_sim(*args, str(delay))
    assert sim.ready["tk3"] == device and sim.ready["serial"]["tk3"] == "device"
    assert not os.path.lexists(sim.link_dir / "tk3") and sim.ready["serial"]["arm"] == "pty"
    os.write(master, period(b"i", 1000))
    buf, n = b"", 0
    # 50 acknowledgements: serial (delay 0), the 51st I frame is the last one sent; pipelined
    # (delay 1), the plant steps ahead, and the 52nd frame says it handled the 50th (waiting
    # for the 51st alone would race the simulator's reading of the 50th)
    while n < 51 + delay:
        r, _, _ = select.select([master], [], [], 5.0)
        assert r, "no IMU frame from the HIL port"
        buf += os.read(master, 4096)
        while b"$" in buf:
            frame, buf = buf.split(b"$", 1)
            if b"^I" in frame:
                n += 1
                if n <= 50:
                    os.write(master, W_ZERO)
    sim.proc.send_signal(signal.SIGTERM)
    assert sim.wait(10) == 0
    assert "acks 50," in sim.stderr() and f"{51 + delay} steps" in sim.stderr()
    os.close(master)


def test_an_orphaned_simulator_stops(tmp_path) -> None:
    """Its launcher died without stopping it: the simulator does not wait for ever."""
    d = tmp_path / "links"
    launcher = (
        "import subprocess, sys, time, pathlib\n"
        f"p = subprocess.Popen([sys.executable, '-m', 'firmware_sim', 'run', '--scenario',"
        f" 'nominal', '--link-dir', {str(d)!r}, '--mocap-port', '{free_udp_port()}'],"
        " stderr=subprocess.DEVNULL)\n"
        f"while not pathlib.Path({str(d / 'ready.json')!r}).exists(): time.sleep(0.01)\n"
        "print(p.pid)\n"
    )
    out = subprocess.run(
        [PYTHON, "-c", launcher], cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    pid = int(out.stdout)
    t_end = time.monotonic() + 5.0
    while _alive(pid) and time.monotonic() < t_end:
        time.sleep(0.05)
    alive = _alive(pid)
    if alive:
        os.kill(pid, signal.SIGKILL)
    assert not alive and _cleaned(d)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return "\nState:\tZ" not in f.read()
    except FileNotFoundError:
        return False
