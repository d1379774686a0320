"""A real in-process ``EstimatorNode`` for the handler property tests, and its diagnostics.

The node is shard 0 of 2 (so some objects are another node's), fits with two-body forces
and few iterations (closed nights are fitted meanwhile by its worker), and knows the site
``message_strategies.KNOWN_SITE``; a listener node receives its ``/diagnostics`` over DDS.

``NETWORK_SCENARIO``: the small network of the fixed-window tests (a scenario dict).
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_processes import spin_until

from geosync_estimator.estimator_node import DIAGNOSTICS_TOPIC, EstimatorNode
from geosync_msgs.msg import SensorSite

from .message_strategies import KNOWN_SITE

#: TDRS 8 and two neighbours (3 and 8 deg east, one at 5 deg inclination), two-body, three
#: days, seen around the clock by AMOS at night and by a daylight sensor 60 km away (Sun limit
#: 90 deg): no 3 h silence ever separates two nights.
NETWORK_SCENARIO = {
    "objects": [{"id": "TDRS-8", "forces": "twobody"},
                {"id": "EAST-3", "forces": "twobody", "mean_anomaly_deg": 15.5343},
                {"id": "EAST-8", "forces": "twobody", "mean_anomaly_deg": 20.5343,
                 "i_deg": 5.0}],
    "sites": [{"id": "AMOS"},
              {"id": "MKO-DAY", "latitude_deg": 19.8206, "longitude_deg": -155.4681,
               "height_m": 4205.0, "sun_altitude_limit_deg": 90.0}],
    "schedule": {"nights": 3, "cadence_s": 900.0},
    "noise": {"seed": 7},
}  # fmt: skip


class EstimatorHarness:
    """The estimator (shard 0 of 2) and a listener of its ``/diagnostics``."""

    def __init__(self, context) -> None:
        overrides = [Parameter("shard_count", value=2), Parameter("nights_per_window", value=1),
                     Parameter("forces", value="twobody"), Parameter("max_iterations", value=3),
                     Parameter("max_pending_fits", value=2), Parameter("site_grace", value=0.2),
                     Parameter("diagnostics_period", value=3600.0)]  # fmt: skip
        self.node = EstimatorNode(context=context, parameter_overrides=overrides)
        self.listener = Node("diagnostics_listener", context=context)
        self.reports: list[DiagnosticArray] = []
        self.listener.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                          self.reports.append, 10)  # fmt: skip
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.listener)
        self.fed = 0  # observations fed, alone or in tracklets
        self.node._on_site(SensorSite(site_id=KNOWN_SITE, latitude=math.radians(20.7),
                                      longitude=math.radians(-156.3), height=3058.0))

    def diagnostics(self) -> dict[str, str]:
        """Publish the node's report now (its timer's callback) and return it as received."""
        self.reports.clear()
        self.node._publish_diagnostics()
        # generous: DDS delivery within one process takes milliseconds, the machine is loaded
        assert spin_until(self.executor, lambda: bool(self.reports), timeout_s=30.0)
        return {kv.key: kv.value for kv in self.reports[-1].status[0].values}

    def close(self) -> None:
        """Stop the listener's executor and destroy both nodes."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.listener.destroy_node()
