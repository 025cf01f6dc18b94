"""One simulator run: the plant, the device emulators, their links, and serving the host.

Built once from :class:`RunOptions`; the loops (``lockstep.py``, ``realtime.py``) call
:meth:`Session.step` and the ``serve_*`` methods. Every host request is answered at once from
the current plant state, at simulated time ``plant.t_s`` (the bus's partial-packet timeout
alone uses the wall clock, as the host's SDK does).
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import load_robot, load_scenario
from ..devices.dynamixel_bus import DynamixelBus
from ..devices.ec_instrument import EcInstrument, EcInstrumentConfig
from ..devices.natnet import NAT_CONNECT, NatNetConfig, NatNetServer
from ..devices.tk3_board import Tk3Board, Tk3BoardConfig
from ..plant import Plant
from ..plant import hardware as hw
from .links import MocapLink, Recorder, open_serial
from .links_dir import LinkDir
from .truth_log import TruthLog
from .wiring import Wiring

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_ROBOT = ROOT / "config" / "robot" / "othex.yaml"
SCENARIOS = ROOT / "config" / "scenarios"
TK3_BAUD, ARM_BAUD, EC_BAUD = 500_000, 1_000_000, 921_600
PARENT_CHECK_S = 1.0  # how often an idle simulator looks for its parent
# The coast after the host left (:meth:`Session.coast_to_rest`): "at rest" is every propeller
# below REST_PROP_HZ (stopped, spinning down), the body still, for REST_HOLD_S.
REST_PROP_HZ = 2.0
REST_SPEED_M_S = 0.02
REST_RATE_RAD_S = 0.05
REST_HOLD_S = 0.5
REST_CHECK_S = 0.01
HOST_CLOSED = "host closed tk3"


@dataclass(frozen=True)
class RunOptions:
    scenario: str  # a name in config/scenarios, or a path
    link_dir: Path
    mocap_port: int
    robot: Path = DEFAULT_ROBOT
    realtime: bool = False
    duration_s: float | None = None  # of simulated time
    seed: int | None = None  # overrides the scenario's
    tk3_device: str | None = None  # HIL: real serial devices instead of ptys
    arm_device: str | None = None
    ec_device: str | None = None
    tk3_baud: int = TK3_BAUD
    arm_baud: int = ARM_BAUD
    ec_baud: int = EC_BAUD
    record_dir: Path | None = None
    truth_out: Path | None = None
    coast_max_s: float = 20.0  # host gone: step on (simulated s, at most) until at rest
    actuation_delay_ticks: int = 1  # lockstep: 1 = the plant steps k+1 while the host
    # computes tick k (its answer applies from step k+2); 0 = serial, the host's answer to
    # tick k applies from step k+1 (see firmware_sim/README.md, "Lockstep")


def scenario_path(name_or_path: str) -> Path:
    """``NAME`` → ``config/scenarios/NAME.yaml``; anything with a ``/`` or ``.yaml`` is a path."""
    if "/" in name_or_path or name_or_path.endswith((".yaml", ".yml")):
        return Path(name_or_path)
    return SCENARIOS / f"{name_or_path}.yaml"


class Session:
    def __init__(self, opts: RunOptions) -> None:
        self.opts = opts
        self.stop_reason: str | None = None
        self.signalled: str | None = None  # the last stop signal received
        self.coast: str | None = None  # what the coast after the host left came to
        self._closed = False
        path = scenario_path(opts.scenario)
        robot, scenario = load_robot(opts.robot), load_scenario(path)
        self.scenario_name = path.stem
        self.seed = int(scenario.seed if opts.seed is None else opts.seed)
        self.plant = plant = Plant(robot, scenario, seed=self.seed)
        prop = robot.propeller
        self.board = Tk3Board(
            Tk3BoardConfig(
                n_motors=len(robot.rotors),
                start_delay_s=hw.MOTOR_START_TIME_S,
                min_velocity_hz=float(prop.speed_min_hz),
                max_velocity_hz=float(prop.speed_max_hz),
                first_frame_after_one_period=True,
            )
        )
        self.bus = DynamixelBus()
        self.natnet = NatNetServer(
            NatNetConfig(rate_hz=scenario.mocap.rate_hz, latency_s=scenario.mocap.latency_s)
        )
        self.ec = EcInstrument(EcInstrumentConfig(rate_hz=scenario.ec.rate_hz, external_clock=True))
        self.wiring = Wiring(plant, self.board, self.bus, self.natnet, self.ec, self.seed)
        self.truth = TruthLog(opts.truth_out, plant.dt_s) if opts.truth_out else None

        self.link_dir = LinkDir(opts.link_dir)
        self.recorder = Recorder(opts.record_dir)
        d = self.link_dir.path
        opened = []
        try:
            self.tk3 = open_serial("tk3", d, opts.tk3_device, opts.tk3_baud, self.recorder, True)
            opened.append(self.tk3)
            self.arm = open_serial("arm", d, opts.arm_device, opts.arm_baud, self.recorder, False)
            opened.append(self.arm)
            self.ec_link = open_serial("ec", d, opts.ec_device, opts.ec_baud, self.recorder, False)
            opened.append(self.ec_link)
            self.mocap = MocapLink(("127.0.0.1", opts.mocap_port), self.recorder)
        except BaseException:
            for link in opened:
                link.close()
            self.link_dir.cleanup()
            self.recorder.close()
            if self.truth:
                self.truth.close()
            raise
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        others = (self.mocap.fileno(), self.arm.fileno(), self.ec_link.fileno())
        self._mocap_fd, self._arm_fd, self._ec_fd = others
        self._poll_all = select.epoll()
        self._poll_others = select.epoll()
        self._fds = [self._wake_r, *others]
        for fd in self._fds:
            self._poll_all.register(fd, select.EPOLLIN)
        for fd in others:
            self._poll_others.register(fd, select.EPOLLIN)
        self._tk3_polled = False  # registered once a host has opened it
        self.tk3_fd: int | None = None  # its descriptor, once registered
        self._ppid = os.getppid()
        self._parent_checked_s = time.monotonic()
        self.t_wall_start = time.monotonic()
        self.t_wall_first_step: float | None = None
        self.t_cpu_first_step = time.process_time()

    # --- start and stop -------------------------------------------------------------------
    def install_signals(self) -> None:
        def on_signal(signum, _frame):
            self.signalled = signal.Signals(signum).name
            if self.stop_reason is None:
                self.stop_reason = self.signalled

        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
        signal.set_wakeup_fd(self._wake_w, warn_on_full_buffer=False)

    def announce(self, mode: str) -> Path:
        """Every link is open: write ready.json (last)."""
        host, port = self.mocap.command_address
        info = {
            "tk3": self.tk3.path,
            "arm": self.arm.path,
            "ec": self.ec_link.path,
            "mocap": f"127.0.0.1:{self.opts.mocap_port}",
            "natnet_command": f"{host}:{port}",
            "pid": os.getpid(),
            "mode": mode,
            "scenario": self.scenario_name,
            "seed": self.seed,
            "dt_s": self.plant.dt_s,
            # lockstep: 1 = pipelined (the host acknowledges tick k once it has read the
            # device data of tick k+1, see runner/lockstep.py), 0 = serial
            "actuation_delay_ticks": self.opts.actuation_delay_ticks,
            "serial": {
                n: ("device" if getattr(self.opts, f"{n}_device") else "pty")
                for n in ("tk3", "arm", "ec")
            },
        }
        return self.link_dir.write_ready(info)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.link_dir.remove_ready()
        for link in (self.tk3, self.arm, self.ec_link, self.mocap):
            link.close()
        self.link_dir.cleanup()
        if self.truth:
            self.truth.close()
        self.recorder.close()
        signal.set_wakeup_fd(-1)
        self._poll_all.close()
        self._poll_others.close()
        os.close(self._wake_r)
        os.close(self._wake_w)

    def summary(self, mode: str, extra: str = "") -> str:
        plant = self.plant
        now = time.monotonic()
        wall = now - (self.t_wall_first_step or now)
        rtf = plant.t_s / wall if wall > 0 else 0.0
        cpu = "-"
        if plant.k:
            cpu = f"{(time.process_time() - self.t_cpu_first_step) / plant.k * 1e6:.0f}"
        line = (
            f"firmware_sim: stopped ({self.stop_reason}): {mode}, sim {plant.t_s:.3f} s, "
            f"{plant.k} steps, wall {wall:.3f} s, real-time factor {rtf:.2f}, "
            f"cpu {cpu} us/step"
        )
        return line + (f"; {extra}" if extra else "")

    def duration_reached(self, t_s: float | None = None) -> bool:
        """``--duration`` reached at ``t_s`` (default: the plant's time)."""
        d = self.opts.duration_s
        t = self.plant.t_s if t_s is None else t_s
        return d is not None and t >= d - 1e-9

    # --- after the host -----------------------------------------------------------------------
    def coast_to_rest(self) -> str:
        """The host closed its tk3 port (it stopped, or died): the robot does not vanish with
        it. Step on, sending nothing, as fast as the machine allows: the board's watchdog
        drops the motors to the slowest speed, then stops them, and the vehicle lands or falls
        as it would; the truth log keeps recording. Stops once the vehicle has been at rest
        (``REST_*``) for ``REST_HOLD_S`` with every motor stopped, after ``coast_max_s``, or on
        a signal. Returns (and keeps in :attr:`coast`) what it came to."""
        plant = self.plant
        t0 = plant.t_s
        t_end = t0 + self.opts.coast_max_s
        still_since: float | None = None
        check_every = max(1, round(REST_CHECK_S / plant.dt_s))
        outcome = f"not at rest after {self.opts.coast_max_s:g} s"
        while plant.t_s < t_end - 1e-9:
            if self.signalled is not None:
                outcome = f"stopped by {self.signalled}"
                break
            self.compute_step()
            if plant.k % check_every:
                continue
            if self._at_rest():
                still_since = plant.t_s if still_since is None else still_since
                if plant.t_s - still_since >= REST_HOLD_S - 1e-9:
                    outcome = f"at rest after {plant.t_s - t0:.2f} s"
                    break
            else:
                still_since = None
        self.coast = outcome
        return outcome

    def _at_rest(self) -> bool:
        tr = self.plant.truth()
        return bool(
            np.abs(tr.w_hz).max() < REST_PROP_HZ
            and np.linalg.norm(tr.v_W_R) < REST_SPEED_M_S
            and np.linalg.norm(tr.omega_R) < REST_RATE_RAD_S
        )

    # --- stepping ---------------------------------------------------------------------------
    def step(self):
        """One physics step, and everything the devices send for it (the I frame last)."""
        em = self.compute_step()
        self.emit(em)
        return em

    def compute_step(self):
        """One physics step and what the devices have for it, not sent yet (:meth:`emit`)."""
        plant = self.plant
        if self.t_wall_first_step is None:
            self.t_wall_first_step = time.monotonic()
            self.t_cpu_first_step = time.process_time()
        plant.step()
        em = self.wiring.after_step()
        if self.truth is not None and self.truth.due(plant.k):
            self.truth.write(plant.truth(), self.board.imu_frames)
        return em

    def emit(self, em) -> None:
        """Send a step's emission, in wire order: MoCap, EC, arm, then tk3 (``I`` last)."""
        for d in em.mocap:
            self.mocap.send_frame(d)
        if em.ec:
            self.ec_link.write(em.ec)
        if em.arm:
            self.arm.write(em.arm)
        if em.tk3:
            self.tk3.write(em.tk3)

    # --- serving the host -------------------------------------------------------------------
    def select(self, timeout: float | None):
        """Wait for host bytes (or a signal) on any link; the descriptors that are ready (a
        container: ``fd in ready``)."""
        if not self._tk3_polled:
            if self.tk3.opened:
                self._poll_all.register(self.tk3.fileno(), select.EPOLLIN)
                self._fds.append(self.tk3.fileno())
                self._tk3_polled = True
                self.tk3_fd = self.tk3.fileno()
            elif timeout is None or timeout > 0.005:
                timeout = 0.005  # look for the host opening the tk3 port
        try:
            if timeout is None:  # (a second at most: see _check_parent)
                ready = dict(self._poll_all.poll(PARENT_CHECK_S))  # (fd -> events)
            else:  # select: microseconds (epoll rounds its timeout up to a millisecond)
                ready = set(select.select(self._fds, [], [], timeout)[0])
        except InterruptedError:
            ready = set()
        if self._wake_r in ready:
            with contextlib.suppress(BlockingIOError):
                os.read(self._wake_r, 256)
        if not self._tk3_polled:  # (not opened yet)
            self.tk3.check_peer()
        if not ready:
            self._check_parent()
        return ready

    def _check_parent(self) -> None:
        """Stop if the process that started the simulator is gone (re-parented): an orphan
        would wait for its host for ever."""
        now = time.monotonic()
        if now - self._parent_checked_s < PARENT_CHECK_S:
            return
        self._parent_checked_s = now
        if os.getppid() != self._ppid and self.stop_reason is None:
            self.stop_reason = "parent exited"

    def serve_others(self, ready) -> None:
        """MoCap requests, arm and EC requests (``ready=None``: whatever is readable now)."""
        if ready is None:
            # (a poll of a pty waits for the bytes the kernel still moves between its sides)
            events = self._poll_others.poll(0.0)
            if not events:
                return
            ready = dict(events)
        if self._mocap_fd in ready:
            self.serve_mocap()
        if self._arm_fd in ready:
            self.serve_arm()
        if self._ec_fd in ready:
            self.serve_ec()

    def serve_mocap(self) -> None:
        t = self.plant.t_s
        for datagram, addr in self.mocap.recv():
            if self.wiring.mocap_silent():
                continue
            reply = self.natnet.feed(datagram, t)
            if datagram[:2] == NAT_CONNECT.to_bytes(2, "little") and addr not in (
                self.mocap.destinations
            ):
                self.mocap.destinations.append(addr)
            if reply is not None:
                self.mocap.reply(reply, addr)

    def serve_arm(self) -> None:
        data = self.arm.read()
        if not data:
            return
        t = self.plant.t_s
        self.wiring.before_arm_request(t)
        reply = self.bus.feed(data, time.monotonic())
        self.wiring.after_arm_request()
        out = self.wiring.arm_out(reply, t)
        if out:
            self.arm.write(out)

    def serve_ec(self) -> None:
        data = self.ec_link.read()
        if not data or self.wiring.ec_silent():
            return
        t = self.plant.t_s
        reply = self.ec.feed(data, t)
        out = self.wiring.ec_out([reply] if reply else [], t)
        if out:
            self.ec_link.write(out)

    def feed_tk3(self, data: bytes) -> int:
        """Host bytes into the board, all of them; returns the ``w``/``q`` frames accepted."""
        board = self.board
        n0 = board.velocity_commands
        reply = board.feed(data, self.plant.t_s)
        if reply:
            self.tk3.write(reply)
        self.wiring.after_board_commands()
        return board.velocity_commands - n0

    def read_tk3(self) -> bytes:
        data = self.tk3.read()
        if not data and self.tk3.hung_up and self.stop_reason is None:
            self.stop_reason = HOST_CLOSED
        return data
