"""The arm's forward kinematics and Jacobian in plain Python floats, for the 1 kHz paths.

:func:`.arm.arm_transforms` and :func:`.arm.arm_jacobian_R` build 4x4 numpy matrices; on one
configuration numpy's dispatch costs ~10x the arithmetic. :class:`ArmFloats` does the same
products on float tuples (``tests/estimation/test_equivalence.py`` checks it against
:mod:`.arm`).
"""

from __future__ import annotations

import math

from . import arm
from .quat_floats import compose, cross, rot_rows_to_quat
from .robot_model import RobotModel


class ArmFloats:
    """:func:`~flightstack.model.arm.arm_transforms` and :func:`~flightstack.model.arm.
    arm_jacobian_R` of the model's arm, in plain floats (the same products, ~10x cheaper
    than 4x4 numpy matrices at this size)."""

    def __init__(self, model: RobotModel):
        T = model.T_R_B
        self.R_R_B = tuple(tuple(r) for r in T[:3, :3].tolist())
        self.p_R_B = tuple(T[:3, 3].tolist())
        self.dh = [tuple(row) for row in model.dh.tolist()]  # a, alpha, d, theta offset
        self.J_AM = tuple(tuple(r) for r in model.J_AM.tolist())
        self.tool_m = float(model.tool_length_m)
        self.R_J2_E = tuple(tuple(r) for r in arm.R_J2_E.tolist())

    def joints(self, v_motor: list[float]) -> tuple[float, float]:
        """``J_AM @ v_motor`` (also for positions, both zero stretched down)."""
        (a, b), (c, d) = self.J_AM
        m0, m1 = v_motor
        return (a * m0 + b * m1, c * m0 + d * m1)

    def tip(self, q_arm, v_arm):
        """``(p_R_E, q_R_E, twist)``: the tip in R and its velocity relative to R
        ``[v_E; omega_E] = J_A v_arm`` (in R), as tuples."""
        R, p = self.R_R_B, self.p_R_B
        z0, o0 = (R[0][2], R[1][2], R[2][2]), p
        for i in range(2):
            a, alpha, d, off = self.dh[i]
            th = q_arm[i] + off
            ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(alpha), math.sin(alpha)
            R, p = compose(
                R,
                p,
                ((ct, -st * ca, st * sa), (st, ct * ca, -ct * sa), (0.0, sa, ca)),
                (a * ct, a * st, d),
            )
            if i == 0:
                z1, o1 = (R[0][2], R[1][2], R[2][2]), p
        R, p = compose(R, p, self.R_J2_E, (self.tool_m, 0.0, 0.0))
        # geometric Jacobian: joint i turns about z of the frame before it
        w0, w1 = v_arm
        ex, ey, ez = p
        u0, u1 = (
            cross(z0, (ex - o0[0], ey - o0[1], ez - o0[2])),
            cross(z1, (ex - o1[0], ey - o1[1], ez - o1[2])),
        )
        twist = (
            u0[0] * w0 + u1[0] * w1,
            u0[1] * w0 + u1[1] * w1,
            u0[2] * w0 + u1[2] * w1,
            z0[0] * w0 + z1[0] * w1,
            z0[1] * w0 + z1[1] * w1,
            z0[2] * w0 + z1[2] * w1,
        )
        return p, rot_rows_to_quat(R), twist
