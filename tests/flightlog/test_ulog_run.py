"""A short run on a simulated clock: every topic at its configured rate, the parameters, the
whole config, the executive's timing counters and the events, as pyulog reads them."""

from __future__ import annotations

import pytest
import yaml
from pyulog import ULog
from ulog_helpers import build_run

from flightstack.core.msgs import ParameterUpdate

DURATION_S = 2.0
RATES = {  # logging.topics of this run: every message, decimated queue, decimated latest
    "imu": 1000,
    "state": 250,
    "ref": 100,
    "mocap/*": 1000,
    "ec/features": 50,
    "health": 1000,
    "health/*": 1000,
    "events": 1000,
    "wrench": 0,
}
PUBLISHED_HZ = {"imu": 1000, "state": 1000, "ref": 500, "mocap": 100, "ec_features": 200}


def topics_of(log: ULog) -> dict[str, object]:
    """Datasets by bus topic name, from the log's bus_topic.<format>.<multi> information."""
    info = log.msg_info_dict
    return {info[f"bus_topic.{d.name}.{d.multi_id}"]: d for d in log.data_list}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ulog_run")
    ex, logger, _ = build_run(tmp, topics=RATES, default_rate_hz=20)
    ex.start()
    ex.run(max_ticks=int(DURATION_S * 1000) // 2)
    # a parameter set at run time, as the ground-station link publishes it
    update = ParameterUpdate(1.0, 1.0, path="links.silent_after_s", value=0.75, seq=1)
    ex.bus.publisher("params/set").publish(update)
    ex.run(max_ticks=int(DURATION_S * 1000) // 2)
    ex.shutdown()
    return ULog(str(logger.recorder.path)), logger


def measured_rate(ds) -> float:
    t = ds.data["t_pub_s"]
    return (len(t) - 1) / (t[-1] - t[0])


def test_every_topic_at_its_configured_rate(run):
    log, logger = run
    assert not log.file_corruption
    by_topic = topics_of(log)
    expect = {
        "imu": 1000,  # every message
        "state": 250,  # decimated from 1 kHz
        "ref": 100,  # latest at the logger's 100 Hz, from 500 Hz
        "mocap/othex": 100,
        "mocap/ee": 100,
        "ec/features": 50,
    }
    for topic, rate in expect.items():
        ds = by_topic[topic]
        assert measured_rate(ds) == pytest.approx(rate, rel=0.01), topic
        assert len(ds.data["timestamp"]) == pytest.approx(rate * DURATION_S, abs=2), topic
    assert len(by_topic["imu"].data["seq"]) == 2000
    assert list(by_topic["imu"].data["seq"]) == list(range(2000)), "every sample, in order"
    assert "wrench" not in by_topic
    # The MoCap capture time survives next to the publish time.
    mo = by_topic["mocap/ee"].data
    assert (mo["t_pub_s"] - mo["t_sample_s"]) == pytest.approx(0.005)
    assert list(mo["p_W[0]"][:3]) == [1.0, 1.0, 1.0]
    # Two components report on `health` in the same tick: both are kept.
    comps = by_topic["health"].data
    names = {bytes(int(comps[f"component[{j}]"][i]) for j in range(3)) for i in range(10)}
    assert {b"arm", b"ec\0"} <= names
    s = logger.recorder.stats
    assert s.messages_dropped == 0 and s.bus_dropped == 0


def test_timing_counters_of_the_executive_and_tasks(run):
    log, _ = run
    by_topic = topics_of(log)
    ex = by_topic["health/executive"].data
    assert len(ex["ticks"]) >= 3 and ex["ticks"][-1] >= 1500 and ex["base_hz"][0] == 1000
    for task in ("sensors", "mocap", "probe", "logger"):
        d = by_topic[f"health/task/{task}"].data
        assert d["runs"][-1] > 0 and d["exec_max_us"][-1] > 0, task
    assert "health/topic/imu" in by_topic


def test_parameters_config_and_events(run):
    log, _ = run
    p = log.initial_parameters
    assert p["executive.base_hz"] == 1000.0 and p["links.tk3.baud"] == 500000
    assert p["tasks.fc_rx.order"] == 0 and p["links.silent_after_s"] == 0.5
    assert [(round(v, 6), k) for _, k, v in log.changed_parameters] == [
        (0.75, "links.silent_after_s")
    ]
    cfg = yaml.safe_load("".join(log.msg_info_multiple_dict["config_yaml"][0]))
    assert cfg["vehicle"]["namespace"] == "othex" and cfg["links"]["mocap"]["port"] == 1511
    assert log.msg_info_dict["logger_finished"] == 1
    assert log.msg_info_dict["logger_messages_dropped"] == 0
    texts = [(m.log_level_str(), m.message) for m in log.logged_messages]
    # the probe's warnings, then the executive's closing event (the logger stops last)
    assert texts == [("WARNING", "probe: w")] * 2 + [("INFO", "executive: 3 task(s) stopped")]
