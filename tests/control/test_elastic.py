"""The paper's argument for the displaced PD, on the linear two-mass model, and the gain check.

For one elastic joint: full end-effector feedback is unstable whatever the gains; the mixed
(displaced) feedback is stable if and only if the P gain is below the stiffness.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from flightstack.control.elastic import max_real_part, two_mass_matrix
from flightstack.model.elastic import ee_compliance_R, softest_tip_stiffness

M_VEHICLE, M_TIP = 2.05, 0.2  # kg: the OTHex without, and the holder + probe (nominal model)
K = 26.7  # N/m, the softest tip stiffness of the nominal arm (test below)
GAINS_P = [0.5, 2.0, 8.0, 20.0, 26.0, 27.5, 40.0, 100.0]
GAINS_D = [0.1, 1.0, 8.5, 30.0]


@pytest.mark.parametrize(("kp", "kd"), list(itertools.product(GAINS_P, GAINS_D)))
def test_end_effector_feedback_is_unstable_whatever_the_gains(kp, kd):
    A = two_mass_matrix(M_VEHICLE, M_TIP, K, kp, kd, "end_effector")
    assert max_real_part(A) > 1e-6


@pytest.mark.parametrize(("kp", "kd"), list(itertools.product(GAINS_P, GAINS_D)))
def test_displaced_feedback_is_stable_exactly_below_the_stiffness(kp, kd):
    A = two_mass_matrix(M_VEHICLE, M_TIP, K, kp, kd, "displaced")
    assert (max_real_part(A) < 0.0) == (kp < K)


def test_characteristic_polynomials_are_the_ones_derived():
    kp, kd = 8.0, 8.5
    for fb, coeffs in (
        ("end_effector", [M_VEHICLE * M_TIP, 0.0, K * (M_VEHICLE + M_TIP), K * kd, K * kp]),
        ("displaced", [M_VEHICLE * M_TIP, kd * M_TIP, K * (M_VEHICLE + M_TIP), kd * K, K * kp]),
    ):
        poly = np.poly(two_mass_matrix(M_VEHICLE, M_TIP, K, kp, kd, fb))
        np.testing.assert_allclose(poly * M_VEHICLE * M_TIP, coeffs, rtol=1e-9, atol=1e-9)


def test_collocated_feedback_is_always_stable():
    for kp, kd in itertools.product(GAINS_P, GAINS_D):
        assert max_real_part(two_mass_matrix(M_VEHICLE, M_TIP, K, kp, kd, "collocated")) < 0


def test_configured_position_gain_is_below_the_arm_stiffness_everywhere(model, params):
    qs = itertools.product(
        np.linspace(model.q_min_rad[0], model.q_max_rad[0], 9),
        np.linspace(model.q_min_rad[1], model.q_max_rad[1], 9),
    )
    qs = [np.array(q) for q in qs]
    k_min = min(softest_tip_stiffness(model, q) for q in qs)
    assert k_min == pytest.approx(K, abs=0.1)
    # The paper's condition K_P < k, with the factor 1.6 margin the config claims, for gains
    # that differ per axis: K_P < K / 1.6 as matrices (K = C^-1 the tip stiffness), i.e. the
    # eigenvalues of C K_P below 1/1.6 in every configuration. Along y_W the 2-DoF arm is rigid
    # (its joints turn about y), so the lateral gain may be higher. R = W: the scan attitude
    # is level and faces +x_W.
    Kp = np.diag(params.position.kp_n_per_m)
    worst = max(float(np.max(np.linalg.eigvals(ee_compliance_R(model, q) @ Kp).real)) for q in qs)
    assert 1.6 * worst < 1.0
