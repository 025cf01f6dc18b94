"""``flightstack status``: the task monitor, read from another process over Zenoh."""

from __future__ import annotations

import threading
import time

from flightstack.core.msgs import (
    ComponentHealth,
    ExecutiveStats,
    MessageFormatError,
    TaskStats,
    TopicCounters,
    decode_any,
)
from flightstack.core.zenoh_session import open_session


class HealthCollector:
    """Collects the latest health messages of a namespace, from a Zenoh subscriber thread."""

    def __init__(self, connect: list[str], namespace: str):
        self._lock = threading.Lock()
        self.tasks: dict[str, TaskStats] = {}
        self.components: dict[str, ComponentHealth] = {}
        self.executive: ExecutiveStats | None = None
        self.topics: dict[str, TopicCounters] = {}
        self.bad = 0
        self._session = open_session([], connect)
        # `health/**` also matches `health` itself (** is zero or more chunks)
        self._sub = self._session.declare_subscriber(f"{namespace}/health/**", self._on)

    def _on(self, sample) -> None:
        try:
            msg = decode_any(sample.payload.to_bytes())
        except MessageFormatError:
            self.bad += 1
            return
        with self._lock:
            if isinstance(msg, TaskStats):
                self.tasks[msg.name] = msg
            elif isinstance(msg, ExecutiveStats):
                self.executive = msg
            elif isinstance(msg, ComponentHealth):
                self.components[msg.component] = msg
            elif isinstance(msg, TopicCounters):
                self.topics[msg.topic] = msg

    def complete(self) -> bool:
        with self._lock:
            ex = self.executive
            return ex is not None and len(self.tasks) >= ex.n_tasks

    def close(self) -> None:
        self._sub.undeclare()
        self._session.close()


def render(c: HealthCollector, topics: bool = False) -> str:
    lines = []
    ex = c.executive
    if ex is not None:
        lines.append(
            f"executive  clock {ex.clock}  base {ex.base_hz:g} Hz  load {100 * ex.load:5.1f} %  "
            f"ticks {ex.ticks}  overruns {ex.overruns}  slips {ex.slips}  "
            f"tick lateness p99 {ex.tick_lateness_p99_us:.0f} us"
        )
    hdr = (
        f"{'task':<16}{'rate Hz':>9}{'budget':>8}{'min':>8}{'mean':>8}{'p99':>8}{'max':>8}"
        f"{'late99':>8}{'runs':>10}{'over':>7}{'slips':>7}"
    )
    lines += [hdr, "-" * len(hdr)]
    for name in sorted(c.tasks):
        s = c.tasks[name]
        lines.append(
            f"{name:<16}{s.rate_hz:>9g}{s.budget_us:>8.0f}{s.exec_min_us:>8.1f}"
            f"{s.exec_mean_us:>8.1f}{s.exec_p99_us:>8.1f}{s.exec_max_us:>8.1f}"
            f"{s.lateness_p99_us:>8.0f}{s.runs:>10}{s.overruns:>7}{s.slips:>7}"
        )
    if c.components:
        lines.append("")
        levels = {0: "ok", 1: "DEGRADED", 2: "FAILED"}
        for name in sorted(c.components):
            h = c.components[name]
            lvl = levels.get(h.level, str(h.level))
            lines.append(f"{name:<16}{lvl:<10}{h.rate_hz:>8.1f} Hz  errors {h.errors}  {h.text}")
    if topics and c.topics:
        lines += ["", f"{'topic':<24}{'rate Hz':>9}{'published':>11}{'received':>10}{'dropped':>9}"]
        for name in sorted(c.topics):
            t = c.topics[name]
            lines.append(
                f"{name:<24}{t.rate_hz:>9.1f}{t.published:>11}{t.received:>10}{t.dropped:>9}"
            )
    return "\n".join(lines)


def run_status(
    connect: list[str], namespace: str, timeout_s: float, watch: bool, topics: bool = False
) -> int:
    c = HealthCollector(connect, namespace)
    try:
        deadline = time.monotonic() + timeout_s
        while not c.complete():
            if time.monotonic() > deadline:
                got = "nothing" if c.executive is None else "incomplete statistics"
                print(f"no flight stack answering on {connect} ({namespace}): {got}")
                return 1
            time.sleep(0.05)
        while True:
            print(render(c, topics), flush=True)
            if not watch:
                return 0
            time.sleep(1.0)
            print()
    except KeyboardInterrupt:
        return 0
    finally:
        c.close()
