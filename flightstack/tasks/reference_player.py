"""The reference player: plays a nominal trajectory on the ``ref`` topic (500 Hz).

A trajectory (from a file, :func:`flightstack.reference.read_trajectory`, or from the
generators) is checked against the nominal model when it is handed over
(:func:`flightstack.reference.check.check_trajectory`: joint limits, quasi-static input
margin) and refused with a :class:`~flightstack.reference.TrajectoryError` if it fails; the
one playing is not touched then. It starts at the next tick (or at ``t_start_s``) and its
first knot plays at that time. After its end the final pose is published with zero rates
(a hover), and :attr:`finished` is true. With nothing to play, nothing is published: the
controller's own stale-``ref`` behaviour (hold) applies.

There are no inputs, hence no stale ones. Loading a trajectory is a method call for now; the
flight task (flightstack/tasks/flight.py) is the caller, and the player is the one publisher
of ``ref``.
"""

from __future__ import annotations

from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import Event, Reference
from ..model.robot_model import RobotModel
from ..reference.check import check_trajectory
from ..reference.generators import MotionLimits
from ..reference.trajectory import RefPoint, Trajectory, TrajectoryError


class ReferencePlayerTask(Task):
    name = "reference_player"
    inputs = ()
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
        self._pending: tuple[Trajectory, float | None] | None = None
        self.last: RefPoint | None = None
        if trajectory is not None:
            self.play(trajectory)

    def setup(self, bus: TaskBus) -> None:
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

    def queue(self, trajectory: Trajectory, t_start_s: float | None = None) -> None:
        """:meth:`play` for a trajectory that passed :meth:`check`."""
        self._pending = (trajectory, t_start_s)

    @property
    def finished(self) -> bool:
        """True once the current trajectory's last knot has been played (or none is loaded)."""
        if self.trajectory is None or self.last is None:
            return self.trajectory is None
        return self.last.t_s >= self.trajectory.t_s[-1]

    def has_played(self, trajectory: Trajectory) -> bool:
        """True once ``trajectory`` (the object handed to :meth:`play`) started and its last
        knot has been played, and nothing else is queued."""
        return self._pending is None and self.trajectory is trajectory and self.finished

    def step(self, t_s: float) -> None:
        if self._pending is not None and (self._pending[1] is None or t_s >= self._pending[1]):
            self.trajectory, start = self._pending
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
        p = tr.sample(t_s - self.t_start_s + tr.t0_s)
        self.last = p
        self.pub_ref.publish(
            Reference(
                t_s,
                t_s,
                p_W_R=p.p_W_R,
                v_W_R=p.v_W_R,
                a_W_R=p.a_W_R,
                q_W_R=p.q_W_R,
                omega_R=p.omega_R,
                domega_R=p.domega_R,
                q_arm=p.q_arm,
                dq_arm=p.dq_arm,
                p_W_E=p.p_W_E,
                q_W_E=p.q_W_E,
                q_W_I=p.q_W_I,
                in_contact=p.in_contact,
                segment=p.segment,
            )
        )
