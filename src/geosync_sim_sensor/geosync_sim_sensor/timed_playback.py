"""Shared base of ``bag_player_node`` and ``sim_sensor_node``: publish timed events.

A subclass builds its list of events, ``(time_ns, publish)`` with ``time_ns`` the UTC POSIX
time the event represents (a message's receive time or an observation's stamp), and calls
:meth:`TimedPlaybackNode.start_playback`. A thread then calls every ``publish`` in time
order, at wall time ``start + (time_ns - first time_ns) / rate`` (``rate: 0`` = as fast as
possible), optionally publishing ``/clock`` (rosgraph_msgs/Clock) with the event time before
each event and ``clock_frequency`` times per wall second in between, so that nodes with
``use_sim_time: true`` follow the replay. Publishing from this thread is safe in rclpy; the
executor only runs a small timer that shuts the node down once playback is done, if
``exit_when_done``.

Parameters declared here (units, defaults; see ``config/bag_player.yaml``):
rate (1.0), publish_clock (false), clock_frequency (Hz, 40), start_delay (s, 0.5),
wait_for_subscribers (0), wait_timeout (s, 10), loop (false), exit_when_done, linger (s, 1).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock

from geosync_propagator.ros_common import declare_checked

NANO = 1_000_000_000
_ACK_TIMEOUT = Duration(seconds=10.0)

Event = tuple[int, Callable[[], None]]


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
        if self._loop:
            self._exit_when_done = False  # a looping node runs until stopped
        self.published = 0
        self._events: list[Event] = []
        self._publishers_to_ack: list[Publisher] = []
        self._clock_publisher: Publisher | None = None
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def declare_checked(self, name: str, default: object, description: str,
                        floating: tuple[float, float] | None = None,
                        integer: tuple[int, int] | None = None) -> object:
        """Declare a parameter with a descriptor (``ros_common.declare_checked``)."""
        return declare_checked(self, name, default, description, floating, integer)

    def start_playback(self, events: Sequence[Event], publishers: Sequence[Publisher]) -> None:
        """Start publishing ``events`` (sorted here by time, stably) on the thread.

        ``publishers`` are the ones to wait subscribers and acknowledgements for.
        """
        self._events = sorted(events, key=lambda event: event[0])
        self._publishers_to_ack = list(publishers)
        if self._publish_clock:
            self._clock_publisher = self.create_publisher(Clock, "/clock", 10)
        self.create_timer(0.1, self._shutdown_when_done)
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
                self.get_logger().error(f"playback failed: {error}")
        finally:
            self._done.set()

    def _play_all(self) -> None:
        if self._stop.wait(self._start_delay) or not self._wait_for_subscribers():
            return
        while not self._stop.is_set() and self._events:
            self._play_once()
            if not self._loop:
                break
        if not self._stop.is_set():
            for publisher in self._publishers_to_ack:
                publisher.wait_for_all_acked(_ACK_TIMEOUT)
            self.get_logger().info(f"published {self.published} messages")
            self._stop.wait(self._linger)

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

    def _play_once(self) -> None:
        first_ns = self._events[0][0]
        wall_start = time.monotonic()
        clock_period = 1.0 / self._clock_frequency
        next_clock = wall_start
        clock = self._clock_publisher
        for time_ns, publish in self._events:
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
            if self._stop.is_set():
                return
            if clock is not None:
                self._publish_clock_ns(time_ns)
            publish()
            self.published += 1

    def _publish_clock_ns(self, time_ns: int) -> None:
        message = Clock()
        message.clock.sec, message.clock.nanosec = divmod(time_ns, NANO)
        self._clock_publisher.publish(message)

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
