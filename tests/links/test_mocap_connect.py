"""The daemon's MoCap client on the robot: bound where the config says, and asking the NatNet
server to stream to it (a real UDP socket stands for the server's command port)."""

from __future__ import annotations

import socket
import struct

import pytest

from flightstack.config.links import EeCheck, MocapBody, MocapSection
from flightstack.drivers.natnet import NAT_CONNECT, NatNetError
from flightstack.tasks.mocap_link import make_mocap


def section(**kw) -> MocapSection:
    base = dict(host="127.0.0.1", port=0, clock_hz=1e6, bodies={"othex": MocapBody(1)},
                allow_lan=False, stuck_frames=5, max_latency_s=0.1,
                ee_check=EeCheck(3.0, 0.05, 5.0, 0.3, 0.2, 10), server="")  # fmt: skip
    base.update(kw)
    return MocapSection(**base)


def test_a_configured_server_gets_a_connect_request():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as server:
        server.bind(("127.0.0.1", 0))
        server.settimeout(2.0)
        port = server.getsockname()[1]
        client = make_mocap(section(server=f"127.0.0.1:{port}"))
        try:
            data, addr = server.recvfrom(64)
        finally:
            client.close()
        msg_id, size = struct.unpack_from("<HH", data)
        assert msg_id == NAT_CONNECT and size == len(data) - 4
        assert addr[0] == "127.0.0.1"


def test_a_lan_address_needs_allow_lan():
    with pytest.raises(NatNetError, match="loopback only"):
        make_mocap(section(host="10.255.255.1"))


@pytest.mark.parametrize("bad", ["10.0.0.5", "10.0.0.5:", ":1510", "10.0.0.5:99999"])
def test_a_malformed_server_is_a_config_error(bad):
    with pytest.raises(ValueError, match="ip:port"):
        section(server=bad)
