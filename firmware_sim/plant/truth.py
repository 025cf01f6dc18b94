"""Ground truth for metrics and tests: what the real robot would not tell the stack.

Computed on demand from a scratch copy of the simulation state (its integration state, then one
``mj_forward`` there), so that looking at the truth never perturbs the run.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .geometry import quat_from_rot

_STATE = int(mujoco.mjtState.mjSTATE_INTEGRATION)
_XBODY = mujoco.mjtObj.mjOBJ_XBODY


@dataclass(frozen=True)
class Truth:
    t_s: float
    p_W_R: np.ndarray  # vehicle frame R (nominal airframe CoM) in W
    q_W_R: np.ndarray  # [w, x, y, z]
    v_W_R: np.ndarray  # velocity of R's origin, in W
    omega_R: np.ndarray  # angular velocity in R
    p_W_com: np.ndarray  # CoM of the whole robot
    q_arm_rad: np.ndarray  # (2,) true link angles (DH)
    q_motor_rad: np.ndarray  # (2,) servo shaft angles (what the encoders read)
    deflection_rad: np.ndarray  # (2,) q_arm - J_AM q_motor: Table II's joint deviations
    element_deflection_rad: np.ndarray  # (2,) J_AM^-1 q_arm - q_motor: structure 1, belt
    p_W_E: np.ndarray  # frame E on the holder: the probe tip with the spring at preload
    q_W_E: np.ndarray
    p_W_tip: np.ndarray  # the true probe tip (the spring's compression applied)
    spring_compression_m: float
    spring_force_n: float  # preload + k * compression (the end stops add their own force)
    contact_force_n: float  # normal force of the pipe on the probe tip
    friction_force_n: float  # tangential force there
    gap_m: float  # signed tip-to-pipe distance (< 0: contact penetration)
    tilt_rad: float  # probe axis against the pipe's inward normal
    weld_distance_m: float  # surface point to the weld plane
    pipe_axial_m: float  # surface point along the pipe axis (from its centre)
    pipe_angle_rad: float  # surface point around the axis (0 on top)
    clearance_m: float  # smallest propeller-disc to pipe-surface distance
    w_hz: np.ndarray  # (6,) true signed propeller speeds
    wind_W_m_s: np.ndarray
    feet_on_ground: int  # feet touching the ground


def compute_truth(plant, scratch: mujoco.MjData) -> Truth:
    m, ids = plant.model, plant.ids
    # The integration state is everything mj_forward reads: copying it (not the whole
    # data, a large memcpy) gives the same results bit for bit.
    mujoco.mj_copyState(m, plant.data, scratch, _STATE)
    mujoco.mj_forward(m, scratch)
    d = scratch
    qpos = d.qpos
    q_arm = qpos[ids.q_arm_qpos]  # (index lists: copies)
    q_motor = qpos[ids.q_motor_qpos]
    s = float(qpos[ids.spring_qpos])
    normal = friction = 0.0
    feet = 0
    ncon = d.ncon
    if ncon:
        force = np.zeros(6)
        for i, pair in enumerate(d.contact.geom[:ncon].tolist()):
            g = set(pair)
            if g == ids.tip_pipe:
                mujoco.mj_contactForce(m, d, i, force)
                normal += force[0]
                friction += float(np.hypot(force[1], force[2]))
            elif ids.ground in g and g & ids.feet:
                feet += 1
    tip = ids.tip_geom
    tip_mat = d.geom_xmat[tip].tolist()
    pipe = plant.pipe
    gap, tilt, weld_d, axial, angle = pipe.probe_coordinates(
        d.geom_xpos[tip].tolist(), (tip_mat[2], tip_mat[5], tip_mat[8]), plant.tip_radius_m
    )
    site_xpos = d.site_xpos
    clearance = pipe.min_distance(site_xpos[ids.rotors].tolist())
    clearance -= plant.prop_radius_m
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, _XBODY, ids.othex, vel, 1)
    R_W_R = d.xmat[ids.othex].reshape(3, 3)
    return Truth(
        t_s=plant.t_s,
        p_W_R=d.xpos[ids.othex].copy(),
        q_W_R=d.xquat[ids.othex].copy(),
        v_W_R=R_W_R @ vel[3:],
        omega_R=vel[:3].copy(),
        p_W_com=d.subtree_com[ids.othex].copy(),
        q_arm_rad=q_arm,
        q_motor_rad=q_motor,
        deflection_rad=q_arm - plant.J_AM @ q_motor,
        element_deflection_rad=plant.J_AM_inv @ q_arm - q_motor,
        p_W_E=site_xpos[ids.ee_site].copy(),
        q_W_E=quat_from_rot(d.site_xmat[ids.ee_site].reshape(3, 3)),
        p_W_tip=site_xpos[ids.tip_site].copy(),
        spring_compression_m=s,
        spring_force_n=plant.spring_preload_n + plant.spring_k_n_per_m * s,
        contact_force_n=normal,
        friction_force_n=friction,
        gap_m=gap,
        tilt_rad=tilt,
        weld_distance_m=weld_d,
        pipe_axial_m=axial,
        pipe_angle_rad=angle,
        clearance_m=clearance,
        w_hz=plant.motors.w_hz.copy(),
        wind_W_m_s=plant.wind.v_W_m_s.copy(),
        feet_on_ground=feet,
    )
