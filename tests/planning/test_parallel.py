"""The check beside the validation in a forked child (flightstack.planning.parallel): the
same result as in the caller, errors come back, a cancelled child goes away."""

import numpy as np
import pytest

from flightstack.planning import parallel
from flightstack.planning.planner import Planner

pytestmark = pytest.mark.skipif(not parallel.fork_available(), reason="no fork here")


def test_background_returns_the_childs_result():
    a = np.arange(10.0)
    assert np.array_equal(parallel.Background(lambda: a * 2.0).result(), a * 2.0)


def test_background_raises_the_childs_error():
    def boom():
        raise ValueError("from the child")

    with pytest.raises(ValueError, match="from the child"):
        parallel.Background(boom).result()


def test_cancelled_background_is_gone():
    import time

    bg = parallel.Background(lambda: time.sleep(30))
    proc = bg._proc
    bg.cancel()
    assert proc is not None and not proc.is_alive()


def test_serial_fallback(monkeypatch):
    monkeypatch.setenv(parallel.SERIAL_ENV, "1")
    bg = parallel.Background(lambda: 42)
    assert bg._proc is None and bg.result() == 42


def test_parallel_check_is_the_serial_check(model, robot_cfg, control_cfg, mission, plans):
    par = Planner(model, robot_cfg, control_cfg, mission, parallel=True).plan()
    ser = plans.get("pipe_weld", mission)  # the default: serial
    a, b = par.check, ser.check
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y), name
        else:
            assert x == y, name
    assert par.summary == ser.summary
