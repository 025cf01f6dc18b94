"""The plant's cheap per-tick paths give exactly what their general versions give."""

from __future__ import annotations

import math

import mujoco
import numpy as np
from plant_helpers import hover_speeds

from firmware_sim.plant.geometry import quat_from_rot


def test_truth_from_the_integration_state_is_the_full_copys(make_plant, robot):
    """``truth()`` copies only the integration state into its scratch data: the same bits as
    a copy of the whole data, landed (ground contacts) and lifting off, arm moving."""
    plant = make_plant({"wind": {"mean_speed_m_s": 4.0, "gust_std_m_s": 1.0}})
    spin = np.array([r.spin for r in robot.rotors], dtype=float)
    plant.set_prop_speeds_now(np.abs(hover_speeds(robot)) * spin * 0.9)
    for j in range(2):
        plant.set_servo_torque_enable(j, True)
    full = mujoco.MjData(plant.model)
    for k in range(1500):
        if k == 300:
            plant.set_prop_speed_cmd(np.abs(hover_speeds(robot)) * spin * 1.1)
        if k % 100 == 0:
            plant.set_arm_motor_velocity_cmd([0.5 * math.sin(1e-3 * k), -0.3])
        plant.step()
        if k % 50:
            continue
        truth = plant.truth()
        mujoco.mj_copyData(full, plant.model, plant.data)
        mujoco.mj_forward(plant.model, full)
        s = plant._scratch
        for name in ("xpos", "xquat", "xmat", "site_xpos", "site_xmat", "subtree_com", "cvel"):
            assert np.array_equal(getattr(s, name), getattr(full, name)), (k, name)
        assert s.ncon == full.ncon and np.array_equal(s.efc_force, full.efc_force), k
        assert np.array_equal(truth.p_W_R, full.xpos[plant.ids.othex])


def test_probe_coordinates_are_the_querys(make_plant):
    pipe = make_plant().pipe
    rng = np.random.default_rng(4)
    for _ in range(300):
        p = pipe.c_W + rng.normal(0.0, 0.3, 3)
        z = rng.normal(size=3)
        z /= np.linalg.norm(z)
        q = pipe.query(p, z, 0.004)
        got = pipe.probe_coordinates(p.tolist(), z.tolist(), 0.004)
        want = (q.gap_m, q.tilt_rad, q.weld_distance_m, q.axial_m, q.angle_rad)
        assert got == want
        assert pipe.distance(p.tolist()) == pipe.signed_distance(p)[0]


def test_quat_from_rot_normalizes_as_norm_does():
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        R = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        got = quat_from_rot(R)
        t = np.trace(R)
        assert abs(np.linalg.norm(got) - 1.0) < 1e-15
        assert np.allclose(got, q if q[0] >= 0 else -q, atol=1e-12), t


def test_servo_registers_are_the_servo_states_values(make_plant):
    plant = make_plant()
    plant.run(200)
    st = plant.servo_state()
    for j, (pos, vel, volt, temp, err) in enumerate(plant.servo_registers()):
        assert (pos, vel, volt, temp, err) == (
            float(st.position_rad[j]),
            float(st.velocity_rad_s[j]),
            float(st.voltage_v[j]),
            float(st.temperature_c[j]),
            st.hardware_error[j],
        )


def test_sensor_queues_announce_when_an_item_is_due(make_plant):
    plant = make_plant()
    popped = 0
    for _ in range(300):
        plant.step()
        due_m = plant.mocap.next_available_s <= plant.t_s + 1e-9
        due_e = plant.ec.next_available_s <= plant.t_s + 1e-9
        m, e = plant.pop_mocap_frames(), plant.pop_ec_samples()
        assert bool(m) == due_m and bool(e) == due_e
        popped += len(m) + len(e)
    assert popped > 50
    assert plant.imu_values() == plant.imu.sample.tolist()


def test_min_distance_is_the_least_distance(make_plant):
    """``PipeGeometry.min_distance`` (the truth's propeller clearance) gives the very bits of
    ``min(distance(p) for p in points)``: points inside, near and far from the pipe."""
    pipe = make_plant().pipe
    rng = np.random.default_rng(7)
    for scale in (0.005, 0.05, 0.3, 2.0):
        for _ in range(500):
            pts = (pipe.c_W + scale * rng.standard_normal((6, 3))).tolist()
            expected = min(pipe.distance(p) for p in pts)
            got = pipe.min_distance(pts)
            assert got == expected and math.copysign(1.0, got) == math.copysign(1.0, expected)
