"""The workers for one-shot heavy jobs (a thread, the daemon's child process): results handed
back, errors too, one at a time; the child's death fails only its pending jobs."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from flightstack.core.worker import START_TIMEOUT_S, Job, ProcessWorker, Worker, WorkerDied


def test_a_job_runs_off_the_callers_thread_and_its_result_comes_back():
    w = Worker("test")
    try:
        caller = threading.get_ident()
        job = w.submit("ident", threading.get_ident)
        assert job.wait(2.0) and job.done
        assert job.result() != caller
        assert job.duration_s >= 0.0 and w.jobs_run == 1
    finally:
        w.stop()


def test_an_error_is_raised_to_the_taker_and_the_worker_goes_on():
    w = Worker("test")
    try:

        def boom():
            raise ValueError("no trajectory")

        bad = w.submit("bad", boom)
        good = w.submit("good", lambda: 42)
        assert good.wait(2.0)
        with pytest.raises(ValueError, match="no trajectory"):
            bad.result()
        assert good.result() == 42
    finally:
        w.stop()


def test_jobs_run_in_order_and_a_pending_one_is_not_done():
    w = Worker("test")
    gate = threading.Event()
    order = []
    try:
        first = w.submit("first", lambda: (gate.wait(2.0), order.append(1)))
        second = w.submit("second", lambda: order.append(2))
        time.sleep(0.02)
        assert not first.done and not second.done
        with pytest.raises(RuntimeError, match="not done"):
            second.result()
        gate.set()
        assert second.wait(2.0) and order == [1, 2]
    finally:
        w.stop()


def test_a_job_object_is_what_submit_returns():
    w = Worker("test")
    try:
        assert isinstance(w.submit("x", lambda: None), Job)
    finally:
        w.stop()


# ---- the daemon's worker: a child process ------------------------------------------------------

# (module-level: a job is sent to the child by name)


def _pid() -> int:
    return os.getpid()


def _boom(text: str) -> None:
    raise ValueError(text)


def _sum_of(shared: dict, key: str) -> float:
    shared["calls"] = shared.get("calls", 0) + 1  # the child's copy, kept between jobs
    return float(np.sum(shared[key])), shared["calls"]


def _sleep(s: float) -> float:
    time.sleep(s)
    return s


@pytest.fixture
def pw():
    w = ProcessWorker("test-jobs", nice=0)
    yield w
    w.stop()


def test_a_process_job_runs_in_another_process_and_its_result_comes_back(pw):
    job = pw.submit("pid", _pid)
    assert job.wait(START_TIMEOUT_S) and job.result() == pw.pid != os.getpid()
    assert pw.jobs_run == 1 and job.duration_s >= 0.0


def test_a_process_job_error_is_raised_to_the_taker_and_the_worker_goes_on(pw):
    bad = pw.submit("bad", _boom, "no trajectory")
    good = pw.submit("good", _pid)
    assert good.wait(START_TIMEOUT_S) and bad.done
    with pytest.raises(ValueError, match="no trajectory") as e:
        bad.result()
    assert any("worker's process" in n for n in e.value.__notes__)
    assert good.result() == pw.pid


def test_a_shared_object_is_sent_once_and_stays_the_childs(pw):
    big = {"plan": np.arange(1_000_000, dtype=float)}
    h = pw.share(big)
    first = pw.submit("sum", _sum_of, h, "plan")
    second = pw.submit("sum", _sum_of, h, "plan")
    assert second.wait(START_TIMEOUT_S)
    assert first.result() == (float(big["plan"].sum()), 1)
    assert second.result() == (float(big["plan"].sum()), 2)  # the same copy, not re-sent
    assert "calls" not in big  # the caller's object is not touched


def test_a_job_that_cannot_be_sent_fails_alone(pw):
    bad = pw.submit("lambda", lambda: 1)  # no module-level name: cannot be pickled
    assert bad.done
    with pytest.raises(TypeError, match="cannot be sent"):
        bad.result()
    assert pw.submit("pid", _pid).wait(START_TIMEOUT_S)


def test_a_killed_process_fails_its_pending_job_and_a_new_one_takes_the_next(pw):
    h = pw.share({"plan": np.ones(10)})
    assert pw.submit("pid", _pid).wait(START_TIMEOUT_S)
    pending = pw.submit("slow", _sleep, 30.0)
    time.sleep(0.2)
    os.kill(pw.pid, signal.SIGKILL)
    assert pending.wait(5.0)
    with pytest.raises(WorkerDied, match="ended"):
        pending.result()
    after = pw.submit("sum", _sum_of, h, "plan")  # a new child, the shared object sent again
    assert after.wait(START_TIMEOUT_S) and after.result() == (10.0, 1)
    assert pw.restarts == 1


def test_a_stopped_worker_refuses_jobs(pw):
    pw.stop()
    job = pw.submit("pid", _pid)
    with pytest.raises(WorkerDied, match="stopped"):
        job.result()


def test_a_lockstep_wait_returns_the_time_waited_and_names_a_job_too_slow():
    w = Worker("test")
    gate = threading.Event()
    try:
        slow = w.submit("slow", gate.wait, 5.0)
        with pytest.raises(RuntimeError, match=r"making the plan took over 0\.05 s"):
            slow.wait_lockstep(0.05, "making the plan")
        gate.set()
        waited = w.submit("quick", time.sleep, 0.02).wait_lockstep(2.0, "quick")
        assert 0.015 <= waited < 2.0
    finally:
        gate.set()
        w.stop()
