"""Every geosync message and the service cross two processes through real DDS intact."""

from __future__ import annotations

import rclpy
from helpers.samples import SAMPLES, assert_equal_messages, predict_request, predict_response
from rclpy.executors import SingleThreadedExecutor
from ros_processes import spin_until, start_helper

from geosync_msgs.srv import PredictEphemeris
from geosync_propagator.ros_common import LATCHED_QOS


def test_every_message_round_trips_between_processes(ros_context):
    received: dict[str, object] = {}
    node = rclpy.create_node("roundtrip_subscriber", context=ros_context)
    for name, (msg_type, _) in SAMPLES.items():
        node.create_subscription(
            msg_type, f"geosync_test/{name}",
            lambda msg, name=name: received.setdefault(name, msg), LATCHED_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    with start_helper("sample_publisher.py"):
        complete = spin_until(executor, lambda: len(received) == len(SAMPLES), timeout_s=20.0)
    assert complete, f"missing: {sorted(set(SAMPLES) - set(received))}"
    for name, (_, make) in SAMPLES.items():
        assert_equal_messages(received[name], make(), name)


def test_predict_ephemeris_service_round_trips_between_processes(ros_context):
    node = rclpy.create_node("roundtrip_client", context=ros_context)
    client = node.create_client(PredictEphemeris, "geosync_test/predict_ephemeris")
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    request = predict_request()
    with start_helper("echo_ephemeris_server.py"):
        assert spin_until(executor, client.service_is_ready, timeout_s=20.0)
        future = client.call_async(request)
        assert spin_until(executor, future.done, timeout_s=10.0)
    response = future.result()
    expected = predict_response(request)
    assert len(response.points) == 6
    assert_equal_messages(response, expected, "response")
