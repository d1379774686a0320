"""The estimator's errors cross process boundaries as themselves (a real FitWorkers pool).

``EstimationError`` (and ``InsufficientDataError``, ``IodError``) and the propagator's
``ElementError`` take several constructor arguments; ``Exception``'s own pickling passes only
the formatted message, so they did not unpickle, and an error a worker raised or returned
broke the whole pool (``BrokenProcessPool``: every chunk of the batch lost). Each now pickles
with its type, message and fields, and FitWorkers gets the real types back from its
processes (forkserver children, over real pipes).
"""

from __future__ import annotations

import copy
import pickle

import pytest

from geosync_estimator.core.batch import BatchSettings, EstimationError, InsufficientDataError
from geosync_estimator.core.fit_workers import FitWorkers
from geosync_estimator.core.iod import IodError
from geosync_propagator.core.constants import A_GEO
from geosync_propagator.core.elements import UnboundOrbitError, hub_from_keplerian

ERRORS = [EstimationError("step must be positive", -1.0),
          InsufficientDataError("too few observations", 2),
          IodError("no bound orbit", {"iterate": 7, "e": 1.2})]  # fmt: skip


def _same(again: Exception, error: Exception) -> None:
    assert type(again) is type(error)
    assert str(again) == str(error)
    assert vars(again) == vars(error)
    assert again.status == error.status


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
def test_an_estimation_error_round_trips_with_its_type_message_and_fields(error):
    error.add_note("raised in a worker")
    for again in (pickle.loads(pickle.dumps(error)), copy.copy(error)):
        _same(again, error)
        assert (again.reason, again.value) == (error.reason, error.value)


@pytest.mark.slow
def test_errors_come_back_from_worker_processes_as_themselves():
    pool = FitWorkers(2)
    try:
        # returned as values (what a chunk function does with a window's error): copy.copy
        # in the worker, the errors pickled there and back
        element = UnboundOrbitError("e", 1.5, "Keplerian eccentricity must be in [0, 1)")
        returned = pool.run(copy.copy, [*ERRORS, element], lambda chunk, reason: reason)
        for again, error in zip(returned, [*ERRORS, element], strict=True):
            assert type(again) is type(error) and str(again) == str(error)
            assert vars(again) == vars(error)
        workers = pool.pids()
        assert len(workers) == 2

        # raised in the worker by the real functions: the chunk's failure names the real
        # type, and the other chunks of the batch are answered (the pool did not break)
        failed = pool.run(BatchSettings, ["no-such-stm", "full"], lambda chunk, reason: reason)
        assert failed[0] == ("EstimationError: stm must be one of ('two-body', 'full'): "
                             "'no-such-stm'"), failed[0]
        assert failed[1] == BatchSettings("full")
        bad_orbit = (A_GEO, 1.5, 0.1, 0.0, 0.0, 0.0)
        failed = pool.run(hub_from_keplerian, [bad_orbit], lambda chunk, reason: reason)
        assert failed[0].startswith("UnboundOrbitError: e = 1.5: "), failed[0]
        assert pool.pids() == workers  # the same processes: nothing broke
    finally:
        pool.close()
