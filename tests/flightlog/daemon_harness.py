"""Runs the real ``flightstack`` command (``cli.main``) on a test stack.yaml with only the
operations tasks (logger, gcs, service) and no devices.

Usage: python tests/flightlog/daemon_harness.py run --config <stack.yaml> [...]
:func:`write_stack` writes such a stack.yaml.
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
HARNESS = Path(__file__).resolve()
OPS_TASKS = {
    "logger": {"rate_hz": 100, "budget_us": 3000, "order": 200},
    "gcs": {"rate_hz": 50, "budget_us": 3000, "order": 210},
    "service": {"rate_hz": 10, "budget_us": 500, "order": 220},
}


def write_stack(
    path: Path, zenoh_port: int, logs: Path, gcs_link: dict | None = None, **sections
) -> Path:
    """stack.yaml with the ops sections merged, only the ops tasks, no devices."""
    data = yaml.safe_load((ROOT / "config/stack.yaml").read_text())
    data["bus"]["listen"] = [f"tcp/127.0.0.1:{zenoh_port}"]
    data["logging"]["directory"] = str(logs)
    data["gcs"]["link"].update({"bind_port": 0, "remote_port": 0, **(gcs_link or {})})
    data["tasks"] = dict(OPS_TASKS)
    for key, value in sections.items():
        data[key] = value
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    from flightstack.cli import main

    sys.exit(main(sys.argv[1:]))
