"""Lockstep: the tk3 IMU stream's schedule is the clock, the host's ``w`` frame its tick
acknowledgement.

Per tick k: send what the devices have for step k (MoCap datagrams, EC samples, tk3 C/B/M
frames, the tk3 ``I`` frame), then the lockstep clock frame ``^K$`` *last*; then wait, serving
every link at once from the current state, until the host has acknowledged (with one ``w`` or
``q`` frame per ``K`` frame) tick k (serial) or tick k-1 (pipelined, below), and only then step
and send tick k+1. A tick is every step whose ``I`` frame is due, whether a fault let it out
or not: the clock is the simulation's, not a device's, so an IMU that is off, stuck or late
is flown like any other fault, with the host's clock in step with the plant. ``K`` is
lockstep's own frame: no real board sends it. With an IMU period of P µs the plant makes
P / 1000 steps per tick (whatever the board's schedule gives for other periods). While the
IMU stream is off (start-up, or ``i 0``) the plant does not move: requests are served at
the current time.

Pipelining (``actuation_delay_ticks`` 1, the default): two ticks in flight. The plant steps
k+1 and sends tick k+1 as soon as the host has acknowledged tick k-1, while the host
computes tick k; the host, for its part, acknowledges tick k only once it has read what the
devices sent for tick k+1 (the daemon's ``fc_ack`` task, between the device links and the
arm link), so it never reads data of a later tick early. The host's answer to tick k (its
``w``) takes effect from step k+2, and its requests during tick k (written after its
acknowledgement of tick k-1) are answered from the state of step k+1. A fixed one-tick
actuation delay (1 ms at 1 kHz), the same at every tick: the run stays reproducible for a
seed, the two processes use the two cores at once, and neither waits for the other's
wake-up on a pseudo-terminal (~75 us each way on a two-core VM: with one tick in flight
those hand-offs, and the plant's step, were on the critical path of every tick). With 0 the
loop is serial: step k+1 waits for the host's answer to tick k.

What "the host has finished tick k" means, exactly: the host bytes on tk3 up to and including
the acknowledging ``w`` are handled at tick k; bytes after it in the same read are held and
handled at k+1. Serial: when the ``w`` arrives the other links are read once more (a direct
read also flushes what the kernel still holds between a pty's two sides), so that everything
the host wrote before its ``w`` is handled at k. Pipelined: the host goes on to tick k+1 at
once, so host bytes on another link are handled after every acknowledgement written before
them (tk3 is read directly first, and a settled acknowledgement steps the plant before they
are served); a request the host waits for the answer of before acknowledging (the arm's
sync read after its sync write) is therefore always answered from the same step. A host
that writes to another link without waiting for an answer and then acknowledges may see
that request handled at k or k+1: not reproducible (the daemon does so only while the IMU
stream is off, at start-up, or when a link re-opens after a fault).
Nothing of tick k+2 is sent before the acknowledgement of tick k, whatever the delay.

"""

from __future__ import annotations

import time

from .session import HOST_CLOSED, Session

FINAL_ACK_TIMEOUT_S = 1.0
CLOCK_FRAME = b"^K$"  # lockstep's tick, after the tick's device frames (no real board sends it)


class LockstepLoop:
    mode = "lockstep"

    def __init__(self, session: Session) -> None:
        self.s = session
        self.owed = 0  # ticks sent and not yet acknowledged
        self.acks = 0
        self.extra_acks = 0  # w frames that acknowledged nothing
        self.imu_withheld = 0  # ticks whose I frame a fault held or dropped
        self._pending = b""  # tk3 bytes after an acknowledgement: handled at the next tick
        self.delay_ticks = session.opts.actuation_delay_ticks
        if self.delay_ticks not in (0, 1):
            raise ValueError("actuation_delay_ticks must be 0 or 1")
        self.window = 1 + self.delay_ticks  # ticks sent and not yet acknowledged, at most

    def run(self) -> None:
        s = self.s
        while s.stop_reason is None:
            if self.owed < self.window and self._stream_on():
                if self._advance():
                    self._finish_last_tick()
                    s.stop_reason = s.stop_reason or "duration reached"
                continue
            self._serve_once()
        if self._pending and s.stop_reason == HOST_CLOSED:
            # what the host wrote last (its stop) still reaches the board before the coast
            s.feed_tk3(self._pending)
            self._pending = b""

    def _stream_on(self) -> bool:
        s = self.s
        return s.tk3.opened and s.board.stream_period_us("I") > 0

    def _finish_last_tick(self) -> None:
        """``--duration`` reached: let the host read the last tick (closing the pty at once
        could discard what it has not read yet), for at most a second: serial, until it
        acknowledged it; pipelined, until it acknowledged the one before (which it does once
        it has read the last)."""
        s = self.s
        t_end = time.monotonic() + FINAL_ACK_TIMEOUT_S
        while self.owed >= self.window and s.stop_reason is None and time.monotonic() < t_end:
            self._serve_once(max(0.0, t_end - time.monotonic()))

    def _advance(self) -> bool:
        """Step the plant and send the tick. True once the tick sent reaches ``--duration``."""
        s = self.s
        em = s.compute_step()
        t_s = s.plant.t_s
        if em.imu_made:
            em = em._replace(tk3=em.tk3 + CLOCK_FRAME)
            self.owed += 1
            self.imu_withheld += em.imu_sent == 0
        s.emit(em)
        if s.duration_reached(t_s):
            return True
        if self._pending:
            self._handle_tk3(b"")
        return False

    def _serve_once(self, timeout: float | None = None) -> None:
        s = self.s
        ready = s.select(timeout)
        if s.stop_reason is not None:
            return
        if self.window == 1:
            s.serve_others(ready)
            if s.tk3_fd in ready:  # (registered once the host has opened it)
                self._handle_tk3(s.read_tk3())
            return
        # pipelined: tk3 first, read even when not reported ready, so that an acknowledgement
        # written before a request on another link steps the plant before the request is
        # served (the others stay readable for the next round)
        if s.tk3_fd is not None and self._handle_tk3(s.read_tk3()) and self._stream_on():
            return
        s.serve_others(ready)

    def _handle_tk3(self, data: bytes) -> bool:
        """Feed host bytes frame by frame; stop after an acknowledgement that lets the plant
        step (the rest waits for the next tick). True if one did."""
        s = self.s
        data = self._pending + data
        self._pending = b""
        if not data:
            return False
        i = 0
        while i < len(data):
            j = data.find(b"$", i)
            if j < 0:
                s.feed_tk3(data[i:])  # a partial frame: the board keeps it
                return False
            acks = s.feed_tk3(data[i : j + 1])
            i = j + 1
            if not acks:
                continue
            self.acks += acks
            settled = min(acks, self.owed)
            self.extra_acks += acks - settled
            self.owed -= settled
            if settled and self.owed < self.window:
                self._pending = data[i:]
                if self.window == 1:
                    s.serve_others(None)  # what the host wrote before its w belongs to this tick
                return True
        return False

    def summary(self) -> str:
        return (
            f"acks {self.acks}, extra acks {self.extra_acks}, "
            f"ticks without an IMU frame {self.imu_withheld}"
        )
