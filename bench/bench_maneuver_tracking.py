"""Added cost of the estimator's maneuver test per object-night, against the window fit.

Each object (TDRS 8's orbit shifted by up to +-10 deg in longitude, in view of AMOS;
``--forces`` for the truth and the fits, 2 arcsec, ``--cadence`` s) is observed three nights
without a burn. The prior of each is the fit of its window (1, 2); then, for the window
(2, 3) of every object, what the node's worker does per batch:

* the window fits, ``fit_windows`` of all the windows in one lock-step batch, each from its
  prior with the prior's covariance as a priori (what the node did before the test);
* the test of each window's new night (the prior bridged across the gap, the residual
  statistic, a fit of the night alone): one object at a time
  (``maneuver_tracking.assess_window``, what the node did before the batching) and
  batched (``assess_windows``: the nights of one epoch in lock-step, what the node does;
  ``--workers N`` over N fit worker processes).

All windows share one estimate epoch (a fixed window boundary: 1 h after the latest last
observation), as the node's fixed-window batches; ``--distinct-cr``: each prior carries a
C_r of its own, as the node's priors do with ``solve_cr`` (each fit and bridge with its
own, ``catalogue_fit.FitProblem.cr``, in the one batch), and the same windows are timed
again with priors without C_r (all the configured one) for the ratio of the two (goal:
<= 1.2). Printed: wall and CPU time (of this process: the workers' CPU is not in it) of
each, per object-night, and the ratio of the test to the window fits; the detections
(expected 0: no burn). ``--forces twobody,srp`` puts the C_r into the dynamics (with
``twobody`` it changes nothing, and the C_r's only cost is the bookkeeping). Usage:

    .venv/bin/python bench/bench_maneuver_tracking.py --objects 64 --forces twobody
        [--distinct-cr] [--skip-one-by-one] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import replace

from geosync_estimator.core.batch import BatchSettings
from geosync_estimator.core.fit_workers import FitWorkers
from geosync_estimator.core.maneuver_detection import DetectionConfig
from geosync_estimator.core.maneuver_tracking import assess_window, assess_windows
from geosync_estimator.core.tracking import TrackedObservation, Window
from geosync_estimator.core.window_batch import WindowJob, fit_window, fit_windows
from geosync_estimator.core.window_fit import PriorEstimate, WindowFitConfig
from geosync_propagator.core.forces import DEFAULT_CR
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

START = Epoch.from_utc_iso("2005-07-02T00:00:00Z")


def _nights(k: int, forces: str, cadence: float, seed: int):
    """The three nights of object ``k`` (TrackedObservation tuples) and its site."""
    shift = (0.7 * k) % 20.0 - 10.0
    sim = simulate(scenario_from_dict({
        "objects": [{"id": f"OBJ-{k}", "forces": forces, "mean_anomaly_deg": 12.5343 + shift}],
        "noise": {"seed": seed + k},
        "schedule": {"nights": 3, "cadence_s": cadence, "truth_step_s": 300.0}}))  # fmt: skip
    nights: dict[int, list[TrackedObservation]] = {}
    for o in sim.observations:
        epoch = Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec)
        nights.setdefault(int((epoch - START) // 86_400.0), []).append(TrackedObservation(
            o.object_id, o.site_id, epoch, o.azimuth, o.elevation, o.sigma_azimuth,
            o.sigma_elevation))  # fmt: skip
    (s,) = sim.sites
    return [tuple(nights[d]) for d in sorted(nights)], Site(s.latitude, s.longitude, s.height,
                                                            s.site_id)


def _timed(function):
    """``function()`` and its wall and CPU time, s."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = function()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=8)
    parser.add_argument("--forces", default="twobody", help="truth and fit force model")
    parser.add_argument("--cadence", type=float, default=300.0, help="s between observations")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=0, help="fit worker processes (0)")
    parser.add_argument("--skip-one-by-one", action="store_true",
                        help="only the batched test (the one-at-a-time one is slow)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="time each run this many times (interleaved), report the least "
                             "CPU of each (1)")
    parser.add_argument("--distinct-cr", action="store_true",
                        help="each prior carries its own C_r (as with solve_cr); also times "
                             "the shared C_r for the ratio")
    args = parser.parse_args()
    config = WindowFitConfig(forces=args.forces, settings=BatchSettings(step=60.0))
    objects = [_nights(k, args.forces, args.cadence, args.seed) for k in range(args.objects)]
    boundary = max((nights[2][-1].epoch for nights, _ in objects),
                   key=lambda e: e - START) + 3600.0  # fmt: skip
    windows, priors = [], []
    for nights, site in objects:
        first = fit_window(nights[0] + nights[1], [site] * (len(nights[0]) + len(nights[1])),
                           "hybrid", None, config).result  # fmt: skip
        priors.append(PriorEstimate(first.epoch, first.cartesian, first.covariance_cartesian,
                                    cr=DEFAULT_CR * (1.0 + 1e-3 * len(priors))
                                    if args.distinct_cr else None))  # fmt: skip
        windows.append((Window(nights[1][0].object_id, nights[1] + nights[2],
                               (len(nights[1]), len(nights[2])), 2, boundary), site))  # fmt: skip
    n = args.objects
    print(f"{n} objects, forces {args.forces!r}, {len(windows[0][0].observations)} "
          f"observations per window")
    cases = [("shared C_r", [replace(p, cr=None) for p in priors])]
    if args.distinct_cr:  # first, as before; the shared case then only for the ratio
        cases.insert(0, ("own C_r", priors))
    pool = FitWorkers(args.workers) if args.workers > 1 else None
    try:
        runs = [(label, name, run) for label, ps in cases for name, run in _runs(
            windows, ps, config, pool, args.skip_one_by_one or label != cases[0][0])]
        best: dict[tuple[str, str], tuple] = {}
        for _ in range(args.repeat):  # interleaved: a load that comes and goes hits all
            for label, name, run in runs:
                timed = _timed(run)
                if (label, name) not in best or timed[2] < best[label, name][2]:
                    best[label, name] = timed
    finally:
        if pool is not None:
            pool.close()
    for label, name, _ in runs:
        out, wall, cpu = best[label, name]
        per = "window" if name == FITS else "object-night"
        line = (f"[{label}] {name}: wall {wall:.2f} s, CPU {cpu:.2f} s = "
                f"{cpu / n * 1e3:.0f} ms CPU, {wall / n * 1e3:.0f} ms wall per {per}")
        if name == FITS:
            print(f"{line}; converged {sum(o.converged for o in out)}/{n}")
            continue
        fits = best[label, FITS]
        print(f"{line}; ratio to the window fits {wall / fits[1]:.2f} (wall), "
              f"{cpu / fits[2]:.2f} (CPU); detections {sum(t.detected for t in out)}/{n} "
              "(no burn: expected 0)")
    if args.distinct_cr:
        tests = runs[-1][1]
        ratios = [best["own C_r", name][2] / best["shared C_r", name][2]
                  for name in (FITS, tests)]  # fmt: skip
        print(f"own C_r / shared C_r (CPU): window fits {ratios[0]:.2f}, maneuver tests "
              f"{ratios[1]:.2f} (goal <= 1.2; least CPU of {args.repeat} runs each)")


FITS = "window fits (one batch)"


def _runs(windows: list, priors: list[PriorEstimate], config: WindowFitConfig,
          pool: FitWorkers | None, skip_one_by_one: bool) -> list[tuple[str, Callable]]:
    """The timed runs (name, function) of ``windows`` from ``priors``: fits, then tests."""
    jobs = [WindowJob(w.observations, (s,) * len(w.observations), p, w.epoch)
            for (w, s), p in zip(windows, priors, strict=True)]  # fmt: skip
    detection = DetectionConfig(window=config)
    items = [(w, (s,) * len(w.observations), p) for (w, s), p in zip(windows, priors,
                                                                     strict=True)]  # fmt: skip
    runs: list[tuple[str, Callable]] = [(FITS, lambda: fit_windows(jobs, "hybrid", config))]
    if not skip_one_by_one:
        runs.append(("maneuver tests, one at a time",
                     lambda: [assess_window(*item, detection) for item in items]))
    runs.append((f"maneuver tests, batched, workers {pool.count if pool else 0}",
                 lambda: assess_windows(items, detection, pool)))
    return runs


if __name__ == "__main__":
    main()
