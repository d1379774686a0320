"""Benchmark: catalogue predictions, 1,040 GEO objects x 12 h at 60 s with covariance.

Measures ``core.catalogue_prediction.predict_catalogue`` (issue 11 item 5, what the
``PredictCatalogue`` service computes): every object's az/el, angle rates, their 4x4
covariance and visibility at one site (Haleakala), full force model, Cowell RK5 at the
default 600 s grid step with STMs, 60 s outputs:

* estimates all at the start of the night, and estimates whose epochs spread over the day
  before (each brought to the start first, with its STM), wall and CPU time, the ratio to
  the issue's goal (< 5 s), and the object-points per second;
* the cost per object for 10, 100 and 1,040 objects (``prediction_cost``, importable),
  beside the propagation cost of ``bench_catalogue_propagation.propagation_cost``;
* four sites (the survey network, ``catalogue.NETWORK_SITES``) on the same grid: four
  ``predict_catalogue`` calls against one ``predict_catalogue_sites`` (one propagation
  shared by the four evaluations), CPU time and ratio (``sites_cost``).

Population: ``bench_catalogue_propagation.population``; covariances 100 m / 1 cm/s (1 sigma).

Run: ``.venv/bin/python bench/bench_catalogue_prediction.py`` (about 2 minutes).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_catalogue_propagation import EPOCH0, SIZES, population, propagation_cost

from geosync_propagator.core.catalogue_prediction import (
    SiteGrid,
    predict_catalogue,
    predict_catalogue_sites,
)
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_sim_sensor.core.catalogue import NETWORK_SITES

GOAL_S = 5.0  # s, issue 11: 1,040 objects x 12 h at 60 s with covariance
SITE = Site.from_degrees(20.7083, -156.2567, 3058.0, "haleakala")
COVARIANCE = np.diag([100.0**2] * 3 + [0.01**2] * 3)  # m^2, m^2/s^2


def prediction_cost(n: int, hours: float = 12.0, output_step: float = 60.0,
                    spread_s: float = 0.0, seed: int = 11) -> dict[str, float]:  # fmt: skip
    """Wall/CPU time (s) and per-object CPU (ms) of one catalogue prediction of ``n`` objects.

    Estimate epochs uniform in ``[start - spread_s, start]`` (0: all at the start).
    """
    states, mass, area, cr = population(n, seed)
    ages = np.random.default_rng(seed).uniform(0.0, spread_s, n)
    orbits = [OrbitState(EPOCH0 + -float(a), x, COVARIANCE) for a, x in zip(ages, states,
              strict=True)]  # fmt: skip
    count = int(round(hours * 3600.0 / output_step)) + 1
    wall, cpu = time.perf_counter(), time.process_time()
    result = predict_catalogue(orbits, SITE, EPOCH0, output_step, count, mass=mass, area=area,
                               cr=cr, min_elevation=0.1)  # fmt: skip
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {
        "objects": n,
        "points": n * count,
        "wall_s": wall,
        "cpu_s": cpu,
        "cpu_ms_per_object": cpu / n * 1e3,
        "visible": int(result.visible.sum()),
    }


def sites_cost(n: int, hours: float = 12.0, output_step: float = 600.0,
               seed: int = 11) -> tuple[float, float]:  # fmt: skip
    """CPU s of four one-site predictions and of one four-site prediction (same grids)."""
    states, mass, area, cr = population(n, seed)
    orbits = [OrbitState(EPOCH0, x, COVARIANCE) for x in states]
    count = int(round(hours * 3600.0 / output_step)) + 1
    sites = [Site.from_degrees(s.latitude_deg, s.longitude_deg, s.height_m, s.id)
             for s in NETWORK_SITES]  # fmt: skip
    srp = {"mass": mass, "area": area, "cr": cr, "min_elevation": -1.5}
    cpu = time.process_time()
    for site in sites:
        predict_catalogue(orbits, site, EPOCH0, output_step, count, **srp)
    separate = time.process_time() - cpu
    cpu = time.process_time()
    predict_catalogue_sites(orbits, [SiteGrid(site, EPOCH0, count) for site in sites],
                            output_step, **srp)  # fmt: skip
    return separate, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=1040)
    parser.add_argument("--hours", type=float, default=12.0)
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    prediction_cost(2, 0.1, seed=args.seed)  # warm-up: DE421, EOP, ERFA first calls
    print(f"{args.objects} GEO objects x {args.hours:g} h at 60 s with covariance, site "
          f"{SITE.name}; times are wall (CPU) s on a shared machine")  # fmt: skip
    for spread in (0.0, 86_400.0):
        cost = prediction_cost(args.objects, args.hours, spread_s=spread, seed=args.seed)
        label = "estimates at the start" if spread == 0.0 else "estimates up to 1 day old"
        print(f"{label}: {cost['wall_s']:6.2f} ({cost['cpu_s']:5.2f}) s for {cost['points']} "
              f"object-points ({cost['points'] / cost['wall_s']:,.0f}/s wall), goal "
              f"{GOAL_S:.0f} s -> ratio {cost['wall_s'] / GOAL_S:4.2f} wall, "
              f"{cost['cpu_s'] / GOAL_S:4.2f} CPU; {cost['visible']} visible points")  # fmt: skip
    separate, shared = sites_cost(args.objects, args.hours, seed=args.seed)
    print(f"four sites, {args.hours:g} h at 600 s: 4 x predict_catalogue {separate:.2f} s CPU, "
          f"predict_catalogue_sites {shared:.2f} s CPU (ratio {shared / separate:.2f})")
    print("objects | propagation 2 days, CPU ms/object | prediction 12 h, CPU ms/object")
    for size in SIZES:
        prop = propagation_cost(size, seed=args.seed)
        pred = prediction_cost(size, args.hours, seed=args.seed)
        print(
            f"{size:7d} | {prop['cpu_ms_per_object']:8.2f} ({prop['wall_s']:6.2f} s wall) "
            f"| {pred['cpu_ms_per_object']:8.2f} ({pred['wall_s']:6.2f} s wall)"
        )


if __name__ == "__main__":
    main()
