"""Association of the real simulator's unlabelled tracklets (a CI-sized bench_association).

Two co-located clusters (3 + 3 objects within 0.04 deg) seen from OGS over one short
night by ``geosync_sim_sensor.core.simulator.simulate`` in unlabelled mode with star
clutter; the catalogue is the 300-object population (the observed six and 294 others as
candidates), each the truth plus a draw from its stated covariance (bench_association).
"""

from __future__ import annotations

import importlib.util
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from geosync_estimator.core.association import (
    AMBIGUOUS,
    ASSIGNED,
    NEW,
    AssociationConfig,
    associate,
)
from geosync_propagator.core.observation import Site
from geosync_sim_sensor.core.catalogue import NETWORK_SITES, generate_population, survey_schedule
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import Scenario
from geosync_sim_sensor.core.scenario_sections import DetectionsSpec
from geosync_sim_sensor.core.simulator import simulate

EPOCH = "2016-01-01T00:00:00Z"
# The benchmark's catalogue of estimates (truth + draws from its stated covariance), reused.
_spec = importlib.util.spec_from_file_location(
    "bench_association", Path(__file__).parents[3] / "bench" / "bench_association.py"
)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


@pytest.mark.slow
def test_simulated_unlabelled_night_is_associated_with_derived_precision_and_recall():
    population = generate_population(300, 1)
    observed = [o for o in population if o.cluster in (6, 8)]
    ogs = NETWORK_SITES[0]
    schedule = replace(survey_schedule(EPOCH, 1), night_length_h=4.0)
    scenario = Scenario(
        sites=(ogs,),
        objects=tuple(o.spec for o in observed),
        schedule=schedule,
        detections=DetectionsSpec(labelled=False, false_per_hour=3.0),
    )
    sim = simulate(scenario)
    truth = sim.detection_truth
    catalogue = bench.perturbed_catalogue(population, np.random.default_rng(12))
    srp = {o.spec.id: (o.spec.mass_kg, o.spec.area_m2, o.spec.cr) for o in population}
    site = Site.from_degrees(ogs.latitude_deg, ogs.longitude_deg, ogs.height_m, ogs.id)
    result = associate(sim.tracklets, {ogs.id: site}, catalogue, srp=srp)
    real = [r for r in result if truth[r.tracklet_id] != CLUTTER]
    clutter = [r for r in result if truth[r.tracklet_id] == CLUTTER]
    assert len(real) >= 30 and clutter  # 6 objects x >= 5 tracks; Poisson(3/h x ~8 h) stars
    assert {r.tracklet_id for r in result} == {t.tracklet_id for t in sim.tracklets}
    # Precision: a wrong assignment needs a neighbour inside the gate. Neighbours are >= 36
    # arcsec away, the gate radius is sqrt(18.5) x ~1.5 arcsec = 6.5 arcsec: none may occur.
    wrong = [r for r in real if r.decision == ASSIGNED and r.object_id != truth[r.tracklet_id]]
    assert not wrong
    # Recall: a true pair fails the 99.9 % gate with probability 1e-3; for n <= 100 real
    # tracklets P(>= 2 misses) <= C(100, 2) 1e-6 = 5e-3, so at most one may be missed.
    missed = [r for r in real if r.object_id != truth[r.tracklet_id]]
    assert len(missed) <= 1, missed
    # Clutter: a star moves ~15 arcsec/s against a GEO object: its rate residual alone is
    # thousands of sigmas; every star tracklet stays NEW.
    assert all(r.decision == NEW and r.object_id == "" for r in clutter)
    # The night-level groups (core.association_groups) only decide AMBIGUOUS tracklets: an
    # assigned one keeps its object, a new one stays new (the wrong ones were excluded above).
    singles = associate(sim.tracklets, {ogs.id: site}, catalogue,
                        AssociationConfig(group_decisions=False), srp=srp)  # fmt: skip
    for one, night in zip(singles, result, strict=True):
        assert (one.decision, one.object_id) == (night.decision, night.object_id) or (
            one.decision == AMBIGUOUS and night.decision == ASSIGNED)
