"""The single-item float helpers agree with the batch SO(3) module on random inputs."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.model import quat_floats as qf
from flightstack.model import so3


@pytest.fixture
def rng():
    return np.random.default_rng(11)


def _unit(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_products_conjugates_and_rotations_match_so3(rng):
    for p, q, v in zip(_unit(rng, 200), _unit(rng, 200), rng.normal(size=(200, 3)), strict=True):
        np.testing.assert_allclose(qf.qmul(p, q), so3.quat_mul(p, q), atol=1e-14)
        np.testing.assert_allclose(qf.qconj(p), so3.quat_conj(p), atol=0)
        np.testing.assert_allclose(qf.qrot(p, v), so3.quat_to_rot(p) @ v, atol=1e-13)
        R = [tuple(r) for r in so3.quat_to_rot(p).tolist()]
        np.testing.assert_allclose(qf.mat_vec(R, v), so3.quat_to_rot(p) @ v, atol=1e-13)
        np.testing.assert_allclose(qf.cross(v, p[1:]), np.cross(v, p[1:]), atol=1e-14)
        np.testing.assert_allclose(qf.qnormalize(3.0 * p), p, atol=1e-15)


@pytest.mark.parametrize("scale", [1e-12, 1e-6, 1e-2, 1.0, 3.0])
def test_exp_and_log_match_so3_from_tiny_angles_to_near_half_turns(rng, scale):
    for phi in rng.normal(size=(100, 3)):
        phi = phi / np.linalg.norm(phi) * scale * rng.uniform(0.5, 1.0)
        q = qf.qexp(*phi)
        np.testing.assert_allclose(q, so3.quat_exp(phi), atol=1e-15)
        np.testing.assert_allclose(qf.qlog(q), so3.quat_log(np.asarray(q)), atol=1e-12)
        np.testing.assert_allclose(qf.qlog(q), phi, atol=1e-12)  # log inverts exp
        np.testing.assert_allclose(qf.qlog([-c for c in q]), phi, atol=1e-12)  # q ~ -q


def test_compose_chains_rigid_transforms(rng):
    for q1, q2, p1, p2 in zip(
        _unit(rng, 50),
        _unit(rng, 50),
        rng.normal(size=(50, 3)),
        rng.normal(size=(50, 3)),
        strict=True,
    ):
        R1, R2 = so3.quat_to_rot(q1), so3.quat_to_rot(q2)
        R, p = qf.compose(R1.tolist(), p1.tolist(), R2.tolist(), p2.tolist())
        np.testing.assert_allclose(R, R1 @ R2, atol=1e-14)
        np.testing.assert_allclose(p, R1 @ p2 + p1, atol=1e-14)


def test_the_other_float_helpers_match_so3(rng):
    for p, q, v in zip(_unit(rng, 200), _unit(rng, 200), rng.normal(size=(200, 3)), strict=True):
        Rp, Rq = so3.quat_to_rot(p), so3.quat_to_rot(q)
        rows = qf.quat_to_rot_rows(p)
        np.testing.assert_allclose(rows, Rp, atol=1e-15)
        np.testing.assert_allclose(qf.mat_t_vec(rows, v), Rp.T @ v, atol=1e-14)
        np.testing.assert_allclose(qf.mat_t_mat(rows, Rq.tolist()), Rp.T @ Rq, atol=1e-14)
        np.testing.assert_allclose(
            qf.qconj_mul(p, q), so3.quat_mul(so3.quat_conj(p), q), atol=1e-15
        )
        np.testing.assert_allclose(qf.qcanonical(-2.0 * p), so3.quat_normalize(p), atol=1e-15)
        np.testing.assert_allclose(qf.rot_rows_to_quat(rows), so3.rot_to_quat(Rp), atol=1e-15)
        np.testing.assert_allclose(qf.rot_from_quat(1.001 * p), Rp, atol=1e-15)
        np.testing.assert_allclose(qf.cross3(v, p[1:]), np.cross(v, p[1:]), atol=1e-15)


def test_rotations_near_half_turns_convert_both_ways():
    for axis in np.eye(3):
        R = so3.exp_so3(axis * (np.pi - 1e-9))
        q = qf.rot_rows_to_quat(R.tolist())
        assert q[0] >= 0.0
        np.testing.assert_allclose(qf.quat_to_rot_rows(q), R, atol=1e-14)


def test_the_in_place_single_quaternions_are_the_float_helpers_bit_for_bit(rng):
    from flightstack.model import quat_batch as qb

    for p, q, phi in zip(_unit(rng, 100), _unit(rng, 100), rng.normal(size=(100, 3)), strict=True):
        assert qb.rot_into(p, np.empty((3, 3))).tolist() == [
            list(r) for r in qf.quat_to_rot_rows(p)
        ]
        assert tuple(qb.mul_into(p, q, np.empty(4))) == qf.qmul(p, q)
        assert tuple(qb.conj_mul_into(p, q, np.empty(4))) == qf.qconj_mul(p, q)
        assert tuple(qb.exp_small_into(phi, np.empty(4))) == qf.qexp(*phi)
        assert tuple(qb.log_into(p, np.empty(3))) == qf.qlog(p)
        assert tuple(qb.normalize_into(-3.0 * p)) == qf.qcanonical(-3.0 * p)
