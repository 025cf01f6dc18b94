"""Requests between tasks on the bus: trajectory hand-offs (``traj/play``, their files),
``control/cmd`` and ``params/set``, each taken at the receiving task's first run after it was
published, and refused with an event when it does not apply."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_tasks import Feeder, Sink, timing

from flightstack.core.bus import InMemoryBus
from flightstack.core.clock import SimClock
from flightstack.core.executive import Executive, Task
from flightstack.core.msgs import ControlCommand, ParameterUpdate, TrajectoryHandoff
from flightstack.reference import generators as gen
from flightstack.reference.handoff import HandoffError, HandoffWriter, load, stamped
from flightstack.reference.trajectory import FIELDS, Trajectory
from flightstack.tasks.arm_control import ArmControlTask
from flightstack.tasks.controller import ControllerTask
from flightstack.tasks.reference_player import ReferencePlayerTask


class Sender(Task):
    """Publishes what the test queues, at its next run (order 0: before the others)."""

    def __init__(self, topics):
        super().__init__(timing(1000, 0), "sender")
        self.outputs = tuple(topics)
        self.todo: list = []

    def setup(self, bus):
        self.pub = {t: bus.publisher(t) for t in self.outputs}

    def step(self, t_s):
        for topic, msg in self.todo:
            msg.t_pub_s = msg.t_sample_s = t_s
            self.pub[topic].publish(msg)
        self.todo.clear()


@pytest.fixture
def takeoff(model, cfg):
    lim = gen.MotionLimits.from_config(cfg.reference)
    return gen.takeoff(model, gen.Waypoint.of([0, 0, 0]), 0.2, lim, 100.0)


def _same(a, b) -> bool:
    return (
        np.array_equal(a.t_s, b.t_s)
        and all(np.array_equal(getattr(a, n), getattr(b, n)) for n, _ in FIELDS)
        and np.array_equal(a.in_contact, b.in_contact)
        and np.array_equal(a.segment, b.segment)
        and np.array_equal(a._cubics, b._cubics)  # what Trajectory.sample uses
    )


def _tumbling(n: int = 2000) -> Trajectory:
    """Random attitudes: normalising a unit quaternion again moves ~3 % of them by an ulp."""
    rng = np.random.default_rng(7)
    q = rng.normal(size=(3, n, 4))
    q /= np.linalg.norm(q, axis=2, keepdims=True)
    z = np.zeros((n, 3))
    return Trajectory(
        t_s=np.arange(n) * 0.01, p_W_R=rng.normal(size=(n, 3)), v_W_R=z, a_W_R=z,
        q_W_R=q[0], omega_R=z, domega_R=z, q_arm=np.zeros((n, 2)), dq_arm=np.zeros((n, 2)),
        p_W_E=z, q_W_E=q[1], q_W_I=q[2], in_contact=np.arange(n) % 3 == 0,
        segment=np.arange(n) // 100,
    )  # fmt: skip


def test_a_hand_off_round_trips_exactly_through_its_file(takeoff, tmp_path):
    w = HandoffWriter(TrajectoryHandoff.MISSION, str(tmp_path))
    msg = stamped(w.write(takeoff, w.next_id(), land_if_refused=True), 1.5)
    assert load(msg) is takeoff, "in this process: the object itself, no file read"
    remote = TrajectoryHandoff.decode(msg.encode())  # as another process receives it
    assert remote.attached is None and remote.traj_id == TrajectoryHandoff.MISSION | 1
    assert remote.land_if_refused and remote.n_knots == takeoff.n
    np.testing.assert_array_equal(remote.p0_W_R, takeoff.p_W_R[0])
    got = load(remote)
    assert got is not takeoff and _same(got, takeoff)
    tumbling = _tumbling()
    got = load(TrajectoryHandoff.decode(w.write(tumbling, w.next_id()).encode()))
    assert _same(got, tumbling), "the file's quaternions, not normalised once more"
    again = w.write(tumbling, w.next_id())
    assert again.path == remote.path.replace("000001", "000002"), "one file per trajectory"


def test_a_hand_off_file_that_changed_or_went_is_refused(takeoff, tmp_path):
    w = HandoffWriter(TrajectoryHandoff.FLIGHT, str(tmp_path))
    remote = TrajectoryHandoff.decode(w.write(takeoff, w.next_id()).encode())
    path = tmp_path / remote.path.rsplit("/", 1)[1]
    data = bytearray(path.read_bytes())
    data[-1] ^= 1
    path.write_bytes(bytes(data))
    with pytest.raises(HandoffError, match="does not match its digest"):
        load(remote)
    path.unlink()
    with pytest.raises(HandoffError, match="No such file"):
        load(remote)


def test_the_player_plays_a_hand_off_at_its_next_run_and_says_when_it_ended(model, cfg, takeoff):
    player = ReferencePlayerTask(timing(500, 1), model, cfg)
    sender = Sender(["traj/play"])
    bus = InMemoryBus()
    ex = Executive(bus, SimClock(), [sender, player], base_hz=1000)
    ex.start()
    refs = bus.queue("ref", depth=100000)
    ex.run(max_ticks=10)
    assert refs.drain() == [], "nothing to play: nothing published"
    w = HandoffWriter(TrajectoryHandoff.FLIGHT)
    sender.todo.append(("traj/play", w.write(takeoff, w.next_id())))
    ex.run(max_ticks=round((takeoff.duration_s + 0.1) * 1000))
    got = refs.drain()
    assert got[0].t_sample_s == pytest.approx(0.010), "published at tick 10, played at 10"
    assert got[0].traj_id == TrajectoryHandoff.FLIGHT | 1 and got[0].t_traj_s == takeoff.t0_s
    assert not got[0].finished and got[-1].finished
    first = next(i for i, r in enumerate(got) if r.finished)
    assert got[first].t_traj_s >= takeoff.t_s[-1] > got[first - 1].t_traj_s


def test_control_requests_are_in_force_at_the_controllers_next_cycle(model, cfg):
    ctl = ControllerTask(timing(500, 2), model, cfg)
    sender = Sender(["control/cmd", "params/set"])
    arm = ArmControlTask(timing(100, 3), model, cfg)
    tasks = [sender, Feeder(model), ctl, arm, Sink()]
    ex = Executive(InMemoryBus(), SimClock(), tasks, base_hz=1000)
    ex.run(max_ticks=200)
    ctl.ctl.position.state.sigma_W[:] = [0.1, -0.2, 0.3]
    force0 = cfg.position.ki_n_per_m_s[2] * 0.3
    sender.todo += [
        ("params/set", ParameterUpdate(path="control.position.kp_n_per_m[2]", value=44.0)),
        ("params/set", ParameterUpdate(path="control.position.ki_n_per_m_s[2]", value=4.0)),
        ("params/set", ParameterUpdate(path="control.position.nope", value=1.0)),
        ("params/set", ParameterUpdate(path="control.position.kp_n_per_m[0]", value=-5.0)),
        ("params/set", ParameterUpdate(path="inspection.thresholds.weld_min_cal", value=2.0)),
    ]
    before = ctl.params
    ex.run(max_ticks=1)  # tick 200: the sender's run; the controller (500 Hz) runs too
    assert ctl.params is not before
    p = ctl.params.position
    assert (p.kp_n_per_m[2], p.ki_n_per_m_s[2], p.kp_n_per_m[0]) == (
        44.0, 4.0, cfg.position.kp_n_per_m[0])  # fmt: skip
    # bumpless: the integral's force is kept (then this cycle's error adds a little)
    assert p.ki_n_per_m_s[2] * ctl.ctl.position.state.sigma_W[2] == pytest.approx(force0, rel=0.01)
    ex.run(max_ticks=2)
    sink = next(t for t in ex.tasks if t.name == "sink")
    for task in ("controller", "arm_control"):  # both keep the control section
        refused = [e.text for e in sink.seen["events"] if e.source == task and "refused" in e.text]
        assert len(refused) == 2, refused  # (inspection.*: not theirs, not read)
        assert "nope = 1 refused: no such parameter" in refused[0]
        assert "kp_n_per_m[0] = -5 refused" in refused[1] and "out of range" in refused[1]
    sender.todo.append(
        ("control/cmd", ControlCommand(action=ControlCommand.RESET_INTEGRALS, source="test"))
    )
    ex.run(max_ticks=1)  # tick 203: the sender; the controller runs at even ticks
    assert ctl.ctl.position.state.sigma_W[2] == pytest.approx(0.6)
    ex.run(max_ticks=1)
    assert ctl.ctl.position.state.sigma_W[2] == pytest.approx(0.0, abs=1e-3)


def test_the_hand_off_file_sizes_and_times(model, cfg, takeoff, tmp_path):
    """The figures of the hand-off (printed with -s): size per knot, write and read."""
    w = HandoffWriter(TrajectoryHandoff.MISSION, str(tmp_path))
    t0 = time.perf_counter()
    msg = w.write(takeoff, w.next_id())
    t1 = time.perf_counter()
    load(TrajectoryHandoff.decode(msg.encode()))
    t2 = time.perf_counter()
    size = (tmp_path / msg.path.rsplit("/", 1)[1]).stat().st_size
    assert size == 128 + takeoff.n * 37 * 8  # the .npy header, then 37 float64 per knot
    assert TrajectoryHandoff.SIZE < 300
    print(
        f"take-off: {takeoff.n} knots, {size / 1e3:.1f} kB, write {1e3 * (t1 - t0):.2f} ms, "
        f"read+check {1e3 * (t2 - t1):.2f} ms; message {TrajectoryHandoff.SIZE} bytes"
    )
