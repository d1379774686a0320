"""Writing geosync bags with the pure-Python ``rosbags`` writer.

Each connection carries the embedded message definition, RIHS01 type hash and offered QoS of
:mod:`.definitions`. The receive time of every message is its ``header.stamp`` (UTC POSIX ns);
the bag says so in ``custom_data`` (``geosync.log_time``), together with a CRC-32 over all
message payloads in storage order (``geosync.payload_crc32``), because rosbags' MCAP writer
computes no CRCs. ``/sensor_sites`` and ``/observations`` are always recorded (possibly empty);
``/tracklets`` only in a bag that holds tracklets, so bags of single observations stay as
they were.
"""

from __future__ import annotations

import os
import shutil
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Writer, WriterError

from geosync_sim_sensor.core.bag_io.definitions import (
    _STORAGE_PLUGINS,
    _TOPICS,
    LOG_TIME_IS_STAMP,
    LOG_TIME_KEY,
    OBSERVATION_TYPE,
    OBSERVATIONS_TOPIC,
    PAYLOAD_CRC_KEY,
    ROSBAG2_VERSION,
    SENSOR_SITES_TOPIC,
    SITE_TYPE,
    STORAGES,
    TRACKLET_TYPE,
    TRACKLETS_TOPIC,
    WRITER_KEY,
    BagError,
    _observation_message,
    _site_message,
    _tracklet_message,
    geosync_typestore,
    message_definition,
    tracklet_problems,
)
from geosync_sim_sensor.core.records import (
    InvalidRecordError,
    ObservationRecord,
    SiteRecord,
    TrackletRecord,
    observation_problems,
    site_problems,
)

#: Topics recorded in every bag, even without messages.
_ALWAYS_RECORDED = (SENSOR_SITES_TOPIC, OBSERVATIONS_TOPIC)


class BagWriter:
    """Write a geosync bag message by message, in the order of the calls (a context manager).

    Parameters
    ----------
    path : path-like
        Bag directory to create (must not exist).
    storage : {"mcap", "sqlite3"}
        rosbag2 storage plugin.

    Use :func:`write_bag` to write a whole night in time order; this class writes exactly what
    it is given, in the given order (tests use it to build out-of-order bags).

    """

    def __init__(self, path: str | os.PathLike[str], storage: str = "mcap") -> None:
        self.path = Path(path)
        if storage not in _STORAGE_PLUGINS:
            raise BagError(f"unknown bag storage {storage!r}; expected one of {STORAGES}",
                           self.path)
        if self.path.exists():
            raise BagError(f"bag directory {self.path} exists already; not overwriting",
                           self.path)
        self.storage = storage
        self._writer = Writer(self.path, version=ROSBAG2_VERSION,
                              storage_plugin=_STORAGE_PLUGINS[storage])
        self._connections: dict[str, Any] = {}
        self._crc = 0
        self.counts = {topic: 0 for topic in _TOPICS}

    def __enter__(self) -> BagWriter:
        self._writer.open()
        for topic in _ALWAYS_RECORDED:
            self._connect(topic)
        return self

    def _connect(self, topic: str) -> Any:
        msgtype, qos = _TOPICS[topic]
        msgdef, rihs01 = message_definition(msgtype)
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=rihs01, offered_qos_profiles=[qos])
        return self._connections[topic]

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self._writer.abort()
            shutil.rmtree(self.path, ignore_errors=True)

    def _write(self, topic: str, msgtype: str, message: object, log_time_ns: int) -> None:
        data = bytes(geosync_typestore().serialize_cdr(message, msgtype))
        connection = self._connections.get(topic) or self._connect(topic)
        self._writer.write(connection, log_time_ns, data)
        self._crc = zlib.crc32(data, self._crc)
        self.counts[topic] += 1

    def write_site(self, site: SiteRecord, stamp_ns: int | None = None) -> None:
        """Write ``site``, stamped (and received) at its own stamp, else at ``stamp_ns``."""
        stamp = site.stamp_ns if site.stamp_ns is not None else stamp_ns
        if stamp is None:
            raise InvalidRecordError(site, ["no stamp: give the site a stamp or stamp_ns"])
        if problems := site_problems(site):
            raise InvalidRecordError(site, problems)
        self._write(SENSOR_SITES_TOPIC, SITE_TYPE, _site_message(site, stamp), stamp)

    def write_observation(self, obs: ObservationRecord) -> None:
        """Write ``obs``, received at its ``header.stamp``."""
        if problems := observation_problems(obs):
            raise InvalidRecordError(obs, problems)
        self._write(OBSERVATIONS_TOPIC, OBSERVATION_TYPE, _observation_message(obs),
                    obs.stamp_ns)

    def write_tracklet(self, tracklet: TrackletRecord) -> None:
        """Write ``tracklet`` as one Tracklet, received at its first observation's stamp."""
        if problems := tracklet_problems(tracklet):
            raise InvalidRecordError(tracklet, problems)
        self._write(TRACKLETS_TOPIC, TRACKLET_TYPE, _tracklet_message(tracklet),
                    tracklet.stamp_ns)

    def close(self) -> None:
        """Record the custom data and write the index and ``metadata.yaml``."""
        self._writer.set_custom_data(LOG_TIME_KEY, LOG_TIME_IS_STAMP)
        self._writer.set_custom_data(PAYLOAD_CRC_KEY, f"{self._crc:08x}")
        self._writer.set_custom_data(WRITER_KEY, "geosync_sim_sensor.core.bag_io")
        self._writer.close()


def write_bag(path: str | os.PathLike[str], observations: Iterable[ObservationRecord],
              sites: Iterable[SiteRecord], storage: str = "mcap",
              tracklets: Iterable[TrackletRecord] = ()) -> Path:
    """Write one or more observation nights to a new rosbag2 directory; return its path.

    ``observations`` go to ``/observations`` one message each, ``tracklets`` to ``/tracklets``
    one message per tracklet (received at its first observation's stamp). Messages are
    written in time order (stable for equal stamps, sites first). Sites without a stamp are
    stamped with the first observation's time (alone or in a tracklet).

    Raises
    ------
    InvalidRecordError
        A record has an out-of-range field (nothing is written).
    BagError
        ``path`` exists, the storage is unknown, a site id is repeated or an observation names
        a site that is not given.

    """
    path = Path(path)
    observations, tracklets, sites = list(observations), list(tracklets), list(sites)
    for record, problems in [(obs, observation_problems(obs)) for obs in observations] + [
            (tracklet, tracklet_problems(tracklet)) for tracklet in tracklets]:
        if problems:
            raise InvalidRecordError(record, problems)
    observations.sort(key=lambda obs: obs.stamp_ns)
    tracklets.sort(key=lambda tracklet: tracklet.stamp_ns)
    site_ids = [site.site_id for site in sites]
    if len(set(site_ids)) != len(site_ids):
        raise BagError(f"repeated site ids in {site_ids}", path)
    named = {obs.site_id for obs in observations} | {t.site_id for t in tracklets}
    if unknown := sorted(named - set(site_ids)):
        raise BagError(f"observations name sites {unknown} that are not given", path)
    first = min((records[0].stamp_ns for records in (observations, tracklets) if records),
                default=None)
    stamped = []
    for site in sites:
        stamp = site.stamp_ns if site.stamp_ns is not None else first
        if stamp is None:
            raise InvalidRecordError(site, ["no stamp and no observation to take it from"])
        stamped.append((stamp, 0, site))
    events = sorted(stamped + [(obs.stamp_ns, 1, obs) for obs in observations]
                    + [(tracklet.stamp_ns, 1, tracklet) for tracklet in tracklets],
                    key=lambda event: (event[0], event[1]))
    try:
        with BagWriter(path, storage) as writer:
            for stamp, kind, record in events:
                if kind == 0:
                    writer.write_site(record, stamp)
                elif isinstance(record, TrackletRecord):
                    writer.write_tracklet(record)
                else:
                    writer.write_observation(record)
    except WriterError as error:
        raise BagError(f"cannot write bag {path}: {error}", path) from error
    return path
