"""Shared base of ``bag_player_node`` and ``sim_sensor_node``: publish timed events, lose none.

A subclass builds its list of :class:`Event` (``time_ns``, the UTC POSIX time the event
represents — a message's receive time or an observation's stamp —, the resolved topic, a
``publish`` callable and the number of observations the message carries) and calls
:meth:`TimedPlaybackNode.start_playback`. A thread then calls every ``publish`` in time order,
at wall time ``start + (time_ns - first time_ns) / rate`` (``rate: 0`` = as fast as the
subscribers take them), optionally publishing ``/clock``
(rosgraph_msgs/Clock) with the event time before each event and ``clock_frequency`` times
per wall second in between, so that nodes with ``use_sim_time: true`` follow the replay.
Publishing from this thread is safe in rclpy; the executor runs the diagnostics timer and a
small timer that shuts the node down once playback is done, if ``exit_when_done``.

Flow control (why nothing is lost at ``rate: 0``)
-------------------------------------------------
A reliable DDS writer keeps each sample in its history until every matched reader has
acknowledged it; a reader acknowledges a sample once it holds it in its own history. A
keep-all reader (the estimator) whose history is full (Fast DDS bounds it by its resource
limits) does not acknowledge and the writer re-sends later. Two things lose samples:
(1) a keep-last writer that has published more than its depth since the oldest
unacknowledged sample overwrites that sample; (2) a writer that goes away (the player exits)
with unacknowledged samples. Measured on a 58,919-message bag before this design: the player
published everything in 19 s into a history deep enough for the whole bag, waited 10 s for
acknowledgements, ignored the time-out and exited; the estimator, taking ~600 observations/s,
had received 13,818 — the rest left with the player.

So the playback thread paces itself on the readers' acknowledgements: after every
``ack_batch`` events it blocks in ``Publisher.wait_for_all_acked`` (Fast DDS
``DataWriter::wait_for_acknowledgments``) until every matched reader of every played topic
holds every sample published so far. At most ``ack_batch`` samples are then unacknowledged
at any time, and every writer's history is at least ``ack_batch`` deep (:meth:`writer_qos`),
so (1) cannot happen; the same wait after the last event, before the node may exit, rules
out (2). The publishing speed follows the slowest reader. If a batch is not acknowledged
within ``ack_timeout`` (a reader that is matched but stuck), playback stops, the node reports
the failure (log, ``/diagnostics``) and exits with :data:`EXIT_UNDELIVERED`.

Counting: ``/diagnostics`` carries a status ``"<node>: playback"`` every
``diagnostics_period`` and once more at the end, with ``published`` (events published),
``published.<topic>`` and ``total.<topic>`` per topic (messages), ``observations_total`` and
``observations_published`` (observations, alone or in tracklets: :attr:`Event.observations`),
``done`` and ``acknowledged``; the last log line states the same totals. ``geosync pipeline``
compares the observation totals with what the estimators received (which counts observations
alone or in tracklets alike).

Parameters declared here (units, defaults; see ``config/bag_player.yaml``):
rate (1.0), publish_clock (false), clock_frequency (Hz, 40), start_delay (s, 0.5),
wait_for_subscribers (0), wait_timeout (s, 10), loop (false), exit_when_done, linger (s, 1),
ack_batch (1000), ack_timeout (s, 60), diagnostics_period (s, 1).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import NamedTuple

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import HistoryPolicy, QoSProfile
from rosgraph_msgs.msg import Clock

from geosync_propagator.ros_common import declare_checked, run_node

NANO = 1_000_000_000
DIAGNOSTICS_TOPIC = "/diagnostics"
#: Suffix of the playback status name in ``/diagnostics`` (``"<node fqn>: playback"``).
PLAYBACK_STATUS_SUFFIX = ": playback"
#: Exit code of a playback node whose readers did not acknowledge everything.
EXIT_UNDELIVERED = 1
#: Slice of an acknowledgement wait, s: how soon a stop request is seen while waiting.
_ACK_SLICE = Duration(seconds=0.2)
#: How long the final diagnostics report may take to be acknowledged, s (wall).
_REPORT_ACK_TIMEOUT_S = 5.0


class Event(NamedTuple):
    """One timed publication."""

    time_ns: int  #: UTC POSIX ns the event represents (bag receive time, observation stamp)
    topic: str  #: resolved topic name, for the per-topic counts
    publish: Callable[[], None]
    #: observations the message carries: 1 for an AngularObservation, the number in a
    #: Tracklet, 0 for anything else (a site)
    observations: int = 0


class TimedPlaybackNode(Node):
    """A node that publishes a list of timed events on a thread (module docstring)."""

    def __init__(self, node_name: str, exit_when_done: bool, **node_options: object) -> None:
        super().__init__(node_name, **node_options)
        self.rate = self.declare_checked(
            "rate", 1.0, "speed factor: time gaps are divided by it; 0 = as fast as possible",
            floating=(0.0, 1.0e6))
        self._publish_clock = self.declare_checked(
            "publish_clock", False, "publish /clock with the event (bag or scenario) time")
        self._clock_frequency = self.declare_checked(
            "clock_frequency", 40.0, "Hz (wall), /clock rate between events",
            floating=(0.1, 1000.0))
        self._start_delay = self.declare_checked(
            "start_delay", 0.5, "s (wall), pause before the first event",
            floating=(0.0, 3600.0))
        self._wait_for = self.declare_checked(
            "wait_for_subscribers", 0, "subscribers to wait for on every topic before playing",
            integer=(0, 1000))
        self._wait_timeout = self.declare_checked(
            "wait_timeout", 10.0, "s (wall), give up waiting for subscribers",
            floating=(0.0, 3600.0))
        self._loop = self.declare_checked("loop", False, "play the events again and again")
        self._exit_when_done = self.declare_checked(
            "exit_when_done", exit_when_done, "shut down after the last event and the linger")
        self._linger = self.declare_checked(
            "linger", 1.0, "s (wall), stay up after the last event", floating=(0.0, 3600.0))
        self.ack_batch = self.declare_checked(
            "ack_batch", 1000, "events published between waits for every reader's "
            "acknowledgement (also the least writer history depth)", integer=(1, 1_000_000))
        self._ack_timeout = self.declare_checked(
            "ack_timeout", 60.0, "s (wall), longest wait for one batch to be acknowledged; "
            "then playback stops as failed", floating=(0.1, 86_400.0))
        diagnostics_period = self.declare_checked(
            "diagnostics_period", 1.0, "s (wall), /diagnostics period", floating=(0.01, 3600.0))
        if self._loop:
            self._exit_when_done = False  # a looping node runs until stopped
        self.published: Counter[str] = Counter()
        self.totals: Counter[str] = Counter()
        #: observations (alone or in tracklets) published so far, and to publish per pass
        self.observations_published = 0
        self.observations_total = 0
        #: why playback failed ("" = it did not): a batch not acknowledged in time
        self.failure = ""
        self._acknowledged = False
        self._events: list[Event] = []
        self._publishers_to_ack: list[Publisher] = []
        self._clock_publisher: Publisher | None = None
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._diagnostics_period = diagnostics_period
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def declare_checked(self, name: str, default: object, description: str,
                        floating: tuple[float, float] | None = None,
                        integer: tuple[int, int] | None = None) -> object:
        """Declare a parameter with a descriptor (``ros_common.declare_checked``)."""
        return declare_checked(self, name, default, description, floating, integer)

    def writer_qos(self, profile: QoSProfile) -> QoSProfile:
        """Return ``profile`` with a keep-last history at least ``ack_batch`` deep.

        So that no sample is overwritten before every reader acknowledged it (module
        docstring, flow control).
        """
        if profile.history != HistoryPolicy.KEEP_LAST or profile.depth >= self.ack_batch:
            return profile
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.ack_batch,
                          reliability=profile.reliability, durability=profile.durability)

    def start_playback(self, events: Sequence[Event], publishers: Sequence[Publisher]) -> None:
        """Start publishing ``events`` (sorted here by time, stably) on the thread.

        ``publishers`` are the ones to wait subscribers and acknowledgements for.
        """
        self._events = sorted(events, key=lambda event: event.time_ns)
        self.totals = Counter(event.topic for event in self._events)
        self.observations_total = sum(event.observations for event in self._events)
        self._publishers_to_ack = list(publishers)
        if self._publish_clock:
            self._clock_publisher = self.create_publisher(Clock, "/clock", 10)
        self.create_timer(0.1, self._shutdown_when_done)
        self.create_timer(self._diagnostics_period, self._publish_report)
        self._thread = threading.Thread(target=self._play, name=f"{self.get_name()}_playback",
                                        daemon=True)
        self._thread.start()

    @property
    def done(self) -> bool:
        """True once every event was published (and the linger is over)."""
        return self._done.is_set()

    # ---- playback thread -------------------------------------------------------------------

    def _play(self) -> None:
        try:
            self._play_all()
        except Exception as error:  # noqa: BLE001 - a thread must not die silently
            if self.context.ok():  # else: shut down (SIGINT) while publishing, nothing to say
                self.failure = f"playback failed: {type(error).__name__}: {error}"
                self.get_logger().error(self.failure)
        finally:
            self._done.set()

    def _play_all(self) -> None:
        if self._stop.wait(self._start_delay) or not self._wait_for_subscribers():
            return
        while not self._stop.is_set() and self._events and not self.failure:
            self._play_once()
            if not self._loop:
                break
        if self._stop.is_set():
            return
        if not self.failure:
            self._acknowledged = self._wait_for_acks("the last batch")
        self._publish_report()
        self._wait_report_acked()
        counts = ", ".join(f"{topic} {self.published[topic]}/{self.totals[topic]}"
                           for topic in sorted(self.totals))
        if self.failure:
            self.get_logger().error(f"published {sum(self.published.values())} messages "
                                    f"({counts}; {self._observation_counts()}); "
                                    f"{self.failure}")
        else:
            self.get_logger().info(f"published {sum(self.published.values())} messages "
                                   f"({counts}; {self._observation_counts()}); every reader "
                                   "acknowledged every message")
        self._stop.wait(self._linger)

    def _observation_counts(self) -> str:
        return f"observations {self.observations_published}/{self.observations_total}"

    def _wait_for_subscribers(self) -> bool:
        if not self._wait_for:
            return True
        deadline = time.monotonic() + self._wait_timeout
        while not self._stop.is_set():
            if all(p.get_subscription_count() >= self._wait_for
                   for p in self._publishers_to_ack):
                return True
            if time.monotonic() > deadline:
                self.get_logger().warning(
                    f"fewer than {self._wait_for} subscribers after {self._wait_timeout} s; "
                    "playing anyway")
                return True
            self._stop.wait(0.02)
        return False

    def _wait_for_acks(self, what: str) -> bool:
        """Block until every reader acknowledged everything; False (and ``failure``) if not.

        Waits in slices so that a stop request ends the wait; a stop is not a failure.
        """
        deadline = time.monotonic() + self._ack_timeout
        pending = list(self._publishers_to_ack)
        while pending and not self._stop.is_set():
            pending = [p for p in pending if not p.wait_for_all_acked(_ACK_SLICE)]
            if pending and time.monotonic() > deadline:
                self.failure = (f"{what} was not acknowledged by every reader of "
                                f"{sorted(p.topic_name for p in pending)} within "
                                f"{self._ack_timeout} s (ack_timeout); playback stopped, "
                                "unacknowledged messages may be lost")
                return False
        return not pending

    def _play_once(self) -> None:
        first_ns = self._events[0].time_ns
        wall_start = time.monotonic()
        clock_period = 1.0 / self._clock_frequency
        next_clock = wall_start
        clock = self._clock_publisher
        unacknowledged = 0
        for time_ns, topic, publish, observations in self._events:
            if self.rate > 0.0:
                due = wall_start + (time_ns - first_ns) / NANO / self.rate
                while True:
                    now = time.monotonic()
                    if clock is not None and next_clock <= min(now, due):
                        offset_ns = int((next_clock - wall_start) * self.rate * NANO)
                        self._publish_clock_ns(first_ns + offset_ns)
                        next_clock += clock_period
                        continue
                    wake = min(due, next_clock) if clock is not None else due
                    if now >= due or self._stop.wait(max(0.0, wake - now)):
                        break
            if unacknowledged >= self.ack_batch:
                if not self._wait_for_acks(f"a batch of {unacknowledged} messages"):
                    return
                unacknowledged = 0
            if self._stop.is_set():
                return
            if clock is not None:
                self._publish_clock_ns(time_ns)
            publish()
            self.published[topic] += 1
            self.observations_published += observations
            unacknowledged += 1

    def _publish_clock_ns(self, time_ns: int) -> None:
        message = Clock()
        message.clock.sec, message.clock.nanosec = divmod(time_ns, NANO)
        self._clock_publisher.publish(message)

    # ---- reports (both threads) ------------------------------------------------------------

    def _publish_report(self) -> None:
        """Publish the playback status on ``/diagnostics`` (module docstring)."""
        done = self._done.is_set() or self._acknowledged or bool(self.failure)
        values = {"published": sum(self.published.values()),
                  **{f"published.{t}": self.published[t] for t in sorted(self.totals)},
                  **{f"total.{t}": n for t, n in sorted(self.totals.items())},
                  "observations_total": self.observations_total,
                  "observations_published": self.observations_published,
                  "done": done, "acknowledged": self._acknowledged}
        if self.failure:
            level, message = DiagnosticStatus.ERROR, self.failure
        else:
            level, message = DiagnosticStatus.OK, "done" if done else "playing"
        status = DiagnosticStatus(
            level=level, name=f"{self.get_fully_qualified_name()}{PLAYBACK_STATUS_SUFFIX}",
            hardware_id="geosync_sim_sensor", message=message,
            values=[KeyValue(key=k, value=str(v).lower() if isinstance(v, bool) else str(v))
                    for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def _wait_report_acked(self) -> None:
        deadline = time.monotonic() + _REPORT_ACK_TIMEOUT_S
        while (not self._stop.is_set() and time.monotonic() < deadline
               and not self._diagnostics.wait_for_all_acked(_ACK_SLICE)):
            pass

    # ---- executor side ---------------------------------------------------------------------

    def _shutdown_when_done(self) -> None:
        if self._done.is_set() and self._exit_when_done:
            rclpy.try_shutdown(context=self.context)

    def destroy_node(self) -> None:
        """Stop the playback thread, then destroy the node."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        super().destroy_node()


def run_playback_node(node_class: Callable[[], TimedPlaybackNode],
                      args: list[str] | None = None) -> int:
    """Run a playback node (``ros_common.run_node``); its exit code.

    0 = done or stopped, 2 = invalid configuration, :data:`EXIT_UNDELIVERED` = a reader did
    not acknowledge every message (``failure``).
    """
    made: list[TimedPlaybackNode] = []

    def make() -> TimedPlaybackNode:
        made.append(node_class())
        return made[0]

    code = run_node(make, args)
    if code == 0 and made and made[0].failure:
        return EXIT_UNDELIVERED
    return code
