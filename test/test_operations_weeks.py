"""Days of unlabelled catalogue nights through the cores: the issue-12 goals, scored.

The small version of ``bench/bench_operations.py`` (its scenario, loop and scorer, imported
from ``bench/``): from the seeded catalogue population of issue 11, two members of one
co-located cluster (one slot, +-0.05 deg box) and one drifting object near it, seen by
the network's two sites at that longitude (OGS, SAAO) without weather for ``NIGHTS``
nights; two-body truth and fits (for speed: the loop and its statistics do not depend on
the force model when truth and fit share it); star clutter at ``CLUTTER_PER_HOUR`` per
site and observing hour; detections unlabelled. One cluster member burns once
(``BURN_DV``, in-track and cross-track, at 12:00 UTC: daytime at the cluster's sites).
The drifting object is left out of the initial catalogue: a new object to initiate.

Run through ``operations_core.CoreRun`` (association with the re-acquisition pass, track
initiation, maneuver tests, window fits, burn estimates) and scored by
``operations_score`` against the simulator's truth files. Tolerances (derived, beside each
assertion): the gate's 0.1 % miss rate per tracklet, the detection's 1e-4 false-alarm
budget per object-night, the burn estimate's own covariance.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2, poisson

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))  # the bench's modules

from operations_core import CoreRun  # noqa: E402
from operations_scenario import EPOCH, POPULATION, select_objects, simulate_scenario  # noqa: E402
from operations_score import (  # noqa: E402
    Truth,
    read_csv,
    score_associations,
    score_maneuvers,
    score_new_objects,
)

from geosync_sim_sensor.core.catalogue import catalogue_scenario, survey_schedule  # noqa: E402
from geosync_sim_sensor.core.scenario_sections import Burn, DetectionsSpec  # noqa: E402

NIGHTS = 4
CLUTTER_PER_HOUR = 1.0  # per site and observing hour
BURN_UTC = "2016-01-03T12:00:00Z"
BURN_DV = (0.0, 0.08, 0.05)  # m/s RIC: |dv| 9.4 cm/s, above the 5 cm/s goal
FORCES = "twobody"
SITES = ("OGS", "SAAO")  # the network's two sites that see the cluster's slot (28 deg W)


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, list, set[str]]:
    scenario, population = catalogue_scenario(POPULATION, 1, epoch=EPOCH, forces=FORCES,
                                              schedule=survey_schedule(EPOCH, NIGHTS),
                                              cloud_fractions={})
    cluster = select_objects(population, 2, 2)
    # a drifting object near the cluster's slot, so the same two sites see all three
    drifting = next(o for o in population if o.kind == "D"
                    and abs(o.longitude_deg - cluster[0].longitude_deg) < 30.0)
    burner = replace(cluster[0], spec=replace(cluster[0].spec,
                                              maneuvers=(Burn(BURN_UTC, BURN_DV),)))
    chosen = [burner, cluster[1], drifting]
    scenario = replace(scenario, sites=tuple(s for s in scenario.sites if s.id in SITES),
                       objects=tuple(o.spec for o in chosen),
                       detections=DetectionsSpec(labelled=False,
                                                 false_per_hour=CLUTTER_PER_HOUR))
    out = simulate_scenario(scenario, tmp_path_factory.mktemp("ops"))
    withheld = {drifting.spec.id}
    CoreRun(out / "bag" / "bag", chosen, FORCES, withheld, out / "core").run()
    return out, chosen, withheld


@pytest.mark.slow
def test_week_of_unlabelled_nights(run) -> None:
    out, chosen, withheld = run
    ids = {o.spec.id for o in chosen}
    catalogued = ids - withheld
    clustered = {chosen[0].spec.id, chosen[1].spec.id}
    assert chosen[0].cluster == chosen[1].cluster >= 0
    truth = Truth.read(out / "bag", {o.spec.id: o.longitude_deg for o in chosen})
    rows = read_csv(out / "core" / "associations.csv")
    assert len(rows) == len(truth.tracklets)  # every tracklet decided once, none lost

    new = score_new_objects(truth, rows, catalogued)
    # the drifting object is initiated once, within two nights of its first tracklet
    # (the pool links tracklets across <= 2 nights: InitiationConfig.horizon_s), and
    # neither clutter nor a catalogued object becomes a new object
    assert sorted(v[0] for v in new.initiated.values()) == sorted(withheld)
    assert all(1 <= v[2] <= 2 for v in new.initiated.values())
    assert new.clutter_catalogued == 0 and new.duplicates == 0

    a = score_associations(truth, rows, catalogued, clustered,
                           {k: v[0] for k, v in new.initiated.items()})
    # Each real tracklet misses its gate with probability 1 - 0.999 (d2 is chi-square(4) for
    # the right pair); misses over n tracklets are Poisson(n 1e-3): allow its 1 - 1e-4
    # quantile (fails once in 10,000 runs of a correct association).
    misses = poisson.ppf(1.0 - 1e-4, 1e-3 * a.real)
    assert a.real >= 200 and a.recall >= 1.0 - misses / a.real
    # A wrong pair inside the cluster would need the members' 0.02-0.1 deg separation
    # (250-1,250 arcsec against 2 arcsec sigmas) inside the gate: no allowance.
    assert a.precision == 1.0 and a.cluster_precision == 1.0
    assert a.clutter > 0 and a.clutter_assigned == 0
    # the correct pairs' d2 is chi-square(4): its mean 4 within 5 standard errors
    assert abs(a.d2_correct.mean() - 4.0) <= 5.0 * np.sqrt(8.0 / a.d2_correct.size)

    m = score_maneuvers(truth, read_csv(out / "core" / "maneuvers.csv"), rows, catalogued)
    burn = next(b for b in m.burns if b.burn.object_id == chosen[0].spec.id)
    assert burn.required and burn.event is not None and burn.latency_nights == 0
    # Δv: the goal max(10 %, 5 mm/s), or the estimate's own 99.9 % ellipsoid when that is
    # wider (two one-site nights: sigma(dv_c) ~ 3 mm/s, README "Maneuver detection")
    sigma = np.array([float(burn.event[k]) for k in ("sigma_dv_r_mps", "sigma_dv_i_mps",
                                                      "sigma_dv_c_mps")])
    bound = max(burn.dv_goal, float(np.sqrt(chi2.ppf(0.999, 3)) * np.linalg.norm(sigma)))
    assert burn.dv_error <= bound
    # false alarms: 1e-4 per object-night budget; P(>= 1 in N <= 20 nights) <= 2e-3
    assert m.burn_free_nights >= NIGHTS - 1
    assert m.false_alarms == 0
