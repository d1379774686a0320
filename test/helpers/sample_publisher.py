"""Child process: publish one sample of every geosync message, latched, until stopped."""

from __future__ import annotations

import rclpy
from rclpy.node import Node

from geosync_propagator.ros_common import LATCHED_QOS, run_node
from helpers.samples import SAMPLES


def make_node() -> Node:
    node = rclpy.create_node("sample_publisher")
    for name, (msg_type, make) in SAMPLES.items():
        node.create_publisher(msg_type, f"geosync_test/{name}", LATCHED_QOS).publish(make())
    return node


if __name__ == "__main__":
    raise SystemExit(run_node(make_node))
