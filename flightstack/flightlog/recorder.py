"""The flight recorder: which bus topics go to the log, how often, and at what cost.

Every recorded topic is read through a bus :class:`~flightstack.core.bus.Queue`, deep enough
for ``bus_queue_periods`` logger periods of a topic published at every base tick; a rate from
the ``logging`` config (:class:`RatePlan`) then keeps every message (rate at or above the base
rate) or decimates by publish time. Why always a queue and never the topic's latest value: a
latest value sampled at the logger's runs loses all but one message per run of a topic with
several publishers (``health``: every link reports there, often in the same tick), and spaces
decimated samples by whole logger periods (40 Hz from a 100 Hz logger alternates 20 and
30 ms); a queue costs the publisher one deque append (~0.1 µs) per message.

Decimation keeps a message when its publish time reaches the next due time, with half a base
tick of tolerance, and advances the due time by one period, so a 1 kHz topic logged at 300 Hz
keeps 300 messages per second, not 250 or 500. It keeps one message per period whoever
published it: topics with several publishers should be recorded in full.

Topics appear at any time (``health/topic/*`` once reported, remote inputs once bridged): the
recorder looks for new ones every ``rescan_period_s``. Formats were all written in the
definitions; a new topic only needs a subscription record. Records that structure the file
(subscriptions, changed parameters, information) are never dropped: when the writer's queue
is full only data are lost, counted, and marked with a ULog dropout record.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import json
import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import yaml

from ..config.logging import LoggingConfig
from ..core.bus import Bus, Queue
from ..core.msgs import ALL_MESSAGES, Event, Message, topic_class
from . import ulog
from .writer import UlogFileWriter, create_log_file

_LEVELS = {Event.INFO: ulog.LEVEL_INFO, Event.WARNING: ulog.LEVEL_WARNING}


class RatePlan:
    """Rate of each topic: exact entry, else the longest matching pattern, else the default."""

    def __init__(self, cfg: LoggingConfig):
        self.exact = {k: v for k, v in cfg.topics.items() if not _is_pattern(k)}
        self.patterns = sorted(
            ((k, v) for k, v in cfg.topics.items() if _is_pattern(k)), key=lambda kv: -len(kv[0])
        )
        self.default = cfg.default_rate_hz

    def rate_hz(self, topic: str) -> float:
        if topic in self.exact:
            return self.exact[topic]
        for pattern, rate in self.patterns:
            if fnmatch.fnmatchcase(topic, pattern):
                return rate
        return self.default


def _is_pattern(name: str) -> bool:
    return any(c in name for c in "*?[")


@dataclass
class TopicLog:
    """One recorded topic: its subscription in the file, its reader and counters."""

    topic: str
    cls: type[Message]
    sub_id: int
    multi_id: int
    rate_hz: float
    period_s: float  # 0: every message
    reader: Queue
    published_mark: int  # topic's publish count when subscribed
    encode: Callable[[int, Message], bytes] = ulog.data_record
    next_due: float = -math.inf
    read: int = 0  # messages taken from the bus
    logged: int = 0
    bus_dropped: int = 0


@dataclass
class RecorderStats:
    messages_logged: int = 0
    messages_dropped: int = 0  # lost to a full writer queue
    bus_dropped: int = 0  # lost to a full bus queue before the logger read them
    records_bytes: int = 0
    encode_s: float = 0.0  # time spent building records on the executive thread
    steps: int = 0


def config_text(cfg: Any) -> str:
    """The whole loaded configuration as YAML (tuples as lists), for the log."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items()}
        if isinstance(v, tuple | list):
            return [plain(x) for x in v]
        return v

    return yaml.safe_dump(plain(cfg), sort_keys=False, allow_unicode=True)


class FlightRecorder:
    """Records bus topics into one ULog file through a :class:`UlogFileWriter`."""

    def __init__(
        self,
        bus: Bus,
        cfg: LoggingConfig,
        base_hz: float,
        run_hz: float,
        infos: dict[str, bool | int | float | str],
        config_yaml: str,
        params: Iterable[tuple[str, bool | int | float]],
        meta: Mapping[str, Any] | None = None,
    ):
        """``meta``: more JSON-able mappings to keep in the log (e.g. ``calibration``), read
        back by :class:`~flightstack.flightlog.reader.UlogLogSource` as ``meta[<key>]``."""
        self.bus = bus
        self.cfg = cfg
        self.plan = RatePlan(cfg)
        self.base_hz = base_hz
        self.run_hz = run_hz
        self.tol_s = 0.5 / base_hz
        self.queue_depth = max(16, math.ceil(cfg.bus_queue_periods * base_hz / run_hz))
        self.infos = dict(infos)
        self.config_yaml = config_yaml
        self.params = list(params)
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        self.path, fd = create_log_file(cfg.directory, cfg.file_prefix, stamp)
        self.writer = UlogFileWriter(
            fd,
            cfg.queue_bytes,
            cfg.flush_period_s,
            cfg.write_bytes,
            cfg.fsync,
            fail_after_bytes=cfg.fail_after_bytes,
        )
        self.logs: dict[str, TopicLog] = {}
        self._formats = frozenset(ALL_MESSAGES)
        self._active: list[TopicLog] = []  # recorded topics read each step (not events)
        # The definitions are built now (not in the loop); the first step adds the header.
        infos = [*self.infos.items(), ("queue_depth", self.queue_depth)]
        self._definitions = ulog.definitions_body(
            sorted(self._formats, key=lambda c: c.MSG_ID),
            infos,
            [("config_yaml", self.config_yaml)]
            + [(f"meta_json.{k}", json.dumps(v)) for k, v in (meta or {}).items()],
            self.params,
        )
        self._multi: dict[str, int] = {}  # format name -> next multi-instance id
        self._control: list[bytes] = []  # structure records: never dropped
        self._events: Queue | None = None
        self._dropped_t0 = math.inf  # first and last publish time of dropped data
        self._dropped_t1 = -math.inf
        self._next_rescan = -math.inf
        self.started = False
        self.closed = False
        self.stats = RecorderStats()

    # ---- subscriptions ----------------------------------------------------------------------

    def rescan(self) -> None:
        """Subscribe to topics not seen yet; update the bus-queue drop counts."""
        for name in self.bus.topics():
            if name not in self.logs:
                self._subscribe(name)
        for tl in self.logs.values():
            if tl.sub_id >= 0:
                published = self.bus.topic_stats(tl.topic).published - tl.published_mark
                lost = published - tl.read - len(tl.reader)
                if lost > tl.bus_dropped:
                    self.stats.bus_dropped += lost - tl.bus_dropped
                    tl.bus_dropped = lost

    def _subscribe(self, name: str) -> None:
        rate = self.plan.rate_hz(name)
        t_cls = topic_class(name)
        if t_cls not in self._formats:  # defined after start-up: no format in this file
            self.logs[name] = TopicLog(name, t_cls, -1, -1, 0.0, 0.0, _NoReader(), 0)
            self._control.append(ulog.info(f"unlogged_topic.{name}", "no format in this log"))
            return
        if name == "events" and self._events is None:
            # Always read every event: they become ULog logged strings as well as data.
            self._events = self.bus.queue(name, self.queue_depth)
        if rate <= 0.0:
            self.logs[name] = TopicLog(name, t_cls, -1, -1, 0.0, 0.0, _NoReader(), 0)
            return
        every = rate >= self.base_hz
        reader = self._events if name == "events" else self.bus.queue(name, self.queue_depth)
        fmt = ulog.format_name(t_cls)
        multi = self._multi.get(fmt, 0)
        self._multi[fmt] = multi + 1
        sub_id = len([t for t in self.logs.values() if t.sub_id >= 0])
        tl = TopicLog(
            name,
            t_cls,
            sub_id,
            multi,
            rate,
            0.0 if every else 1.0 / rate,
            reader,
            self.bus.topic_stats(name).published,
            ulog.record_encoder(t_cls),
        )
        self.logs[name] = tl
        if name != "events":
            self._active.append(tl)
        self._control.append(ulog.add_logged(sub_id, multi, fmt))
        self._control.append(ulog.info(f"bus_topic.{fmt}.{multi}", name))
        self._control.append(ulog.info(f"log_rate_hz.{fmt}.{multi}", float(rate)))

    # ---- running ----------------------------------------------------------------------------

    def start(self, t_s: float) -> None:
        """Queue the header and definitions, start the writer thread (first step)."""
        self.writer.submit(ulog.file_header(_us(t_s)) + self._definitions, force=True)
        self._definitions = b""
        self.writer.start()
        self.started = True

    def param_changed(self, name: str, value: bool | int | float, t_s: float) -> None:
        self._control.append(ulog.parameter(name, value))

    def step(self, t_s: float) -> None:
        if not self.started:
            self.start(t_s)
        t0 = time.perf_counter()
        if t_s >= self._next_rescan:
            self._next_rescan = t_s + self.cfg.rescan_period_s
            self.rescan()
        data: list[bytes] = []
        if self._events is not None:
            events = self._events.drain()
            ev_log = self.logs.get("events")
            for e in events:
                level = _LEVELS.get(e.severity, ulog.LEVEL_ERROR)
                text = f"{e.source}: {e.text}" if e.source else e.text
                self._control.append(ulog.logged_string(level, _us(e.t_pub_s), text))
            if ev_log is not None and ev_log.sub_id >= 0:
                self._take(ev_log, events, data)
        for tl in self._active:
            if len(tl.reader):
                self._take(tl, tl.reader.drain(), data)
        self._submit(data, len(data))
        self.stats.steps += 1
        self.stats.encode_s += time.perf_counter() - t0

    def _take(self, tl: TopicLog, msgs: list[Message], out: list[bytes]) -> None:
        tl.read += len(msgs)
        sub = tl.sub_id
        period = tl.period_s
        enc = tl.encode
        if period == 0.0:
            out.extend([enc(sub, m) for m in msgs])
            tl.logged += len(msgs)
            return
        tol = self.tol_s
        due = tl.next_due
        for m in msgs:
            t = m.t_pub_s
            if t + tol < due:
                continue
            due = due + period if t - due < period else t + period
            out.append(enc(sub, m))
            tl.logged += 1
        tl.next_due = due

    def _submit(self, data: list[bytes], n_msgs: int, force: bool = False) -> None:
        control = self._control
        if not data and not control:
            return
        pending_dropout = self._dropped_t1 >= self._dropped_t0
        head = b"".join(control)
        if pending_dropout:
            head += ulog.dropout((self._dropped_t1 - self._dropped_t0) * 1e3)
        chunk = head + b"".join(data)
        if self.writer.submit(chunk, force):
            self._control = []
            self.stats.messages_logged += n_msgs
            self.stats.records_bytes += len(chunk)
            if pending_dropout:
                self._dropped_t0, self._dropped_t1 = math.inf, -math.inf
            return
        # Full: keep the structure records for the next chunk, lose (and count) the data.
        self.stats.messages_dropped += n_msgs
        if data:
            t_first, t_last = _span(data)
            self._dropped_t0 = min(self._dropped_t0, t_first)
            self._dropped_t1 = max(self._dropped_t1, t_last)

    def close(self, t_s: float, timeout_s: float) -> bool:
        """Record what is left, the final counters, and close the file."""
        if self.closed:
            return True
        if not self.started:
            self.start(t_s)
        self.step(t_s)
        self.rescan()
        s, w = self.stats, self.writer.stats
        for key, value in (
            ("logger_messages_logged", s.messages_logged),
            ("logger_messages_dropped", s.messages_dropped),
            ("logger_bus_dropped", s.bus_dropped),
            ("logger_chunks_dropped", w.chunks_dropped),
            ("logger_encode_s", round(s.encode_s, 6)),
            ("logger_flushes", w.flushes),
            ("logger_fsync_p50_us", round(self.writer.fsync_times.percentile(0.5) * 1e6, 1)),
            ("logger_fsync_p99_us", round(self.writer.fsync_times.percentile(0.99) * 1e6, 1)),
            ("logger_fsync_max_us", round(self.writer.fsync_times.percentile(1.0) * 1e6, 1)),
            ("logger_finished", 1),
        ):
            self._control.append(ulog.info(key, value))
        self._submit([], 0, force=True)
        self.closed = True
        return self.writer.close(timeout_s)


class _NoReader:
    """Reader of a topic that is not recorded (rate 0)."""

    def __len__(self) -> int:
        return 0


def _span(data: list[bytes]) -> tuple[float, float]:
    """Publish times (s) of the first and last data records of a chunk."""
    first = int.from_bytes(data[0][5:13], "little") * 1e-6
    last = int.from_bytes(data[-1][5:13], "little") * 1e-6
    return min(first, last), max(first, last)


def _us(t_s: float) -> int:
    return int(t_s * 1e6 + 0.5) if t_s > 0.0 else 0
