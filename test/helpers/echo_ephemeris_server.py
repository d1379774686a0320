"""Child process: a PredictEphemeris server answering with ``samples.predict_response``."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException

from geosync_msgs.srv import PredictEphemeris
from helpers.samples import predict_response


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("echo_ephemeris_server")

    def serve(request, response):
        answer = predict_response(request)
        response.success, response.message, response.points = (
            answer.success, answer.message, answer.points)
        return response

    node.create_service(PredictEphemeris, "geosync_test/predict_ephemeris", serve)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
