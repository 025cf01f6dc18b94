"""The SITL flight log: the stack's ULog with the simulator's truth and the scenario in it.

One real lockstep run (as ``flightstack sitl`` makes it: the simulator and the daemon as two
processes, the real links) gives the stack's log and ``truth.csv``; :func:`write_sitl_log`
merges them and pyulog (and the stack's reader) read the result: every stack topic unchanged,
``truth`` at 100 Hz on the stack's clock (checked against the estimate: they agree to a
fraction of a millimetre at matched stamps, and worse one tick either side), the scenario and
the true weld plane (checked against the simulator's own geometry), the process's CPU time.
"""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from pyulog import ULog
from ulog_helpers import Sensors, logging_config, timing

from flightstack.config.stack import load_stack
from flightstack.core.bus import InMemoryBus
from flightstack.core.clock import SimClock
from flightstack.core.executive import Executive
from flightstack.flightlog import UlogLogSource
from flightstack.gcs.params import ParameterStore
from flightstack.tasks.logger import LoggerTask, build_recorder
from othex_ground.sitl_log import (
    PLANT_MINUS_STACK_S,
    SitlLogError,
    read_truth_csv,
    resolved_scenario_text,
    write_sitl_log,
)

ROOT = Path(__file__).resolve().parents[2]
DURATION_S = 12.0


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_config(ready: dict, out: Path, mocap_port: int) -> Path:
    """The run's stack.yaml, as ``flightstack sitl`` writes it, flying the flight sequence
    (take-off to the hover) rather than a mission, so that 12 s are a climb."""
    data = yaml.safe_load((ROOT / "config/stack.yaml").read_text())
    links = data["links"]
    for name in ("tk3", "arm", "ec"):
        links[name]["device"] = ready[name]
    links["mocap"]["host"], links["mocap"]["port"] = "127.0.0.1", mocap_port
    links["arm"]["latency_timer_ms"] = 16.0
    data["bus"]["listen"] = [f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"]
    data["logging"]["directory"] = str(out)
    # every estimate (the shipped config logs them at 250 Hz): the clock test matches each
    # truth stamp with the estimate of the same tick
    data["logging"]["topics"]["state"] = 1000
    data["gcs"]["link"]["bind_port"] = 0
    data["gcs"]["link"]["remote_port"] = 0
    data["flight"]["auto_takeoff"] = True
    data["tasks"].pop("mission", None)
    path = out / "stack.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 12 s lockstep SITL run (the simulator and the daemon as two processes, the real
    links; take-off and climb), merged into ``log.ulg``."""
    out = tmp_path_factory.mktemp("sitl_log")
    links, mocap_port = out / "links", free_port(socket.SOCK_DGRAM)
    sim = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim", "run", "--scenario", "nominal",
         "--link-dir", str(links), "--mocap-port", str(mocap_port),
         "--truth-out", str(out / "truth.csv"), "--duration", str(DURATION_S)],
        cwd=ROOT, stderr=(out / "sim.log").open("w"),
    )  # fmt: skip
    stack = None
    try:
        deadline = time.monotonic() + 30
        while not (links / "ready.json").exists():
            assert sim.poll() is None and time.monotonic() < deadline, "simulator not ready"
            time.sleep(0.05)
        cfg = run_config(json.loads((links / "ready.json").read_text()), out, mocap_port)
        stack = subprocess.Popen(
            [sys.executable, "-m", "flightstack.cli", "run", "--lockstep", "--config", str(cfg)],
            cwd=ROOT, stderr=(out / "stack.log").open("w"),
        )  # fmt: skip
        assert sim.wait(timeout=240) == 0, (out / "sim.log").read_text()[-2000:]
        assert stack.wait(timeout=60) == 0, (out / "stack.log").read_text()[-2000:]
    finally:
        for proc in (stack, sim):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    stack_log = next(out.glob("flightstack_*.ulg"))
    scenario = resolved_scenario_text("nominal")
    merged = write_sitl_log(stack_log, out / "truth.csv", scenario, out / "log.ulg")
    return {"dir": out, "stack": stack_log, "log": merged, "scenario": scenario}


def datasets(log: ULog) -> dict[str, object]:
    return {f"{d.name}.{d.multi_id}": d for d in log.data_list}


def test_everything_of_the_stack_log_and_truth_at_its_rate(run):
    merged, stack = ULog(str(run["log"])), ULog(str(run["stack"]))
    assert not merged.file_corruption
    got, before = datasets(merged), datasets(stack)
    assert set(got) == set(before) | {"truth.0"}
    for key, d in before.items():  # every topic, every record, every value
        for field, values in d.data.items():
            np.testing.assert_array_equal(got[key].data[field], values, err_msg=f"{key} {field}")
    assert merged.msg_info_dict["bus_topic.state.0"] == "state"
    assert merged.initial_parameters == stack.initial_parameters
    assert merged.msg_info_dict["logger_finished"] == 1
    assert [m.message for m in merged.logged_messages] == [m.message for m in stack.logged_messages]

    names, _, rows = read_truth_csv(run["dir"] / "truth.csv")
    truth = got["truth.0"].data
    assert len(truth["timestamp"]) == len(rows) == pytest.approx(100 * DURATION_S, abs=2)
    assert np.diff(truth["timestamp"]) == pytest.approx(10_000)  # 100 Hz of the stack clock
    for j, name in enumerate(names):  # every column, exactly
        np.testing.assert_array_equal(truth[name], rows[:, j], err_msg=name)
    assert {"p_W_R_x", "q_W_R_w", "gap_m", "tilt_rad", "w_hz_6", "feet_on_ground"} <= set(truth)
    np.testing.assert_allclose(truth["t_pub_s"], rows[:, 0] - PLANT_MINUS_STACK_S, atol=1e-12)
    assert merged.msg_info_dict["log_rate_hz.truth.0"] == pytest.approx(100.0)


def test_the_truth_is_on_the_stack_clock(run):
    """Matched by stamp, the true and the estimated vehicle positions agree to well under a
    millimetre while the vehicle climbs; shifted by one tick either way, they agree worse."""
    log = UlogLogSource(run["log"])
    truth, state = log.topic("truth"), log.topic("state")
    t_us = np.rint(truth["t_pub_s"] * 1e6).astype(np.int64)
    s_us = np.rint(state["t_pub_s"] * 1e6).astype(np.int64)
    assert np.array_equal(t_us, np.rint(truth["t_sample_s"] * 1e6))
    moving = np.linalg.norm(truth["v_W_R"], axis=1) > 0.2

    def errors(shift_us: int) -> tuple[np.ndarray, np.ndarray]:
        i = np.searchsorted(s_us, t_us + shift_us)
        ok = (i < len(s_us)) & (s_us[np.minimum(i, len(s_us) - 1)] == t_us + shift_us)
        e = np.linalg.norm(state["p_W_R"][i[ok]] - truth["p_W_R"][ok], axis=1)
        return e, moving[ok]

    e, m = errors(0)
    assert len(e) >= 0.99 * len(t_us), "a state estimate at (nearly) every truth stamp"
    assert m.sum() >= 100, "the vehicle flew during the run"
    assert e.max() < 2e-3, "truth and estimate agree to the millimetre"
    rms = {s: float(np.sqrt(np.mean(np.square(errors(s)[0][errors(s)[1]])))) for s in
           (-1000, 0, 1000, 10_000)}  # fmt: skip
    assert rms[0] < 0.5e-3
    assert rms[0] < 0.8 * rms[-1000] and rms[0] < 0.8 * rms[1000], rms
    assert rms[10_000] > 4 * rms[0], rms


def test_the_scenario_and_the_true_weld_are_in_the_log(run):
    from firmware_sim.config import load_scenario
    from firmware_sim.plant.pipe import PipeGeometry

    merged = ULog(str(run["log"]))
    text = "".join(merged.msg_info_multiple_dict["sim.scenario"][0])
    assert text == run["scenario"]
    log = UlogLogSource(run["log"])
    assert log.meta["scenario"]["pipe"] == yaml.safe_load(run["scenario"])["pipe"]
    # the weld plane, as the simulator's own geometry puts it
    sc = load_scenario(ROOT / "config/scenarios/nominal.yaml")
    geo = PipeGeometry(sc.pipe, sc.weld)
    plane = log.meta["truth"]["weld_plane"]
    np.testing.assert_allclose(plane["point_W_m"], geo.weld_c_W, atol=1e-12)
    np.testing.assert_allclose(plane["normal_W"], geo.weld_n_W, atol=1e-12)
    assert log.meta["truth"]["units"]["p_W_R_x"] == "m"
    assert log.meta["truth"]["plant_minus_stack_s"] == PLANT_MINUS_STACK_S
    # the analysis reads the truth as vectors by field name
    assert log.topic("truth")["p_W_R"].shape == (len(log.topic("truth")["t_s"]), 3)
    assert log.topic("truth")["w_hz"].shape[1] == 6


def test_the_stack_cpu_time_is_in_the_log(run):
    proc = UlogLogSource(run["log"]).topic("health/process")
    assert len(proc["cpu_s"]) >= DURATION_S - 1  # once per second of the stack clock
    assert np.all(np.diff(proc["cpu_s"]) >= 0.0) and np.all(np.diff(proc["wall_s"]) > 0.0)
    span = proc["t_pub_s"][-1] - proc["t_pub_s"][0]
    per_sim_s = (proc["cpu_s"][-1] - proc["cpu_s"][0]) / span
    assert 0.05 < per_sim_s < 4.0  # CPU s per simulated s: some, and within two cores
    assert proc["max_rss_kib"][-1] > 10_000


# ---- inputs that cannot make a SITL log -------------------------------------------------


def small_log(tmp_path: Path, clock_kind: str) -> Path:
    stack = load_stack(ROOT / "config/stack.yaml")
    bus = InMemoryBus()
    params = ParameterStore(stack)
    rec = build_recorder(bus, logging_config(tmp_path / "logs"), stack, 100.0, params, clock_kind)
    ex = Executive(
        bus,
        SimClock(),
        [Sensors(timing(1000, 0), "sensors"), LoggerTask(timing(100, 9), rec, 1.0, 5.0)],
        base_hz=1000,
    )
    ex.start()
    ex.run(max_ticks=300)
    ex.shutdown()
    return rec.path


def truth_file(path: Path, rows: list[str]) -> Path:
    path.write_text("t_s[s],p_W_R_x[m],p_W_R_y[m],p_W_R_z[m],gap_m[m]\n" + "".join(rows))
    return path


ROWS = [f"{0.01 * (k + 1):.2f},{k * 1e-3},0,1,0.5\n" for k in range(25)]


def test_a_small_log_merged_in_time_order(tmp_path):
    """Truth records sit among the stack's records by stamp (readers expect time order)."""
    stack_log = small_log(tmp_path, "sim")
    out = write_sitl_log(
        stack_log, truth_file(tmp_path / "t.csv", ROWS), resolved_scenario_text("nominal"),
        tmp_path / "log.ulg",
    )  # fmt: skip
    d = datasets(ULog(str(out)))
    assert len(d["truth.0"].data["timestamp"]) == 25
    assert d["truth.0"].data["gap_m"][0] == 0.5
    assert out.read_bytes()[:16] == stack_log.read_bytes()[:16]
    # In file order, every stack record before a truth record is stamped at or before it,
    # and the next stack record after it.
    truth_id = d["truth.0"].msg_id
    stamps = data_stamps(out)
    stack = [(i, t) for i, (sub, t) in enumerate(stamps) if sub != truth_id]
    truth = [(i, t) for i, (sub, t) in enumerate(stamps) if sub == truth_id]
    assert len(truth) == 25
    for i, t in truth:
        before = [u for j, u in stack if j < i]
        after = [u for j, u in stack if j > i]
        assert max(before) <= t and (not after or after[0] > t)


def data_stamps(path: Path) -> list[tuple[int, int]]:
    """``(subscription id, stamp µs)`` of every data record, in file order."""
    data, pos, out = path.read_bytes(), 16, []
    while pos + 3 <= len(data):
        size, kind = struct.unpack_from("<HB", data, pos)
        if kind == ord("D"):
            out.append(struct.unpack_from("<HQ", data, pos + 3))
        pos += 3 + size
    return out


def test_resolved_scenario_is_what_the_simulator_reads():
    from firmware_sim.config import load_scenario_data

    path = ROOT / "config/scenarios/wind_6mps.yaml"
    assert "extends" in yaml.safe_load(path.read_text())
    want = load_scenario_data(path)
    got = yaml.safe_load(resolved_scenario_text("wind_6mps"))
    assert got == {"kind": "scenario", **want}
    assert yaml.safe_load(resolved_scenario_text(str(path), seed=7))["seed"] == 7


@pytest.mark.parametrize(
    ("scenario", "message"),
    [
        ("extends: nominal\nwind: {}\n", "'extends' is not resolved"),
        ("kind: scenario\nseed: 1\n", "no 'pipe' section"),
        ("- a list\n", "expected a YAML mapping"),
        ("pipe: [unclosed\n", "invalid YAML"),
    ],
)
def test_a_bad_scenario_is_refused(tmp_path, scenario, message):
    stack_log = small_log(tmp_path, "sim")
    with pytest.raises(SitlLogError, match=message):
        write_sitl_log(stack_log, truth_file(tmp_path / "t.csv", ROWS), scenario, tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_bad_logs_and_truth_files_are_refused(tmp_path):
    scenario = resolved_scenario_text("nominal")
    good_truth = truth_file(tmp_path / "t.csv", ROWS)
    out = tmp_path / "log.ulg"
    with pytest.raises(SitlLogError, match="wall clock"):
        write_sitl_log(small_log(tmp_path / "w", "wall"), good_truth, scenario, out)
    (tmp_path / "x.ulg").write_bytes(b"not a ulog at all")
    with pytest.raises(SitlLogError, match="not a ULog file"):
        write_sitl_log(tmp_path / "x.ulg", good_truth, scenario, out)
    stack_log = small_log(tmp_path / "s", "sim")
    write_sitl_log(stack_log, good_truth, scenario, out)
    with pytest.raises(SitlLogError, match="already has a 'truth' topic"):
        write_sitl_log(out, good_truth, scenario, tmp_path / "twice.ulg")
    bad_row = truth_file(tmp_path / "b.csv", [*ROWS[:3], "0.04,x,0,1,0\n", *ROWS[4:]])
    with pytest.raises(SitlLogError, match=r"b.csv: line 5: could not convert"):
        write_sitl_log(stack_log, bad_row, scenario, out)
    with pytest.raises(SitlLogError, match="no truth rows"):
        write_sitl_log(stack_log, truth_file(tmp_path / "e.csv", []), scenario, out)
    (tmp_path / "h.csv").write_text("time,p\n0.01,1\n")
    with pytest.raises(SitlLogError, match="first column is 'time'"):
        write_sitl_log(stack_log, tmp_path / "h.csv", scenario, out)
    with pytest.raises(SitlLogError, match="cannot read the truth file"):
        write_sitl_log(stack_log, tmp_path / "missing.csv", scenario, out)
    # the simulator killed mid-line: the cut last row is left out, the rest is logged
    cut = truth_file(tmp_path / "c.csv", [*ROWS[:10], "0.11,0.0"])
    log = UlogLogSource(write_sitl_log(stack_log, cut, scenario, tmp_path / "cut.ulg"))
    assert len(log.topic("truth")["t_s"]) == 10
