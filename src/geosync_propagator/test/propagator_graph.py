"""Test support: the messages a propagator is fed, and a propagator_node child process.

``estimate_msg`` / ``site_msg`` build the real ``OrbitEstimate`` / ``SensorSite`` the tests
publish (TDRS 8, the paper's Table 1, seen from AMOS). ``PropagatorProcess`` runs the
installed ``propagator_node`` console script over real DDS (the test run's ROS domain),
logs it to a file that tests may wait on, and gives a publisher/client node in the test's
rclpy context.
"""

from __future__ import annotations

import math
import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from propagator_support import table1_cartesian
from rclpy.executors import SingleThreadedExecutor

from geosync_msgs.msg import OrbitEstimate, SensorSite
from geosync_msgs.srv import PredictEphemeris
from geosync_propagator.conversions import stamp_from_epoch
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_propagator.graph import NodeProcess, node_command
from geosync_propagator.propagator_node import PREDICT_SERVICE
from geosync_propagator.ros_common import LATCHED_QOS, ORBIT_ESTIMATES_TOPIC, SENSOR_SITES_TOPIC

EPOCH0 = Epoch.from_utc_iso("2005-07-02T00:00:00Z")
COVARIANCE = np.diag([50.0**2] * 3 + [0.005**2] * 3)  # m^2, m^2/s^2: a fit's size
AMOS = Site(math.radians(20.7083), math.radians(-156.2567), 3058.0, "AMOS")


def estimate_msg(epoch: Epoch = EPOCH0, converged: bool = True, object_id: str = "TDRS-8",
                 covariance: np.ndarray = COVARIANCE) -> OrbitEstimate:
    """A converged (or DIVERGED) estimate of the Table 1 state at ``epoch``."""
    msg = OrbitEstimate()
    msg.header.stamp = stamp_from_epoch(epoch)
    msg.header.frame_id = "gcrf"
    msg.object_id = object_id
    msg.method = "hybrid"
    x = table1_cartesian()
    c = msg.cartesian
    c.position.x, c.position.y, c.position.z = map(float, x[:3])
    c.velocity.x, c.velocity.y, c.velocity.z = map(float, x[3:])
    msg.covariance_cartesian = np.asarray(covariance, dtype=float).ravel().tolist()
    msg.converged = converged
    msg.status = OrbitEstimate.STATUS_OK if converged else OrbitEstimate.STATUS_DIVERGED
    msg.message = "converged in 4 iterations" if converged else "residual RMS grew"
    return msg


def site_msg() -> SensorSite:
    """The AMOS site."""
    msg = SensorSite(site_id="AMOS", latitude=AMOS.lat, longitude=AMOS.lon, height=AMOS.h)
    msg.header.frame_id = "earth"
    return msg


def spin_until(executor, done: Callable[[], bool], timeout_s: float) -> bool:
    """Spin ``executor`` until ``done()`` or the deadline; return ``done()``."""
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()


class PropagatorProcess:
    """``propagator_node`` as a child process, with a feeding/querying node in ``context``."""

    def __init__(self, context, log_path: Path, parameters: dict | None = None,
                 namespace: str = "") -> None:
        remaps = [f"__ns:={namespace}"] if namespace else []
        env = {**os.environ, "RCUTILS_LOGGING_BUFFERED_STREAM": "0"}
        self.log_path = log_path
        self._log = open(log_path, "w+", encoding="utf-8")  # noqa: SIM115 - closed in stop
        self.process = NodeProcess(node_command("propagator_node", parameters or {},
                                                remaps=remaps),
                                   env, stdout=self._log, stderr=subprocess.STDOUT)
        self.node = rclpy.create_node("propagator_feeder", context=context,
                                      namespace=namespace or None)
        self.estimates = self.node.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                                    LATCHED_QOS)
        self.sites = self.node.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.client = self.node.create_client(PredictEphemeris, PREDICT_SERVICE)

    def log_text(self) -> str:
        """Everything the node wrote so far."""
        self._log.flush()
        return self.log_path.read_text(encoding="utf-8")

    def request(self, object_id: str = "TDRS-8", start: Epoch = EPOCH0,
                stop: Epoch = EPOCH0, step: float = 60.0,
                site_id: str = "") -> PredictEphemeris.Request:
        """A PredictEphemeris request."""
        return PredictEphemeris.Request(object_id=object_id, start=stamp_from_epoch(start),
                                        stop=stamp_from_epoch(stop), step=step,
                                        site_id=site_id)  # fmt: skip

    def wait_served(self, object_id: str = "TDRS-8", timeout_s: float = 60.0) -> None:
        """Call until a one-point request for ``object_id`` succeeds (the estimate is in)."""
        assert self.client.wait_for_service(timeout_sec=timeout_s), self.log_text()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            future = self.client.call_async(self.request(object_id))
            assert spin_until(self.executor, future.done, timeout_s), self.log_text()
            if future.result().success:
                return
            time.sleep(0.1)
        raise AssertionError(f"{object_id!r} never served:\n{self.log_text()}")

    def start_long_request(self, span_s: float):
        """Send a one-hour AMOS request ``span_s`` after the estimate's epoch; return its
        future once the node has logged that it is integrating it (before it computes)."""
        far = EPOCH0 + span_s
        future = self.client.call_async(self.request(start=far - 3_600.0, stop=far,
                                                     step=600.0, site_id=AMOS.name))
        assert spin_until(self.executor,
                          lambda: f"{int(span_s)} s integrated" in self.log_text(),
                          timeout_s=60.0), self.log_text()
        return future

    def stop(self) -> int:
        """Stop the node (SIGINT, then SIGKILL) and the feeder; return the exit code."""
        # 30 s: on a loaded fresh clone the multi-threaded node once needed more than 10 s
        # to wind down after SIGINT (its executor joins its threads); a hang still fails.
        code = self.process.stop(timeout_s=30.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self._log.close()
        return code
