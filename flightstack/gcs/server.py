"""The ground-station link: one non-blocking UDP socket speaking MAVLink 2.

Each run of the GCS task calls :meth:`GcsServer.poll` (read at most
``max_datagrams_per_step``, answer) and :meth:`GcsServer.send_due` (telemetry due, a few values
of a pending parameter list); nothing waits on the network. Telemetry and answers go to the
configured remote and every live peer; with a key every packet must be signed (the key changes
only while disarmed); PARAM_SET is checked by the store; a resent command is acknowledged, not
run twice. Details: docs/operations.md, "The ground-station server".
"""

from __future__ import annotations

import logging
import socket
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from ..config.gcs import GcsConfig, is_loopback, unsigned_lan_refusal
from ..core.msgs import Event
from . import telemetry as tm
from .commands import CommandRefused, OperatorCommand, from_command_long
from .mavlink import mavlink as mv
from .param_table import ParamEntry, ParamTable
from .params import ParameterError, ParameterStore
from .signing import BAD_SIGNATURE, OK, UNSIGNED, SignatureVerifier, mavlink_timestamp

Address = tuple[str, int]
DATAGRAM_BYTES = 1400  # below a 1500-byte Ethernet MTU with IP and UDP headers
log = logging.getLogger(__name__)


class KeyChangeRefused(RuntimeError):
    """The signing key cannot change while the vehicle is armed."""


class UnsignedLanRefused(ValueError):
    """A non-loopback bind address without a signing key and without the explicit opt-in."""


class GcsServer:
    """The MAVLink 2 endpoint of the vehicle (see the module docstring)."""

    def __init__(
        self,
        cfg: GcsConfig,
        store: ParameterStore,
        key: bytes | None,
        on_command: Callable[[OperatorCommand], int] | None = None,
        wall: Callable[[], float] = time.time,
    ):
        self.cfg = cfg
        self.params = ParamTable(store, cfg.parameters)
        # Set by the task: carries a command out, returns the MAV_RESULT.
        self.on_command = on_command or (lambda cmd: mv.MAV_RESULT_TEMPORARILY_REJECTED)
        self.wall = wall
        self._check_unsigned_bind(key)  # before any socket exists
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setblocking(False)
            self.sock.bind((cfg.link.bind_host, cfg.link.bind_port))
        except OSError:
            self.sock.close()
            raise
        self.tx = mv.MAVLink(None, srcSystem=cfg.system_id, srcComponent=cfg.component_id)
        self.rx = self._parser()
        self.remote: Address | None = (
            (cfg.link.remote_host, cfg.link.remote_port) if cfg.link.remote_port else None
        )
        self.peers: dict[Address, float] = {}
        self.counters = tm.LinkCounters()
        self.verifier: SignatureVerifier | None = None
        self.key_changes_refused = 0
        self._allow_unsigned = set(cfg.signing.allow_unsigned)
        self._set_key(key)
        self._param_queue: deque[int] = deque()
        self._recent: dict[tuple[int, int, int], tuple[float, tuple, int]] = {}
        self._cmd_seq = 0
        self._armed = False
        self._t_s = 0.0
        self._boot_s: float | None = None
        self._chunk_id = 0
        self._tokens = cfg.telemetry.statustext_per_s
        self._t_tokens = 0.0
        r = cfg.telemetry
        self._streams = {
            "heartbeat": [r.heartbeat_hz, -1.0],
            "sys_status": [r.sys_status_hz, -1.0],
            "attitude": [r.attitude_hz, -1.0],
            "local_position": [r.local_position_hz, -1.0],
            "battery": [r.battery_hz, -1.0],
            "propellers": [r.propellers_hz, -1.0],
            "probe": [r.probe_hz, -1.0],
            "probe_named": [r.probe_named_hz, -1.0],
        }
        self.events_out: list[Event] = []  # for the bus (the task publishes them)
        # Period of the caller's runs: streams start one run apart, so that they seldom all
        # fall due in the same run (which would be one long run instead of several short).
        self.phase_step_s = 0.0

    # ---- key --------------------------------------------------------------------------------

    @property
    def address(self) -> Address:
        return self.sock.getsockname()

    @property
    def signing(self) -> bool:
        return self.verifier is not None

    def set_key(self, key: bytes | None, armed: bool) -> None:
        """Replace the signing key (None: no signing); refused while armed, and None refused
        on a non-loopback address unless ``link.allow_unsigned_lan``."""
        if armed:
            self.key_changes_refused += 1
            raise KeyChangeRefused("the signing key cannot change while armed")
        self._check_unsigned_bind(key)
        self._set_key(key)

    def _check_unsigned_bind(self, key: bytes | None) -> None:
        link = self.cfg.link
        if key is not None or is_loopback(link.bind_host):
            return
        if not link.allow_unsigned_lan:
            raise UnsignedLanRefused(unsigned_lan_refusal(link, signed=False))
        log.warning(
            "ground-station link on %s:%d without signing (gcs.link.allow_unsigned_lan): "
            "anyone on that network can command the vehicle",
            link.bind_host,
            link.bind_port,
        )

    def _set_key(self, key: bytes | None) -> None:
        s = self.tx.signing
        if key is None:
            self.verifier = None
            s.secret_key, s.sign_outgoing = None, False
            return
        if len(key) != 32:
            raise ValueError("a MAVLink signing key has 32 bytes")
        old = self.verifier
        self.verifier = SignatureVerifier(key, self.cfg.signing.new_stream_window_s)
        if old is not None:  # keep the replay state and the counts across a key change
            self.verifier.streams, self.verifier.counts = old.streams, old.counts
            self.verifier.newest = old.newest
        s.secret_key, s.sign_outgoing, s.link_id = key, True, self.cfg.signing.link_id
        s.timestamp = max(s.timestamp, mavlink_timestamp(self.wall()))

    # ---- receiving --------------------------------------------------------------------------

    @staticmethod
    def _parser():
        p = mv.MAVLink(None)
        p.robust_parsing = True
        return p

    def poll(self, view: tm.VehicleView) -> None:
        """Read and answer what arrived (at most ``max_datagrams_per_step`` datagrams)."""
        self._t_s = view.t_s
        if self._boot_s is None:
            self._boot_s = view.t_s
        self._armed = view.armed
        for _ in range(self.cfg.link.max_datagrams_per_step):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.counters.rx_bad += 1  # e.g. an ICMP error reported on the socket
                continue
            self.counters.rx_datagrams += 1
            msgs = self.rx.parse_buffer(data) or []
            if self.rx.buf_len() > 0:  # a datagram ended inside a packet: never splice two
                self.counters.rx_bad += 1
                self.rx = self._parser()
            for m in msgs:
                self._handle(m, addr)
        self._expire_peers()

    def _handle(self, m, addr: Address) -> None:
        c = self.counters
        kind = m.get_type()
        # UNKNOWN_<id>: a message id outside the dialect, whose CRC cannot be checked (no
        # CRC_EXTRA): most often a corrupted id; never a sender to learn.
        if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
            c.rx_bad += 1
            return
        c.rx_messages += 1
        if self.verifier is not None:
            verdict = self.verifier.check(
                m.get_msgbuf(), m.get_srcSystem(), m.get_srcComponent(), self.wall()
            )
            if verdict != OK and not (verdict == UNSIGNED and kind in self._allow_unsigned):
                if verdict == UNSIGNED:
                    c.unsigned += 1
                elif verdict == BAD_SIGNATURE:
                    c.bad_signature += 1
                else:  # REPLAYED or STALE
                    c.replayed += 1
                return
            s = self.tx.signing
            s.timestamp = max(s.timestamp, self.verifier.newest)
        self._learn_peer(addr)
        handler = _HANDLERS.get(kind)
        if handler is None:
            c.ignored += 1
            return
        if kind != "HEARTBEAT" and not self._for_us(m):
            return
        handler(self, m)

    def _for_us(self, m) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self.cfg.system_id) and tc in (0, self.cfg.component_id)

    def _learn_peer(self, addr: Address) -> None:
        now = time.monotonic()
        if addr not in self.peers and len(self.peers) >= self.cfg.link.max_peers:
            oldest = min(self.peers, key=self.peers.__getitem__)
            del self.peers[oldest]
        self.peers[addr] = now

    def _expire_peers(self) -> None:
        limit = time.monotonic() - self.cfg.link.peer_timeout_s
        for a in [a for a, t in self.peers.items() if t < limit]:
            del self.peers[a]

    # ---- handlers ---------------------------------------------------------------------------

    def _on_heartbeat(self, m) -> None:
        pass  # the peer is learnt; nothing else to do

    def _on_param_request_list(self, m) -> None:
        self._param_queue = deque(range(len(self.params)))

    def _on_param_request_read(self, m) -> None:
        if m.param_index >= 0:
            entry = self.params.entries[m.param_index] if m.param_index < len(self.params) else None
        else:
            entry = self.params.by_name.get(m.param_id)
        if entry is not None:
            self._send([self._param_value(entry)])

    def _on_param_set(self, m) -> None:
        entry = self.params.by_name.get(m.param_id)
        if entry is None:
            self.counters.param_refused += 1
            self._event(Event.WARNING, f"no parameter {m.param_id}")
            return
        value = float(m.param_value)
        if entry.mav_type == mv.MAV_PARAM_TYPE_REAL32:
            value = float(str(np.float32(value)))  # 0.8 as sent, not float32's 0.800000011
        try:
            v = self.params.store.set(entry.path, value, self._t_s)
        except ParameterError as e:
            self.counters.param_refused += 1
            self._event(Event.WARNING, f"{entry.name} refused: {_after_path(str(e), entry.path)}")
        else:
            self._event(Event.INFO, f"{entry.name} = {v:g} {entry.spec.unit}".rstrip(" -"))
        self._send([self._param_value(entry)])

    def _on_command_long(self, m) -> None:
        c = self.counters
        c.commands += 1
        key = (m.get_srcSystem(), m.get_srcComponent(), m.command)
        params = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        now = time.monotonic()
        prev = self._recent.get(key)
        if (
            m.confirmation > 0
            and prev is not None
            and now - prev[0] <= self.cfg.command_retry_s
            and prev[1] == params
        ):
            self._ack(m, prev[2])
            return
        result = self._execute(m)
        if result != mv.MAV_RESULT_ACCEPTED:
            c.commands_refused += 1
        self._recent[key] = (now, params, result)
        self._ack(m, result)

    def _execute(self, m) -> int:
        if m.command == mv.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES or (
            m.command == mv.MAV_CMD_REQUEST_MESSAGE
            and m.param1 == mv.MAVLINK_MSG_ID_AUTOPILOT_VERSION  # a float: NaN, inf arrive
        ):
            self._send([self._autopilot_version()])
            return mv.MAV_RESULT_ACCEPTED
        try:
            cmd = from_command_long(m, self._cmd_seq + 1)
        except CommandRefused as e:
            self._event(Event.WARNING, str(e))
            return mv.MAV_RESULT_DENIED
        if cmd is None:
            return mv.MAV_RESULT_UNSUPPORTED
        result = self.on_command(cmd)
        if result == mv.MAV_RESULT_ACCEPTED:
            self._cmd_seq += 1
        return result

    def _on_command_int(self, m) -> None:
        self.counters.commands += 1
        self.counters.commands_refused += 1
        self._ack(m, mv.MAV_RESULT_COMMAND_LONG_ONLY)

    def _on_setup_signing(self, m) -> None:
        key = bytes(m.secret_key)
        if self._armed or self.verifier is None or not any(key):
            self.key_changes_refused += 1
            why = (
                "armed"
                if self._armed
                else ("no key configured" if self.verifier is None else "signing cannot be off")
            )
            self._event(Event.WARNING, f"SETUP_SIGNING refused: {why}")
            return
        self._set_key(key)
        s = self.tx.signing
        s.timestamp = max(s.timestamp, int(m.initial_timestamp))
        self._event(Event.WARNING, "signing key changed by SETUP_SIGNING")

    # ---- sending ----------------------------------------------------------------------------

    def destinations(self) -> list[Address]:
        out = [self.remote] if self.remote is not None else []
        out += [a for a in self.peers if a != self.remote]
        return out

    def _send(self, msgs: list) -> None:
        """Pack and send, several packets per datagram (up to DATAGRAM_BYTES), as autopilots
        do: one system call and one wake-up of each ground station per run, not per message.
        """
        dests = self.destinations()
        if not dests or not msgs:
            return
        c = self.counters
        datagrams, current = [], b""
        for msg in msgs:
            buf = msg.pack(self.tx)
            self.tx.seq = (self.tx.seq + 1) % 256
            c.tx_messages += 1
            if current and len(current) + len(buf) > DATAGRAM_BYTES:
                datagrams.append(current)
                current = b""
            current += buf
        datagrams.append(current)
        for d in dests:
            for dg in datagrams:
                try:
                    self.sock.sendto(dg, d)
                except OSError:  # full buffer, unreachable: telemetry is best effort
                    c.tx_errors += 1
                    continue
                c.tx_bytes += len(dg)
                c.tx_datagrams += 1

    def _ack(self, m, result: int) -> None:
        ack = self.tx.command_ack_encode(
            m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()
        )
        self._send([ack])

    def _param_value(self, e: ParamEntry):
        v = float(self.params.store.get(e.path))
        name = e.name.encode()
        return self.tx.param_value_encode(name, v, e.mav_type, len(self.params), e.index)

    def _autopilot_version(self):
        caps = (
            mv.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mv.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | mv.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        )
        zeros8 = [0] * 8
        return self.tx.autopilot_version_encode(caps, 0, 0, 0, 0, zeros8, zeros8, zeros8, 0, 0, 0)

    def _event(self, severity: int, text: str) -> None:
        self.events_out.append(
            Event(self._t_s, self._t_s, severity=severity, source="gcs", text=text[:96])
        )

    def boot_ms(self, t_s: float) -> int:
        return int(max(0.0, t_s - (self._boot_s or 0.0)) * 1000) & 0xFFFFFFFF

    def send_due(self, view: tm.VehicleView) -> None:
        """The telemetry streams due at ``view.t_s``, and pending parameter values."""
        t = view.t_s
        if self._boot_s is None:
            self._boot_s = t
        out: list = []
        stale = self.cfg.stale_s
        for i, (name, slot) in enumerate(self._streams.items()):
            rate, due = slot
            if rate <= 0.0:
                continue
            if due < 0.0:  # first run: stagger the streams over successive runs
                slot[1] = due = t + i * self.phase_step_s
            if t < due:
                continue
            period = 1.0 / rate
            slot[1] = due + period if t - due < period else t + period
            out.extend(self._stream(name, view, stale))
        n = self.cfg.telemetry.param_values_per_step
        while self._param_queue and n > 0:
            out.append(self._param_value(self.params.entries[self._param_queue.popleft()]))
            n -= 1
        if out:
            self._send(out)

    def _stream(self, name: str, view: tm.VehicleView, stale: float) -> list:
        mav, ms = self.tx, self.boot_ms(view.t_s)
        if name == "heartbeat":
            return [tm.heartbeat(mav, view)]
        if name == "sys_status":
            return [tm.sys_status(mav, view, stale, self.counters)]
        st = view.state
        if name == "attitude":
            return [tm.attitude_quaternion(mav, ms, st)] if view.fresh(st, stale) else []
        if name == "local_position":
            return [tm.local_position_ned(mav, ms, st)] if view.fresh(st, stale) else []
        if name == "battery":
            b = view.battery
            return [tm.battery_status(mav, b)] if view.fresh(b, stale) else []
        if name == "propellers":
            mo = view.motors
            return tm.esc_telemetry(mav, mo) if view.fresh(mo, stale) else []
        ec = view.ec
        if not view.fresh(ec, stale):
            return []
        if name == "probe":
            return [tm.probe_vect(mav, int(view.t_s * 1e6), ec)]
        return tm.probe_named(mav, ms, ec)

    def send_events(self, events: list[Event], t_s: float) -> None:
        """Events as STATUSTEXT, at most ``statustext_per_s`` (token bucket; excess counted)."""
        if not events:
            return
        rate = self.cfg.telemetry.statustext_per_s
        self._tokens = min(max(rate, 1.0), self._tokens + (t_s - self._t_tokens) * rate)
        self._t_tokens = t_s
        out = []
        for e in events:
            if self._tokens < 1.0:
                self.counters.statustext_dropped += 1
                continue
            self._tokens -= 1.0
            self._chunk_id = self._chunk_id % 0xFFFF + 1
            out.extend(tm.statustext(self.tx, e, self._chunk_id))
        self._send(out)

    def close(self) -> None:
        self.sock.close()


def _after_path(text: str, path: str) -> str:
    """An error message without its config path prefix (the MAVLink id is shown instead)."""
    return text[len(path) + 2 :] if text.startswith(path + ": ") else text


_HANDLERS: dict[str, Callable[[GcsServer, object], None]] = {
    "HEARTBEAT": GcsServer._on_heartbeat,
    "PARAM_REQUEST_LIST": GcsServer._on_param_request_list,
    "PARAM_REQUEST_READ": GcsServer._on_param_request_read,
    "PARAM_SET": GcsServer._on_param_set,
    "COMMAND_LONG": GcsServer._on_command_long,
    "COMMAND_INT": GcsServer._on_command_int,
    "SETUP_SIGNING": GcsServer._on_setup_signing,
}
