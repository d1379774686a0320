"""Tracklets in bags (core, no ROS graph): a simulated night written as ``/tracklets`` reads
back as the same observations bit for bit, mixed bags, the recorded QoS and definition, and
bad tracklets refused on writing and reported on reading."""

from __future__ import annotations

from dataclasses import replace

import pytest

from geosync_sim_sensor.core.bag_io import (
    OBSERVATIONS_TOPIC,
    SENSOR_SITES_TOPIC,
    TRACKLET_QOS_DEPTH,
    TRACKLET_TYPE,
    TRACKLETS_TOPIC,
    BagWriter,
    format_bag_info,
    message_definition,
    read_bag,
    write_bag,
)
from geosync_sim_sensor.core.bag_io.definitions import _tracklet_message
from geosync_sim_sensor.core.records import InvalidRecordError
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

#: One night of two objects from AMOS in 30-minute tracks, two-body (fast to simulate).
NIGHT = {"objects": [{"id": "TDRS-8", "forces": "twobody"},
                     {"id": "TDRS-8B", "forces": "twobody", "mean_anomaly_deg": 170.0}],
         "schedule": {"nights": 1, "cadence_s": 300.0, "track_s": 1800.0,
                      "track_gap_s": 1800.0},
         "noise": {"seed": 5}}


@pytest.fixture(scope="module")
def sim():
    result = simulate(scenario_from_dict(NIGHT))
    assert len(result.tracklets) >= 4 and len(result.observations) > len(result.tracklets)
    return result


def _key(obs):
    return (obs.stamp_ns, obs.site_id, obs.object_id)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_night_as_tracklets_reads_back_bit_for_bit(tmp_path, sim, storage):
    bag = write_bag(tmp_path / "bag", (), sim.sites, storage=storage, tracklets=sim.tracklets)
    contents = read_bag(bag)
    assert contents.intact and not contents.issues, contents.issues
    # Records are frozen dataclasses: == compares every id, stamp and float exactly.
    assert contents.tracklets == sorted(sim.tracklets, key=lambda t: t.stamp_ns)
    assert sorted(contents.observations, key=_key) == sorted(sim.observations, key=_key)
    assert contents.sites == sim.sites
    topics = contents.topics
    assert topics[TRACKLETS_TOPIC].count == len(sim.tracklets)
    assert topics[OBSERVATIONS_TOPIC].count == 0
    counts = [m.observations for m in contents.messages if m.topic == TRACKLETS_TOPIC]
    assert counts == [len(t.observations) for t in contents.tracklets]
    assert all(m.observations == 0 for m in contents.messages if m.topic == SENSOR_SITES_TOPIC)
    # messages in time order, each received at its first observation's stamp
    stamps = [m.log_time_ns for m in contents.messages]
    assert stamps == sorted(stamps)
    assert [m.log_time_ns for m in contents.messages if m.topic == TRACKLETS_TOPIC] == [
        t.stamp_ns for t in contents.tracklets]
    (qos,) = topics[TRACKLETS_TOPIC].offered_qos
    assert (qos.reliability, qos.durability, qos.depth) == ("reliable", "volatile",
                                                            TRACKLET_QOS_DEPTH)
    definition, rihs01 = message_definition(TRACKLET_TYPE)
    assert "MSG: geosync_msgs/AngularObservation" in definition
    assert topics[TRACKLETS_TOPIC].type_hash == rihs01
    info = format_bag_info(contents)
    assert f"/tracklets  {TRACKLET_TYPE}  {len(sim.tracklets)} msgs" in info
    assert (f"observations: {len(sim.observations)} ({len(sim.observations)} in "
            f"{len(sim.tracklets)} tracklets)") in info


def test_a_bag_of_singles_and_tracklets_counts_both(tmp_path, sim):
    singles, tracked = sim.tracklets[:2], sim.tracklets[2:]
    alone = [obs for t in singles for obs in t.observations]
    contents = read_bag(write_bag(tmp_path / "bag", alone, sim.sites, tracklets=tracked))
    assert contents.intact
    assert contents.topics[OBSERVATIONS_TOPIC].count == len(alone)
    assert contents.topics[TRACKLETS_TOPIC].count == len(tracked)
    assert sum(m.observations for m in contents.messages) == len(sim.observations)
    assert sorted(contents.observations, key=_key) == sorted(sim.observations, key=_key)
    stamps = [obs.stamp_ns for obs in contents.observations]
    assert stamps == sorted(stamps)


def test_a_bag_of_singles_has_no_tracklet_topic(tmp_path, sim):
    contents = read_bag(write_bag(tmp_path / "bag", sim.observations, sim.sites))
    assert TRACKLETS_TOPIC not in contents.topics and not contents.tracklets
    assert all(m.observations == (m.topic == OBSERVATIONS_TOPIC) for m in contents.messages)


def test_bad_tracklets_are_refused_on_writing(tmp_path, sim):
    good = sim.tracklets[0]
    other_site = replace(good, observations=(
        replace(good.observations[0], site_id="ELSEWHERE"), *good.observations[1:]))
    cases = {"empty tracklet_id": replace(good, tracklet_id=""),
             "no observations": replace(good, observations=()),
             "differ from the tracklet's": other_site,
             "not oldest first": replace(good, observations=good.observations[::-1]),
             "observation 1: elevation": replace(good, observations=(
                 good.observations[0], replace(good.observations[1], elevation=2.0),
                 *good.observations[2:]))}
    for k, (reason, bad) in enumerate(cases.items()):
        with pytest.raises(InvalidRecordError, match=reason):
            write_bag(tmp_path / f"bag{k}", (), sim.sites, tracklets=[good, bad])
        assert not (tmp_path / f"bag{k}").exists()
    with BagWriter(tmp_path / "w") as writer, pytest.raises(InvalidRecordError):
        writer.write_tracklet(cases["not oldest first"])


def test_a_bad_tracklet_in_a_bag_is_reported_and_left_out(tmp_path, sim):
    good, second = sim.tracklets[0], sim.tracklets[1]
    unsorted = replace(second, observations=second.observations[::-1])
    with BagWriter(tmp_path / "bag") as writer:
        for site in sim.sites:
            writer.write_site(site)
        writer.write_tracklet(good)
        # what a foreign writer might store: bypass the writer's own checks
        writer._write(TRACKLETS_TOPIC, TRACKLET_TYPE, _tracklet_message(unsorted),
                      unsorted.observations[0].stamp_ns)
    contents = read_bag(tmp_path / "bag")
    assert not contents.intact
    (issue,) = [i for i in contents.issues if i.kind == "invalid"]
    assert "/tracklets" in issue.detail and "not oldest first" in issue.detail
    assert contents.tracklets == [good]
    assert contents.observations == list(good.observations)
