"""Ingest through ``geosync pipeline``: the same nights as a bag of tracklets vs of singles.

The flood catalogue of ``test/flood_support.py`` (``--objects`` GEO objects around four
sites, two nights, two-body) observed every ``--cadence`` s in tracks of ``--track`` s
separated by ``--gap`` s, written twice: one ``AngularObservation`` message per observation
(``/observations``) and one ``Tracklet`` per track (``/tracklets``). Each bag is replayed at
rate 0 through ``geosync pipeline`` with ``nights_per_window`` above the nights (no window
closes, no fit runs: the run is ingest alone, and the command exits 4, "no estimate").
Printed per bag: messages, observations, the command's own time from the start of the graph
to the end (``reported``), the command's wall time, what it counted (published, received,
verdict), the ingest rate (observations / reported time) and the ratio tracklets / singles.

Usage: ``.venv/bin/python bench/bench_pipeline_tracklets.py [--objects 100] [--cadence 120]
[--track 600] [--gap 1800]`` (set ``ROS_DOMAIN_ID`` to a domain nobody else uses: the
command's supervisor must hear one source only). Measured on the shared 2-core machine (load
5) with the defaults: 27,121 observations, 5,430 tracklets (5 per track); singles 98.3 s
(276 observations/s), tracklets 24.0 s (1,130 observations/s): ratio 4.1. Both "none lost".
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

from flood_support import FIT, flood_scenario, replay  # noqa: E402
from pipeline_support import pipeline_params  # noqa: E402

from geosync_sim_sensor.core.bag_io import write_bag  # noqa: E402
from geosync_sim_sensor.core.scenario import scenario_from_dict  # noqa: E402
from geosync_sim_sensor.core.simulator import simulate  # noqa: E402


def main() -> int:
    """Replay both bags; exit 0 if neither lost an observation."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=100)
    parser.add_argument("--cadence", type=float, default=120.0, help="s between observations")
    parser.add_argument("--track", type=float, default=600.0, help="s, track length")
    parser.add_argument("--gap", type=float, default=1800.0, help="s between tracks")
    args = parser.parse_args()
    scenario = flood_scenario(args.objects, args.cadence)
    scenario["schedule"].update(track_s=args.track, track_gap_s=args.gap)
    started = time.perf_counter()
    sim = simulate(scenario_from_dict(scenario))
    print(f"bench_pipeline_tracklets: {len(sim.observations)} observations in "
          f"{len(sim.tracklets)} tracklets of {args.objects} objects simulated in "
          f"{time.perf_counter() - started:.0f} s", flush=True)
    ok, rates = True, {}
    with tempfile.TemporaryDirectory(prefix="geosync-tracklets-") as tmp:
        work = Path(tmp)
        params = pipeline_params(work / "params.yaml", estimator={**FIT,
                                 "nights_per_window": 1000}, propagator=FIT)  # fmt: skip
        bags = {"singles": write_bag(work / "singles", sim.observations, sim.sites),
                "tracklets": write_bag(work / "tracklets", (), sim.sites,
                                       tracklets=sim.tracklets)}
        messages = {"singles": len(sim.observations), "tracklets": len(sim.tracklets)}
        for name, bag in bags.items():
            run = replay(bag, params, work / f"out_{name}", 1800.0)
            rates[name] = run.published / run.reported_s
            print(f"  {name}: {messages[name]} messages, {run.published} observations "
                  f"published, received by {run.received} ({run.verdict}); {run.reported_s:.1f}"
                  f" s reported (command {run.pipeline_s:.1f} s, exit {run.returncode}): "
                  f"{rates[name]:.0f} observations/s", flush=True)
            ok = ok and run.verdict == "none lost"
    print(f"  ratio tracklets / singles ingest rate: {rates['tracklets'] / rates['singles']:.1f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
