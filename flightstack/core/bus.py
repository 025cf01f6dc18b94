"""The bus: typed topics shared by the tasks of the daemon, and by other processes via Zenoh.

Tasks see one interface (:class:`Bus`): a :class:`Publisher` per topic they write, and per
topic they read either a :class:`Latest` (the newest value, for state) or a :class:`Queue`
(bounded FIFO, for commands, where every message counts). Inside the daemon a publish hands
the message object itself to the readers — no encoding, no copy, a few hundred nanoseconds —
so a published message must not be mutated afterwards: publishers build a new one each time.

:class:`InMemoryBus` is exactly that local delivery (and serves unit tests of tasks);
:class:`ZenohBus` adds, per topic, a Zenoh publisher that encodes only while some other
process is subscribed (Zenoh's matching status), and a Zenoh subscriber for topics this
process reads but nobody here publishes (inputs from a ground station or a tool).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Generic, TypeVar

import zenoh

from .msgs import Message, MessageFormatError, topic_class

M = TypeVar("M", bound=Message)


class TopicError(KeyError):
    """A topic that no message is defined for, or used with the wrong message type."""


@dataclass
class TopicStats:
    topic: str
    published: int
    received: int
    dropped: int
    rate_hz: float
    remote_in: int
    remote_out: int


class _Topic:
    """State of one topic: the latest message, the queues, the counters."""

    __slots__ = (
        "_ema_dt",
        "_last_t",
        "cls",
        "dropped",
        "has_local_publisher",
        "latest",
        "name",
        "published",
        "queues",
        "received",
        "remote_in",
        "remote_out",
        "remote_pub",
        "remote_wanted",
    )

    def __init__(self, name: str, cls: type[Message]):
        self.name = name
        self.cls = cls
        self.latest: Message | None = None
        self.queues: list[Queue] = []
        self.published = self.received = self.dropped = 0
        self.remote_in = self.remote_out = 0
        self.has_local_publisher = False
        self.remote_pub = None  # set by ZenohBus
        self.remote_wanted = False  # another process subscribes (Zenoh matching status)
        self._last_t = 0.0
        self._ema_dt = 0.0

    def deliver(self, msg: Message) -> None:
        self.latest = msg
        self.published += 1
        dt = msg.t_pub_s - self._last_t
        if dt > 0.0:
            # Exponential average of the publish interval over ~100 messages, for the rate.
            self._ema_dt = dt if self._ema_dt == 0.0 else self._ema_dt + 0.01 * (dt - self._ema_dt)
        self._last_t = msg.t_pub_s
        for q in self.queues:
            q._push(msg)

    def rate_hz(self) -> float:
        return 1.0 / self._ema_dt if self._ema_dt > 0.0 else 0.0


class Publisher(Generic[M]):
    __slots__ = ("_bus", "_topic")

    def __init__(self, bus: Bus, topic: _Topic):
        self._bus = bus
        self._topic = topic

    @property
    def topic(self) -> str:
        return self._topic.name

    def publish(self, msg: M) -> None:
        t = self._topic
        if type(msg) is not t.cls:
            raise TopicError(f"topic '{t.name}' carries {t.cls.__name__}, not {type(msg).__name__}")
        t.deliver(msg)
        if t.remote_wanted:
            self._bus._send_remote(t, msg)


class Latest(Generic[M]):
    """Reads the newest message of a topic; ``get`` returns None until one was published."""

    __slots__ = ("_seen", "_topic")

    def __init__(self, topic: _Topic):
        self._topic = topic
        self._seen = 0

    @property
    def topic(self) -> str:
        return self._topic.name

    def get(self) -> M | None:
        t = self._topic
        if t.published != self._seen:
            t.received += 1
            self._seen = t.published
        return t.latest  # type: ignore[return-value]

    def has_new(self) -> bool:
        """True if a message was published since the last ``get``."""
        return self._topic.published != self._seen


class Queue(Generic[M]):
    """Bounded FIFO of a topic's messages; when full the oldest is dropped and counted."""

    __slots__ = ("_items", "_topic", "depth")

    def __init__(self, topic: _Topic, depth: int):
        if depth < 1:
            raise ValueError("queue depth must be at least 1")
        self._topic = topic
        self.depth = depth
        self._items: deque[Message] = deque()

    @property
    def topic(self) -> str:
        return self._topic.name

    def _push(self, msg: Message) -> None:
        items = self._items
        if len(items) >= self.depth:
            items.popleft()
            self._topic.dropped += 1
        items.append(msg)

    def pop(self) -> M | None:
        try:
            msg = self._items.popleft()
        except IndexError:
            return None
        self._topic.received += 1
        return msg  # type: ignore[return-value]

    def drain(self) -> list[M]:
        items = self._items
        if not items:
            return []
        out = list(items)
        items.clear()
        self._topic.received += len(out)
        return out  # type: ignore[return-value]

    def __len__(self) -> int:
        return len(self._items)


class Bus:
    """The interface tasks use. Topics are names without the vehicle namespace."""

    def __init__(self) -> None:
        self._topics: dict[str, _Topic] = {}
        self._lock = threading.Lock()  # topic creation only; delivery is single-threaded

    def _get(self, name: str, cls: type[Message] | None = None) -> _Topic:
        t = self._topics.get(name)
        if t is None:
            with self._lock:
                t = self._topics.get(name)
                if t is None:
                    try:
                        t = _Topic(name, topic_class(name))
                    except KeyError as e:
                        raise TopicError(str(e)) from None
                    self._topics[name] = t
                    self._on_new_topic(t)
        if cls is not None and t.cls is not cls:
            raise TopicError(f"topic '{name}' carries {t.cls.__name__}, not {cls.__name__}")
        return t

    def publisher(self, topic: str, cls: type[M] | None = None) -> Publisher[M]:
        t = self._get(topic, cls)
        t.has_local_publisher = True
        return Publisher(self, t)

    def latest(self, topic: str, cls: type[M] | None = None) -> Latest[M]:
        return Latest(self._get(topic, cls))

    def queue(self, topic: str, depth: int = 16, cls: type[M] | None = None) -> Queue[M]:
        t = self._get(topic, cls)
        q: Queue[M] = Queue(t, depth)
        t.queues.append(q)
        return q

    def topics(self) -> Iterable[str]:
        return tuple(self._topics)

    def has_publisher(self, topic: str) -> bool:
        t = self._topics.get(topic)
        return t is not None and t.has_local_publisher

    def topic_stats(self, topic: str) -> TopicStats:
        t = self._topics[topic]
        return TopicStats(
            t.name, t.published, t.received, t.dropped, t.rate_hz(), t.remote_in, t.remote_out
        )

    def stats(self) -> list[TopicStats]:
        return [self.topic_stats(name) for name in list(self._topics)]

    def bridge_remote_inputs(self, topics: Iterable[str]) -> None:
        """Receive ``topics`` from other processes (no-op for the in-memory bus)."""

    def close(self) -> None:
        pass

    # hooks for the Zenoh implementation
    def _on_new_topic(self, t: _Topic) -> None:
        pass

    def _send_remote(self, t: _Topic, msg: Message) -> None:
        pass


class InMemoryBus(Bus):
    """Local delivery only: for unit tests of tasks and for tools that need no other process."""


class ZenohBus(Bus):
    """Local delivery plus Zenoh for other processes, under ``<namespace>/<topic>``."""

    def __init__(self, session, namespace: str):
        super().__init__()
        self._session = session
        self._ns = namespace.strip("/")
        self._zsubs: list = []
        self._zkeep: list = []

    def key(self, topic: str) -> str:
        return f"{self._ns}/{topic}"

    def _on_new_topic(self, t: _Topic) -> None:
        # Declared for every topic, so that any topic can be watched from outside; the
        # matching listener keeps ``remote_wanted`` true only while someone listens.
        # DROP (not BLOCK) under congestion: a slow observer must never stall the 1 kHz
        # loop; no ``express`` (with DROP it loses messages at 1 kHz, see protocols.md).
        # Only remote listeners count, not this session's own bridged subscribers.
        t.remote_pub = self._session.declare_publisher(
            self.key(t.name),
            congestion_control=zenoh.CongestionControl.DROP,
            allowed_destination=zenoh.Locality.REMOTE,
        )

        def on_matching(status, t=t) -> None:
            t.remote_wanted = bool(status.matching)

        self._zkeep.append(t.remote_pub.declare_matching_listener(on_matching))

    def _send_remote(self, t: _Topic, msg: Message) -> None:
        t.remote_pub.put(msg.encode())
        t.remote_out += 1

    def bridge_remote_inputs(self, topics: Iterable[str]) -> None:
        for name in topics:
            t = self._get(name)

            def on_sample(sample, t=t) -> None:
                try:
                    msg = t.cls.decode(sample.payload.to_bytes())
                except MessageFormatError:
                    t.dropped += 1
                    return
                t.remote_in += 1
                t.deliver(msg)

            self._zsubs.append(
                self._session.declare_subscriber(
                    self.key(name), on_sample, allowed_origin=zenoh.Locality.REMOTE
                )
            )

    def close(self) -> None:
        for s in self._zsubs:
            s.undeclare()
        self._zsubs.clear()
        self._zkeep.clear()
        for t in self._topics.values():
            if t.remote_pub is not None:
                t.remote_pub.undeclare()
                t.remote_pub = None
            t.remote_wanted = False
