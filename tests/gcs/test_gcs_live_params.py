"""Parameters set live from a real pymavlink ground station: the daemon as ``flightstack run``
builds it (real Zenoh session on loopback, the controller, arm control, EC features, logger and
gcs tasks of the shipped config), on a simulated clock ticked by the test.

A PARAM_SET of a gain is answered with PARAM_VALUE of the new value and the running task uses
it from its next cycle (the whole parameter set swapped at once); out-of-range values, EC
thresholds the calibration was not checked for, and parameters no running task applies are
refused with the value in force and a STATUSTEXT that says why; the flight log records the
change.
"""

from __future__ import annotations

import socket
import time
from dataclasses import replace

import numpy as np
import pytest
from gcs_helpers import ROOT, ground_station
from pymavlink import mavutil

from flightstack.app import build_daemon
from flightstack.config.stack import load_stack
from flightstack.core.clock import SimClock
from flightstack.core.msgs import EcRaw
from flightstack.flightlog import UlogLogSource
from flightstack.gcs.live import replaced

mv = mavutil.mavlink
TASKS = ("controller", "arm_control", "ec", "logger", "gcs")


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Daemon:
    def __init__(self, tmp_path):
        cfg = load_stack(ROOT / "config/stack.yaml")
        self.gcs_port = free_port(socket.SOCK_DGRAM)
        cfg = replace(
            cfg,
            tasks={n: cfg.tasks[n] for n in TASKS},
            bus=replace(
                cfg.bus,
                listen=(f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}",),
                external_inputs=("state", "ee", "ref", "arm/state", "ec/raw"),
            ),
            logging=replace(cfg.logging, directory=str(tmp_path)),
            gcs=replace(
                cfg.gcs, link=replace(cfg.gcs.link, bind_port=0, remote_port=self.gcs_port)
            ),
        )
        self.cfg = cfg
        self.d = build_daemon(cfg, clock=SimClock())
        self.ex = self.d.executive
        self.tasks = {t.name: t for t in self.ex.tasks}
        self.raw = self.d.bus.publisher("ec/raw", EcRaw)
        self.features = self.d.bus.queue("ec/features", 1000)

    def spin(self, seconds: float, gcs, until=None, into=None) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for _ in range(10):
                self.ex.tick()
            while (m := gcs.recv_match(blocking=False)) is not None:
                if into is not None:
                    into.append(m)
                if until is not None and until(m):
                    return True
            time.sleep(0.004)
        return False


@pytest.fixture
def link(tmp_path):
    d = Daemon(tmp_path)
    g = ground_station(d.gcs_port)
    try:
        assert d.spin(2.0, g, until=lambda m: m.get_type() == "HEARTBEAT")
        yield d, g
    finally:
        g.close()
        d.d.close()


def param_set(d, g, name: str, value: float) -> tuple[float, list[str]]:
    g.mav.param_set_send(1, 1, name.encode(), value, mv.MAV_PARAM_TYPE_REAL32)
    got = []
    ok = d.spin(1.5, g, into=got, until=lambda m: m.get_type() == "PARAM_VALUE")
    assert ok, f"no PARAM_VALUE for {name}"
    d.spin(0.15, g, into=got)  # the event comes back as STATUSTEXT
    value = [m for m in got if m.get_type() == "PARAM_VALUE"][-1]
    assert value.param_id == name
    return value.param_value, [m.text for m in got if m.get_type() == "STATUSTEXT"]


def param_read(d, g, name: str) -> float:
    g.mav.param_request_read_send(1, 1, name.encode(), -1)
    got = []
    assert d.spin(1.5, g, into=got, until=lambda m: m.get_type() == "PARAM_VALUE")
    return [m for m in got if m.get_type() == "PARAM_VALUE"][-1].param_value


def test_gains_set_from_the_ground_station_reach_the_running_tasks(link, tmp_path):
    d, g = link
    ctl, arm = d.tasks["controller"], d.tasks["arm_control"]
    kp0 = ctl.ctl.position.p.kp_n_per_m.copy()
    limit = d.cfg.control.position.integral_limit_n

    value, texts = param_set(d, g, "CTL_POS_KP_Y", 33.0)
    assert value == pytest.approx(33.0)
    assert any("CTL_POS_KP_Y = 33" in t for t in texts), texts
    np.testing.assert_array_equal(ctl.ctl.position.p.kp_n_per_m, [kp0[0], 33.0, kp0[2]])
    assert ctl.params.position is ctl.ctl.position.p
    assert param_read(d, g, "CTL_POS_KP_Y") == pytest.approx(33.0)

    # K_I: the derived bound of the integral state follows (limit / K_I), as at start-up
    value, _ = param_set(d, g, "CTL_POS_KI_X", 4.0)
    assert value == pytest.approx(4.0)
    assert ctl.ctl.position.p.sigma_max_m_s[0] == pytest.approx(limit[0] / 4.0)
    value, _ = param_set(d, g, "CTL_ATT_KD_Z", 1.25)
    assert ctl.ctl.attitude.p.kd_nm_s_per_rad[2] == pytest.approx(1.25)

    # the arm law of arm_control
    value, _ = param_set(d, g, "CTL_ARM_KP_2", 7.5)
    assert value == pytest.approx(7.5)
    assert arm.law.p.kp_per_s[1] == pytest.approx(7.5)
    e = np.array([0.0, 0.1])  # 0.1 rad behind on motor 2, nominal at rest: v = K e
    q_ref = arm.law.J_AM_inv @ np.zeros(2)
    v = arm.law.command(np.zeros(2), np.zeros(2), q_ref - e)
    assert v[1] == pytest.approx(0.75)

    # out of range (schema: K_P^P in [0, 200] N/m): refused, the value in force answered
    value, texts = param_set(d, g, "CTL_POS_KP_X", 500.0)
    assert value == pytest.approx(kp0[0])
    assert any("CTL_POS_KP_X refused" in t and "out of range" in t for t in texts), texts
    assert ctl.ctl.position.p.kp_n_per_m[0] == kp0[0]
    # a parameter that no running task applies: refused as read-only
    hover = d.cfg.flight.hover_height_m
    value, texts = param_set(d, g, "FLT_HOVER_H_M", hover + 0.5)
    assert value == pytest.approx(hover)
    assert any("FLT_HOVER_H_M refused" in t and "read-only" in t for t in texts), texts

    d.d.close()  # the flight log has the changes, as changed parameters
    log = UlogLogSource(next(tmp_path.glob("flightstack_*.ulg")))
    changed = dict(log.meta["ulog"]["changed_parameters"])
    assert changed["control.position.kp_n_per_m[1]"] == pytest.approx(33.0)
    assert changed["control.arm.kp_per_s[1]"] == pytest.approx(7.5)
    assert "control.position.kp_n_per_m[0]" not in changed


def test_ec_thresholds_set_live_change_the_decisions(link):
    d, g = link
    ec = d.tasks["ec"]
    cal = ec.calibration
    z = np.linalg.solve(cal.matrix, [5.0, 1.7])  # in contact (w_l 5 < 15), w_w = 1.7 cal
    w = cal.null_v + complex(z[0], z[1])

    def decide() -> tuple[bool, bool]:
        t = d.ex.clock.now()
        d.raw.publish(EcRaw(t, t, seq=1, w_re=w.real, w_im=w.imag))
        for _ in range(20):
            d.ex.tick()
        f = d.features.drain()[-1]
        assert f.w_w == pytest.approx(1.7)
        return f.contact, f.weld

    assert decide() == (True, True)  # 1.7 > the shipped 1.4
    value, texts = param_set(d, g, "EC_WELD_MIN", 2.0)
    assert value == pytest.approx(2.0) and ec.thresholds.weld_min_cal == 2.0
    assert decide() == (True, False)
    # a threshold the calibration was not checked for: refused with the calibration's reason
    value, texts = param_set(d, g, "EC_WELD_MIN", 0.01)
    assert value == pytest.approx(2.0)
    assert any("EC_WELD_MIN refused" in t for t in texts), texts
    assert ec.thresholds.weld_min_cal == 2.0


def test_a_set_takes_effect_at_the_next_cycle_as_a_whole(link):
    """Between the set and the controller's next run the old gains are in force; then the
    new parameter set, with the integral's force unchanged (bumpless). The two sets go out
    on ``params/set`` in the ground-station task's run, in the order set."""
    d, _ = link
    ctl, gcs = d.tasks["controller"], d.tasks["gcs"]
    store = gcs.server.params.store
    sent = d.d.bus.queue("params/set", 8)
    ctl.ctl.position.state.sigma_W[:] = [0.1, -0.2, 0.3]
    force0 = ctl.params.position.ki_n_per_m_s * ctl.ctl.position.state.sigma_W
    before = ctl.params
    store.set("control.position.ki_n_per_m_s[2]", 8.0)
    store.set("control.position.kp_n_per_m[2]", 44.0)
    assert len(sent) == 0, "published by the gcs task's run, not by the store"
    gcs.step(d.ex.clock.now())
    assert [(m.path, m.value) for m in sent.drain()] == [
        ("control.position.ki_n_per_m_s[2]", 8.0),
        ("control.position.kp_n_per_m[2]", 44.0),
    ]
    assert ctl.params is before, "not applied in the middle of a tick"
    ctl.step(d.ex.clock.now())
    assert ctl.params is not before
    assert (ctl.params.position.kp_n_per_m[2], ctl.params.position.ki_n_per_m_s[2]) == (44.0, 8.0)
    np.testing.assert_allclose(
        ctl.params.position.ki_n_per_m_s * ctl.ctl.position.state.sigma_W, force0
    )


def test_replaced_builds_a_checked_copy_of_the_config():
    cfg = load_stack(ROOT / "config/stack.yaml")
    new = replaced(cfg, "control.attitude.kp_nm_per_rad[1]", 9.0)
    assert new.control.attitude.kp_nm_per_rad[1] == 9.0
    assert cfg.control.attitude.kp_nm_per_rad[1] != 9.0, "the original is untouched"
    assert new.control.position is cfg.control.position
    with pytest.raises(ValueError, match="no such key"):
        replaced(cfg, "control.attitude.nope", 1.0)
    with pytest.raises(ValueError, match="landing_speed_m_s must not exceed"):
        replaced(cfg, "control.reference.v_max_m_s[2]", 0.01)  # a cross-field check
