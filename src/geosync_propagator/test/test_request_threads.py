"""RequestThreads: calls computed on daemon threads; stop() releases the waiting callers."""

from __future__ import annotations

import threading

import pytest

from geosync_propagator.request_threads import AbandonedError, RequestThreads

#: s, longest wait for something another thread does at once (thread switches, ~1e-4 s
#: each on an idle core); generous for a loaded machine, and still finite if it never does.
PROMPT_S = 30.0


def test_a_call_returns_the_value_or_raises_the_error_of_its_function():
    threads = RequestThreads(2, "test")
    try:
        assert threads.call(lambda: threading.current_thread().name).startswith("test-")
        with pytest.raises(ZeroDivisionError):
            threads.call(lambda: 1 / 0)
        assert threads.call(lambda: threading.current_thread().daemon)
    finally:
        threads.stop()


def test_the_same_threads_serve_every_call():
    threads = RequestThreads(1, "test")
    try:
        names = {threads.call(lambda: threading.get_ident()) for _ in range(5)}
        assert len(names) == 1
    finally:
        threads.stop()


def test_stop_releases_a_caller_whose_computation_is_still_running():
    threads = RequestThreads(1, "test")
    started, release = threading.Event(), threading.Event()
    outcome = []

    def long() -> str:
        started.set()
        release.wait(PROMPT_S)
        return "finished"

    def caller() -> None:
        try:
            outcome.append(threads.call(long))
        except AbandonedError as error:
            outcome.append(error)

    waiting = threading.Thread(target=caller)
    waiting.start()
    try:
        assert started.wait(PROMPT_S)
        threads.stop()
        waiting.join(PROMPT_S)
        # released while `long` still runs: it could only finish once `release` is set
        assert not waiting.is_alive() and isinstance(outcome[0], AbandonedError), outcome
        with pytest.raises(AbandonedError):  # and nothing new is accepted
            threads.call(lambda: "late")
    finally:
        release.set()


def test_at_least_one_thread():
    with pytest.raises(ValueError, match="at least one"):
        RequestThreads(0, "test")
