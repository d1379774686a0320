"""What :func:`~geosync_sim_sensor.core.bag_io.read_bag` returns, and what a storage scan finds.

:class:`BagContents` holds the topics (type, offered QoS, counts), the intact messages, the
decoded records and the issues of a bag; ``_Raw`` is what the MCAP or SQLite scan found
before the checks and decoding.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.rosbag2.metadata import parse_qos

from geosync_sim_sensor.core.bag_io.definitions import BagDamagedError, BagIssue
from geosync_sim_sensor.core.records import ObservationRecord, SiteRecord, TrackletRecord


@dataclass(frozen=True)
class QosInfo:
    """An offered QoS profile recorded for a topic."""

    reliability: str  # "reliable", "best_effort", ...
    durability: str  # "volatile", "transient_local", ...
    history: str  # "keep_last", "keep_all", ...
    depth: int


@dataclass
class TopicSummary:
    """A topic of a bag: its type, QoS, and message counts."""

    name: str
    msgtype: str
    offered_qos: list[QosInfo]
    type_hash: str | None = None
    count: int = 0  # messages recovered
    expected: int | None = None  # message count claimed by the metadata
    definition: str | None = None  # embedded message definition (ros2msg text), if recorded

    @property
    def latched(self) -> bool:
        """True if the recorded publisher offered transient-local durability."""
        return any(q.durability == "transient_local" for q in self.offered_qos)


@dataclass(frozen=True)
class BagMessage:
    """One serialized message as stored: ``log_time_ns`` is the receive time (UTC POSIX ns).

    ``observations`` is how many observations it carries once decoded and checked: 1 for an
    AngularObservation, the number in a Tracklet, 0 for any other message.
    """

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    position: int  # storage order key
    observations: int = 0


@dataclass
class BagContents:
    """The result of :func:`read_bag`.

    Attributes
    ----------
    messages : list of BagMessage
        Every intact message, in time order (receive time, then storage order).
    observations, sites : lists of records
        The decoded, valid geosync messages, in time order; ``observations`` holds every
        observation, published alone or in a tracklet (then also in ``tracklets``).
    tracklets : list of TrackletRecord
        The decoded, valid tracklets, in time order (of their first observation).
    issues : list of BagIssue
        Everything found wrong, each naming the file.

    """

    path: Path
    storage: str
    files: list[Path]
    topics: dict[str, TopicSummary] = field(default_factory=dict)
    messages: list[BagMessage] = field(default_factory=list)
    observations: list[ObservationRecord] = field(default_factory=list)
    sites: list[SiteRecord] = field(default_factory=list)
    tracklets: list[TrackletRecord] = field(default_factory=list)
    issues: list[BagIssue] = field(default_factory=list)
    expected_count: int | None = None
    custom_data: dict[str, str] = field(default_factory=dict)

    @property
    def intact(self) -> bool:
        """True if no issue is damage (ordering and duplicate reports allowed)."""
        return not any(issue.damage for issue in self.issues)

    @property
    def start_ns(self) -> int | None:
        """Receive time of the first message, UTC POSIX ns."""
        return self.messages[0].log_time_ns if self.messages else None

    @property
    def end_ns(self) -> int | None:
        """Receive time of the last message, UTC POSIX ns."""
        return self.messages[-1].log_time_ns if self.messages else None

    def raise_if_damaged(self) -> None:
        """Raise :class:`BagDamagedError` if any issue is damage."""
        if not self.intact:
            raise BagDamagedError(self.path, [i for i in self.issues if i.damage],
                                  len(self.messages))


@dataclass
class _Raw:
    """What a storage scan found, before decoding."""

    topics: dict[str, TopicSummary] = field(default_factory=dict)
    messages: list[BagMessage] = field(default_factory=list)
    embedded_metadata: str | None = None


def _qos_infos(text_or_list: Any, where: Path, issues: list[BagIssue]) -> list[QosInfo]:
    try:
        profiles = parse_qos(text_or_list)
    except Exception as error:  # noqa: BLE001 - rosbags raises several types here
        issues.append(BagIssue("metadata", where, f"unreadable offered_qos_profiles ({error})"))
        return []
    return [QosInfo(q.reliability.name.lower(), q.durability.name.lower(),
                    q.history.name.lower(), int(q.depth)) for q in profiles]
