"""``python -m firmware_sim run``: the simulated robot behind the real links.

:func:`run` builds a :class:`~.session.Session` (plant, device emulators, pseudo-terminals or
HIL serial devices, the MoCap socket), writes the link directory's ``ready.json`` and runs the
lockstep loop (default) or the real-time loop until the host closes its tk3 port, a signal,
or ``--duration``. When the host closed its port (it stopped or died) the plant steps on until
the vehicle is at rest (``Session.coast_to_rest``): a fall is in the truth. See
``firmware_sim/README.md``, "Running the simulator".
"""

from __future__ import annotations

import signal
import sys
import traceback

from ..config import SimConfigError
from ..devices.ports import PortError
from .links_dir import LinkDirError
from .session import HOST_CLOSED, RunOptions, Session

__all__ = ["RunOptions", "run"]

EXIT_OK, EXIT_INTERNAL, EXIT_CONFIG = 0, 1, 2


def _err(message: str) -> None:
    print(f"firmware_sim: {message}", file=sys.stderr, flush=True)


def run(opts: RunOptions) -> int:
    from .lockstep import LockstepLoop
    from .realtime import RealtimeLoop

    early: list[str] = []  # a signal while the plant is being built: stop right after

    def on_early_signal(signum, _frame):
        early.append(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, on_early_signal)
    signal.signal(signal.SIGINT, on_early_signal)
    try:
        session = Session(opts)
    except SimConfigError as e:
        _err("bad configuration:")
        for problem in e.problems:
            print(f"  {problem}", file=sys.stderr)
        return EXIT_CONFIG
    except (LinkDirError, PortError) as e:
        _err(f"cannot open the links: {e}")
        return EXIT_CONFIG
    except Exception:
        _err("internal error while starting:")
        traceback.print_exc()
        return EXIT_INTERNAL

    loop = RealtimeLoop(session) if opts.realtime else LockstepLoop(session)
    rc = EXIT_OK
    try:
        session.install_signals()
        if early:
            session.stop_reason = early[0]
        else:
            ready = session.announce(loop.mode)
            _err(
                f"ready: {loop.mode}, scenario {session.scenario_name}, seed {session.seed}, "
                f"links in {ready.parent}"
            )
            loop.run()
            if session.stop_reason == HOST_CLOSED and opts.coast_max_s > 0:
                _err(f"host closed tk3: coasting (at most {opts.coast_max_s:g} s) to rest")
                session.coast_to_rest()
    except Exception:
        session.stop_reason = "internal error"
        _err("internal error:")
        traceback.print_exc()
        rc = EXIT_INTERNAL
    finally:
        session.close()
        extra = loop.summary()
        if session.coast is not None:
            extra += f"; coast: {session.coast}"
        print(session.summary(loop.mode, extra), file=sys.stderr, flush=True)
    return rc
