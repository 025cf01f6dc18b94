"""Child of the file-size-limit test: the logger under RLIMIT_FSIZE, SIGXFSZ ignored.

The kernel then refuses the log's writes past the limit (EFBIG after a short write), as it
refuses them on a full disk (ENOSPC): the writer's real error path, no hook. Prints one JSON
line: the log's path and size, the writer's error, what the logger reported.
Usage: python fsize_child.py <folder> <limit bytes>
"""

import json
import resource
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from ulog_helpers import build_run

from flightstack.core.msgs import ComponentHealth, Event

folder, limit = Path(sys.argv[1]), int(sys.argv[2])
ex, logger, _ = build_run(folder, flush_period_s=0.05)
health = ex.bus.queue("health", 4096, ComponentHealth)
events = ex.bus.queue("events", 4096, Event)
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
ex.start()
w = logger.recorder.writer
t_end = time.monotonic() + 20.0
while not w.stats.error and time.monotonic() < t_end:
    ex.run(max_ticks=200)  # 0.2 s of stack time, ~1 MB/s of log
    time.sleep(0.01)  # the writer thread flushes every 50 ms of wall time
ex.run(max_ticks=50)  # the logger sees the error and reports it
reports = [h for h in health.drain() if h.component == "logger"]
failed = [r for r in reports if r.level == ComponentHealth.FAILED]
said = [e.text for e in events.drain() if e.source == "logger"]
ex.shutdown()
print(
    json.dumps(
        {
            "path": str(logger.recorder.path),
            "size": logger.recorder.path.stat().st_size,
            "error": w.stats.error,
            "errno": w.stats.error_errno,
            "good_bytes": w.stats.good_bytes,
            "failed_flags": [r.flags for r in failed],
            "failed_text": [r.text for r in failed],
            "events": said,
        }
    ),
    flush=True,
)
