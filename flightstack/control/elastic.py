"""Why the position law is *displaced*: the 1-DoF elastic-joint argument (pure numpy).

The paper treats the vehicle as a "motor" and the arm + holder as a link behind a passive
elastic joint of stiffness ``k``. The linear two-mass model, motor mass ``m_m`` driven by the
control force ``F``, link mass ``m_l``::

    m_m x_m'' = k (x_l - x_m) + F
    m_l x_l'' = k (x_m - x_l)

with the three feedback choices (``x_l`` is the end-effector, ``x_m`` the vehicle):

- ``"end_effector"``: ``F = -K_P x_l - K_D x_l'``. Characteristic polynomial
  ``m_m m_l s^4 + k (m_m + m_l) s^2 + k K_D s + k K_P``: no ``s^3`` term, so never Hurwitz:
  unstable (or at best marginal) whatever the gains;
- ``"displaced"`` (paper): ``F = -K_P x_l - K_D x_m'``. Polynomial
  ``m_m m_l s^4 + K_D m_l s^3 + k (m_m + m_l) s^2 + K_D k s + k K_P``; Routh's last test
  is ``K_D (k - K_P) > 0``: stable for any ``K_D > 0`` iff ``0 < K_P < k``;
- ``"collocated"``: ``F = -K_P x_m - K_D x_m'``, always stable, but blind to the deflection.

:func:`flightstack.model.elastic.softest_tip_stiffness` gives the ``k`` of the robot (the
stiffness of the probe tip's softest direction), which the position gain must stay below.
"""

from __future__ import annotations

import numpy as np

FEEDBACKS = ("end_effector", "displaced", "collocated")


def two_mass_matrix(
    m_motor_kg: float, m_link_kg: float, k_n_per_m: float, kp: float, kd: float, feedback: str
) -> np.ndarray:
    """State matrix of ``[x_m, x_l, x_m', x_l']`` in closed loop with ``feedback``."""
    if feedback not in FEEDBACKS:
        raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
    # F = -(kp_m x_m + kp_l x_l + kd_m x_m' + kd_l x_l')
    kp_m, kp_l = (kp, 0.0) if feedback == "collocated" else (0.0, kp)
    kd_m, kd_l = (0.0, kd) if feedback == "end_effector" else (kd, 0.0)
    k, mm, ml = k_n_per_m, m_motor_kg, m_link_kg
    return np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [(-k - kp_m) / mm, (k - kp_l) / mm, -kd_m / mm, -kd_l / mm],
            [k / ml, -k / ml, 0.0, 0.0],
        ]
    )


def max_real_part(A: np.ndarray) -> float:
    """Largest real part of the eigenvalues: < 0 is asymptotically stable."""
    return float(np.linalg.eigvals(A).real.max())
