"""The latched QoS keeps a whole catalogue's estimates for a late joiner (real DDS)."""

from __future__ import annotations

import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from geosync_msgs.msg import OrbitEstimate
from geosync_propagator.ros_common import LATCHED_DEPTH, LATCHED_QOS, ORBIT_ESTIMATES_TOPIC

CATALOGUE = 1040  # GEO objects of issue [3/4]'s catalogue


def test_a_late_joiner_receives_every_estimate_of_a_catalogue(ros_context):
    assert LATCHED_DEPTH >= 2 * CATALOGUE  # one estimate per object and state space
    writer = rclpy.create_node("latched_writer", context=ros_context)
    reader = rclpy.create_node("latched_reader", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        publisher = writer.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC, LATCHED_QOS)
        for k in range(CATALOGUE):
            publisher.publish(OrbitEstimate(object_id=f"GEO-{k:04d}"))
        received: list[str] = []
        # created after every sample was published: only durability can deliver them
        reader.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                   lambda msg: received.append(msg.object_id), LATCHED_QOS)
        executor.add_node(reader)
        deadline = time.monotonic() + 60.0  # generous: a loaded 2-core machine
        while len(received) < CATALOGUE and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        # with the former depth of 100 only GEO-0940 .. GEO-1039 arrived
        assert sorted(received) == [f"GEO-{k:04d}" for k in range(CATALOGUE)]
    finally:
        executor.shutdown()
        reader.destroy_node()
        writer.destroy_node()
