"""Child of the SIGKILL test: the test run on the wall clock, until killed."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from ulog_helpers import build_run

from flightstack.core.clock import WallClock

ex, logger, _ = build_run(Path(sys.argv[1]), clock=WallClock(spin_s=0.0002), flush_period_s=0.2)
ex.start()
print(logger.recorder.path, flush=True)
ex.run()
