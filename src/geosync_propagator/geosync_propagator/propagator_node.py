"""``propagator_node``: serves ``PredictEphemeris`` from the latest ``OrbitEstimate``s.

Subscribes to ``orbit_estimates`` and ``sensor_sites`` (both latched), keeps the latest
converged estimate per object and every site, and answers ``predict_ephemeris`` with states,
propagated covariances and, when a site is named, predicted azimuth/elevation. Every bad
request gets ``success = false`` and a reason; the node never dies on one.

Parameters (SI units; see config/propagator.yaml):
  forces (str, "twobody,gravity4x4,sun,moon,srp"), mass (kg, 1733.4973), area (m^2, 65.65),
  cr (1.38251), model (str, "hybrid"), step (s, 60.0), max_points (int, 10000).
"""

from __future__ import annotations

import numpy as np
from rclpy.node import Node

from geosync_msgs.msg import EphemerisPoint, OrbitEstimate, SensorSite
from geosync_msgs.srv import PredictEphemeris
from geosync_propagator.conversions import epoch_from_stamp, stamp_from_epoch
from geosync_propagator.core.dynamics import MODEL_NAMES
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState, Predictor, PredictorConfig
from geosync_propagator.ros_common import (
    LATCHED_QOS,
    ORBIT_ESTIMATES_TOPIC,
    SENSOR_SITES_TOPIC,
    declare_checked,
    run_node,
)

PREDICT_SERVICE = "predict_ephemeris"


def _state_of(estimate: OrbitEstimate) -> np.ndarray:
    c = estimate.cartesian
    return np.array([c.position.x, c.position.y, c.position.z,
                     c.velocity.x, c.velocity.y, c.velocity.z])  # fmt: skip


class PropagatorNode(Node):
    """Keeps the latest estimate per object and predicts ephemerides on request."""

    def __init__(self, **node_options) -> None:
        super().__init__("propagator", **node_options)
        positive = (1e-6, 1e6)
        config = PredictorConfig(
            forces=self._declare("forces", PredictorConfig.forces, "force-model list"),
            mass=self._declare("mass", PredictorConfig.mass, "kg, spacecraft mass", positive),
            area=self._declare("area", PredictorConfig.area, "m^2, SRP area", positive),
            cr=self._declare("cr", PredictorConfig.cr, "reflectivity coefficient C_r",
                             (0.0, 2.0)),
            model=self._declare("model", PredictorConfig.model,
                                f"state space integrated, one of {MODEL_NAMES}"),
            step=self._declare("step", PredictorConfig.step, "s, fixed RK5 step",
                               (1.0, 3600.0)),
        )
        self._max_points = declare_checked(self, "max_points", 10_000,
                                           "largest ephemeris served", integer=(1, 1_000_000))
        if config.model not in MODEL_NAMES:
            raise ValueError(f"model {config.model!r} is not one of {MODEL_NAMES}")
        try:
            self._predictor = Predictor(config)  # raises ValueError on a bad force spec
        except ValueError as error:
            raise ValueError(f"parameter 'forces' ({config.forces!r}): {error}") from None
        self._orbits: dict[str, OrbitState] = {}
        self._sites: dict[str, Site] = {}
        self.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC, self._on_estimate,
                                 LATCHED_QOS)  # fmt: skip
        self.create_subscription(SensorSite, SENSOR_SITES_TOPIC, self._on_site, LATCHED_QOS)
        self.create_service(PredictEphemeris, PREDICT_SERVICE, self._on_predict)

    def _declare(self, name: str, default, description: str,
                 floating: tuple[float, float] | None = None):
        return declare_checked(self, name, default, description, floating=floating)

    def _on_estimate(self, estimate: OrbitEstimate) -> None:
        if not estimate.converged:
            self.get_logger().warn(
                f"ignoring non-converged estimate of {estimate.object_id!r}: {estimate.message}",
                throttle_duration_sec=10.0)
            return
        try:
            state = _state_of(estimate)
            covariance = np.asarray(estimate.covariance_cartesian, dtype=float).reshape(6, 6)
            if not (np.all(np.isfinite(state)) and np.all(np.isfinite(covariance))):
                raise ValueError("non-finite state or covariance")
            epoch = epoch_from_stamp(estimate.header.stamp)
        except ValueError as error:
            self.get_logger().error(f"rejected estimate of {estimate.object_id!r}: {error}")
            return
        self._orbits[estimate.object_id] = OrbitState(epoch, state, covariance)

    def _on_site(self, site: SensorSite) -> None:
        try:
            self._sites[site.site_id] = Site(site.latitude, site.longitude, site.height,
                                             site.site_id)  # fmt: skip
        except ValueError as error:
            self.get_logger().error(f"rejected site {site.site_id!r}: {error}")

    def _on_predict(self, request: PredictEphemeris.Request,
                    response: PredictEphemeris.Response) -> PredictEphemeris.Response:
        try:
            response.points = self._predict(request)
            response.success = True
            response.message = f"{len(response.points)} points for {request.object_id!r}"
        except ValueError as error:
            response.success, response.message = False, str(error)
            self.get_logger().warn(f"predict_ephemeris refused: {error}")
        except Exception as error:  # noqa: BLE001 - a service must answer, never crash
            response.success = False
            response.message = f"internal error: {type(error).__name__}: {error}"
            self.get_logger().error(f"predict_ephemeris failed: {response.message}")
        return response

    def _predict(self, request: PredictEphemeris.Request) -> list[EphemerisPoint]:
        orbit = self._orbits.get(request.object_id)
        if orbit is None:
            known = ", ".join(sorted(self._orbits)) or "none"
            raise ValueError(f"unknown object {request.object_id!r} (known: {known})")
        site = None
        if request.site_id:
            site = self._sites.get(request.site_id)
            if site is None:
                raise ValueError(f"unknown site {request.site_id!r}")
        start, stop = epoch_from_stamp(request.start), epoch_from_stamp(request.stop)
        span = stop - start
        if span < 0.0:
            raise ValueError("stop is before start")
        if not (np.isfinite(request.step) and request.step > 0.0):
            raise ValueError(f"step must be a positive number of seconds, got {request.step}")
        count = int(span // request.step) + 1
        if count > self._max_points:
            raise ValueError(f"{count} points requested, max_points is {self._max_points}")
        epochs = [start + k * request.step for k in range(count)]
        prediction = self._predictor.predict(orbit, epochs, site)
        return [self._point(prediction, k, request.site_id) for k in range(count)]

    @staticmethod
    def _point(prediction, k: int, site_id: str) -> EphemerisPoint:
        point = EphemerisPoint()
        point.header.stamp = stamp_from_epoch(prediction.epochs[k])
        point.header.frame_id = "gcrf"
        point.state.header = point.header
        x = prediction.states[k]
        point.state.position.x, point.state.position.y, point.state.position.z = map(
            float, x[:3])
        point.state.velocity.x, point.state.velocity.y, point.state.velocity.z = map(
            float, x[3:])
        if prediction.covariances is not None:
            point.covariance = prediction.covariances[k].ravel().tolist()
        angles = prediction.angles
        if angles is not None:
            point.has_angles = True
            point.site_id = site_id
            point.azimuth = float(angles.azimuth[k])
            point.elevation = float(angles.elevation[k])
            point.range = float(angles.range[k])
        return point


def main(args: list[str] | None = None) -> int:
    """Console-script entry point (``ros2 run geosync_propagator propagator_node``)."""
    return run_node(PropagatorNode, args)
