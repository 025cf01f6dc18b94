"""The NOMINAL robot as a plant for the control-aware check: elastic arm, spring contact.

Not the SITL plant (firmware_sim, MuJoCo, the "true" robot): this is the planner's own model,
built from the same nominal robot file the controller uses, with what the rigid model leaves
out and the check must see:

- **vehicle**: the whole robot as one rigid body at the arm's current (deflected)
  configuration, about O_R with its CoM offset ``c(q)`` (the couplings the controller
  neglects), the contact force at the probe tip, propellers following their command through
  the first-order lag of the robot file, inside ``[w_min, w_max]``;
- **arm**: the two links on elastic joints (the robot file's nominal stiffness ``k``, a
  damping ratio of :data:`ELASTIC_DAMPING_RATIO`) between the servo side ``J_AM q_motor``
  and the link side; link dynamics of the planar 2-link chain
  (:class:`flightstack.model.elastic.PlanarLinks`, whose mass matrix and gravity torques the
  step inlines), driven by gravity and the base's acceleration, the tip force; ideal
  velocity-controlled servos within their speed and acceleration limits;
- **holder and contact**: the probe slides in the holder against a preloaded spring (robot
  file: preload, stiffness, stroke, then an end stop); below the preload it does not move, so
  the tip meets the pipe with a stiff contact (:data:`CONTACT_STIFFNESS_N_PER_M`, lightly
  damped); Coulomb friction (regularised below :data:`FRICTION_V_EPS_M_S`) against sliding.

The step is scalar Python on floats: at this size numpy's per-call overhead costs more than
the arithmetic. Semi-implicit Euler; the attitude by the exact exponential of ``omega dt``.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.arm_terms import arm_terms
from ..model.dynamics import spatial_inertia
from ..model.elastic import planar_links
from ..model.planar import arm_plane
from ..model.robot_model import GRAVITY_M_S2, RobotModel
from .pipe import Pipe

# [est] the tensegrity bars, printed nodes and the belt (the SITL plant's hardware estimate is
# the same order: lightly damped, so an unstable feedback would show)
ELASTIC_DAMPING_RATIO = 0.04
CONTACT_STIFFNESS_N_PER_M = 600.0  # [est] probe + holder below the preload (stiff, softened
#                                     so that 500 Hz semi-implicit Euler resolves it)
CONTACT_DAMPING_N_S_PER_M = 4.0  # [est]
FRICTION_V_EPS_M_S = 0.002  # Coulomb friction regularised below 2 mm/s
Q_TOL_RAD = 2e-3  # the rigid-body terms are recomputed when the links moved this much


class NominalPlant:
    """State of the nominal robot; :meth:`step` advances it by ``dt``."""

    def __init__(self, model: RobotModel, pipe: Pipe, friction: float, p_W_R, R_W_R, q_arm):
        self.m = model
        ap = arm_plane(model)
        self._xB = [float(x) for x in ap.x_B]
        self._yB = [float(x) for x in ap.y_B]
        self._b = [float(x) for x in ap.base_R]
        self._off = (float(ap.off_rad[0]), float(ap.off_rad[1]))
        # the elastic links (link 1 rod; body 2 = link 2 rod + tool rod, about joint 2)
        links = planar_links(model, ELASTIC_DAMPING_RATIO)
        self.a1, self.a2, self.lt = links.a1, links.a2, links.tool
        self.m1, self.lc1, self.I1 = links.m1, links.lc1, links.I1
        self.M2, self.lc2, self.I2 = links.M2, links.lc2, links.I2
        self.k, self.d = list(links.k), list(links.d)
        self.J_AM = [[float(x) for x in row] for row in model.J_AM]
        self.mass = float(model.total_mass_kg)
        self._A = np.array(model.A)
        self._dt, self._alpha = None, 0.0
        self.w_min, self.w_max = float(model.w_min_hz), float(model.w_max_hz)
        self.tau_m = float(model.motor_time_constant_s)
        self.v_mot_max = [float(x) for x in model.v_motor_max_rad_s]
        self.a_mot_max = [float(x) for x in model.a_motor_max_rad_s2]
        # holder and pipe
        self.preload, self.k_s = model.spring_preload_n, model.spring_stiffness_n_per_m
        self.stroke = model.spring_stroke_m
        self.mu = float(friction)
        self.pipe_c = [float(x) for x in pipe.center_W_m]
        self.pipe_R = [[float(x) for x in row] for row in pipe.R_W_P]  # columns: x_P y_P z_P
        self.pipe_r, self.pipe_h = pipe.radius_m, 0.5 * pipe.length_m
        # state
        self.p = [float(x) for x in p_W_R]
        self.v = [0.0, 0.0, 0.0]
        self.R = [float(x) for x in np.asarray(R_W_R, dtype=float).ravel()]
        self.w = [0.0, 0.0, 0.0]
        q = [float(x) for x in q_arm]
        J_inv = [[float(x) for x in row] for row in model.J_AM_inv]
        self.q_mot = [
            J_inv[0][0] * q[0] + J_inv[0][1] * q[1],
            J_inv[1][0] * q[0] + J_inv[1][1] * q[1],
        ]
        self.v_mot = [0.0, 0.0]
        self.ql = list(q)
        self.dql = [0.0, 0.0]
        self.a_R = [0.0, 0.0, 0.0]  # R^T a_O of the last step
        self._rigid_q = None
        self._rigid(force=True)
        self._constants()
        self.props = [0.0] * 6
        self.force_n = 0.0
        self.gap_m = 0.0
        self.tip_W = [0.0, 0.0, 0.0]
        self.tip_v_W = [0.0, 0.0, 0.0]
        self.n_out = [0.0, 0.0, 1.0]

    # -- rigid-body terms of the current link configuration (cached) ---------------------
    def _rigid(self, force: bool = False) -> None:
        q = self.ql
        if (
            not force
            and abs(q[0] - self._rigid_q[0]) < Q_TOL_RAD
            and abs(q[1] - self._rigid_q[1]) < Q_TOL_RAD
        ):
            return
        t = arm_terms(self.m, np.array(q))
        c = t.com_R_m
        self._Minv = np.linalg.inv(spatial_inertia(self.mass, c, t.M22_R))
        self._c = [float(x) for x in c]
        self._I = [[float(x) for x in row] for row in t.M22_R]
        self._rigid_q = (q[0], q[1])

    def set_hover(self, w_hz: np.ndarray) -> None:
        self.props = [float(x) for x in w_hz]

    def q_motor_joint(self) -> list[float]:
        """Servo-side joint angles (what the encoders measure), ``J_AM q_motor``."""
        J, qm = self.J_AM, self.q_mot
        return [J[0][0] * qm[0] + J[0][1] * qm[1], J[1][0] * qm[0] + J[1][1] * qm[1]]

    # -- one integration step ----------------------------------------------------------------
    def _constants(self) -> None:
        """Products of constants the step uses, each formed exactly as the step's
        left-to-right expressions would form it (the results are bit for bit the same)."""
        a1, lc1, M2, lc2, I2 = self.a1, self.lc1, self.M2, self.lc2, self.I2
        m1 = self.m1
        self._k_geo = (a1, self.a2 + self.lt, -a1)
        self._k_arm = (
            m1 * lc1,
            M2 * lc2,
            self.I1 + m1 * lc1 * lc1 + I2,  # M11 = this + M2 (a1^2 + lc2^2 + 2 a1 lc2 cq2)
            a1 * a1 + lc2 * lc2,
            2 * a1 * lc2,
            lc2 * lc2,  # M12 = I2 + M2 (lc2^2 + a1 lc2 cq2)
            a1 * lc2,
            I2 + M2 * lc2 * lc2,  # M22
            M2 * a1 * lc2,  # h / sq2
        )

    def step(self, dt: float, w_cmd, v_mot_cmd: list[float]) -> None:
        """Advance by ``dt`` with propeller commands ``w_cmd`` (rev/s) and servo velocity
        commands ``v_mot_cmd`` (rad/s) held (scalar code: see the module)."""
        ql, dql = self.ql, self.dql
        q1, q2 = ql
        rq = self._rigid_q
        if not (abs(q1 - rq[0]) < Q_TOL_RAD and abs(q2 - rq[1]) < Q_TOL_RAD):
            self._rigid(force=True)
        if dt != self._dt:
            self._dt, self._alpha = dt, 1.0 - math.exp(-dt / self.tau_m)
        # propellers: first-order lag towards the command clipped to [w_min, w_max]
        alpha, w_lo, w_hi = self._alpha, self.w_min, self.w_max
        props = [
            p + (min(max(c, w_lo), w_hi) - p) * alpha
            for p, c in zip(self.props, w_cmd, strict=True)
        ]
        self.props = props
        fx, fy, fz, tx, ty, tz = self._A.dot(np.array([p * p for p in props])).tolist()
        R0, R1, R2, R3, R4, R5, R6, R7, R8 = self.R
        p, v, w = self.p, self.v, self.w
        wx, wy, wz = w
        # arm geometry in the plane of the arm, relative to its base
        dq1, dq2 = dql
        off0, off1 = self._off
        ph1 = q1 + off0
        ph2 = ph1 + q2 + off1
        c1, s1, c2, s2 = math.cos(ph1), math.sin(ph1), math.cos(ph2), math.sin(ph2)
        a1, L2, na1 = self._k_geo
        eX, eY = a1 * c1, a1 * s1
        tX, tY = eX + L2 * c2, eY + L2 * s2
        d2 = dq1 + dq2
        vtX = na1 * s1 * dq1 - L2 * s2 * d2
        vtY = a1 * c1 * dq1 + L2 * c2 * d2
        xB0, xB1, xB2 = self._xB
        yB0, yB1, yB2 = self._yB
        b0, b1, b2 = self._b
        rx, ry, rz = b0 + xB0 * tX + yB0 * tY, b1 + xB1 * tX + yB1 * tY, b2 + xB2 * tX + yB2 * tY
        # tip velocity relative to R: w x tip + the arm's own motion
        ux = wy * rz - wz * ry + xB0 * vtX + yB0 * vtY
        uy = wz * rx - wx * rz + xB1 * vtX + yB1 * vtY
        uz = wx * ry - wy * rx + xB2 * vtX + yB2 * vtY
        tip = [
            p[0] + R0 * rx + R1 * ry + R2 * rz,
            p[1] + R3 * rx + R4 * ry + R5 * rz,
            p[2] + R6 * rx + R7 * ry + R8 * rz,
        ]
        vtip = [
            v[0] + R0 * ux + R1 * uy + R2 * uz,
            v[1] + R3 * ux + R4 * uy + R5 * uz,
            v[2] + R6 * ux + R7 * uy + R8 * uz,
        ]
        Fw0, Fw1, Fw2 = self._contact(tip, vtip)
        Fx = R0 * Fw0 + R3 * Fw1 + R6 * Fw2  # R^T f
        Fy = R1 * Fw0 + R4 * Fw1 + R7 * Fw2
        Fz = R2 * Fw0 + R5 * Fw1 + R8 * Fw2
        g = -GRAVITY_M_S2
        gx, gy, gz = R6 * g, R7 * g, R8 * g  # R^T (0, 0, -g)
        m = self.mass
        cx, cy, cz = self._c
        (I00, I01, I02), (I10, I11, I12), (I20, I21, I22) = self._I
        # w x (w x c), w x I w
        kx, ky, kz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
        wwcx, wwcy, wwcz = wy * kz - wz * ky, wz * kx - wx * kz, wx * ky - wy * kx
        Iwx = I00 * wx + I01 * wy + I02 * wz
        Iwy = I10 * wx + I11 * wy + I12 * wz
        Iwz = I20 * wx + I21 * wy + I22 * wz
        mgx, mgy, mgz = m * gx, m * gy, m * gz
        rhs = (
            fx + mgx + Fx - m * wwcx,
            fy + mgy + Fy - m * wwcy,
            fz + mgz + Fz - m * wwcz,
            tx + cy * mgz - cz * mgy + ry * Fz - rz * Fy - (wy * Iwz - wz * Iwy),
            ty + cz * mgx - cx * mgz + rz * Fx - rx * Fz - (wz * Iwx - wx * Iwz),
            tz + cx * mgy - cy * mgx + rx * Fy - ry * Fx - (wx * Iwy - wy * Iwx),
        )
        aRx, aRy, aRz, dwx, dwy, dwz = self._Minv.dot(rhs).tolist()
        self.a_R = [aRx, aRy, aRz]
        # arm: apparent gravity in R (gravity minus the base's acceleration), the tip force
        hx, hy, hz = gx - aRx, gy - aRy, gz - aRz
        gX = hx * xB0 + hy * xB1 + hz * xB2
        gY = hx * yB0 + hy * yB1 + hz * yB2
        FX = Fx * xB0 + Fy * xB1 + Fz * xB2
        FY = Fx * yB0 + Fy * yB1 + Fz * yB2
        M2, lc2 = self.M2, self.lc2
        m1lc1, M2lc2, C11, A11, B11, L22, A12, M22, H = self._k_arm
        c2X, c2Y = eX + lc2 * c2, eY + lc2 * s2
        tau_g1 = m1lc1 * (c1 * gY - s1 * gX) + M2 * (c2X * gY - c2Y * gX)
        tau_g2 = M2lc2 * (c2 * gY - s2 * gX)
        tau_f1 = tX * FY - tY * FX
        tau_f2 = (tX - eX) * FY - (tY - eY) * FX
        (J00, J01), (J10, J11) = self.J_AM
        q_mot, v_mot = self.q_mot, self.v_mot
        qm0, qm1 = q_mot
        vm0, vm1 = v_mot
        k1, k2 = self.k
        d1, d2_ = self.d
        tau_e1 = k1 * (J00 * qm0 + J01 * qm1 - q1) + d1 * (J00 * vm0 + J01 * vm1 - dq1)
        tau_e2 = k2 * (J10 * qm0 + J11 * qm1 - q2) + d2_ * (J10 * vm0 + J11 * vm1 - dq2)
        q2o = q2 + off1
        cq2, sq2 = math.cos(q2o), math.sin(q2o)
        I2 = self.I2
        M11 = C11 + M2 * (A11 + B11 * cq2)
        M12 = I2 + M2 * (L22 + A12 * cq2)
        h = H * sq2
        e1 = tau_e1 + tau_g1 + tau_f1 + h * dq2 * (2 * dq1 + dq2)
        e2 = tau_e2 + tau_g2 + tau_f2 - h * dq1 * dq1
        det = M11 * M22 - M12 * M12
        dd1 = (M22 * e1 - M12 * e2) / det
        dd2 = (M11 * e2 - M12 * e1) / det
        # integrate: velocities first (semi-implicit), then positions
        v0 = v[0] + (R0 * aRx + R1 * aRy + R2 * aRz) * dt
        v1 = v[1] + (R3 * aRx + R4 * aRy + R5 * aRz) * dt
        v2 = v[2] + (R6 * aRx + R7 * aRy + R8 * aRz) * dt
        v[0], v[1], v[2] = v0, v1, v2
        p[0] += v0 * dt
        p[1] += v1 * dt
        p[2] += v2 * dt
        w[0], w[1], w[2] = wx + dwx * dt, wy + dwy * dt, wz + dwz * dt
        dq1 += dd1 * dt
        dq2 += dd2 * dt
        dql[0], dql[1] = dq1, dq2
        ql[0], ql[1] = q1 + dq1 * dt, q2 + dq2 * dt
        self.R = _rotate(self.R, w, dt)
        # servos: ideal velocity loop within speed and acceleration limits
        vmax0, vmax1 = self.v_mot_max
        amax0, amax1 = self.a_mot_max
        c0, c1_ = v_mot_cmd[0], v_mot_cmd[1]
        goal = min(max(c0, -vmax0), vmax0)
        dv = amax0 * dt
        vm0 += min(max(goal - vm0, -dv), dv)
        goal = min(max(c1_, -vmax1), vmax1)
        dv = amax1 * dt
        vm1 += min(max(goal - vm1, -dv), dv)
        v_mot[0], v_mot[1] = vm0, vm1
        q_mot[0], q_mot[1] = qm0 + vm0 * dt, qm1 + vm1 * dt
        self.tip_W, self.tip_v_W = tip, vtip

    def _contact(self, tip: list[float], vtip: list[float]) -> list[float]:
        """Force of the pipe on the tip (W); sets ``force_n``, ``gap_m`` and ``n_out``."""
        (P00, P01, P02), (P10, P11, P12), (P20, P21, P22) = self.pipe_R
        c = self.pipe_c
        d0, d1, d2 = tip[0] - c[0], tip[1] - c[1], tip[2] - c[2]
        x = P00 * d0 + P10 * d1 + P20 * d2
        y = P01 * d0 + P11 * d1 + P21 * d2
        z = P02 * d0 + P12 * d1 + P22 * d2
        rho = math.hypot(y, z)
        self.force_n = 0.0
        if rho < 1e-9 or abs(x) > self.pipe_h:  # past the pipe's end: no surface to touch
            self.gap_m = math.inf
            return [0.0, 0.0, 0.0]
        uy, uz = y / rho, z / rho
        n0, n1, n2 = P01 * uy + P02 * uz, P11 * uy + P12 * uz, P21 * uy + P22 * uz
        self.n_out = [n0, n1, n2]
        pen = self.pipe_r - rho  # > 0: the holder's tip point is inside the surface
        self.gap_m = max(-pen, 0.0)
        if pen <= 0.0:
            return [0.0, 0.0, 0.0]
        k_c = CONTACT_STIFFNESS_N_PER_M
        d0 = self.preload / k_c
        if pen <= d0:
            f = k_c * pen
        elif pen <= d0 + self.stroke:
            f = self.preload + self.k_s * (pen - d0)
        else:
            f = self.preload + self.k_s * self.stroke + k_c * (pen - d0 - self.stroke)
        vx, vy, vz = vtip
        vn = vx * n0 + vy * n1 + vz * n2
        f = max(0.0, f - CONTACT_DAMPING_N_S_PER_M * vn)
        t0, t1, t2 = vx - vn * n0, vy - vn * n1, vz - vn * n2
        sp = math.sqrt(t0**2 + t1**2 + t2**2 + FRICTION_V_EPS_M_S**2)
        k = -self.mu * f / sp
        self.force_n = f
        return [f * n0 + k * t0, f * n1 + k * t1, f * n2 + k * t2]

    # -- measurements (a perfect estimator: the check is about the plan and the laws) -------
    def probe_axis_W(self) -> list[float]:
        ph2 = self.ql[0] + self.ql[1] + self._off[0] + self._off[1]
        c2, s2 = math.cos(ph2), math.sin(ph2)
        d = [self._xB[i] * c2 + self._yB[i] * s2 for i in range(3)]
        R = self.R
        return [R[3 * i] * d[0] + R[3 * i + 1] * d[1] + R[3 * i + 2] * d[2] for i in range(3)]


def _rotate(R: list[float], w: list[float], dt: float) -> list[float]:
    """``R exp(hat(w) dt)`` on row-major 3x3 lists (Rodrigues)."""
    x, y, z = w[0] * dt, w[1] * dt, w[2] * dt
    th2 = x * x + y * y + z * z
    if th2 < 1e-16:
        a, b = 1.0, 0.5
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    E = [
        1.0 - b * (y * y + z * z), -a * z + b * x * y, a * y + b * x * z,
        a * z + b * x * y, 1.0 - b * (x * x + z * z), -a * x + b * y * z,
        -a * y + b * x * z, a * x + b * y * z, 1.0 - b * (x * x + y * y),
    ]  # fmt: skip
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    e0, e1, e2, e3, e4, e5, e6, e7, e8 = E
    return [
        r0 * e0 + r1 * e3 + r2 * e6, r0 * e1 + r1 * e4 + r2 * e7, r0 * e2 + r1 * e5 + r2 * e8,
        r3 * e0 + r4 * e3 + r5 * e6, r3 * e1 + r4 * e4 + r5 * e7, r3 * e2 + r4 * e5 + r5 * e8,
        r6 * e0 + r7 * e3 + r8 * e6, r6 * e1 + r7 * e4 + r8 * e7, r6 * e2 + r7 * e5 + r8 * e8,
    ]  # fmt: skip
