"""Child process: publish one sample of every geosync message, latched, until stopped."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException

from geosync_propagator.ros_common import LATCHED_QOS
from helpers.samples import SAMPLES


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("sample_publisher")
    publishers = []
    for name, (msg_type, make) in SAMPLES.items():
        publisher = node.create_publisher(msg_type, f"geosync_test/{name}", LATCHED_QOS)
        publisher.publish(make())
        publishers.append(publisher)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
