"""Fixed windows of a catalogue fitted as batches (``fit_windows``) vs one window at a time.

Scenario: ``geosync scenario catalogue --objects N`` (``catalogue.catalogue_scenario``: the
seeded GEO population, the four-site network with its weather gaps, the 2-night survey),
simulated by ``geosync simulate``'s ``simulate`` (one object at a time). The observations go
through a fixed-window ``TrackingStore`` (daily periods at UTC midnight, N = 2) as the node
feeds them; the windows closed at the last boundary (days 0 and 1, one per observed object,
one shared epoch) are fitted in the hybrid space with the estimator's default force model,
each from its truth at the scenario start perturbed by ~1 km / 0.1 m/s (seeded; no
covariance: a start, not an a priori), as a refit from the previous estimate starts:

* ``fit_window`` of each window in turn (what the node did before batches);
* ``fit_windows`` of all of them: one batch, lock-step (``catalogue_fit.fit_batch_many``);
* ``fit_windows`` with ``workers`` processes (``FitWorkers``, started and warmed up by a first
  batch, then timed on a second: the node keeps its processes between batches).

Printed: wall time (and this process's CPU time for the in-process runs: the workers' CPU is
in their processes), per window, the ratio of each to the one-at-a-time run, and the statuses
(all must agree). Usage: ``.venv/bin/python bench/bench_window_batch.py [--objects 64]
[--workers 2] [--seed 1]`` (16 objects: 3 min to simulate and 4 min to fit on this 2-core
machine at load 5; the simulation is one object at a time).
"""

from __future__ import annotations

import argparse
import math
import time
from collections import Counter

import numpy as np

from geosync_estimator.core.batch import STATUS_NAMES
from geosync_estimator.core.fit_workers import FitWorkers
from geosync_estimator.core.tracking import TrackedObservation, TrackingConfig, TrackingStore
from geosync_estimator.core.window_batch import WindowJob, fit_window, fit_windows
from geosync_estimator.core.window_fit import PriorEstimate, WindowFitConfig
from geosync_propagator.core.constants import GM_DEFAULT
from geosync_propagator.core.elements import convert
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.catalogue import catalogue_scenario
from geosync_sim_sensor.core.simulator import simulate

START_SIGMA = (1000.0, 0.1)  # m, m/s: the refit's start error per axis * sqrt(3)


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(start: tuple[float, float]) -> tuple[float, float]:
    wall, cpu = _clock()
    return wall - start[0], cpu - start[1]


def catalogue_windows(n_objects: int, seed: int) -> tuple[list[WindowJob], float]:
    """The jobs of the windows closed at the last boundary, and the seconds to make them."""
    started = time.perf_counter()
    scenario, _ = catalogue_scenario(n_objects, seed)
    sim = simulate(scenario)
    store = TrackingStore(TrackingConfig(window_mode="fixed", close_latency=0.0))
    sites = {s.site_id: Site(s.latitude, s.longitude, s.height, s.site_id) for s in sim.sites}
    for site_id, site in sites.items():
        store.set_site(site_id, site)
    for o in sim.observations:
        store.add(TrackedObservation(o.object_id, o.site_id,
                                     Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec),
                                     o.azimuth, o.elevation, o.sigma_azimuth,
                                     o.sigma_elevation))  # fmt: skip
    store.close_nights()
    windows = store.pop_ready()
    last = max(w.epoch for w in windows)
    specs = {o.id: o for o in scenario.objects}
    rng = np.random.default_rng(seed)
    jobs = []
    for w in (w for w in windows if w.epoch == last):
        spec = specs[w.object_id]
        truth = convert(np.array(spec.keplerian), "keplerian", "cartesian", mu=GM_DEFAULT)
        error = np.concatenate([rng.normal(0.0, START_SIGMA[0] / math.sqrt(3), 3),
                                rng.normal(0.0, START_SIGMA[1] / math.sqrt(3), 3)])
        prior = PriorEstimate(Epoch.from_utc_iso(spec.epoch), truth + error)
        jobs.append(WindowJob(w.observations, tuple(sites[o.site_id] for o in w.observations),
                              prior, w.epoch))  # fmt: skip
    return jobs, time.perf_counter() - started


def _statuses(outcomes) -> str:
    counts = Counter(STATUS_NAMES.get(o.status, str(o.status)) for o in outcomes)
    return ", ".join(f"{name} {n}" for name, n in sorted(counts.items()))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--objects", type=int, default=64)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    jobs, build_s = catalogue_windows(args.objects, args.seed)
    n = len(jobs)
    observations = sum(len(j.observations) for j in jobs)
    print(f"{args.objects} objects: {n} windows closed at one boundary, {observations} "
          f"observations (scenario {build_s:.1f} s)")
    config = WindowFitConfig()

    start = _clock()
    singles = [fit_window(j.observations, j.sites, "hybrid", j.prior, config) for j in jobs]
    single_wall, single_cpu = _since(start)
    print(f"fit_window one at a time : wall {single_wall:7.2f} s, CPU {single_cpu:7.2f} s, "
          f"{single_wall / n * 1e3:6.1f} ms/window  [{_statuses(singles)}]")
    # fit_window estimates at the last observation, the batch at the boundary: same data
    start = _clock()
    batch = fit_windows(jobs, "hybrid", config)
    batch_wall, batch_cpu = _since(start)
    print(f"fit_windows, one batch   : wall {batch_wall:7.2f} s, CPU {batch_cpu:7.2f} s, "
          f"{batch_wall / n * 1e3:6.1f} ms/window, ratio {batch_wall / single_wall:.3f} "
          f"[{_statuses(batch)}]")
    pool = FitWorkers(args.workers)
    try:
        start = _clock()
        fit_windows(jobs, "hybrid", config, pool)
        first_wall, _ = _since(start)
        start = _clock()
        spread = fit_windows(jobs, "hybrid", config, pool)
        spread_wall, _ = _since(start)
    finally:
        pool.close()
    print(f"fit_windows, {args.workers} workers : wall {spread_wall:7.2f} s (first batch, "
          f"processes starting: {first_wall:.2f} s), {spread_wall / n * 1e3:6.1f} ms/window, "
          f"ratio {spread_wall / single_wall:.3f}, vs one batch {spread_wall / batch_wall:.3f} "
          f"[{_statuses(spread)}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
