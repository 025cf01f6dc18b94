"""A serial device that disappears and comes back is reopened.

The cable pull is simulated with a pty pair behind a stable symlink (the host opens the link,
as it opens ``/dev/serial/by-id/...`` on the robot): unplugging closes the pair, so the host's
descriptor hangs up (reads return EOF, writes fail with EIO) and the link vanishes; replugging
opens a new pair and re-points the link at the new slave.
"""

from __future__ import annotations

import os
import time

from firmware_sim.devices.tk3_board import Tk3Board
from flightstack.drivers.serial_port import SerialPort, ftdi_latency_timer_ms
from flightstack.drivers.tk3.link import Tk3Link, Tk3LinkConfig


def unplug(server, port) -> None:
    """Pull the cable. The serving thread may be blocked in select() on the master, which
    keeps the pty alive until select returns: wake it so the hang-up is immediate."""
    with server.lock:
        port.unplug()
    server.wake()
    time.sleep(0.02)


def pump(link: Tk3Link, duration_s: float) -> int:
    n = 0
    t_end = time.monotonic() + duration_s
    while (now := time.monotonic()) < t_end:
        n += len(link.poll(now).imu)
        time.sleep(0.001)
    return n


def test_vanished_device_is_detected_and_reopened(serve, tmp_path) -> None:
    path = str(tmp_path / "tk3")
    board = Tk3Board()
    server, port = serve(board, link_path=path)
    link = Tk3Link(Tk3LinkConfig(path=path, imu_rate_hz=500.0, motor_rate_hz=0.0))
    link.port.reopen_interval_s = 0.05
    link.open(time.monotonic())
    assert pump(link, 0.2) > 50

    unplug(server, port)
    assert not os.path.exists(path)
    assert pump(link, 0.2) == 0
    assert link.port.losses == 1 and not link.port.is_open
    assert link.port.open_failures >= 1  # it kept trying while the device was absent

    with server.lock:
        port.replug()
        board.feed(b"^i\x00\x00\x00\x00$", time.monotonic())  # a fresh board: streams off
    server.wake()
    assert os.path.realpath(path) == port.slave_path
    assert pump(link, 0.3) > 50  # reopened, identification and periods sent again
    assert link.port.opens == 2 and link.device == "flymu1.8"
    link.close()


def test_write_to_a_vanished_device_is_counted_not_raised(serve, tmp_path) -> None:
    path = str(tmp_path / "dev")
    server, port = serve(Tk3Board(), link_path=path)
    sp = SerialPort(path, 500000)
    assert sp.open()
    unplug(server, port)
    assert sp.write(b"^x$") == 0
    assert sp.losses == 1 and sp.tx_dropped_bytes == 3
    assert not sp.poll_reopen(time.monotonic())  # still absent
    assert ftdi_latency_timer_ms(port.slave_path or path) is None  # a pty is no FTDI
    sp.close()
