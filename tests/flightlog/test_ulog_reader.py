"""The stack's own reader gives back exactly what was published, the config sections as meta,
and reads a cut log up to its last whole record."""

from __future__ import annotations

import numpy as np
import pytest
from ulog_helpers import ROOT, Sensors, build_run

from flightstack.core.clock import SimClock
from flightstack.core.msgs import Imu
from flightstack.flightlog.reader import LogReadError, UlogLogSource


class Recorder(Sensors):
    """Sensors that also keep what they published, to compare with the log."""

    def setup(self, bus):
        super().setup(bus)
        self.sent: list[Imu] = []
        pub = self.imu

        class Tap:
            def publish(_, m):
                self.sent.append(m)
                pub.publish(m)

        self.imu = Tap()


@pytest.fixture
def logged(tmp_path):
    ex, logger, _ = build_run(tmp_path, topics={"imu": 1000, "state": 100})
    sensors = Recorder(ex.tasks[0].timing, "sensors")
    ex.tasks[0] = sensors
    ex.start()
    ex.run(max_ticks=1000)
    ex.shutdown()
    return UlogLogSource(logger.recorder.path), sensors, logger.recorder.path


def test_values_are_exactly_the_published_ones(logged):
    log, sensors, _ = logged
    imu = log.topic("imu")
    assert len(imu["seq"]) == len(sensors.sent) == 1000
    np.testing.assert_array_equal(imu["seq"], [m.seq for m in sensors.sent])
    np.testing.assert_array_equal(imu["gyro_R"], np.array([m.gyro_R for m in sensors.sent]))
    np.testing.assert_array_equal(imu["t_pub_s"], [m.t_pub_s for m in sensors.sent])
    assert imu["gyro_R"].shape == (1000, 3)
    assert {"mocap/othex", "mocap/ee", "health", "health/executive"} <= set(log.topics())
    # `health` is decimated to the default 100 Hz here: one report per 10 ms, whoever sent it
    # (arm and ec report in the same tick: ec is not kept; the shipped config keeps all).
    health = log.topic("health")
    assert "arm" in set(health["component"]) and "ec" not in set(health["component"])
    assert np.diff(health["t_pub_s"]).min() >= 0.0095
    st = log.topic("state")
    assert len(st["t_pub_s"]) == pytest.approx(100, abs=1)
    assert (st["t_pub_s"] - st["t_sample_s"]) == pytest.approx(0.002)


def test_meta_holds_the_config_sections_and_the_log_counters(logged):
    log, _, _ = logged
    assert log.meta["executive"]["base_hz"] == 1000
    from flightstack.config.stack import load_stack

    shipped = load_stack(ROOT / "config/stack.yaml").control.position.kp_n_per_m
    assert log.meta["control"]["position"]["kp_n_per_m"] == list(shipped)
    u = log.meta["ulog"]
    assert u["finished"] and u["parameters"]["executive.base_hz"] == 1000.0
    assert u["info"]["clock"] == "sim" and u["dropouts_ms"] == []
    with pytest.raises(LogReadError, match="no topic 'wrench'"):
        log.topic("wrench")


def test_a_cut_log_reads_up_to_its_last_whole_record(logged, tmp_path):
    _, _, path = logged
    data = path.read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(data[: len(data) * 2 // 3 + 7])  # inside a record
    log = UlogLogSource(cut)
    seq = log.topic("imu")["seq"]
    assert 300 < len(seq) < 1000 and list(seq) == list(range(len(seq)))
    assert not log.meta["ulog"]["finished"]
    (tmp_path / "bad.ulg").write_bytes(b"not a log")
    with pytest.raises(LogReadError, match="not a ULog file"):
        UlogLogSource(tmp_path / "bad.ulg")


def test_extra_meta_is_kept(tmp_path):
    from ulog_helpers import logging_config

    from flightstack.config.stack import load_stack
    from flightstack.core.bus import InMemoryBus
    from flightstack.gcs.params import ParameterStore
    from flightstack.tasks.logger import build_recorder

    stack = load_stack(ROOT / "config/stack.yaml")
    rec = build_recorder(
        InMemoryBus(),
        logging_config(tmp_path),
        stack,
        100.0,
        ParameterStore(stack),
        "sim",
        meta={"calibration": {"angle_rad": 0.5, "scale": [1.0, 2.0]}},
    )
    rec.step(0.0)
    rec.close(0.01, 5.0)
    assert UlogLogSource(rec.path).meta["calibration"] == {"angle_rad": 0.5, "scale": [1.0, 2.0]}
    assert SimClock  # the helpers' clock, imported for the type of run above
