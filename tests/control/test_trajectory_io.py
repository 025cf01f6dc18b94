"""The trajectory file: exact round trip, validation with clear errors, interpolation rules."""

from __future__ import annotations

import numpy as np
import pytest

from flightstack.model.so3 import quat_exp, quat_mul, quat_to_rot
from flightstack.reference import generators as gen
from flightstack.reference.io import TrajectoryFormatError, read_trajectory, write_trajectory
from flightstack.reference.trajectory import FIELDS, Trajectory, TrajectoryError, slerp


@pytest.fixture
def traj(model, cfg):
    lim = gen.MotionLimits.from_config(cfg.reference)
    a = gen.Waypoint.of([0, 0, 1], q_arm=[0.3, 0.3])
    b = gen.Waypoint.of([0.4, 0.2, 1.2], quat_exp(np.array([0.05, 0.1, 0.6])), [1.0, 0.5])
    tr = gen.concatenate([gen.goto(model, a, b, lim, 50.0, 1), gen.hover(model, b, 0.5, 50.0, 2)])
    # a contact phase with a tilted interaction frame, as the planner would write
    c = tr.in_contact.copy()
    c[tr.n // 2 :] = True
    q_I = np.tile(quat_exp(np.array([0.3, -0.2, 0.0])), (tr.n, 1))
    return Trajectory(**{**_fields(tr), "in_contact": c, "q_W_I": q_I})


def _fields(tr):
    names = ("t_s", *(n for n, _ in FIELDS), "in_contact", "segment")
    return {n: getattr(tr, n) for n in names}


def test_write_then_read_gives_back_exactly_the_same_values(tmp_path, traj):
    f = tmp_path / "scan.csv"
    write_trajectory(f, traj, {"robot": "othex", "source": "test"})
    back, meta = read_trajectory(f)
    assert meta == {
        "format": "othex-trajectory",
        "version": "1",
        "robot": "othex",
        "source": "test",
    }
    for name, value in _fields(traj).items():
        np.testing.assert_array_equal(getattr(back, name), value, err_msg=name)


def test_columns_may_come_in_any_order(tmp_path, traj):
    f = tmp_path / "a.csv"
    write_trajectory(f, traj, {})
    lines = f.read_text().splitlines()
    head = next(i for i, s in enumerate(lines) if not s.startswith("#"))
    rows = [s.split(",") for s in lines[head:]]
    perm = list(reversed(range(len(rows[0]))))
    g = tmp_path / "b.csv"
    g.write_text("\n".join(lines[:head] + [",".join(r[k] for k in perm) for r in rows]) + "\n")
    back, _ = read_trajectory(g)
    np.testing.assert_array_equal(back.p_W_E, traj.p_W_E)


def _corrupt(tmp_path, traj, edit):
    f = tmp_path / "bad.csv"
    write_trajectory(f, traj, {})
    lines = f.read_text().splitlines()
    f.write_text("\n".join(edit(lines)) + "\n")
    return f


def _set_cell(lines, row, col, value):
    head = next(i for i, s in enumerate(lines) if not s.startswith("#"))
    k = lines[head].split(",").index(col)
    cells = lines[head + 1 + row].split(",")
    cells[k] = value
    lines[head + 1 + row] = ",".join(cells)
    return lines


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda ls: [s.replace("version: 1", "version: 2") for s in ls], "version '2'"),
        (lambda ls: [s for s in ls if not s.startswith("# format")], "format"),
        (lambda ls: [s.replace(",segment", ",seg") for s in ls], "missing ['segment']"),
        (lambda ls: _set_cell(ls, 3, "t_s", "0.0"), "strictly increasing"),
        (lambda ls: _set_cell(ls, 2, "q_W_R.w", "0.5"), "q_W_R: knot 2"),
        (lambda ls: _set_cell(ls, 1, "in_contact", "2"), "in_contact"),
        (lambda ls: _set_cell(ls, 1, "segment", "1.5"), "segment"),
        (lambda ls: _set_cell(ls, 1, "p_W_R.x", "nan"), "not finite"),
        (lambda ls: _set_cell(ls, 1, "p_W_R.y", "abc"), "line"),
        (lambda ls: [*ls[:-1], ls[-1] + ",0"], "values, expected"),
    ],
)
def test_invalid_files_are_refused_with_a_clear_error(tmp_path, traj, edit, needle):
    f = _corrupt(tmp_path, traj, edit)
    with pytest.raises(TrajectoryFormatError) as e:
        read_trajectory(f)
    assert needle in str(e.value) and str(f) in str(e.value)


def test_interpolation_rules(traj):
    i = traj.n // 3
    t0, t1 = traj.t_s[i], traj.t_s[i + 1]
    mid = traj.sample(0.5 * (t0 + t1))
    # knots are reproduced exactly
    np.testing.assert_array_equal(traj.sample(t0).p_W_R, traj.p_W_R[i])
    # quaternions: slerp stays unit and halfway in angle
    assert np.linalg.norm(mid.q_W_R) == pytest.approx(1.0, abs=1e-12)
    R0, R1, Rm = (quat_to_rot(q) for q in (traj.q_W_R[i], traj.q_W_R[i + 1], mid.q_W_R))
    a01 = np.arccos(np.clip((np.trace(R0.T @ R1) - 1) / 2, -1, 1))
    a0m = np.arccos(np.clip((np.trace(R0.T @ Rm) - 1) / 2, -1, 1))
    assert a0m == pytest.approx(0.5 * a01, rel=1e-6, abs=1e-12)
    # flags switch at knots, they do not blend
    k = int(np.argmax(traj.in_contact))
    assert not traj.sample(traj.t_s[k] - 1e-6).in_contact and traj.sample(traj.t_s[k]).in_contact
    # after the end: the last pose, at rest
    end = traj.sample(traj.t_s[-1] + 5.0)
    np.testing.assert_array_equal(end.p_W_R, traj.p_W_R[-1])
    assert np.all(end.v_W_R == 0.0) and np.all(end.a_W_R == 0.0) and np.all(end.dq_arm == 0.0)


def _sample_field_by_field(tr, t_s):
    """The module's rules applied one field at a time (what the packed sampler must give)."""
    i = int(np.searchsorted(tr.t_s, t_s, side="right")) - 1
    h = tr.t_s[i + 1] - tr.t_s[i]
    u = (t_s - tr.t_s[i]) / h
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    out = {}
    for name, _ in FIELDS:
        a = getattr(tr, name)
        out[name] = a[i] + u * (a[i + 1] - a[i])
    for x, dx in (("p_W_R", "v_W_R"), ("q_arm", "dq_arm")):
        X, D = getattr(tr, x), getattr(tr, dx)
        out[x] = h00 * X[i] + h10 * h * D[i] + h01 * X[i + 1] + h11 * h * D[i + 1]
    for name in ("q_W_R", "q_W_E", "q_W_I"):
        q = getattr(tr, name)
        out[name] = slerp(q[i], q[i + 1], u)
    return out, bool(tr.in_contact[i]), int(tr.segment[i])


def test_sampling_follows_each_fields_rule_at_any_time(traj):
    # knots 3 apart make large rotations (slerp proper, not the near-knot nlerp), and one
    # quaternion column with flipped signs on every other knot (the short arc)
    sparse = {n: v[::3] for n, v in _fields(traj).items()}
    q = sparse["q_W_E"].copy()
    q[1::2] *= -1.0
    sparse["q_W_E"] = q
    spin = quat_exp(np.array([0.0, 0.0, 0.5]))  # 0.5 rad between knots of q_W_I
    q_I = sparse["q_W_I"].copy()
    q_I[1::2] = [quat_mul(q_I[k], spin) for k in range(1, len(q_I), 2)]
    sparse["q_W_I"] = q_I
    rng = np.random.default_rng(7)
    for tr in (traj, Trajectory(**sparse)):
        for t in rng.uniform(tr.t_s[0], tr.t_s[-1], 300):
            got = tr.sample(t)
            want, contact, segment = _sample_field_by_field(tr, t)
            for name, _ in FIELDS:
                np.testing.assert_allclose(getattr(got, name), want[name], atol=1e-12, err_msg=name)
            assert (got.in_contact, got.segment, got.t_s) == (contact, segment, t)


def test_hermite_positions_are_exact_for_a_cubic():
    t = np.array([0.0, 0.7, 1.5])
    p = lambda x: np.stack([x**3, -(x**2), 2 * x], -1)  # noqa: E731
    dp = lambda x: np.stack([3 * x**2, -2 * x, 2 + 0 * x], -1)  # noqa: E731
    n = len(t)
    ident = np.tile([1.0, 0, 0, 0], (n, 1))
    z3, z2 = np.zeros((n, 3)), np.zeros((n, 2))
    tr = Trajectory(
        t, p(t), dp(t), z3, ident, z3, z3, z2, z2, z3, ident, ident, np.zeros(n), np.zeros(n)
    )
    for x in (0.2, 0.9, 1.3):
        np.testing.assert_allclose(tr.sample(x).p_W_R, p(np.array(x)), atol=1e-12)


def test_slerp_takes_the_short_way_whatever_the_sign():
    q0 = np.array([1.0, 0, 0, 0])
    q1 = quat_exp(np.array([0.0, 0.0, 0.4]))
    a, b = slerp(q0, q1, 0.5), slerp(q0, -q1, 0.5)
    np.testing.assert_allclose(quat_to_rot(a), quat_to_rot(b), atol=1e-12)
    np.testing.assert_allclose(
        quat_to_rot(a), quat_to_rot(quat_exp(np.array([0, 0, 0.2]))), atol=1e-12
    )
    assert quat_mul(a, a) @ q1 == pytest.approx(1.0)


def test_malformed_arrays_are_refused():
    n = 3
    ident = np.tile([1.0, 0, 0, 0], (n, 1))
    z3, z2 = np.zeros((n, 3)), np.zeros((n, 2))
    with pytest.raises(TrajectoryError, match="p_W_R: shape"):
        Trajectory(
            np.arange(n),
            np.zeros((n, 2)),
            z3,
            z3,
            ident,
            z3,
            z3,
            z2,
            z2,
            z3,
            ident,
            ident,
            np.zeros(n),
            np.zeros(n),
        )


def test_a_trajectory_read_from_a_file_samples_in_the_compiled_kernel(tmp_path, traj):
    # A file's columns came back strided (Fortran order) and the compiled sampler, built for
    # C arrays, refused them: a mission's plan_file failed the reference player at every tick.
    from flightstack.core import jit
    from flightstack.reference.handoff import knot_array
    from flightstack.reference.sample_kernel import new_row, sample_knots

    jit.warm_up()  # as the daemon: compiled for its signatures, no compilation after
    f = tmp_path / "plan.csv"
    write_trajectory(f, traj, {"robot": "othex", "source": "test"})
    back, _ = read_trajectory(f)
    rows = []
    for tr in (traj, back):
        row = new_row()
        sample_knots(knot_array(tr), 0.37 * tr.t_s[-1], row)
        rows.append(row)
    np.testing.assert_allclose(rows[1], rows[0], rtol=0, atol=1e-12)
