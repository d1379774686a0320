"""``sim_sensor_node``: publishes a sensor site and azimuth/elevation observations.

Interim behaviour (issue [1/5]): the node stares at a fixed topocentric direction and
publishes noisy observations of it at a fixed rate, which exercises the messages, QoS and
topics of the graph. Issue [4/5] replaces the fixed direction with the observation simulator.

Parameters (SI units):
  site_id (str, "AMOS"), latitude (rad, 0.361428), longitude (rad, -2.727182), height (m, 3058),
  object_id (str, "TDRS-8"), azimuth (rad, 3.5), elevation (rad, 0.9), sigma (rad, 9.696e-6 =
  2 arcsec), rate (Hz, 5.0), count (int, 0 = unlimited), seed (int, 1).
"""

from __future__ import annotations

import math
import random

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from geosync_msgs.msg import AngularObservation, SensorSite
from geosync_propagator.ros_common import (
    LATCHED_QOS,
    OBSERVATION_QOS,
    OBSERVATIONS_TOPIC,
    SENSOR_SITES_TOPIC,
    run_node,
)


class SimSensorNode(Node):
    """Publishes ``SensorSite`` once (latched) and ``AngularObservation`` at ``rate`` Hz."""

    def __init__(self) -> None:
        super().__init__("sim_sensor")
        p = self._declare
        self._site_id = p("site_id", "AMOS", "site identifier")
        self._latitude = p("latitude", math.radians(20.7083), "rad, geodetic latitude")
        self._longitude = p("longitude", math.radians(-156.2567), "rad, east longitude")
        self._height = p("height", 3058.0, "m, above the WGS84 ellipsoid")
        self._object_id = p("object_id", "TDRS-8", "observed object")
        self._azimuth = p("azimuth", 3.5, "rad, from north toward east")
        self._elevation = p("elevation", 0.9, "rad")
        self._sigma = p("sigma", math.radians(2.0 / 3600.0), "rad, 1-sigma noise")
        rate = p("rate", 5.0, "Hz, observation rate")
        self._count = p("count", 0, "observations to publish (0 = unlimited)")
        if rate <= 0.0 or self._sigma <= 0.0 or self._count < 0:
            raise ValueError("rate and sigma must be > 0 and count >= 0")
        self._random = random.Random(p("seed", 1, "noise seed"))
        self._published = 0
        self._sites = self.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        self._observations = self.create_publisher(
            AngularObservation, OBSERVATIONS_TOPIC, OBSERVATION_QOS
        )
        self._sites.publish(self._site_message())
        self._timer = self.create_timer(1.0 / rate, self._publish_observation)

    def _declare(self, name: str, default: object, description: str) -> object:
        descriptor = ParameterDescriptor(description=description)
        return self.declare_parameter(name, default, descriptor).value

    def _site_message(self) -> SensorSite:
        site = SensorSite()
        site.header.stamp = self.get_clock().now().to_msg()
        site.header.frame_id = "earth"
        site.site_id = self._site_id
        site.latitude = self._latitude
        site.longitude = self._longitude
        site.height = self._height
        return site

    def _publish_observation(self) -> None:
        if self._count and self._published >= self._count:
            self._timer.cancel()
            return
        msg = AngularObservation()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = f"{self._site_id}_enu"
        msg.object_id = self._object_id
        msg.site_id = self._site_id
        msg.azimuth = (self._azimuth + self._random.gauss(0.0, self._sigma)) % (2.0 * math.pi)
        msg.elevation = self._elevation + self._random.gauss(0.0, self._sigma)
        msg.sigma_azimuth = self._sigma
        msg.sigma_elevation = self._sigma
        self._observations.publish(msg)
        self._published += 1


def main(args: list[str] | None = None) -> int:
    """Console-script entry point (``ros2 run geosync_sim_sensor sim_sensor_node``)."""
    return run_node(SimSensorNode, args)
