"""What every geosync node shares: topic names, QoS profiles and the Jazzy ``main`` skeleton.

Topics (all in the node's namespace, so a remap or ``__ns`` moves them together):

==================  ===========================  =========================================
topic               type                         QoS
==================  ===========================  =========================================
``observations``    geosync_msgs/AngularObservation  reliable, volatile, keep last 1000
                                                 (the estimator subscribes keep all)
``sensor_sites``    geosync_msgs/SensorSite      reliable, transient local, keep last 100
``orbit_estimates`` geosync_msgs/OrbitEstimate   reliable, transient local, keep last 100
``/diagnostics``    diagnostic_msgs/DiagnosticArray  default (reliable, keep last 10)
==================  ===========================  =========================================
"""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

OBSERVATIONS_TOPIC = "observations"
SENSOR_SITES_TOPIC = "sensor_sites"
ORBIT_ESTIMATES_TOPIC = "orbit_estimates"

#: Observations: reliable and deep, so that a burst (bag replay, as fast as possible) is not
#: dropped by a subscriber that is briefly busy.
OBSERVATION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: The estimator's subscription to observations: keep all. A keep-last reader that falls more
#: than its depth behind a burst (``rate: 0`` with > 1000 queued messages) loses the oldest
#: ones even over a reliable connection; a keep-all reader makes the writer wait instead.
#: (History is not part of QoS matching, so it matches every OBSERVATION_QOS publisher.)
OBSERVATION_KEEP_ALL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Latched descriptions (sites, latest estimates): late joiners receive the last ones.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def declare_checked(
    node: Node,
    name: str,
    default: object,
    description: str,
    floating: tuple[float, float] | None = None,
    integer: tuple[int, int] | None = None,
) -> object:
    """Declare ``name`` with a descriptor (and an optional range); return its value.

    A value outside the range, or of the wrong type, from a params file or ``-p`` raises
    ``ValueError`` naming the parameter, which ``run_node`` reports as a start-up failure.
    """
    descriptor = ParameterDescriptor(description=description)
    if floating is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=floating[0], to_value=floating[1])]
    if integer is not None:
        descriptor.integer_range = [
            IntegerRange(from_value=integer[0], to_value=integer[1], step=1)]
    try:
        return node.declare_parameter(name, default, descriptor).value
    except Exception as error:  # noqa: BLE001 - rclpy raises several types for a bad value
        raise ValueError(f"parameter {name!r}: {error}") from None


def run_node(
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    executor_factory: Callable[[], Executor] = SingleThreadedExecutor,
) -> int:
    """Initialise rclpy, spin the node made by ``make_node`` and shut down cleanly.

    The Jazzy idiom: SIGINT and SIGTERM make ``spin`` raise ``KeyboardInterrupt`` or
    ``ExternalShutdownException``; both end the process with exit code 0. A node whose
    constructor rejects its parameters (``ValueError``, or rclpy's ``ParameterException``
    for a value outside its declared range) is reported and exits with code 2.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = executor_factory()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as error:
        rclpy.logging.get_logger("geosync").fatal(f"invalid configuration: {error}")
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
