"""The reference player: plays a nominal trajectory on the ``ref`` topic (500 Hz).

A trajectory (from a file, :func:`flightstack.reference.read_trajectory`, or from the
generators) is checked against the nominal model when it is handed over
(:func:`flightstack.reference.check.check_trajectory`: joint limits, quasi-static input
margin) and refused with a :class:`~flightstack.reference.TrajectoryError` if it fails; the
one playing is not touched then. It starts at the next tick (or at ``t_start_s``) and its
first knot plays at that time. After its end the final pose is published with zero rates
(a hover), and :attr:`finished` is true. With nothing to play, nothing is published: the
controller's own stale-``ref`` behaviour (hold) applies.

Each sample is the compiled :func:`~flightstack.reference.sample_kernel.sample_packed` into a
preallocated row (:meth:`Trajectory.sample` is its tested reference); the ``Reference``
message copies the row's fields. :attr:`last` (the sample last played, as a
:class:`~flightstack.reference.trajectory.RefPoint`) is built from that message when asked.

**Hand-offs.** A trajectory comes as a ``TrajectoryHandoff`` on ``traj/play`` (from the
flight task, which checked it on its worker: the player plays what it is handed) and is
taken up at the player's next run, its first knot played then; several in one run: the
last. Each ``ref`` sample carries the hand-off's ``traj_id``, its time in the trajectory
(``t_traj_s``) and whether the last knot has been played (``finished``): what the flight
task and the mission know of the playing. A trajectory given to the constructor, or to
:meth:`play` (tests, tools), is checked here and plays with ``traj_id`` 0. There are no
other inputs, hence no stale ones; the player is the one publisher of ``ref``.
"""

from __future__ import annotations

from ..control.kernels import warm_up
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import Event, Reference, TrajectoryHandoff
from ..model.robot_model import RobotModel
from ..reference.check import check_trajectory
from ..reference.generators import MotionLimits
from ..reference.handoff import load
from ..reference.sample_kernel import new_row, sample_packed
from ..reference.trajectory import _FIELD_SLICES, FIELDS, RefPoint, Trajectory, TrajectoryError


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
    ):
        super().__init__(timing, name)
        self.model = model
        # The generators' limits, for whoever builds take-offs and landings to play here.
        self.limits = MotionLimits.from_config(cfg.reference)
        self.sample_hz = float(cfg.reference.sample_hz)
        self.trajectory: Trajectory | None = None
        self.t_start_s: float | None = None
        self._pending: tuple[Trajectory, float | None, int] | None = None
        self.traj_id = 0  # of the trajectory playing
        warm_up()  # the compiled sample, before arming
        self._row = new_row()
        self._views = [self._row[sl] for sl in _FIELD_SLICES]  # in FIELDS order
        self._last_msg: Reference | None = None
        self._last_t = 0.0  # trajectory time of the last sample
        if trajectory is not None:
            self.play(trajectory)

    def setup(self, bus: TaskBus) -> None:
        self.q_play = bus.queue("traj/play", 4, TrajectoryHandoff)
        self.pub_ref = bus.publisher("ref", Reference)
        self.pub_event = bus.publisher("events", Event)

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
        self._pending = (trajectory, t_start_s, traj_id)

    @property
    def last(self) -> RefPoint | None:
        """The sample last played (its own copy), or None before the first."""
        return ref_point(self._last_msg)

    @property
    def finished(self) -> bool:
        """True once the current trajectory's last knot has been played (or none is loaded)."""
        if self.trajectory is None or self._last_msg is None:
            return self.trajectory is None
        return self._last_t >= self.trajectory.t_s[-1]

    def has_played(self, trajectory: Trajectory) -> bool:
        """True once ``trajectory`` (the object handed to :meth:`play`) started and its last
        knot has been played, and nothing else is queued."""
        return self._pending is None and self.trajectory is trajectory and self.finished

    def step(self, t_s: float) -> None:
        for h in self.q_play.drain():
            try:
                self.queue(load(h), None, h.traj_id)
            except TrajectoryError as e:
                self.pub_event.publish(
                    Event(t_s, t_s, severity=Event.ERROR, source=self.name,
                          text=f"hand-off {h.traj_id:#x} refused: {e}"[:96])
                )  # fmt: skip
        if self._pending is not None and (self._pending[1] is None or t_s >= self._pending[1]):
            self.trajectory, start, self.traj_id = self._pending
            self.t_start_s = t_s if start is None else start
            self._pending = None
            self.pub_event.publish(
                Event(
                    t_s,
                    t_s,
                    severity=Event.INFO,
                    source=self.name,
                    text=f"playing {self.trajectory.duration_s:.2f} s",
                )
            )
        if self.trajectory is None:
            return
        tr = self.trajectory
        t = t_s - self.t_start_s + tr.t0_s
        k = sample_packed(tr.t_s, tr._cubics, tr._packed, tr._nlerp_f, t, self._row)
        self._last_t = tr.t0_s if t <= tr.t0_s else t  # as Trajectory.sample's t_s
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
            in_contact=tr._contact_list[k],
            segment=tr._segment_list[k],
            traj_id=self.traj_id,
            t_traj_s=self._last_t,
            finished=self._last_t >= tr._t_list[-1],
        )
        self._last_msg = msg
        self.pub_ref.publish(msg)


def ref_point(msg: Reference | None) -> RefPoint | None:
    """The sample of a ``ref`` message as a :class:`RefPoint` (its own copy; ``t_s`` the
    trajectory's time), or None: what the readers of ``ref`` hold a pose with."""
    if msg is None:
        return None
    vals = {name: getattr(msg, name).copy() for name, _ in FIELDS}
    return RefPoint(msg.t_traj_s, **vals, in_contact=msg.in_contact, segment=msg.segment)
