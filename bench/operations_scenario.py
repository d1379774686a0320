"""The weeks-long unlabelled operations scenario of ``bench/bench_operations.py`` (issue 12).

A subset of the seeded 1,040-object catalogue population of issue 11
(``geosync_sim_sensor.core.catalogue``: the four-site network with its weather, the survey
schedule), with stationkeeping for the controlled objects, random burns, unlabelled
detections and star clutter, exactly as ``geosync scenario catalogue --stationkeeping
--maneuvers-per-year R --maneuver-dv MIN MAX --unlabelled --false-per-hour F`` builds them
for the whole population; only the subset is simulated (the simulator's cost is per object
and site-night).

The subset (:func:`select_objects`): first the members of one co-located cluster (up to
``cluster_size``, all stationkept at one slot), then the population in order, so drifting,
librating and other controlled objects follow in their catalogue proportions.

The simulation (``geosync simulate --tracklets``) is cached under ``out/``: the scenario
YAML, the bag and the truth files ``detections_truth.csv`` / ``maneuvers_truth.csv``; a
rerun with the same arguments reuses it.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import yaml

from geosync_sim_sensor.core.catalogue import (
    CatalogueObject,
    catalogue_scenario,
    survey_schedule,
    with_maneuvers,
)
from geosync_sim_sensor.core.scenario import Scenario, scenario_to_dict
from geosync_sim_sensor.core.scenario_sections import DetectionsSpec

EPOCH = "2016-01-01T00:00:00Z"  # UTC, the catalogue scenario's epoch (issue 11)
POPULATION = 1040  # objects of the seeded population the subset is drawn from


@dataclass(frozen=True)
class OperationsSpec:
    """What to simulate; units in the field comments."""

    objects: int = 40  # objects simulated
    nights: int = 21  # nights x 24 h from EPOCH
    seed: int = 1
    forces: str = "twobody,gravity4x4,sun,moon,srp"  # truth forces (ForceModel spelling)
    per_year: float = 24.0  # random burns per controlled object and year
    dv_min: float = 0.05  # m/s, random burn sizes (uniform in [dv_min, dv_max])
    dv_max: float = 0.2  # m/s
    false_per_hour: float = 1.0  # clutter tracklets per site and observing hour
    cluster_size: int = 4  # members of the co-located cluster taken first (3 to 6 exist)

    def tag(self) -> str:
        """A directory name naming every field (the cache key)."""
        return (f"ops_n{self.objects}_d{self.nights}_s{self.seed}_"
                f"{self.forces.replace(',', '+')}_r{self.per_year:g}_"
                f"dv{self.dv_min:g}-{self.dv_max:g}_f{self.false_per_hour:g}_"
                f"c{self.cluster_size}")


def select_objects(population: list[CatalogueObject], count: int,
                   cluster_size: int) -> list[CatalogueObject]:
    """One cluster's first ``cluster_size`` members, then the population in order, ``count``.

    The cluster is the first one (in population order) with at least ``cluster_size``
    members; without one, the largest.
    """
    members: dict[int, list[CatalogueObject]] = {}
    for obj in population:
        if obj.cluster >= 0:
            members.setdefault(obj.cluster, []).append(obj)
    if not members:
        return population[:count]
    big = [c for c in members.values() if len(c) >= cluster_size]
    chosen = (big[0] if big else max(members.values(), key=len))[:cluster_size]
    ids = {o.spec.id for o in chosen}
    return (chosen + [o for o in population if o.spec.id not in ids])[:count]


def build_scenario(spec: OperationsSpec) -> tuple[Scenario, list[CatalogueObject]]:
    """The scenario of the subset (module docstring) and its objects."""
    schedule = survey_schedule(EPOCH, spec.nights)
    scenario, population = catalogue_scenario(POPULATION, spec.seed, epoch=EPOCH,
                                              forces=spec.forces, schedule=schedule)
    population = with_maneuvers(population, spec.seed, scenario.span_s, True, spec.per_year,
                                (spec.dv_min, spec.dv_max))
    chosen = select_objects(population, spec.objects, spec.cluster_size)
    detections = DetectionsSpec(labelled=False, false_per_hour=spec.false_per_hour)
    return replace(scenario, objects=tuple(o.spec for o in chosen),
                   detections=detections), chosen


def simulated(spec: OperationsSpec, root: Path) -> Path:
    """The simulation directory of ``spec`` under ``root`` (simulated once, then cached).

    Holds ``scenario.yaml``, ``bag/bag`` (the tracklet bag), ``bag/detections_truth.csv``,
    ``bag/maneuvers_truth.csv`` and ``simulation.txt`` (:func:`simulate_scenario`).
    """
    out = root / spec.tag()
    if not (out / "bag" / "detections_truth.csv").exists():
        simulate_scenario(build_scenario(spec)[0], out)
    return out


def simulate_scenario(scenario: Scenario, out: Path) -> Path:
    """Write ``scenario`` to ``out/scenario.yaml`` and run ``geosync simulate --tracklets``.

    The outputs go to ``out/bag/``; ``out/simulation.txt`` records the command, its wall and
    CPU time (children's rusage) and the simulator's summary line. Returns ``out``.
    """
    out.mkdir(parents=True, exist_ok=True)
    path = out / "scenario.yaml"
    path.write_text(yaml.safe_dump(scenario_to_dict(scenario), sort_keys=False),
                    encoding="utf-8")
    command = [str(Path(sys.executable).with_name("geosync")), "simulate", "--scenario",
               str(path), "--out", str(out / "bag"), "--tracklets"]
    wall, cpu = time.perf_counter(), _children_cpu()
    run = subprocess.run(command, check=True, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - wall, _children_cpu() - cpu
    (out / "simulation.txt").write_text(
        f"{' '.join(command)}\nwall {wall:.1f} s, CPU {cpu:.1f} s\n"
        f"{run.stdout.splitlines()[0]}\n", encoding="utf-8")
    return out


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime
