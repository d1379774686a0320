"""Benchmark: tracklet association of an unlabelled night against a 1,040-object catalogue.

Issue 12 item 2. The catalogue scenario (``geosync scenario catalogue --unlabelled
--false-per-hour F``: the seeded 1,040-object population, the four-site network with its
weather, the survey schedule) is simulated by the real simulator
(``geosync_sim_sensor.core.simulator.simulate``) for ``--nights`` nights, and its tracklets
are associated with ``core.association.associate``.

What is simulated: ``--simulated M`` of the objects (every member of a co-located cluster,
then the others in population order, up to M; default all 1,040). The night's tracklets
are the real simulator's (its DOP853 truth per object, light time, weather, clutter): about
0.2 CPU s per object and site-night here, so the whole 1,040-object network night is
~15 CPU minutes once; ``--cache FILE`` keeps it for later runs. The **catalogue always
holds all 1,040 objects**, so every tracklet meets the whole catalogue as candidates,
clusters included.

The catalogue (assumption, stated): each object's true state at the scenario epoch
(2016-01-01T00:00Z, the start of the first night, so predictions are up to 24 h old per
night) plus a draw from N(0, P), P diagonal in RIC with sigmas 50 m radial, 200 m in-track,
50 m cross-track, 15 / 4 / 4 mm/s (about a two-night, four-site fit of a GEO object with
2 arcsec angles; it carries P as its covariance), and the object's true SRP parameters
(mass, area, C_r) as a catalogue that estimated them would have.

Printed: tracklets (real, clutter), decisions, precision (correct assignments / all
assignments) and recall (correct assignments / real tracklets) over all tracklets and over
those of cluster members, clutter left unassigned, ambiguous and new counts, the mean d^2 of
the correct pairs (4 expected), wall and CPU time of the association and the ratios to the
goals (precision and recall >= 99.5 %, a night's association < 10 s).

The association's time is dominated by the catalogue prediction: one propagation of all
1,040 objects with STMs over the night (``predict_catalogue_sites``, shared by the four
sites), then each site's angles, rates and covariances on its 600 s grid; the rest (the
tracklets' fits, pre-gate, d^2, assignment) grows with the tracklets.

Tracklets the node would refuse (``tracklet_problems``, e.g. a one-observation track cut
by dawn) are dropped and counted first, as ``association_node`` does on receipt.

Measured (2 shared cores, load 5-11; wall time is not meaningful, CPU is): the full
1,040-object night, 22,841 valid tracklets: 6.6 s CPU (ratio 0.66 to the 10 s goal;
before the shared multi-site propagation and the RK8 2880 s step: 17.9 s), precision
1.00000, recall 0.99886, every decision as before; 120 observed objects, 2,818 tracklets:
4.1-4.3 s CPU (before: 17.4 s).

Night-level groups (``core.association_groups``, on by default; ``--singles`` turns them
off): 200 observed objects, 4,575 tracklets against the 1,040-object catalogue: 4.12 s CPU
with the groups, 4.05 s without (no AMBIGUOUS tracklet in this night, so no group to
decide: the stage costs a pass over the pairs); precision 1.00000, recall 0.99847,
clusters 0.99808 either way.

``--profile N`` repeats each night's association under cProfile and prints the N top
functions by cumulative time (the timed run is not profiled).

Run: ``.venv/bin/python bench/bench_association.py --simulated 120 --cache /tmp/a.pkl``
(a few minutes, mostly the simulation); the full figure: ``--simulated 1040 --cache
/tmp/a1040.pkl``.
"""

from __future__ import annotations

import argparse
import cProfile
import math
import pickle
import pstats
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

from geosync_estimator.core.association import (
    AMBIGUOUS,
    ASSIGNED,
    NEW,
    AssociationConfig,
    associate,
    tracklet_problems,
)
from geosync_propagator.core.constants import GM_EGM96
from geosync_propagator.core.elements import convert
from geosync_propagator.core.frames import ric_matrix
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.catalogue import catalogue_scenario, survey_schedule
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario_sections import DetectionsSpec
from geosync_sim_sensor.core.simulator import simulate

EPOCH = "2016-01-01T00:00:00Z"
RIC_SIGMAS = np.array([50.0, 200.0, 50.0, 0.015, 0.004, 0.004])  # m, m/s (docstring)
GOAL_RATE = 0.995  # precision and recall, issue 12
GOAL_S = 10.0  # s, a night's association for 1,040 objects, issue 12
NIGHT_NS = 86_400 * 1_000_000_000


def _subset(population, count: int) -> list:
    clustered = [o for o in population if o.cluster >= 0]
    others = [o for o in population if o.cluster < 0]
    return (clustered + others)[:count]


def perturbed_catalogue(population, rng) -> dict[str, OrbitState]:
    """Each object's true state at its epoch plus a draw from N(0, P) (docstring), with P."""
    result = {}
    for o in population:
        state = convert(np.array(o.spec.keplerian), "keplerian", "cartesian", mu=GM_EGM96)
        rot = ric_matrix(state[:3], state[3:])
        t = np.zeros((6, 6))
        t[:3, :3] = t[3:, 3:] = rot.T
        p = t @ np.diag(RIC_SIGMAS**2) @ t.T
        result[o.spec.id] = OrbitState(Epoch.from_utc_iso(o.spec.epoch),
                                       rng.multivariate_normal(state, p), p)  # fmt: skip
    return result


def _simulation(args, scenario, population):
    if args.cache and args.cache.exists():
        return pickle.loads(args.cache.read_bytes())
    simulated = _subset(population, args.simulated)
    sub = replace(
        scenario,
        objects=tuple(o.spec for o in simulated),
        detections=DetectionsSpec(labelled=False, false_per_hour=args.false_per_hour),
    )
    started = time.perf_counter()
    sim = simulate(sub)
    print(
        f"simulated {len(simulated)} objects, {len(sim.tracklets)} tracklets in "
        f"{time.perf_counter() - started:.0f} s"
    )
    result = (sim.tracklets, sim.detection_truth)
    if args.cache:
        args.cache.write_bytes(pickle.dumps(result))
    return result


def _rates(rows: list[tuple[str, str, str]]) -> tuple[float, float, int, int]:
    """Precision, recall, assigned, real over (truth, decision, object) rows."""
    real = [r for r in rows if r[0] != CLUTTER]
    assigned = [r for r in rows if r[1] == ASSIGNED]
    correct = sum(r[2] == r[0] for r in assigned)
    precision = correct / len(assigned) if assigned else math.nan
    recall = correct / len(real) if real else math.nan
    return precision, recall, len(assigned), len(real)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=1040, help="catalogue size (1040)")
    parser.add_argument("--simulated", type=int, default=1040, help="objects observed")
    parser.add_argument("--nights", type=int, default=1, help="nights x 24 h (1)")
    parser.add_argument(
        "--false-per-hour",
        type=float,
        default=2.0,
        help="clutter tracklets per site and observing hour (2)",
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cache", type=Path, help="pickle of the simulated tracklets")
    parser.add_argument("--singles", action="store_true",
                        help="single-tracklet decisions only (AssociationConfig"
                        ".group_decisions False: the night-level groups off)")
    parser.add_argument("--profile", type=int, default=0, metavar="N",
                        help="also print cProfile's N top functions by cumulative time "
                        "(a profiled repeat of each night, after the timed run)")
    args = parser.parse_args()
    scenario, population = catalogue_scenario(
        args.objects, args.seed, schedule=survey_schedule(EPOCH, args.nights)
    )
    tracklets, truth = _simulation(args, scenario, population)
    catalogue = perturbed_catalogue(population, np.random.default_rng([args.seed, 12]))
    config = AssociationConfig(group_decisions=not args.singles)
    srp = {o.spec.id: (o.spec.mass_kg, o.spec.area_m2, o.spec.cr) for o in population}
    sites = {s.id: Site.from_degrees(s.latitude_deg, s.longitude_deg, s.height_m, s.id)
             for s in scenario.sites}  # fmt: skip
    # what association_node rejects on receipt (e.g. a one-observation track cut by dawn)
    refused = Counter(tracklet_problems(t, sites)[0].split(":")[0] for t in tracklets
                      if tracklet_problems(t, sites))  # fmt: skip
    tracklets = [t for t in tracklets if not tracklet_problems(t, sites)]
    print(f"{len(tracklets)} valid tracklets; refused as the node would: {dict(refused)}")
    clustered = {o.spec.id for o in population if o.cluster >= 0}
    first_ns = min(t.stamp_ns for t in tracklets)
    rows: list[tuple[str, str, str]] = []
    d2 = []
    for night in range(args.nights):
        batch = [t for t in tracklets if (t.stamp_ns - first_ns) // NIGHT_NS == night]
        wall, cpu = time.perf_counter(), time.process_time()
        result = associate(batch, sites, catalogue, config, srp=srp)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        print(
            f"night {night + 1}: {len(batch)} tracklets x {len(catalogue)} objects "
            f"associated in {wall:.2f} s wall, {cpu:.2f} s CPU; ratio to the {GOAL_S:.0f} s "
            f"goal {wall / GOAL_S:.3f} (CPU {cpu / GOAL_S:.3f})"
        )
        if args.profile:
            profile = cProfile.Profile()
            profile.runcall(associate, batch, sites, catalogue, config, srp=srp)
            pstats.Stats(profile).sort_stats("cumulative").print_stats(args.profile)
        rows += [(truth[r.tracklet_id], r.decision, r.object_id) for r in result]
        d2 += [r.statistic for r in result
               if r.decision == ASSIGNED and r.object_id == truth[r.tracklet_id]]  # fmt: skip
    decisions = Counter((r[1], "clutter" if r[0] == CLUTTER else
                         "right" if r[2] == r[0] else "wrong") for r in rows)  # fmt: skip
    print("decisions:", dict(sorted(decisions.items())))
    for name, subset in (("all", rows), ("clusters", [r for r in rows if r[0] in clustered])):
        precision, recall, assigned, real = _rates(subset)
        print(
            f"{name}: {real} real tracklets, {assigned} assigned; precision {precision:.5f} "
            f"(ratio to {GOAL_RATE} goal {precision / GOAL_RATE:.4f}), recall {recall:.5f} "
            f"(ratio {recall / GOAL_RATE:.4f})"
        )
    clutter = [r for r in rows if r[0] == CLUTTER]
    left = sum(r[1] == NEW for r in clutter)
    print(
        f"clutter: {len(clutter)} tracklets, {left} left unassigned (NEW)"
        + (f", fraction {left / len(clutter):.4f}" if clutter else "")
    )
    print(
        f"ambiguous: {sum(r[1] == AMBIGUOUS for r in rows)}; real tracklets left new: "
        f"{sum(r[1] == NEW and r[0] != CLUTTER for r in rows)}"
    )
    if d2:
        print(
            f"correct pairs: mean d2 {np.mean(d2):.3f} (chi2 4 dof: 4), 99th percentile "
            f"{np.percentile(d2, 99):.2f} (13.28)"
        )


if __name__ == "__main__":
    main()
