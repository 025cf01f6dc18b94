"""The control tasks on an in-memory bus: declared interface, rates, and stale-input behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.core.bus import InMemoryBus
from flightstack.core.clock import SimClock
from flightstack.core.executive import Executive, Task, TaskTiming
from flightstack.core.msgs import ArmState, EePose, Event, Reference, State
from flightstack.model.arm import ee_pose_W
from flightstack.model.dynamics import static_wrench
from flightstack.model.robot_model import GRAVITY_M_S2
from flightstack.reference import generators as gen
from flightstack.reference.trajectory import TrajectoryError
from flightstack.tasks.arm_control import ArmControlTask
from flightstack.tasks.controller import ControllerTask
from flightstack.tasks.reference_player import ReferencePlayerTask

P_R = np.array([0.0, 0.0, 1.0])
Q_ARM = np.array([0.4, 0.2])
IDENT = np.array([1.0, 0.0, 0.0, 0.0])


def timing(rate, order):
    return TaskTiming(rate_hz=rate, budget_us=5000.0, order=order)


class Feeder(Task):
    """Publishes a robot hovering still at P_R (and its reference) until each topic's stop time.

    ``ee_offset`` shifts the published end-effector, so a test can tell whether it is used.
    """

    outputs = ("state", "ee", "arm/state", "ref")

    def __init__(self, model, stop=None, ee_offset=(0.0, 0.0, 0.0)):
        super().__init__(timing(1000, 0), "feeder")
        self.stop = {"state": 1e9, "ee": 1e9, "arm/state": 1e9, "ref": 1e9, **(stop or {})}
        self.p_W_E, _ = ee_pose_W(model, P_R, np.eye(3), Q_ARM)
        self.q_motor = model.J_AM_inv @ Q_ARM
        self.ee_offset = np.array(ee_offset)

    def setup(self, bus):
        self.pub = {t: bus.publisher(t) for t in self.outputs}

    def step(self, t):
        if t < self.stop["state"]:
            self.pub["state"].publish(State(t, t, p_W_R=P_R, q_W_R=IDENT, healthy=True))
        if t < self.stop["ee"]:
            self.pub["ee"].publish(EePose(t, t, p_W_E=self.p_W_E + self.ee_offset, q_W_E=IDENT))
        if t < self.stop["arm/state"]:
            self.pub["arm/state"].publish(ArmState(t, t, q_motor=self.q_motor, ok=True))
        if t < self.stop["ref"]:
            self.pub["ref"].publish(
                Reference(
                    t,
                    t,
                    p_W_R=P_R,
                    q_W_R=IDENT,
                    q_arm=Q_ARM,
                    p_W_E=self.p_W_E,
                    q_W_E=IDENT,
                    q_W_I=IDENT,
                )
            )


class Sink(Task):
    """Records what the control tasks publish."""

    inputs = ("wrench", "motors/cmd", "arm/cmd", "events")

    def __init__(self):
        super().__init__(timing(1000, 9), "sink")
        self.seen = {t: [] for t in self.inputs}

    def setup(self, bus):
        self.q = {t: bus.queue(t, depth=10000) for t in self.inputs}

    def step(self, t):
        for name, q in self.q.items():
            self.seen[name] += q.drain()


def run(model, cfg, seconds, feeder, extra=()):
    ctl = ControllerTask(timing(500, 2), model, cfg)
    arm = ArmControlTask(timing(200, 3), model, cfg)
    sink = Sink()
    ex = Executive(InMemoryBus(), SimClock(), [feeder, ctl, arm, sink, *extra], base_hz=1000)
    ex.run(max_ticks=round(seconds * 1000))
    return ctl, arm, sink


def test_controller_publishes_the_hover_wrench_and_signed_speeds_at_500_hz(model, cfg):
    ctl, _, sink = run(model, cfg, 1.0, Feeder(model))
    assert len(sink.seen["wrench"]) == 500 and len(sink.seen["motors/cmd"]) == 500
    w = sink.seen["wrench"][-1]
    np.testing.assert_allclose(
        np.concatenate((w.f_R, w.tau_R)), static_wrench(model, np.eye(3), Q_ARM), atol=1e-9
    )
    np.testing.assert_allclose(w.f_R_achieved, w.f_R, atol=1e-9)
    assert w.saturated == 0 and ctl.flags == 0
    cmd = sink.seen["motors/cmd"][-1].prop_speed_hz
    assert np.all(np.sign(cmd) == model.spin)  # signed by spin direction
    assert np.all(np.abs(cmd) > model.w_min_hz)


def test_nothing_is_commanded_before_a_state_estimate(model, cfg):
    _, _, sink = run(model, cfg, 0.2, Feeder(model, stop={"state": -1.0}))
    assert sink.seen["wrench"] == [] and sink.seen["motors/cmd"] == []


def test_a_stale_state_switches_to_the_open_loop_emergency_descent(model, cfg):
    _ctl, _, sink = run(model, cfg, 1.5, Feeder(model, stop={"state": 0.5}))
    by_t = {w.t_pub_s: w for w in sink.seen["wrench"]}
    before = by_t[0.99]  # the last state (t = 0.499) is 0.491 s old: still fresh
    after = by_t[1.2]
    weight = model.total_mass_kg * GRAVITY_M_S2
    assert before.f_R[2] == pytest.approx(weight, rel=1e-9)
    descent = model.total_mass_kg * (GRAVITY_M_S2 - cfg.safety.emergency_descent_m_s2)
    assert after.f_R[2] == pytest.approx(descent, rel=1e-9)
    np.testing.assert_allclose(after.tau_R, static_wrench(model, np.eye(3), Q_ARM)[3:], atol=1e-12)
    texts = [e.text for e in sink.seen["events"] if e.source == "controller"]
    assert "state stale: safe behaviour" in texts
    assert any(e.severity == Event.WARNING for e in sink.seen["events"])


def test_an_unhealthy_fresh_state_is_told_apart_from_a_stale_one(model, cfg):
    class Gap(Feeder):  # IMU_GAP from 0.5 s on: the state keeps coming, not healthy
        def step(self, t):
            super().step(t)
            if t >= 0.5:
                st = State(t, t, p_W_R=P_R, q_W_R=IDENT, healthy=False, flags=0x10)
                self.pub["state"].publish(st)

    _ctl, _, sink = run(model, cfg, 0.7, Gap(model))
    texts = [e.text for e in sink.seen["events"] if e.source == "controller"]
    assert "state unhealthy (flags 0x10): safe behaviour" in texts
    assert "mode: emergency" in texts  # IMU_GAP leaves no attitude: the open loop


def test_a_stale_reference_holds_the_last_one(model, cfg):
    ctl, _, sink = run(model, cfg, 1.5, Feeder(model, stop={"ref": 0.3}))
    w = sink.seen["wrench"][-1]  # the robot is where the last reference was: hover
    np.testing.assert_allclose(
        np.concatenate((w.f_R, w.tau_R)), static_wrench(model, np.eye(3), Q_ARM), atol=1e-9
    )
    assert ctl.flags == 2  # REF_STALE
    assert "ref stale: safe behaviour" in [e.text for e in sink.seen["events"]]


def test_a_stale_end_effector_falls_back_to_the_rigid_kinematics(model, cfg):
    # a fresh but 5 cm wrong end-effector is used (and pushes) ...
    _, _, sink = run(model, cfg, 0.2, Feeder(model, ee_offset=(0.05, 0, 0)))
    assert sink.seen["wrench"][-1].f_R[0] < -0.3
    # ... once stale it is not: the kinematic tip is exactly on the reference
    ctl, _, sink = run(model, cfg, 1.0, Feeder(model, stop={"ee": 0.2}, ee_offset=(0.05, 0, 0)))
    assert ctl.flags == 4  # EE_STALE
    assert abs(sink.seen["wrench"][-1].f_R[0]) < 0.3  # the integral of the first 0.7 s remains


def test_arm_task_feedback_and_zero_velocity_when_its_state_is_stale(model, cfg):
    feeder = Feeder(model, stop={"arm/state": 0.5})
    feeder.q_motor = feeder.q_motor + np.array([0.1, 0.0])  # servos off the reference
    _, arm, sink = run(model, cfg, 1.5, feeder)
    cmds = sink.seen["arm/cmd"]
    assert len(cmds) == 300  # 200 Hz
    fresh = [c for c in cmds if c.t_pub_s < 0.9][-1]
    np.testing.assert_allclose(fresh.v_motor, [-0.1 * cfg.arm.kp_per_s[0], 0.0], atol=1e-12)
    late = cmds[-1]  # the last servo reading is 1 s old: hold, torque on
    assert late.enable and np.all(late.v_motor == 0.0) and arm.flags == 1
    assert "arm/state stale: safe behaviour" in [e.text for e in sink.seen["events"]]


def test_player_publishes_the_trajectory_at_its_rate_and_refuses_impossible_ones(model, cfg):
    lim = gen.MotionLimits.from_config(cfg.reference)
    up = gen.takeoff(model, gen.Waypoint.of([0, 0, 0]), 0.2, lim, 100.0)
    player = ReferencePlayerTask(timing(500, 1), model, cfg, up)
    bus = InMemoryBus()
    ex = Executive(bus, SimClock(), [player], base_hz=1000)
    ex.start()
    q = bus.queue("ref", depth=100000)
    ex.run(max_ticks=round((up.duration_s + 0.5) * 1000))
    refs = q.drain()
    assert len(refs) == round((up.duration_s + 0.5) * 500)
    assert refs[0].p_W_R[2] == 0.0 and refs[-1].p_W_R[2] == pytest.approx(0.2)
    assert player.finished
    beyond = gen.hover(model, gen.Waypoint.of([0, 0, 1], q_arm=[3.0, 0.0]), 1.0, 10.0)
    with pytest.raises(TrajectoryError, match="outside the limits"):
        player.play(beyond)
    tilted = gen.hover(model, gen.Waypoint.of([0, 0, 1], [0.9, 0.436, 0, 0]), 1.0, 10.0)
    with pytest.raises(TrajectoryError, match="input margin"):
        player.play(tilted)  # 52 deg of roll cannot be held
