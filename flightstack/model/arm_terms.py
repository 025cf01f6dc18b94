"""The arm-configuration-dependent model terms the 500 Hz laws need, computed once per ``q_arm``.

``g2(q)``, ``M22(q)`` and the rigid end-effector offset depend on the arm only through
``q_arm``, which changes at the arm rate (100-200 Hz) or slower. :func:`arm_terms` computes all
of them from one pass over the arm's frames (the model's separate functions each rebuild the
chain, ~250 us together); :class:`ArmTermsCache` recomputes only when ``q_arm`` moved by more
than :data:`Q_TOL_RAD`, which changes these smooth terms by a relative ~1e-4 at most.

Formulas and conventions are those of :mod:`flightstack.model.dynamics` and
:mod:`flightstack.model.arm` (the tests check equality with them).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .arm import arm_transforms, arm_transforms_batch
from .quat_floats import cross3
from .robot_model import GRAVITY_M_S2, RobotModel

_EYE3 = np.eye(3)
Q_TOL_RAD = 1e-4  # 0.07 mm at the 0.67 m reach: far below any sensor's resolution


@dataclass(frozen=True, eq=False)
class ArmTerms:
    q_arm: np.ndarray  # (2,) the configuration these terms are for
    com_R_m: np.ndarray  # (3,) CoM of the whole robot in R
    mgc_R: np.ndarray  # (3,) m_tot g com_R: g2_R = mgc_R x (R_W_R^T z_W)
    M22_R: np.ndarray  # (3, 3) inertia of the whole robot about O_R, in R
    p_R_E: np.ndarray  # (3,) probe tip in R (rigid arm)
    R_R_E: np.ndarray  # (3, 3)
    J_A_R: np.ndarray  # (6, 2) [v_E; omega_E] relative to R, in R, per joint rate

    def __post_init__(self) -> None:
        # the same terms as Python floats, for the 500 Hz laws' float arithmetic
        f = object.__setattr__
        f(self, "q_f", tuple(self.q_arm.tolist()))
        f(self, "com_f", tuple(self.com_R_m.tolist()))
        f(self, "mgc_f", tuple(self.mgc_R.tolist()))
        f(self, "M22_f", tuple(tuple(r) for r in self.M22_R.tolist()))
        f(self, "p_R_E_f", tuple(self.p_R_E.tolist()))
        f(self, "J_v_f", tuple(tuple(r) for r in self.J_A_R[:3].tolist()))  # (3, 2)

    def g2_f(self, z) -> tuple[float, float, float]:
        """:meth:`g2_R` on floats, ``z`` the last row of ``R_W_R`` (z_W seen from the body)."""
        c = self.mgc_f
        return (c[1] * z[2] - c[2] * z[1], c[2] * z[0] - c[0] * z[2], c[0] * z[1] - c[1] * z[0])

    def g2_R(self, R_W_R: np.ndarray) -> np.ndarray:
        """Gravity-compensation torque (N m, in R) at attitude ``R_W_R``."""
        c, z = self.mgc_R, R_W_R[2]  # z_W seen from the body: the last row of R_W_R
        return np.array(
            [c[1] * z[2] - c[2] * z[1], c[2] * z[0] - c[0] * z[2], c[0] * z[1] - c[1] * z[0]]
        )


@functools.lru_cache(maxsize=8)
def mass_constants(model: RobotModel) -> tuple[np.ndarray, ...]:
    """Per-model constants: masses, the map from frame origins to point masses, rod terms."""
    r1, r2 = model.link_com_ratio
    # point masses (servos, link 1, link 2, tool) from the origins of B, J1, J2, E
    mix = np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [1.0 - r1, r1, 0.0, 0.0],
            [0.0, 1.0 - r2, r2, 0.0],
            [0.0, 0.0, 0.5, 0.5],
        ]
    )
    m = np.array(
        [model.arm_base_mass_kg, model.link_mass_kg[0], model.link_mass_kg[1], model.tool_mass_kg]
    )
    # slender rods along x of their frames (link 1 in J1, link 2 and the tool in J2)
    c_rod = np.array(
        [
            m[1] * model.dh[0, 0] ** 2 / 12.0,
            m[2] * model.dh[1, 0] ** 2 / 12.0,
            m[3] * model.tool_length_m**2 / 12.0,
        ]
    )
    return mix, m, c_rod, np.array(model.J_R_kg_m2, dtype=float)


def arm_terms(model: RobotModel, q_arm: np.ndarray) -> ArmTerms:
    q = np.array(q_arm, dtype=float)
    mix, m, c_rod, J_R = mass_constants(model)
    T_R_B, T_R_J1, T_R_J2, T_R_E = arm_transforms(model, q)
    origins = np.array([T_R_B[:3, 3], T_R_J1[:3, 3], T_R_J2[:3, 3], T_R_E[:3, 3]])
    p = mix @ origins  # the point masses except the airframe (which sits at O_R)
    com = (m @ p) / model.total_mass_kg
    # Parallel-axis terms sum_k m_k (|p_k|^2 I - p_k p_k^T), then the rods about their own
    # CoM: sum_i c_i (I - x_i x_i^T).
    x = np.array([T_R_J1[:3, 0], T_R_J2[:3, 0], T_R_J2[:3, 0]])
    M22 = (
        J_R
        + (float(m @ (p * p).sum(axis=1)) + float(c_rod.sum())) * _EYE3
        - (p.T * m) @ p
        - (x.T * c_rod) @ x
    )
    o_E = origins[3]
    J = np.zeros((6, 2))
    for i, Ti in enumerate((T_R_B, T_R_J1)):
        z = Ti[:3, 2]
        J[:3, i] = cross3(z, o_E - origins[i])
        J[3:, i] = z
    return ArmTerms(
        q_arm=q,
        com_R_m=com,
        mgc_R=model.total_mass_kg * GRAVITY_M_S2 * com,
        M22_R=M22,
        p_R_E=o_E,
        R_R_E=T_R_E[:3, :3].copy(),
        J_A_R=J,
    )


def arm_mass_terms_batch(model: RobotModel, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``com_R_m`` (N, 3) and ``M22_R`` (N, 3, 3) of :func:`arm_terms` for ``N``
    configurations ``q_arm`` (N, 2) at once (the same sums, batched)."""
    mix, m, c_rod, J_R = mass_constants(model)
    T_R_B, T_R_J1, T_R_J2, T_R_E = arm_transforms_batch(model, q_arm)
    origins = np.stack([T_R_B[:, :3, 3], T_R_J1[:, :3, 3], T_R_J2[:, :3, 3], T_R_E[:, :3, 3]], 1)
    p = np.einsum("kj,njc->nkc", mix, origins)  # (N, 4, 3) point masses
    com = np.einsum("k,nkc->nc", m, p) / model.total_mass_kg
    x = np.stack([T_R_J1[:, :3, 0], T_R_J2[:, :3, 0], T_R_J2[:, :3, 0]], 1)  # (N, 3, 3)
    scalar = np.einsum("k,nkc,nkc->n", m, p, p) + float(c_rod.sum())
    M22 = (
        J_R
        + scalar[:, None, None] * _EYE3
        - np.einsum("k,nka,nkb->nab", m, p, p)
        - np.einsum("k,nka,nkb->nab", c_rod, x, x)
    )
    return com, M22


class ArmTermsCache:
    """:func:`arm_terms` of the latest ``q_arm``, recomputed only when it moved."""

    def __init__(self, model: RobotModel, q_arm0: np.ndarray | None = None):
        self.model = model
        self.terms = arm_terms(model, np.zeros(2) if q_arm0 is None else q_arm0)
        self.recomputed = 0  # how many times (for the benchmark and the tests)

    def get(self, q_arm: np.ndarray) -> ArmTerms:
        t = self.terms
        q0, q1 = q_arm.tolist() if isinstance(q_arm, np.ndarray) else q_arm
        t0, t1 = t.q_f
        if abs(q0 - t0) > Q_TOL_RAD or abs(q1 - t1) > Q_TOL_RAD:
            self.terms = t = arm_terms(self.model, q_arm)
            self.recomputed += 1
        return t


def kinematic_ee(
    terms: ArmTerms,
    p_W_R: np.ndarray,
    R_W_R: np.ndarray,
    v_W_R: np.ndarray,
    omega_R: np.ndarray,
    dq_arm: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``(p_W_E, v_W_E)`` of the rigid arm: the fallback when the end-effector estimate is
    stale (it misses the elastic deflection that the end-effector MoCap would show)."""
    p = p_W_R + R_W_R @ terms.p_R_E
    v = v_W_R + R_W_R @ (cross3(omega_R, terms.p_R_E) + terms.J_A_R[:3] @ dq_arm)
    return p, v
