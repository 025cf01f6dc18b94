"""Transports for the emulated devices: pseudo-terminals, real serial devices, UDP on loopback.

A serial device is emulated on the master side of a pseudo-terminal; the host opens the slave
path exactly like a ``/dev/ttyUSB*`` (the baud rate is accepted and ignored by a pty). For a
hardware-in-the-loop bench, :class:`SerialDevicePort` opens a real serial device instead, with
the same ``read``/``write``/``fileno`` interface.

Cable pulls are simulated with :meth:`PtyPort.unplug` / :meth:`PtyPort.replug`: the host opens
a stable *symlink* (``link_path``); unplugging closes the pty pair (the host's open descriptor
then reads EOF and fails to write with EIO, as a vanished USB adapter does) and removes the
link; replugging opens a new pair and re-points the link at the new slave, so a host that
reopens the same path finds the device again.
"""

from __future__ import annotations

import errno
import ipaddress
import os
import select
import socket
import termios
import tty

_BAUDS = {
    57600: termios.B57600,
    115200: termios.B115200,
    230400: termios.B230400,
    460800: termios.B460800,
    500000: termios.B500000,
    921600: termios.B921600,
    1000000: termios.B1000000,
    2000000: termios.B2000000,
}


class PortError(OSError):
    """A transport that cannot be opened or is used against the rules (e.g. not loopback)."""


class _FdPort:
    """Non-blocking byte pipe over one file descriptor, with counters instead of exceptions."""

    def __init__(self) -> None:
        self._fd = -1
        self.bytes_rx = 0
        self.bytes_tx = 0
        self.tx_dropped_bytes = 0  # bytes the kernel would not take (buffer full, no reader)

    def fileno(self) -> int:
        return self._fd

    @property
    def is_open(self) -> bool:
        return self._fd >= 0

    def read(self, max_bytes: int = 4096) -> bytes:
        """What is available now (possibly ``b""``); never blocks."""
        if self._fd < 0:
            return b""
        try:
            data = os.read(self._fd, max_bytes)
        except BlockingIOError:
            return b""
        except OSError as e:
            if e.errno == errno.EIO:  # no slave open (only when the slave is not held)
                return b""
            raise
        self.bytes_rx += len(data)
        return data

    def write(self, data: bytes) -> int:
        """Write what the kernel takes now; the rest is dropped and counted."""
        if self._fd < 0 or not data:
            self.tx_dropped_bytes += len(data)
            return 0
        try:
            n = os.write(self._fd, data)
        except (BlockingIOError, OSError):
            n = 0
        self.bytes_tx += n
        self.tx_dropped_bytes += len(data) - n
        return n


class PtyPort(_FdPort):
    """Master side of a pseudo-terminal pair; the host opens :attr:`path`.

    The slave is put in raw mode at once (no echo, no line editing) and, by default, kept open
    by the emulator, so that the master never reads EIO while the host closes and reopens it.
    With ``hold_slave=False`` the emulator lets go of the slave (its raw mode stays): the
    master then hangs up (POLLHUP; reads fail with EIO, which :meth:`read` turns into
    ``b""``) whenever no host has the slave open, and :meth:`peer_open` tells whether one
    has: that is how the simulator sees the host close its link.
    """

    def __init__(self, link_path: str | None = None, hold_slave: bool = True) -> None:
        super().__init__()
        self._link_path = link_path
        self._hold_slave = hold_slave
        self._slave_fd = -1
        self._poll: select.poll | None = None
        self.slave_path = ""
        self._open_pair()

    @property
    def holds_slave(self) -> bool:
        return self._hold_slave

    def peer_open(self) -> bool:
        """Whether some process has the slave open (always, while the emulator holds it)."""
        if self._fd < 0:
            return False
        if self._slave_fd >= 0:
            return True
        return not any(ev & select.POLLHUP for _, ev in self._poll.poll(0))

    @property
    def path(self) -> str:
        """The path the host opens: the symlink if one was asked for, else the slave itself."""
        return self._link_path or self.slave_path

    def _open_pair(self) -> None:
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._fd, self._slave_fd = master, slave
        self.slave_path = os.ttyname(slave)
        if not self._hold_slave:
            os.close(slave)
            self._slave_fd = -1
            self._poll = select.poll()
            self._poll.register(master, select.POLLIN)
        if self._link_path:
            tmp = f"{self._link_path}.tmp{os.getpid()}"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self.slave_path, tmp)
            os.replace(tmp, self._link_path)  # atomic re-point

    def _close_pair(self) -> None:
        for fd in (self._fd, self._slave_fd):
            if fd >= 0:
                os.close(fd)
        self._fd = self._slave_fd = -1

    def unplug(self) -> None:
        """Simulate a pulled cable: the host's descriptor hangs up and the path disappears.

        Call it from the thread that polls the port: a ``select`` blocked on the master in
        another thread keeps the pair alive (no hang-up seen by the host) until it returns."""
        self._close_pair()
        if self._link_path and os.path.lexists(self._link_path):
            os.unlink(self._link_path)

    def replug(self) -> None:
        """Simulate the cable coming back: a fresh pair behind the same path."""
        if self._fd < 0:
            self._open_pair()

    def close(self) -> None:
        self.unplug()


class SerialDevicePort(_FdPort):
    """A real serial device (HIL bench): raw 8N1, non-blocking, at a standard baud rate."""

    def __init__(self, path: str, baud: int) -> None:
        super().__init__()
        if baud not in _BAUDS:
            raise PortError(errno.EINVAL, f"unsupported baud rate {baud} for {path}")
        try:
            fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as e:
            raise PortError(e.errno, f"cannot open serial device {path}: {e.strerror}") from e
        tty.setraw(fd)
        attrs = termios.tcgetattr(fd)
        attrs[2] |= termios.CLOCAL | termios.CREAD
        attrs[4] = attrs[5] = _BAUDS[baud]
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
        termios.tcflush(fd, termios.TCIOFLUSH)
        self._fd = fd
        self.path = path

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def check_loopback(host: str) -> None:
    """Refuse anything but a loopback unicast address (SITL never leaves the machine)."""
    addr = ipaddress.ip_address(host)
    if addr.is_multicast or not addr.is_loopback:
        raise PortError(errno.EADDRNOTAVAIL, f"{host} is not a loopback unicast address")


class UdpPort:
    """Non-blocking UDP socket bound to a loopback address; datagrams in, datagrams out."""

    def __init__(self, bind_host: str = "127.0.0.1", bind_port: int = 0) -> None:
        check_loopback(bind_host)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((bind_host, bind_port))
        self._sock.setblocking(False)
        self.datagrams_rx = 0
        self.datagrams_tx = 0
        self.tx_errors = 0
        self._loopback: set[str] = set()  # destination hosts already checked

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def fileno(self) -> int:
        return self._sock.fileno()

    def recv(self, max_bytes: int = 65536) -> list[tuple[bytes, tuple[str, int]]]:
        """Every datagram waiting now, with its sender."""
        out = []
        while True:
            try:
                data, addr = self._sock.recvfrom(max_bytes)
            except (BlockingIOError, ConnectionRefusedError):
                return out
            self.datagrams_rx += 1
            out.append((data, addr))

    def send(self, data: bytes, addr: tuple[str, int]) -> bool:
        host = addr[0]
        if host not in self._loopback:  # (an address parse per datagram is ~10 us)
            check_loopback(host)
            self._loopback.add(host)
        try:
            self._sock.sendto(data, addr)
        except OSError:  # nobody listening (ICMP refused) or buffer full
            self.tx_errors += 1
            return False
        self.datagrams_tx += 1
        return True

    def close(self) -> None:
        self._sock.close()
