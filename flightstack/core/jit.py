"""The compiled kernels' decorator, their cache and their one warm-up (numba).

Every kernel is declared with :func:`kernel` (``numba.njit(cache=True)``, no fastmath: the
kernels round as the Python reference they are tested against) and compiled lazily, once, by
:func:`warm_up` at start-up: the tasks that call kernels and the planner's check call it when
they are built, before arming. After it, :func:`warm_up` forbids every further compilation
(``disable_compile``), so a call with other argument types in flight raises a ``TypeError``
instead of compiling for a second.

**The cache.** numba stores compiled code beside the source (``__pycache__``) or, where the
package directory is not writable, in its user-wide cache (``NUMBA_CACHE_DIR`` if set, else
the user's cache directory); the many processes of a test run or of SITL then load it instead
of compiling. numba invalidates a cached function only when *its own* file changes, not when
a kernel it calls, or a layout constant it reads, changes in another file. So the warm-up
keeps a stamp of every kernel source file (:data:`SOURCES`) in each cache directory it uses,
and flushes those caches when the stamp differs. Writing the cache or the stamp may fail
(a read-only tree and cache): the kernels are then compiled in memory, as numba does.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import time
from collections.abc import Callable
from pathlib import Path

import numba

# The modules whose source ends up in compiled code: every one that defines kernels, or
# constants that kernels read, in dependency order (each module registers its warm-up).
SOURCES = (
    "flightstack.control.kernels.layout",
    "flightstack.control.kernels.laws",
    "flightstack.control.kernels.alloc",
    "flightstack.control.kernels.cycle",
    "flightstack.reference.trajectory",  # the knot layout sample_knots reads (FILE_COL)
    "flightstack.reference.sample_kernel",
    "flightstack.planning.plant_kernel",
    "flightstack.planning.check_kernel",
    "flightstack.planning.collision_kernel",
)
_STAMP_NAME = "othex_kernels.stamp"

_kernels: list = []  # every dispatcher declared with @kernel
_warmers: list[Callable[[], None]] = []  # functions that call each kernel once
_state = {"warm": False, "seconds": 0.0}


def kernel(fn):
    """``numba.njit(cache=True)``, registered for the warm-up and the cache stamp."""
    d = numba.njit(cache=True)(fn)
    _kernels.append(d)
    return d


def warmer(fn: Callable[[], None]) -> Callable[[], None]:
    """Register a function that calls kernels with the argument types used in flight."""
    _warmers.append(fn)
    return fn


def source_stamp() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for name in SOURCES:
        spec = importlib.util.find_spec(name)
        h.update(Path(spec.origin).read_bytes())
    return h.hexdigest()


def _check_stamps(stamp: str) -> None:
    """Flush the caches whose stamp is not ``stamp`` (a kernel source changed)."""
    by_dir: dict[str, list] = {}
    for d in _kernels:
        cache = getattr(d, "_cache", None)
        path = getattr(cache, "_cache_path", None)
        if path is not None:
            by_dir.setdefault(path, []).append(cache)
    for path, caches in by_dir.items():
        f = Path(path) / _STAMP_NAME
        try:
            if f.is_file() and f.read_text() == stamp:
                continue
            for c in caches:
                c.flush()
        except OSError:
            pass  # nothing readable there: numba compiles (and may fail to save) as usual


def _write_stamps(stamp: str) -> None:
    for d in _kernels:
        path = getattr(getattr(d, "_cache", None), "_cache_path", None)
        if path is None:
            continue
        try:
            f = Path(path) / _STAMP_NAME
            if not (f.is_file() and f.read_text() == stamp):
                f.write_text(stamp)
        except OSError:
            pass


def warm_up() -> float:
    """Compile (or load from the cache) every kernel, then forbid further compilation.

    Idempotent and cheap once done; returns the seconds the first call took."""
    if _state["warm"]:
        return _state["seconds"]
    t0 = time.perf_counter()
    for name in SOURCES:
        importlib.import_module(name)  # every kernel and its warmer registered
    stamp = source_stamp()
    _check_stamps(stamp)
    for w in _warmers:
        w()
    _write_stamps(stamp)
    for d in _kernels:
        if d.signatures:
            d.disable_compile()
    _state["warm"] = True
    _state["seconds"] = time.perf_counter() - t0
    return _state["seconds"]


def is_warm() -> bool:
    return _state["warm"]
