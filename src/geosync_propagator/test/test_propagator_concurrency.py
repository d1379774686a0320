"""One long PredictEphemeris request never blocks the propagator (a process, real DDS).

A request within the limits but expensive (12 days of the full default force model with
the 13-propagation covariance mapping and site angles: ~6 s on one free core here) is sent
first; once the node logs that it is computing it, a second client's one-point request and a
new estimate (of another object, then asked for) must be answered before the long request
completes. A node that serves requests one at a time, or shares one thread between the
service and the subscriptions, answers them only after it: the ordering check fails.
"""

from __future__ import annotations

import time

import pytest
import rclpy
from propagator_graph import PropagatorProcess, estimate_msg, site_msg, spin_until

from geosync_msgs.srv import PredictEphemeris
from geosync_propagator.propagator_node import PREDICT_SERVICE

LONG_SPAN_S = 12 * 86_400.0  # s, well within the default max_span of 30 days


@pytest.mark.slow
def test_a_long_request_does_not_block_short_ones_or_new_estimates(ros_context, tmp_path):
    graph = PropagatorProcess(ros_context, tmp_path / "propagator.log")  # default forces
    other = rclpy.create_node("second_client", context=ros_context)
    try:
        graph.estimates.publish(estimate_msg())
        graph.sites.publish(site_msg())
        graph.wait_served()
        second = other.create_client(PredictEphemeris, PREDICT_SERVICE)
        graph.executor.add_node(other)
        assert second.wait_for_service(timeout_sec=30.0)

        long = graph.start_long_request(LONG_SPAN_S)
        # one executor serves both clients here, in order of arrival: a long answer that came
        # first would be done by the time the short one is
        short = second.call_async(graph.request())
        assert spin_until(graph.executor, short.done, timeout_s=120.0), graph.log_text()
        assert short.result().success, short.result().message
        assert not long.done(), "the short request was answered only after the long one"
        graph.estimates.publish(estimate_msg(object_id="NEW"))  # a subscription is served
        deadline = time.monotonic() + 120.0
        while True:  # until the node has taken the new estimate
            new = second.call_async(graph.request(object_id="NEW"))
            assert spin_until(graph.executor, new.done, timeout_s=120.0), graph.log_text()
            if new.result().success:
                break
            assert time.monotonic() < deadline, graph.log_text()
        assert not long.done(), "the new estimate was taken only after the long request"
        assert spin_until(graph.executor, long.done, timeout_s=600.0), graph.log_text()
        assert long.result().success, long.result().message
        assert len(long.result().points) == 7
    finally:
        other.destroy_node()
        assert graph.stop() == 0
