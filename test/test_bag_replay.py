"""A bag written by geosync, replayed by bag_player_node in a child process over real DDS."""

from __future__ import annotations

import json
import math
import subprocess
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_processes import spin_until
from rosgraph_msgs.msg import Clock

from geosync_msgs.msg import AngularObservation, SensorSite
from geosync_propagator.graph import NodeProcess, node_command
from geosync_propagator.ros_common import LATCHED_QOS, OBSERVATION_QOS
from geosync_sim_sensor.core.bag_io import write_bag
from geosync_sim_sensor.core.records import ObservationRecord, SiteRecord

ARCSEC = math.radians(1.0 / 3600.0)
T0_NS = 1_120_262_400 * 10**9
SITE = SiteRecord("AMOS", math.radians(20.7083), math.radians(-156.2567), 3058.0,
                  math.radians(10.0))


def observations(count: int, step_ns: int) -> list[ObservationRecord]:
    result = []
    for i in range(count):
        stamp = T0_NS + i * step_ns + 1234 * i
        result.append(ObservationRecord(stamp // 10**9, stamp % 10**9, "TDRS-8", "AMOS",
                                        3.5 + 1e-5 * i, 0.9 - 1e-6 * i, 2 * ARCSEC, 2 * ARCSEC))
    return result


def as_record(msg: AngularObservation) -> ObservationRecord:
    return ObservationRecord(msg.header.stamp.sec, msg.header.stamp.nanosec, msg.object_id,
                             msg.site_id, msg.azimuth, msg.elevation, msg.sigma_azimuth,
                             msg.sigma_elevation, msg.header.frame_id)


class Receiver:
    """Subscribes like the estimator will; records each observation's arrival time."""

    def __init__(self, context, use_sim_time: bool = False, keep_all: bool = False) -> None:
        overrides = [Parameter("use_sim_time", value=use_sim_time)]
        self.node = rclpy.create_node("bag_receiver", context=context,
                                      parameter_overrides=overrides)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.observations: list[ObservationRecord] = []
        self.arrivals: list[float] = []
        self.sites: list[SensorSite] = []
        self.clock_ns: list[int] = []
        self.sim_now_ns: list[int] = []
        qos = OBSERVATION_QOS
        if keep_all:
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(AngularObservation, "/observations", self._on_obs, qos)
        self.node.create_subscription(SensorSite, "/sensor_sites", self.sites.append,
                                      LATCHED_QOS)
        self.node.create_subscription(Clock, "/clock", self._on_clock, 10)

    def _on_obs(self, msg: AngularObservation) -> None:
        self.arrivals.append(time.monotonic())
        self.observations.append(as_record(msg))
        self.sim_now_ns.append(self.node.get_clock().now().nanoseconds)

    def _on_clock(self, msg: Clock) -> None:
        self.clock_ns.append(msg.clock.sec * 10**9 + msg.clock.nanosec)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def player(bag, **parameters) -> NodeProcess:
    parameters = {"bag": json.dumps(str(bag)), "wait_for_subscribers": 1, "linger": 0.2,
                  "start_delay": 0.0, **parameters}
    return NodeProcess(node_command("bag_player_node", parameters),
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def test_replay_at_rate_10_is_complete_ordered_and_timed(tmp_path, ros_context):
    sent = observations(31, step_ns=1_000_000_000)  # 30 s of data -> 3 s at rate 10
    bag = write_bag(tmp_path / "night", sent, [SITE])
    receiver = Receiver(ros_context, use_sim_time=True)
    try:
        with player(bag, rate=10.0, publish_clock=True) as child:
            assert spin_until(receiver.executor, lambda: len(receiver.observations) == 31, 20.0)
            spin_until(receiver.executor, lambda: child.process.poll() is not None, 10.0)
            assert child.process.wait(1.0) == 0, child.process.stdout.read()
    finally:
        receiver.close()
    assert receiver.observations == sent  # complete, in order, every field
    assert [s.site_id for s in receiver.sites] == ["AMOS"]
    # Timing: arrival offsets against the recorded offsets / 10.
    expected = [(o.stamp_ns - sent[0].stamp_ns) / 1e10 for o in sent]
    actual = [t - receiver.arrivals[0] for t in receiver.arrivals]
    span_error = actual[-1] / expected[-1] - 1.0
    worst = max(abs(a - e) for a, e in zip(actual, expected, strict=True))
    print(f"rate 10: span error {span_error * 100:+.2f} %, "
          f"worst offset error {worst * 1e3:.1f} ms")
    assert abs(span_error) < 0.03
    # Within one recorded second (0.1 s wall at rate 10): wide enough for a loaded 2-core
    # machine (51.7 ms seen there; ~4 ms when quiet), tight enough to catch lost pacing.
    assert worst < 0.1
    # /clock carried the bag time and the use_sim_time node followed it.
    assert receiver.clock_ns == sorted(receiver.clock_ns)
    assert sent[0].stamp_ns <= receiver.clock_ns[0] and receiver.clock_ns[-1] <= sent[-1].stamp_ns
    assert len(receiver.clock_ns) > 31
    for now_ns, obs in zip(receiver.sim_now_ns, sent, strict=True):
        assert abs(now_ns - obs.stamp_ns) < 1.0e9  # within one bag second (= 0.1 s wall)


def test_replay_as_fast_as_possible_delivers_every_message(tmp_path, ros_context):
    """1500 messages, more than the observation QoS depth (1000), to a keep-all reader.

    The player waits for every acknowledgement each 200 messages, but a DDS acknowledgement
    means "in the reader's queue", not "taken by the callback": a keep-last(1000) subscriber
    slower than the burst can still lose the oldest queued messages. A keep-all reader
    applies back-pressure, so nothing is lost.
    """
    sent = observations(1500, step_ns=10_000_000_000)
    bag = write_bag(tmp_path / "burst", sent, [SITE], storage="sqlite3")
    receiver = Receiver(ros_context, keep_all=True)
    try:
        start = time.monotonic()
        with player(bag, rate=0.0) as child:
            assert spin_until(receiver.executor, lambda: len(receiver.observations) == 1500,
                              30.0), len(receiver.observations)
            spin_until(receiver.executor, lambda: child.process.poll() is not None, 10.0)
            assert child.process.wait(1.0) == 0
        elapsed = time.monotonic() - start
    finally:
        receiver.close()
    print(f"rate 0: 1500 observations in {elapsed:.2f} s wall (incl. start-up)")
    assert receiver.observations == sent


def test_player_refuses_a_damaged_bag_and_plays_its_intact_part_if_allowed(tmp_path,
                                                                        ros_context):
    sent = observations(200, step_ns=1_000_000_000)
    bag = write_bag(tmp_path / "cut", sent, [SITE])
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    refused = subprocess.run(node_command("bag_player_node", {"bag": json.dumps(str(bag))}),
                             capture_output=True, text=True, timeout=30)
    assert refused.returncode == 2
    assert "is damaged" in refused.stderr and str(mcap) in refused.stderr
    receiver = Receiver(ros_context)
    try:
        with player(bag, rate=0.0, allow_damaged=True) as child:
            # Keep spinning: acknowledgements wait for the reader to take its queued samples.
            spin_until(receiver.executor, lambda: child.process.poll() is not None, 20.0)
            assert child.process.wait(1.0) == 0
    finally:
        receiver.close()
    assert 0 < len(receiver.observations) < 200
    assert receiver.observations == sent[:len(receiver.observations)]


def test_bad_parameters_exit_with_code_2(tmp_path):
    bag = write_bag(tmp_path / "ok", observations(2, 10**9), [SITE])
    parameters = {"bag": json.dumps(str(bag)), "rate": -1.0}
    result = subprocess.run(node_command("bag_player_node", parameters), capture_output=True,
                            text=True, timeout=30)
    assert result.returncode == 2
    assert "invalid configuration" in result.stderr and "rate" in result.stderr
