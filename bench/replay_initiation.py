"""Replay one association-node batch of a pipeline run through ``TrackletPool`` (diagnosis).

A ``bench_operations.py --mode pipeline`` run replays its bag as fast as possible, so the
association node's batches are set by wall time: its first batch can hold days of data
(all that arrived before the catalogue and the first decision). This script takes the run's
pooled tracklets (first decision NEW: rows of ``associations.csv`` now ``new`` or
``clutter``) before ``--until`` (UTC, the batch's end), adds them to one ``TrackletPool``
at once and calls ``initiate`` once, with the run's initial catalogue (truth + the stated
covariance draw, ``bench_association.perturbed_catalogue``) and the scenario's force model,
as the node does for such a batch. Printed per promoted object: its tracklets' truth, the
confirming fit's epoch (its last observation), the span of its tracklets, the IOD and
chi2/dof; and the pool's counters and CPU time.

    .venv/bin/python bench/replay_initiation.py \\
        out/ops/ops_n30_d21_s1_*/pipeline_5nights --until 2016-01-02T21:30:00Z
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

import numpy as np  # noqa: E402
from bench_association import perturbed_catalogue
from bench_operations import withheld_ids
from operations_scenario import OperationsSpec, build_scenario
from operations_score import read_csv, utc_s

from geosync_estimator.core.association import CATALOGUE_DYNAMICS, AssociationConfig
from geosync_estimator.core.track_initiation import InitiationConfig, TrackletPool
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_sim_sensor.core.bag_io.reader import read_bag


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a pipeline run directory (in a scenario dir)")
    parser.add_argument("--until", required=True, help="UTC ISO 8601: the batch's end")
    parser.add_argument("--objects", type=int, default=30)
    parser.add_argument("--nights", type=int, default=21)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--withheld", type=int, default=2)
    args = parser.parse_args()
    scenario_dir = args.run.resolve().parent
    truth = {(r["site_id"], r["tracklet_id"]): r["object_id"]
             for r in read_csv(scenario_dir / "bag" / "detections_truth.csv")}  # fmt: skip
    rows = {(r["site_id"], r["tracklet_id"]): r for r in read_csv(args.run / "associations.csv")}
    contents = read_bag(scenario_dir / "bag" / "bag")
    sites = {s.site_id: Site(s.latitude, s.longitude, s.height, s.site_id)
             for s in contents.sites}  # fmt: skip
    until_ns = utc_s(args.until) * 1e9
    pooled = [t for t in contents.tracklets if t.stamp_ns < until_ns
              and rows.get((t.site_id, t.tracklet_id), {}).get("decision") in ("new", "clutter")]
    print(f"{len(pooled)} pooled tracklets before {args.until}: "
          f"{dict(Counter(truth[(t.site_id, t.tracklet_id)] for t in pooled).most_common())}")
    spec = OperationsSpec(objects=args.objects, nights=args.nights, seed=args.seed)
    _, population = build_scenario(spec)
    withheld = withheld_ids(population, args.withheld)
    drawn = perturbed_catalogue([o for o in population if o.spec.id not in withheld],
                                np.random.default_rng([args.seed, 12]))  # as write_catalogue
    catalogue = {k: OrbitState(s.epoch, s.state, s.covariance) for k, s in drawn.items()}
    config = AssociationConfig(catalogue=replace(CATALOGUE_DYNAMICS, forces=spec.forces))
    pool = TrackletPool(InitiationConfig(forces=spec.forces))
    wall, cpu = time.perf_counter(), time.process_time()
    pool.add(pooled, sites)
    promoted = pool.initiate(sites, config, catalogue)
    print(f"one initiate call: {len(promoted)} promoted; wall {time.perf_counter() - wall:.1f} "
          f"s, CPU {time.process_time() - cpu:.1f} s; counters {pool.counts}")
    for new in promoted:
        stamps = sorted(rows[key]["tracklet_utc"] for key in new.tracklets)
        print(f"  {new.object_id} ({'matched' if new.matched else 'new'}): {len(new.tracklets)} "
              f"tracklets {dict(Counter(truth[key] for key in new.tracklets))}, confirming fit "
              f"epoch {new.fit.epoch.utc_iso(0)} ({new.fit.observations_used} observations), "
              f"tracklets {stamps[0]} .. {stamps[-1]}, IOD {new.iod}, chi2/dof "
              f"{new.chi2_per_dof:.3f}")


if __name__ == "__main__":
    main()
