"""``read_trajectory``, fuzzed from a real trajectory file (a take-off, a goto and a hover from
the project's generators, written by ``write_trajectory``): a file either reads, into a
trajectory that writes back and reads again to the same values, or raises
:class:`TrajectoryFormatError` naming the file; never another exception."""

from __future__ import annotations

import numpy as np
import pytest
from fuzz_helpers import ROOT, fuzz_settings, mutated_bytes
from hypothesis import example, given
from hypothesis import strategies as st

from flightstack.config.control import load_control
from flightstack.config.robot import load_robot
from flightstack.model.robot_model import build_model
from flightstack.model.so3 import quat_exp
from flightstack.reference import generators as gen
from flightstack.reference.io import TrajectoryFormatError, read_trajectory, write_trajectory
from flightstack.reference.trajectory import FIELDS, QUATERNIONS

NAMES = ("t_s", *(n for n, _ in FIELDS), "in_contact", "segment")


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("trajectory")


@pytest.fixture(scope="module")
def real_csv(work) -> str:
    model = build_model(load_robot(ROOT / "config/robot/othex.yaml"))
    lim = gen.MotionLimits.from_config(load_control(ROOT / "config/stack.yaml").reference)
    a = gen.Waypoint.of([0, 0, 1], q_arm=[0.3, 0.3])
    b = gen.Waypoint.of([0.4, 0.2, 1.2], quat_exp(np.array([0.05, 0.1, 0.6])), [1.0, 0.5])
    tr = gen.concatenate([gen.goto(model, a, b, lim, 20.0, 1), gen.hover(model, b, 0.2, 20.0, 2)])
    p = work / "real.csv"
    write_trajectory(p, tr, {"robot": "othex", "source": "fuzz"})
    back, _ = read_trajectory(p)
    for name in NAMES:
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name), err_msg=name)
    return p.read_text()


def _check(work, raw: bytes) -> None:
    p = work / "fuzzed.csv"
    p.write_bytes(raw)
    try:
        traj, meta = read_trajectory(p)
    except TrajectoryFormatError as e:
        assert str(e).startswith(f"{p}: "), e
        return
    again = work / "again.csv"  # what was accepted is a trajectory the stack can write
    write_trajectory(again, traj, {k: v for k, v in meta.items() if k not in ("format", "version")})
    back, _ = read_trajectory(again)
    for name in NAMES:
        a, b = getattr(back, name), getattr(traj, name)
        if name in QUATERNIONS:  # renormalized on every read: equal to the last bits
            np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-15, err_msg=name)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


@st.composite
def mutated_cells(draw: st.DrawFn, text: str) -> str:
    """The file with one line deleted or duplicated, or one cell replaced by another value."""
    lines = text.splitlines()
    i = draw(st.integers(0, len(lines) - 1))
    op = draw(st.sampled_from(("delete", "duplicate", "cell", "cell", "cell")))
    if op == "delete":
        del lines[i]
    elif op == "duplicate":
        lines.insert(i, lines[i])
    else:
        cells = lines[i].split(",")
        j = draw(st.integers(0, len(cells) - 1))
        cells[j] = draw(
            st.sampled_from(("nan", "inf", "-0", "1e308", "1e400", "", " ", "1_0", "0x1", "２"))
            | st.floats().map(repr)
            | st.integers(-(10**20), 10**20).map(str)
            | st.text(max_size=6)
        )
        lines[i] = ",".join(cells)
    return "\n".join(lines) + "\n"


@fuzz_settings(200)
@given(data=st.data())
def test_mutated_cells_and_lines(work, real_csv, data):
    _check(work, data.draw(mutated_cells(real_csv), label="text").encode())


@fuzz_settings(150)
@given(data=st.data())
def test_mutated_bytes(work, real_csv, data):
    _check(work, data.draw(mutated_bytes(real_csv.encode()), label="raw"))


@fuzz_settings(60)
@given(st.binary(max_size=200))
@example(b"\xff\xfe")
def test_random_bytes(work, raw):
    _check(work, raw)


@pytest.mark.parametrize("value", ["1e19", "1e300", "9223372036854775808"])
def test_a_segment_beyond_int64_is_refused(work, real_csv, value):
    lines = real_csv.splitlines()
    head = next(i for i, s in enumerate(lines) if not s.startswith("#"))
    cells = lines[head + 1].split(",")
    cells[-1] = value
    lines[head + 1] = ",".join(cells)
    p = work / "segment.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(TrajectoryFormatError, match="segment"):
        read_trajectory(p)
