"""The SITL launcher turns SIGTERM, SIGHUP and SIGINT into its Ctrl-C path (children stopped,
folder written) once, and gives the handlers back afterwards."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from othex_ground.sitl import _signals_interrupt


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_signal_is_the_ctrl_c_path_once_then_the_handlers_come_back(sig):
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)}
    with pytest.raises(KeyboardInterrupt), _signals_interrupt():
        os.kill(os.getpid(), sig)
        raise AssertionError("the signal did not interrupt")  # (never reached)
    assert {s: signal.getsignal(s) for s in before} == before


def test_a_second_signal_during_the_clean_up_is_ignored():
    cleaned = []
    with pytest.raises(KeyboardInterrupt), _signals_interrupt():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            raise AssertionError("the signal did not interrupt")
        finally:
            os.kill(os.getpid(), signal.SIGTERM)  # ignored: the clean-up goes on
            cleaned.append(True)
    assert cleaned == [True]


def test_off_the_main_thread_nothing_is_installed():
    seen = []

    def run():
        with _signals_interrupt():
            seen.append(signal.getsignal(signal.SIGTERM))

    before = signal.getsignal(signal.SIGTERM)
    t = threading.Thread(target=run)
    t.start()
    t.join()
    assert seen == [before]
