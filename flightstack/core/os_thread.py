"""The OS name of the calling thread (``top -H``, ``ps -L``, ``/proc/<pid>/task/*/comm``).

Python names its threads for itself only; the kernel keeps the process's name for every
thread. The daemon's own threads call :func:`name_os_thread` when they start, so that an
operator (and the real-time set-up's report) can tell the loop, the arm bus, the log writer
and the worker apart. Linux only; elsewhere, and on any failure, nothing happens.
"""

from __future__ import annotations

import ctypes
import ctypes.util

_PR_SET_NAME = 15
_libc = None


def name_os_thread(name: str) -> None:
    """Set the calling thread's kernel name (cut to the kernel's 15 bytes)."""
    global _libc
    try:
        if _libc is None:
            _libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        _libc.prctl(_PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError, TypeError):
        pass
