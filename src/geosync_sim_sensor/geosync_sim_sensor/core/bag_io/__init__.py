"""Observation nights as standard rosbag2 bags: writing, and reading with integrity checks.

Bags are rosbag2 directories (``metadata.yaml`` version 9, the ROS 2 Jazzy format) holding
``/sensor_sites`` (``geosync_msgs/msg/SensorSite``), ``/observations``
(``geosync_msgs/msg/AngularObservation``) and optionally ``/tracklets``
(``geosync_msgs/msg/Tracklet``) in MCAP (default) or SQLite 3 storage, written with
the pure-Python ``rosbags`` library, that ``ros2 bag info`` / ``ros2 bag play`` of a full ROS 2
install read. Reading never trusts the bag: :func:`read_bag` returns every intact message
together with a list of :class:`BagIssue` naming the file and the damage.

Modules: :mod:`.definitions` (topics, types, offered QoS, errors, message definitions, record
<-> message conversion), :mod:`.writer` (:class:`BagWriter`, :func:`write_bag`),
:mod:`.contents` (what :func:`read_bag` returns), :mod:`.reader` (:func:`read_bag`: metadata,
storage files, MCAP scan), :mod:`.checks` (counts, checksum, order, decoding),
:mod:`.sqlite_recovery` (SQLite files, damaged or not) and :mod:`.info`
(:func:`format_bag_info`).
"""

from geosync_sim_sensor.core.bag_io.contents import (
    BagContents,
    BagMessage,
    QosInfo,
    TopicSummary,
)
from geosync_sim_sensor.core.bag_io.definitions import (
    OBSERVATION_QOS_DEPTH as OBSERVATION_QOS_DEPTH,
)
from geosync_sim_sensor.core.bag_io.definitions import (
    OBSERVATION_TYPE,
    OBSERVATIONS_TOPIC,
    ROSBAG2_VERSION,
    SENSOR_SITES_TOPIC,
    SITE_TYPE,
    STORAGES,
    TRACKLET_TYPE,
    TRACKLETS_TOPIC,
    BagDamagedError,
    BagError,
    BagIssue,
    find_msg_dir,
    geosync_typestore,
    tracklet_problems,
)
from geosync_sim_sensor.core.bag_io.definitions import (
    SITES_QOS_DEPTH as SITES_QOS_DEPTH,
)
from geosync_sim_sensor.core.bag_io.definitions import (
    TRACKLET_QOS_DEPTH as TRACKLET_QOS_DEPTH,
)
from geosync_sim_sensor.core.bag_io.definitions import (
    message_definition as message_definition,
)
from geosync_sim_sensor.core.bag_io.info import format_bag_info
from geosync_sim_sensor.core.bag_io.reader import read_bag
from geosync_sim_sensor.core.bag_io.writer import BagWriter, write_bag

__all__ = [
    "OBSERVATIONS_TOPIC",
    "OBSERVATION_TYPE",
    "ROSBAG2_VERSION",
    "SENSOR_SITES_TOPIC",
    "SITE_TYPE",
    "STORAGES",
    "TRACKLETS_TOPIC",
    "TRACKLET_TYPE",
    "BagContents",
    "BagDamagedError",
    "BagError",
    "BagIssue",
    "BagMessage",
    "BagWriter",
    "QosInfo",
    "TopicSummary",
    "find_msg_dir",
    "format_bag_info",
    "geosync_typestore",
    "read_bag",
    "tracklet_problems",
    "write_bag",
]
