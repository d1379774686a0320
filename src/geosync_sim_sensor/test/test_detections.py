"""Unlabelled detections, tracklets, star clutter and the detection truth file."""

from __future__ import annotations

import csv
import math
from dataclasses import replace

import numpy as np
import pytest
import yaml
from scipy.stats import poisson

from geosync_propagator.cli import main
from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND
from geosync_propagator.core.observation import ObservationGeometry, Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.bag_io import read_bag
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import Scenario, scenario_from_dict
from geosync_sim_sensor.core.schedule import night_mask
from geosync_sim_sensor.core.simulator import Simulation, simulate

SURVEY = {"nights": 1, "cadence_s": 120.0, "track_s": 480.0, "track_gap_s": 1320.0}


def _scenario(detections: dict, **schedule: float) -> Scenario:
    return scenario_from_dict({"schedule": {**SURVEY, **schedule}, "noise": {"seed": 3},
                               "detections": detections})


@pytest.fixture(scope="module")
def labelled() -> Simulation:
    return simulate(_scenario({}))


def test_unlabelled_mode_changes_only_the_ids(labelled):
    sim = simulate(_scenario({"labelled": False}))
    assert sim.observations and all(o.object_id == "" for o in sim.observations)
    assert all(t.object_id == "" for t in sim.tracklets)
    assert sim.observations == [replace(o, object_id="") for o in labelled.observations]
    assert [t.tracklet_id for t in sim.tracklets] == [t.tracklet_id for t in labelled.tracklets]
    assert sim.detection_truth == labelled.detection_truth
    assert set(sim.detection_truth.values()) == {"TDRS-8"}


def test_tracklets_are_the_tracks_and_the_truth_names_their_object(labelled):
    cadence_ns = round(SURVEY["cadence_s"] * NANOSECONDS_PER_SECOND)
    assert len(labelled.tracklets) > 10
    def key(o):
        return o.stamp_ns, o.site_id, o.object_id

    assert sorted((o for t in labelled.tracklets for o in t.observations), key=key) == sorted(
        labelled.observations, key=key)
    ids = [t.tracklet_id for t in labelled.tracklets]
    assert len(set(ids)) == len(ids) and ids[0] == "AMOS-1"
    for t in labelled.tracklets:
        assert labelled.detection_truth[t.tracklet_id] == t.object_id
        assert {(o.object_id, o.site_id) for o in t.observations} == {(t.object_id, t.site_id)}
        assert np.all(np.diff([o.stamp_ns for o in t.observations]) == cadence_ns)
        assert 1 <= len(t.observations) <= 4  # a track: 480 s / 120 s
    assert [t.stamp_ns for t in labelled.tracklets] == sorted(
        t.stamp_ns for t in labelled.tracklets)


def _observing_hours(sim: Simulation) -> float:
    """The site's observing time: dark candidates in the night's tracks, no gaps here."""
    pair, site = sim.pairs[0], sim.scenario.sites[0]
    schedule = sim.scenario.schedule
    dark = pair.sun_altitude < math.radians(site.sun_altitude_limit_deg)
    observing = night_mask(pair.stamps_ns, dark, None, schedule.track_s, schedule.track_gap_s)
    return observing.sum() * schedule.cadence_s / 3600.0


@pytest.mark.parametrize("measurement", ["AZEL", "RADEC"])
def test_clutter_is_poisson_per_observing_hour_and_stars_are_fixed(measurement):
    rate = 4.0
    data = {"sites": [{"measurement": measurement}], "schedule": {**SURVEY, "nights": 2},
            "noise": {"enabled": False}, "detections": {"false_per_hour": rate}}
    sim = simulate(scenario_from_dict(data))
    clutter = [t for t in sim.tracklets if sim.detection_truth[t.tracklet_id] == CLUTTER]
    # The count is Poisson(rate x hours): a 1e-6 two-sided interval.
    low, high = poisson.interval(1.0 - 1e-6, rate * _observing_hours(sim))
    assert low <= len(clutter) <= high and len(clutter) > 0
    cadence_ns = round(SURVEY["cadence_s"] * NANOSECONDS_PER_SECOND)
    assert sum(len(t.observations) == 4 for t in clutter) > 0.5 * len(clutter)
    site = sim.scenario.sites[0]
    for t in clutter:
        assert t.object_id == "" and all(o.object_id == "" for o in t.observations)
        assert 1 <= len(t.observations) <= 4
        assert np.all(np.diff([o.stamp_ns for o in t.observations]) == cadence_ns)
        if measurement == "RADEC":  # a star: one RA/Dec (noise off)
            assert len({(o.right_ascension, o.declination) for o in t.observations}) == 1
            continue
        epochs = [Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec) for o in t.observations]
        geometry = ObservationGeometry(Site.from_degrees(site.latitude_deg, site.longitude_deg,
                                                         site.height_m, site.id), epochs)
        az = np.array([o.azimuth for o in t.observations])
        el = np.array([o.elevation for o in t.observations])
        enu = np.column_stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
        gcrf = np.einsum("nji,nj->ni", geometry.gcrf_to_enu, enu)
        # one fixed GCRF direction: orthonormal rotations and atan2/asin round-off, ~1e-15
        np.testing.assert_allclose(gcrf, np.tile(gcrf[0], (len(epochs), 1)), atol=1e-12)
        assert el[0] >= math.radians(site.elevation_mask_deg)
    if measurement == "AZEL":  # stars move in az/el at up to 15 deg/h; GEO objects do not
        rates = [abs(t.observations[-1].elevation - t.observations[0].elevation)
                 for t in clutter if len(t.observations) == 4]
        assert max(rates) > math.radians(0.5)


def test_clutter_is_seeded():
    first = simulate(_scenario({"false_per_hour": 3.0}))
    assert first.observations == simulate(_scenario({"false_per_hour": 3.0})).observations
    other = simulate(scenario_from_dict({"schedule": SURVEY, "noise": {"seed": 4},
                                         "detections": {"false_per_hour": 3.0}}))
    assert other.observations != first.observations


def test_unlabelled_bag_round_trip_with_truth_file(tmp_path, capsys):
    rate = 6.0
    scenario_file = tmp_path / "unlabelled.yaml"
    scenario_file.write_text(yaml.safe_dump({"schedule": SURVEY, "noise": {"seed": 2},
                                             "detections": {"labelled": False,
                                                            "false_per_hour": rate}}))
    truth_file = tmp_path / "elsewhere" / "truth.csv"
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", str(scenario_file), "--out", str(out),
                 "--truth", str(truth_file)]) == 0
    assert "unlabelled" in capsys.readouterr().out
    contents = read_bag(out / "bag")
    contents.raise_if_damaged()
    assert contents.observations and all(o.object_id == "" for o in contents.observations)
    with truth_file.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(contents.observations)
    bag_keys = sorted((o.site_id, Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec)
                       .utc_iso(9)) for o in contents.observations)
    assert sorted((r["site_id"], r["utc"]) for r in rows) == bag_keys
    assert {r["object_id"] for r in rows} == {"TDRS-8", CLUTTER}
    sim = simulate(scenario_from_dict(yaml.safe_load(scenario_file.read_text())))
    clutter_tracklets = {r["tracklet_id"] for r in rows if r["object_id"] == CLUTTER}
    low, high = poisson.interval(1.0 - 1e-6, rate * _observing_hours(sim))
    assert low <= len(clutter_tracklets) <= high
    # the per-object CSV (truth) holds exactly the real observations
    with (out / "observations.csv").open(newline="") as handle:
        real = list(csv.DictReader(handle))
    assert len(real) == sum(r["object_id"] == "TDRS-8" for r in rows)
    assert not (out / "detections_truth.csv").exists()  # --truth put it elsewhere
