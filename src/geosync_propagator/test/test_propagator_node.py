"""propagator_node in-process: estimates in, PredictEphemeris out, bad requests refused."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import rclpy
from propagator_graph import AMOS, COVARIANCE, EPOCH0, estimate_msg, site_msg
from propagator_support import table1_cartesian
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from geosync_msgs.msg import OrbitEstimate, SensorSite
from geosync_msgs.srv import PredictEphemeris
from geosync_propagator.conversions import epoch_from_stamp, stamp_from_epoch
from geosync_propagator.core.prediction import (
    OrbitState,
    Predictor,
    PredictorConfig,
    checked_covariance,
)
from geosync_propagator.core.timescales import Epoch
from geosync_propagator.propagator_node import PREDICT_SERVICE, PropagatorNode
from geosync_propagator.ros_common import LATCHED_QOS, ORBIT_ESTIMATES_TOPIC, SENSOR_SITES_TOPIC

FAST = {"forces": "twobody,gravity4x4,sun,moon", "step": 300.0}
# s: an Epoch is a two-part Julian date, each part rounded to eps of a day (1.9e-11 s); an
# epoch + seconds and a difference of two epochs each round <= twice: 4 eps days.
TIME_TOL = 4 * np.finfo(np.float64).eps * 86_400.0


def _served_epochs() -> tuple[Epoch, list[Epoch]]:
    """The estimate epoch and the epochs of ``_Graph.call()``'s points as the node sees them.

    Both come through stamps (``epoch_from_stamp``) and the points are ``start + k step``:
    built the same way, the prediction here is the node's computation on the same inputs
    (the state and covariance travel as float64, unchanged), so it matches bit for bit.
    ``EPOCH0 + 3600 k`` instead would differ by up to 4 eps days (TIME_TOL) per epoch.
    """
    orbit_epoch = epoch_from_stamp(stamp_from_epoch(EPOCH0))
    start = epoch_from_stamp(stamp_from_epoch(EPOCH0 + 3600.0))
    return orbit_epoch, [start + 3600.0 * k for k in range(6)]


class _Graph:
    def __init__(self, context, **parameters):
        overrides = [Parameter(k, value=v) for k, v in {**FAST, **parameters}.items()]
        self.node = PropagatorNode(context=context, parameter_overrides=overrides)
        self.client_node = rclpy.create_node("test_client", context=context)
        self.client = self.client_node.create_client(PredictEphemeris, PREDICT_SERVICE)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client_node)

        self.estimates = self.client_node.create_publisher(OrbitEstimate,
                                                           ORBIT_ESTIMATES_TOPIC, LATCHED_QOS)

    def publish_inputs(self):
        sites = self.client_node.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        self.estimates.publish(estimate_msg())
        sites.publish(site_msg())
        self.spin_until(lambda: "TDRS-8" in self.node._orbits and "AMOS" in self.node._sites)

    def publish_estimate(self, estimate: OrbitEstimate) -> None:
        """Publish one estimate and spin until the node has counted it (whatever outcome)."""
        before = sum(v for k, v in self.node.counts.items() if k.startswith("estimates_"))
        self.estimates.publish(estimate)
        self.spin_until(lambda: sum(v for k, v in self.node.counts.items()
                                    if k.startswith("estimates_")) > before)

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


@pytest.fixture
def make_graph(ros_context):
    """Build _Graphs in the test's context; destroy their nodes afterwards.

    Destroying matters: a node left alive keeps its DDS participant after the context is
    shut down, and a later test (which may get the same ROS domain id back) would receive
    its latched estimates and sites.
    """
    nodes = []

    def make(**parameters) -> _Graph:
        graph = _Graph(ros_context, **parameters)
        nodes.extend([graph.node, graph.client_node])
        return graph

    make.context = ros_context
    make.nodes = nodes
    yield make
    for node in nodes:
        node.destroy_node()


def test_prediction_matches_the_core_and_carries_angles(make_graph):
    graph = make_graph()
    graph.publish_inputs()
    response = graph.call()
    assert response.success, response.message
    assert len(response.points) == 6
    assert abs(epoch_from_stamp(response.estimate_epoch) - EPOCH0) <= TIME_TOL
    assert response.estimate_age == pytest.approx(3600.0, abs=TIME_TOL)  # start - epoch
    assert not response.stale and response.stale_reason == ""
    orbit_epoch, epochs = _served_epochs()
    expected = Predictor(PredictorConfig(forces=FAST["forces"], step=FAST["step"])).predict(
        OrbitState(orbit_epoch, table1_cartesian(), COVARIANCE), epochs, AMOS)
    for k, point in enumerate(response.points):
        # the same computation on the same inputs (_served_epochs): the same bits
        p = point.state.position
        assert [p.x, p.y, p.z] == expected.states[k][:3].tolist()
        assert list(point.covariance) == expected.covariances[k].ravel().tolist()
        assert point.has_angles and point.site_id == "AMOS"
        assert point.azimuth == expected.angles.azimuth[k]
        assert point.elevation == expected.angles.elevation[k]
        assert [point.sigma_azimuth, point.sigma_elevation] == expected.angle_sigmas[k].tolist()
        assert point.sigma_azimuth > 0.0 and point.sigma_elevation > 0.0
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
        ({"start": stamp_from_epoch(EPOCH0 + 31 * 86_400.0),
          "stop": stamp_from_epoch(EPOCH0 + 31 * 86_400.0)}, "max_span"),
        ({"start": stamp_from_epoch(EPOCH0 - 31 * 86_400.0)}, "max_span"),
        ({"radec_frame": "itrf"}, "unknown radec_frame"),
        ({"radec_frame": "GCRF"}, "unknown radec_frame"),  # frame ids are lower case
        ({"radec_frame": "gcrf", "reduction": "topocentric"}, "reduction must be one of"),
        ({"radec_frame": "gcrf", "site_id": ""}, "needs a site_id"),
        ({"reduction": "apparent"}, "without radec_frame"),
    ],
)
def test_bad_requests_are_refused_with_a_reason(make_graph, fields, reason):
    graph = make_graph()
    graph.publish_inputs()
    response = graph.call(**fields)
    assert not response.success
    assert reason in response.message
    assert response.points == []


@pytest.mark.parametrize(("frame_id", "reduction", "frame", "expected_reduction"), [
    ("gcrf", "", "GCRF", "astrometric"), ("eme2000", "apparent", "EME2000", "apparent")])
def test_radec_is_predicted_with_its_frame_reduction_and_sigmas(
        make_graph, frame_id, reduction, frame, expected_reduction):
    graph = make_graph()
    graph.publish_inputs()
    response = graph.call(radec_frame=frame_id, reduction=reduction)
    assert response.success, response.message
    orbit_epoch, epochs = _served_epochs()
    expected = Predictor(PredictorConfig(forces=FAST["forces"], step=FAST["step"])).predict(
        OrbitState(orbit_epoch, table1_cartesian(), COVARIANCE), epochs, AMOS,
        (expected_reduction, frame))
    assert len(response.points) == len(epochs)
    for k, point in enumerate(response.points):
        assert point.has_radec and point.has_angles
        # the same computation on the same inputs (_served_epochs): the same bits
        assert point.right_ascension == expected.radec.right_ascension[k]
        assert point.declination == expected.radec.declination[k]
        assert ([point.sigma_right_ascension, point.sigma_declination]
                == expected.radec_sigmas[k].tolist())  # fmt: skip
        assert point.sigma_right_ascension > 0.0 and point.sigma_declination > 0.0
    assert not any(p.has_radec for p in graph.call().points)  # "" radec_frame: none


@pytest.mark.parametrize("product", [0.0, 0.15])  # m^2/kg: 0 (older estimator) and ~3x TDRS 8
def test_the_estimates_own_srp_product_is_used(make_graph, product):
    forces = FAST["forces"] + ",srp"
    graph = make_graph(forces=forces)
    estimate = estimate_msg()
    estimate.srp_cr_area_to_mass = product
    graph.publish_inputs()  # the site and an estimate without the product
    graph.publish_estimate(estimate)  # the same epoch: replaces it
    response = graph.call()
    assert response.success, response.message
    orbit_epoch, epochs = _served_epochs()
    config = PredictorConfig(forces=forces, step=FAST["step"])
    # the product as the configured C_r (cr A / m = product), or the configured one for 0
    cr = product * config.mass / config.area if product > 0.0 else config.cr
    expected = Predictor(replace(config, cr=cr)).predict(
        OrbitState(orbit_epoch, table1_cartesian(), COVARIANCE), epochs, AMOS)
    default = Predictor(config).predict(
        OrbitState(orbit_epoch, table1_cartesian(), COVARIANCE), epochs, AMOS)
    for k, point in enumerate(response.points):
        # the same computation on the same inputs (_served_epochs): the same bits
        p = point.state.position
        assert [p.x, p.y, p.z] == expected.states[k][:3].tolist()
        assert point.azimuth == expected.angles.azimuth[k]
    # 0.15 m^2/kg is 0.098 more than the configured 0.052: 4.5e-7 m/s^2 more SRP, 0.5 a t^2
    # = 2.9 m after the first hour (far above the round-off of the bit-equal comparison)
    moved = np.abs(expected.states[:, :3] - default.states[:, :3]).max()
    assert (moved > 1.0) == (product > 0.0)


def test_invalid_parameters_are_rejected_at_start_up(make_graph):
    with pytest.raises(ValueError, match="unknown force-model token"):
        make_graph(forces="twobody,warp")
    with pytest.raises(ValueError, match="model"):
        make_graph(model="epicycles")


def test_newest_epoch_is_served_and_an_older_arrival_does_not_replace_it(make_graph):
    graph = make_graph()
    graph.publish_inputs()
    newer = EPOCH0 + 86_400.0
    graph.publish_estimate(estimate_msg(newer))
    graph.publish_estimate(estimate_msg(EPOCH0))  # e.g. a replayed latch or another shard
    assert graph.node.counts["estimates_older"] == 1, graph.node.counts
    response = graph.call()  # starts at EPOCH0 + 1 h: predicting backwards from the newer
    assert response.success, response.message
    assert abs(epoch_from_stamp(response.estimate_epoch) - newer) <= TIME_TOL
    assert response.estimate_age == pytest.approx(3600.0 - 86_400.0, abs=TIME_TOL)  # < 0


def test_a_newer_non_converged_estimate_makes_the_answer_stale(make_graph):
    graph = make_graph()
    graph.publish_inputs()
    graph.publish_estimate(estimate_msg(EPOCH0 - 86_400.0, converged=False))  # older: not stale
    assert not graph.call().stale
    graph.publish_estimate(estimate_msg(EPOCH0 + 86_400.0, converged=False))
    response = graph.call()
    assert response.success, response.message
    assert abs(epoch_from_stamp(response.estimate_epoch) - EPOCH0) <= TIME_TOL  # converged
    assert response.stale
    assert "STATUS_DIVERGED" in response.stale_reason
    assert "residual RMS grew" in response.stale_reason
    graph.publish_estimate(estimate_msg(EPOCH0 + 2 * 86_400.0))  # a newer converged one clears it
    response = graph.call()
    assert response.success and not response.stale and response.stale_reason == ""


def test_only_failures_known_is_refused_with_the_failure(make_graph):
    graph = make_graph()
    graph.publish_inputs()
    graph.publish_estimate(estimate_msg(converged=False, object_id="LOST"))
    response = graph.call(object_id="LOST")
    assert not response.success
    assert "no converged estimate of 'LOST'" in response.message
    assert "residual RMS grew" in response.message


def test_a_propagator_started_after_the_estimate_reads_the_latched_one(make_graph):
    publisher_node = rclpy.create_node("early_estimator", context=make_graph.context)
    make_graph.nodes.append(publisher_node)
    publisher = publisher_node.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                                LATCHED_QOS)
    publisher.publish(estimate_msg())
    graph = make_graph()  # created after the publication
    graph.executor.add_node(publisher_node)
    graph.spin_until(lambda: "TDRS-8" in graph.node._orbits)
    response = graph.call(site_id="")
    assert response.success, response.message
    assert not response.points[0].has_angles


@pytest.mark.parametrize(
    ("covariance", "reason"),
    [
        (np.diag([1.0, -1.0, 1.0, 1.0, 1.0, 1.0]), "non-positive variance"),
        (COVARIANCE + np.diag([0.0] * 5 + [math.nan]), "36 finite values"),
        (np.block([[np.ones((3, 3)) + np.eye(3) * 1e-3, np.zeros((3, 3))],
                   [np.full((3, 3), 0.5), np.eye(3)]]), "not symmetric"),
        (np.eye(6) + np.diag([0.9] * 5, 1) + np.diag([0.9] * 5, -1), "positive semi-definite"),
    ],
)
def test_invalid_estimates_are_rejected_and_counted(make_graph, covariance, reason):
    graph = make_graph()
    graph.publish_inputs()
    graph.publish_estimate(estimate_msg(EPOCH0 + 86_400.0, covariance=covariance))
    assert graph.node.counts["estimates_rejected"] == 1
    assert abs(epoch_from_stamp(graph.call().estimate_epoch) - EPOCH0) <= TIME_TOL  # valid
    with pytest.raises(ValueError, match=reason):
        checked_covariance(np.asarray(covariance).ravel())


def test_a_covariance_of_the_wrong_size_is_refused():
    with pytest.raises(ValueError, match="36 finite values"):
        checked_covariance([1.0, 2.0, 2.0, 1.0])


def test_an_all_zero_covariance_means_unknown(make_graph):
    graph = make_graph()
    graph.publish_inputs()
    graph.publish_estimate(estimate_msg(EPOCH0 + 60.0, covariance=np.zeros((6, 6))))
    response = graph.call()
    assert response.success, response.message
    point = response.points[0]
    assert not any(point.covariance)
    assert point.has_angles and point.sigma_azimuth == 0.0 and point.sigma_elevation == 0.0


@pytest.mark.parametrize("steps", [1, 6, 143])
def test_a_span_of_whole_steps_ends_on_stop(make_graph, steps):
    """k steps give k + 1 points whatever the float noise of the epoch difference."""
    graph = make_graph()
    graph.publish_inputs()
    start = EPOCH0 + 3600.0
    response = graph.call(start=stamp_from_epoch(start),
                          stop=stamp_from_epoch(start + steps * 600.0), step=600.0)
    assert response.success, response.message
    assert len(response.points) == steps + 1


def test_a_request_beyond_max_concurrent_requests_is_refused_as_busy(make_graph):
    graph = make_graph(max_concurrent_requests=1)
    graph.publish_inputs()
    assert graph.node._slots.acquire(blocking=False)  # as a running prediction holds it
    try:
        response = graph.call()
    finally:
        graph.node._slots.release()
    assert not response.success and response.message.startswith("busy")
    assert graph.node.counts["requests_busy"] == 1
    assert graph.call().success  # the slot is free again
