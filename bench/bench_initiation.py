"""Benchmark: new objects catalogued from unlabelled tracklets (issue 12, item 3).

The catalogue scenario (the seeded population, the four-site network with its weather, the
survey schedule; ``geosync_sim_sensor.core.catalogue.catalogue_scenario``) is simulated by
the real simulator for ``--nights`` nights with ``--objects`` objects, unlabelled, with
``--false-per-hour`` star tracklets per site and observing hour. **No object is
catalogued at the start**: every one must be initiated.

The tracklets are replayed in batches of ``--batch-hours`` of data time, the association
node's way (:func:`run_pool`): each batch is associated (``core.association.associate``)
with the objects initiated so far; its NEW tracklets join a ``TrackletPool``
(``core.track_initiation``), which links, fits and promotes; the promoted objects join the
catalogue; tracklets older than the horizon are judged CLUTTER.

Printed: objects observed (>= 3 tracklets), initiated, wrong or duplicate initiations,
clutter tracklets catalogued (goal 0), time to catalogue per object in nights (the end of
the batch that promoted it minus its first tracklet; goal <= 2), the pool's counters, and
the CPU and wall time of the pool (add, link, IOD and fits) per batch and per NEW tracklet.

With ``--catalogue K``, every K-th object is catalogued at the start (its true state at
its first tracklet, covariance 100 m / 1 cm/s per axis) with a WRONG C_r A/m
(``--wrong-area-to-mass``, m^2/kg: its tracklets go NEW, as a high area-to-mass object's
do with the default SRP). Those objects must not be initiated again: the pool tests each
confirmed group against the catalogue (``core.initiation_matching``; ``--no-match``
switches that off, the baseline). Printed then: duplicates of catalogued objects, groups
matched to the catalogue, and truly new objects matched to a catalogued one (goal 0).

Run: ``.venv/bin/python bench/bench_initiation.py --objects 20 --cache /tmp/init.pkl``
(the simulation is ~1.5 CPU s per object and site-night; ``--cache`` keeps it).
"""

from __future__ import annotations

import argparse
import pickle
import statistics
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from geosync_estimator.core.association import ASSIGNED, NEW, associate, tracklet_problems
from geosync_estimator.core.track_initiation import Initiated, TrackletPool
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_sim_sensor.core.catalogue import catalogue_scenario, survey_schedule
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario_sections import DetectionsSpec
from geosync_sim_sensor.core.simulator import simulate

EPOCH = "2016-01-01T00:00:00Z"
NIGHT_NS = 86_400 * 1_000_000_000


@dataclass
class Replay:
    """What :func:`run_pool` saw: promotions (with the data time), decisions, costs."""

    promoted: list[tuple[Initiated, int]] = field(default_factory=list)
    decided: dict[tuple[str, str], str] = field(default_factory=dict)
    expired: list[tuple[str, str]] = field(default_factory=list)
    new: int = 0
    rejected: int = 0
    cpu_s: list[float] = field(default_factory=list)
    wall_s: list[float] = field(default_factory=list)


def run_pool(tracklets, sites: dict[str, Site], pool: TrackletPool, batch_ns: int,
             catalogue: dict[str, OrbitState] | None = None,
             match: bool = True) -> Replay:  # fmt: skip
    """Replay ``tracklets`` (time order) the association node's way (module docstring).

    Tracklets the node would reject (``tracklet_problems``: e.g. one observation) are left
    out and counted in ``Replay.rejected``. ``catalogue``: the objects known at the start;
    with ``match`` each confirmed group is tested against the catalogue (a matched group
    is decided for that object and does not replace its orbit, as in association_node).
    """
    replay = Replay(rejected=sum(bool(tracklet_problems(t, sites)) for t in tracklets))
    tracklets = [t for t in tracklets if not tracklet_problems(t, sites)]
    start = tracklets[0].observations[0].stamp_ns
    batches: dict[int, list] = {}
    for t in tracklets:
        batches.setdefault((t.observations[-1].stamp_ns - start) // batch_ns, []).append(t)
    catalogue = dict(catalogue or {})
    for k in sorted(batches):
        batch = batches[k]
        if catalogue:
            results = associate(batch, sites, catalogue)
            replay.decided.update({(r.site_id, r.tracklet_id): r.object_id for r in results
                                   if r.decision == ASSIGNED})  # fmt: skip
            batch = [t for t, r in zip(batch, results, strict=True) if r.decision == NEW]
        replay.new += len(batch)
        cpu, wall = time.process_time(), time.perf_counter()
        pool.add(batch, sites)
        promoted = pool.initiate(sites, None, catalogue if match else None)
        replay.expired += pool.expire()
        replay.cpu_s.append(time.process_time() - cpu)
        replay.wall_s.append(time.perf_counter() - wall)
        for new in promoted:
            replay.promoted.append((new, start + (k + 1) * batch_ns))
            replay.decided.update({key: new.object_id for key in new.tracklets})
            if new.matched:
                continue
            fit = new.fit
            catalogue[new.object_id] = OrbitState(fit.epoch, fit.cartesian,
                                                  fit.covariance_cartesian)  # fmt: skip
    return replay


def _simulation(args):
    if args.cache and args.cache.exists():
        return pickle.loads(args.cache.read_bytes())
    scenario, _population = catalogue_scenario(args.objects, args.seed,
                                               schedule=survey_schedule(EPOCH, args.nights))
    scenario = replace(scenario, detections=DetectionsSpec(
        labelled=False, false_per_hour=args.false_per_hour))
    started = time.process_time()
    sim = simulate(scenario)
    print(f"simulated {args.objects} objects over {args.nights} nights: "
          f"{len(sim.tracklets)} tracklets in {time.process_time() - started:.0f} CPU s")
    sites = {s.id: Site.from_degrees(s.latitude_deg, s.longitude_deg, s.height_m, s.id)
             for s in scenario.sites}  # fmt: skip
    result = (sim.tracklets, sim.detection_truth, sites, sim.truth)
    if args.cache:
        args.cache.write_bytes(pickle.dumps(result))
    return result


def _catalogue(tracklets, truth, trajectories, args) -> dict[str, OrbitState]:
    """Every ``--catalogue``-th object at its first tracklet, with the wrong C_r A/m."""
    if not args.catalogue:
        return {}
    first: dict[str, int] = {}
    for t in tracklets:
        first.setdefault(truth[t.tracklet_id], t.observations[0].stamp_ns)
    first.pop(CLUTTER, None)
    covariance = np.diag([100.0**2] * 3 + [0.01**2] * 3)  # m^2, m^2/s^2
    catalogue = {}
    for obj in sorted(first)[::args.catalogue]:
        trajectory = trajectories[obj]
        k = int(np.searchsorted(trajectory.stamps_ns, first[obj]))
        catalogue[obj] = OrbitState(trajectory.epochs[k], trajectory.states[k], covariance,
                                    args.wrong_area_to_mass)  # fmt: skip
    return catalogue


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=20, help="objects observed (20)")
    parser.add_argument("--nights", type=int, default=2, help="nights x 24 h (2)")
    parser.add_argument("--false-per-hour", type=float, default=10.0,
                        help="star tracklets per site and observing hour (10)")
    parser.add_argument("--batch-hours", type=float, default=4.0,
                        help="h of data per association batch (4)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cache", type=Path, help="pickle of the simulated tracklets")
    parser.add_argument("--catalogue", type=int, default=0,
                        help="catalogue every K-th object at the start, mispredicted (0: none)")
    parser.add_argument("--wrong-area-to-mass", type=float, default=20.0,
                        help="m^2/kg, the catalogued objects' wrong C_r A/m (20)")
    parser.add_argument("--no-match", action="store_true",
                        help="do not test confirmed groups against the catalogue (baseline)")
    args = parser.parse_args()
    tracklets, truth, sites, trajectories = _simulation(args)
    catalogue = _catalogue(tracklets, truth, trajectories, args)
    pool = TrackletPool()
    replay = run_pool(tracklets, sites, pool, round(args.batch_hours * 3600 * 1e9), catalogue,
                      not args.no_match)  # fmt: skip
    per_object = Counter(truth[t.tracklet_id] for t in tracklets)
    clutter_total = per_object.pop(CLUTTER, 0)
    observed = {o for o, n in per_object.items() if n >= 3}
    first_seen: dict[str, int] = {}
    for t in tracklets:
        first_seen.setdefault(truth[t.tracklet_id], t.observations[0].stamp_ns)
    owners: dict[str, list[str]] = {}
    wrong = 0
    latency = {}
    matched = Counter()
    for new, when in replay.promoted:
        objects = {truth[tid] for _site, tid in new.tracklets}
        if len(objects) != 1 or CLUTTER in objects:
            wrong += 1
            continue
        (obj,) = objects
        if new.matched:
            matched["right" if new.object_id in (obj, *owners.get(obj, [])) else "wrong"] += 1
            continue
        owners.setdefault(obj, []).append(new.object_id)
        latency.setdefault(obj, (when - first_seen[obj]) / NIGHT_NS)
    clutter_catalogued = sum(truth[tid] == CLUTTER for (_site, tid) in replay.decided)
    misassigned = sum(truth[tid] != CLUTTER and object_id != truth[tid]
                      and object_id not in owners.get(truth[tid], [])
                      for (_site, tid), object_id in replay.decided.items())  # fmt: skip
    print(f"tracklets {len(tracklets)} (clutter {clutter_total}, rejected as the node would "
          f"{replay.rejected}), NEW into the pool {replay.new}, objects observed "
          f"(>= 3 tracklets) {len(observed)}")
    print(f"initiated {len(owners)}/{len(observed)} objects; wrong initiations {wrong}; "
          f"duplicates {sum(len(v) - 1 for v in owners.values())}; tracklets decided for "
          f"another object {misassigned}")
    if catalogue:
        print(f"catalogued at the start {len(catalogue)} (C_r A/m "
              f"{args.wrong_area_to_mass} m^2/kg, wrong); initiated again (duplicates of "
              f"catalogued objects, goal 0): {sum(o in catalogue for o in owners)}; groups "
              f"matched to the right object {matched['right']}, to a wrong one "
              f"{matched['wrong']} (goal 0)")
    missing = sorted(observed - set(owners) - set(catalogue))
    if missing:
        print(f"not initiated: {missing}")
    print(f"clutter tracklets catalogued: {clutter_catalogued} (goal 0); judged CLUTTER "
          f"{len(replay.expired)}")
    if latency:
        worst = max(latency.values())
        print(f"time to catalogue, nights: median {statistics.median(latency.values()):.2f}, "
              f"max {worst:.2f} (goal <= 2: ratio {worst / 2.0:.2f})")
    cpu, wall = sum(replay.cpu_s), sum(replay.wall_s)
    print(f"pool cost: {cpu:.1f} CPU s / {wall:.1f} wall s over {len(replay.cpu_s)} batches "
          f"(max {max(replay.cpu_s):.1f} CPU s per batch), "
          f"{1e3 * cpu / max(replay.new, 1):.1f} CPU ms per NEW tracklet")
    print(f"pool counters: {pool.counts}")


if __name__ == "__main__":
    main()
