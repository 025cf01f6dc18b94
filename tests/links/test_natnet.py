"""NatNet: the MoCap emulator and client over loopback UDP, and the ``natnet`` package's parser."""

from __future__ import annotations

import math
import struct
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_sim.devices.natnet import NatNetConfig, NatNetServer, NatNetUdpServer
from flightstack.drivers.natnet import (
    DRIFT_ALLOWANCE,
    NatNetClient,
    NatNetClientConfig,
    NatNetError,
    NatNetFormatError,
    parse_frame,
)

Q = (math.cos(0.3), 0.0, 0.0, math.sin(0.3))  # [w, x, y, z], 0.6 rad about z


def wait_poses(client: NatNetClient, n: int, timeout_s: float = 1.0) -> list:
    poses: list = []
    t_end = time.monotonic() + timeout_s
    while len(poses) < n and time.monotonic() < t_end:
        poses += client.poll(time.monotonic())
        time.sleep(0.001)
    return poses


def test_frames_over_loopback_udp() -> None:
    client = NatNetClient(NatNetClientConfig(port=0))
    server = NatNetServer(NatNetConfig(rate_hz=100.0, latency_s=0.004))
    udp = NatNetUdpServer(server, client.address)
    try:
        server.set_body_pose("othex", (1.0, -2.0, 1.5), Q)
        server.set_body_pose("ee", (1.4, -2.0, 1.2), (1.0, 0.0, 0.0, 0.0), tracking_valid=False)
        t = 10.0
        for k in range(5):
            udp.service(t + k * 0.01)
        poses = wait_poses(client, 10)
        assert len(poses) == 10 and client.frames == 5
        othex = [p for p in poses if p.name == "othex"]
        assert [p.frame_number for p in othex] == [0, 1, 2, 3, 4]
        assert othex[0].p_W_m == pytest.approx((1.0, -2.0, 1.5))
        assert othex[0].q_wxyz == pytest.approx(Q, abs=1e-7)
        assert othex[0].tracking_valid
        ee = [p for p in poses if p.name == "ee"]
        assert not ee[0].tracking_valid
        arrival = othex[-1].t_capture_s + 0.004
        assert time.monotonic() - arrival < 0.5  # capture = arrival - server latency
    finally:
        udp.close()
        client.close()


def test_connect_and_model_definitions_parse_with_the_natnet_package() -> None:
    natnet = pytest.importorskip("natnet")
    from natnet.data_descriptions import DataDescriptions
    from natnet.data_frame import DataFrame
    from natnet.packet_buffer import PacketBuffer
    from natnet.server_info import ServerInfo
    from natnet.version import Version

    server = NatNetServer()
    udp = NatNetUdpServer(server, None)
    client = NatNetClient(NatNetClientConfig(port=0))
    try:
        client.connect(udp.command_address)
        time.sleep(0.01)
        udp.service(0.0)  # answers the connect and streams to the new client
        time.sleep(0.01)
        client.poll(0.0)
        info = ServerInfo.read_from_buffer(PacketBuffer(client.server_info), None)
        assert info.nat_net_protocol_version == Version(3, 0, 0, 0)
        assert client.frames == 1  # the frame sent at the same service call
    finally:
        udp.close()
        client.close()
    v3 = Version(3, 0)
    server.set_body_pose("othex", (0.5, 0.25, 1.0), Q, mean_error_m=0.0003)
    frame = DataFrame.read_from_buffer(PacketBuffer(server.frame(1.0)[4:]), v3)
    body = frame.rigid_bodies[0]
    assert body.id_num == 1 and body.tracking_valid
    assert body.pos == pytest.approx((0.5, 0.25, 1.0))
    assert body.rot == pytest.approx((Q[1], Q[2], Q[3], Q[0]), abs=1e-7)  # qx qy qz qw
    assert body.marker_error == pytest.approx(0.0003)
    assert frame.suffix.timestamp == pytest.approx(1.0 - server.config.latency_s)
    descs = DataDescriptions.read_from_buffer(PacketBuffer(server.model_definitions()[4:]), v3)
    assert [d.name for d in descs.rigid_bodies] == ["othex", "ee"]
    assert natnet is not None


def test_client_refuses_multicast_and_non_loopback() -> None:
    with pytest.raises(NatNetError):
        NatNetClient(NatNetClientConfig(port=0, host="239.255.42.99"))
    with pytest.raises(NatNetError):
        NatNetClient(NatNetClientConfig(port=0, host="10.0.0.1"))


def _client_fed(datagrams: list[bytes]) -> NatNetClient:
    client = NatNetClient(NatNetClientConfig(port=0))
    for d in datagrams:
        client._handle(d, 0.0, [])
    return client


def test_duplicates_reordering_and_restarts_are_counted() -> None:
    server = NatNetServer()
    frames = [server.frame(k * 0.01) for k in range(5)]
    c = _client_fed([frames[0], frames[2], frames[2], frames[1], frames[3]])
    assert (c.frames, c.duplicates, c.reordered) == (3, 1, 1)
    server.frame_number = 0  # the server restarted
    c._last_frame = 500
    c._handle(server.frame(0.0), 0.0, [])
    assert c.restarts == 1 and c.frames == 4
    c.close()


@given(data=st.data())
def test_malformed_datagrams_are_dropped_and_counted(data) -> None:
    frame = bytearray(NatNetServer().frame(0.0))
    op = data.draw(st.sampled_from(["truncate", "extend", "flip", "garbage"]))
    if op == "truncate":
        del frame[data.draw(st.integers(0, len(frame) - 1)) :]
    elif op == "extend":
        frame += data.draw(st.binary(min_size=1, max_size=50))
    elif op == "flip":
        i = data.draw(st.integers(4, len(frame) - 1))
        frame[i] ^= 1 << data.draw(st.integers(0, 7))
    else:
        frame = bytearray(data.draw(st.binary(max_size=300)))
    c = _client_fed([bytes(frame)])
    handled = c.frames + c.malformed + c.other_messages + c.bad_poses + c.unknown_bodies
    assert handled >= 1 or (len(frame) >= 4 and frame[:2] == b"\x01\x00")
    c.close()


def test_parse_frame_rejects_trailing_bytes_and_truncation() -> None:
    payload = NatNetServer().frame(0.0)[4:]
    assert parse_frame(payload).frame_number == 0
    assert parse_frame(payload[:-4]).frame_number == 0  # without the end-of-data tag
    with pytest.raises(NatNetFormatError):
        parse_frame(payload + b"\x00")
    with pytest.raises(NatNetFormatError):
        parse_frame(payload[:30])
    bad_count = struct.pack("<II", 0, 10**6) + payload[8:]
    with pytest.raises(NatNetFormatError):
        parse_frame(bad_count)


def test_one_poll_takes_every_waiting_datagram_and_an_empty_poll_nothing() -> None:
    """The poll(0) before each recv: nothing waiting gives nothing; everything that waits
    (here 5 frames sent before the call) comes in one call; a refused port is no error."""
    client = NatNetClient(NatNetClientConfig(port=0))
    server = NatNetServer(NatNetConfig(rate_hz=100.0, latency_s=0.0))
    udp = NatNetUdpServer(server, client.address)
    try:
        assert client.poll(0.0) == []
        server.set_body_pose("othex", (1.0, -2.0, 1.5), Q)
        for k in range(5):
            udp.service(1.0 + k * 0.01)
        time.sleep(0.05)  # loopback delivers at once; leave room for a loaded machine
        assert len(client.poll(2.0)) == 5 * 2 and client.poll(2.0) == []
        client.connect(("127.0.0.1", _closed_udp_port()))  # an ICMP "port unreachable" back
        time.sleep(0.05)
        assert client.poll(3.0) == []
    finally:
        udp.close()
        client.close()
    client.close()  # twice: no error


def _closed_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_delay_added_on_the_way_makes_the_poses_older_not_fresh() -> None:
    """The server's latency field cannot show a delay after transmission (a stalled link, a
    congested network): the transmit stamps against the arrivals do."""
    server = NatNetServer(NatNetConfig(rate_hz=100.0, latency_s=0.004))
    server.set_body_pose("othex", (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0))
    client = NatNetClient(NatNetClientConfig(port=0, bodies=((1, "othex"),)))
    offset = 5000.0  # the host's clock against the server's: any
    poses, arrivals = [], []
    for k in range(1, 200):  # 1 s with a steady 3 ms transport delay, then 0.2 s more
        t_sent = k * 0.01
        arrivals.append(offset + t_sent + 0.003 + (0.2 if k >= 100 else 0.0))
        client._handle(server.frame(t_sent), arrivals[-1], poses)
    age = [a - p.t_capture_s for a, p in zip(arrivals, poses, strict=True)]
    # steady: the server's 4 ms (the smallest transport delay is taken as the clocks' offset)
    assert max(abs(a - 0.004) for a in age[:99]) < 1e-6
    # delayed: 0.2 s older than the latency field alone says (less what the minimum relaxes
    # for the clocks' drift, DRIFT_ALLOWANCE per second)
    for a, t in zip(age[99:], arrivals[99:], strict=True):
        assert abs(a - (0.204 - DRIFT_ALLOWANCE * (t - arrivals[98]))) < 1e-6, t
    assert abs(client.transport_s - 0.2) < 2e-3
    client.close()
