"""The reference player: plays a nominal trajectory on the ``ref`` topic (500 Hz).

A trajectory (from a file, :func:`flightstack.reference.read_trajectory`, or from the
generators) is checked against the nominal model when it is handed over
(:func:`flightstack.reference.check.check_trajectory`: joint limits, quasi-static input
margin) and refused with a :class:`~flightstack.reference.TrajectoryError` if it fails; the
one playing is not touched then. It starts at the next tick (or at ``t_start_s``) and its
first knot plays at that time. After its end the final pose is published with zero rates
(a hover), and :attr:`finished` is true. With nothing to play, nothing is published: the
controller's own stale-``ref`` behaviour (hold) applies.

Each sample is the compiled :func:`~flightstack.reference.sample_kernel.sample_knots` on the
knot array (:func:`~flightstack.reference.handoff.knot_array`, a hand-off file's layout) into
a preallocated row (:meth:`Trajectory.sample` is its tested reference); the ``Reference``
message copies the row's fields.

**Hand-offs.** A trajectory comes as a ``TrajectoryHandoff`` on ``traj/play`` (from the
flight task, which checked it on its worker: the player plays what it is handed). Its file is
read and its digest checked on the player's reader thread (both outside the GIL: 2-10 ms for
a plan, never inside a tick), and it starts at the first run that finds it read (lockstep:
the run that took the message, waiting); several in one run: the last. Each ``ref`` sample
carries the hand-off's ``traj_id``, its time in the trajectory (``t_traj_s``) and whether the
last knot has been played (``finished``): what the flight task and the mission know of the
playing. A trajectory given to the constructor, or to :meth:`play` (tests, tools), is checked
here and plays with ``traj_id`` 0. There are no other inputs, hence no stale ones; the player
is the one publisher of ``ref``.
"""

from __future__ import annotations

import numpy as np

from ..control.kernels import warm_up
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import Event, Reference, TrajectoryHandoff
from ..core.worker import Job, Worker
from ..model.robot_model import RobotModel
from ..reference.check import check_trajectory
from ..reference.generators import MotionLimits
from ..reference.handoff import knot_array, read_knots
from ..reference.sample_kernel import CONTACT_COL, SEGMENT_COL, new_row, sample_knots
from ..reference.trajectory import _FIELD_SLICES, FIELDS, RefPoint, Trajectory, TrajectoryError

READ_TIMEOUT_S = 10.0  # lockstep: a hand-off file that takes longer to read is a fault


class ReferencePlayerTask(Task):
    name = "reference_player"
    inputs = ()
    requests = ("traj/play",)
    outputs = ("ref", "events")

    def __init__(
        self,
        timing: TaskTiming,
        model: RobotModel,
        cfg,
        trajectory: Trajectory | None = None,
        name: str | None = None,
        lockstep: bool = True,
    ):
        super().__init__(timing, name)
        self.model = model
        self.lockstep = lockstep
        # The generators' limits, for whoever builds take-offs and landings to play here.
        self.limits = MotionLimits.from_config(cfg.reference)
        self.sample_hz = float(cfg.reference.sample_hz)
        self.trajectory: Trajectory | None = None  # given to play(); None for a hand-off
        self.knots: np.ndarray | None = None  # what plays: handoff.knot_array's layout
        self.t_start_s: float | None = None
        # (knots, start time or None, traj_id, the Trajectory given or None)
        self._pending: tuple[np.ndarray, float | None, int, Trajectory | None] | None = None
        self._reading: tuple[TrajectoryHandoff, Job] | None = None  # a hand-off's file
        self._reader: Worker | None = None  # made at the first hand-off
        self.traj_id = 0  # of the trajectory playing
        warm_up()  # the compiled sample, before arming
        self._row = new_row()
        self._views = [self._row[sl] for sl in _FIELD_SLICES]  # in FIELDS order
        self._last_msg: Reference | None = None
        self._last_t = 0.0  # trajectory time of the last sample
        self._t_end = 0.0  # of the knots playing
        if trajectory is not None:
            self.play(trajectory)

    def setup(self, bus: TaskBus) -> None:
        self.q_play = bus.queue("traj/play", 4, TrajectoryHandoff)
        self.pub_ref = bus.publisher("ref", Reference)
        self.pub_event = bus.publisher("events", Event)

    def shutdown(self) -> None:
        if self._reader is not None:
            self._reader.stop()
            self._reader = None
        super().shutdown()

    def play(self, trajectory: Trajectory, t_start_s: float | None = None) -> None:
        """Queue ``trajectory`` to start at ``t_start_s`` (None: the next tick)."""
        self.check(trajectory)
        self.queue(trajectory, t_start_s)

    def check(self, trajectory: Trajectory) -> None:
        """Raise TrajectoryError if ``trajectory`` may not be played (the checks of
        :meth:`play`; pure, milliseconds for a long one: callers may run it in a worker)."""
        problems = check_trajectory(self.model, trajectory)
        if problems:
            raise TrajectoryError("trajectory refused: " + "; ".join(problems))

    def queue(
        self, trajectory: Trajectory, t_start_s: float | None = None, traj_id: int = 0
    ) -> None:
        """:meth:`play` for a trajectory that passed :meth:`check`."""
        self._pending = (knot_array(trajectory), t_start_s, traj_id, trajectory)

    @property
    def last(self) -> RefPoint | None:
        """The sample last played (its own copy), or None before the first."""
        return ref_point(self._last_msg)

    @property
    def finished(self) -> bool:
        """True once the current trajectory's last knot has been played (or none is loaded)."""
        if self.knots is None or self._last_msg is None:
            return self.knots is None
        return self._last_t >= self._t_end

    def has_played(self, trajectory: Trajectory) -> bool:
        """True once ``trajectory`` (the object handed to :meth:`play`) started and its last
        knot has been played, and nothing else is queued."""
        return self._pending is None and self.trajectory is trajectory and self.finished

    def step(self, t_s: float) -> None:
        self._take_handoffs(t_s)
        if self._pending is not None and (self._pending[1] is None or t_s >= self._pending[1]):
            self.knots, start, self.traj_id, self.trajectory = self._pending
            self.t_start_s = t_s if start is None else start
            self._pending = None
            self._t0 = float(self.knots[0, 0])
            self._t_end = float(self.knots[-1, 0])
            self.pub_event.publish(
                Event(
                    t_s,
                    t_s,
                    severity=Event.INFO,
                    source=self.name,
                    text=f"playing {self._t_end - self._t0:.2f} s",
                )
            )
        if self.knots is None:
            return
        K = self.knots
        t = t_s - self.t_start_s + self._t0
        k = sample_knots(K, t, self._row)
        self._last_t = self._t0 if t <= self._t0 else t  # as Trajectory.sample's t_s
        v = self._views
        msg = Reference(
            t_s,
            t_s,
            p_W_R=v[0],
            v_W_R=v[1],
            a_W_R=v[2],
            q_W_R=v[3],
            omega_R=v[4],
            domega_R=v[5],
            q_arm=v[6],
            dq_arm=v[7],
            p_W_E=v[8],
            q_W_E=v[9],
            q_W_I=v[10],
            in_contact=bool(K[k, CONTACT_COL] != 0.0),
            segment=int(K[k, SEGMENT_COL]),
            traj_id=self.traj_id,
            t_traj_s=self._last_t,
            finished=self._last_t >= self._t_end,
        )
        self._last_msg = msg
        self.pub_ref.publish(msg)

    def _take_handoffs(self, t_s: float) -> None:
        """Read the newest hand-off's file on the reader thread (the read and the digest free
        the GIL); queue it at the first run that finds it read (lockstep: this run, waiting)."""
        for h in self.q_play.drain():  # several: the last (an older read is dropped)
            if self._reader is None:
                self._reader = Worker(f"{self.name}-read")
            self._reading = (h, self._reader.submit("read hand-off", read_knots, h))
        if self._reading is None:
            return
        h, job = self._reading
        if self.lockstep:
            self.wait_s += job.wait_lockstep(READ_TIMEOUT_S, f"{self.name}: reading a hand-off")
        if not job.done:
            return
        self._reading = None
        try:
            self._pending = (job.result(), None, h.traj_id, None)
        except TrajectoryError as e:
            self.pub_event.publish(
                Event(t_s, t_s, severity=Event.ERROR, source=self.name,
                      text=f"hand-off {h.traj_id:#x} refused: {e}"[:96])
            )  # fmt: skip


def ref_point(msg: Reference | None) -> RefPoint | None:
    """The sample of a ``ref`` message as a :class:`RefPoint` (its own copy; ``t_s`` the
    trajectory's time), or None: what the readers of ``ref`` hold a pose with."""
    if msg is None:
        return None
    vals = {name: getattr(msg, name).copy() for name, _ in FIELDS}
    return RefPoint(msg.t_traj_s, **vals, in_contact=msg.in_contact, segment=msg.segment)
