"""One draw of the campaign flown twice, briefly: here (:func:`othex_ground.campaign.run_draw`,
as ``--jobs`` runs it) and as a task on a Dask ``LocalCluster`` bound to 127.0.0.1 (as
``--cluster`` runs it, the folder shipped back as an archive). The two runs are the same run:
the same plan, the same simulated truth byte for byte, the same metrics but for the wall-clock
ones. The draw (2 short passes: the daemon plans it at start-up quickly) is planned without the
control-aware check by `flightstack plan` and flown for 12 simulated seconds
(the motor start and the climb): the suite's one campaign flight, kept short."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from othex_ground import campaign as cp
from othex_ground.sitl_log import read_truth_csv

pytestmark = pytest.mark.slow
distributed = pytest.importorskip("distributed", reason="the [cluster] extra is not installed")

ROOT = Path(__file__).resolve().parents[2]
WALL_CLOCK_KEYS = {
    "wall_time_s",
    "rtf",
    "stack_cpu_per_sim_s",
    "overruns",
    "gc_runs",
    "gc_max_us",
    "realtime",
}


def _knots(plan: Path) -> list[str]:
    """The trajectory's rows (its '#' header has the planning time and date)."""
    return [s for s in plan.read_text().splitlines() if not s.startswith("#")]


def test_a_draw_on_a_local_cluster_is_the_same_run_as_here(tmp_path):
    draw = cp.make_draw(1, 3, cp.base_files(ROOT))  # 2 short passes: a quick plan
    task = {
        "name": draw.name,
        "files": cp.draw_files(draw, (ROOT / "config/stack.yaml").read_text()),
        "duration": 12.0,
        "timeout": 900.0,
        "no_plan_check": True,
    }
    here = cp.run_draw(task, tmp_path / "local" / draw.name)
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
        processes=True,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        results, workers = cp.run_on_cluster(
            [task], tmp_path / "cluster", cluster.scheduler_address, log=lambda s: None
        )
    assert workers == 1 and len(results) == 1
    there = results[0]
    a, b = tmp_path / "local" / draw.name, tmp_path / "cluster" / draw.name
    # both flew (a short flight ends incomplete: it is the same flight that matters)
    assert here["metrics"] is not None and there["metrics"] is not None, (here, there)
    assert json.loads((b / "result.json").read_text())["metrics"] == there["metrics"]
    # the flight is real: the vehicle left the ground and flew towards the drawn pipe
    names, _, rows = read_truth_csv(a / "run/truth.csv")
    z = rows[:, names.index("p_W_R_z")]
    assert z.max() - z[0] > 0.5
    # the same run: plan, truth, metrics
    assert _knots(a / "plan.traj.csv") == _knots(b / "plan.traj.csv")
    assert (a / "run/truth.csv").read_bytes() == (b / "run/truth.csv").read_bytes()
    m_here = {k: v for k, v in here["metrics"].items() if k not in WALL_CLOCK_KEYS}
    m_there = {k: v for k, v in there["metrics"].items() if k not in WALL_CLOCK_KEYS}
    assert m_here == m_there
    assert here["status"] == there["status"] and here["failed"] == there["failed"]
    assert np.isfinite(there["metrics"]["min_clearance_mm"])
