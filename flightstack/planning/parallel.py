"""Running the control-aware check beside the validation, on the second core.

The check (:func:`.check.simulate`) needs only the trajectory, which exists before the
validation of its knots starts; the validation needs nothing from the check. The check is
one closed loop over the whole plan: the controller's integrators (the attitude integral, the
position law's dead-zone integral), the plant's state (pose, rates, the elastic links, the
servos, the propellers) and the fast-forward all carry over from one segment into the next,
so the check itself is not split; it runs whole, in a forked child, while the parent
validates. The child runs the same code on the same inputs (a fork copies them), so the
result is bit for bit the serial one; it comes back pickled through a pipe.

It pays only where a core is idle: the fork of the planning process (~15-20 ms) and the
copy-on-write faults the parent then takes while validating are a fixed cost, against the
overlap of a check and a validation of some tens of milliseconds each. The planner therefore
uses it only when asked (``Planner(..., parallel=True)``).

If the validation rejects the knots (and the planner re-times them), the speculative check
is cancelled. Where ``fork`` is not available, or with ``OTHEX_PLAN_SERIAL=1`` in the
environment, the check runs in the caller when its result is asked for.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import traceback
from collections.abc import Callable
from typing import Any

SERIAL_ENV = "OTHEX_PLAN_SERIAL"


def fork_available() -> bool:
    if os.environ.get(SERIAL_ENV, "") not in ("", "0"):
        return False
    if "fork" not in mp.get_all_start_methods():
        return False
    return not mp.current_process().daemon  # daemonic processes cannot have children


def _child(conn, fn: Callable[[], Any]) -> None:
    try:
        out = ("ok", fn())
    except BaseException as e:  # everything goes back to the parent
        out = ("error", e, traceback.format_exc())
    try:
        conn.send(out)
    except Exception as e:  # e.g. an exception that does not pickle
        conn.send(("error", RuntimeError(repr(e)), traceback.format_exc()))
    finally:
        conn.close()


class Background:
    """``fn()`` started now in a forked child (or later in the caller: see the module)."""

    def __init__(self, fn: Callable[[], Any], parallel: bool = True):
        self._fn = fn
        self._proc = None
        self._conn = None
        if parallel and fork_available():
            ctx = mp.get_context("fork")
            recv, send = ctx.Pipe(duplex=False)
            try:
                proc = ctx.Process(target=_child, args=(send, fn), daemon=True)
                proc.start()
            except (OSError, AssertionError):
                recv.close()
            else:
                self._proc, self._conn = proc, recv
            finally:
                send.close()

    def result(self) -> Any:
        if self._proc is None:
            return self._fn()
        try:
            msg = self._conn.recv()
        except EOFError:
            msg = None
        finally:
            self._conn.close()
            self._proc.join()
            self._proc = None
        if msg is None:  # the child died without an answer: do it here
            return self._fn()
        if msg[0] == "ok":
            return msg[1]
        raise msg[1]

    def cancel(self) -> None:
        if self._proc is not None:
            self._proc.terminate()
            self._proc.join()
            self._conn.close()
            self._proc = None
