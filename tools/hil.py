#!/usr/bin/env python3
"""Hardware-in-the-loop harness.

The daemon (``flightstack run``, real-time, monotonic clock) runs against the simulated robot
(``python -m firmware_sim run --realtime``) over real serial links:

* on a bench: ``--sim-tk3 /dev/ttyUSB0 --stack-tk3 /dev/ttyUSB1`` (the two ends of a USB-serial
  null-modem pair), likewise ``--sim-arm/--stack-arm`` and ``--sim-ec/--stack-ec``; for the real
  arm's bus with the vehicle simulated, give ``--stack-arm`` only (the real servos answer);
* ``--self-test``: the same on pseudo-terminals created by the simulator.

While it runs, the harness watches the daemon's bus from outside (Zenoh, loopback) and measures
each link: its rate against the configured one, the stack's sample-to-publish latency (sample
time to publish time, on the stack's clock), and the error counters reported on ``health``.
It prints a table and a verdict (exit code 0 pass, 1 fail).
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from flightstack.core.msgs import ComponentHealth, MessageFormatError, decode_any
from flightstack.core.zenoh_session import open_session
from othex_ground.sitl import loop_cpu, plant_set_up

ROOT = Path(__file__).resolve().parents[1]
MIN_RATE_RATIO = 0.95  # of the configured rate, every link (issue 16: the whole stack keeps up)


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LinkWatch:
    """Subscribes to the daemon's link topics and health over Zenoh; thread-safe counters."""

    TOPICS = ("imu", "motors/state", "mocap/othex", "mocap/ee", "arm/state", "ec/raw")

    def __init__(self, endpoint: str, namespace: str):
        self.lock = threading.Lock()
        self.count = dict.fromkeys(self.TOPICS, 0)
        self.latency = {t: [] for t in self.TOPICS}
        self.health: dict[str, ComponentHealth] = {}
        self.heard = threading.Event()  # a first sample came through the bus
        self.session = open_session([], [endpoint])
        self.subs = [
            self.session.declare_subscriber(f"{namespace}/{t}", self._cb(t)) for t in self.TOPICS
        ]
        self.subs.append(self.session.declare_subscriber(f"{namespace}/health", self._on_health))
        self.groups: dict[str, list] = {}  # rate group -> [first report in the window, last]
        self.subs.append(
            self.session.declare_subscriber(f"{namespace}/health/group/*", self._on_group)
        )
        self.t0: float | None = None
        self.health_at_start: dict[str, ComponentHealth] = {}

    def _cb(self, topic: str):
        def on(sample) -> None:
            try:
                m = decode_any(sample.payload.to_bytes())
            except MessageFormatError:
                return
            self.heard.set()
            with self.lock:
                if self.t0 is not None:
                    self.count[topic] += 1
                    self.latency[topic].append((m.t_pub_s - m.t_sample_s) * 1e3)

        return on

    def _on_health(self, sample) -> None:
        try:
            m = decode_any(sample.payload.to_bytes())
        except MessageFormatError:
            return
        if isinstance(m, ComponentHealth):
            with self.lock:
                self.health[m.component] = m
                if self.t0 is not None:
                    self.health_at_start.setdefault(m.component, m)

    def _on_group(self, sample) -> None:
        try:
            m = decode_any(sample.payload.to_bytes())
        except MessageFormatError:
            return
        key = str(sample.key_expr).rsplit("/", 1)[1]
        with self.lock:
            if self.t0 is not None:
                first = self.groups.get(key, [m, m])[0]
                self.groups[key] = [first, m]

    def start_window(self) -> None:
        with self.lock:
            self.t0 = time.monotonic()
            self.count = dict.fromkeys(self.TOPICS, 0)
            self.latency = {t: [] for t in self.TOPICS}
            self.groups = {}
            self.health_at_start = {}  # the first report of each component in the window

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()
        self.session.close()


def expected_rates(stack: dict, scenario: dict) -> dict[str, float]:
    links = stack["links"]
    mocap_hz = float(scenario["mocap"]["rate_hz"])
    arm_hz = float(stack["links"]["arm"]["cycle_hz"])
    return {
        "imu": float(links["tk3"]["imu_rate_hz"]),
        "motors/state": float(links["tk3"]["motor_rate_hz"]),
        "mocap/othex": mocap_hz,
        "mocap/ee": mocap_hz,
        "arm/state": arm_hz,
        "ec/raw": float(links["ec"]["rate_hz"]),
    }


def verdict(watch: LinkWatch, seconds: float, rates: dict[str, float]) -> tuple[bool, str]:
    rows, ok = [], True
    hdr = f"{'link topic':<14}{'rate Hz':>9}{'expected':>10}{'lat p50 ms':>12}{'lat p99 ms':>12}"
    rows += [hdr, "-" * len(hdr)]
    with watch.lock:
        for t in watch.TOPICS:
            rate = watch.count[t] / seconds
            lat = np.array(watch.latency[t]) if watch.latency[t] else np.array([np.nan])
            good = rate >= MIN_RATE_RATIO * rates[t]
            ok &= good
            rows.append(
                f"{t:<14}{rate:>9.1f}{rates[t]:>10.1f}{np.percentile(lat, 50):>12.2f}"
                f"{np.percentile(lat, 99):>12.2f}  {'ok' if good else 'LOW RATE'}"
            )
        rows.append("")
        for name in ("tk3", "arm", "mocap", "ec"):
            h = watch.health.get(name)
            if h is None:
                rows.append(f"{name:<8} no health report  FAIL")
                ok = False
                continue
            # errors in the window, as the rates: joining a stream mid-frame when the daemon
            # opens a port is one drop at start-up, not the stack falling behind
            h0 = watch.health_at_start.get(name, h)
            errors = h.errors - h0.errors
            good = h.level == ComponentHealth.OK and errors == 0
            ok &= good
            rows.append(f"{name:<8} level {h.level} errors {errors:<3} ({h.errors} since start) "
                        f"{h.text}  {'ok' if good else 'FAIL'}")  # fmt: skip
        rows.append("")
        for key, (a, b) in sorted(watch.groups.items(), key=lambda kv: -kv[1][1].rate_hz):
            periods, slips = b.periods - a.periods, b.slips - a.slips
            share = slips / periods if periods else 0.0
            rows.append(
                f"executive {key:<7} periods missed {100 * share:6.3f} % of {periods:<7} "
                f"lateness p99 {b.late_p99_us:6.0f} us (since start)"
            )
    return ok, "\n".join(rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--self-test", action="store_true", help="on pseudo-terminals")
    ap.add_argument("--seconds", type=float, default=5.0, help="measurement window")
    ap.add_argument("--scenario", default="nominal")
    ap.add_argument("--config", default=str(ROOT / "config/stack.yaml"))
    for dev in ("tk3", "arm", "ec"):
        ap.add_argument(f"--sim-{dev}", help=f"simulator's end of the {dev} link")
        ap.add_argument(f"--stack-{dev}", help=f"daemon's end of the {dev} link")
    args = ap.parse_args()
    if not args.self_test and not (args.stack_tk3 or args.stack_arm or args.stack_ec):
        ap.error("give --self-test, or the serial devices of the bench")

    stack = yaml.safe_load(Path(args.config).read_text())
    scen_path = Path(args.scenario)
    if not scen_path.exists():
        scen_path = ROOT / "config/scenarios" / f"{args.scenario}.yaml"
    from_sim = subprocess.run(  # the scenario as the simulator reads it (extends resolved)
        [sys.executable, "-m", "firmware_sim", "check-config", str(scen_path)],
        capture_output=True, text=True,
    )  # fmt: skip
    if from_sim.returncode != 0:
        print(from_sim.stdout, file=sys.stderr)
        return 2
    scenario = yaml.safe_load(scen_path.read_text())
    if "mocap" not in scenario:  # an `extends:` scenario: read the base for the rates
        scenario = yaml.safe_load((scen_path.parent / f"{scenario['extends']}.yaml").read_text())

    link_dir = Path(tempfile.mkdtemp(prefix="othex-hil-"))
    mocap_port = free_port(socket.SOCK_DGRAM)
    sim_cmd = [sys.executable, "-m", "firmware_sim", "run", "--realtime",
               "--scenario", str(scen_path), "--link-dir", str(link_dir),
               "--mocap-port", str(mocap_port)]  # fmt: skip
    for dev in ("tk3", "arm", "ec"):
        path = getattr(args, f"sim_{dev}")
        if path:
            sim_cmd += [f"--{dev}-device", path]
    # as flightstack sitl --realtime: a CPU kept for the daemon's loop, the simulator beside
    cpu = loop_cpu(Path(args.config), realtime=True)
    sim = subprocess.Popen(sim_cmd, preexec_fn=plant_set_up(cpu, realtime=True))
    stack_proc = None
    watch = None
    try:
        deadline = time.monotonic() + 30
        while not (link_dir / "ready.json").exists():
            if sim.poll() is not None or time.monotonic() > deadline:
                print("hil: the simulator did not start", file=sys.stderr)
                return 1
            time.sleep(0.05)
        ready = json.loads((link_dir / "ready.json").read_text())
        links = stack["links"]
        for dev in ("tk3", "arm", "ec"):
            links[dev]["device"] = getattr(args, f"stack_{dev}") or ready[dev]
        links["mocap"]["port"] = mocap_port
        # On pseudo-terminals the servos are another (descheduled) process, not a bus with
        # a 1 ms FTDI latency: give the SDK's wall-clock packet timeout room (docs/links.md).
        timer_ms = 16.0 if args.self_test else 4.0
        links["arm"]["latency_timer_ms"] = max(links["arm"]["latency_timer_ms"], timer_ms)
        endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        stack["bus"]["listen"] = [endpoint]
        stack["executive"]["cpu"] = cpu
        stack["logging"]["directory"] = str(link_dir)
        stack["gcs"]["link"]["bind_port"] = 0
        cfg = link_dir / "stack.yaml"
        cfg.write_text(yaml.safe_dump(stack, sort_keys=False))
        watch = LinkWatch(endpoint, stack["vehicle"]["namespace"])
        stack_proc = subprocess.Popen(
            [sys.executable, "-m", "flightstack.cli", "run", "--config", str(cfg)]
        )
        # The watcher's session was opened before the daemon listens: Zenoh retries the
        # connection with a growing period (1 s, 2 s, 4 s, ...), and a daemon that starts
        # slowly (a loaded machine) is reached seconds later. Wait for a first sample through
        # the bus, then 3 s more for the other links to identify and stream.
        deadline, settled = time.monotonic() + 60.0, None
        while settled is None or time.monotonic() < settled:
            if stack_proc.poll() is not None:
                print("hil: the daemon exited at start-up", file=sys.stderr)
                return 1
            if watch.heard.is_set():
                settled = settled or time.monotonic() + 3.0
            elif time.monotonic() > deadline:
                print("hil: nothing from the daemon on the bus in 60 s", file=sys.stderr)
                return 1
            time.sleep(0.1)
        watch.start_window()
        time.sleep(args.seconds)
        ok, table = verdict(watch, args.seconds, expected_rates(stack, scenario))
        print(table)
        print(f"verdict: {'PASS' if ok else 'FAIL'}")
        return 0 if ok else 1
    finally:
        if watch is not None:
            watch.close()
        for proc in (stack_proc, sim):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()


if __name__ == "__main__":
    sys.exit(main())
