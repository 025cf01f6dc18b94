"""The flight-log readers, fuzzed from a real log: the ULog reader (``UlogLogSource``, behind
``open_log``) and the ``.npz`` recordings. A file either reads, or raises the one documented
error (:class:`LogReadError`, alias ``LogFormatError``) naming the file; a log cut anywhere
reads up to its last whole record, with exactly the messages published before the cut."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from fuzz_helpers import ROOT, fuzz_settings, mutated_bytes
from hypothesis import example, given
from hypothesis import strategies as st

from flightstack.config.logging import LoggingConfig
from flightstack.config.stack import load_stack
from flightstack.core.bus import InMemoryBus
from flightstack.core.clock import SimClock
from flightstack.core.executive import Executive, Task, TaskTiming
from flightstack.core.msgs import Imu
from flightstack.core.validate import from_mapping
from flightstack.flightlog import ulog
from flightstack.flightlog.reader import LogReadError
from flightstack.gcs.params import ParameterStore
from flightstack.tasks.logger import LoggerTask, build_recorder
from othex_ground.analyze.logsource import LogFormatError, open_log, write_npz_log

TICKS = 200


class Sensors(Task):
    outputs = ("imu",)

    def setup(self, bus):
        self.imu = bus.publisher("imu", Imu)
        self.k = 0

    def step(self, t_s):
        self.imu.publish(Imu(t_s, t_s, seq=self.k, gyro_R=[0.1, 0.2, self.k * 1e-3]))
        self.k += 1


@pytest.fixture(scope="module")
def real_log(tmp_path_factory) -> bytes:
    """A log the project's logger wrote: 200 IMU messages at 1 kHz, config as metadata."""
    d = tmp_path_factory.mktemp("log")
    stack = load_stack(ROOT / "config/stack.yaml")
    section = yaml.safe_load((ROOT / "config/stack.yaml").read_text())["logging"]
    cfg = from_mapping(LoggingConfig, {**section, "directory": str(d / "logs")})
    bus, params = InMemoryBus(), ParameterStore(stack)
    recorder = build_recorder(bus, cfg, stack, 100.0, params, "sim")
    timing = TaskTiming(rate_hz=100.0, budget_us=5000, order=200)
    logger = LoggerTask(timing, recorder, 1.0, 5.0, params)
    sensors = Sensors(TaskTiming(rate_hz=1000.0, budget_us=500, order=0), "sensors")
    ex = Executive(bus, SimClock(), [sensors, logger], base_hz=1000, report_period_s=0.5)
    ex.start()
    ex.run(max_ticks=TICKS)
    ex.shutdown()
    return logger.recorder.path.read_bytes()


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzzed")


def test_the_real_log_reads_exactly(real_log, work):
    p = work / "real.ulg"
    p.write_bytes(real_log)
    log = open_log(p)
    np.testing.assert_array_equal(log.topic("imu")["seq"], np.arange(TICKS))
    assert log.meta["ulog"]["finished"] and log.meta["executive"]["base_hz"] == 1000


def _read(work, raw: bytes):
    p = work / "fuzzed.ulg"
    p.write_bytes(raw)
    try:
        log = open_log(p)
    except LogReadError as e:
        assert str(p) in str(e)
        return None
    for topic in log.topics():  # every topic is columns of one length
        cols = log.topic(topic)
        assert len({len(v) for v in cols.values()}) <= 1, topic
    return log


@fuzz_settings(150)
@given(data=st.data())
def test_a_log_cut_anywhere_reads_up_to_the_cut(real_log, work, data):
    n = data.draw(st.integers(16, len(real_log)), label="kept bytes")
    log = _read(work, real_log[:n])
    assert log is not None, "a cut log is always readable"
    if log.has("imu"):  # the messages before the cut, in order, exactly
        seq = log.topic("imu")["seq"]
        np.testing.assert_array_equal(seq, np.arange(len(seq)))


@fuzz_settings(200)
@given(data=st.data())
def test_mutated_logs_read_or_raise_log_read_error(real_log, work, data):
    # mutate the definitions, where the parser branches most, as often as the data
    head = data.draw(st.booleans(), label="in the definitions")
    cut = len(real_log) // 8
    if head:
        raw = data.draw(mutated_bytes(real_log[:cut]), label="head") + real_log[cut:]
    else:
        raw = data.draw(mutated_bytes(real_log), label="raw")
    _read(work, raw)


def _record(kind: str, body: bytes) -> bytes:
    return ulog.record(kind, body)


records = st.sampled_from("BIMPFADOLS\0").flatmap(
    lambda k: st.binary(max_size=40).map(lambda b: _record(k, b))
)


@fuzz_settings(200)
@given(st.lists(records, max_size=12))
@example([_record("D", b"\x01")])  # shorter than a subscription id
@example([_record("A", b"\x00")])  # shorter than multi id + subscription id
@example([_record("I", b"")])  # no key length
@example([_record("I", b"\x05\xff\xfe")])  # a key that is not UTF-8
@example([_record("O", b"")])  # no duration
@example(
    [
        _record("F", b"x:uint8_t[z] a;"),
        _record("A", b"\x00\x01\x00x"),
        _record("D", b"\x01\x00\x07"),
    ]
)
@example([_record("M", b"\x00\x16char[3] config_yaml[[["), _record("A", b"\x00\x01\x00x")])
def test_any_records_after_a_valid_header(work, recs):
    """Well-framed records of every type with random bodies: the reader's own decoding."""
    _read(work, ulog.file_header(0) + ulog.flag_bits() + b"".join(recs))


@fuzz_settings(100)
@given(st.binary(max_size=300))
def test_random_bytes(work, raw):
    assert _read(work, raw) is None or raw[:7] == ulog.MAGIC


# ---- .npz recordings -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real_npz(work) -> bytes:
    p = work / "real.npz"
    cols = {"t_pub_s": np.arange(5.0), "seq": np.arange(5), "gyro_R": np.ones((5, 3))}
    write_npz_log(p, {"imu": cols}, {"inspection": {"a": 1}})
    back = open_log(p)
    np.testing.assert_array_equal(back.topic("imu")["gyro_R"], cols["gyro_R"])
    assert back.meta == {"inspection": {"a": 1}}
    return p.read_bytes()


@fuzz_settings(150)
@given(data=st.data())
def test_mutated_npz_recordings_read_or_raise_log_format_error(real_npz, work, data):
    raw = data.draw(mutated_bytes(real_npz) | st.binary(max_size=200), label="raw")
    p = work / "fuzzed.npz"
    p.write_bytes(raw)
    try:
        open_log(p)
    except LogFormatError as e:
        assert str(p) in str(e)
