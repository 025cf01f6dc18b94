"""The ground-station task: MAVLink 2 telemetry, parameters and commands over UDP.

Interface. Like the logger, the link *observes* topics that may or may not exist in a build
(there is no estimator or mission in every daemon): it reads them when present and reports
them unhealthy or absent otherwise, so they are not declared ``inputs`` (which the executive
requires to have publishers). It reads the bus it is given (``ctx.bus``):

- latest of ``imu``, ``state``, ``mission``, ``battery``, ``motors/state``, ``ec/features``,
  ``wrench``, ``health/executive``; a queue of ``health`` (every component's report) and of
  ``events`` (forwarded as STATUSTEXT);

and declares its outputs: ``events`` (what the link did: parameter changes, refusals),
``health`` (component ``gcs``), ``mission/cmd`` (:mod:`flightstack.gcs.commands`),
``flight/cmd`` and ``params/set``; and reads the flight sequence's state on ``flight``.

Where commands go, in this order: to a running mission (someone publishes ``mission``) on
``mission/cmd``; else, if a flight task runs in this daemon (``tasks.flight``), on
``flight/cmd``, with the phase rules of :mod:`flightstack.gcs.flight_link` deciding the
COMMAND_ACK from the phase the flight task last published (the sequence may still refuse a
take-off whose inputs are not ready: it says so in an event, forwarded as STATUSTEXT); else
TEMPORARILY_REJECTED with an event saying why. While the flight sequence's motors are on,
the vehicle counts as armed (HEARTBEAT, and no signing key change).

Parameters: a PARAM_SET accepted (range, and the checks of :mod:`flightstack.gcs.live`) goes
out on ``params/set`` in the same run; the tasks that apply it take it at their next run.

Each run reads the socket without blocking, answers, and sends the telemetry that is due: the
cost is this task's execution time in ``health/task/gcs``.
"""

from __future__ import annotations

from ..config.gcs import GcsConfig
from ..config.inspection import load_checked_calibration
from ..control.flight_sequence import MOTORS_ON, Phase
from ..core.bus import Bus
from ..core.executive import Task, TaskBus, TaskTiming
from ..core.msgs import ComponentHealth, Event, FlightCommand, FlightStatus, ParameterUpdate
from ..gcs.commands import TOPIC as COMMAND_TOPIC
from ..gcs.commands import OperatorCommand, bus_message_class
from ..gcs.flight_link import flight_request
from ..gcs.live import LiveParameters
from ..gcs.mavlink import mavlink as mv
from ..gcs.server import GcsServer, KeyChangeRefused
from ..gcs.signing import KeyFileError, load_key
from ..gcs.telemetry import VehicleView
from .logger import shared_parameters

LATEST = {
    "imu": "imu",
    "state": "state",
    "mission": "mission",
    "battery": "battery",
    "motors": "motors/state",
    "ec": "ec/features",
    "wrench": "wrench",
    "executive": "health/executive",
}
REFUSALS = 1  # health flag: packets or commands were refused in the last period


class GcsTask(Task):
    name = "gcs"
    inputs = ()  # observes the topics of LATEST, `health` and `events` (module docstring)
    requests = ("flight",)
    shutdown_last = True  # after the others: their last events still reach the operator

    def __init__(
        self,
        timing: TaskTiming,
        server: GcsServer,
        bus: Bus,
        key_file: str = "",
        health_period_s: float = 1.0,
        hover_height_m: float | None = None,
        name: str | None = None,
    ):
        """``hover_height_m``: a flight task runs in this daemon, its ``flight.hover_height_m``
        (commands go to it while no mission runs); None: none runs."""
        super().__init__(timing, name)
        self.server = server
        self.hover_height_m = hover_height_m
        self.bus = bus
        self.key_file = key_file
        self.health_period_s = health_period_s
        self.cmd_cls = bus_message_class()
        self.outputs = ("events", "health", "flight/cmd", "params/set") + (
            (COMMAND_TOPIC,) if self.cmd_cls else ()
        )
        self.view = VehicleView()
        self.commands: list[OperatorCommand] = []  # accepted, for tools and tests
        self.live: LiveParameters | None = None  # what applies the parameters (factory)
        self._reload = False
        self._next_health = 0.0
        self._refused_mark = 0
        self._flight_seq = 0
        self._param_seq = 0
        server.on_command = self._on_command
        server.phase_step_s = 1.0 / timing.rate_hz

    def setup(self, bus: TaskBus) -> None:
        self.pub_events = bus.publisher("events", Event)
        self.pub_health = bus.publisher("health", ComponentHealth)
        self.pub_cmd = bus.publisher(COMMAND_TOPIC, self.cmd_cls) if self.cmd_cls else None
        self.pub_flight = bus.publisher("flight/cmd", FlightCommand)
        self.pub_params = bus.publisher("params/set", ParameterUpdate)
        self.sub_flight = bus.latest("flight", FlightStatus)
        self.subs = {k: self.bus.latest(t) for k, t in LATEST.items()}
        self.q_health = self.bus.queue("health", 64)
        self.q_events = self.bus.queue("events", 64)

    def request_key_reload(self) -> None:
        """Re-read the key file at the next run (e.g. from a SIGHUP handler)."""
        self._reload = True

    def step(self, t_s: float) -> None:
        v = self.view
        v.t_s = t_s
        for k, sub in self.subs.items():
            setattr(v, k, sub.get())
        for h in self.q_health.drain():
            v.components[h.component] = h
        v.refresh()
        if self.hover_height_m is not None and self._flight_phase() in MOTORS_ON:
            v.armed = True
        if self._reload:
            self._reload = False
            self._reload_key()
        srv = self.server
        srv.poll(v)
        self._publish_params(t_s)
        srv.send_due(v)
        srv.send_events(self.q_events.drain(), t_s)
        for e in srv.events_out:
            self.pub_events.publish(e)
        srv.events_out.clear()
        if t_s >= self._next_health:
            self._next_health = t_s + self.health_period_s
            self._report(t_s)

    def _flight_phase(self) -> Phase:
        f = self.sub_flight.get()
        return Phase(f.phase) if f is not None else Phase.IDLE

    def _publish_params(self, t_s: float) -> None:
        """The parameters accepted in this run, on ``params/set``, in the order set."""
        live = self.live
        if live is None or not live.outbox:
            return
        for path, value in live.outbox:
            self._param_seq += 1
            self.pub_params.publish(
                ParameterUpdate(t_s, t_s, path=path, value=float(value), seq=self._param_seq)
            )
        live.outbox.clear()

    def _on_command(self, cmd: OperatorCommand) -> int:
        if self.pub_cmd is not None and self.bus.has_publisher("mission"):
            return self._to_mission(cmd)
        if self.hover_height_m is not None:
            return self._to_flight(cmd)
        why = "no mission command message" if self.pub_cmd is None else "no mission running"
        self._event(Event.WARNING, f"{cmd.name} not carried out: {why}")
        return mv.MAV_RESULT_TEMPORARILY_REJECTED

    def _to_mission(self, cmd: OperatorCommand) -> int:
        t = self.view.t_s
        self.pub_cmd.publish(
            self.cmd_cls(
                t,
                t,
                action=cmd.action,
                seq=cmd.seq,
                altitude_m=cmd.altitude_m,
                force=cmd.force,
                source=cmd.source,
            )
        )
        self.commands.append(cmd)
        self._event(Event.INFO, f"{cmd.name} from {cmd.source}")
        return mv.MAV_RESULT_ACCEPTED

    def _to_flight(self, cmd: OperatorCommand) -> int:
        request, result, text = flight_request(cmd, self._flight_phase(), self.hover_height_m)
        if request is not None:
            self._flight_seq += 1
            t = self.view.t_s
            self.pub_flight.publish(
                FlightCommand(t, t, action=int(request), seq=self._flight_seq, source=cmd.source)
            )
        accepted = result == mv.MAV_RESULT_ACCEPTED
        if accepted:
            self.commands.append(cmd)
        self._event(Event.INFO if accepted else Event.WARNING, f"{text} ({cmd.source})")
        return result

    def _reload_key(self) -> None:
        try:
            key = load_key(self.key_file) if self.key_file else None
            self.server.set_key(key, self.view.armed)
        except (KeyFileError, KeyChangeRefused) as e:
            self._event(Event.WARNING, f"key not changed: {e}")
        else:
            self._event(Event.WARNING, "signing key reloaded" if key else "signing off")

    def _event(self, severity: int, text: str) -> None:
        t = self.view.t_s
        self.pub_events.publish(Event(t, t, severity=severity, source="gcs", text=text[:96]))

    def _report(self, t_s: float) -> None:
        c = self.server.counters
        refused = c.unsigned + c.bad_signature + c.replayed + c.param_refused
        flags = REFUSALS if refused > self._refused_mark else 0
        self._refused_mark = refused
        text = (
            f"{len(self.server.destinations())} dest, {'signed' if self.server.signing else 'open'}"
            f", refused {c.unsigned}/{c.bad_signature}/{c.replayed} u/s/r"
        )
        self.pub_health.publish(
            ComponentHealth(
                t_s,
                t_s,
                component="gcs",
                level=ComponentHealth.DEGRADED if flags else ComponentHealth.OK,
                flags=flags,
                rate_hz=0.0,
                errors=refused + c.rx_bad,
                text=text[:64],
            )
        )

    def shutdown(self) -> None:
        """The events published since the last run (the other tasks stopping: they shut down
        first) as STATUSTEXT, then the socket is closed."""
        try:
            if hasattr(self, "q_events"):  # set up (not a start-up that failed before)
                self.server.send_events(self.q_events.drain(), self.view.t_s)
        except OSError:
            pass  # the network is gone: nothing to tell anyone
        finally:
            self.server.close()


def build_server(cfg: GcsConfig, store) -> GcsServer:
    """The link of a daemon: key file checked (refused if others can read it), socket bound."""
    key = load_key(cfg.signing.key_file) if cfg.signing.key_file else None
    return GcsServer(cfg, store, key)


def make_gcs_task(ctx, timing: TaskTiming) -> GcsTask:
    """Factory for ``app.TASK_FACTORIES['gcs']`` (needs ``ctx.bus``).

    The parameters the tasks of this daemon apply become live here (:mod:`flightstack.gcs.
    live`): the control gains if a ``controller`` (and ``arm_control``) runs, the EC
    thresholds if the ``ec`` task does (checked against the calibration file it loads); the
    others stay read-only.
    """
    cfg: GcsConfig = ctx.cfg.gcs
    tasks = ctx.cfg.tasks
    store = shared_parameters(ctx)
    name = f"ground-station link (udp {cfg.link.bind_host}:{cfg.link.bind_port})"
    server = ctx._driver(name, lambda: build_server(cfg, store))
    hover = ctx.cfg.flight.hover_height_m if "flight" in tasks else None
    task = GcsTask(timing, server, ctx.bus, cfg.signing.key_file, hover_height_m=hover)
    live = LiveParameters(store, ctx.cfg)
    if "controller" in tasks or "arm_control" in tasks:
        live.model = ctx.model()
        live.control("controller" in tasks, "arm_control" in tasks)
    if "ec" in tasks:
        insp = ctx.cfg.inspection
        live.inspection(load_checked_calibration(insp.calibration_file, insp))
    task.live = live
    return task
