"""Bad bytes end to end: while the probe slides on the pipe, the simulator corrupts every link
into the flying daemon for a second (tk3 IMU and motor frames, the servo bus, the EC stream,
the NatNet datagrams: bits flipped, bytes inserted, frames truncated or sent twice, junk
between them; ``firmware_sim/runner/faults.py``) and a second client floods the MAVLink port
with malformed datagrams. The daemon drops and counts every bad message per link, the values
that pass the tk3 framer are judged before they reach the estimator, and the mission goes on:
the burst is short."""

from __future__ import annotations

import socket
import threading

import numpy as np
import pytest
from mission_harness import fly
from pymavlink import mavutil

pytestmark = pytest.mark.slow

T_BURST_S = 33.0  # in the scan of the short mission (scan from ~30.7 s to ~45 s)
BURST_S = 1.0


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def garbage(device: str, p: float) -> dict:
    return dict(device=device, kind="garbage", index=0, start_s=T_BURST_S, duration_s=BURST_S,
                magnitude=p)  # fmt: skip


# Every tk3 message corrupted: its frames keep their framing (the IMU is the lockstep clock),
# so what passes is judged. On the other links p = 1 is the link lost for a second, which
# their loss failsafes (0.3 s) rightly answer (tools/fault_matrix): here 30 % of their
# messages are corrupted, the rest get through.
P_CORRUPT = {"imu": 1.0, "motors": 1.0, "servos": 0.3, "ec": 0.3, "mocap": 0.3}


class Flooder(threading.Thread):
    """Listens to the vehicle's telemetry for its clock (and the daemon's port: where it comes
    from); from T_BURST_S for BURST_S sends that port random datagrams and MAVLink 2 packets
    with a broken checksum."""

    def __init__(self, telemetry_port: int):
        super().__init__(daemon=True)
        self.telemetry_port = telemetry_port
        self.stop = threading.Event()
        self.sent = 0

    def run(self) -> None:
        rng = np.random.default_rng(5)
        link = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        link.bind(("127.0.0.1", self.telemetry_port))
        link.settimeout(0.5)
        parser = mavutil.mavlink.MAVLink(None)
        good = mavutil.mavlink.MAVLink(None, srcSystem=255)
        hb = good.heartbeat_encode(6, 8, 0, 0, 0).pack(good)
        try:
            while not self.stop.is_set():
                try:
                    data, daemon = link.recvfrom(65536)
                except TimeoutError:
                    continue
                assert daemon[0] == "127.0.0.1", daemon
                t_ms = [m.time_boot_ms for m in parser.parse_buffer(data) or ()
                        if m.get_type() == "LOCAL_POSITION_NED"]  # fmt: skip
                if not t_ms or t_ms[-1] < T_BURST_S * 1e3:
                    continue
                if t_ms[-1] > (T_BURST_S + BURST_S) * 1e3:
                    return
                for _ in range(5):  # ~250 datagrams per simulated second
                    if rng.random() < 0.5:
                        d = rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8)
                        bad = d.tobytes()
                    else:
                        b = bytearray(hb)
                        b[-1] ^= 0xFF  # the checksum
                        bad = bytes(b)
                    link.sendto(bad, daemon)
                    self.sent += 1
        finally:
            link.close()


def test_a_second_of_bad_bytes_on_every_link_in_contact_is_ridden_through(tmp_path):
    telemetry = _free_udp_port()
    flood = Flooder(telemetry)
    flood.start()
    try:
        f = fly(
            tmp_path,
            faults=[garbage(d, p) for d, p in P_CORRUPT.items()],
            stack={"gcs": {"link": {"remote_port": telemetry}}},
        )
    finally:
        flood.stop.set()
        flood.join(timeout=5)
    m = f.metrics
    # the mission went on: completed, the probe on the surface all the scan
    assert m["outcome"] == "completed", m
    assert m["contact_ratio"] >= 0.995
    assert m["perpendicularity_max_deg"] <= 10.0
    assert f.truth["clearance_m"].min() > 0.05
    # every link dropped and counted what was bad, and the counts reach metrics.json
    errors = m["link_errors"]
    for link in ("tk3", "arm", "ec", "mocap"):
        assert errors[link] > 0, (link, errors)
    assert flood.sent > 100
    assert errors["gcs"] >= flood.sent * 0.9, (errors, flood.sent)  # (UDP on loopback)
    # no failsafe, and the state estimate stayed healthy through the burst
    assert not [e for _, _, e in f.events if "failsafe" in e]
    burst = (f.mission["t_pub_s"] > T_BURST_S) & (f.mission["t_pub_s"] < T_BURST_S + 2.0)
    assert set(map(str, f.mission["phase"][burst])) == {"scan"}
