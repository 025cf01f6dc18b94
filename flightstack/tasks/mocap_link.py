"""The MoCap link: NatNet rigid bodies to ``mocap/<body>``, with their capture time.

A body whose pose repeats bit for bit in ``links.mocap.stuck_frames`` consecutive frames is
published untracked (and counted in ``health`` errors) until it moves: a real body's measured
pose always carries the cameras' noise, so a frozen one is a solver or a link that stopped
updating while still reporting it tracked (seen in the fault matrix: the vehicle drifted into
the pipe on a frozen pose before the estimator noticed, 4 s later). So is a pose that arrives
more than ``links.mocap.max_latency_s`` after its capture: the estimator fuses it as a late
measurement, badly beyond a few tens of ms (0.2 s of added latency drove the vehicle into the
pipe in the fault matrix, the estimator unhealthy only 3.5 s later).

The end-effector's body is also judged against itself, the vehicle's body of the same frame
and the arm's kinematics (:class:`~flightstack.estimation.mocap_consistency.EeMocapJudge`,
``links.mocap.ee_check``, with the latest ``arm/state``): while it is judged inconsistent
(noise reported as tracked) it is published untracked, counted in ``health`` errors, and the
change is told on ``events``. Believed, its noise went into the tip estimate and the contact
was lost (the mission said "no contact" 11 s later, the propellers 4.5 cm from the pipe)."""

from __future__ import annotations

import math

from ..config.links import EeCheck, LinksConfig, MocapSection
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ArmState, ComponentHealth, Event, MocapPose
from ..drivers.natnet import NatNetClient, NatNetClientConfig
from ..estimation.mocap_consistency import BodyPose, EeJudgeLimits, EeMocapJudge
from ..model.robot_model import RobotModel

VEHICLE_BODY, EE_BODY = "othex", "ee"  # the stack's names (mocap/othex, mocap/ee)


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


def ee_judge_limits(c: EeCheck, arm_cycle_hz: float) -> EeJudgeLimits:
    return EeJudgeLimits(
        speed_max_m_s=c.speed_max_m_s,
        step_noise_m=c.step_noise_m,
        rate_max_rad_s=c.rate_max_rad_s,
        step_noise_rad=c.step_noise_rad,
        offset_max_m=c.offset_max_m,
        window=c.window,
        arm_max_age_s=max(0.05, 3.0 / arm_cycle_hz),  # three arm cycles
    )


class MocapLinkTask(Task):
    inputs = ("arm/state",)

    def __init__(
        self, timing: TaskTiming, client: NatNetClient, links: LinksConfig, model: RobotModel
    ):
        super().__init__(timing, "mocap_link")
        self.client = client
        self.bodies = tuple(links.mocap.bodies)
        self.outputs = (*(f"mocap/{b}" for b in self.bodies), "health", "events")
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
        limits = ee_judge_limits(links.mocap.ee_check, links.arm.cycle_hz)
        self.ee_judge = EeMocapJudge(model, limits)
        self.inconsistent = 0  # ee frames published untracked because judged inconsistent
        self._arm_t = -math.inf

    def setup(self, bus: TaskBus) -> None:
        self.pubs = {b: bus.publisher(f"mocap/{b}", MocapPose) for b in self.bodies}
        self.pub_health = bus.publisher("health", ComponentHealth)
        self.pub_event = bus.publisher("events", Event)
        self.sub_arm = bus.latest("arm/state", ArmState)

    def step(self, t_s: float) -> None:
        poses = self.client.poll(t_s)
        if not poses:
            if t_s >= self._next_health_s:
                self._report(t_s)
            return
        self._arm_sample()
        # the vehicle's body before the ee's of the same frame (the ee is judged against it)
        for p in sorted(poses, key=lambda p: (p.frame_number, p.name == EE_BODY)):
            pub = self.pubs.get(p.name)
            if pub is None:
                continue
            late = t_s - p.t_capture_s > self.max_latency_s
            self.late += late
            tracked = p.tracking_valid and not self._frozen(p) and not late
            tracked = self._judge(t_s, p, tracked)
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

    def _arm_sample(self) -> None:
        arm = self.sub_arm.get()
        if arm is None or arm.t_sample_s == self._arm_t:
            return
        self._arm_t = arm.t_sample_s
        if arm.ok and not arm.hw_error.any():
            self.ee_judge.arm(arm.t_sample_s, arm.q_motor, arm.v_motor)
        else:
            self.ee_judge.arm_lost()

    def _judge(self, t_s: float, p, tracked: bool) -> bool:
        """Whether the body is published tracked, after the ee judge (module doc)."""
        if p.name == VEHICLE_BODY:
            pose = BodyPose(p.t_capture_s, p.p_W_m, p.q_wxyz)
            self.ee_judge.vehicle(pose if tracked else None)
            return tracked
        if p.name != EE_BODY or not tracked:
            return tracked
        was = self.ee_judge.inconsistent
        bad = self.ee_judge.ee(BodyPose(p.t_capture_s, p.p_W_m, p.q_wxyz))
        if bad != was:
            j = self.ee_judge
            text = (
                f"ee body inconsistent ({j.implausible} implausible frames, last tip offset "
                f"{j.last_offset_m:.3f} m): untracked"
                if bad
                else "ee body consistent again: tracked"
            )
            sev = Event.ERROR if bad else Event.INFO
            self.pub_event.publish(Event(t_s, t_s, severity=sev, source=self.name, text=text))
        self.inconsistent += bad
        return not bad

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
                errors=c.get("malformed", 0)
                + c.get("bad_poses", 0)
                + self.stuck
                + self.late
                + self.inconsistent,
                text=("silent: " + ",".join(silent)) if silent else "ok",
            )
        )

    def shutdown(self) -> None:
        self.client.close()
