"""The links' judges in their tasks, over the real transports: the arm link over a pty with the
real ``dynamixel-sdk`` and the servo-bus emulator (a servo whose reading freezes while it is
told to turn: ``arm/state`` not ok, an event, a health flag); the MoCap link over loopback UDP
with the NatNet emulator (an ee body that turns to noise: published untracked, an event)."""

from __future__ import annotations

import select
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from firmware_sim.devices.dynamixel_bus import DynamixelBus
from firmware_sim.devices.natnet import NatNetConfig, NatNetServer, NatNetUdpServer
from flightstack.config.robot import load_robot
from flightstack.config.stack import load_stack
from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.core.msgs import ArmCmd, ArmState, ComponentHealth, Event, MocapPose
from flightstack.drivers.arm.dynamixel import POSITION_UNIT_RAD
from flightstack.model import arm
from flightstack.model.robot_model import build_model
from flightstack.model.so3 import rot_to_quat
from flightstack.tasks.arm_link import FROZEN, ArmLinkTask, make_arm
from flightstack.tasks.mocap_link import MocapLinkTask, make_mocap

ROOT = Path(__file__).resolve().parents[2]
ACCEL = (20.0, 20.0)  # the robot file's profile accelerations (rad/s^2)
CYCLE_S = 0.01


@pytest.fixture(scope="module")
def cfg():
    return load_stack(ROOT / "config/stack.yaml")


@pytest.fixture(scope="module")
def model():
    return build_model(load_robot(ROOT / "config/robot/othex.yaml"))


def test_a_servo_reading_frozen_while_told_to_turn_makes_the_arm_state_not_ok(serve, cfg):
    bus_dev = DynamixelBus()
    server, port = serve(bus_dev)
    links = replace(cfg.links, arm=replace(cfg.links.arm, device=port.path, latency_timer_ms=4.0))
    driver = make_arm(links.arm)
    driver.open()
    task = ArmLinkTask(TaskTiming(100.0, 5000.0, 4), driver, links, ACCEL)
    bus = InMemoryBus()
    task.setup(TaskBus(bus, task))
    cmd = bus.publisher("arm/cmd", ArmCmd)
    states, events = bus.queue("arm/state", 1000), bus.queue("events", 100)
    health = bus.queue("health", 100)
    position = [0.4, 1.2]
    v = [0.0, 0.5]  # joint 2's motor told to turn at 0.5 rad/s
    ok = []
    try:
        for k in range(200):  # 2 s: 1 s turning as told, then its reading frozen
            t = k * CYCLE_S
            cmd.publish(ArmCmd(t, t, v_motor=np.array(v), enable=True))
            with server.lock:
                for j, sid in enumerate((1, 2)):
                    if k < 100 or j == 0:
                        position[j] += v[j] * CYCLE_S
                        bus_dev.servo(sid).set_measurement(position[j], v[j], 12.0, 40.0)
            task.step(t)
            ok += [(m.t_sample_s, m.ok) for m in states.drain()]
        verdicts = [(t, o) for t, o in ok]
        assert all(o for t, o in verdicts if t < 1.0)
        t_frozen = next(t for t, o in verdicts if not o)
        # 0.05 rad at 0.5 rad/s: 0.1 s after the freeze (a cycle more for the reading's lag)
        assert 1.0 + 0.09 <= t_frozen <= 1.0 + 0.13
        assert not any(o for t, o in verdicts if t >= t_frozen)
        ev = [e for e in events.drain() if isinstance(e, Event)]
        assert len(ev) == 1 and "servo 2 reading frozen" in ev[0].text
        assert ev[0].severity == Event.ERROR
        last = [h for h in health.drain() if isinstance(h, ComponentHealth)][-1]
        assert last.flags & FROZEN and last.level == ComponentHealth.FAILED
        # the reading moves again (one tick): ok again
        with server.lock:
            bus_dev.servo(2).set_measurement(position[1] + POSITION_UNIT_RAD, 0.5, 12.0, 40.0)
        task.step(2.0)
        assert states.drain()[-1].ok
    finally:
        task.shutdown()


def _wait_readable(sock, timeout_s: float = 0.5) -> None:
    select.select([sock], [], [], timeout_s)
    time.sleep(0.0005)  # both bodies are in one datagram: nothing else to wait for


def test_an_ee_body_turned_to_noise_is_published_untracked(cfg, model):
    section = replace(cfg.links.mocap, port=0)
    client = make_mocap(section)
    task = MocapLinkTask(TaskTiming(1000.0, 5000.0, 1), client, cfg.links, model)
    bus = InMemoryBus()
    task.setup(TaskBus(bus, task))
    arm_pub = bus.publisher("arm/state", ArmState)
    ee_q, events = bus.queue("mocap/ee", 1000), bus.queue("events", 100)
    server = NatNetServer(NatNetConfig(rate_hz=100.0, latency_s=0.004))
    udp = NatNetUdpServer(server, client.address)
    rng = np.random.default_rng(3)
    q_arm = np.array([0.9, -0.4])
    q_motor = arm.motor_pos_from_joint(model, q_arm)
    deflection = np.array([0.02, 0.0, -0.05])  # in R: what the arm's elasticity adds
    tracked = []
    try:
        for k in range(300):  # 3 s: clean, noise from 1 s to 2 s, clean
            t = 10.0 + k * CYCLE_S
            p_W_R = np.array([1.0 + 0.2 * k * CYCLE_S, 0.0, 1.5])  # flying at 0.2 m/s
            R_W_R = np.eye(3)
            p_W_E, R_W_E = arm.ee_pose_W(model, p_W_R, R_W_R, q_arm)
            p_W_E = p_W_E + R_W_R @ deflection
            q_W_E = rot_to_quat(R_W_E)
            if 100 <= k < 200:
                p_W_E = p_W_E + 0.3 * rng.standard_normal(3)
            server.set_body_pose("othex", tuple(p_W_R), (1.0, 0.0, 0.0, 0.0))
            server.set_body_pose("ee", tuple(p_W_E), tuple(q_W_E))
            arm_pub.publish(ArmState(t, t, q_motor=q_motor, v_motor=np.zeros(2), ok=True))
            udp.service(t)
            _wait_readable(client._sock)
            task.step(t + 0.001)
            tracked += [m.tracked for m in ee_q.drain() if isinstance(m, MocapPose)]
        assert len(tracked) == 300  # one frame per tick, in order
        assert all(tracked[:100])
        first = tracked.index(False)
        assert first == 104  # the 5th noisy frame: half of the 10-frame window
        assert not any(tracked[first:200])
        # clean again once the window holds no implausible frame (the first clean frame is
        # still a step away from the last noisy one)
        back = tracked.index(True, 200)
        assert back == 210 and all(tracked[back:])
        texts = [e.text for e in events.drain() if isinstance(e, Event)]
        assert len(texts) == 2 and "inconsistent" in texts[0] and "consistent again" in texts[1]
    finally:
        udp.close()
        task.shutdown()


def test_a_servo_with_a_hardware_error_is_not_judged_frozen_again(serve, cfg):
    # an overload switches the servo's torque off: it does not turn, whatever it is told, and
    # its link swings (its reading changes now and then). Its error is the fault (arm/state
    # carries it); the commands it ignores are not counted, so the swinging does not make the
    # reading frozen again and again (before the error is read, the unmoving servo may be)
    bus_dev = DynamixelBus()
    server, port = serve(bus_dev)
    links = replace(cfg.links, arm=replace(cfg.links.arm, device=port.path, latency_timer_ms=4.0))
    driver = make_arm(links.arm)
    driver.open()
    task = ArmLinkTask(TaskTiming(100.0, 5000.0, 4), driver, links, ACCEL)
    bus = InMemoryBus()
    task.setup(TaskBus(bus, task))
    cmd = bus.publisher("arm/cmd", ArmCmd)
    states, events = bus.queue("arm/state", 1000), bus.queue("events", 100)
    position = 1.2
    with server.lock:
        bus_dev.servo(2).set_hardware_error(0x20)  # overload
    try:
        for k in range(300):
            t = k * CYCLE_S
            cmd.publish(ArmCmd(t, t, v_motor=np.array([0.0, 0.5]), enable=True))
            if k >= 100 and (k - 100) % 30 == 0:  # from 1 s on, a tick every 0.3 s: swinging
                position += POSITION_UNIT_RAD
                with server.lock:
                    bus_dev.servo(2).set_measurement(position, 0.0, 12.0, 40.0)
            task.step(t)
        got = states.drain()
        known = next(m.t_sample_s for m in got if m.hw_error[1] == 0x20)
        assert known <= 1.0  # the health read of servo 2 (every 0.5 s, in turn)
        assert all(m.ok for m in got if m.t_sample_s >= 1.0)
        frozen = [e for e in events.drain() if isinstance(e, Event) and "frozen" in e.text]
        assert all(e.t_pub_s < known + CYCLE_S for e in frozen)
    finally:
        task.shutdown()
