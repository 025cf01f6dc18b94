"""Trajectories handed from one task to another on the bus (``TrajectoryHandoff``).

The knots go into a file: one ``.npy`` array of float64, one row per knot, the columns
``t_s``, the fields of :data:`~.trajectory.FIELDS` in order, ``in_contact`` (0/1) and
``segment`` (integers below 2**53, exact as float64). A round trip gives back exactly the
same values. The message names the file and carries the 64-bit BLAKE2b digest of its bytes:
a reader refuses a file that is missing, changed or not a trajectory
(:class:`HandoffError`, a :class:`~.trajectory.TrajectoryError`).

:class:`HandoffWriter` writes them (on a worker, never in a tick: 30-60 ms for a 137 s plan
of 13,709 knots, 4 MB) under a directory of its own, by default a new temporary one removed
at exit, once per trajectory object;
:func:`read_knots` returns a message's knot array, checked, without a copy (the player samples
it as it is); :func:`load` the trajectory: the object the publisher attached (same process: no
file read), else the file's.
"""

from __future__ import annotations

import atexit
import hashlib
import io
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..core.msgs import TrajectoryHandoff
from .trajectory import FIELDS, QUATERNIONS, RefPoint, Trajectory, TrajectoryError, _ro

N_COLUMNS = 1 + sum(w for _, w in FIELDS) + 2
PATH_MAX = 160  # TrajectoryHandoff.path


class HandoffError(TrajectoryError):
    """A hand-off whose file cannot be read back as the trajectory it names."""


def knot_array(traj: Trajectory) -> np.ndarray:
    """The file's array for ``traj`` (read-only): one row per knot, the columns above."""
    data = np.empty((traj.n, N_COLUMNS))
    data[:, 0] = traj.t_s
    col = 1
    for name, width in FIELDS:
        data[:, col : col + width] = getattr(traj, name)
        col += width
    data[:, col] = traj.in_contact
    data[:, col + 1] = traj.segment
    data.flags.writeable = False
    return data


def encode(traj: Trajectory) -> bytes:
    """The file's bytes for ``traj``."""
    buf = io.BytesIO()
    np.save(buf, knot_array(traj), allow_pickle=False)
    return buf.getvalue()


def trajectory_of(data: np.ndarray) -> Trajectory:
    """The trajectory of a knot array (:func:`knot_array`'s layout, as :func:`read_knots`
    returns it), checked as every trajectory is (TrajectoryError)."""
    cols, col = {}, 1
    for name, width in FIELDS:
        cols[name] = data[:, col : col + width]
        col += width
    traj = Trajectory(t_s=data[:, 0], **cols, in_contact=data[:, col], segment=data[:, col + 1])
    # The constructor normalised the quaternions again, which moves some by an ulp: the
    # file's own (checked unit within 1e-6 there, each on the w >= 0 side) are the exact ones.
    exact = False
    for name in QUATERNIONS:
        q = cols[name]
        if not np.array_equal(q, getattr(traj, name)) and np.all(q[:, 0] >= 0.0):
            object.__setattr__(traj, name, _ro(q))
            exact = True
    if exact:
        traj._derive()
    return traj


def digest(payload: bytes) -> int:
    return int.from_bytes(hashlib.blake2b(payload, digest_size=8).digest(), "little")


class HandoffWriter:
    """Writes the hand-offs of one issuer (``TrajectoryHandoff.FLIGHT``, ``MISSION``)."""

    def __init__(self, issuer: int, directory: str = ""):
        self.issuer = issuer
        self.directory = directory
        self._dir: Path | None = None
        self.count = 0
        # written once per trajectory object: (the object, kept alive; path; digest)
        self._files: dict[int, tuple[Trajectory, Path, int]] = {}

    def _directory(self) -> Path:
        if self._dir is None:
            if self.directory:
                self._dir = Path(self.directory).resolve()
                self._dir.mkdir(parents=True, exist_ok=True)
            else:
                self._dir = Path(tempfile.mkdtemp(prefix="flightstack-traj-"))
                atexit.register(shutil.rmtree, self._dir, True)
        return self._dir

    def __getstate__(self) -> dict:
        """For a worker's process: the directory made here first (and removed at this
        process's exit), so that both write into it."""
        self._directory()
        return dict(self.__dict__)

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        # the objects are new here: keyed again, so a file written before is not rewritten
        self._files = {id(v[0]): v for v in self._files.values()}

    def next_id(self) -> int:
        """A new id of this issuer (call on the task's thread: the ids follow its order)."""
        self.count += 1
        return self.issuer | (self.count & 0xFFFFFF)

    def prepare(self, traj: Trajectory) -> None:
        """Write ``traj``'s file now (start-up: a plan handed over later costs no write)."""
        self._file(traj, f"start{len(self._files) + 1}")

    def _file(self, traj: Trajectory, name: str) -> tuple[Path, int]:
        known = self._files.get(id(traj))
        if known is not None and known[0] is traj:
            return known[1], known[2]
        payload = encode(traj)
        path = self._directory() / f"traj-{self.issuer >> 24}-{name}.npy"
        if len(str(path).encode()) > PATH_MAX:
            raise HandoffError(f"hand-off path longer than {PATH_MAX} bytes: {path}")
        path.write_bytes(payload)
        self._files[id(traj)] = (traj, path, digest(payload))
        return path, self._files[id(traj)][2]

    def write(self, traj: Trajectory, traj_id: int, land_if_refused: bool = False):
        """The message for ``traj`` (unstamped: the publisher sets the times), its file
        written (once per trajectory object: a plan handed over again is not rewritten) and
        the trajectory attached."""
        path, dig = self._file(traj, f"{traj_id & 0xFFFFFF:06d}")
        msg = TrajectoryHandoff(
            traj_id=traj_id,
            n_knots=traj.n,
            t0_s=traj.t0_s,
            duration_s=traj.duration_s,
            digest=dig,
            land_if_refused=land_if_refused,
            p0_W_R=traj.p_W_R[0],
            q0_W_R=traj.q_W_R[0],
            q0_arm=traj.q_arm[0],
            path=str(path),
        )
        return msg.attach(traj)


def relay(msg: TrajectoryHandoff, traj: Trajectory, t_s: float) -> TrajectoryHandoff:
    """A new message for the same hand-off (its file, id and digest), stamped ``t_s``, with
    ``traj`` attached: to pass on what was handed over (a published message is not
    changed)."""
    out = TrajectoryHandoff.decode(msg.encode())
    out.t_pub_s = out.t_sample_s = t_s
    return out.attach(traj)


def first_knot(msg: TrajectoryHandoff):
    """The first knot's pose as a :class:`~.trajectory.RefPoint` (what a start check needs,
    from the message alone)."""
    return RefPoint(msg.t0_s, p_W_R=msg.p0_W_R.copy(), q_W_R=msg.q0_W_R.copy(),
                    q_arm=msg.q0_arm.copy())  # fmt: skip


def stamped(msg: TrajectoryHandoff, t_s: float) -> TrajectoryHandoff:
    """``msg`` with both times ``t_s`` (its attachment kept)."""
    msg.t_pub_s = msg.t_sample_s = t_s
    return msg


def read_knots(msg: TrajectoryHandoff) -> np.ndarray:
    """The knot array of a hand-off's file (:func:`knot_array`'s, read-only, no copy),
    checked against the message's digest and knot count; HandoffError. For the player: its
    cost is the file read and the digest, both outside the GIL (call it on a thread), then
    microseconds of header parsing."""
    try:
        with open(msg.path, "rb") as f:
            buf = bytearray(os.fstat(f.fileno()).st_size)
            n = f.readinto(buf)
    except OSError as e:
        raise HandoffError(f"hand-off {msg.traj_id:#x}: {e}") from None
    if n != len(buf) or digest(buf) != msg.digest:
        raise HandoffError(f"hand-off {msg.traj_id:#x}: {msg.path} does not match its digest")
    try:
        head = io.BytesIO(bytes(buf[:_HEADER_MAX]))
        version = np.lib.format.read_magic(head)
        read_header = getattr(np.lib.format, f"read_array_header_{version[0]}_{version[1]}")
        shape, fortran, dtype = read_header(head)
    except (ValueError, AttributeError) as e:
        raise HandoffError(f"not a trajectory hand-off file: {e}") from None
    if fortran or dtype != np.float64 or len(shape) != 2 or shape[1] != N_COLUMNS:
        raise HandoffError(f"hand-off array {shape} {dtype}, expected (N, {N_COLUMNS})")
    if shape[0] != msg.n_knots or len(buf) != head.tell() + shape[0] * N_COLUMNS * 8:
        raise HandoffError(f"hand-off {msg.traj_id:#x}: {shape[0]} knots, the message says "
                           f"{msg.n_knots}")  # fmt: skip
    data = np.frombuffer(buf, dtype=np.float64, offset=head.tell()).reshape(shape)
    data.flags.writeable = False
    return data


_HEADER_MAX = 4096  # bytes: np.save's header of a 2-D float64 array is 128


def load(msg: TrajectoryHandoff) -> Trajectory:
    """The trajectory of a hand-off: the attached object, else the file's (read and checked
    by :func:`read_knots`); HandoffError."""
    traj = msg.attached
    if traj is not None:
        return traj
    return trajectory_of(read_knots(msg))
