"""A pure-numpy plant of the NOMINAL model, for the control tests (not the SITL plant).

The whole robot as one rigid body at each instant (the arm's own motion is slow: its rate
terms are neglected), about the body origin O_R with the CoM offset ``c(q)`` that the arm
moves, so the dynamics contain the ``m c x a`` couplings the controller neglects::

    m (a_O + R (domega x c + omega x (omega x c))) = R f_R - m g z_W
    I_O domega + omega x I_O omega + m c x (R^T a_O) = tau_R + m c x (R^T (-g z_W))

Propellers follow their command with the model's first-order time constant inside
``[w_min, w_max]``; the servos track their velocity command exactly (ideal velocity loop);
the arm is rigid. Integration: semi-implicit Euler at the step given, attitude by the
exponential map.
"""

from __future__ import annotations

import numpy as np

from flightstack.core.executive import Task, TaskTiming
from flightstack.core.msgs import ArmCmd, ArmState, EePose, MotorCmd, State
from flightstack.model.allocation import hover_speeds
from flightstack.model.arm_terms import arm_terms
from flightstack.model.quat_floats import cross3
from flightstack.model.robot_model import GRAVITY_M_S2, RobotModel
from flightstack.model.so3 import exp_so3, hat

_Z = np.array([0.0, 0.0, 1.0])


class NominalPlant:
    def __init__(self, model: RobotModel, p_W_R, R_W_R=None, q_arm=(0.0, 0.0)):
        self.model = model
        self.p = np.array(p_W_R, dtype=float)
        self.v = np.zeros(3)
        self.R = np.eye(3) if R_W_R is None else np.array(R_W_R, dtype=float)
        self.omega = np.zeros(3)
        self.q_motor = model.J_AM_inv @ np.array(q_arm, dtype=float)
        self.v_motor = np.zeros(2)
        self.w_hz = hover_speeds(model, self.R, self.q_arm)  # start balanced in the air
        self.a = np.zeros(3)
        self.tau_s = model.motor_time_constant_s  # propeller speed loop, first order
        self._terms = arm_terms(model, self.q_arm)

    def terms(self):
        """The arm terms at the current joints (recomputed only when they moved)."""
        if np.any(self._terms.q_arm != self.q_arm):
            self._terms = arm_terms(self.model, self.q_arm)
        return self._terms

    @property
    def q_arm(self) -> np.ndarray:
        return self.model.J_AM @ self.q_motor

    def ee(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p_W_E, R_W_E, v_W_E)`` of the rigid arm."""
        t = self.terms()
        p = self.p + self.R @ t.p_R_E
        dq = self.model.J_AM @ self.v_motor
        v = self.v + self.R @ (cross3(self.omega, t.p_R_E) + t.J_A_R[:3] @ dq)
        return p, self.R @ t.R_R_E, v

    def step(self, dt_s: float, w_cmd_hz: np.ndarray, v_motor_cmd: np.ndarray) -> None:
        m = self.model
        w_goal = np.clip(np.abs(w_cmd_hz), m.w_min_hz, m.w_max_hz)
        self.w_hz += (w_goal - self.w_hz) * min(1.0, dt_s / self.tau_s)
        wrench = m.A @ (self.w_hz * self.w_hz)
        self.v_motor = np.clip(v_motor_cmd, -m.v_motor_max_rad_s, m.v_motor_max_rad_s)
        self.q_motor = self.q_motor + self.v_motor * dt_s
        t = self.terms()
        mass, c, I_O, R, w = m.total_mass_kg, t.com_R_m, t.M22_R, self.R, self.omega
        g_W = -GRAVITY_M_S2 * _Z
        C = hat(c)
        M = np.zeros((6, 6))
        M[:3, :3] = mass * np.eye(3)
        M[:3, 3:] = -mass * R @ C
        M[3:, :3] = mass * C @ R.T
        M[3:, 3:] = I_O
        rhs = np.concatenate(
            (
                R @ wrench[:3] + mass * g_W - mass * R @ cross3(w, cross3(w, c)),
                wrench[3:] + mass * cross3(c, R.T @ g_W) - cross3(w, I_O @ w),
            )
        )
        acc = np.linalg.solve(M, rhs)
        self.a = acc[:3]
        self.v = self.v + acc[:3] * dt_s
        self.p = self.p + self.v * dt_s
        self.omega = self.omega + acc[3:] * dt_s
        self.R = self.R @ exp_so3(self.omega * dt_s)


class PlantTask(Task):
    """The plant in the executive: first in the tick, applies the last commands, publishes the
    exact state (a perfect estimator), the rigid end-effector and the arm at ``arm_hz``."""

    inputs = ("motors/cmd", "arm/cmd")
    outputs = ("state", "ee", "arm/state")

    def __init__(self, timing: TaskTiming, plant: NominalPlant, arm_hz: float = 200.0):
        super().__init__(timing, "plant")
        self.plant = plant
        self.dt_s = 1.0 / timing.rate_hz
        self.arm_every = round(timing.rate_hz / arm_hz)
        self.k = 0
        self.log: list[tuple] = []  # (t, p_W_R, R_W_R, p_W_E)

    def setup(self, bus):
        self.sub_motors = bus.latest("motors/cmd", MotorCmd)
        self.sub_arm = bus.latest("arm/cmd", ArmCmd)
        self.pub_state = bus.publisher("state", State)
        self.pub_ee = bus.publisher("ee", EePose)
        self.pub_arm = bus.publisher("arm/state", ArmState)

    def step(self, t_s):
        pl = self.plant
        if self.k > 0:
            mc, ac = self.sub_motors.get(), self.sub_arm.get()
            w_cmd = pl.w_hz if mc is None else mc.prop_speed_hz
            v_cmd = np.zeros(2) if ac is None or not ac.enable else ac.v_motor
            pl.step(self.dt_s, w_cmd, v_cmd)
        p_E, R_E, v_E = pl.ee()
        self.pub_state.publish(
            State(
                t_s,
                t_s,
                p_W_R=pl.p,
                v_W_R=pl.v,
                q_W_R=quat_of(pl.R),
                omega_R=pl.omega,
                a_W_R=pl.a,
                healthy=True,
            )
        )
        self.pub_ee.publish(
            EePose(t_s, t_s, p_W_E=p_E, q_W_E=quat_of(R_E), v_W_E=v_E, mocap_age_s=0.0)
        )
        if self.k % self.arm_every == 0:
            self.pub_arm.publish(
                ArmState(t_s, t_s, q_motor=pl.q_motor, v_motor=pl.v_motor, ok=True)
            )
        self.log.append((t_s, pl.p.copy(), pl.R.copy(), p_E))
        self.k += 1


def quat_of(R: np.ndarray) -> np.ndarray:
    """Quaternion ``[w, x, y, z]`` of a rotation near the identity's hemisphere (trace > -1),
    which holds for every attitude these tests fly; ``so3.rot_to_quat`` is general but slow."""
    w = 0.5 * np.sqrt(max(1.0 + R[0, 0] + R[1, 1] + R[2, 2], 1e-12))
    k = 0.25 / w
    return np.array([w, (R[2, 1] - R[1, 2]) * k, (R[0, 2] - R[2, 0]) * k, (R[1, 0] - R[0, 1]) * k])
