"""The eddy-current instrument link: every complex sample to ``ec/raw`` (a queue topic).

A run of ``links.ec.frozen_samples`` bit-identical samples is a frozen instrument (a real
one's noise never repeats a float pair): until the value changes its samples are dropped and
counted (``frozen``), ``health`` says "frozen", and the EC's age grows into the mission's
"EC instrument lost".
"""

from __future__ import annotations

import math

from ..config.links import EcSection, LinksConfig
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ComponentHealth, EcRaw
from ..drivers.ec_serial import EcLink

FROZEN = 2  # health flag (1: silent)


def make_ec(section: EcSection) -> EcLink:
    return EcLink(section.device, section.baud)


class EcLinkTask(Task):
    inputs = ()
    outputs = ("ec/raw", "health")

    def __init__(self, timing: TaskTiming, ec: EcLink, links: LinksConfig):
        super().__init__(timing, "ec_link")
        self.ec = ec
        self.rate_hz = links.ec.rate_hz
        self.silent_after_s = links.silent_after_s
        self._last_s = -math.inf
        self._next_health_s = 0.0
        self.frozen_after = links.ec.frozen_samples
        self._value: tuple[float, float] | None = None
        self._repeats = 0  # samples equal to the one before, in a row
        self.frozen = 0  # samples dropped as frozen

    def setup(self, bus: TaskBus) -> None:
        self.pub = bus.publisher("ec/raw", EcRaw)
        self.pub_health = bus.publisher("health", ComponentHealth)

    def step(self, t_s: float) -> None:
        for s in self.ec.poll(t_s):
            value = (s.re_v, s.im_v)
            self._repeats = self._repeats + 1 if value == self._value else 0
            self._value = value
            if self._frozen():
                self.frozen += 1
                continue
            self.pub.publish(
                EcRaw(t_s, s.t_s, seq=s.seq, w_re=s.re_v, w_im=s.im_v, status=s.status)
            )
            self._last_s = t_s
        if t_s >= self._next_health_s:
            self._next_health_s = t_s + 0.1
            silent = t_s - self._last_s > self.silent_after_s
            frozen = self._frozen()
            c = self.ec.parser.counters()
            self.pub_health.publish(
                ComponentHealth(
                    t_s,
                    t_s,
                    component="ec",
                    level=ComponentHealth.FAILED if silent or frozen else ComponentHealth.OK,
                    flags=int(silent) | FROZEN * frozen,
                    rate_hz=self.ec.rate.update(t_s) if not silent else 0.0,
                    errors=sum(v for k, v in c.items() if k != "frames_ok") + self.frozen,
                    text="frozen" if frozen else "silent" if silent else "ok",
                )
            )

    def _frozen(self) -> bool:
        """The last ``frozen_samples`` samples were all one value."""
        return bool(self.frozen_after) and self._repeats >= self.frozen_after - 1

    def shutdown(self) -> None:
        self.ec.close()
