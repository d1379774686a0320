"""Benchmark: weeks of unlabelled catalogue nights -- association, maneuvers, new objects.

Issue 12 item 7. The catalogue scenario of issue 11 with stationkeeping, random burns,
co-located clusters and star clutter, unlabelled (``operations_scenario``: a subset of the
seeded 1,040-object population, simulated once and cached under ``out/ops/``), run through

* ``--mode core`` (no ROS): association, maneuver tests, fits and burn estimates from the
  cores, night by night (``operations_core``);
* ``--mode pipeline``: ``geosync pipeline --bag BAG --associate --catalogue FILE --out DIR``
  (the real graph: association_node, estimator_node with maneuver detection); the catalogue
  file holds the same initial catalogue as the core run (truth + a stated covariance draw,
  ``bench_association.perturbed_catalogue``);

and scored against the truth files with one scorer (``operations_score``, whose docstring
defines every figure). Printed: each figure with its ratio to the issue's goal --
association precision and recall >= 99.5 % (clusters included), every burn >= 5 cm/s
detected at the first night after it, <= 1 false alarm per 1,000 object-nights (with the
95 % upper bound the sample allows), Δv within max(10 %, 5 mm/s), a new object catalogued
within two nights, no clutter catalogued -- and the wall and CPU time. Plots (PNG, in the
run directory): ``association_d2.png`` (d² of the assigned, runner-up and clutter tracklets
against the chi-square(4) density and the gate) and ``burn_elements.png`` (a detected burn
in hybrid elements, with the true epoch and the estimated window).

    .venv/bin/python bench/bench_operations.py --objects 30 --nights 21 --mode core
    ROS_DOMAIN_ID=155 .venv/bin/python bench/bench_operations.py --objects 30 --nights 21 \\
        --mode pipeline
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

import numpy as np  # noqa: E402
from bench_association import perturbed_catalogue
from geosync_bringup.pipeline_outputs import ESTIMATE_COLUMNS
from operations_core import FIT_STEP, CoreRun, estimate_row
from operations_plots import best_burn, plot_association, plot_burn
from operations_scenario import EPOCH, OperationsSpec, build_scenario, simulated
from operations_score import (
    DAY_S,
    Truth,
    read_csv,
    score_associations,
    score_maneuvers,
    score_new_objects,
    utc_s,
)
from pipeline_support import pipeline_params

from geosync_estimator.core.association import AssociationConfig
from geosync_estimator.core.burn_location import LocationConfig
from geosync_estimator.core.burn_refinement import REFINE_WINDOWS
from geosync_estimator.core.reacquisition import DEFAULT_SIGMA_V
from geosync_sim_sensor.core.bag_io import read_bag, write_bag

ROOT = Path(__file__).resolve().parent.parent
GOAL_RATE = 0.995  # association precision and recall (issue 12)
GOAL_FA = 1.0  # false alarms per 1,000 object-nights (issue 12)
GOAL_NEW_NIGHTS = 2.0  # nights from a new object's first tracklet to its cataloguing
#: Estimator parameters of the pipeline run: the core run's 600 s step; C_r solved (the
#: pipeline's catalogue does not carry each object's area-to-mass ratio); windows by silence
#: (an object of the subset is watched by neighbouring sites only, so its nights end).
#: ``cr_sigma`` 50: a weak a priori on the solved C_r (C_r A/m 1-sigma 50 x the configured
#: A/m, 1.9 m^2/kg here; the high area-to-mass objects reach 3.2) so that a one-site short
#: arc, which cannot see SRP (data-only sigma up to 26 m^2/kg, fitted values to -77 m^2/kg in
#: session 5's run), keeps C_r near its configured value instead of a meaningless one.
ESTIMATOR = {"step": FIT_STEP, "solve_cr": True, "cr_sigma": 50.0}
#: The bag player's wait for acknowledgements (s): association_node acknowledges a batch
#: only after associating it, and its track initiation can take minutes (60 s, the default,
#: lost two thirds of a 21-night bag).
PLAYER = {"ack_timeout": 900.0}


def _spec(args: argparse.Namespace) -> OperationsSpec:
    return OperationsSpec(objects=args.objects, nights=args.nights, seed=args.seed,
                          forces=args.forces, per_year=args.per_year, dv_min=args.dv[0],
                          dv_max=args.dv[1], false_per_hour=args.false_per_hour,
                          cluster_size=args.cluster)


def withheld_ids(population, count: int) -> set[str]:
    """The last ``count`` objects of the subset: left out of the initial catalogue (new)."""
    return {o.spec.id for o in population[len(population) - count:]} if count else set()


def write_catalogue(path: Path, population, withheld: set[str], seed: int) -> Path:
    """The initial catalogue as a ``--catalogue`` file (estimates.csv columns)."""
    catalogue = perturbed_catalogue([o for o in population if o.spec.id not in withheld],
                                    np.random.default_rng([seed, 12]))
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, ESTIMATE_COLUMNS)
        writer.writeheader()
        for object_id, s in catalogue.items():
            writer.writerow(estimate_row(object_id, s.epoch, s.state, s.covariance,
                                         message="truth + N(0, P) (bench_association)"))
    return path


def first_nights(bag: Path, out: Path, until: float) -> Path:
    """A bag of ``bag``'s sites and its tracklets before ``until`` (UTC POSIX s), cached."""
    if not out.exists():
        contents = read_bag(bag)
        contents.raise_if_damaged()
        write_bag(out, [], contents.sites,
                  tracklets=[t for t in contents.tracklets if t.stamp_ns < until * 1e9])
    return out


def _run_pipeline(bag: Path, catalogue: Path, out: Path, timeout: float) -> float:
    params = pipeline_params(out / "params.yaml", estimator=ESTIMATOR, bag_player=PLAYER)
    command = [str(Path(sys.executable).with_name("geosync")), "pipeline", "--bag", str(bag),
               "--params", str(params), "--rate", "0", "--associate", "--catalogue",
               str(catalogue), "--out", str(out), "--timeout", str(timeout)]
    print("running:", " ".join(command), flush=True)
    wall = time.perf_counter()
    run = subprocess.run(command, capture_output=True, text=True, env=dict(os.environ))
    (out / "pipeline_stdout.txt").write_text(run.stdout + run.stderr, encoding="utf-8")
    print(run.stdout[-3000:], run.stderr[-2000:], f"exit {run.returncode}", sep="\n")
    return time.perf_counter() - wall


#: h, an epoch window at least this wide spans both nodes of a plane change
#: (``maneuver_estimation``, *The node ambiguity*: they lie 12 h apart).
MIRROR_WINDOW_H = 6.0


def _other_node_fits(b) -> bool:
    """Whether burn row ``b``'s event spans both nodes and their other solution fits.

    The other node's dv is the event's with its normal (cross-track) part reversed
    (``BurnEstimate.mirror``, to the in-track part's ``dv^2 / v``); ``maneuvers.csv`` keeps
    only the window.
    """
    e = b.event
    span = (utc_s(e["burn_epoch_max_utc"]) - utc_s(e["burn_epoch_min_utc"])) / 3600.0
    dv = np.array([float(e[k]) for k in ("dv_r_mps", "dv_i_mps", "dv_c_mps")])
    other = dv * np.array([1.0, 1.0, -1.0])
    return span >= MIRROR_WINDOW_H and float(np.linalg.norm(other - b.burn.dv)) <= b.dv_goal


def _fmt(x: float, digits: int = 5) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def report(truth: Truth, run_dir: Path, catalogued: set[str], clustered: set[str],
           gate: float) -> None:
    """Print every figure with its ratio to the goal; write the plots into ``run_dir``."""
    associations = read_csv(run_dir / "associations.csv")
    n = score_new_objects(truth, associations, catalogued)
    a = score_associations(truth, associations, catalogued, clustered,
                           {k: v[0] for k, v in n.initiated.items()})
    print(f"tracklets: {len(associations)} ({a.clutter} clutter, {a.withheld_tracklets} of "
          f"uncatalogued objects); decisions {dict(sorted(a.decisions.items()))}")
    print(f"association, all: precision {_fmt(a.precision)} ({a.assigned} assigned; ratio to "
          f"the {GOAL_RATE} goal {_fmt(a.precision / GOAL_RATE, 4)}), recall {_fmt(a.recall)} "
          f"of {a.real} tracklets of catalogued objects (ratio {_fmt(a.recall / GOAL_RATE, 4)})")
    print(f"association, cluster members: precision {_fmt(a.cluster_precision)}, recall "
          f"{_fmt(a.cluster_recall)} of {a.cluster_real} (ratios "
          f"{_fmt(a.cluster_precision / GOAL_RATE, 4)}, {_fmt(a.cluster_recall / GOAL_RATE, 4)})")
    print(f"clutter: {a.clutter_assigned} of {a.clutter} assigned to an object (goal 0); "
          f"uncatalogued objects' tracklets assigned to a catalogued object "
          f"{a.withheld_misassigned}/{a.withheld_tracklets} (goal 0)")
    if a.d2_correct.size:
        print(f"correct pairs: mean d2 {a.d2_correct.mean():.3f} (chi-square 4 dof: 4), "
              f"beyond the gate {np.mean(a.d2_correct > gate):.4f} (0.001 expected)")
    m = score_maneuvers(truth, read_csv(run_dir / "maneuvers.csv"), associations, catalogued)
    req = m.required
    first = [b for b in req if b.latency_nights == 0]
    print(f"true burns of catalogued objects: {len(m.burns)} (sources "
          f"{dict(sorted((s, sum(b.burn.source == s for b in m.burns)) for s in {b.burn.source for b in m.burns}))}); "  # noqa: E501
          f"required (>= 5 cm/s, observed after): {len(req)}")
    if req:
        rate = len(first) / len(req)
        latency = [b.latency_h for b in req if b.event is not None]
        print(f"burns >= 5 cm/s detected at the first night after: {len(first)}/{len(req)} = "
              f"{rate:.3f} (goal 1, ratio {rate:.3f}); detected at all "
              f"{sum(b.event is not None for b in req)}; latency after the burn: mean "
              f"{_fmt(float(np.mean(latency)) if latency else math.nan, 1)} h, max "
              f"{_fmt(max(latency) if latency else math.nan, 1)} h")
        for b in req:
            if b.latency_nights != 0:
                print(f"  missed or late: {b.burn.object_id} {b.burn.source} at "
                      f"{b.burn.t:.0f} |dv| {np.linalg.norm(b.burn.dv) * 1e3:.1f} mm/s; "
                      f"latency nights {b.latency_nights}")
        dv = [b for b in req if b.event is not None and math.isfinite(b.dv_error)]
        print(f"detected burns without a dv estimate (a located tail at the run's end, or "
              f"an estimate that failed): {sum(b.event is not None for b in req) - len(dv)}")
        if dv:
            within = sum(b.dv_error <= b.dv_goal for b in dv)
            worst = max(dv, key=lambda b: b.dv_error / b.dv_goal)
            print(f"dv error (each burn's latest revision): within max(10 %, 5 mm/s) "
                  f"{within}/{len(dv)}; "
                  f"worst {worst.dv_error * 1e3:.1f} mm/s for |dv| "
                  f"{np.linalg.norm(worst.burn.dv) * 1e3:.1f} mm/s (ratio to its goal "
                  f"{worst.dv_error / worst.dv_goal:.2f}); median ratio "
                  f"{np.median([b.dv_error / b.dv_goal for b in dv]):.2f}")
            mirrored = [b for b in dv if b.dv_error > b.dv_goal and _other_node_fits(b)]
            print(f"  of those outside the goal, north-south burns with both nodes in the "
                  f"gap (epoch window >= {MIRROR_WINDOW_H:g} h) whose other node's solution "
                  f"(the event's dv, normal part reversed) is within it: {len(mirrored)}")
    small = [b for b in m.burns if not b.required]
    print(f"burns below 5 cm/s (or never observed after): {len(small)}, detected "
          f"{sum(b.event is not None for b in small)}")
    fa, bound = m.rate_per_1000
    print(f"false alarms: {m.false_alarms} in {m.burn_free_nights} burn-free object-nights "
          f"({m.object_nights} tested) = {_fmt(fa, 2)} per 1,000 (goal <= {GOAL_FA:g}, ratio "
          f"{_fmt(fa / GOAL_FA, 2)}); 95 % upper bound {_fmt(bound, 1)} per 1,000 (ratio "
          f"{_fmt(bound / GOAL_FA, 1)})")
    first = {}  # the withheld objects' first initiation (days, nights)
    for obj, days, k in sorted(n.initiated.values(), key=lambda v: v[1]):
        if obj in n.withheld:
            first.setdefault(obj, (days, k))
    nights = [k for _, k in first.values()]
    print(f"new objects: {len(n.withheld)} uncatalogued observed, {len(n.initiated)} "
          f"initiated ids; clutter catalogued {n.clutter_catalogued} (goal 0), duplicates of "
          f"catalogued objects {n.duplicates}, objects initiated more than once "
          f"{n.repeated} (goal 0 both); time to catalogue (days after the first "
          f"tracklet, nights) of the uncatalogued: "
          + ", ".join(f"{o}: {d:.2f} d, {k}" for o, (d, k) in sorted(first.items()))
          + f" (goal <= {GOAL_NEW_NIGHTS:g} nights; ratio of the worst "
          f"{_fmt(max(nights) / GOAL_NEW_NIGHTS if nights else math.nan, 2)})")
    print("plots:", plot_association(a, gate, run_dir / "association_d2.png"))
    best = best_burn(m.burns)
    if best is not None:
        path = plot_burn(best, read_csv(run_dir / "estimates.csv"), run_dir / "burn_elements.png")
        print("       ", path, f"({best.burn.object_id}, burn at "
              f"{(best.burn.t - min(t for t, _ in truth.tracklets.values())) / DAY_S:.2f} d)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=("core", "pipeline"), default="core")
    parser.add_argument("--objects", type=int, default=30, help="objects simulated (30)")
    parser.add_argument("--nights", type=int, default=21, help="nights x 24 h (21)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--forces", default=OperationsSpec.forces, help="truth and fit forces")
    parser.add_argument("--per-year", type=float, default=OperationsSpec.per_year,
                        help="random burns per controlled object and year")
    parser.add_argument("--dv", type=float, nargs=2, default=(OperationsSpec.dv_min,
                                                              OperationsSpec.dv_max),
                        metavar=("MIN", "MAX"), help="m/s, random burn sizes")
    parser.add_argument("--false-per-hour", type=float, default=OperationsSpec.false_per_hour,
                        help="clutter tracklets per site and observing hour")
    parser.add_argument("--cluster", type=int, default=OperationsSpec.cluster_size,
                        help="members of the co-located cluster")
    parser.add_argument("--withheld", type=int, default=2,
                        help="objects left out of the initial catalogue (new objects)")
    parser.add_argument("--no-reacquire", action="store_true",
                        help="core mode: without the re-acquisition pass (core.reacquisition, "
                             f"burn sigma {DEFAULT_SIGMA_V} m/s RIC)")
    parser.add_argument("--no-locate", action="store_true",
                        help="core mode: a detected burn is taken to lie before its night "
                             "(no core.burn_location search inside it)")
    parser.add_argument("--refine-windows", type=int, default=REFINE_WINDOWS,
                        help="core mode: converged post-burn windows that refine a burn after "
                             f"its first multi-night estimate (core.burn_refinement; "
                             f"{REFINE_WINDOWS}; 0: off)")
    parser.add_argument("--use-nights", type=int, default=0,
                        help="run over the first N nights of the simulation only (0 = all; "
                             "pipeline mode: a bag of those nights' tracklets)")
    parser.add_argument("--score-only", action="store_true",
                        help="score the run directory's CSVs again (no run); the truth is cut "
                             "at its last tracklet")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "ops")
    parser.add_argument("--timeout", type=float, default=3600.0, help="s, pipeline mode")
    args = parser.parse_args()
    spec = _spec(args)
    wall, cpu = time.perf_counter(), time.process_time()
    sim = simulated(spec, args.out)
    print((sim / "simulation.txt").read_text(encoding="utf-8").strip())
    _, population = build_scenario(spec)
    withheld = withheld_ids(population, args.withheld)
    catalogued = {o.spec.id for o in population} - withheld
    clustered = {o.spec.id for o in population if o.cluster >= 0}
    print(f"{len(population)} objects ({len(clustered)} in one co-located cluster), "
          f"withheld (new): {sorted(withheld)}")
    use = args.use_nights
    until = utc_s(EPOCH) + use * DAY_S if use else math.inf
    variant = "".join(f"_no_{name}" for name, off in (("reacquire", args.no_reacquire),
                                                       ("locate", args.no_locate),
                                                       ("refine", not args.refine_windows))
                      if off)
    run_dir = sim / (args.mode + (variant if args.mode == "core" else "")
                     + (f"_{use}nights" if use else ""))
    run_dir.mkdir(parents=True, exist_ok=True)
    if args.score_only:
        until = min(until, max(utc_s(r["tracklet_utc"])
                               for r in read_csv(run_dir / "associations.csv")) + 1.0)
        print(f"scoring {run_dir} again, truth up to its last tracklet + 1 s")
    elif args.mode == "core":
        summary = CoreRun(sim / "bag" / "bag", population, spec.forces, withheld, run_dir,
                          args.seed, 0.0 if args.no_reacquire else DEFAULT_SIGMA_V,
                          None if not use else round(until * 1e9),
                          None if args.no_locate else LocationConfig(),
                          args.refine_windows).run()
        print(f"core run: {summary.assessments} object-nights tested, {summary.fits} fits, "
              f"{summary.failures} failures, {summary.reacquired} tracklets re-acquired by "
              f"the burn hypothesis, {summary.located} burns located inside their night, "
              f"{summary.refined} burn estimates refined by later windows, "
              f"{summary.initiated} objects initiated, {summary.matched} "
              f"tracklets matched to a catalogued object, "
              f"{summary.rejected} invalid tracklets rejected; wall / CPU s: "
              + ", ".join(f"{k} {w:.0f}/{c:.0f}" for k, (w, c) in summary.seconds.items()))
    else:
        catalogue = write_catalogue(run_dir / "catalogue.csv", population, withheld, args.seed)
        bag = first_nights(sim / "bag" / "bag", run_dir / "bag", until) if use else \
            sim / "bag" / "bag"  # fmt: skip
        seconds = _run_pipeline(bag, catalogue, run_dir, args.timeout)
        print(f"pipeline: {seconds:.0f} s wall")
    longitude = {o.spec.id: o.longitude_deg for o in population}
    report(Truth.read(sim / "bag", longitude, until), run_dir, catalogued, clustered,
           AssociationConfig().gate)
    print(f"bench: wall {time.perf_counter() - wall:.0f} s, CPU {time.process_time() - cpu:.0f}"
          " s (this process; the pipeline's nodes are separate processes)")


if __name__ == "__main__":
    main()
