"""``geosync scenario catalogue``: write a GEO-population survey scenario YAML.

``geosync scenario catalogue --objects 1040 --seed N --out FILE.yaml [--sites network|FILE]
[--nights 2] [--forces SPEC] [--revisit-min 30] [--track-points 4] [--cadence 60]`` draws the
population of :mod:`geosync_sim_sensor.core.catalogue` (seeded: same arguments, same file),
gives the sites (the four-site ``network`` or the ``sites`` list of a scenario YAML FILE)
their weather gaps (network sites only, as ``schedule.gaps`` with ``site``) and a survey
schedule, and writes a scenario that ``geosync simulate --scenario FILE.yaml`` reads. It
prints the count of each class.

Issue [4/4] options: ``--stationkeeping`` gives the controlled objects the stationkeeping
policy (C1 east-west and north-south, C2 east-west; :mod:`.core.stationkeeping`);
``--maneuvers-per-year R [--maneuver-dv MIN MAX]`` adds seeded random burns to the
controlled objects (``catalogue.with_maneuvers``); ``--unlabelled`` and
``--false-per-hour F`` set the ``detections`` section (no object ids; clutter tracklets).
"""

from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import replace
from pathlib import Path

import yaml

from geosync_propagator.core.forces import DEFAULT_FORCES
from geosync_sim_sensor.core.catalogue import (
    CLASSES,
    NETWORK_SITES,
    catalogue_scenario,
    survey_schedule,
    with_maneuvers,
)
from geosync_sim_sensor.core.scenario import load_scenario, scenario_to_dict
from geosync_sim_sensor.core.scenario_sections import detections_from_yaml


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``scenario`` sub-command (``scenario catalogue``) to the ``geosync`` parser."""
    parser = subparsers.add_parser("scenario", help="generate scenario files")
    kinds = parser.add_subparsers(dest="kind", required=True)
    cat = kinds.add_parser("catalogue", help="a GEO population seen by a site network")
    cat.add_argument("--objects", type=int, default=1040, help="number of objects (1040)")
    cat.add_argument("--seed", type=int, default=1, help="random seed >= 0 (1)")
    cat.add_argument("--out", type=Path, required=True, help="scenario YAML to write")
    cat.add_argument("--sites", default="network",
                     help="'network' (OGS, AMOS, SSO, SAAO) or a scenario YAML with sites")
    cat.add_argument("--epoch", default="2016-01-01T00:00:00Z", help="UTC ISO 8601 epoch")
    cat.add_argument("--nights", type=int, default=2, help="nights x 24 h (2)")
    cat.add_argument("--forces", default=DEFAULT_FORCES, help=f"truth forces ({DEFAULT_FORCES})")
    cat.add_argument("--cadence", type=float, default=60.0,
                     help="s, between a track's observations (60)")
    cat.add_argument("--track-points", type=int, default=4, help="observations a track (4)")
    cat.add_argument("--revisit-min", type=float, default=30.0,
                     help="min, from one track of an object to the next (30)")
    cat.add_argument("--stationkeeping", action="store_true",
                     help="stationkeeping for the controlled objects (C1 E-W + N-S, C2 E-W)")
    cat.add_argument("--maneuvers-per-year", type=float, default=0.0,
                     help="random burns per controlled object and year (0)")
    cat.add_argument("--maneuver-dv", type=float, nargs=2, default=(0.05, 0.5),
                     metavar=("MIN", "MAX"), help="m/s, random burn sizes (0.05 0.5)")
    cat.add_argument("--unlabelled", action="store_true",
                     help="detections without object ids (a truth file names them)")
    cat.add_argument("--false-per-hour", type=float, default=0.0,
                     help="clutter tracklets per site and observing hour (0)")
    cat.set_defaults(func=run_catalogue)


def run_catalogue(args: argparse.Namespace) -> int:
    """Generate the catalogue scenario, write it, print the class counts."""
    network = args.sites == "network"
    sites = NETWORK_SITES if network else load_scenario(args.sites).sites
    schedule = survey_schedule(args.epoch, args.nights, args.cadence, args.track_points,
                               args.revisit_min * 60.0)
    scenario, population = catalogue_scenario(args.objects, args.seed, sites, args.epoch,
                                              args.forces, schedule,
                                              cloud_fractions=None if network else {})
    population = with_maneuvers(population, args.seed, scenario.span_s, args.stationkeeping,
                                args.maneuvers_per_year, tuple(args.maneuver_dv))
    detections = detections_from_yaml({"labelled": not args.unlabelled,
                                       "false_per_hour": args.false_per_hour}, "detections")
    scenario = replace(scenario, objects=tuple(o.spec for o in population),
                       detections=detections)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(yaml.safe_dump(scenario_to_dict(scenario), sort_keys=False),
                        encoding="utf-8")
    counts = Counter(o.kind for o in population)
    clustered = sum(o.cluster >= 0 for o in population)
    controlled = sum(o.spec.stationkeeping is not None for o in population)
    burns = sum(len(o.spec.maneuvers) for o in population)
    print(f"geosync scenario catalogue: {len(population)} objects ("
          + ", ".join(f"{kind} {counts[kind]}" for kind in CLASSES)
          + f"; {clustered} co-located), {len(scenario.sites)} sites, "
          f"{len(scenario.schedule.gaps)} weather gaps, {controlled} stationkept, {burns} "
          f"random burns; wrote {args.out}")
    return 0
