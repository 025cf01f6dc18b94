"""A serial device that may vanish and come back: pyserial to open, raw syscalls to move bytes.

pyserial opens and configures the device (raw 8N1, the baud rate, non-blocking, exclusive,
``VMIN`` 1 so that "no data" and "hung up" differ); bytes go through ``os.read``/``os.write``.
A vanished device closes the port and is counted; :meth:`SerialPort.read`/:meth:`write` then
return nothing and reopen the same path every ``reopen_interval_s``. A read asks ``FIONREAD``
first unless ``ask_first`` is false (lockstep). :func:`ftdi_latency_timer_ms` reads an FTDI
adapter's latency timer. Why each of these: docs/links.md, "The serial port".
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import math
import os
import termios

import serial

_NO_BYTES = bytes(4)  # FIONREAD's int, zero: nothing to read


class SerialPortError(OSError):
    """The device could not be opened (at the first attempt, when ``must_open`` is asked)."""


class SerialPort:
    ask_first = True  # FIONREAD before each read (wall clock); lockstep: False, see above

    def __init__(self, path: str, baud: int, reopen_interval_s: float = 0.5) -> None:
        self.path = path
        self.baud = baud
        self.reopen_interval_s = reopen_interval_s
        self._ser: serial.Serial | None = None
        self._fd = -1
        self._next_try_s = -math.inf
        self.bytes_rx = 0
        self.bytes_tx = 0
        self.tx_dropped_bytes = 0  # not taken by the kernel (buffer full) or port closed
        self.opens = 0  # successful opens, the first one included
        self.losses = 0  # times the device vanished
        self.open_failures = 0
        self.last_error = ""
        self._held: list[bytes] | None = None  # writes held back (hold_writes), in order

    @property
    def is_open(self) -> bool:
        return self._fd >= 0

    def fileno(self) -> int:
        return self._fd

    def open(self, must_open: bool = False) -> bool:
        """Try to open the device now; raises :class:`SerialPortError` only if ``must_open``."""
        if self._fd >= 0:
            return True
        try:
            ser = serial.Serial(self.path, self.baud, timeout=0, write_timeout=0, exclusive=True)
            fd = ser.fileno()
            attrs = termios.tcgetattr(fd)
            attrs[6][termios.VMIN] = 1
            attrs[6][termios.VTIME] = 0
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except (serial.SerialException, OSError, ValueError) as e:
            self.open_failures += 1
            self.last_error = str(e)
            if must_open:
                raise SerialPortError(errno.ENODEV, f"cannot open {self.path}: {e}") from e
            return False
        self._ser, self._fd = ser, fd
        self.opens += 1
        return True

    def poll_reopen(self, now_s: float) -> bool:
        """If closed, try to reopen at most every ``reopen_interval_s``; True when open."""
        if self._fd >= 0:
            return True
        if now_s < self._next_try_s:
            return False
        self._next_try_s = now_s + self.reopen_interval_s
        return self.open()

    def read(self, max_bytes: int = 4096) -> bytes:
        """What is available now (``b""`` if nothing, or if the device is gone)."""
        if self._fd < 0:
            return b""
        try:
            if self.ask_first and fcntl.ioctl(self._fd, termios.FIONREAD, _NO_BYTES) == _NO_BYTES:
                return b""  # (never a read that would wait for the tty's buffer work)
            data = os.read(self._fd, max_bytes)
        except BlockingIOError:
            return b""
        except OSError as e:
            self._lost(e)
            return b""
        if not data:  # hung up
            self._lost(OSError(errno.EIO, "device hung up"))
            return b""
        self.bytes_rx += len(data)
        return data

    def hold_writes(self) -> None:
        """Keep what is written from now on until :meth:`release_writes` (lockstep SITL: the
        tk3 link's acknowledgement of a tick leaves only once the next tick's device data are
        read, see ``FcLink``)."""
        if self._held is None:
            self._held = []

    def release_writes(self, keep_holding: bool = True) -> int:
        """Write what was held, in one system call; go on holding unless told otherwise
        (a port that holds nothing is left as it is)."""
        if self._held is None:
            return 0
        held, self._held = self._held, [] if keep_holding else None
        if not held:
            return 0
        return self._write(held[0] if len(held) == 1 else b"".join(held))

    def write(self, data: bytes) -> int:
        """Write what the kernel takes now; the rest is dropped (a stale command is worthless).
        While writes are held, keep it (and return its length)."""
        if self._held is not None:
            self._held.append(data)
            return len(data)
        return self._write(data)

    def _write(self, data: bytes) -> int:
        if self._fd < 0:
            self.tx_dropped_bytes += len(data)
            return 0
        try:
            n = os.write(self._fd, data)
        except BlockingIOError:
            n = 0
        except OSError as e:
            self._lost(e)
            n = 0
        self.bytes_tx += n
        self.tx_dropped_bytes += len(data) - n
        return n

    def discard_input(self) -> None:
        if self._fd >= 0:
            termios.tcflush(self._fd, termios.TCIFLUSH)

    def _lost(self, e: OSError) -> None:
        self.losses += 1
        self.last_error = str(e)
        self.close()
        self._next_try_s = -math.inf  # the next poll_reopen tries at once

    def close(self) -> None:
        if self._held:  # never written: counted as dropped (release them first to send them)
            self.tx_dropped_bytes += sum(map(len, self._held))
            self._held.clear()
        if self._ser is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self._ser.close()
        self._ser, self._fd = None, -1

    def counters(self) -> dict[str, int]:
        return {
            "bytes_rx": self.bytes_rx,
            "bytes_tx": self.bytes_tx,
            "tx_dropped_bytes": self.tx_dropped_bytes,
            "opens": self.opens,
            "losses": self.losses,
            "open_failures": self.open_failures,
        }


def ftdi_latency_timer_ms(path: str) -> int | None:
    """The FTDI latency timer of the adapter behind ``path`` (None: not an FTDI adapter)."""
    name = os.path.basename(os.path.realpath(path))
    sysfs = f"/sys/bus/usb-serial/devices/{name}/latency_timer"
    try:
        with open(sysfs) as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None
