"""Child process: a PredictEphemeris server answering with ``samples.predict_response``."""

from __future__ import annotations

import rclpy
from rclpy.node import Node

from geosync_msgs.srv import PredictEphemeris
from geosync_propagator.ros_common import run_node
from helpers.samples import predict_response


def serve(request: PredictEphemeris.Request,
          response: PredictEphemeris.Response) -> PredictEphemeris.Response:
    answer = predict_response(request)
    response.success, response.message, response.points = (
        answer.success, answer.message, answer.points)
    return response


def make_node() -> Node:
    node = rclpy.create_node("echo_ephemeris_server")
    node.create_service(PredictEphemeris, "geosync_test/predict_ephemeris", serve)
    return node


if __name__ == "__main__":
    raise SystemExit(run_node(make_node))
