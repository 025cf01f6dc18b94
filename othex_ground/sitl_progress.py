"""What ``flightstack sitl`` shows while the mission flies: phases, events, simulated time.

A Zenoh subscriber (loopback, to the daemon's own listen endpoint) on ``mission``, ``events``
and ``health/executive``; :meth:`MissionWatch.poll` prints the mission's events as they come
and a progress line every ``every_s`` of simulated time, and says when the mission is over
(``completed`` or ``aborted``), so the launcher can end the run.
"""

from __future__ import annotations

import sys
import threading
import time

from flightstack.core.msgs import (
    Event,
    ExecutiveStats,
    MessageFormatError,
    MissionStatus,
    decode_any,
)
from flightstack.core.zenoh_session import open_session

FINAL = ("completed", "aborted")
SOURCES = ("mission", "flight")  # whose events are shown (the rest is in the log)


class MissionWatch:
    def __init__(
        self,
        endpoint: str,
        namespace: str,
        every_s: float = 10.0,
        out=sys.stderr,
        wall_clock: bool | None = None,
    ):
        """``wall_clock``: the stack's clock if the caller knows it (None: learnt from its
        ``health/executive``, the first messages then show the stack's raw times)."""
        self.out = out
        self._wall_clock = wall_clock
        self.every_s = every_s
        self._lock = threading.Lock()
        self._events: list[Event] = []
        self.status: MissionStatus | None = None
        self.executive: ExecutiveStats | None = None
        self.t_sim_s = 0.0
        self._next_line = 0.0
        self._t_wall0 = time.monotonic()
        self._t_first: float | None = None  # the first stack time heard (wall clock: t0)
        self._session = open_session([], [endpoint])
        self._subs = [
            self._session.declare_subscriber(f"{namespace}/{topic}", self._on)
            for topic in ("mission", "events", "health/executive")
        ]

    def _on(self, sample) -> None:
        try:
            msg = decode_any(sample.payload.to_bytes())
        except MessageFormatError:
            return
        with self._lock:
            if self._t_first is None:
                self._t_first = msg.t_pub_s
            self.t_sim_s = max(self.t_sim_s, msg.t_pub_s)
            if isinstance(msg, MissionStatus):
                self.status = msg
            elif isinstance(msg, Event):
                self._events.append(msg)
            elif isinstance(msg, ExecutiveStats):
                self.executive = msg

    @property
    def finished(self) -> bool:
        with self._lock:
            return self.status is not None and self.status.phase in FINAL

    @property
    def t0_s(self) -> float:
        """Where the shown times start: 0 in lockstep (simulated time), the first stack time
        heard on the wall clock (whose times are the host's monotonic clock)."""
        wall = self._wall_clock
        if wall is None:
            wall = self.executive is not None and self.executive.clock == "wall"
        return self._t_first if wall and self._t_first is not None else 0.0

    def poll(self) -> None:
        with self._lock:
            events, self._events = self._events, []
            st, t, t0 = self.status, self.t_sim_s, self.t0_s
        for e in events:
            if e.source in SOURCES or e.severity >= Event.WARNING:
                tag = ("", "warning: ", "error: ")[min(e.severity, 2)]
                print(f"  [{e.t_pub_s - t0:7.2f} s] {e.source}: {tag}{e.text}", file=self.out)
        if st is not None and t >= self._next_line:
            self._next_line = t + self.every_s
            wall = max(time.monotonic() - self._t_wall0, 1e-6)
            rate = f"{(t - t0) / wall:.2f}x real time" if not t0 else "wall clock"
            print(
                f"  [{t - t0:7.2f} s] phase {st.phase} ({st.phase_time_s:.0f} s), {rate}",
                file=self.out,
            )

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._session.close()
