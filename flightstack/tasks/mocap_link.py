"""The MoCap link: NatNet rigid bodies to ``mocap/<body>``, with their capture time.

A body whose pose repeats bit for bit in ``links.mocap.stuck_frames`` consecutive frames is
published untracked (and counted in ``health`` errors) until it moves: a real body's measured
pose always carries the cameras' noise, so a frozen one is a solver or a link that stopped
updating while still reporting it tracked (seen in the fault matrix: the vehicle drifted into
the pipe on a frozen pose before the estimator noticed, 4 s later). So is a pose that arrives
more than ``links.mocap.max_latency_s`` after its capture: the estimator fuses it as a late
measurement, badly beyond a few tens of ms (0.2 s of added latency drove the vehicle into the
pipe in the fault matrix, the estimator unhealthy only 3.5 s later)."""

from __future__ import annotations

import math

from ..config.links import LinksConfig, MocapSection
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ComponentHealth, MocapPose
from ..drivers.natnet import NatNetClient, NatNetClientConfig


def make_mocap(section: MocapSection) -> NatNetClient:
    """The client bound to ``host:port``; with ``server`` set, asked to stream to us."""
    client = NatNetClient(
        NatNetClientConfig(
            port=section.port,
            host=section.host,
            bodies=tuple((b.streaming_id, name) for name, b in section.bodies.items()),
            clock_hz=section.clock_hz,
            allow_non_loopback=section.allow_lan,
        )
    )
    if section.server:
        host, _, port = section.server.rpartition(":")
        client.connect((host, int(port)))
    return client


class MocapLinkTask(Task):
    inputs = ()

    def __init__(self, timing: TaskTiming, client: NatNetClient, links: LinksConfig):
        super().__init__(timing, "mocap_link")
        self.client = client
        self.bodies = tuple(links.mocap.bodies)
        self.outputs = (*(f"mocap/{b}" for b in self.bodies), "health")
        self.silent_after_s = links.silent_after_s
        self._last_s = dict.fromkeys(self.bodies, -math.inf)
        self._count = dict.fromkeys(self.bodies, 0)
        self._next_health_s = 0.0
        self._window = (0.0, dict.fromkeys(self.bodies, 0))
        self.stuck_frames = links.mocap.stuck_frames
        self._last_pose: dict[str, tuple] = {}
        self._repeats = dict.fromkeys(self.bodies, 0)
        self.stuck = 0  # frames published untracked because their pose was frozen
        self.max_latency_s = links.mocap.max_latency_s
        self.late = 0  # ... because they arrived later than max_latency_s after capture

    def setup(self, bus: TaskBus) -> None:
        self.pubs = {b: bus.publisher(f"mocap/{b}", MocapPose) for b in self.bodies}
        self.pub_health = bus.publisher("health", ComponentHealth)

    def step(self, t_s: float) -> None:
        for p in self.client.poll(t_s):
            pub = self.pubs.get(p.name)
            if pub is None:
                continue
            late = t_s - p.t_capture_s > self.max_latency_s
            self.late += late
            tracked = p.tracking_valid and not self._frozen(p) and not late
            pub.publish(
                MocapPose(
                    t_s,
                    p.t_capture_s,
                    frame=p.frame_number,
                    p_W=p.p_W_m,
                    q_W=p.q_wxyz,
                    mean_error_m=p.mean_error_m,
                    tracked=tracked,
                )
            )
            self._last_s[p.name] = t_s
            self._count[p.name] += 1
        if t_s >= self._next_health_s:
            self._report(t_s)

    def _frozen(self, p) -> bool:
        pose = (*p.p_W_m, *p.q_wxyz)
        same = self._last_pose.get(p.name) == pose
        self._last_pose[p.name] = pose
        self._repeats[p.name] = self._repeats[p.name] + 1 if same else 0
        if self._repeats[p.name] + 1 >= self.stuck_frames:
            self.stuck += 1
            return True
        return False

    def _report(self, t_s: float) -> None:
        t0, counts0 = self._window
        span = t_s - t0
        rates = {b: (self._count[b] - counts0[b]) / span if span > 0 else 0.0 for b in self.bodies}
        self._window = (t_s, dict(self._count))
        self._next_health_s = t_s + 0.5
        silent = [b for b in self.bodies if t_s - self._last_s[b] > self.silent_after_s]
        c = self.client.counters()
        self.pub_health.publish(
            ComponentHealth(
                t_s,
                t_s,
                component="mocap",
                level=ComponentHealth.FAILED if silent else ComponentHealth.OK,
                flags=sum(1 << i for i, b in enumerate(self.bodies) if b in silent),
                rate_hz=min(rates.values()) if rates else 0.0,
                errors=c.get("malformed", 0) + c.get("bad_poses", 0) + self.stuck + self.late,
                text=("silent: " + ",".join(silent)) if silent else "ok",
            )
        )

    def shutdown(self) -> None:
        self.client.close()
