"""The rclpy node through which ``geosync pipeline`` watches its graph (:class:`Supervisor`).

It hears the estimates (``orbit_estimates``, latched), the maneuvers (``maneuvers``,
latched), every node's ``/diagnostics`` and, with the association node in the graph, its
decisions (``associations``) and the relabelled tracklets it forwards (``tracklets``, to
count their observations); it calls the estimators' ``close_nights`` and the propagator's
``predict_ephemeris``, and publishes a ``--catalogue`` on ``orbit_estimates`` (latched).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from geosync_bringup.pipeline_outputs import is_catalogue_entry

ESTIMATOR_STATUS_SUFFIX = ": orbit estimation"
ASSOCIATION_STATUS_SUFFIX = ": association"
#: Estimator diagnostics whose sum is the observations received, where the estimator does
#: not report ``received`` itself (every observation lands in exactly one of them).
RECEIVED_PARTS = ("accepted", "rejected", "skipped_other_shard", "held_for_unknown_site",
                  "unidentified")


class PipelineError(ValueError):
    """The graph could not run (a node refused its parameters, died, or timed out)."""


@dataclass
class FitRecord:
    """One ``OrbitEstimate`` as received, with the wall time it arrived."""

    message: Any
    received: float


class Supervisor:
    """An rclpy node in this process that watches the graph and talks to its services.

    Subscribes to ``orbit_estimates`` and ``maneuvers`` (latched) and ``/diagnostics``;
    clients of every estimator's ``close_nights`` and of ``predict_ephemeris``. With
    ``associate`` also to ``associations`` and ``tracklets`` (keep all). ``catalogue``
    (``OrbitEstimate`` messages) is published latched on ``orbit_estimates`` at once.
    ``context`` is an initialised rclpy context.
    """

    def __init__(self, context: Any, namespaces: list[str], associate: bool = False,
                 catalogue: Sequence[Any] = ()) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        from geosync_msgs.msg import Association, ManeuverEvent, OrbitEstimate, Tracklet
        from geosync_msgs.srv import PredictEphemeris
        from geosync_propagator.propagator_node import PREDICT_SERVICE
        from geosync_propagator.ros_common import (
            ASSOCIATIONS_TOPIC,
            LATCHED_QOS,
            MANEUVERS_TOPIC,
            OBSERVATION_KEEP_ALL_QOS,
            ORBIT_ESTIMATES_TOPIC,
            TRACKLETS_TOPIC,
        )
        from geosync_sim_sensor.timed_playback import PLAYBACK_STATUS_SUFFIX

        self.node = rclpy.create_node("geosync_supervisor", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.estimates: list[FitRecord] = []
        self.maneuvers: list[Any] = []  #: ManeuverEvent messages, as received
        self.associations: list[Any] = []  #: Association messages, as received
        #: relabelled tracklets heard on ``tracklets`` and the observations in them
        self.forwarded = [0, 0]
        #: latest estimator diagnostics by estimator name: (wall time, {key: value})
        self.diagnostics: dict[str, tuple[float, dict[str, str]]] = {}
        #: latest playback report by source node name: (wall time, {key: value})
        self.playback: dict[str, tuple[float, dict[str, str]]] = {}
        #: latest association report by node name: (wall time, {key: value})
        self.association: dict[str, tuple[float, dict[str, str]]] = {}
        self._reports = ((ESTIMATOR_STATUS_SUFFIX, self.diagnostics),
                         (PLAYBACK_STATUS_SUFFIX, self.playback),
                         (ASSOCIATION_STATUS_SUFFIX, self.association))
        self.catalogue = list(catalogue)
        publisher = self.node.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                               LATCHED_QOS)  # fmt: skip
        for entry in self.catalogue:
            publisher.publish(entry)
        self.node.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC, self._on_estimate,
                                      LATCHED_QOS)
        self.node.create_subscription(ManeuverEvent, MANEUVERS_TOPIC, self.maneuvers.append,
                                      LATCHED_QOS)  # fmt: skip
        if associate:
            self.node.create_subscription(Association, ASSOCIATIONS_TOPIC,
                                          self.associations.append, OBSERVATION_KEEP_ALL_QOS)
            self.node.create_subscription(Tracklet, TRACKLETS_TOPIC, self._on_forwarded,
                                          OBSERVATION_KEEP_ALL_QOS)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                      10)
        self.close_clients = {ns: self.node.create_client(Trigger, f"{ns}/close_nights"
                                                          if ns else "close_nights")
                              for ns in namespaces}
        self.predict_client = self.node.create_client(PredictEphemeris, PREDICT_SERVICE)
        self._trigger = Trigger
        self._predict_type = PredictEphemeris

    def _on_estimate(self, msg: Any) -> None:
        if not is_catalogue_entry(msg):
            self.estimates.append(FitRecord(msg, time.monotonic()))

    def _on_forwarded(self, msg: Any) -> None:
        self.forwarded[0] += 1
        self.forwarded[1] += len(msg.observations)

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            for suffix, reports in self._reports:
                if status.name.endswith(suffix):
                    reports[status.name[:-len(suffix)]] = (
                        time.monotonic(), {kv.key: kv.value for kv in status.values})

    def spin_until(self, done: Callable[[], bool], timeout_s: float,
                   check: Callable[[], None] = lambda: None) -> bool:
        """Spin until ``done()`` or the deadline; ``check()`` may raise to abort."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                return False
            check()
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def received(self) -> dict[str, int]:
        """Observations each estimator received (its ``received``, else ``RECEIVED_PARTS``)."""
        return {name: int(values["received"]) if "received" in values
                else sum(int(values.get(k, 0)) for k in RECEIVED_PARTS)
                for name, (_, values) in self.diagnostics.items()}

    def tracklets_received(self) -> dict[str, int]:
        """Tracklet messages each estimator received."""
        return {name: int(values.get("tracklets_received", 0))
                for name, (_, values) in self.diagnostics.items()}

    def call(self, client: Any, request: Any, timeout_s: float) -> tuple[Any, float]:
        """Call a service; return (response, latency in s) or raise PipelineError."""
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise PipelineError(f"service {client.srv_name} is not available")
        started = time.perf_counter()
        future = client.call_async(request)
        if not self.spin_until(future.done, timeout_s):
            raise PipelineError(f"service {client.srv_name} did not answer in {timeout_s} s")
        return future.result(), time.perf_counter() - started

    def close_nights(self, timeout_s: float = 30.0) -> list[str]:
        """Call ``close_nights`` on every estimator; return their messages."""
        messages = []
        for client in self.close_clients.values():
            response, _ = self.call(client, self._trigger.Request(), timeout_s)
            if not response.success:
                raise PipelineError(f"{client.srv_name}: {response.message}")
            messages.append(response.message)
        return messages

    def predict(self, object_id: str, start: Any, stop: Any, step_s: float,
                site_id: str = "", timeout_s: float = 120.0) -> tuple[Any, float]:
        """Call ``predict_ephemeris``; return (response, latency in s)."""
        request = self._predict_type.Request(object_id=object_id, site_id=site_id,
                                             start=start, stop=stop, step=float(step_s))
        return self.call(self.predict_client, request, timeout_s)

    def close(self) -> None:
        """Destroy the node and its executor."""
        self.executor.shutdown()
        self.node.destroy_node()
