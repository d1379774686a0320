"""``geosync simulate``: simulate observation nights into CSV files and a rosbag2 bag.

``geosync simulate [--scenario FILE.yaml] --out DIR`` writes ``DIR/truth.csv``,
``DIR/observations.csv`` (the ``geosync fit`` input), ``DIR/bag/`` and ``DIR/scenario.yaml``
(see :func:`geosync_sim_sensor.core.simulator.write_simulation`). Without ``--scenario`` the
default scenario (``config/default_scenario.yaml``: TDRS 8 from AMOS, two nights) is used.
The summary printed names each object's force model and spacecraft (mass, SRP area, C_r),
which ``DIR/scenario.yaml`` records beside the CSV files; ``--eop FILE`` gives a newer
IERS finals2000A table. With ``detections: {labelled: false}`` or clutter in the scenario the
bag's observations are as the sensor issues them (unlabelled: empty object ids) and
``DIR/detections_truth.csv`` (or ``--truth FILE``) names the object (or ``clutter``) behind
each; with burns (``maneuvers:``, ``stationkeeping:``) ``DIR/maneuvers_truth.csv`` lists
every burn executed. With ``--tracklets`` the bag records each track as one
``geosync_msgs/Tracklet`` on ``/tracklets`` (as a survey sensor publishes it, and as
``sim_sensor_node`` does unlabelled) instead of its single observations on ``/observations``;
the observations, ids, stamps and angles are the same.
"""

from __future__ import annotations

import argparse
import shutil
import time
from dataclasses import replace
from pathlib import Path

from geosync_propagator.cli import add_eop_argument
from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.bag_io import STORAGES, write_bag
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import default_scenario, load_scenario
from geosync_sim_sensor.core.schedule import dark_runs
from geosync_sim_sensor.core.simulator import Simulation, simulate, write_simulation


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` sub-command to the ``geosync`` parser."""
    parser = subparsers.add_parser("simulate", help="simulate observation nights (CSV + bag)")
    parser.add_argument("--scenario", type=Path, default=None,
                        help="scenario YAML (default: the TDRS 8 / AMOS two-night scenario)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--storage", choices=STORAGES, default="mcap",
                        help="bag storage (default mcap)")
    parser.add_argument("--seed", type=int, default=None, help="override noise.seed")
    parser.add_argument("--no-noise", action="store_true", help="perfect observations")
    parser.add_argument("--truth", type=Path, default=None,
                        help="detection truth CSV (default DIR/detections_truth.csv; written "
                             "when the scenario is unlabelled or has clutter)")
    parser.add_argument("--tracklets", action="store_true",
                        help="record each track as one Tracklet on /tracklets instead of its "
                             "single observations on /observations")
    add_eop_argument(parser)
    parser.set_defaults(func=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    """Simulate, write the outputs and print a summary."""
    scenario = default_scenario() if args.scenario is None else load_scenario(args.scenario)
    noise = scenario.noise
    if args.seed is not None:
        if args.seed < 0:
            raise ValueError(f"--seed must be >= 0, got {args.seed}")
        noise = replace(noise, seed=args.seed)
    if args.no_noise:
        noise = replace(noise, enabled=False)
    scenario = replace(scenario, noise=noise)
    started = time.perf_counter()
    sim = simulate(scenario)
    elapsed = time.perf_counter() - started
    paths = _write(sim, args)
    clutter = sum(truth == CLUTTER for truth in sim.detection_truth.values())
    burns = sum(len(truth.burns) for truth in sim.truth.values())
    print(f"geosync simulate: {len(sim.observations)} observations in {elapsed:.1f} s; "
          f"{len(sim.tracklets)} tracklets ({clutter} clutter, "
          f"{'labelled' if scenario.detections.labelled else 'unlabelled'}), {burns} burns")
    for obj in scenario.objects:
        print(f"  {obj.id}: forces {obj.forces}; mass {obj.mass_kg} kg, area {obj.area_m2} "
              f"m^2, C_r {obj.cr}")
    for pair in sim.pairs:
        print(f"  {pair.object_id} from {pair.site_id}: {int(pair.selected.sum())} "
              "observations")
        for i0, i1 in dark_runs(pair.selected):
            first, last = pair.stamps_ns[i0], pair.stamps_ns[i1 - 1]
            print(f"    {i1 - i0:5d} from {_utc(first)} to {_utc(last)}")
    for path in paths:
        print(f"  wrote {path}")
    return 0


def _write(sim: Simulation, args: argparse.Namespace) -> list[Path]:
    """Write the outputs; with ``--tracklets`` the bag holds the sites and the tracklets.

    ``write_simulation`` writes its bag of single observations (here only the sites, cheap),
    which is then replaced by one with the tracklets.
    """
    if not args.tracklets:
        return write_simulation(sim, args.out, storage=args.storage, truth_path=args.truth)
    paths = write_simulation(replace(sim, observations=[]), args.out, storage=args.storage,
                             truth_path=args.truth)
    bag = args.out / "bag"
    shutil.rmtree(bag)
    write_bag(bag, (), sim.sites, storage=args.storage, tracklets=sim.tracklets)
    return paths


def _utc(stamp_ns: int) -> str:
    return Epoch.from_utc_posix(*divmod(int(stamp_ns), NANOSECONDS_PER_SECOND)).utc_iso(0)
