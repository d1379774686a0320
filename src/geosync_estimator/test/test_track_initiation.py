"""Track initiation on the simulator's unlabelled tracklets (two sites, two nights, stars).

A near-stationary object and one drifting 2 deg/day (e = 0.01, i = 3 deg), seen from OGS and
SAAO on a survey schedule with star clutter, are fed to a ``TrackletPool`` in batches of
4 h of data, as the association node does: each batch is first associated with the objects
initiated so far (``core.association``), only its NEW tracklets join the pool.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from geosync_estimator.core.track_initiation import InitiationConfig, TrackletPool
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.catalogue import NETWORK_SITES, semimajor_axis, survey_schedule
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import ObjectSpec, Scenario
from geosync_sim_sensor.core.scenario_sections import DetectionsSpec
from geosync_sim_sensor.core.simulator import simulate

EPOCH = "2016-01-01T00:00:00Z"
SPECS = (NETWORK_SITES[0], NETWORK_SITES[3])
SITES = {s.id: Site.from_degrees(s.latitude_deg, s.longitude_deg, s.height_m, s.id)
         for s in SPECS}  # fmt: skip
GMST = math.degrees(greenwich_sidereal_angle(Epoch.from_utc_iso(EPOCH)))
BATCH_NS = 4 * 3600 * 10**9
DAY_NS = 86_400 * 10**9
# The benchmark's replay of tracklets the association node's way, reused.
_spec = importlib.util.spec_from_file_location(
    "bench_initiation", Path(__file__).parents[3] / "bench" / "bench_initiation.py"
)
bench = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = bench  # its dataclasses look their module up
_spec.loader.exec_module(bench)


def _object(object_id: str, longitude: float, drift: float, e: float, inc: float,
            **srp: float) -> ObjectSpec:  # fmt: skip
    return ObjectSpec(id=object_id, epoch=EPOCH, a_m=semimajor_axis(drift, True), e=e,
                      i_deg=inc, raan_deg=0.0, argp_deg=0.0,
                      mean_anomaly_deg=(longitude + GMST) % 360.0, **srp)  # fmt: skip


@pytest.fixture(scope="module")
def sim():
    objects = (_object("STAT", 0.0, 0.0, 3e-4, 0.1), _object("DRIFT", 5.0, 2.0, 0.01, 3.0))
    return simulate(Scenario(sites=SPECS, objects=objects, schedule=survey_schedule(EPOCH, 2),
                             detections=DetectionsSpec(labelled=False, false_per_hour=3.0)))


@pytest.fixture(scope="module")
def high_area_to_mass():
    """A near-stationary object with C_r A/m = 1.58 x 2.46 / 1.23 = 3.2 m^2/kg (the weeks-long
    benchmark's GEO-D-0026), 60 times the pool's default SRP product (0.052 m^2/kg)."""
    spec = _object("HAMR", 0.0, 0.0, 3e-4, 0.1, area_m2=2.46, mass_kg=1.23, cr=1.58)
    return simulate(Scenario(sites=SPECS, objects=(spec,), schedule=survey_schedule(EPOCH, 2),
                             detections=DetectionsSpec(labelled=False, false_per_hour=0.0)))


def _assert_within_covariance(sim, obj, new) -> None:
    """The confirming fit against truth: with the truth's force model and the stated sigmas,
    d2 = dx^T P^-1 dx is chi-square with 6 dof; gated at 99.9 % (each test checks <= 2)."""
    states = sim.truth[obj]
    sec, nanosec = new.fit.epoch.posix_utc()
    stamp = sec * 10**9 + nanosec  # the fit's epoch: the group's last observation
    x_true = states.states[np.searchsorted(states.stamps_ns, stamp)]
    dx = new.fit.cartesian - x_true
    d2 = float(dx @ np.linalg.solve(new.fit.covariance_cartesian, dx))
    assert d2 <= chi2.ppf(0.999, 6), (obj, d2)


def _run(tracklets, pool, catalogue=None):
    """Feed the node's way (bench_initiation.run_pool); promotions, decisions, expired."""
    replay = bench.run_pool(tracklets, SITES, pool, BATCH_NS, catalogue)
    return replay.promoted, replay.decided, replay.expired


@pytest.mark.slow
def test_a_mispredicted_catalogued_object_is_matched_not_initiated_again(sim):
    """STAT catalogued at its first tracklet with C_r A/m 20 m^2/kg (truth: the default,
    0.05): over a night its prediction is off by ~100 km, its tracklets go NEW, the pool
    confirms them; the match (SRP bound 30 m^2/kg >= the 20 m^2/kg error) takes them as
    STAT. DRIFT, 5 deg away, is still initiated."""
    truth = sim.detection_truth
    stat = sim.truth["STAT"]
    first = min(t.observations[0].stamp_ns for t in sim.tracklets
                if truth[t.tracklet_id] == "STAT")  # fmt: skip
    k = int(np.searchsorted(stat.stamps_ns, first))
    catalogue = {"STAT": OrbitState(stat.epochs[k], stat.states[k],
                                    np.diag([100.0**2] * 3 + [0.01**2] * 3), 20.0)}
    pool = TrackletPool()
    promoted, decided, _expired = _run(sim.tracklets, pool, catalogue)
    matched = [new for new, _when in promoted if new.matched]
    initiated = [new for new, _when in promoted if not new.matched]
    assert matched and {new.object_id for new in matched} == {"STAT"}
    assert pool.counts["matched_catalogue"] == len(matched)
    assert len(initiated) == 1 == pool.counts["initiated"]
    assert {truth[tid] for _site, tid in initiated[0].tracklets} == {"DRIFT"}
    # every tracklet decided STAT is STAT's
    assert all(truth[tid] == "STAT" for (_site, tid), obj in decided.items() if obj == "STAT")


@pytest.mark.slow
def test_both_objects_initiated_within_two_nights_and_no_clutter(sim):
    truth = sim.detection_truth
    promoted, decided, _expired = _run(sim.tracklets, TrackletPool())
    first_seen = {}
    for t in sim.tracklets:
        first_seen.setdefault(truth[t.tracklet_id], t.observations[0].stamp_ns)
    owners = {}
    for new, when in promoted:
        objects = {truth[tracklet_id] for _site, tracklet_id in new.tracklets}
        assert len(objects) == 1 and CLUTTER not in objects, objects  # pure, never clutter
        (obj,) = objects
        assert obj not in owners, "initiated twice"  # later tracklets were ASSIGNED instead
        owners[obj] = new.object_id
        assert when - first_seen[obj] <= 2 * DAY_NS  # catalogued within two nights
        _assert_within_covariance(sim, obj, new)
    assert set(owners) == {"STAT", "DRIFT"}
    # No real tracklet is ever decided (linked or assigned) for another object.
    for obj, object_id in owners.items():
        ours = [t for t in sim.tracklets if truth[t.tracklet_id] == obj]
        missed = [t for t in ours if decided.get((t.site_id, t.tracklet_id)) != object_id
                  and (t.site_id, t.tracklet_id) in decided]  # fmt: skip
        assert not missed  # never decided for another object
    clutter = {(t.site_id, t.tracklet_id) for t in sim.tracklets
               if truth[t.tracklet_id] == CLUTTER}  # fmt: skip
    assert clutter and not clutter & set(decided)


def test_clutter_alone_initiates_nothing_and_expires_as_clutter(sim):
    truth = sim.detection_truth
    stars = [t for t in sim.tracklets if truth[t.tracklet_id] == CLUTTER]
    pool = TrackletPool(replace(InitiationConfig(), horizon_s=6 * 3600.0))
    promoted, decided, expired = _run(stars, pool)
    assert stars and not promoted and not decided
    # Every star is either expired (older than 6 h of data) or still pooled: nothing lost.
    assert len(expired) + len(pool) == len(stars) and expired
    assert pool.counts["clutter"] == len(expired) and pool.counts["initiated"] == 0


@pytest.mark.slow
def test_the_general_iod_initiates_the_drifting_object_when_the_circular_is_refused(sim):
    """iod_rms_max 0 refuses every circular IOD: the admissible-region IOD starts the fit."""
    truth = sim.detection_truth
    start = sim.tracklets[0].observations[0].stamp_ns
    first_night = [t for t in sim.tracklets if truth[t.tracklet_id] in ("DRIFT", CLUTTER)
                   and t.observations[-1].stamp_ns - start < DAY_NS // 2]  # fmt: skip
    pool = TrackletPool(replace(InitiationConfig(), iod_rms_max=0.0))
    promoted, _decided, _expired = _run(first_night, pool)
    assert len(promoted) == 1 and pool.counts["iod_circular"] == 0
    (new, _when), = promoted
    assert new.iod == "admissible_region"
    assert {truth[tracklet_id] for _site, tracklet_id in new.tracklets} == {"DRIFT"}
    _assert_within_covariance(sim, "DRIFT", new)


@pytest.mark.parametrize(("name", "value"), [("horizon_s", 0.0), ("max_drift", -1.0),
                                             ("gate_probability", 1.0), ("min_tracklets", 2),
                                             ("capacity", 0), ("chain_gap_s", math.nan),
                                             ("match_area_to_mass_max", -1.0)])
def test_bad_settings_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=name):
        InitiationConfig(**{name: value})


def test_a_flood_beyond_capacity_drops_the_oldest_as_clutter_and_counts_them(sim):
    truth = sim.detection_truth
    stars = [t for t in sim.tracklets if truth[t.tracklet_id] == CLUTTER
             and len(t.observations) >= 2]  # fmt: skip
    pool = TrackletPool(replace(InitiationConfig(), capacity=5))
    dropped = pool.add(stars, SITES)
    assert len(stars) > 5 and len(pool) == 5
    # the pool's age is the mid time (mean observation stamp)
    oldest = sorted(stars, key=lambda t: np.mean([o.stamp_ns for o in t.observations])
                    )[: len(stars) - 5]  # fmt: skip
    assert set(dropped) == {(t.site_id, t.tracklet_id) for t in oldest}
    assert pool.counts["dropped"] == pool.counts["clutter"] == len(stars) - 5


@pytest.mark.slow
def test_two_nights_in_one_call_are_one_object_even_when_the_first_fit_mispredicts(
        high_area_to_mass):  # fmt: skip
    """Both nights pooled before one ``initiate`` call (the association node's first batch
    after a fast replay). The first night's fit, with the default SRP, is off by tens of km
    a day later (0.5 x 4.56e-6 m/s^2 x 3.2 x (86400 s)^2 = 54 km at most, against sigmas of
    ~0.1-1 km), so it absorbs none of the second night; the second night's confirmed group
    then matches it (C_r A/m profile up to 30 m^2/kg) and joins it: one object, not two."""
    sim = high_area_to_mass
    pool = TrackletPool()
    pool.add(sim.tracklets, SITES)
    promoted = pool.initiate(SITES)
    assert pool.counts["merged"] >= 1  # the case under test happened: a group joined
    assert len(promoted) == 1 == pool.counts["initiated"] and not promoted[0].matched
    (new,) = promoted
    assert {sim.detection_truth[tracklet_id] for _site, tracklet_id in new.tracklets} == {"HAMR"}
    mids = {(t.site_id, t.tracklet_id): t.observations[0].stamp_ns for t in sim.tracklets}
    linked = sorted(mids[key] for key in new.tracklets)
    assert linked[-1] - linked[0] >= DAY_NS // 2  # both nights (night_s = 12 h apart)
