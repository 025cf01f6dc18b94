"""The reference player's compiled sample against :meth:`Trajectory.sample` (the reference).

On a generated flight (take-off, a move that turns the vehicle and the arm, a hover) and on
a sparse random trajectory whose intervals turn by tens of degrees (the slerp path), at
random times, at the knots, before the start and after the end: every field equal to
1e-12 (the cubic and the normalisation are the same operations), the contact flag and the
segment exactly. Then the player task publishes what the reference samples.
"""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.core.bus import InMemoryBus
from flightstack.core.executive import TaskBus, TaskTiming
from flightstack.core.msgs import Reference
from flightstack.model.so3 import exp_so3, rot_to_quat
from flightstack.reference import generators as gen
from flightstack.reference.handoff import knot_array
from flightstack.reference.sample_kernel import CONTACT_COL, SEGMENT_COL, new_row, sample_knots
from flightstack.reference.trajectory import _FIELD_SLICES, FIELDS, Trajectory
from flightstack.tasks.reference_player import ReferencePlayerTask

TOL = 1e-12


@pytest.fixture(scope="module")
def flight(model, cfg):
    limits = gen.MotionLimits.from_config(cfg.reference)
    ground = gen.Waypoint.of((0.0, 0.0, 0.1), q_arm=(0.3, 0.2))
    top = gen.Waypoint.of((0.0, 0.0, 1.1), q_arm=(0.3, 0.2))
    far = gen.Waypoint.of((0.6, -0.4, 1.3), rot_to_quat(exp_so3(np.array([0, 0, 1.2]))), (1.0, 0.5))
    return gen.concatenate(
        [
            gen.takeoff(model, ground, 1.0, limits, 100.0, segment=1),
            gen.goto(model, top, far, limits, 100.0, segment=2),
            gen.hover(model, far, 1.0, 100.0, segment=3),
        ]
    )


def _sparse(rng) -> Trajectory:
    n = 12
    t = np.cumsum(rng.uniform(0.05, 0.8, n))
    q = [rot_to_quat(exp_so3(rng.normal(0.0, 0.6, 3))) for _ in range(3 * n)]
    q = np.array(q).reshape(n, 3, 4)
    q[::3] *= -1.0  # q and -q: the shorter arc must still be taken
    return Trajectory(
        t_s=t, p_W_R=rng.normal(0, 1, (n, 3)), v_W_R=rng.normal(0, 1, (n, 3)),
        a_W_R=rng.normal(0, 1, (n, 3)), q_W_R=q[:, 0], omega_R=rng.normal(0, 1, (n, 3)),
        domega_R=rng.normal(0, 1, (n, 3)), q_arm=rng.normal(0, 1, (n, 2)),
        dq_arm=rng.normal(0, 1, (n, 2)), p_W_E=rng.normal(0, 1, (n, 3)), q_W_E=q[:, 1],
        q_W_I=q[:, 2], in_contact=rng.random(n) < 0.5, segment=rng.integers(0, 5, n),
    )  # fmt: skip


def _times(tr: Trajectory, rng) -> np.ndarray:
    t0, t1 = tr.t_s[0], tr.t_s[-1]
    return np.concatenate(
        [rng.uniform(t0 - 0.5, t1 + 0.5, 2000), tr.t_s, [t0 - 1.0, t0, t1, t1 + 1.0]]
    )


def _check_samples(tr: Trajectory, times) -> int:
    row = new_row()
    K = knot_array(tr)  # what the player plays: a hand-off file's array
    n_slerp = 0
    for t in times:
        k = sample_knots(K, float(t), row)
        ref = tr.sample(float(t))
        for (name, _), sl in zip(FIELDS, _FIELD_SLICES, strict=True):
            np.testing.assert_allclose(
                row[sl], getattr(ref, name), rtol=0, atol=TOL, err_msg=f"{name} at {t}"
            )
        assert (K[k, CONTACT_COL] != 0.0) == ref.in_contact
        assert int(K[k, SEGMENT_COL]) == ref.segment
        n_slerp += tr.t_s[0] < t < tr.t_s[-1] and not tr._nlerp[k]
    return n_slerp


def test_kernel_samples_a_generated_flight_as_the_reference(flight):
    _check_samples(flight, _times(flight, np.random.default_rng(1)))


def test_kernel_samples_large_rotations_as_the_reference():
    rng = np.random.default_rng(2)
    tr = _sparse(rng)
    assert _check_samples(tr, _times(tr, rng)) > 500  # the slerp path was taken


def test_kernel_would_be_caught_on_another_knot(flight):
    """The comparison can fail: one knot changed by 1e-9 changes its samples."""
    K = knot_array(flight).copy()
    K[11, 1] += 1e-9
    K.flags.writeable = False
    row = new_row()
    t = float(flight.t_s[10] + 0.004)
    sample_knots(K, t, row)
    assert np.abs(row[_FIELD_SLICES[0]] - flight.sample(t).p_W_R).max() > TOL


def test_kernel_would_be_caught_sampling_the_wrong_interval(flight):
    """The comparison can fail: the sample of another time differs."""
    row = new_row()
    t = float(flight.t_s[10] + 0.004)
    sample_knots(knot_array(flight), t + 0.003, row)
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(row[_FIELD_SLICES[0]], flight.sample(t).p_W_R, rtol=0, atol=TOL)


def test_player_publishes_the_reference_samples(model, cfg, flight):
    bus = InMemoryBus()
    player = ReferencePlayerTask(TaskTiming(500, 500, 0), model, cfg)
    player.setup(TaskBus(bus, player))
    sub = bus.latest("ref", Reference)
    player.play(flight, t_start_s=10.0)
    held = []
    for k in range(int(flight.duration_s * 500) + 200):
        t = 10.0 + k * 0.002
        player.step(t)
        msg = sub.get()
        ref = flight.sample(t - 10.0 + flight.t0_s)
        for name, _ in FIELDS:
            np.testing.assert_allclose(getattr(msg, name), getattr(ref, name), rtol=0, atol=TOL)
        assert msg.in_contact == ref.in_contact and msg.segment == ref.segment
        if k % 500 == 0:
            held.append((player.last, ref))
    assert player.finished and player.has_played(flight)
    for last, ref in held:  # last: the sample played, its own copy
        assert last.t_s == ref.t_s
        np.testing.assert_allclose(last.p_W_R, ref.p_W_R, rtol=0, atol=TOL)
