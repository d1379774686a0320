"""What every geosync node shares: topic names, QoS profiles and the Jazzy ``main`` skeleton.

Topics (all in the node's namespace, so a remap or ``__ns`` moves them together):

==================  ===========================  =========================================
topic               type                         QoS
==================  ===========================  =========================================
``observations``    geosync_msgs/AngularObservation  reliable, volatile, keep last 1000
                                                 (the estimator subscribes keep all)
``tracklets``       geosync_msgs/Tracklet        reliable, volatile, keep last 100
                                                 (the estimator subscribes keep all)
``sensor_sites``    geosync_msgs/SensorSite      reliable, transient local, keep last 100
``orbit_estimates`` geosync_msgs/OrbitEstimate   reliable, transient local, keep last 100
``/diagnostics``    diagnostic_msgs/DiagnosticArray  default (reliable, keep last 10)
==================  ===========================  =========================================
"""

from __future__ import annotations

import functools
import traceback
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from geosync_propagator.core.timescales import set_eop_file

OBSERVATIONS_TOPIC = "observations"
TRACKLETS_TOPIC = "tracklets"
SENSOR_SITES_TOPIC = "sensor_sites"
ORBIT_ESTIMATES_TOPIC = "orbit_estimates"
MANEUVERS_TOPIC = "maneuvers"  # geosync_msgs/ManeuverEvent (estimator), LATCHED_QOS
ASSOCIATIONS_TOPIC = "associations"  # geosync_msgs/Association (association_node)

#: Observations: reliable and deep, so that a burst (bag replay, as fast as possible) is not
#: dropped by a subscriber that is briefly busy.
OBSERVATION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: The estimator's subscription to observations: keep all, so the reader itself never
#: discards a sample it has not taken. That alone does not stop a loss: Fast DDS's keep-all
#: reader caches only ~5,000 untaken samples and then stops acknowledging, and a keep-last
#: writer then overwrites (or exits with) what is unacknowledged. The writers therefore pace
#: themselves on acknowledgements (``geosync_sim_sensor.timed_playback``: every ``ack_batch``
#: messages ``wait_for_all_acked``, history at least ``ack_batch`` deep).
#: (History is not part of QoS matching, so it matches every OBSERVATION_QOS publisher.)
OBSERVATION_KEEP_ALL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Tracklets: as OBSERVATION_QOS, 100 deep (one sample holds a whole track of observations).
#: The estimator subscribes with OBSERVATION_KEEP_ALL_QOS; writers pace themselves on its
#: acknowledgements as for single observations.
TRACKLET_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Latched descriptions (sites, latest estimates): late joiners receive the last
#: ``LATCHED_DEPTH`` of them. A catalogue's estimates must all reach a late joiner (a
#: restarted estimator restores its priors from them; the propagator and the association
#: node serve and correlate every object): 1,040 GEO objects x two state spaces x a few
#: windows, so 8192 (100 kept only the last 100 objects' estimates).
LATCHED_DEPTH = 8192
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LATCHED_DEPTH,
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


def describe_exception(error: BaseException) -> str:
    """``"<Class>: <message> (at <file>:<line> in <function>)"``, naming the raising frame."""
    frames = traceback.extract_tb(error.__traceback__)
    if not frames:
        return f"{type(error).__name__}: {error}"
    last = frames[-1]
    where = f" (at {last.filename}:{last.lineno} in {last.name})"
    return f"{type(error).__name__}: {error}{where}"


_Callback = TypeVar("_Callback", bound=Callable[..., None])


def guarded(callback: _Callback) -> _Callback:
    """Decorate a node's subscription/timer method so that an exception never escapes it.

    The exception is logged on the node's logger as what it is (``describe_exception``,
    then the traceback at debug level) and the callback returns None; the node keeps
    running. Methods stay callable directly (tests, hypothesis), with the same guard.
    Not for service callbacks: they must answer (``success = false`` + message) instead.
    """

    @functools.wraps(callback)
    def wrapper(self: Node, *args: Any) -> None:
        try:
            callback(self, *args)
        except Exception as error:  # noqa: BLE001 - a callback never raises (STYLE.md 2)
            logger = self.get_logger()
            logger.error(f"{callback.__qualname__} failed: {describe_exception(error)}")
            logger.debug("".join(traceback.format_exception(error)))

    return wrapper  # type: ignore[return-value]


def declare_eop_file(node: Node) -> str:
    """Declare the ``eop_file`` parameter and load it (``timescales.set_eop_file``).

    "" (the default) keeps the finals2000A table shipped by astropy-iers-data. A missing,
    unreadable or malformed file raises ``ValueError`` naming the parameter (and, for a
    malformed one, the file and line), which refuses start-up with exit code 2.
    """
    path = declare_checked(node, "eop_file", "", "IERS finals2000A file replacing the "
                           "shipped EOP table ('': the astropy-iers-data table)")
    if path:
        try:
            set_eop_file(path)
        except OSError as error:
            raise ValueError(f"parameter 'eop_file': {path}: {error.strerror}") from None
        except ValueError as error:
            raise ValueError(f"parameter 'eop_file': {error}") from None
    return path


def run_node(
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    executor_factory: Callable[[Node], Executor] | None = None,
) -> int:
    """Initialise rclpy, spin the node made by ``make_node`` and shut down cleanly.

    The Jazzy idiom: SIGINT and SIGTERM make ``spin`` raise ``KeyboardInterrupt`` or
    ``ExternalShutdownException``; both end the process with exit code 0. Only a node whose
    constructor rejects its configuration (``ValueError``, or rclpy's ``ParameterException``
    for a value outside its declared range) is reported as "invalid configuration" and
    exits with code 2; a stop signal while the node is still being built is a clean exit
    (code 0), whatever the constructor raises once the context is gone. An exception that
    escapes a callback later (whatever its class) is
    logged as what it is (``describe_exception`` + traceback) and the node keeps spinning.

    ``executor_factory(node)`` returns the executor to spin the node on (default a
    ``SingleThreadedExecutor``), e.g. a ``MultiThreadedExecutor`` sized by its parameters.
    """
    rclpy.init(args=args)
    logger = rclpy.logging.get_logger("geosync")
    node = None
    try:
        try:
            node = make_node()
        except Exception as error:
            if not rclpy.ok():
                # A stop signal during start-up shut the context down (rclpy's handler), so
                # the constructor's next rcl call failed: a clean stop, not a fault.
                return 0
            if isinstance(error, (ValueError, ParameterException)):
                logger.fatal(f"invalid configuration: {error}")
                return 2
            raise
        executor = (executor_factory(node) if executor_factory is not None
                    else SingleThreadedExecutor())  # fmt: skip
        executor.add_node(node)
        while rclpy.ok():
            try:
                executor.spin()
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as error:  # noqa: BLE001 - log it as what it is, keep running
                logger.error(f"exception in a callback of {node.get_name()!r}: "
                             f"{describe_exception(error)}\n"
                             + "".join(traceback.format_exception(error)))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
