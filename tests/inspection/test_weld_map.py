"""Pipe coordinates against the plant's pipe, the probe's contact point, the weld line's error."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ec_scans import PRESS_M, TIP_RADIUS_M, make_session, scenario

from firmware_sim.plant.pipe import PipeGeometry
from flightstack.inspection import (
    PipeSurvey,
    WeldMapError,
    classify,
    clock_hours,
    contact_points_W,
    features,
    fit_weld_line,
    interpolate_poses,
    pipe_coordinates,
    scanned_arc,
    surface_point_W,
    weld_line_error,
    weld_map_params,
    weld_points,
)

SC = scenario()
GEOM = PipeGeometry(SC.pipe, SC.weld)
SURVEY = PipeSurvey.from_angles(
    SC.pipe.center_W_m,
    SC.pipe.axis_yaw_rad,
    SC.pipe.axis_pitch_rad,
    SC.pipe.diameter_m,
    SC.pipe.length_m,
)


def test_pipe_coordinates_are_the_plants():
    rng = np.random.default_rng(0)
    s = rng.uniform(-0.2, 0.2, 50)
    th = rng.uniform(-math.pi, math.pi, 50)
    p = surface_point_W(SURVEY, s, th)
    n_W = np.stack([np.zeros_like(th), np.sin(th), np.cos(th)], axis=1) @ GEOM.R_W_P.T
    for k in range(50):
        q = GEOM.query(p[k] + 0.01 * n_W[k], -n_W[k], TIP_RADIUS_M)  # a probe 8 mm off
        assert q.axial_m == pytest.approx(s[k], abs=1e-9)
        assert math.remainder(q.angle_rad - th[k], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    s2, th2 = pipe_coordinates(SURVEY, p)
    assert np.allclose(s2, s) and np.allclose(np.cos(th2 - th), 1.0)


def test_clock_positions_seen_looking_along_the_axis():
    deg = np.radians([0.0, -90.0, 90.0, 180.0, -180.0, 45.0])
    assert clock_hours(deg).tolist() == pytest.approx([12.0, 3.0, 9.0, 6.0, 6.0, 10.5])
    # the nominal pipe runs along +y_W: its robot-facing side (towards -x_W) is 9 o'clock
    _, th = pipe_coordinates(SURVEY, np.array([[1.8 - 0.2, 0.0, 1.2]]))
    assert clock_hours(th)[0] == pytest.approx(9.0)


def test_the_true_weld_line_lies_in_the_plants_weld_plane(session):
    th = np.linspace(0.5, 2.5, 30)
    p = surface_point_W(SURVEY, session.rec.weld.axial_at(SURVEY, th), th)
    n_W = np.stack([np.zeros_like(th), np.sin(th), np.cos(th)], axis=1) @ GEOM.R_W_P.T
    for k in range(th.size):
        centre = p[k] + TIP_RADIUS_M * n_W[k]  # a probe touching the pipe right there
        gap, _, weld_d = GEOM.probe_state(tuple(centre), tuple(-n_W[k]), TIP_RADIUS_M)
        assert abs(gap) < 1e-12 and abs(weld_d) < 1e-12


def test_the_contact_point_is_found_back_along_a_tilted_pressed_probe():
    th, s, tilt = math.radians(80.0), 0.03, math.radians(9.0)
    n = np.array([0.0, math.sin(th), math.cos(th)])
    tangent = np.array([1.0, 0.0, 0.0])
    z = -(math.cos(tilt) * n + math.sin(tilt) * tangent)  # into the pipe, leaning along x_P
    surf = np.array([s, 0.2 * math.sin(th), 0.2 * math.cos(th)])
    E_P = surf + PRESS_M * z  # the tip on the surface, E pressed 6 mm further in
    E_W = (GEOM.R_W_P @ E_P + GEOM.c_W)[None, :]
    z_W = (GEOM.R_W_P @ z)[None, :]
    truth = GEOM.R_W_P @ surf + GEOM.c_W
    along_axis = contact_points_W(SURVEY, E_W, z_W)[0]
    radial = contact_points_W(SURVEY, E_W)[0]
    assert np.linalg.norm(along_axis - truth) < 1e-9
    assert np.linalg.norm(radial - truth) == pytest.approx(PRESS_M * math.sin(tilt), rel=0.05)


def test_poses_are_interpolated_and_gaps_are_flagged():
    t = np.array([0.0, 0.001, 0.002, 0.2, 0.201])
    p = np.stack([t, 2 * t, -t], axis=1)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (5, 1))
    pq, z, ok = interpolate_poses(np.array([0.0005, 0.1, 0.2005, 0.3]), t, p, q, 0.05)
    assert ok.tolist() == [True, False, True, False]
    assert pq[0] == pytest.approx([0.0005, 0.001, -0.0005])
    assert z[0] == pytest.approx([0.0, 0.0, 1.0])


def test_a_republished_pose_is_dropped_and_time_going_back_is_an_error():
    """On the wall clock the estimator republishes its last estimate when no IMU frame came
    in a tick: the log then holds the same sample time twice."""
    t = np.array([0.0, 0.001, 0.001, 0.002])
    p = np.stack([t, t, t], axis=1)
    p[2] = 5.0  # a repeat keeps its first sample: this one must not be used
    q = np.tile([1.0, 0.0, 0.0, 0.0], (4, 1))
    pq, _, ok = interpolate_poses(np.array([0.0015]), t, p, q, 0.05)
    assert ok.all() and pq[0] == pytest.approx([0.0015] * 3)
    with pytest.raises(ValueError, match="must not decrease"):
        interpolate_poses(np.array([0.0015]), t[::-1], p, q, 0.05)


def _weld_line(s, cfg, thr):
    scan = s.scan
    w_l, w_w = features(s.cal, scan.w)
    contact, weld = classify(w_l, w_w, thr)
    params = weld_map_params(cfg.weld_map)
    pts = weld_points(scan.t_s, w_l, w_w, weld, scan.t_ee, scan.p_W_E, scan.q_W_E, SURVEY, params)
    p, z, ok = interpolate_poses(scan.t_s[contact], scan.t_ee, scan.p_W_E, scan.q_W_E, 0.05)
    _, th = pipe_coordinates(SURVEY, contact_points_W(SURVEY, p[ok], z[ok]))
    arc = scanned_arc(th)
    line = fit_weld_line(pts, params)
    err = weld_line_error(line, scan.weld, SURVEY, arc)
    ref_err = abs(line.axial_ref_m - scan.weld.axial_at(SURVEY, line.angle_ref_rad))
    print(
        f"weld line: RMS {err.rms_m * 1e3:.2f} mm, max {err.max_m * 1e3:.2f} mm over "
        f"{np.degrees(arc[0]):.1f}..{np.degrees(arc[1]):.1f} deg; {line.n_crossings} crossings, "
        f"{line.n_points} points; 1 sigma at the centre "
        f"{line.axial_std_at(line.angle_ref_rad) * 1e3:.2f} mm"
    )
    return pts, line, err, ref_err


def test_weld_line_from_exact_positions_is_within_2_mm(session, cfg, thr):
    pts, line, err, ref_err = _weld_line(session, cfg, thr)
    assert line.n_crossings == 4 and pts.n_no_pose == 0
    assert err.rms_m <= 0.002 and err.max_m <= 0.004
    assert ref_err <= 3.0 * line.axial_std_at(line.angle_ref_rad)


@pytest.mark.parametrize("seed", [3, 5])
def test_weld_line_with_2_mm_position_noise_is_within_4_mm(session_noisy, cfg, lim, thr, seed):
    s = session_noisy if seed == 3 else make_session(lim, thr, seed=seed, ee_noise_m=0.002)
    _, line, err, ref_err = _weld_line(s, cfg, thr)
    assert err.rms_m <= 0.004
    assert ref_err <= 3.0 * line.axial_std_at(line.angle_ref_rad)


def test_one_crossing_gives_no_weld_line(session, cfg, thr):
    pts, *_ = _weld_line(session, cfg, thr)
    first = pts.t_s < pts.t_s[pts.crossing == 1][0]
    one = type(pts)(**{**pts.__dict__, "crossing": np.where(first, pts.crossing, -1)})
    with pytest.raises(WeldMapError, match="1 weld crossing"):
        fit_weld_line(one, weld_map_params(cfg.weld_map))
