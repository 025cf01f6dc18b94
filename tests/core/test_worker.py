"""The worker for one-shot heavy jobs: results handed back, errors too, one at a time."""

from __future__ import annotations

import threading
import time

import pytest

from flightstack.core.worker import Job, Worker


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
