"""propagator_node in-process: estimates in, PredictEphemeris out, bad requests refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy
from propagator_support import table1_cartesian
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from geosync_msgs.msg import OrbitEstimate, SensorSite
from geosync_msgs.srv import PredictEphemeris
from geosync_propagator.conversions import stamp_from_epoch
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState, Predictor, PredictorConfig
from geosync_propagator.core.timescales import Epoch
from geosync_propagator.propagator_node import PREDICT_SERVICE, PropagatorNode
from geosync_propagator.ros_common import LATCHED_QOS, ORBIT_ESTIMATES_TOPIC, SENSOR_SITES_TOPIC

EPOCH0 = Epoch.from_utc_iso("2005-07-02T00:00:00Z")
COVARIANCE = np.diag([50.0**2] * 3 + [0.005**2] * 3)
AMOS = Site(math.radians(20.7083), math.radians(-156.2567), 3058.0, "AMOS")
FAST = {"forces": "twobody,gravity4x4,sun,moon", "step": 300.0}


def _estimate() -> OrbitEstimate:
    msg = OrbitEstimate()
    msg.header.stamp = stamp_from_epoch(EPOCH0)
    msg.header.frame_id = "gcrf"
    msg.object_id = "TDRS-8"
    msg.method = "hybrid"
    x = table1_cartesian()
    c = msg.cartesian
    c.position.x, c.position.y, c.position.z = map(float, x[:3])
    c.velocity.x, c.velocity.y, c.velocity.z = map(float, x[3:])
    msg.covariance_cartesian = COVARIANCE.ravel().tolist()
    msg.converged = True
    return msg


def _site() -> SensorSite:
    msg = SensorSite(site_id="AMOS", latitude=AMOS.lat, longitude=AMOS.lon, height=AMOS.h)
    msg.header.frame_id = "earth"
    return msg


class _Graph:
    def __init__(self, context, **parameters):
        overrides = [Parameter(k, value=v) for k, v in {**FAST, **parameters}.items()]
        self.node = PropagatorNode(context=context, parameter_overrides=overrides)
        self.client_node = rclpy.create_node("test_client", context=context)
        self.client = self.client_node.create_client(PredictEphemeris, PREDICT_SERVICE)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client_node)

    def publish_inputs(self):
        est = self.client_node.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC, LATCHED_QOS)
        sites = self.client_node.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        est.publish(_estimate())
        sites.publish(_site())
        self.spin_until(lambda: "TDRS-8" in self.node._orbits and "AMOS" in self.node._sites)

    def spin_until(self, done, timeout_s=20.0):
        import time
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        assert done()

    def call(self, **fields) -> PredictEphemeris.Response:
        request = PredictEphemeris.Request(object_id="TDRS-8", step=3600.0, site_id="AMOS")
        request.start = stamp_from_epoch(EPOCH0 + 3600.0)
        request.stop = stamp_from_epoch(EPOCH0 + 6 * 3600.0)
        for key, value in fields.items():
            setattr(request, key, value)
        future = self.client.call_async(request)
        self.spin_until(future.done, timeout_s=60.0)
        return future.result()


def test_prediction_matches_the_core_and_carries_angles(ros_context):
    graph = _Graph(ros_context)
    graph.publish_inputs()
    response = graph.call()
    assert response.success, response.message
    assert len(response.points) == 6
    epochs = [EPOCH0 + 3600.0 * k for k in range(1, 7)]
    expected = Predictor(PredictorConfig(forces=FAST["forces"], step=FAST["step"])).predict(
        OrbitState(EPOCH0, table1_cartesian(), COVARIANCE), epochs, AMOS)
    for k, point in enumerate(response.points):
        p = point.state.position
        assert np.allclose([p.x, p.y, p.z], expected.states[k][:3], rtol=0, atol=1e-6)
        assert np.allclose(point.covariance, expected.covariances[k].ravel(), rtol=1e-12)
        assert point.has_angles and point.site_id == "AMOS"
        assert point.azimuth == pytest.approx(expected.angles.azimuth[k], abs=1e-12)
        assert 0.0 < point.elevation < math.pi / 2  # TDRS 8 is above the Maui horizon
    # covariance grows along track with time
    assert np.trace(np.reshape(response.points[-1].covariance, (6, 6))[:3, :3]) > np.trace(
        COVARIANCE[:3, :3])


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        ({"object_id": "NOPE"}, "unknown object"),
        ({"site_id": "NOWHERE"}, "unknown site"),
        ({"step": 0.0}, "step must be"),
        ({"step": float("nan")}, "step must be"),
        ({"stop": stamp_from_epoch(EPOCH0)}, "stop is before start"),
        ({"step": 0.001}, "max_points"),
    ],
)
def test_bad_requests_are_refused_with_a_reason(ros_context, fields, reason):
    graph = _Graph(ros_context)
    graph.publish_inputs()
    response = graph.call(**fields)
    assert not response.success
    assert reason in response.message
    assert response.points == []


def test_invalid_parameters_are_rejected_at_start_up(ros_context):
    with pytest.raises(ValueError, match="unknown force-model token"):
        _Graph(ros_context, forces="twobody,warp")
    with pytest.raises(ValueError, match="model"):
        _Graph(ros_context, model="epicycles")
