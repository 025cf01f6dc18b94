"""What the mission and the supervisor watch: pure functions of ages, rates and counters.

:class:`LinkRates` turns message counts sampled at the mission's rate into rates over a
sliding window (preflight: every link at ``min_rate_ratio`` of its rate or more).
:class:`FaultMonitor` turns ages and flags into the failsafe conditions, each with its own
persistence (a condition must hold for its time before it is a fault): MoCap lost,
estimator unhealthy, imu fault, tk3 link lost, arm fault, EC instrument lost, battery low,
sustained executive overruns (periods missed or ticks stalled, in every report of the
executive over ``overrun_sustained_s``), and "log write failed" when ``log_failure`` is
``land``. Once raised, a fault stays raised (the failsafe does not undo itself). These are
facts, not decisions: the supervisor task runs the monitor and the supervisor
(:mod:`flightstack.safety.supervisor`) decides, in its order, what they mean.

:func:`log_failures` is the preflight's view of the flight log (the logger's ``health``
report): a start is refused while the log cannot be written or its disk is nearly full.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from ..config.mission_run import FailsafeConfig


class LinkRates:
    """Rates of counted streams over the last ``window_s``."""

    def __init__(self, window_s: float):
        self.window_s = window_s
        self._hist: deque[tuple[float, dict[str, int]]] = deque()

    def update(self, t_s: float, counts: dict[str, int]) -> None:
        self._hist.append((t_s, dict(counts)))
        while len(self._hist) > 2 and t_s - self._hist[1][0] >= self.window_s:
            self._hist.popleft()

    def rates(self) -> dict[str, float] | None:
        """Rate of every stream, Hz; None until a whole window has been seen."""
        if len(self._hist) < 2:
            return None
        (t0, c0), (t1, c1) = self._hist[0], self._hist[-1]
        if t1 - t0 < self.window_s * 0.999:
            return None
        return {k: (c1[k] - c0.get(k, 0)) / (t1 - t0) for k in c1}


def rate_failures(
    rates: dict[str, float] | None, expected_hz: dict[str, float], ratio: float
) -> list[str]:
    if rates is None:
        return ["link rates: still measuring"]
    return [
        f"{name} at {rates.get(name, 0.0):.0f} Hz < {ratio:.0%} of {hz:g} Hz"
        for name, hz in expected_hz.items()
        if rates.get(name, 0.0) < ratio * hz
    ]


@dataclass
class Measured:
    """What the task measured this cycle (ages in s; inf when never received)."""

    t_s: float
    mocap_age_s: float  # vehicle body
    state_healthy: bool
    imu_age_s: float
    arm_age_s: float  # of the last arm/state
    arm_bad: bool  # the last arm/state not ok (a servo did not answer) or a hardware error
    ec_age_s: float
    battery_v: float  # 0: unknown
    overrun_ratio: float  # of the executive's ticks over the last report period
    log_failed: bool = False  # the flight log's writer has failed (final)
    motor_fault: str = ""  # the flight sequence's report of a motor lost in the air
    mocap_ee_age_s: float = 0.0  # of the last tracked end-effector MoCap frame
    motor_stream_low: bool = False  # a motor's telemetry below its rate (tk3 health flag)
    imu_fault: bool = False  # the estimator judged the IMU faulty (state flag IMU_FAULT)
    stall_s: float = 0.0  # the longest tick lateness in the executive's last report period
    exec_report_t_s: float | None = None  # time of that report (None: judged at t_s)


@dataclass(frozen=True)
class LogReport:
    """The logger's last ``health`` report, as the mission sees it."""

    level: int  # ComponentHealth level: 0 ok, 1 degraded, 2 failed
    flags: int  # tasks.logger: WRITE_ERROR 4, LOW_SPACE 8
    text: str


LOG_WRITE_ERROR, LOG_LOW_SPACE = 4, 8  # flags of tasks.logger (this layer does not import it)
TK3_MOTOR_STREAM_LOW = 4  # flag of tasks.fc_link's tk3 health: a motor's M stream is low
FAILED = 2


def log_failed(report: LogReport | None) -> bool:
    return report is not None and (report.level >= FAILED or bool(report.flags & LOG_WRITE_ERROR))


def log_failures(report: LogReport | None, expected: bool) -> list[str]:
    """Preflight: why the flight log cannot be trusted now (empty: it can)."""
    if not expected:
        return []
    if report is None:
        return ["flight log: no report from the logger yet"]
    if log_failed(report):
        return [f"flight log cannot be written: {report.text}"]
    if report.flags & LOG_LOW_SPACE:
        return [f"flight log: disk nearly full ({report.text})"]
    return []


class FaultMonitor:
    """Failsafe conditions with their persistence; ``active`` lists the faults raised."""

    def __init__(self, cfg: FailsafeConfig):
        self.cfg = cfg
        self.active: list[str] = []
        self._since: dict[str, float] = {}

    def update(self, m: Measured) -> tuple[str, ...]:
        c = self.cfg
        # The ages carry their own persistence; the flags need a timer.
        self._raise_if("mocap lost", m.mocap_age_s > c.mocap_lost_s)
        # the end-effector's body: without it the tip is the arm's kinematics alone, and the
        # contact went in the fault matrix (the mission said "no contact", 10 s later)
        self._raise_if("end-effector mocap lost", m.mocap_ee_age_s > c.mocap_lost_s)
        self._raise_if("tk3 link lost", m.imu_age_s > c.tk3_lost_s)
        self._raise_if("EC instrument lost", m.ec_age_s > c.ec_lost_s)
        self._persist(m.t_s, "estimator unhealthy", not m.state_healthy, c.estimator_unhealthy_s)
        # the estimator already judged it (estimation/imu_fault.py) and flies on the MoCap
        self._raise_if("imu fault", m.imu_fault)
        self._raise_if("arm fault", m.arm_age_s > c.arm_lost_s)
        self._persist(m.t_s, "arm fault", m.arm_bad, c.arm_lost_s)
        low = 0.0 < m.battery_v < c.battery_low_v
        self._persist(m.t_s, "battery low", low, c.battery_low_s)
        # the loop cannot hold: many periods missed, or long stalls (few periods missed, but
        # the vehicle flies on one command meanwhile), in every report for the hold; timed on
        # the reports, so that a burst seen in two reports never lasts the hold
        overruns = m.overrun_ratio > c.overrun_ratio_max or m.stall_s > c.overrun_stall_max_s
        t_report = m.t_s if m.exec_report_t_s is None else m.exec_report_t_s
        self._persist(t_report, "executive overruns", overruns, c.overrun_sustained_s)
        # a motor lost in the air (the board cut it; the flight sequence already judged it
        # over several frames, drivers/tk3/judge.py): land on the others at once
        self._raise_if("motor lost", bool(m.motor_fault))
        # a motor whose telemetry is gone may have stopped: nobody can tell; land
        self._persist(m.t_s, "motor telemetry lost", m.motor_stream_low, c.motor_telemetry_s)
        # the log is dead for the rest of the flight (writer.py): no persistence to wait for
        self._raise_if("log write failed", m.log_failed and c.log_failure == "land")
        return tuple(self.active)

    def _persist(self, t_s: float, name: str, cond: bool, hold_s: float) -> None:
        if not cond:
            self._since.pop(name, None)
            return
        t0 = self._since.setdefault(name, t_s)
        self._raise_if(name, t_s - t0 >= hold_s - 1e-9)  # (report times k periods apart)

    def _raise_if(self, name: str, cond: bool) -> None:
        if cond and name not in self.active:
            self.active.append(name)
