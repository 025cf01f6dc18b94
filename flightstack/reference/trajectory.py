"""A time-stamped nominal trajectory of every DoF and its interpolation (pure numpy).

One :class:`Trajectory` holds ``N`` knots of the fields of the ``ref`` topic (the columns of
the file format, docs/trajectory_format.md). :meth:`Trajectory.sample` interpolates at any
time:

- positions with cubic Hermite splines on their own rates (``p_W_R`` with ``v_W_R``, ``q_arm``
  with ``dq_arm``), so a sparse file still gives a smooth position consistent with its rate;
- rates, accelerations and ``p_W_E`` linearly (the planner writes them densely);
- quaternions by slerp on the shorter arc (``q`` and ``-q`` are the same rotation);
- ``in_contact`` and ``segment`` from the knot at or before ``t`` (they switch, not blend).

Before the first knot the first is held; after the last the final pose is held with zero
rates and accelerations, so a finished trajectory is a hover, not an extrapolation.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from ..model.so3 import quat_normalize

# name -> width; the order is the file's column order
FIELDS: tuple[tuple[str, int], ...] = (
    ("p_W_R", 3),
    ("v_W_R", 3),
    ("a_W_R", 3),
    ("q_W_R", 4),
    ("omega_R", 3),
    ("domega_R", 3),
    ("q_arm", 2),
    ("dq_arm", 2),
    ("p_W_E", 3),
    ("q_W_E", 4),
    ("q_W_I", 4),
)
QUATERNIONS = ("q_W_R", "q_W_E", "q_W_I")
RATES = ("v_W_R", "a_W_R", "omega_R", "domega_R", "dq_arm")  # zero after the end


class TrajectoryError(ValueError):
    """A trajectory that is not well formed (shape, time, quaternion, flag)."""


@dataclass
class RefPoint:
    """One sample of every field (the body of a ``Reference`` message)."""

    t_s: float = 0.0
    p_W_R: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v_W_R: np.ndarray = field(default_factory=lambda: np.zeros(3))
    a_W_R: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q_W_R: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))
    omega_R: np.ndarray = field(default_factory=lambda: np.zeros(3))
    domega_R: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q_arm: np.ndarray = field(default_factory=lambda: np.zeros(2))
    dq_arm: np.ndarray = field(default_factory=lambda: np.zeros(2))
    p_W_E: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q_W_E: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))
    q_W_I: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))
    in_contact: bool = False
    segment: int = 0


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Knots of a nominal trajectory; arrays are ``(N, width)``, ``t_s`` strictly increasing."""

    t_s: np.ndarray
    p_W_R: np.ndarray
    v_W_R: np.ndarray
    a_W_R: np.ndarray
    q_W_R: np.ndarray
    omega_R: np.ndarray
    domega_R: np.ndarray
    q_arm: np.ndarray
    dq_arm: np.ndarray
    p_W_E: np.ndarray
    q_W_E: np.ndarray
    q_W_I: np.ndarray
    in_contact: np.ndarray  # (N,) bool
    segment: np.ndarray  # (N,) int

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        n = t.shape[0] if t.ndim == 1 else -1
        if n < 2:
            raise TrajectoryError("a trajectory needs at least 2 knots in a 1-D t_s")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise TrajectoryError("t_s must be finite and strictly increasing")
        object.__setattr__(self, "t_s", _ro(t))
        for name, width in FIELDS:
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n, width):
                raise TrajectoryError(f"{name}: shape {a.shape}, expected ({n}, {width})")
            if not np.all(np.isfinite(a)):
                raise TrajectoryError(f"{name}: not finite")
            if name in QUATERNIONS:
                norm = np.linalg.norm(a, axis=1)
                bad = np.flatnonzero(np.abs(norm - 1.0) > 1e-6)
                if bad.size:
                    raise TrajectoryError(
                        f"{name}: knot {bad[0]} has norm {norm[bad[0]]:.9f}, not a unit quaternion"
                    )
                a = quat_normalize(a)
            object.__setattr__(self, name, _ro(a))
        c = np.asarray(self.in_contact)
        if c.shape != (n,) or not np.all((c == 0) | (c == 1)):
            raise TrajectoryError("in_contact: expected N values, each 0 or 1")
        seg = np.asarray(self.segment)
        # below 2**53: every integer is exact as a float, and the cast to int64 is defined
        if seg.shape != (n,) or np.any(seg != np.round(seg)) or np.any((seg < 0) | (seg >= 2**53)):
            raise TrajectoryError("segment: expected N non-negative integers (below 2**53)")
        object.__setattr__(self, "in_contact", _ro(c.astype(bool)))
        object.__setattr__(self, "segment", _ro(seg.astype(np.int64)))
        self._derive()

    def _derive(self) -> None:
        """The precomputed forms of the knots (after a change of them: ``reference.handoff``
        puts back the exact quaternions it was given)."""
        # for sample(): Python lists are cheaper than numpy scalars one at a time
        object.__setattr__(self, "_t_list", self.t_s.tolist())
        object.__setattr__(self, "_contact_list", self.in_contact.tolist())
        object.__setattr__(self, "_segment_list", self.segment.tolist())
        cubics, nlerp = _interval_cubics(self)
        object.__setattr__(self, "_cubics", _ro(cubics))
        object.__setattr__(self, "_nlerp", nlerp)

    def __reduce__(self):
        """Pickled as its knots, the derived forms rebuilt from them (the same values): a
        worker's process gets the same trajectory for a fifth of the bytes."""
        return _from_knots, tuple(getattr(self, name) for name in _KNOTS)

    @property
    def n(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def t0_s(self) -> float:
        return float(self.t_s[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    def knot(self, i: int) -> RefPoint:
        """Knot ``i`` exactly, as a :class:`RefPoint`."""
        vals = {name: getattr(self, name)[i].copy() for name, _ in FIELDS}
        return RefPoint(
            float(self.t_s[i]),
            **vals,
            in_contact=bool(self.in_contact[i]),
            segment=int(self.segment[i]),
        )

    def sample(self, t_s: float) -> RefPoint:
        """The interpolated reference at ``t_s`` (see the module for each field's rule).

        The player calls this at 500 Hz, so the rules are precomputed per interval as one
        cubic in ``u`` for every field side by side (:func:`_interval_cubics`): a sample is a
        (4,) @ (4, W) product, then the quaternions' normalisation (or their slerp proper when
        the interval turns by more than 3.6 deg)."""
        t = self._t_list
        if t_s <= t[0]:
            return self.knot(0)
        if t_s >= t[-1]:
            out = self.knot(self.n - 1)
            for name in RATES:
                getattr(out, name)[:] = 0.0
            out.t_s = t_s
            return out
        i = bisect.bisect_right(t, t_s) - 1
        u = (t_s - t[i]) / (t[i + 1] - t[i])
        row = np.array((1.0, u, u * u, u * u * u)) @ self._cubics[i]
        if self._nlerp[i]:
            q = row[_QUATS].reshape(3, 4)
            q /= np.sqrt((q * q).sum(axis=1))[:, None]
        else:
            for name in QUATERNIONS:
                q = getattr(self, name)
                row[_SLICE[name]] = slerp(q[i], q[i + 1], u)
        return RefPoint(
            t_s,
            *(row[sl] for sl in _FIELD_SLICES),
            in_contact=self._contact_list[i],
            segment=self._segment_list[i],
        )


# The packed row: the positions, their rates (contiguous, for the Hermite step), the other
# linear fields, the quaternions (contiguous, for the slerp).
_PACK_ORDER = (
    "p_W_R", "q_arm", "v_W_R", "dq_arm", "a_W_R", "omega_R", "domega_R", "p_W_E",
    *QUATERNIONS,
)  # fmt: skip
_SLICE: dict[str, slice] = {}
_col = 0
for _name in _PACK_ORDER:
    _width = dict(FIELDS)[_name]
    _SLICE[_name] = slice(_col, _col + _width)
    _col += _width
_FIELD_SLICES = [_SLICE[name] for name, _ in FIELDS]  # in RefPoint's order
_POS, _POS_RATE = slice(0, 5), slice(5, 10)  # [p_W_R, q_arm], [v_W_R, dq_arm]
_QUATS = slice(_col - 12, _col)
assert _SLICE["dq_arm"].stop == 10 and _SLICE["q_W_R"].start == _QUATS.start


def _interval_cubics(tr: Trajectory) -> tuple[np.ndarray, list[bool]]:
    """Per interval ``i``, the coefficients ``C[i]`` (4, W) of ``[1, u, u^2, u^3] @ C[i]``
    giving every field of the packed row at ``u`` in [0, 1]: the Hermite cubic for the
    positions (on their rates), the chord for the linear fields and for the quaternions (their
    far knot on the near side, for the normalised lerp); and whether that lerp is within
    1e-6 rad of the slerp (the knots' quaternions within 3.6 deg, as :func:`slerp`)."""
    x = np.hstack([getattr(tr, name) for name in _PACK_ORDER])
    x0, x1 = x[:-1], x[1:].copy()
    nlerp = np.ones(len(x0), dtype=bool)
    for name in QUATERNIONS:
        sl = _SLICE[name]
        d = np.einsum("ij,ij->i", x0[:, sl], x1[:, sl])
        x1[:, sl] *= np.where(d < 0.0, -1.0, 1.0)[:, None]
        nlerp &= np.abs(d) > 0.9995
    C = np.zeros((len(x0), 4, x.shape[1]))
    C[:, 0] = x0
    C[:, 1] = x1 - x0
    h = np.diff(tr.t_s)[:, None]
    p0, p1 = x0[:, _POS], x1[:, _POS]
    d0, d1 = h * x0[:, _POS_RATE], h * x1[:, _POS_RATE]
    C[:, 1, _POS] = d0
    C[:, 2, _POS] = 3.0 * (p1 - p0) - 2.0 * d0 - d1
    C[:, 3, _POS] = 2.0 * (p0 - p1) + d0 + d1
    return C, nlerp.tolist()


_KNOTS = ("t_s", *(name for name, _ in FIELDS), "in_contact", "segment")


def _from_knots(*arrays: np.ndarray) -> Trajectory:
    """The trajectory of knots that were one (unpickling): no check, no normalisation."""
    tr = object.__new__(Trajectory)
    for name, a in zip(_KNOTS, arrays, strict=True):
        a.flags.writeable = False
        object.__setattr__(tr, name, a)
    tr._derive()
    return tr


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions on the shorter arc, ``u`` in [0, 1]."""
    d = float(q0 @ q1)
    if d < 0.0:  # q1 and -q1 are the same rotation: take the one on the near side
        q1, d = -q1, -d
    if d > 0.9995:  # within 3.6 deg: normalised lerp is within 1e-6 rad and avoids 0/0
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(d)
    s = np.sin(th)
    return (np.sin((1.0 - u) * th) / s) * q0 + (np.sin(u * th) / s) * q1


def _ro(a: np.ndarray) -> np.ndarray:
    """A read-only C-contiguous copy (the compiled sampler is built for C arrays: a column
    slice of a file read into an array is strided, and its copy kept that order)."""
    a = np.array(a, order="C")
    a.flags.writeable = False
    return a


def from_points(points: list[RefPoint]) -> Trajectory:
    """A trajectory from knots given as :class:`RefPoint` (generators and tests)."""
    cols = {name: np.array([getattr(p, name) for p in points]) for name, _ in FIELDS}
    return Trajectory(
        t_s=np.array([p.t_s for p in points]),
        **cols,
        in_contact=np.array([p.in_contact for p in points]),
        segment=np.array([p.segment for p in points]),
    )
