"""fit_windows: a network's fixed windows fitted as batches, here and over processes.

A real simulated network (two-body truth for speed): three GEO objects seen around the clock
by AMOS at night and by a daylight sensor 60 km away (Sun limit 90 deg), so no silence ever
separates two nights; the tracking store cuts fixed daily windows, every window closed at
one boundary is estimated at that boundary.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest
from helpers.estimator_harness import NETWORK_SCENARIO
from scipy.stats import chi2

from geosync_estimator.core.batch import (
    STATUS_INSUFFICIENT_DATA,
    STATUS_INTERNAL_ERROR,
    BatchSettings,
)
from geosync_estimator.core.fit_workers import FitWorkers
from geosync_estimator.core.tracking import TrackedObservation, TrackingConfig, TrackingStore
from geosync_estimator.core.window_batch import WindowJob, fit_windows
from geosync_estimator.core.window_fit import (
    START_IOD,
    START_PREVIOUS,
    PriorEstimate,
    WindowFitConfig,
    WindowFitOutcome,
)
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.evaluation import state_error, truth_states
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

CONFIG = WindowFitConfig(forces="twobody", settings=BatchSettings(step=60.0))
D2_POSITION_999 = float(chi2.ppf(0.999, 3))  # chi-square, 3 dof, P(d2 > .) = 0.001


@pytest.fixture(scope="module")
def network():
    """The simulation, its sites and its fixed windows grouped by boundary (oldest first)."""
    sim = simulate(scenario_from_dict(NETWORK_SCENARIO))
    sites = {s.site_id: Site(s.latitude, s.longitude, s.height, s.site_id) for s in sim.sites}
    store = TrackingStore(TrackingConfig(window_mode="fixed", close_latency=0.0))
    silence = TrackingStore(TrackingConfig())
    for site_id, site in sites.items():
        store.set_site(site_id, site)
        silence.set_site(site_id, site)
    for o in sim.observations:
        obs = TrackedObservation(o.object_id, o.site_id,
                                 Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec), o.azimuth,
                                 o.elevation, o.sigma_azimuth, o.sigma_elevation)  # fmt: skip
        assert store.add(obs).accepted and silence.add(obs).accepted
    assert silence.pop_ready() == []  # the network leaves no 3 h silence
    store.close_nights()
    boundaries: dict[Epoch, list] = {}
    for window in store.pop_ready():
        boundaries.setdefault(window.epoch, []).append(window)
    return sim, sites, list(boundaries.values())


def _jobs(windows, sites, priors=None) -> list[WindowJob]:
    return [WindowJob(w.observations, tuple(sites[o.site_id] for o in w.observations),
                      (priors or {}).get(w.object_id), w.epoch) for w in windows]  # fmt: skip


def _prior(outcome: WindowFitOutcome) -> PriorEstimate:
    r = outcome.result
    return PriorEstimate(outcome.epoch, r.cartesian, r.covariance_cartesian, r.method)


def _close(a: WindowFitOutcome, b: WindowFitOutcome) -> None:
    """The same outcome of one window fitted in two different batches.

    Same observations, start and force model; a batch may differ only by its shared grid
    (spanning every window of the batch), i.e. by RK5 truncation at the 60 s step (< 1e-6 m
    over days for two-body, ``BatchSettings.step``), far below what the fit resolves. Each
    fit stops once its correction is below ``step_tol`` formal sigmas, so each is within
    ``step_tol`` sigma of the minimum and the two within 2 ``step_tol`` sigma of each other.
    """
    assert (a.status, a.initial_guess, a.apriori_weighted) == (
        b.status, b.initial_guess, b.apriori_weighted)  # fmt: skip
    assert a.epoch == b.epoch and a.message == b.message
    if a.result is None:
        assert b.result is None
        return
    sigma = np.sqrt(np.diag(a.result.covariance_cartesian))
    bound = 2.0 * CONFIG.settings.step_tol * sigma
    assert np.all(np.abs(a.result.cartesian - b.result.cartesian) <= bound)


def test_windows_closed_at_one_boundary_are_one_batch_within_their_covariance(network):
    sim, sites, boundaries = network
    assert [len(windows) for windows in boundaries] == [3, 3, 3]
    outcomes, priors = [], {}
    for windows in boundaries[1:]:  # days (0, 1), then (1, 2) from the priors
        batch = fit_windows(_jobs(windows, sites, priors), "hybrid", CONFIG)
        outcomes.append(batch)
        priors = {w.object_id: _prior(o) for w, o in zip(windows, batch, strict=True)}
    for windows, batch in zip(boundaries[1:], outcomes, strict=True):
        for window, outcome in zip(windows, batch, strict=True):
            assert outcome.converged, outcome.message
            assert outcome.epoch == window.epoch  # the boundary, shared by the batch
            (spec,) = [o for o in sim.scenario.objects if o.id == window.object_id]
            (truth,) = truth_states(spec, [outcome.epoch])
            error = state_error(outcome.result.cartesian, truth,
                                outcome.result.covariance_cartesian)  # fmt: skip
            assert error.mahalanobis2_position < D2_POSITION_999, (window.object_id, error)
    assert {o.initial_guess for o in outcomes[0]} == {START_IOD}
    assert {(o.initial_guess, o.apriori_weighted) for o in outcomes[1]} == {
        (START_PREVIOUS, True)}  # fmt: skip
    assert len({o.seconds for o in outcomes[0]}) == 1  # one batch, one wall time


def test_each_window_of_a_batch_has_the_outcome_it_has_alone(network):
    """A batch mixing a good window, a prior that fails (unbound: IOD next), too few
    observations and an empty window: each outcome is the one of its window fitted alone."""
    sim, sites, boundaries = network
    windows = boundaries[1]
    first = fit_windows(_jobs(windows[:1], sites), "hybrid", CONFIG)[0]
    x = first.result.cartesian
    unbound = PriorEstimate(first.epoch - 3600.0, np.concatenate([x[:3], 3.0 * x[3:]]))
    good, bad = _jobs(windows[1:3], sites, {windows[2].object_id: unbound})
    tiny = WindowJob(good.observations[:3], good.sites[:3], None, good.epoch)
    empty = WindowJob((), (), None, good.epoch)
    jobs = [good, bad, tiny, empty]
    together = fit_windows(jobs, "hybrid", CONFIG)
    alone = [fit_windows([job], "hybrid", CONFIG)[0] for job in jobs]
    for a, b in zip(together, alone, strict=True):
        _close(a, b)
    assert together[0].converged and together[1].converged
    assert together[1].initial_guess == START_IOD
    assert "fit from previous estimate failed" in together[1].message
    assert [o.status for o in together[2:]] == [STATUS_INSUFFICIENT_DATA] * 2


@pytest.mark.slow
def test_two_worker_processes_give_the_outcomes_of_one(network):
    sim, sites, boundaries = network
    jobs = _jobs(boundaries[1], sites)  # one epoch: chunks of two and one window
    here = fit_windows(jobs, "hybrid", CONFIG, workers=1)
    spread = fit_windows(jobs, "hybrid", CONFIG, workers=2)
    for a, b in zip(here, spread, strict=True):
        _close(a, b)
    assert all(o.converged for o in here)


@pytest.mark.slow
def test_a_killed_worker_is_an_internal_error_and_the_pool_recovers(network):
    sim, sites, boundaries = network
    jobs = _jobs(boundaries[1], sites)
    pool = FitWorkers(1)
    killed = []

    def kill_the_worker() -> None:  # as soon as it exists: it dies holding its chunk
        deadline = time.monotonic() + 60.0
        while not pool.pids() and time.monotonic() < deadline:
            time.sleep(0.001)
        for pid in pool.pids():
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    try:
        killer = threading.Thread(target=kill_the_worker)
        killer.start()
        broken = fit_windows(jobs, "hybrid", CONFIG, pool)
        killer.join()
        assert killed
        for outcome in broken:
            assert outcome.status == STATUS_INTERNAL_ERROR and outcome.result is None
            assert "worker process failed: BrokenProcessPool" in outcome.message
            assert outcome.epoch == boundaries[1][0].epoch
        again = fit_windows(jobs, "hybrid", CONFIG, pool)  # new processes
        assert all(o.converged for o in again), [o.message for o in again]
        assert not set(killed) & set(pool.pids())
    finally:
        pool.close()
