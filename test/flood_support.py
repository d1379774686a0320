"""A catalogue flood: many GEO objects, four sites, two nights, through `geosync pipeline`.

Shared by ``test/test_pipeline_flood.py`` (a CI-sized flood) and ``bench/bench_flood.py``
(the acceptance size: >= 30,000 observations of 200 objects). Objects are spread in groups of
a quarter around each site's longitude (+-25 deg), so that every object is seen at night from
one site on both nights; truth and fits use two-body dynamics, which keeps 200 fits
affordable. Mean anomalies are TDRS 8's (about 171 deg W at the epoch) plus the longitude
offset, as in ``test/data/geo_cluster_scenario.yaml``.
"""

from __future__ import annotations

import csv
import math
import re
import subprocess
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pipeline_support import pipeline_params

from geosync_propagator.graph import node_command
from geosync_sim_sensor.core.bag_io import write_bag
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import Simulation, simulate

#: (id, geodetic latitude deg, east longitude deg, height m): Haleakala, Socorro, Teide,
#: Siding Spring.
SITES = (("AMOS", 20.7083, -156.2567, 3058.0), ("SOCORRO", 33.8176, -106.6599, 1510.0),
         ("TEIDE", 28.3003, -16.5122, 2390.0), ("SSO", -31.2733, 149.0644, 1165.0))
TDRS8_LONGITUDE_DEG = -171.0  # deg east, sub-satellite longitude of TDRS 8's elements
TDRS8_MEAN_ANOMALY_DEG = 12.5343
NIGHT_GAP_S = 10_800.0  # the estimator's night_gap (config/pipeline.yaml)
#: Fit settings: two-body (the truth's dynamics), RK5 step 300 s (two-body GEO at 300 s:
#: RK5 local error ~ (n h)^6 a ~ (7.3e-5 * 300)^6 * 4.2e7 m ~ 5e-3 m, far below the 2"
#: ~ 400 m noise).
FIT = {"forces": "twobody", "step": 300.0}
_ESTIMATES = re.compile(r"geosync pipeline: (\d+) estimate\(s\) in ([\d.]+) s; "
                        r"observations: (\d+) to publish, (\d+) published, received by "
                        r"(.*?); (none lost|LOST|MISMATCH)")


def flood_scenario(objects: int, cadence_s: float, seed: int = 5) -> dict:
    """Scenario mapping: ``objects`` GEO objects, the four ``SITES``, two nights."""
    rng = np.random.default_rng(seed)
    specs = []
    for k in range(objects):
        longitude = SITES[k % len(SITES)][2] + rng.uniform(-25.0, 25.0)
        specs.append({
            "id": f"OBJ-{k:03d}", "a_m": float(42_164_170.0 + rng.uniform(-2e3, 2e3)),
            "e": 0.0002, "i_deg": float(rng.uniform(0.05, 3.0)), "raan_deg": 263.923,
            "argp_deg": 189.3889,
            "mean_anomaly_deg": float((TDRS8_MEAN_ANOMALY_DEG + longitude
                                       - TDRS8_LONGITUDE_DEG) % 360.0),
            "forces": "twobody"})
    return {"sites": [{"id": i, "latitude_deg": lat, "longitude_deg": lon, "height_m": h}
                      for i, lat, lon, h in SITES],
            "objects": specs, "schedule": {"cadence_s": cadence_s}, "noise": {"seed": 3}}


def nights_by_object(sim: Simulation, gap_s: float = NIGHT_GAP_S) -> dict[str, int]:
    """Nights per object as the estimator counts them: runs of stamps split by > gap_s."""
    stamps: dict[str, list[int]] = defaultdict(list)
    for obs in sim.observations:
        stamps[obs.object_id].append(obs.stamp_ns)
    return {object_id: 1 + int(np.sum(np.diff(np.sort(ns)) > gap_s * 1e9))
            for object_id, ns in stamps.items()}


@dataclass
class Replay:
    """What one ``geosync pipeline --bag ... --rate 0`` run gave."""

    returncode: int
    estimates: int  #: printed by the command
    published: int  #: observations, the player's report
    received: str  #: "name count" per estimator, the command's summary
    verdict: str  #: "none lost" | "LOST" | "MISMATCH"
    converged_objects: set[str]
    rows: list[dict[str, str]]  #: estimates.csv
    pipeline_s: float  #: wall time of the command
    reported_s: float  #: the command's own figure: start of the graph to the last estimate
    output: str  #: the command's stdout + stderr

    @property
    def received_counts(self) -> list[int]:
        """Observations received per estimator, from ``received``."""
        return [int(n) for n in re.findall(r"\S+ (\d+)", self.received)]


@dataclass
class FloodRun(Replay):
    """What one flood gave: the replay, plus the simulation behind it."""

    observations: int = 0  #: in the bag
    nights: dict[str, int] = field(default_factory=dict)  #: per object (``nights_by_object``)
    simulate_s: float = 0.0  #: wall time to simulate and write the bag


def replay(bag: Path, params: Path, out: Path, timeout_s: float, shards: int = 1) -> Replay:
    """Replay ``bag`` at rate 0 through ``geosync pipeline --shards`` with ``params``."""
    started = time.perf_counter()
    result = subprocess.run([node_command("geosync")[0], "pipeline", "--params", str(params),
                             "--bag", str(bag), "--rate", "0", "--out", str(out),
                             "--shards", str(shards), "--timeout", str(timeout_s)],
                            capture_output=True, text=True, timeout=timeout_s + 60.0)
    elapsed = time.perf_counter() - started
    output = result.stdout + result.stderr
    match = _ESTIMATES.search(output)
    rows: list[dict[str, str]] = []
    if (out / "estimates.csv").exists():
        with (out / "estimates.csv").open(encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
    converged = {row["object_id"] for row in rows if row["converged"] == "True"}
    return Replay(result.returncode, int(match[1]) if match else -1,
                  int(match[4]) if match else -1, match[5] if match else "",
                  match[6] if match else "", converged, rows, elapsed,
                  float(match[2]) if match else math.nan, output)  # fmt: skip


def run_flood(tmp_path: Path, objects: int, cadence_s: float,
              timeout_s: float = 1800.0) -> FloodRun:
    """Simulate the flood into a bag and replay it at rate 0 through `geosync pipeline`."""
    started = time.perf_counter()
    sim = simulate(scenario_from_dict(flood_scenario(objects, cadence_s)))
    bag = write_bag(tmp_path / "bag", sim.observations, sim.sites)
    simulated = time.perf_counter() - started
    params = pipeline_params(tmp_path / "params.yaml", estimator=FIT, propagator=FIT)
    run = replay(bag, params, tmp_path / "out", timeout_s)
    return FloodRun(**vars(run), observations=len(sim.observations),
                    nights=nights_by_object(sim), simulate_s=simulated)
