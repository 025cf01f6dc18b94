"""Hand-off files as a process other than the writer reads them: the player's zero-copy read
(digest, knot count, layout checked), the writer and the trajectory sent to a worker's
process by pickle (nothing rewritten, the same values)."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from flightstack.core.msgs import TrajectoryHandoff
from flightstack.reference import generators as gen
from flightstack.reference.handoff import (
    HandoffError,
    HandoffWriter,
    knot_array,
    load,
    read_knots,
)


@pytest.fixture(scope="module")
def traj(model, cfg):
    limits = gen.MotionLimits.from_config(cfg.reference)
    a = gen.Waypoint.of((0.0, 0.0, 0.1), q_arm=(0.3, 0.2))
    b = gen.Waypoint.of((0.4, -0.2, 1.2), q_arm=(1.0, 0.4))
    return gen.goto(model, a, b, limits, 100.0, segment=2)


def _remote(msg: TrajectoryHandoff) -> TrajectoryHandoff:
    """The message as another process gets it: decoded, nothing attached."""
    return pickle.loads(pickle.dumps(msg))


def test_the_player_reads_exactly_the_knots_written(tmp_path, traj):
    msg = _remote(HandoffWriter(TrajectoryHandoff.FLIGHT, str(tmp_path)).write(traj, 7))
    assert msg.attached is None and msg.traj_id == 7
    K = read_knots(msg)
    assert np.array_equal(K, knot_array(traj)) and not K.flags.writeable
    assert np.array_equal(load(msg).q_W_R, traj.q_W_R)  # the full reader agrees


@pytest.mark.parametrize(
    "spoil, match",
    [
        (lambda p: p.write_bytes(p.read_bytes()[:-8]), "digest"),
        (lambda p: p.write_bytes(p.read_bytes()[:100] + b"x" + p.read_bytes()[101:]), "digest"),
        (lambda p: p.unlink(), "No such file"),
    ],
    ids=["truncated", "one byte changed", "missing"],
)
def test_a_spoiled_file_is_refused_by_name(tmp_path, traj, spoil, match):
    msg = _remote(HandoffWriter(TrajectoryHandoff.FLIGHT, str(tmp_path)).write(traj, 3))
    spoil(Path(msg.path))
    with pytest.raises(HandoffError, match=match):
        read_knots(msg)


def test_a_message_that_lies_about_its_knots_is_refused(tmp_path, traj):
    msg = _remote(HandoffWriter(TrajectoryHandoff.FLIGHT, str(tmp_path)).write(traj, 3))
    msg.n_knots += 1
    with pytest.raises(HandoffError, match="knots"):
        read_knots(msg)


def test_a_trajectory_pickles_to_the_same_values(traj):
    back = pickle.loads(pickle.dumps(traj, protocol=pickle.HIGHEST_PROTOCOL))
    for name, value in vars(traj).items():
        if isinstance(value, np.ndarray):
            other = getattr(back, name)
            assert np.array_equal(value, other) and value.dtype == other.dtype, name
            assert not other.flags.writeable, name
        else:
            assert value == getattr(back, name), name


def test_a_pickled_writer_does_not_rewrite_what_it_wrote(tmp_path, traj):
    w = HandoffWriter(TrajectoryHandoff.MISSION, str(tmp_path))
    w.prepare(traj)
    first = w.write(traj, w.next_id())
    mtime = os.stat(first.path).st_mtime_ns
    copy = pickle.loads(pickle.dumps((w, traj)))
    w2, traj2 = copy
    again = w2.write(traj2, 99)
    assert again.path == first.path and again.digest == first.digest
    assert os.stat(first.path).st_mtime_ns == mtime
    assert len(list(tmp_path.iterdir())) == 1
