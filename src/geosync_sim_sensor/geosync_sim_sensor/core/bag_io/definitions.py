"""Topics, types, offered QoS, errors and message definitions of geosync bags.

A geosync bag holds ``/sensor_sites`` (``geosync_msgs/msg/SensorSite``), ``/observations``
(``geosync_msgs/msg/AngularObservation``) and, if a sensor issued tracks in one message,
``/tracklets`` (``geosync_msgs/msg/Tracklet``, its AngularObservations nested). The message
definitions are embedded (the ``.msg`` text of the geosync type followed by its dependencies,
rosbag2's ``ros2msg`` encoding) together with their RIHS01 type hashes, and the offered QoS
profiles are recorded (reliable; transient local for the sites; tracklets 100 deep as
``ros_common.TRACKLET_QOS``), so ``ros2 bag info`` / ``ros2 bag play`` of a full ROS 2 install
read the bag and a replay republishes the sites latched. Records (:mod:`..records`) are
converted to and from the messages of the typestore built from the installed ``.msg`` files.

A bag recorded with another definition of a geosync type (e.g. ``AngularObservation`` before
``angle_type`` existed) is decoded with the definition embedded in the bag
(:func:`recorded_typestore`); fields that definition lacks take the message defaults
(``angle_type`` 0 = AZEL, ``reduction`` "" = the type's default, RA/Dec 0), which is exactly
what such a bag meant.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cache, lru_cache
from pathlib import Path
from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND
from geosync_sim_sensor.core.records import (
    ANGLE_TYPE_CODES,
    ObservationRecord,
    SiteRecord,
    TrackletRecord,
    angle_type_name,
    observation_problems,
)

OBSERVATIONS_TOPIC = "/observations"
SENSOR_SITES_TOPIC = "/sensor_sites"
TRACKLETS_TOPIC = "/tracklets"
OBSERVATION_TYPE = "geosync_msgs/msg/AngularObservation"
SITE_TYPE = "geosync_msgs/msg/SensorSite"
TRACKLET_TYPE = "geosync_msgs/msg/Tracklet"
#: The geosync types a bag's messages are decoded and checked as.
GEOSYNC_TYPES = (OBSERVATION_TYPE, SITE_TYPE, TRACKLET_TYPE)
STORAGES = ("mcap", "sqlite3")
ROSBAG2_VERSION = 9  # metadata.yaml version written by rosbag2 in ROS 2 Jazzy
METADATA_FILE = "metadata.yaml"
_STORAGE_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
_STORAGE_SUFFIXES = {".mcap": "mcap", ".db3": "sqlite3"}

#: ``custom_data`` keys of geosync bags.
LOG_TIME_KEY = "geosync.log_time"
LOG_TIME_IS_STAMP = "header.stamp"
PAYLOAD_CRC_KEY = "geosync.payload_crc32"
WRITER_KEY = "geosync.writer"

# Offered QoS, equal to geosync_propagator.ros_common's OBSERVATION_QOS, TRACKLET_QOS and
# LATCHED_QOS (the
# core cannot import rclpy; test_bag_io checks they agree). Durations "infinite" are written
# as rosbag2 Jazzy writes them.
_INFINITE = QosTime(9223372036, 854775807)
OBSERVATION_QOS_DEPTH = 1000
SITES_QOS_DEPTH = 8192  # ros_common.LATCHED_DEPTH
TRACKLET_QOS_DEPTH = 100


def _offered_qos(depth: int, durability: QosDurability) -> Qos:
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, durability, _INFINITE,
               _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


_TOPICS = {
    OBSERVATIONS_TOPIC: (OBSERVATION_TYPE,
                         _offered_qos(OBSERVATION_QOS_DEPTH, QosDurability.VOLATILE)),
    SENSOR_SITES_TOPIC: (SITE_TYPE, _offered_qos(SITES_QOS_DEPTH, QosDurability.TRANSIENT_LOCAL)),
    TRACKLETS_TOPIC: (TRACKLET_TYPE, _offered_qos(TRACKLET_QOS_DEPTH, QosDurability.VOLATILE)),
}


class BagError(ValueError):
    """A bag cannot be written or read; ``path`` names the bag (directory or file)."""

    def __init__(self, message: str, path: Path) -> None:
        super().__init__(message)
        self.path = path


class BagDamagedError(BagError):
    """A bag is damaged; ``issues`` say how and ``recovered`` messages were still read."""

    def __init__(self, path: Path, issues: Sequence[BagIssue], recovered: int) -> None:
        lines = "\n  ".join(str(issue) for issue in issues)
        super().__init__(f"bag {path} is damaged ({recovered} intact messages recovered):"
                         f"\n  {lines}", path)
        self.issues = list(issues)
        self.recovered = recovered


@dataclass(frozen=True)
class BagIssue:
    """One problem found in a bag.

    ``kind`` is one of ``metadata``, ``missing_file``, ``truncated``, ``corrupt``,
    ``undecodable``, ``invalid``, ``count_mismatch``, ``checksum``, ``type_mismatch`` (damage), or
    ``out_of_order``, ``duplicate`` (reported, the data is kept as stored), ``converted``
    (recorded with another definition of the type, decoded with the bag's own and
    re-serialized with the installed one; nothing lost).
    """

    kind: str
    file: Path
    detail: str

    DATA_QUALITY = frozenset({"out_of_order", "duplicate", "converted"})

    @property
    def damage(self) -> bool:
        """True if the issue means lost or unreliable data (not only ordering)."""
        return self.kind not in self.DATA_QUALITY

    def __str__(self) -> str:
        return f"{self.file}: {self.kind}: {self.detail}"


def find_msg_dir(package: str = "geosync_msgs") -> Path:
    """Return the directory of ``package``'s installed ``.msg`` files.

    Looked up like ament_index: ``share/<package>/msg`` under every ``AMENT_PREFIX_PATH`` entry,
    then under this interpreter's prefix (the geosync venv), then the source tree.

    Raises
    ------
    FileNotFoundError
        If no directory holds the package's ``.msg`` files.

    """
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [Path(sys.prefix), Path(sys.base_prefix)]
    candidates = [prefix / "share" / package / "msg" for prefix in prefixes]
    candidates.append(Path(__file__).resolve().parents[4] / package / "msg")
    for candidate in candidates:
        if any(candidate.glob("*.msg")):
            return candidate
    searched = ", ".join(str(c) for c in candidates)
    raise FileNotFoundError(f"no .msg files of {package} found (searched {searched})")


@lru_cache(maxsize=1)
def geosync_typestore() -> Typestore:
    """Return the ROS 2 Jazzy typestore with every geosync message registered from its .msg."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(find_msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text("utf-8"), f"geosync_msgs/msg/{path.stem}"))
    store.register(types)
    return store


@cache
def message_definition(msgtype: str) -> tuple[str, str]:
    """Return ``(definition, rihs01)`` of ``msgtype`` as rosbag2 embeds them.

    The definition is the type's own ``.msg`` text (comments included, as rosbag2 records it)
    followed by one ``MSG: <type>`` section per dependency.
    """
    store = geosync_typestore()
    generated, _ = store.generate_msgdef(msgtype, ros_version=2)
    separator = "=" * 80 + "\n"
    dependencies = generated[generated.index(separator):] if separator in generated else ""
    own = (find_msg_dir() / f"{msgtype.rsplit('/', 1)[-1]}.msg").read_text("utf-8")
    return own.rstrip("\n") + "\n" + dependencies, store.hash_rihs01(msgtype)


@lru_cache(maxsize=16)
def recorded_typestore(msgtype: str, definition: str) -> Typestore:
    """Return a ROS 2 Jazzy typestore with ``msgtype`` as a bag's embedded ``definition``.

    ``definition`` is rosbag2's ``ros2msg`` text (the type's ``.msg``, then ``MSG: <type>``
    sections of its dependencies).

    Raises
    ------
    ValueError
        The definition cannot be parsed (rosbags' parser errors are re-raised as this).

    """
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        store.register(get_types_from_msg(definition, msgtype))
    except Exception as error:  # noqa: BLE001 - rosbags raises several parser error types
        raise ValueError(f"unparsable embedded definition of {msgtype}: {error}") from None
    return store


def _observation_message(obs: ObservationRecord) -> object:
    store = geosync_typestore()
    header = _header(store, obs.stamp_sec, obs.stamp_nanosec, obs.frame_id)
    return store.types[OBSERVATION_TYPE](
        header=header, object_id=obs.object_id, site_id=obs.site_id,
        angle_type=ANGLE_TYPE_CODES[obs.angle_type], reduction=obs.reduction,
        azimuth=obs.azimuth, elevation=obs.elevation, sigma_azimuth=obs.sigma_azimuth,
        sigma_elevation=obs.sigma_elevation, right_ascension=obs.right_ascension,
        declination=obs.declination, sigma_right_ascension=obs.sigma_right_ascension,
        sigma_declination=obs.sigma_declination)


def _tracklet_message(tracklet: TrackletRecord) -> object:
    """Return the Tracklet message (header stamp and frame of its first observation)."""
    store = geosync_typestore()
    first = tracklet.observations[0]
    return store.types[TRACKLET_TYPE](
        header=_header(store, first.stamp_sec, first.stamp_nanosec, first.frame_id),
        tracklet_id=tracklet.tracklet_id, object_id=tracklet.object_id,
        site_id=tracklet.site_id,
        observations=[_observation_message(obs) for obs in tracklet.observations])


def tracklet_problems(tracklet: TrackletRecord) -> list[str]:
    """Return what is wrong with ``tracklet`` (empty if nothing): as a bag must hold it.

    Its id and observations must be non-empty, every observation valid
    (:func:`~geosync_sim_sensor.core.records.observation_problems`, prefixed by its index)
    and of the tracklet's object and site, and the observations oldest first.
    """
    problems = [] if tracklet.tracklet_id else ["empty tracklet_id"]
    if not tracklet.observations:
        return [*problems, "no observations"]
    for k, obs in enumerate(tracklet.observations):
        problems += [f"observation {k}: {p}" for p in observation_problems(obs)]
        if (obs.object_id, obs.site_id) != (tracklet.object_id, tracklet.site_id):
            problems.append(f"observation {k}: object/site ({obs.object_id!r}, "
                            f"{obs.site_id!r}) differ from the tracklet's "
                            f"({tracklet.object_id!r}, {tracklet.site_id!r})")
    stamps = [obs.stamp_ns for obs in tracklet.observations]
    if any(later < earlier for earlier, later in zip(stamps, stamps[1:], strict=False)):
        problems.append("observations not oldest first")
    return problems


def _site_message(site: SiteRecord, stamp_ns: int) -> object:
    store = geosync_typestore()
    sec, nanosec = divmod(stamp_ns, NANOSECONDS_PER_SECOND)
    header = _header(store, sec, nanosec, site.frame_id)
    return store.types[SITE_TYPE](
        header=header, site_id=site.site_id, latitude=site.latitude, longitude=site.longitude,
        height=site.height, elevation_mask=site.elevation_mask)


def _header(store: Typestore, sec: int, nanosec: int, frame_id: str) -> object:
    stamp = store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    return store.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def _observation_record(msg: Any) -> ObservationRecord:
    """Return the record of a decoded message of any recorded definition (missing: defaults)."""
    return ObservationRecord(
        stamp_sec=msg.header.stamp.sec, stamp_nanosec=msg.header.stamp.nanosec,
        object_id=msg.object_id, site_id=msg.site_id, azimuth=msg.azimuth,
        elevation=msg.elevation, sigma_azimuth=msg.sigma_azimuth,
        sigma_elevation=msg.sigma_elevation, frame_id=msg.header.frame_id,
        angle_type=angle_type_name(getattr(msg, "angle_type", ANGLE_TYPE_CODES["AZEL"])),
        reduction=getattr(msg, "reduction", ""),
        right_ascension=getattr(msg, "right_ascension", 0.0),
        declination=getattr(msg, "declination", 0.0),
        sigma_right_ascension=getattr(msg, "sigma_right_ascension", 0.0),
        sigma_declination=getattr(msg, "sigma_declination", 0.0))


def _tracklet_record(msg: Any) -> TrackletRecord:
    """Return the record of a decoded Tracklet of any recorded definition."""
    return TrackletRecord(tracklet_id=msg.tracklet_id, object_id=msg.object_id,
                          site_id=msg.site_id,
                          observations=tuple(_observation_record(o) for o in msg.observations))


def _site_record(msg: Any) -> SiteRecord:
    return SiteRecord(
        site_id=msg.site_id, latitude=msg.latitude, longitude=msg.longitude, height=msg.height,
        elevation_mask=msg.elevation_mask, stamp_sec=msg.header.stamp.sec,
        stamp_nanosec=msg.header.stamp.nanosec, frame_id=msg.header.frame_id)


def _iso(ns: int) -> str:
    """UTC ISO 8601 of POSIX nanoseconds (to the microsecond)."""
    seconds = ns / NANOSECONDS_PER_SECOND
    return datetime.fromtimestamp(seconds, tz=UTC).isoformat(timespec="microseconds")
