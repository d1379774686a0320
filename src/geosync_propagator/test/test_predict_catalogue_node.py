"""propagator_node's PredictCatalogue over real DDS: estimates and sites in, the catalogue's
angles, rates, covariances and visibility out; bad requests refused with a reason."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import rclpy
from propagator_graph import AMOS, COVARIANCE, EPOCH0, estimate_msg, site_msg
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter

from geosync_msgs.msg import OrbitEstimate, SensorSite
from geosync_msgs.srv import PredictCatalogue
from geosync_propagator.conversions import epoch_from_stamp, stamp_from_epoch
from geosync_propagator.core.catalogue_prediction import CatalogueConfig, predict_catalogue
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.propagator_node import CATALOGUE_SERVICE, PropagatorNode
from geosync_propagator.ros_common import LATCHED_QOS, ORBIT_ESTIMATES_TOPIC, SENSOR_SITES_TOPIC

FORCES = "twobody,gravity4x4,sun,moon"
OBJECTS = {"TDRS-8": EPOCH0, "TDRS-8-EARLY": EPOCH0 + -1800.0}


class _Graph:
    def __init__(self, context, **parameters):
        overrides = [Parameter(k, value=v) for k, v in {"forces": FORCES, **parameters}.items()]
        self.node = PropagatorNode(context=context, parameter_overrides=overrides)
        self.client_node = rclpy.create_node("catalogue_client", context=context)
        self.client = self.client_node.create_client(PredictCatalogue, CATALOGUE_SERVICE)
        self.executor = MultiThreadedExecutor(num_threads=4, context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client_node)
        self.estimates = self.client_node.create_publisher(
            OrbitEstimate, ORBIT_ESTIMATES_TOPIC, LATCHED_QOS
        )
        self.sites = self.client_node.create_publisher(SensorSite, SENSOR_SITES_TOPIC,
                                                       LATCHED_QOS)  # fmt: skip

    def spin_until(self, done, timeout_s=60.0):
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        assert done()

    def publish_inputs(self):
        for name, epoch in OBJECTS.items():
            self.estimates.publish(estimate_msg(epoch, object_id=name))
        self.sites.publish(site_msg())
        self.spin_until(lambda: set(OBJECTS) <= set(self.node._orbits)
                        and "AMOS" in self.node._sites)  # fmt: skip

    def call(self, **fields) -> PredictCatalogue.Response:
        request = PredictCatalogue.Request(site_id="AMOS", step=900.0)
        request.start = stamp_from_epoch(EPOCH0 + 3600.0)
        request.stop = stamp_from_epoch(EPOCH0 + 6 * 3600.0)
        for key, value in fields.items():
            setattr(request, key, value)
        future = self.client.call_async(request)
        self.spin_until(future.done, timeout_s=120.0)
        return future.result()


@pytest.fixture
def graph(ros_context):
    g = _Graph(ros_context)
    yield g
    g.node.destroy_node()
    g.client_node.destroy_node()


def _expected(names, **kwargs):
    """The core's answer on the node's inputs: epochs through stamps, as the node sees them."""
    orbits = [OrbitState(epoch_from_stamp(stamp_from_epoch(OBJECTS[n])),
                         np.array(_state(estimate_msg())), COVARIANCE) for n in names]  # fmt: skip
    start = epoch_from_stamp(stamp_from_epoch(EPOCH0 + 3600.0))
    return predict_catalogue(
        orbits, AMOS, start, 900.0, 21, config=CatalogueConfig(forces=FORCES), **kwargs
    )


def _state(msg: OrbitEstimate) -> list[float]:
    c = msg.cartesian
    return [c.position.x, c.position.y, c.position.z, c.velocity.x, c.velocity.y, c.velocity.z]


def test_every_object_is_predicted_as_the_core_does(graph):
    graph.publish_inputs()
    response = graph.call(min_elevation=0.1)
    assert response.success, response.message
    names = sorted(OBJECTS)
    assert list(response.object_ids) == names
    assert len(response.times) == 21
    expected = _expected(names, min_elevation=0.1)
    # the same computation on the same inputs: the same bits
    assert list(response.angle_1) == expected.angles[..., 0].ravel().tolist()
    assert list(response.angle_2) == expected.angles[..., 1].ravel().tolist()
    assert list(response.rate_1) == expected.rates[..., 0].ravel().tolist()
    assert list(response.rate_2) == expected.rates[..., 1].ravel().tolist()
    assert list(response.range) == expected.range.ravel().tolist()
    assert list(response.covariance) == expected.covariance.ravel().tolist()
    assert list(response.visible) == expected.visible.ravel().tolist()
    assert list(response.has_covariance) == [True, True]
    assert list(response.stale) == [False, False]
    ages = [3600.0 - (OBJECTS[n] - EPOCH0) for n in names]
    assert np.allclose(response.estimate_ages, ages, rtol=0.0, atol=1e-6)
    assert 0.0 < response.angle_2[0] < math.pi / 2  # TDRS 8 is above the Maui horizon
    assert all(response.visible)


def test_radec_at_a_site_given_in_the_request(graph):
    graph.publish_inputs()
    response = graph.call(object_ids=["TDRS-8"], site_id="", site=site_msg(),
                          angle_type="RADEC", frame="eme2000")  # fmt: skip
    assert response.success, response.message
    expected = _expected(["TDRS-8"], angle_type="RADEC", frame="EME2000")
    assert list(response.angle_1) == expected.angles[..., 0].ravel().tolist()
    assert list(response.covariance) == expected.covariance.ravel().tolist()


def test_a_newer_non_converged_estimate_makes_its_object_stale(graph):
    graph.publish_inputs()
    graph.estimates.publish(estimate_msg(EPOCH0 + 600.0, converged=False, object_id="TDRS-8"))
    graph.spin_until(lambda: "TDRS-8" in graph.node._failures)
    response = graph.call()
    assert response.success, response.message
    assert list(response.stale) == [True, False]  # sorted: TDRS-8, TDRS-8-EARLY
    assert "residual RMS grew" in response.stale_reasons[0] and response.stale_reasons[1] == ""


@pytest.mark.parametrize(("fields", "reason"), [
    ({"object_ids": ["TDRS-8", "NOPE"]}, "'NOPE'"),
    ({"site_id": "NOWHERE"}, "unknown site 'NOWHERE'"),
    ({"site_id": ""}, "name a site"),
    ({"frame": "gcrf"}, "frame is for RADEC only"),
    ({"angle_type": "XYZ"}, "angle_type"),
    ({"angle_type": "RADEC", "frame": "itrf"}, "unknown frame"),
    ({"reduction": "bogus"}, "bogus"),
    ({"step": 0.0}, "step"),
    ({"min_elevation": 3.0}, "min_elevation"),
    ({"stop": stamp_from_epoch(EPOCH0)}, "stop is before start"),
    ({"step": 0.01}, "max_catalogue_points"),
])  # fmt: skip
def test_bad_requests_are_refused_with_a_reason(graph, fields, reason):
    graph.publish_inputs()
    response = graph.call(**fields)
    assert not response.success
    assert reason in response.message, response.message
    assert len(response.angle_1) == 0
    assert graph.node.counts["requests_refused"] == 1


def test_span_and_point_caps(ros_context):
    g = _Graph(ros_context, max_catalogue_points=41, max_span=7200.0)
    try:
        g.publish_inputs()
        assert "max_catalogue_points is 41" in g.call().message  # 2 x 21 points
        response = g.call(object_ids=["TDRS-8"], stop=stamp_from_epoch(EPOCH0 + 3600.0))
        assert response.success, response.message  # 1 point, 1 h from the epoch
        response = g.call(object_ids=["TDRS-8"], start=stamp_from_epoch(EPOCH0 + 9000.0),
                          stop=stamp_from_epoch(EPOCH0 + 9000.0))  # fmt: skip
        assert not response.success and "max_span is 7200" in response.message
    finally:
        g.node.destroy_node()
        g.client_node.destroy_node()
