"""estimator_node in fixed-window mode over real DDS: a small network, batches, a restart.

Three GEO objects seen around the clock by AMOS at night and a daylight sensor 60 km away
(no 3 h silence ever ends a night), published to a real in-process ``EstimatorNode`` from a
peer node. The node cuts daily windows, fits every window closed at a boundary as one batch
(here over two worker processes) and publishes each object's estimate at that boundary.
Restarted on the same ``state_dir`` in the middle of the stream, it makes the same windows.
"""

from __future__ import annotations

import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from helpers.estimator_harness import NETWORK_SCENARIO
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from geosync_estimator.estimator_node import CLOSE_NIGHTS_SERVICE, DIAGNOSTICS_TOPIC, EstimatorNode
from geosync_msgs.msg import AngularObservation, OrbitEstimate, SensorSite
from geosync_propagator.conversions import epoch_from_stamp
from geosync_propagator.core.timescales import Epoch
from geosync_propagator.ros_common import (
    LATCHED_QOS,
    OBSERVATION_QOS,
    OBSERVATIONS_TOPIC,
    ORBIT_ESTIMATES_TOPIC,
    SENSOR_SITES_TOPIC,
)
from geosync_sim_sensor.conversions import observation_to_msg, site_to_msg
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

FIXED = {"forces": "twobody", "window_mode": "fixed", "close_latency": 0.0,
         "max_pending_fits": 64, "diagnostics_period": 0.2}  # fmt: skip
#: The scenario starts 2005-07-02T00:00 UTC; windows close at the next three UTC midnights.
#: Boundaries are SI days after 2000-01-01T00:00 UTC and no leap second was inserted between
#: then and 2005-12-31, so they are UTC midnights exactly.
BOUNDARIES = [Epoch.from_utc_iso(f"2005-07-0{d}T00:00:00Z") for d in (3, 4, 5)]
#: s, an estimate's stamp is the boundary to the 1 ns stamp resolution.
STAMP_S = 1e-9
#: s (wall): a batch of three two-body windows takes seconds; generous for a loaded machine.
FIT_TIMEOUT_S = 300.0


class _Network:
    """The estimator and a peer publishing the network's sites and observations."""

    def __init__(self, context, sim, **parameters) -> None:
        overrides = [Parameter(k, value=v) for k, v in {**FIXED, **parameters}.items()]
        self.node = EstimatorNode(context=context, parameter_overrides=overrides)
        self.peer = rclpy.create_node("network_peer", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.observations = self.peer.create_publisher(AngularObservation, OBSERVATIONS_TOPIC,
                                                       OBSERVATION_QOS)  # fmt: skip
        self.estimates: list[OrbitEstimate] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.peer.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                      self.estimates.append, LATCHED_QOS)  # fmt: skip
        self.peer.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                      self.diagnostics.append, 10)  # fmt: skip
        self.sites = self.peer.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        for s in sim.sites:
            self.sites.publish(site_to_msg(s))
        self.spin_until(lambda: len(self.node._store.sites) == len(sim.sites)
                        and self.observations.get_subscription_count() > 0)  # fmt: skip

    def spin_until(self, done, timeout_s=60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        assert done(), self.values()

    def values(self) -> dict[str, str]:
        if not self.diagnostics:
            return {}
        return {kv.key: kv.value for kv in self.diagnostics[-1].status[0].values}

    def publish(self, sim, observations) -> None:
        """Publish ``observations`` (simulator records) and wait until all were received."""
        start = self.node._received
        for o in observations:
            self.observations.publish(observation_to_msg(o))
        self.spin_until(lambda: self.node._received == start + len(observations))

    def close_nights(self) -> str:
        future = self.peer.create_client(Trigger, CLOSE_NIGHTS_SERVICE).call_async(
            Trigger.Request())
        self.spin_until(future.done)
        return future.result().message

    def close(self) -> None:
        self.node.destroy_node()
        self.peer.destroy_node()


@pytest.fixture(scope="module")
def network_sim():
    return simulate(scenario_from_dict(NETWORK_SCENARIO))


def _windows(estimates) -> list[tuple[str, int]]:
    """(object, boundary index) of every estimate, checking it is converged at a boundary."""
    keys = []
    for e in estimates:
        assert e.converged, e.message
        stamp = epoch_from_stamp(e.header.stamp)
        (index,) = [k for k, b in enumerate(BOUNDARIES) if abs(stamp - b) <= STAMP_S]
        keys.append((e.object_id, index))
    return sorted(keys)


@pytest.mark.slow
def test_a_network_is_estimated_per_fixed_window_in_batches(ros_context, network_sim):
    graph = _Network(ros_context, network_sim, workers=2)
    try:
        graph.publish(network_sim, network_sim.observations)
        # the stamps of day 2 closed boundaries 0 and 1 (as a rate-0 replay does)
        graph.spin_until(lambda: len(graph.estimates) == 6, FIT_TIMEOUT_S)
        assert "3 window(s)" in graph.close_nights()  # the last day
        graph.spin_until(lambda: len(graph.estimates) == 9, FIT_TIMEOUT_S)
        graph.diagnostics.clear()
        graph.spin_until(lambda: graph.values().get("fits_run") == "9")
        values = graph.values()
    finally:
        graph.close()
    ids = sorted(o["id"] for o in NETWORK_SCENARIO["objects"])
    assert _windows(graph.estimates) == sorted((i, k) for i in ids for k in range(3))
    # windows closed at one boundary are fitted together: three batches of three (the
    # windows of boundaries 0 and 1 may share one when both closed before it started)
    assert values["batches"] in ("2", "3") and values["fits_converged"] == "9", values
    assert values["worker_errors"] == values["callback_errors"] == "0"
    later = [e for e in graph.estimates if epoch_from_stamp(e.header.stamp) > BOUNDARIES[1]]
    assert all(e.initial_guess == "previous estimate" and e.apriori_weighted for e in later)


@pytest.mark.slow
def test_a_restarted_node_makes_the_same_fixed_windows(ros_context, network_sim, tmp_path):
    observations = network_sim.observations
    half = len(observations) // 2  # inside day 1: boundary 0 closed, boundary 1 open
    graph = _Network(ros_context, network_sim, state_dir=str(tmp_path))
    try:
        graph.publish(network_sim, observations[:half])
        graph.spin_until(lambda: graph.node._committed == half
                         and len(graph.estimates) == 3, FIT_TIMEOUT_S)  # fmt: skip
        first = list(graph.estimates)
    finally:
        graph.close()  # the durable state is committed; the suite test kills instead
    graph = _Network(ros_context, network_sim, state_dir=str(tmp_path))
    try:
        assert graph.node._restored > 0
        assert graph.node._store.closed_boundary is not None
        graph.publish(network_sim, observations[half:])
        graph.close_nights()
        graph.spin_until(lambda: len(graph.estimates) == 6, FIT_TIMEOUT_S)
        graph.diagnostics.clear()
        graph.spin_until(lambda: bool(graph.values()))
        values = graph.values()
    finally:
        graph.close()
    assert values["accepted"] == str(len(observations) - half), values
    assert values["rejected"] == "0" and values["late_into_closed"] == "0"
    # boundary 0 before the stop, 1 and 2 after it: every window exactly once, and the
    # restarted node starts from the estimates the first one stored
    assert _windows(first) == sorted((o["id"], 0) for o in NETWORK_SCENARIO["objects"])
    assert _windows(first + graph.estimates) == sorted(
        (o["id"], k) for o in NETWORK_SCENARIO["objects"] for k in range(3))  # fmt: skip
    assert all(e.initial_guess == "previous estimate" for e in graph.estimates)
