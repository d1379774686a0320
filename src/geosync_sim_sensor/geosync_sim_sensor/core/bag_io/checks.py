"""Checks of a scanned bag, and decoding of its geosync messages.

The message counts are checked against the metadata, the payloads against the recorded
CRC-32, the storage order for late and repeated messages, and the recorded type hashes
against the installed definitions; every geosync message is decoded and range-checked
(:mod:`..records`; a tracklet as a whole, :func:`.definitions.tracklet_problems`), and one
that fails is reported and left out.

A geosync topic recorded with another definition (its embedded text differs from the
installed one, e.g. ``AngularObservation`` before ``angle_type``) is decoded with the bag's own
definition, and its messages are re-serialized with the installed one (issue ``converted``:
reported, no data lost), so a replay of an old bag is read correctly by today's subscribers.
"""

from __future__ import annotations

import zlib
from dataclasses import replace
from pathlib import Path
from typing import Any

from rosbags.serde import SerdeError

from geosync_sim_sensor.core.bag_io.contents import BagContents, BagMessage, _Raw
from geosync_sim_sensor.core.bag_io.definitions import (
    GEOSYNC_TYPES,
    LOG_TIME_IS_STAMP,
    LOG_TIME_KEY,
    OBSERVATION_TYPE,
    PAYLOAD_CRC_KEY,
    SITE_TYPE,
    TRACKLET_TYPE,
    BagIssue,
    _iso,
    _observation_message,
    _observation_record,
    _site_message,
    _site_record,
    _tracklet_message,
    _tracklet_record,
    geosync_typestore,
    message_definition,
    recorded_typestore,
    tracklet_problems,
)
from geosync_sim_sensor.core.records import (
    ObservationRecord,
    SiteRecord,
    TrackletRecord,
    observation_problems,
    site_problems,
)

#: Per geosync type: decoded message -> record, its problems, record -> message.
_CODECS: dict[str, tuple[Any, Any, Any]] = {
    OBSERVATION_TYPE: (_observation_record, observation_problems, _observation_message),
    SITE_TYPE: (_site_record, site_problems, lambda site: _site_message(site, site.stamp_ns)),
    TRACKLET_TYPE: (_tracklet_record, tracklet_problems, _tracklet_message),
}


def _check_counts(contents: BagContents, raw: _Raw, where: Path) -> None:
    for message in raw.messages:
        raw.topics[message.topic].count += 1
    for summary in raw.topics.values():
        if summary.expected is not None and summary.expected != summary.count:
            contents.issues.append(BagIssue(
                "count_mismatch", where, f"{summary.name}: the metadata lists "
                f"{summary.expected} messages, {summary.count} were recovered"))
    if (contents.expected_count is not None and contents.expected_count != len(raw.messages)
            and not any(s.expected is not None for s in raw.topics.values())):
        contents.issues.append(BagIssue(
            "count_mismatch", where, f"the metadata lists {contents.expected_count} messages, "
            f"{len(raw.messages)} were recovered"))


def _check_checksum(contents: BagContents, raw: _Raw) -> None:
    expected = contents.custom_data.get(PAYLOAD_CRC_KEY)
    lost = {"truncated", "corrupt", "count_mismatch", "missing_file"}
    if expected is None or any(issue.kind in lost for issue in contents.issues):
        return  # nothing to check against, or messages are known to be lost already
    crc = 0
    for message in sorted(raw.messages, key=lambda m: m.position):
        crc = zlib.crc32(message.data, crc)
    if f"{crc:08x}" != expected.lower():
        contents.issues.append(BagIssue(
            "checksum", contents.files[0], f"payload CRC-32 {crc:08x} differs from the "
            f"recorded {expected}: at least one message was altered after writing"))


def _check_order(messages: list[BagMessage], file: Path, issues: list[BagIssue]) -> None:
    latest: dict[str, int] = {}
    seen: set[tuple[str, int, bytes]] = set()
    late: dict[str, list[int]] = {}
    duplicates: dict[str, int] = {}
    for message in sorted(messages, key=lambda m: m.position):
        if message.log_time_ns < latest.get(message.topic, -1):
            late.setdefault(message.topic, []).append(message.log_time_ns)
        latest[message.topic] = max(latest.get(message.topic, -1), message.log_time_ns)
        key = (message.topic, message.log_time_ns, message.data)
        if key in seen:
            duplicates[message.topic] = duplicates.get(message.topic, 0) + 1
        seen.add(key)
    for topic, times in late.items():
        issues.append(BagIssue("out_of_order", file, f"{topic}: {len(times)} messages stored "
                               f"after a later one (first at {_iso(times[0])}); returned in "
                               "time order"))
    for topic, count in duplicates.items():
        issues.append(BagIssue("duplicate", file, f"{topic}: {count} messages repeated "
                               "byte for byte (kept)"))


def _recorded_stores(contents: BagContents, file: Path) -> dict[str, Any]:
    """Typestores of the geosync topics recorded with another definition (by topic name)."""
    stores: dict[str, Any] = {}
    for summary in contents.topics.values():
        if summary.msgtype not in GEOSYNC_TYPES:
            continue
        installed, installed_hash = message_definition(summary.msgtype)
        other_hash = summary.type_hash and summary.type_hash != installed_hash
        if summary.definition and summary.definition.strip() != installed.strip():
            try:
                store = recorded_typestore(summary.msgtype, summary.definition)
            except ValueError as error:
                contents.issues.append(BagIssue("type_mismatch", file, f"{summary.name}: "
                                                f"{error}; decoded with the installed one"))
                continue
            if store.hash_rihs01(summary.msgtype) == installed_hash:
                continue  # the same type, written down differently (comments, spacing)
            stores[summary.name] = store
            contents.issues.append(BagIssue(
                "converted", file, f"{summary.name}: recorded with another {summary.msgtype} "
                f"definition ({store.hash_rihs01(summary.msgtype)}, installed "
                f"{installed_hash}); decoded with the bag's own definition, missing fields "
                "take their defaults (angle_type AZEL), re-serialized with the installed one"))
        elif other_hash:
            contents.issues.append(BagIssue(
                "type_mismatch", file, f"{summary.name}: recorded with a {summary.msgtype} "
                f"definition ({summary.type_hash}) other than the installed one "
                f"({installed_hash}) but the installed definition's text (or none) embedded; "
                "decoded with the installed one"))
    return stores


def _decode(contents: BagContents, file: Path) -> None:
    store = geosync_typestore()
    recorded = _recorded_stores(contents, file)
    stamp_is_log_time = contents.custom_data.get(LOG_TIME_KEY) == LOG_TIME_IS_STAMP
    kept: list[BagMessage] = []
    observation_keys: dict[tuple[str, str, int], int] = {}
    for message in contents.messages:
        if message.msgtype not in GEOSYNC_TYPES:
            kept.append(message)
            continue
        where = f"{message.topic} message received at {_iso(message.log_time_ns)}"
        try:
            decoded: Any = recorded.get(message.topic, store).deserialize_cdr(
                message.data, message.msgtype)
        except (SerdeError, ValueError, IndexError) as error:
            contents.issues.append(BagIssue("undecodable", file, f"{where}: {error}"))
            continue
        to_record, check, to_message = _CODECS[message.msgtype]
        record: ObservationRecord | SiteRecord | TrackletRecord = to_record(decoded)
        problems = check(record)
        if stamp_is_log_time and record.stamp_ns != message.log_time_ns:
            problems.append(f"header.stamp {record.stamp_ns} ns differs from the receive "
                            "time, which this bag records as equal")
        if problems:
            contents.issues.append(BagIssue("invalid", file, f"{where}: {'; '.join(problems)}"))
            continue
        if message.topic in recorded:
            message = replace(message, data=bytes(store.serialize_cdr(to_message(record),
                                                                      message.msgtype)))
        if isinstance(record, SiteRecord):
            contents.sites.append(record)
            kept.append(message)
            continue
        if isinstance(record, TrackletRecord):
            contents.tracklets.append(record)
            carried: tuple[ObservationRecord, ...] = record.observations
        else:
            carried = (record,)
        kept.append(replace(message, observations=len(carried)))
        for obs in carried:
            if obs.object_id:  # unidentified ones at one stamp are different objects
                key = (obs.object_id, obs.site_id, obs.stamp_ns)
                observation_keys[key] = observation_keys.get(key, 0) + 1
        contents.observations.extend(carried)
    contents.observations.sort(key=lambda obs: obs.stamp_ns)  # stable: as stored at a stamp
    contents.messages = kept
    repeated = {key: n for key, n in observation_keys.items() if n > 1}
    if repeated:
        (object_id, site_id, stamp), _ = next(iter(repeated.items()))
        contents.issues.append(BagIssue(
            "duplicate", file, f"{sum(repeated.values()) - len(repeated)} observations repeat "
            f"an (object, site, stamp) already seen, e.g. {object_id} from {site_id} at "
            f"{_iso(stamp)} (kept)"))
    for summary in contents.topics.values():
        if summary.msgtype in GEOSYNC_TYPES:
            summary.count = sum(1 for m in kept if m.topic == summary.name)
