"""Daemon threads that compute a node's long service answers; a shutdown does not wait.

Python joins the threads of a ``MultiThreadedExecutor`` (a ``ThreadPoolExecutor``) when
the interpreter exits, so a node whose service callback is inside a 20 s propagation when
SIGINT or SIGTERM arrives exits only after it (measured: 21 s). With :class:`RequestThreads`
the callback hands the computation to one of ``count`` daemon threads and waits for it;
:meth:`RequestThreads.stop` (from the node's ``destroy_node``) wakes every waiting
callback at once, which then answers :class:`AbandonedError`, and refuses new calls. The
executor's threads end promptly and the interpreter exits without waiting for the daemon
still computing (pure numerics: it holds no lock, file or message another thread needs).

The threads live as long as the node, so thread-local state (the predictor's force model
per thread) is kept from one request to the next, as on the executor's threads.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import TypeVar

Result = TypeVar("Result")

_STOP = None  # a worker's queue entry that ends it


class AbandonedError(RuntimeError):
    """The computation was left unfinished: the node is shutting down."""


class RequestThreads:
    """``count`` daemon threads (named ``name-k``) that run the calls of :meth:`call`.

    Parameters
    ----------
    count : int
        Threads (>= 1): computations run at once; more calls wait in order of arrival.
    name : str
        Prefix of the threads' names.

    """

    def __init__(self, count: int, name: str) -> None:
        if count < 1:
            raise ValueError(f"RequestThreads needs at least one thread: {count!r}")
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()  # guards the two fields below
        self._waiting: set[threading.Event] = set()
        self._stopped = False
        self._threads = [threading.Thread(target=self._work, name=f"{name}-{k}", daemon=True)
                         for k in range(count)]  # fmt: skip
        for thread in self._threads:
            thread.start()

    def call(self, function: Callable[[], Result]) -> Result:
        """Return ``function()`` computed on a daemon thread (its exception is raised here).

        Raises
        ------
        AbandonedError
            :meth:`stop` came first or while waiting (the computation may go on, unseen).

        """
        done = threading.Event()
        outcome: list[tuple[Result | None, BaseException | None]] = []
        with self._lock:
            if self._stopped:
                raise AbandonedError("the node is shutting down")
            self._waiting.add(done)
        self._queue.put((function, done, outcome))
        done.wait()
        with self._lock:
            self._waiting.discard(done)
        if not outcome:
            raise AbandonedError("the node is shutting down: computation abandoned")
        result, error = outcome[0]
        if error is not None:
            raise error
        return result

    def stop(self) -> None:
        """Wake every waiting :meth:`call` (``AbandonedError``), refuse new ones, end the threads.

        A thread inside a computation ends after it, or with the interpreter (a daemon).
        """
        with self._lock:
            self._stopped = True
            waiting, self._waiting = self._waiting, set()
        for done in waiting:
            done.set()
        for _ in self._threads:
            self._queue.put(_STOP)

    def _work(self) -> None:
        while (job := self._queue.get()) is not _STOP:
            function, done, outcome = job
            if done.is_set():  # abandoned before it started
                continue
            try:
                outcome.append((function(), None))
            except Exception as error:  # noqa: BLE001 - raised again in the caller's thread
                outcome.append((None, error))
            done.set()
