"""``bag_player_node``: replay a rosbag2 bag into the ROS graph (a ``ros2 bag play`` stand-in).

Every message of the bag is published, as stored (raw CDR), on its recorded topic, in receive
time order and with the recorded relative timing divided by ``rate`` (``rate: 0`` publishes
as fast as possible), optionally with ``/clock`` carrying the bag time
(:mod:`geosync_sim_sensor.timed_playback`). Topics recorded with a transient-local publisher
(``/sensor_sites``) are published latched, so late joiners still learn the sites. The bag is
read with :func:`geosync_sim_sensor.core.bag_io.read_bag`; a damaged bag is refused unless
``allow_damaged`` is true, in which case its intact messages are played and the damage is
logged.

Nothing is lost at ``rate: 0``: playback waits for every reader's acknowledgement every
``ack_batch`` messages and before exiting, and each writer's history is at least
``ack_batch`` deep (:mod:`geosync_sim_sensor.timed_playback`, flow control). The totals
published per topic, and the observations they carry (alone on ``/observations``, several in
each ``/tracklets`` message), are reported on ``/diagnostics`` and in the last log line; a bag
whose readers did not acknowledge everything makes the node exit with code 1.

Parameters (see ``config/bag_player.yaml``): bag (str, required), allow_damaged (false), and
the playback parameters of :class:`~geosync_sim_sensor.timed_playback.TimedPlaybackNode`
(exit_when_done defaults to true here).
"""

from __future__ import annotations

import importlib
from functools import partial

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from geosync_sim_sensor.core.bag_io import BagContents, BagError, TopicSummary, read_bag
from geosync_sim_sensor.timed_playback import Event, TimedPlaybackNode, run_playback_node


def _qos_for(topic: TopicSummary) -> QoSProfile:
    """Return the recorded publisher's QoS (reliable, volatile, depth 10 if none recorded).

    Latched topics keep every message for late joiners. (The player deepens the history to
    its ``ack_batch``: ``TimedPlaybackNode.writer_qos``.)
    """
    offered = topic.offered_qos[0] if topic.offered_qos else None
    reliability = (ReliabilityPolicy.BEST_EFFORT
                   if offered is not None and offered.reliability == "best_effort"
                   else ReliabilityPolicy.RELIABLE)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if topic.latched
                  else DurabilityPolicy.VOLATILE)
    depth = max(offered.depth if offered is not None and offered.depth > 0 else 10, 1)
    if topic.latched:
        depth = max(depth, topic.count)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


def _message_class(msgtype: str) -> type:
    package, kind, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"message type {msgtype} is not installed ({error})") from None


class BagPlayerNode(TimedPlaybackNode):
    """Publishes a bag's messages with their recorded timing; see the module docstring."""

    def __init__(self, **node_options: object) -> None:
        super().__init__("bag_player", exit_when_done=True, **node_options)
        self._bag_path = self.declare_checked(
            "bag", "", "path of the rosbag2 directory (or .mcap/.db3)")
        allow_damaged = self.declare_checked(
            "allow_damaged", False, "play the intact messages of a damaged bag")
        if not self._bag_path:
            raise ValueError("parameter 'bag' (path of the bag to play) is required")
        contents = self._read(allow_damaged)
        publishers = {
            name: self.create_publisher(_message_class(topic.msgtype), name,
                                        self.writer_qos(_qos_for(topic)))
            for name, topic in contents.topics.items() if topic.count
        }
        events = [Event(m.log_time_ns, publishers[m.topic].topic_name,
                        partial(publishers[m.topic].publish, m.data), m.observations)
                  for m in contents.messages]
        self.get_logger().info(
            f"playing {len(events)} messages of {self._bag_path} on {sorted(publishers)} at "
            f"rate {self.rate if self.rate > 0 else 'as fast as possible'}")
        self.start_playback(events, list(publishers.values()))

    def _read(self, allow_damaged: bool) -> BagContents:
        try:
            contents = read_bag(self._bag_path)
        except BagError as error:
            raise ValueError(str(error)) from None
        damage = [issue for issue in contents.issues if issue.damage]
        for issue in contents.issues:
            log = self.get_logger().error if issue.damage else self.get_logger().warning
            log(str(issue))
        if damage and not allow_damaged:
            raise ValueError(f"bag {self._bag_path} is damaged ({len(damage)} problems, "
                             f"{len(contents.messages)} intact messages); set allow_damaged "
                             "to play the intact ones")
        if not contents.messages:
            raise ValueError(f"bag {self._bag_path} holds no message to play")
        return contents


def main(args: list[str] | None = None) -> int:
    """Console-script entry point (``ros2 run geosync_sim_sensor bag_player_node``)."""
    return run_playback_node(BagPlayerNode, args)
