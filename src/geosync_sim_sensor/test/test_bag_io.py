"""Bag writing and reading (core, no ROS graph): round trips through two independent readers,
the recorded metadata, and the handling of each kind of damage."""

from __future__ import annotations

import json
import math
import random
import shutil
import sqlite3
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from geosync_sim_sensor.core.bag_io import (
    OBSERVATION_TYPE,
    OBSERVATIONS_TOPIC,
    SENSOR_SITES_TOPIC,
    SITE_TYPE,
    BagDamagedError,
    BagError,
    BagWriter,
    find_msg_dir,
    format_bag_info,
    message_definition,
    read_bag,
    write_bag,
)
from geosync_sim_sensor.core.records import InvalidRecordError, ObservationRecord, SiteRecord

ARCSEC = math.radians(1.0 / 3600.0)
T0 = 1_120_262_400  # 2005-07-02T00:00:00Z, the epoch of the paper's TDRS 8 case


def make_observations(count: int, step_s: float = 60.0, seed: int = 3) -> list[ObservationRecord]:
    """Observations with every field distinct and full-precision floats."""
    rng = random.Random(seed)
    result = []
    for i in range(count):
        stamp_ns = T0 * 10**9 + round(i * step_s * 1e9) + rng.randrange(10**9)
        result.append(ObservationRecord(
            stamp_sec=stamp_ns // 10**9, stamp_nanosec=stamp_ns % 10**9,
            object_id="TDRS-8" if i % 3 else "GOES-12", site_id="AMOS" if i % 2 else "MSSS",
            azimuth=rng.uniform(0.0, 2.0 * math.pi), elevation=rng.uniform(0.1, 1.5),
            sigma_azimuth=2.0 * ARCSEC * rng.uniform(0.5, 1.5),
            sigma_elevation=2.0 * ARCSEC * rng.uniform(0.5, 1.5)))
    return sorted(result, key=lambda o: o.stamp_ns)


SITES = [
    SiteRecord("AMOS", math.radians(20.7083), math.radians(-156.2567), 3058.0, math.radians(10.0)),
    SiteRecord("MSSS", math.radians(20.70), math.radians(-156.25), 3050.5, math.radians(15.0),
               stamp_sec=T0 - 10, stamp_nanosec=5),
]


@pytest.fixture(params=["mcap", "sqlite3"])
def storage(request):
    return request.param


@pytest.fixture
def night(tmp_path, storage):
    observations = make_observations(300)
    path = write_bag(tmp_path / f"night_{storage}", observations, SITES, storage=storage)
    return path, observations


def storage_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))


def expected_sites(observations):
    first = observations[0]
    return [SiteRecord(s.site_id, s.latitude, s.longitude, s.height, s.elevation_mask,
                       s.stamp_sec if s.stamp_sec is not None else first.stamp_sec,
                       s.stamp_nanosec if s.stamp_sec is not None else first.stamp_nanosec)
            for s in SITES]


def record_from_msg(msg) -> ObservationRecord:
    return ObservationRecord(msg.header.stamp.sec, msg.header.stamp.nanosec, msg.object_id,
                             msg.site_id, msg.azimuth, msg.elevation, msg.sigma_azimuth,
                             msg.sigma_elevation, msg.header.frame_id,
                             ("AZEL", "RADEC")[msg.angle_type], msg.reduction,
                             msg.right_ascension, msg.declination, msg.sigma_right_ascension,
                             msg.sigma_declination)  # fmt: skip


def mixed_observations(count: int) -> list[ObservationRecord]:
    """``make_observations`` with every third one a RADEC observation (both frames, every
    reduction, full-precision RA/Dec)."""
    rng = random.Random(7)
    frames, reductions = ("gcrf", "eme2000"), ("", "geometric", "astrometric", "apparent")
    result = []
    for k, obs in enumerate(make_observations(count)):
        if k % 3 == 0:
            obs = ObservationRecord(
                obs.stamp_sec, obs.stamp_nanosec, obs.object_id, obs.site_id, 0.0, 0.0, 0.0,
                0.0, frames[k % 2], "RADEC", reductions[k % 4], rng.uniform(0.0, 2 * math.pi),
                rng.uniform(-1.5, 1.5), ARCSEC * rng.uniform(0.5, 1.5),
                ARCSEC * rng.uniform(0.5, 1.5))  # fmt: skip
        result.append(obs)
    return result


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_radec_and_azel_observations_round_trip_exactly(tmp_path, storage):
    observations = mixed_observations(60)
    assert {o.angle_type for o in observations} == {"AZEL", "RADEC"}
    path = write_bag(tmp_path / "mixed", observations, SITES, storage=storage)
    contents = read_bag(path)
    assert contents.intact and contents.issues == []  # the installed definition: no conversion
    assert contents.observations == observations
    store = get_typestore(Stores.ROS2_JAZZY)  # decode from the embedded definitions alone
    with AnyReader([path], default_typestore=store) as reader:
        decoded = [record_from_msg(reader.deserialize(raw, c.msgtype))
                   for c, _, raw in reader.messages() if c.topic == OBSERVATIONS_TOPIC]
    assert decoded == observations


def site_from_msg(msg) -> SiteRecord:
    return SiteRecord(msg.site_id, msg.latitude, msg.longitude, msg.height, msg.elevation_mask,
                      msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id)


# ---- round trips --------------------------------------------------------------------------


def test_round_trip_with_geosync_reader(night):
    path, observations = night
    contents = read_bag(path)
    assert contents.issues == []
    assert contents.intact
    assert contents.observations == observations  # every field, exactly
    assert sorted(contents.sites, key=lambda s: s.site_id) == sorted(
        expected_sites(observations), key=lambda s: s.site_id)
    assert contents.topics[OBSERVATIONS_TOPIC].count == 300
    assert contents.expected_count == 302
    assert [m.log_time_ns for m in contents.messages] == sorted(
        m.log_time_ns for m in contents.messages)


def test_round_trip_with_rosbags_anyreader_from_embedded_definitions(night):
    """AnyReader builds its types from the bag's embedded definitions (the default Jazzy
    store does not know geosync_msgs), as a reader without geosync installed would."""
    path, observations = night
    store = get_typestore(Stores.ROS2_JAZZY)
    assert OBSERVATION_TYPE not in store.types
    decoded, sites = [], []
    with AnyReader([path], default_typestore=store) as reader:
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            assert timestamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            if connection.topic == OBSERVATIONS_TOPIC:
                decoded.append(record_from_msg(msg))
            else:
                sites.append(site_from_msg(msg))
    assert decoded == observations
    assert sorted(sites, key=lambda s: s.site_id) == expected_sites(observations)


def test_round_trip_with_mcap_ros2_reader(tmp_path):
    observations = make_observations(300)
    path = write_bag(tmp_path / "night", observations, SITES)
    decoded, sites = [], []
    with storage_file(path).open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == 302
        for schema, channel, message, msg in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg"
            assert message.log_time == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            if channel.topic == OBSERVATIONS_TOPIC:
                decoded.append(record_from_msg(msg))
            else:
                sites.append(site_from_msg(msg))
    assert decoded == observations
    assert sorted(sites, key=lambda s: s.site_id) == expected_sites(observations)


def test_metadata_is_rosbag2_jazzy_with_qos_hashes_and_definitions(night, storage):
    path, _ = night
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == storage
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    for name, msgtype, durability in ((OBSERVATIONS_TOPIC, OBSERVATION_TYPE, "volatile"),
                                      (SENSOR_SITES_TOPIC, SITE_TYPE, "transient_local")):
        meta = topics[name]["topic_metadata"]
        assert meta["type"] == msgtype
        qos = meta["offered_qos_profiles"][0]
        assert (qos["reliability"], qos["durability"]) == ("reliable", durability)
        # The hash rosidl generated for the installed package (its .json type description).
        description = json.loads((find_msg_dir() / f"{msgtype.split('/')[-1]}.json").read_text())
        rosidl_hash = description["type_hashes"][0]["hash_string"]
        assert meta["type_description_hash"] == rosidl_hash
    definitions = embedded_definitions(storage_file(path))
    assert "float64 sigma_elevation" in definitions[OBSERVATION_TYPE]
    assert "MSG: std_msgs/Header" in definitions[OBSERVATION_TYPE]
    assert "MSG: builtin_interfaces/Time" in definitions[SITE_TYPE]


def embedded_definitions(file: Path) -> dict[str, str]:
    if file.suffix == ".db3":
        with sqlite3.connect(file) as connection:
            return dict(connection.execute(
                "SELECT topic_type, encoded_message_definition FROM message_definitions"))
    with file.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    return {s.name: s.data.decode() for s in summary.schemas.values()}


def test_qos_depths_agree_with_ros_common():
    from geosync_propagator import ros_common
    from geosync_sim_sensor.core import bag_io

    assert bag_io.OBSERVATION_QOS_DEPTH == ros_common.OBSERVATION_QOS.depth
    assert bag_io.SITES_QOS_DEPTH == ros_common.LATCHED_QOS.depth
    assert bag_io.TRACKLET_QOS_DEPTH == ros_common.TRACKLET_QOS.depth


# ---- writer input checks ------------------------------------------------------------------


def test_writer_rejects_bad_records_and_existing_paths(tmp_path):
    good = make_observations(3)
    bad = ObservationRecord(T0, 0, "TDRS-8", "AMOS", float("nan"), 0.5, ARCSEC, ARCSEC)
    with pytest.raises(InvalidRecordError, match="azimuth is not finite") as error:
        write_bag(tmp_path / "a", [*good, bad], SITES)
    assert error.value.record == bad
    assert not (tmp_path / "a").exists()
    with pytest.raises(BagError, match="not given"):
        write_bag(tmp_path / "b", good, SITES[:1])
    write_bag(tmp_path / "c", good, SITES)
    with pytest.raises(BagError, match="exists already"):
        write_bag(tmp_path / "c", good, SITES)
    with pytest.raises(BagError, match="unknown bag storage"):
        write_bag(tmp_path / "d", good, SITES, storage="rosbag1")
    wrap = ObservationRecord(T0, 0, "TDRS-8", "AMOS", 2.0 * math.pi, 0.5, ARCSEC, ARCSEC)
    with pytest.raises(InvalidRecordError, match="outside"):
        write_bag(tmp_path / "e", [wrap], SITES)


# ---- damage -------------------------------------------------------------------------------


def copy_bag(src: Path, dst: Path) -> tuple[Path, Path]:
    shutil.copytree(src, dst)
    return dst, dst / storage_file(src).name


def is_subsequence(part, whole) -> bool:
    remaining = iter(whole)
    return all(any(item == other for other in remaining) for item in part)


def mcap_records_before(data: bytes, cut: int) -> int:
    """Message records of an intact MCAP file ending at or before byte ``cut``, located with
    the mcap library's chunk and message indexes."""
    import io

    reader = make_reader(io.BytesIO(data))
    count = 0
    for chunk_index in reader.get_summary().chunk_indexes:
        assert chunk_index.compression == ""
        records_start = chunk_index.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4 + 8
        for index_offset in chunk_index.message_index_offsets.values():
            size = int.from_bytes(data[index_offset + 1 + 8 + 2:index_offset + 15], "little")
            entries = data[index_offset + 15:index_offset + 15 + size]
            for k in range(0, size, 16):
                start = records_start + int.from_bytes(entries[k + 8:k + 16], "little")
                length = int.from_bytes(data[start + 1:start + 9], "little")
                count += start + 9 + length <= cut
    return count


def readable_sqlite_rows(file: Path) -> int:
    """Rows SQLite returns when asked for each message id on its own."""
    connection = sqlite3.connect(f"{file.as_uri()}?mode=ro", uri=True)
    connection.execute("PRAGMA writable_schema = ON")
    count = 0
    for row_id in range(1, 303):
        try:
            count += connection.execute("SELECT 1 FROM messages WHERE id = ?",
                                        (row_id,)).fetchone() is not None
        except sqlite3.DatabaseError:
            pass
    connection.close()
    return count


def issue_kinds(contents) -> set[str]:
    return {issue.kind for issue in contents.issues}


@pytest.mark.parametrize("fraction", [0.03, 0.5, 0.9, 0.999])
def test_truncated_bag_yields_every_intact_message(night, tmp_path, storage, fraction):
    path, observations = night
    bag, file = copy_bag(path, tmp_path / "cut")
    data = file.read_bytes()
    file.write_bytes(data[:int(len(data) * fraction)])
    contents = read_bag(bag)
    assert not contents.intact
    assert contents.issues
    assert all(str(file) in str(i) or i.file.parent == bag for i in contents.issues)
    assert "truncated" in issue_kinds(contents) or "corrupt" in issue_kinds(contents)
    recovered = contents.observations
    assert is_subsequence(recovered, observations)  # intact field by field, none invented
    if storage == "mcap":
        assert recovered == observations[:len(recovered)]  # read record by record to the cut
    cut = int(len(data) * fraction)
    if storage == "mcap":  # every message record that ends before the cut is recovered
        assert len(contents.messages) == mcap_records_before(data, cut)
    else:  # rows SQLite can still return, less those on the cut page that decode as zeros
        lost = sum(1 for i in contents.issues if i.kind in ("undecodable", "invalid"))
        assert len(contents.messages) + lost == readable_sqlite_rows(file)
    with pytest.raises(BagDamagedError) as error:
        contents.raise_if_damaged()
    assert error.value.recovered == len(contents.messages)
    assert str(bag) in str(error.value)


def test_garbage_in_a_message_payload_is_detected(night, tmp_path, storage):
    """Altered float fields decode fine; the payload CRC of the bag still catches them."""
    path, observations = night
    bag, file = copy_bag(path, tmp_path / "garbage")
    data = bytearray(file.read_bytes())
    hits = [i for i in range(len(data)) if data[i:i + 7] == b"GOES-12"]
    target = hits[len(hits) // 2] + 24  # inside the angles of one observation
    data[target:target + 12] = bytes(random.Random(7).randrange(256) for _ in range(12))
    file.write_bytes(bytes(data))
    contents = read_bag(bag)
    assert not contents.intact
    assert issue_kinds(contents) & {"checksum", "undecodable", "invalid"}
    assert len(set(contents.observations) - set(observations)) <= 1
    assert len(set(observations) - set(contents.observations)) <= 1


@pytest.mark.parametrize("seed", range(6))
def test_garbage_anywhere_is_reported_or_harmless(night, tmp_path, seed):
    """64 random bytes at a random place: either the damage is reported (and at most a few
    messages are lost), or every observation reads back exactly."""
    path, observations = night
    bag, file = copy_bag(path, tmp_path / "garbage")
    data = bytearray(file.read_bytes())
    rng = random.Random(seed)
    start = rng.randrange(len(data) - 64)
    data[start:start + 64] = bytes(rng.randrange(256) for _ in range(64))
    file.write_bytes(bytes(data))
    contents = read_bag(bag)
    if contents.intact:
        assert contents.observations == observations
    else:
        assert all(str(issue.file).startswith(str(bag)) for issue in contents.issues)
        assert is_subsequence([o for o in contents.observations if o in set(observations)],
                              observations)


def test_mcap_garbage_in_a_record_header_recovers_past_it_through_the_message_index(
        tmp_path):
    observations = make_observations(300)
    path = write_bag(tmp_path / "night", observations, SITES)
    file = storage_file(path)
    data = bytearray(file.read_bytes())
    # Overwrite the opcode and length of the 100th message record with garbage.
    offsets = [i for i in range(len(data) - 9) if data[i] == 0x05
               and int.from_bytes(data[i + 1:i + 9], "little") < 400
               and data[i + 9] in (1, 2)]  # channel id
    target = offsets[100]
    data[target:target + 9] = b"\xee" * 9
    file.write_bytes(bytes(data))
    contents = read_bag(path)
    assert "corrupt" in issue_kinds(contents)
    assert any("recovered past the damage" in i.detail for i in contents.issues)
    assert len(contents.observations) == 299
    assert set(contents.observations) <= set(observations)


def test_missing_metadata_still_reads_everything(night, tmp_path):
    path, observations = night
    bag, _ = copy_bag(path, tmp_path / "nometa")
    (bag / "metadata.yaml").unlink()
    contents = read_bag(bag)
    assert [i.kind for i in contents.issues] == ["metadata"]
    assert "metadata.yaml is missing" in str(contents.issues[0])
    assert str(bag / "metadata.yaml") in str(contents.issues[0])
    assert contents.observations == observations


def test_unparsable_metadata_is_reported(night, tmp_path):
    path, observations = night
    bag, _ = copy_bag(path, tmp_path / "badmeta")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    contents = read_bag(bag)
    assert "metadata" in issue_kinds(contents)
    assert contents.observations == observations


def test_no_storage_file_is_an_error(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="holds no storage file"):
        read_bag(tmp_path / "empty")
    with pytest.raises(BagError, match="does not exist"):
        read_bag(tmp_path / "nothing")


def test_not_a_storage_file(tmp_path):
    bag = tmp_path / "junk"
    bag.mkdir()
    (bag / "junk.mcap").write_bytes(b"hello world, not an mcap file at all")
    contents = read_bag(bag)
    assert "corrupt" in issue_kinds(contents)
    assert "no MCAP magic" in format_bag_info(contents)
    (bag / "junk.mcap").unlink()
    (bag / "junk.db3").write_bytes(b"hello world, not an sqlite file at all")
    assert "not an SQLite 3 database" in str(read_bag(bag).issues)


# ---- order and duplicates -----------------------------------------------------------------


def test_out_of_order_and_duplicates_are_reported_not_fixed(tmp_path, storage):
    observations = make_observations(20)
    stored = [*observations[:10], observations[15], *observations[10:15],
              *observations[16:], observations[3]]
    path = tmp_path / "disorder"
    with BagWriter(path, storage) as writer:
        writer.write_site(SITES[0], observations[0].stamp_ns)
        writer.write_site(SITES[1])
        for obs in stored:
            writer.write_observation(obs)
    contents = read_bag(path)
    kinds = [i.kind for i in contents.issues]
    assert "out_of_order" in kinds and "duplicate" in kinds
    assert contents.intact  # ordering and duplicates are reported, not damage
    assert contents.observations == sorted(stored, key=lambda o: o.stamp_ns)  # both copies kept
    assert len(contents.observations) == 21


# ---- MCAP written by another library: zstd chunks with CRCs ---------------------------------


def write_with_mcap_library(path: Path, observations) -> Path:
    """A bag directory holding only an MCAP written by the ``mcap`` library (zstd chunks,
    CRCs on, small chunks), as rosbag2's own MCAP plugin writes them; no metadata.yaml."""
    from mcap_ros2.writer import Writer

    path.mkdir()
    file = path / "other.mcap"
    with file.open("wb") as stream:
        writer = Writer(stream, chunk_size=2048)
        schema = writer.register_msgdef(OBSERVATION_TYPE, message_definition(OBSERVATION_TYPE)[0])
        for obs in observations:
            writer.write_message(OBSERVATIONS_TOPIC, schema, {
                "header": {"stamp": {"sec": obs.stamp_sec, "nanosec": obs.stamp_nanosec},
                           "frame_id": obs.frame_id},
                "object_id": obs.object_id, "site_id": obs.site_id, "azimuth": obs.azimuth,
                "elevation": obs.elevation, "sigma_azimuth": obs.sigma_azimuth,
                "sigma_elevation": obs.sigma_elevation}, log_time=obs.stamp_ns)
        writer.finish()
    return file


@pytest.mark.parametrize(("back", "reason"), [(20, "cannot decompress"),
                                             (200, "fails its CRC")])
def test_mcap_library_file_reads_and_a_damaged_chunk_is_dropped(tmp_path, back, reason):
    observations = make_observations(200)
    file = write_with_mcap_library(tmp_path / "other", observations)
    contents = read_bag(file.parent)
    assert [i.kind for i in contents.issues] == ["metadata"]  # no metadata.yaml, else fine
    assert contents.observations == observations
    with file.open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) > 5 and all(c.compression == "zstd" for c in chunks)
    data = bytearray(file.read_bytes())
    middle = chunks[len(chunks) // 2]
    data[middle.chunk_start_offset + middle.chunk_length - back] ^= 0xFF  # in its zstd data
    file.write_bytes(bytes(data))
    damaged = read_bag(file.parent)
    assert "corrupt" in issue_kinds(damaged)
    corrupt = [i for i in damaged.issues if i.kind == "corrupt"]
    assert str(file) in str(corrupt[0]) and reason in corrupt[0].detail
    in_chunk = [o for o in observations
                if middle.message_start_time <= o.stamp_ns <= middle.message_end_time]
    assert damaged.observations == [o for o in observations if o not in in_chunk]


def test_a_different_message_definition_is_reported(night, tmp_path):
    path, _ = night
    bag, _ = copy_bag(path, tmp_path / "otherdef")
    text = (bag / "metadata.yaml").read_text()
    recorded = message_definition(OBSERVATION_TYPE)[1]
    assert recorded in text
    (bag / "metadata.yaml").write_text(text.replace(recorded, "RIHS01_" + "0" * 64))
    contents = read_bag(bag)
    assert [i.kind for i in contents.issues] == ["type_mismatch"]
    assert "/observations" in contents.issues[0].detail
