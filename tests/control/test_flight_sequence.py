"""The flight sequence state machine on arrays: phases, motor requests, trajectories, failures."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from flightstack.control.flight_sequence import (
    Command,
    FlightInputs,
    FlightSequence,
    Motor,
    Phase,
    SequenceParams,
)
from flightstack.control.flight_trajectories import FlightTrajectories, TipModel
from flightstack.model.arm import ee_pose_W
from flightstack.model.elastic import gravity_tip_deflection_R
from flightstack.model.so3 import quat_to_rot, rot_from_rpy, rot_to_quat
from flightstack.reference import generators as gen
from flightstack.reference.trajectory import TrajectoryError

PERIOD = 0.02  # 50 Hz
GROUND = np.array([0.1, -0.2, 0.23])
YAW = 0.3
Q_ARM = np.array([1.5708, 1.0])
OFFSET = np.array([0.037, 0.0, -0.047])  # the sag of the arm, measured on the ground


def params(**kw) -> SequenceParams:
    base = dict(
        auto_takeoff=True,
        ready_time_s=1.0,
        hover_height_m=1.0,
        hover_time_s=2.0,
        motor_start_timeout_s=15.0,
        motor_stop_timeout_s=5.0,
        landed_speed_m_s=0.02,
        landed_time_s=0.5,
        landed_timeout_s=3.0,
        start_tolerance_m=0.05,
        start_tolerance_rad=0.05,
        ramp_up_s=3.0,
        ramp_margin_s=PERIOD,
    )
    base.update(kw)
    return SequenceParams(**base)


@pytest.fixture
def seq(model, cfg):
    ref = cfg.reference
    trajs = FlightTrajectories(
        model,
        gen.MotionLimits.from_config(ref),
        ref.sample_hz,
        ref.landing_speed_m_s,
        ref.touchdown_depth_m,
    )
    return FlightSequence(params(), trajs)


class World:
    """What the task would measure: a vehicle that follows the played trajectory exactly."""

    def __init__(self):
        self.t = 0.0
        self.ready = True
        self.spinning = 0
        self.emergency = False
        self.traj = None
        self.t_play = 0.0
        self.p = GROUND.copy()
        self.v = np.zeros(3)
        self.q = rot_to_quat(rot_from_rpy(np.array([0.01, -0.02, YAW])))  # not quite level

    def inputs(self) -> FlightInputs:
        last = None
        played = False
        if self.traj is not None:
            last = self.traj.sample(self.traj.t0_s + self.t - self.t_play)
            played = self.t - self.t_play >= self.traj.duration_s
            self.p, self.v = last.p_W_R, last.v_W_R
        return FlightInputs(
            t_s=self.t,
            ready=self.ready,
            p_W_R=self.p,
            v_W_R=self.v,
            q_W_R=self.q,
            q_arm=Q_ARM,
            tip_offset_W=OFFSET,
            motors_fresh=True,
            n_spinning=self.spinning,
            motor_emergency=self.emergency,
            played=played,
            last_ref=last,
        )

    def step(self, seq: FlightSequence):
        out = seq.step(self.inputs())
        if out.play is not None:
            self.traj, self.t_play = out.play, self.t
        self.t += PERIOD
        return out


def run_until(world, seq, phase, timeout_s=60.0):
    outs = []
    while seq.phase is not phase:
        assert world.t < timeout_s, f"{phase} not reached; now {seq.phase}"
        outs.append(world.step(seq))
    return outs


def motors(outs):
    return [o.motor for o in outs if o.motor is not Motor.NONE]


def test_the_automatic_sequence_flies_once_from_start_to_stop(model, seq):
    w = World()
    outs = run_until(w, seq, Phase.MOTOR_START)
    assert w.t >= 1.0  # ready for ready_time_s first
    assert motors(outs) == [Motor.START]
    hold = w.traj
    # the ground hold: pressed 5 cm down, tip offset added to the rigid kinematics
    assert hold.p_W_R[0] == pytest.approx(GROUND - np.array([0.0, 0.0, 0.05]))
    p_E, _ = ee_pose_W(model, hold.p_W_R[0], quat_to_rot(hold.q_W_R[0]), Q_ARM)
    assert hold.p_W_E[0] == pytest.approx(p_E + OFFSET)
    for _ in range(10):  # motors not spinning yet: waits
        assert not motors([w.step(seq)])
    w.spinning = 6
    t_spin = w.t
    outs = run_until(w, seq, Phase.TAKEOFF)
    assert w.t - t_spin >= 3.0  # the tk3 ramp
    assert outs[-1].reset_integrals
    climb = w.traj
    top = climb.knot(climb.n - 1)
    assert top.p_W_R == pytest.approx(GROUND + np.array([0.0, 0.0, 1.0]))
    R_top = quat_to_rot(top.q_W_R)  # the climb ends level, at the ground's heading
    assert R_top[2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)
    assert np.arctan2(R_top[1, 0], R_top[0, 0]) == pytest.approx(YAW)
    run_until(w, seq, Phase.HOVER)
    t_hover = w.t
    run_until(w, seq, Phase.LANDING)
    assert w.t - t_hover == pytest.approx(2.0, abs=2 * PERIOD)
    descent = w.traj
    end = descent.knot(descent.n - 1)
    assert end.p_W_R[2] == pytest.approx(GROUND[2] - 0.05)
    p_E, _ = ee_pose_W(model, end.p_W_R, quat_to_rot(end.q_W_R), end.q_arm)
    p_E_top, _ = ee_pose_W(model, top.p_W_R, R_top, top.q_arm)
    assert end.p_W_E - p_E == pytest.approx(top.p_W_E - p_E_top)  # the hover's offset is kept
    outs = run_until(w, seq, Phase.MOTOR_STOP)
    assert motors(outs) == [Motor.STOP]
    w.spinning = 0
    run_until(w, seq, Phase.IDLE)
    for _ in range(200):  # once only
        assert not motors([w.step(seq)])
    assert seq.phase is Phase.IDLE


def test_no_start_while_not_ready_and_readiness_must_last(seq):
    w = World()
    for k in range(200):
        w.ready = k % 40 != 39  # interrupted every 0.8 s: never 1 s in a row
        assert not motors([w.step(seq)])
    assert seq.phase is Phase.IDLE


def test_motor_start_timeout_stops_and_fails(seq):
    w = World()
    run_until(w, seq, Phase.MOTOR_START)
    w.spinning = 5  # one motor never starts
    outs = run_until(w, seq, Phase.FAILED)
    assert motors(outs) == [Motor.STOP]
    assert "timed out" in seq.failure


def test_a_motor_stopping_in_the_air_is_reported_and_never_cuts_the_others(seq):
    w = World()
    run_until(w, seq, Phase.MOTOR_START)
    w.spinning = 6
    run_until(w, seq, Phase.HOVER)
    w.spinning = 5
    out = w.step(seq)
    assert out.motor is Motor.NONE and seq.phase is Phase.HOVER
    assert seq.motor_fault == "only 5 motors spinning"
    assert [sev for sev, _ in out.events] == [2]  # one error event, once
    assert not w.step(seq).events and seq.phase is Phase.HOVER


def test_a_motor_emergency_on_the_ground_cuts_the_motors(seq):
    w = World()
    run_until(w, seq, Phase.MOTOR_START)
    w.spinning = 6
    w.emergency = True
    out = w.step(seq)
    assert out.motor is Motor.EMERGENCY_STOP and seq.phase is Phase.FAILED


def test_stale_motor_telemetry_in_the_air_is_not_a_motor_failure(seq):
    w = World()
    run_until(w, seq, Phase.MOTOR_START)
    w.spinning = 6
    run_until(w, seq, Phase.HOVER)
    w.spinning = 0  # what a stale stream reports
    inputs = w.inputs()
    inputs.motors_fresh = False
    out = seq.step(inputs)
    assert out.motor is Motor.NONE and seq.phase is Phase.HOVER


def test_commands_without_the_automatic_sequence(model, cfg, seq):
    seq.p = params(auto_takeoff=False)
    w = World()
    for _ in range(100):
        w.step(seq)
    assert seq.phase is Phase.IDLE
    seq.command(Command.TAKEOFF)
    assert w.step(seq).motor is Motor.START
    w.spinning = 6
    run_until(w, seq, Phase.TAKEOFF)
    seq.command(Command.LAND)  # during the climb: after it
    seq.command(Command.TAKEOFF)  # refused in the air
    out = w.step(seq)
    assert any("takeoff refused" in text for _, text in out.events)
    assert seq.phase is Phase.TAKEOFF
    run_until(w, seq, Phase.LANDING)  # no hover time: the pending landing
    seq.command(Command.EMERGENCY_STOP)
    assert w.step(seq).motor is Motor.EMERGENCY_STOP and seq.phase is Phase.FAILED


def test_a_mission_trajectory_is_flown_from_the_hover_only_if_it_starts_there(model, cfg, seq):
    seq.p = params(hover_time_s=1e6)
    w = World()
    with pytest.raises(TrajectoryError, match="hover"):
        seq.fly(None, None)  # type: ignore[arg-type]
    run_until(w, seq, Phase.MOTOR_START)
    w.spinning = 6
    run_until(w, seq, Phase.HOVER)
    hold = w.inputs().last_ref
    lim = gen.MotionLimits.from_config(cfg.reference)
    here = gen.Waypoint(hold.p_W_R, hold.q_W_R, hold.q_arm)
    there = replace(here, p_W_R=here.p_W_R + np.array([0.3, 0.0, 0.0]))
    far = gen.goto(model, there, here, lim, 100)
    with pytest.raises(TrajectoryError, match=r"starts 0\.300 m"):
        seq.fly(far, hold)
    seq.fly(gen.goto(model, here, there, lim, 100), hold)
    w.step(seq)
    assert seq.phase is Phase.MANEUVER
    run_until(w, seq, Phase.HOVER)
    assert w.inputs().last_ref.p_W_R == pytest.approx(there.p_W_R)


def test_a_refused_trajectory_aborts_the_start_or_keeps_the_hover(seq):
    w = World()
    run_until(w, seq, Phase.MOTOR_START)
    out = seq.refused(w.t, "input margin")
    assert out.motor is Motor.STOP and seq.phase is Phase.FAILED


def test_the_elastic_tip_sags_under_gravity_and_the_calibration_reproduces_a_measurement(model):
    level = np.eye(3)
    # stretched forward: the nominal joints bend down, the tip drops ~8 cm (k = [24, 7.7])
    sag = gravity_tip_deflection_R(model, level, np.array([1.5708, 0.0]))
    assert sag[2] == pytest.approx(-0.082, abs=0.003) and abs(sag[1]) < 1e-12
    # hanging straight down: no bending moment, no sag
    assert np.abs(gravity_tip_deflection_R(model, level, np.zeros(2))).max() < 1e-4
    # upside down the sag reverses
    flipped = rot_from_rpy(np.array([np.pi, 0.0, 0.0]))
    up = gravity_tip_deflection_R(model, flipped, np.array([1.5708, 0.0]))
    assert up[2] == pytest.approx(-sag[2], rel=0.05)
    tip = TipModel(model)
    R = rot_from_rpy(np.array([0.01, -0.02, YAW]))
    tip.calibrate(R, Q_ARM, OFFSET)
    assert R @ tip.offset_R(R, Q_ARM) == pytest.approx(OFFSET)
    p_W_R = tip.vehicle_for_tip(np.array([1.6, 0.0, 1.2]), R, Q_ARM)
    hold = gen.hover(model, gen.Waypoint(p_W_R, rot_to_quat(R), Q_ARM), 0.0, 100)
    assert tip.apply(hold).p_W_E[0] == pytest.approx([1.6, 0.0, 1.2])


def test_a_landing_with_a_drifting_velocity_estimate_stops_the_motors_after_the_timeout(seq):
    """Without MoCap the estimated vertical velocity drifts: the vehicle sits on its pressed
    legs but never looks still; the motors stop ``landed_timeout_s`` after the descent ended."""
    w = World()
    run_until(w, seq, Phase.MOTOR_START)
    w.spinning = 6
    run_until(w, seq, Phase.HOVER)
    seq.command(Command.LAND)
    run_until(w, seq, Phase.LANDING)
    t_end = w.t + w.traj.duration_s
    drift = np.array([0.0, 0.0, -0.04])  # 4 cm/s of estimated sink, above landed_speed_m_s
    stop_t = None
    while stop_t is None:
        inp = w.inputs()
        inp.v_W_R = drift
        out = seq.step(inp)
        w.t += PERIOD
        if out.motor is Motor.STOP:
            stop_t = w.t
        assert w.t < t_end + 10.0
    assert seq.phase is Phase.MOTOR_STOP
    assert stop_t - t_end == pytest.approx(3.0, abs=3 * PERIOD)
