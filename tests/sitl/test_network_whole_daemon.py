"""The whole daemon, flying in lockstep SITL with every task of ``config/stack.yaml`` (the GCS
and MoCap UDP sockets open, the Zenoh bus listening and a client connected), uses loopback
only, as the kernel sees it: every inet socket of the daemon's processes (``/proc/PID/fd``
matched against ``/proc/PID/net/{tcp,tcp6,udp,udp6,udplite,udplite6,raw,raw6}``) is bound to
127.0.0.1 or ::1 with a loopback peer or none, it holds no packet socket, and the host's
multicast memberships (``/proc/net/igmp``, ``igmp6``, ``dev_mcast``: what ``ip maddr`` shows)
are the same while it flies as before it started: neither Zenoh's scouting group 224.0.0.224
nor NatNet's 239.255.42.99 is joined.

The run is cut short: the table is read once the vehicle is airborne, then the simulator is
stopped and the daemon stops on the hang-up (as ``flightstack sitl`` ends a run).
"""

from __future__ import annotations

import contextlib
import io
import ipaddress
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from flightstack.gcs.mavlink import mavlink as mv
from othex_ground.sitl import write_run_config
from othex_ground.sitl_progress import MissionWatch

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
INET_TABLES = ("tcp", "tcp6", "udp", "udp6", "udplite", "udplite6", "raw", "raw6")
AIRBORNE = ("transfer", "approach")  # the mission's phases after take-off
# Airborne at ~11 s simulated, ~10 s wall; a fresh checkout first compiles (and caches) the
# numba kernels, which once took ~45 s: the deadline is only a guard.
AIRBORNE_DEADLINE_S = 150.0
ZENOH_SCOUTING = "E00000E0"  # 224.0.0.224 as /proc/net/igmp prints it (host order)
NATNET_GROUP = "632AFFEF"  # 239.255.42.99
MAC_OF = {ZENOH_SCOUTING: "01005e0000e0", NATNET_GROUP: "01005e7f2a63"}  # dev_mcast
LOOPBACK = {ipaddress.ip_address("127.0.0.1"), ipaddress.ip_address("::1")}


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ---- the kernel's tables ---------------------------------------------------------------------


def family_tree(pid: int) -> list[int]:
    """``pid`` and every process below it."""
    assert Path(f"/proc/{pid}/task/{pid}/children").exists(), "no /proc/PID/task/TID/children"
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        for task in os.listdir(f"/proc/{p}/task"):
            with contextlib.suppress(OSError):
                todo += [
                    int(c) for c in Path(f"/proc/{p}/task/{task}/children").read_text().split()
                ]
    return out


def socket_inodes(pid: int) -> set[str]:
    out = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        with contextlib.suppress(OSError):
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
            if target.startswith("socket:["):
                out.add(target[8:-1])
    return out


def decode(hex_addr: str) -> tuple[ipaddress.IPv4Address | ipaddress.IPv6Address, int]:
    """An address of /proc/net/{tcp,udp,...}[6]: 32-bit words in host (little-endian) order."""
    ip, port = hex_addr.split(":")
    words = [bytes.fromhex(ip[i : i + 8])[::-1] for i in range(0, len(ip), 8)]
    addr = ipaddress.ip_address(b"".join(words))
    if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
        addr = addr.ipv4_mapped
    return addr, int(port, 16)


def inet_sockets(pid: int, inodes: set[str]) -> list[dict]:
    found = []
    for table in INET_TABLES:
        path = Path(f"/proc/{pid}/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            cols = line.split()
            if cols[9] in inodes:
                local, remote = decode(cols[1]), decode(cols[2])
                found.append(dict(table=table, local=local, remote=remote, state=cols[3]))
    return found


def packet_sockets(pid: int, inodes: set[str]) -> list[str]:
    lines = Path(f"/proc/{pid}/net/packet").read_text().splitlines()[1:]
    return [line for line in lines if line.split()[-1] in inodes]


def memberships() -> dict[str, list[tuple[str, ...]]]:
    """Multicast groups per interface, with their user counts (what ``ip maddr`` reads)."""
    igmp, device = [], ""
    for line in Path("/proc/net/igmp").read_text().splitlines()[1:]:
        if not line.startswith("\t"):
            device = line.split()[1]
        else:
            group, users = line.split()[:2]
            igmp.append((device, group, users))
    igmp6 = [tuple(line.split()[1:4]) for line in Path("/proc/net/igmp6").read_text().splitlines()]
    mcast = [
        tuple(line.split()[1:5]) for line in Path("/proc/net/dev_mcast").read_text().splitlines()
    ]
    return {"igmp": sorted(igmp), "igmp6": sorted(igmp6), "dev_mcast": sorted(mcast)}


# ---- the run ---------------------------------------------------------------------------------


def start_simulator(tmp: Path, mocap_port: int, log) -> tuple[subprocess.Popen, dict]:
    link_dir = tmp / "links"
    link_dir.mkdir()
    cmd = [sys.executable, "-m", "firmware_sim", "run", "--scenario", "nominal",
           "--robot", str(ROOT / "config/robot/othex.yaml"), "--link-dir", str(link_dir),
           "--mocap-port", str(mocap_port), "--duration", "60"]  # fmt: skip
    sim = subprocess.Popen(cmd, cwd=ROOT, stderr=log)
    deadline = time.monotonic() + 30
    while not (link_dir / "ready.json").exists():
        assert sim.poll() is None, (tmp / "sim.log").read_text()
        assert time.monotonic() < deadline, "simulator not ready"
        time.sleep(0.05)
    return sim, json.loads((link_dir / "ready.json").read_text())


def run_config(tmp: Path, ready: dict, mocap_port: int, gcs_port: int) -> tuple[Path, dict]:
    """As ``flightstack sitl`` (``write_run_config``), telemetry to this test's ground station."""
    path = write_run_config(ROOT / "config/stack.yaml", ready, tmp, mocap_port)
    data = yaml.safe_load(path.read_text())
    data["gcs"]["link"]["remote_port"] = gcs_port
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, data


def heartbeat() -> bytes:
    m = mv.MAVLink(None, srcSystem=255, srcComponent=190)
    return bytes(m.heartbeat_encode(mv.MAV_TYPE_GCS, mv.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(m))


def stop(proc: subprocess.Popen, timeout_s: float) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def test_whole_daemon_uses_loopback_only_and_joins_no_multicast(tmp_path):
    t0 = time.monotonic()
    before = memberships()
    mocap_port = free_port(socket.SOCK_DGRAM)
    sim_log = (tmp_path / "sim.log").open("w")
    stack_log = (tmp_path / "flightstack.log").open("w")
    sim, ready = start_simulator(tmp_path, mocap_port, sim_log)
    daemon = watch = None
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        try:
            gcs.bind(("127.0.0.1", 0))
            gcs.settimeout(0.2)
            cfg_path, cfg = run_config(tmp_path, ready, mocap_port, gcs.getsockname()[1])
            daemon = subprocess.Popen(
                [sys.executable, "-m", "flightstack.cli", "run", "--lockstep",
                 "--config", str(cfg_path)],
                cwd=ROOT, stderr=stack_log,
            )  # fmt: skip
            watch = MissionWatch(
                cfg["bus"]["listen"][0], cfg["vehicle"]["namespace"], out=io.StringIO()
            )
            gcs_addr = None
            deadline = time.monotonic() + AIRBORNE_DEADLINE_S
            while watch.status is None or watch.status.phase not in AIRBORNE:
                assert daemon.poll() is None, (tmp_path / "flightstack.log").read_text()
                assert time.monotonic() < deadline, f"not airborne: {watch.status}"
                with contextlib.suppress(TimeoutError):
                    _, addr = gcs.recvfrom(65535)  # telemetry: from the daemon's GCS socket
                    if gcs_addr is None:
                        gcs_addr = addr
                        gcs.sendto(heartbeat(), addr)  # a peer: the daemon answers it too
            phase = watch.status.phase
            pids = family_tree(daemon.pid)
            socks, packets = [], []
            for pid in pids:
                inodes = socket_inodes(pid)
                socks += inet_sockets(pid, inodes)
                packets += packet_sockets(pid, inodes)
            during = memberships()
        finally:
            if watch is not None:
                watch.close()
            stop(sim, 15)
            if daemon is not None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    daemon.wait(timeout=15)  # the simulator's hang-up stops it
                stop(daemon, 15)
            sim_log.close()
            stack_log.close()
    wall_s = time.monotonic() - t0
    log = (tmp_path / "flightstack.log").read_text()

    # The whole daemon: every task of the shipped config ran, airborne.
    n_tasks = len(yaml.safe_load((ROOT / "config/stack.yaml").read_text())["tasks"])
    assert re.search(rf"running {n_tasks} task\(s\)", log), log
    assert phase in AIRBORNE

    for s in socks:
        what = f"{s['table']} {s['local']} -> {s['remote']}"
        assert s["table"] in ("tcp", "tcp6", "udp", "udp6"), f"unexpected socket {what}"
        assert s["local"][0] in LOOPBACK, f"bound beyond loopback: {what}"
        peer, peer_port = s["remote"]
        assert peer in LOOPBACK or (peer.is_unspecified and peer_port == 0), f"peer: {what}"
    assert packets == []

    def bound(table: str, port: int) -> list[dict]:
        return [s for s in socks if s["table"] == table and s["local"][1] == port]

    # The sockets the claim is about are among those checked, on 127.0.0.1.
    bus_port = int(cfg["bus"]["listen"][0].rsplit(":", 1)[1])
    listeners = [s for s in bound("tcp", bus_port) if s["state"] == "0A"]  # LISTEN
    assert [str(s["local"][0]) for s in listeners] == ["127.0.0.1"], socks
    connected = [s for s in socks if s["table"] == "tcp" and s["state"] == "01"]  # ESTABLISHED
    assert connected, "no established connection (the watch's Zenoh session) was seen"
    assert gcs_addr is not None and gcs_addr[0] == "127.0.0.1", "no telemetry from the GCS link"
    assert [str(s["local"][0]) for s in bound("udp", gcs_addr[1])] == ["127.0.0.1"], socks
    assert [str(s["local"][0]) for s in bound("udp", mocap_port)] == ["127.0.0.1"], socks
    # and they are the only datagram sockets (Zenoh's scouting would add one on 7446)
    udp = sorted(s["local"][1] for s in socks if s["table"] in ("udp", "udp6"))
    assert udp == sorted([gcs_addr[1], mocap_port]), socks

    # No multicast group joined: the tables are as they were before the daemon started.
    assert during == before
    assert not any(g in (ZENOH_SCOUTING, NATNET_GROUP) for _, g, _ in during["igmp"])
    assert not any(m[3] in MAC_OF.values() for m in during["dev_mcast"])
    print(f"\n{len(pids)} process(es), {len(socks)} inet socket(s) at phase {phase}, "
          f"{wall_s:.1f} s wall: " + ", ".join(
              f"{s['table']} {s['local'][0]}:{s['local'][1]}->{s['remote'][0]}:{s['remote'][1]}"
              for s in socks))  # fmt: skip
