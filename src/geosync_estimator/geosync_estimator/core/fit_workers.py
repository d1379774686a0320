"""A pool of worker processes for batch fits, kept alive between batches.

``concurrent.futures.ProcessPoolExecutor`` with the ``forkserver`` start method: the
processes are forked from a fresh server process started by exec, never from the caller,
which may run rclpy and DDS threads (forking a multi-threaded process copies locks held by
threads that do not exist in the child). Each process loads the EOP table the caller uses
(``eop_file``, ``timescales.set_eop_file``) once, in its initializer; the rest of the force
model's data (gravity field, ephemerides) is loaded and memoised by the first fit it runs.

A worker that dies (a crash, the OOM killer, ``kill -9``) breaks the whole executor
(``BrokenProcessPool``): every chunk not finished by then is answered by ``on_failure``
with the reason, and the pool starts new processes at the next :meth:`FitWorkers.run`. No
exception from a worker reaches the caller.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import TypeVar

from geosync_propagator.core.timescales import set_eop_file

Chunk = TypeVar("Chunk")
Result = TypeVar("Result")


def _initialise(eop_file: str) -> None:
    """Load ``eop_file`` (the caller's EOP table; "" = the shipped one) in a worker."""
    if eop_file:
        set_eop_file(eop_file)


class FitWorkers:
    """``count`` worker processes (started at the first :meth:`run`), for many batches.

    Parameters
    ----------
    count : int
        Processes (>= 1).
    eop_file : str
        The caller's IERS finals2000A file ("" = the table shipped by astropy-iers-data).

    """

    def __init__(self, count: int, eop_file: str = "") -> None:
        if count < 1:
            raise ValueError(f"FitWorkers needs at least one process: {count!r}")
        self.count = count
        self._eop_file = eop_file
        self._executor: ProcessPoolExecutor | None = None

    def _pool(self) -> ProcessPoolExecutor:
        if self._executor is None:
            self._executor = ProcessPoolExecutor(
                self.count, mp_context=multiprocessing.get_context("forkserver"),
                initializer=_initialise, initargs=(self._eop_file,))  # fmt: skip
        return self._executor

    def pids(self) -> list[int]:
        """Process ids of the running workers (none before the first :meth:`run`)."""
        if self._executor is None:
            return []
        return [p.pid for p in self._executor._processes.values()]  # noqa: SLF001 - no API

    def run(self, function: Callable[[Chunk], Result], chunks: Sequence[Chunk],
            on_failure: Callable[[Chunk, str], Result]) -> list[Result]:
        """Return ``function(chunk)`` for every chunk, computed in the worker processes.

        ``function`` must be a module-level function (it is pickled by reference). A chunk
        whose worker failed (``BrokenProcessPool`` or an exception raised in ``function``)
        is answered by ``on_failure(chunk, reason)`` in the calling process.
        """
        futures = [self._pool().submit(function, chunk) for chunk in chunks]
        results = []
        broken = False
        for chunk, future in zip(chunks, futures, strict=True):
            try:
                results.append(future.result())
            except Exception as error:  # noqa: BLE001 - a worker's fault is the chunk's status
                broken = broken or isinstance(error, BrokenProcessPool)
                results.append(on_failure(chunk, f"{type(error).__name__}: {error}"))
        if broken:
            self.close()  # new processes at the next run
        return results

    def close(self) -> None:
        """Stop the processes (a running chunk is abandoned); :meth:`run` starts new ones."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None
