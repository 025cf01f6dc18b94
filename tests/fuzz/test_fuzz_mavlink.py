"""The ground link's MAVLink input, fuzzed through its real UDP socket on 127.0.0.1: corrupted
datagrams are counted in ``rx_bad`` (and reported to the ground station in SYS_STATUS), never
accepted, never raise, and the link keeps answering a valid heartbeat after each of them;
valid packets with arbitrary field values always get their answer."""

from __future__ import annotations

import os
import socket
import time
from dataclasses import replace

import pytest
import yaml
from fuzz_helpers import ROOT, bit_flip, fuzz_settings, mutated_bytes
from hypothesis import example, given
from hypothesis import strategies as st

os.environ["MAVLINK20"] = "1"  # before pymavlink picks its dialect

from flightstack.config.gcs import GcsConfig
from flightstack.config.stack import load_stack
from flightstack.core.validate import from_mapping
from flightstack.gcs import telemetry as tm
from flightstack.gcs.mavlink import mavlink as mv
from flightstack.gcs.params import ParameterStore
from flightstack.gcs.server import GcsServer

GCS = mv.MAVLink(None, srcSystem=255, srcComponent=190)  # the client's encoder


def _pack(msg) -> bytes:
    buf = msg.pack(GCS)
    GCS.seq = (GCS.seq + 1) % 256
    return buf


class Link:
    """The vehicle's server and a ground-station socket, both on 127.0.0.1."""

    def __init__(self) -> None:
        stack = load_stack(ROOT / "config/stack.yaml")
        data = yaml.safe_load((ROOT / "config/stack.yaml").read_text())["gcs"]
        data["link"].update({"bind_host": "127.0.0.1", "bind_port": 0, "remote_port": 0})
        cfg = from_mapping(GcsConfig, data, "gcs")
        cfg = replace(cfg, telemetry=replace(cfg.telemetry, statustext_per_s=1000))
        self.commands: list = []
        self.server = GcsServer(cfg, ParameterStore(stack), None, on_command=self._on_command)
        self.client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client.bind(("127.0.0.1", 0))
        self.client.settimeout(1.0)
        self.t_s = 0.0
        self.rx = mv.MAVLink(None)

    def _on_command(self, cmd) -> int:
        self.commands.append(cmd)
        return mv.MAV_RESULT_ACCEPTED

    def view(self) -> tm.VehicleView:
        self.t_s += 10.0  # every stream is due at each report
        return tm.VehicleView(t_s=self.t_s)

    def send(self, datagram: bytes) -> tm.LinkCounters:
        """Send one datagram and let the server read it; the counters before."""
        c = self.server.counters
        before = replace(c)
        self.client.sendto(datagram, self.server.address)
        deadline = time.monotonic() + 2.0
        while c.rx_datagrams == before.rx_datagrams and time.monotonic() < deadline:
            self.server.poll(self.view())
            time.sleep(0.0005)
        assert c.rx_datagrams == before.rx_datagrams + 1, "the datagram did not arrive"
        return before

    def receive(self, kind: str) -> list:
        """Messages from the server until one of ``kind`` (all of them, in order)."""
        got = []
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            data, _ = self.client.recvfrom(65535)
            for m in self.rx.parse_buffer(data) or []:
                got.append(m)
                if m.get_type() == kind:
                    return got
        raise AssertionError(f"no {kind} from the server: {[m.get_type() for m in got]}")

    def drain(self) -> None:
        self.client.setblocking(False)
        try:
            while True:
                self.client.recvfrom(65535)
        except BlockingIOError:
            pass
        finally:
            self.client.settimeout(1.0)
        self.rx = mv.MAVLink(None)

    def answers_heartbeat(self) -> None:
        """A valid heartbeat is read as one message, and its sender gets the telemetry,
        whose SYS_STATUS reports the undecodable datagrams counted so far."""
        c = self.server.counters
        self.drain()
        before = self.send(_pack(GCS.heartbeat_encode(6, 8, 0, 0, 0)))
        assert (c.rx_messages, c.rx_bad) == (before.rx_messages + 1, before.rx_bad)
        self.server.send_due(self.view())
        got = self.receive("SYS_STATUS")
        assert [m for m in got if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
        assert got[-1].errors_comm == min(0xFFFF, c.rx_bad)

    def close(self) -> None:
        self.client.close()
        self.server.close()


@pytest.fixture(scope="module")
def link():
    lk = Link()
    lk.answers_heartbeat()
    yield lk
    lk.close()


# valid packets of the messages the link serves, as a ground station sends them
VALID = {
    "heartbeat": _pack(GCS.heartbeat_encode(6, 8, 0, 0, 0)),
    "param_request_read": _pack(GCS.param_request_read_encode(1, 1, b"CTL_POS_KP_X", -1)),
    "param_set": _pack(GCS.param_set_encode(1, 1, b"CTL_POS_KP_X", 4.0, 9)),
    "takeoff": _pack(GCS.command_long_encode(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 2.5)),
    "param_request_list": _pack(GCS.param_request_list_encode(1, 1)),
}


def _corrupted_is_bad(link: Link, datagram: bytes) -> None:
    c = link.server.counters
    n_cmd = len(link.commands)
    before = link.send(datagram)
    assert c.rx_bad > before.rx_bad, "a corrupted datagram is counted in rx_bad"
    assert c.rx_messages == before.rx_messages, "nothing of it is accepted"
    assert len(link.commands) == n_cmd
    link.answers_heartbeat()


@fuzz_settings(150)
@given(st.sampled_from(sorted(VALID)).flatmap(lambda k: bit_flip(VALID[k], lo=1)))
@example(bytes([0xFD, 0x09, 0, 0, 0, 0xFF, 0xBE, 0x09, 0, 0]) + VALID["heartbeat"][10:])
def test_a_bit_flip_is_counted_bad_and_the_link_answers_after(link, datagram):
    """A single flipped bit after the magic byte: the CRC, the length or the message id no
    longer match (a flipped id makes an unknown message, whose CRC cannot be checked)."""
    _corrupted_is_bad(link, datagram)


@fuzz_settings(60)
@given(st.sampled_from(sorted(VALID)).flatmap(lambda k: st.tuples(st.just(VALID[k]), st.data())))
def test_a_truncated_packet_is_counted_bad(link, valid_and_data):
    valid, data = valid_and_data
    n = data.draw(st.integers(1, len(valid) - 1), label="kept bytes")
    _corrupted_is_bad(link, valid[:n])


@fuzz_settings(150)
@given(st.binary(min_size=1, max_size=300))
def test_random_datagrams_are_counted_bad(link, datagram):
    _corrupted_is_bad(link, datagram)


@fuzz_settings(150)
@given(
    st.lists(st.sampled_from(sorted(VALID)), min_size=1, max_size=4).flatmap(
        lambda ks: mutated_bytes(b"".join(VALID[k] for k in ks))
    )
)
def test_mutated_datagrams_never_pass_a_changed_command(link, datagram):
    """Several packets in one datagram, mutated: whatever is accepted is one of the packets
    as sent (a whole packet may be duplicated or kept intact), never a changed one."""
    n_cmd = len(link.commands)
    link.send(datagram)
    for cmd in link.commands[n_cmd:]:
        assert (cmd.action, cmd.altitude_m) == (3, 2.5), cmd  # the take-off as sent
    link.answers_heartbeat()


# ---- valid packets with arbitrary fields: the handlers --------------------------------------

any_float = st.floats(width=32)
commands = st.sampled_from((22, 20, 21, 300, 400, 512, 520, 0, 65535))


@fuzz_settings(120)
@given(command=commands, params=st.lists(any_float, min_size=7, max_size=7),
       confirmation=st.integers(0, 255), target=st.sampled_from((0, 1, 2)))  # fmt: skip
@example(command=512, params=[float("nan")] * 7, confirmation=0, target=1)
@example(command=512, params=[float("inf")] * 7, confirmation=0, target=1)
def test_any_command_long_is_acknowledged(link, command, params, confirmation, target):
    c = link.server.counters
    link.drain()
    msg = GCS.command_long_encode(target, 1, command, confirmation, *params)
    before = link.send(_pack(msg))
    assert c.rx_messages == before.rx_messages + 1 and c.rx_bad == before.rx_bad
    if target not in (0, 1):
        assert c.commands == before.commands  # for another vehicle: not ours to answer
        return
    acks = [m for m in link.receive("COMMAND_ACK") if m.get_type() == "COMMAND_ACK"]
    assert acks[-1].command == command and c.commands == before.commands + 1


@fuzz_settings(120)
@given(name=st.binary(max_size=16), value=any_float, kind=st.integers(0, 255),
       index=st.integers(-32768, 32767))  # fmt: skip
def test_any_parameter_request_is_answered_or_ignored(link, name, value, kind, index):
    c = link.server.counters
    link.drain()
    known = name.rstrip(b"\0").decode(errors="replace") in link.server.params.by_name
    before = link.send(_pack(GCS.param_set_encode(1, 1, name, value, kind)))
    assert c.rx_messages == before.rx_messages + 1
    if known:  # the answer is the value in force (the link applies no parameter here)
        assert link.receive("PARAM_VALUE")[-1].param_id == name.rstrip(b"\0").decode()
    else:
        assert c.param_refused == before.param_refused + 1
    link.send(_pack(GCS.param_request_read_encode(1, 1, name, index)))
    if 0 <= index < len(link.server.params) or (index < 0 and known):
        assert link.receive("PARAM_VALUE")
    link.answers_heartbeat()
