"""``propagator_node``: serves ``PredictEphemeris`` from the newest ``OrbitEstimate``s.

Subscribes to ``orbit_estimates`` and ``sensor_sites`` (both latched: a propagator started
after the estimator still receives the last estimates), keeps per object the converged
estimate with the newest epoch (an older one arriving later, e.g. a replayed latch or
another shard's, does not replace it) and the newest non-converged one, and every site. It
answers ``predict_ephemeris`` with states, propagated covariances and, when a site is named,
light-time-corrected azimuth/elevation with their mapped 1-sigmas, and when a
``radec_frame`` ("gcrf" or "eme2000") is named too, the topocentric right ascension /
declination in that frame with the request's ``reduction`` ("" = astrometric) and their
mapped 1-sigmas (``core.prediction``), with the SRP ``C_r A / m`` of the estimate itself
(``srp_cr_area_to_mass``, e.g. fitted with the estimator's ``solve_cr``; 0, from an older
estimator, falls back to the configured ``cr * area / mass``;
``conversions.orbit_state_from_estimate``); the response states the
served estimate's epoch and age, and ``stale`` (+ the failure's message) when a newer
estimate of the object did not converge. Every bad request gets ``success = false`` and a
reason; the node never dies on one.

``predict_catalogue`` (``PredictCatalogue``) answers for many objects at once (all known,
or a list): every object's angles (az/el, or RA/Dec in GCRF/EME2000), angle rates, the 4x4
covariance of both and a visibility flag at one site on one time grid, from one vectorised
Cowell run (``core.catalogue_prediction``; request handling in ``catalogue_service``). It
has its own re-entrant callback group and shares ``max_concurrent_requests`` with
``predict_ephemeris``; ``max_catalogue_points`` caps objects x points, ``max_span`` the
integration span of every object.

Concurrency: the service has its own re-entrant callback group on a multi-threaded
executor (``max_concurrent_requests`` + 2 threads), so one long request never blocks the
subscriptions or a short request; at most ``max_concurrent_requests`` predictions run at
once and a request beyond that is refused at once ("busy"). The predictions themselves run
on as many daemon threads (``request_threads``), each keeping its force model
(``core.prediction``); the node's tables are guarded by a lock. SIGINT/SIGTERM end the
node at once: a prediction in flight is abandoned (its request answered ``success = false``,
"shutting down", if the middleware still can) instead of finished, and the exit code is 0.

Parameters (SI units; see config/propagator.yaml):
  forces (str, "twobody,gravity4x4,sun,moon,srp"), mass (kg, 1733.4973), area (m^2, 65.65),
  cr (1.38251), model (str, "hybrid"), step (s, 600.0), max_points (int, 10000),
  max_span (s, 2592000.0 = 30 days), max_concurrent_requests (int, 2), eop_file (str, "":
  the shipped table; a file that cannot be read or parsed refuses the start, exit code 2),
  catalogue_method (str, "rk8") and catalogue_step (s, 2880.0): the Cowell fixed-step
  method and grid step of catalogue predictions,
  max_catalogue_points (int, 1000000: objects x points of one PredictCatalogue answer,
  169 bytes each in the response).
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable

import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from geosync_msgs.msg import EphemerisPoint, OrbitEstimate, SensorSite
from geosync_msgs.srv import PredictCatalogue, PredictEphemeris
from geosync_propagator.catalogue_service import catalogue_job, fill_response
from geosync_propagator.cli_propagation import eop_lines
from geosync_propagator.conversions import (
    epoch_from_stamp,
    orbit_state_from_estimate,
    stamp_from_epoch,
)
from geosync_propagator.core.catalogue_prediction import CatalogueConfig, predict_catalogue
from geosync_propagator.core.dynamics import MODEL_NAMES
from geosync_propagator.core.integrators import FIXED_STEP_METHODS
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import (
    DEFAULT_REDUCTIONS,
    RADEC_FRAME_IDS,
    OrbitState,
    Prediction,
    Predictor,
    PredictorConfig,
    point_count,
    propagation_span,
)
from geosync_propagator.core.reductions import check_reduction
from geosync_propagator.core.timescales import EopTable, Epoch
from geosync_propagator.request_threads import AbandonedError, RequestThreads
from geosync_propagator.ros_common import (
    LATCHED_QOS,
    ORBIT_ESTIMATES_TOPIC,
    SENSOR_SITES_TOPIC,
    declare_checked,
    declare_eop_file,
    describe_exception,
    guarded,
    run_node,
)

PREDICT_SERVICE = "predict_ephemeris"
CATALOGUE_SERVICE = "predict_catalogue"
DEFAULT_MAX_SPAN_S = 30 * 86_400.0  # s, 30 days: ~14 s of full-force work on an idle core

_STATUS_NAMES = {getattr(OrbitEstimate, name): name for name in dir(OrbitEstimate)
                 if name.startswith("STATUS_")}  # fmt: skip


class PropagatorNode(Node):
    """Keeps the newest converged estimate per object and predicts ephemerides on request.

    Attributes
    ----------
    counts : collections.Counter
        Inputs by outcome: ``estimates_accepted``, ``estimates_older`` (an older epoch than
        the one served: kept out), ``estimates_not_converged``, ``estimates_rejected``
        (invalid), ``sites_accepted``, ``sites_rejected``, ``requests_answered``,
        ``requests_refused``, ``requests_busy``, ``requests_failed`` (internal errors),
        ``requests_abandoned`` (in flight at shutdown).

    """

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
        self._max_span = self._declare(
            "max_span", DEFAULT_MAX_SPAN_S,
            "s, longest time a request may make the node integrate over (from the earlier "
            "of estimate epoch and start to the later of estimate epoch and stop)",
            (60.0, 3.2e8))
        self.max_concurrent_requests = declare_checked(
            self, "max_concurrent_requests", 2, "predictions computed at once; more: 'busy'",
            integer=(1, 16))
        self._catalogue = CatalogueConfig(
            forces=config.forces, mass=config.mass, area=config.area, cr=config.cr,
            method=self._declare("catalogue_method", CatalogueConfig.method,
                                 f"fixed-step method of catalogue predictions, one of "
                                 f"{tuple(FIXED_STEP_METHODS)}"),
            step=self._declare("catalogue_step", CatalogueConfig.step,
                               "s, Cowell grid step of catalogue predictions", (1.0, 7200.0)))
        if self._catalogue.method not in FIXED_STEP_METHODS:
            raise ValueError(f"parameter 'catalogue_method' ({self._catalogue.method!r}) is "
                             f"not one of {tuple(FIXED_STEP_METHODS)}")
        self._max_catalogue_points = declare_checked(
            self, "max_catalogue_points", 1_000_000,
            "objects x points of one PredictCatalogue answer", integer=(1, 100_000_000))
        declare_eop_file(self)
        for line in eop_lines(EopTable.default()):
            self.get_logger().info(line)
        if config.model not in MODEL_NAMES:
            raise ValueError(f"model {config.model!r} is not one of {MODEL_NAMES}")
        try:
            self._predictor = Predictor(config)  # raises ValueError on a bad force spec
        except ValueError as error:
            raise ValueError(f"parameter 'forces' ({config.forces!r}): {error}") from None
        self._lock = threading.Lock()
        self._slots = threading.BoundedSemaphore(self.max_concurrent_requests)
        self._threads = RequestThreads(self.max_concurrent_requests, "prediction")
        self._orbits: dict[str, OrbitState] = {}
        # newest non-converged estimate per object: (epoch, reason)
        self._failures: dict[str, tuple[Epoch, str]] = {}
        self._sites: dict[str, Site] = {}
        self.counts: Counter[str] = Counter()
        self.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC, self._on_estimate,
                                 LATCHED_QOS)  # fmt: skip
        self.create_subscription(SensorSite, SENSOR_SITES_TOPIC, self._on_site, LATCHED_QOS)
        self.create_service(PredictEphemeris, PREDICT_SERVICE, self._on_predict,
                            callback_group=ReentrantCallbackGroup())  # fmt: skip
        self.create_service(PredictCatalogue, CATALOGUE_SERVICE, self._on_predict_catalogue,
                            callback_group=ReentrantCallbackGroup())  # fmt: skip

    def make_executor(self) -> MultiThreadedExecutor:
        """Return the executor it needs: a thread per concurrent request + 2 (see above)."""
        return MultiThreadedExecutor(num_threads=self.max_concurrent_requests + 2,
                                     context=self.context)  # fmt: skip

    def _declare(self, name: str, default, description: str,
                 floating: tuple[float, float] | None = None):
        return declare_checked(self, name, default, description, floating=floating)

    def destroy_node(self) -> None:
        """Abandon the predictions in flight (their callbacks return at once), then destroy."""
        self._threads.stop()
        super().destroy_node()

    # ---- inputs -----------------------------------------------------------------------
    @guarded
    def _on_estimate(self, estimate: OrbitEstimate) -> None:
        name = estimate.object_id
        try:
            if not name:
                raise ValueError("empty object_id")
            epoch = epoch_from_stamp(estimate.header.stamp)
            if not (estimate.converged and estimate.status == OrbitEstimate.STATUS_OK):
                self._note_failure(name, epoch, estimate)
                return
            orbit = orbit_state_from_estimate(estimate)
        except ValueError as error:
            self.counts["estimates_rejected"] += 1
            self.get_logger().error(f"rejected estimate of {name!r}: {error}",
                                    throttle_duration_sec=10.0)  # fmt: skip
            return
        with self._lock:
            served = self._orbits.get(name)
            newer = served is None or served.epoch <= epoch
            if newer:
                self._orbits[name] = orbit
        if newer:
            self.counts["estimates_accepted"] += 1
        else:
            self.counts["estimates_older"] += 1
            self.get_logger().info(
                f"kept the estimate of {name!r} at {served.epoch.utc_iso(3)}: the one "
                f"received is older ({epoch.utc_iso(3)})", throttle_duration_sec=10.0)

    def _note_failure(self, name: str, epoch: Epoch, estimate: OrbitEstimate) -> None:
        status = _STATUS_NAMES.get(estimate.status, str(estimate.status))
        reason = f"estimate at {epoch.utc_iso(3)} did not converge ({status}): " \
                 f"{estimate.message}"  # fmt: skip
        with self._lock:
            previous = self._failures.get(name)
            if previous is None or previous[0] <= epoch:
                self._failures[name] = (epoch, reason)
        self.counts["estimates_not_converged"] += 1
        self.get_logger().warn(f"{name!r}: {reason}", throttle_duration_sec=10.0)

    @guarded
    def _on_site(self, site: SensorSite) -> None:
        try:
            if not site.site_id:
                raise ValueError("empty site_id")
            parsed = Site(site.latitude, site.longitude, site.height, site.site_id)
        except ValueError as error:
            self.counts["sites_rejected"] += 1
            self.get_logger().error(f"rejected site {site.site_id!r}: {error}",
                                    throttle_duration_sec=10.0)  # fmt: skip
            return
        with self._lock:
            self._sites[site.site_id] = parsed
        self.counts["sites_accepted"] += 1

    # ---- service ----------------------------------------------------------------------
    def _serve(self, service: str, response, answer: Callable[[], None],
               refused: Callable[[], object]):  # fmt: skip
        """Run ``answer`` (it fills ``response``) in a prediction slot; always answer.

        ``answer`` runs on a prediction thread. No free slot: "busy" at once. A
        ``ValueError`` is a refusal with its reason, a shutdown (``AbandonedError``) a refusal
        too, any other exception an internal error; all answer ``refused()`` (the response
        without results) with ``success = false``.
        """
        if not self._slots.acquire(blocking=False):
            self.counts["requests_busy"] += 1
            response.success = False
            response.message = (f"busy: {self.max_concurrent_requests} predictions running "
                                "(max_concurrent_requests); try again")
            return response
        try:
            self._threads.call(answer)
            self.counts["requests_answered"] += 1
        except AbandonedError as error:  # no log: the context is going, its logger with it
            response = refused()
            response.success, response.message = False, str(error)
            self.counts["requests_abandoned"] += 1
        except ValueError as error:
            response = refused()
            response.success, response.message = False, str(error)
            self.counts["requests_refused"] += 1
            self.get_logger().warn(f"{service} refused: {error}")
        except Exception as error:  # noqa: BLE001 - a service must answer, never crash
            response = refused()
            response.success = False
            response.message = f"internal error: {describe_exception(error)}"
            self.counts["requests_failed"] += 1
            self.get_logger().error(f"{service} failed: {response.message}")
        finally:
            self._slots.release()
        return response

    def _on_predict(self, request: PredictEphemeris.Request,
                    response: PredictEphemeris.Response) -> PredictEphemeris.Response:
        def answer() -> None:
            response.points = self._predict(request, response)
            response.success = True
            response.message = f"{len(response.points)} points for {request.object_id!r}"

        def refused() -> PredictEphemeris.Response:
            response.points = []  # the estimate fields already set stay
            return response

        return self._serve(PREDICT_SERVICE, response, answer, refused)

    def _on_predict_catalogue(self, request: PredictCatalogue.Request,
                              response: PredictCatalogue.Response
                              ) -> PredictCatalogue.Response:  # fmt: skip
        def answer() -> None:
            with self._lock:
                orbits, failures = dict(self._orbits), dict(self._failures)
                sites = dict(self._sites)
            job = catalogue_job(request, orbits, failures, sites, self._max_catalogue_points,
                                self._max_span)  # fmt: skip
            self.get_logger().info(
                f"{CATALOGUE_SERVICE}: {len(job.names)} objects x {job.count} points, site "
                f"{job.site.name!r}, {job.angle_type} {job.reduction}")
            result = predict_catalogue(
                job.orbits, job.site, job.start, job.step, job.count,
                angle_type=job.angle_type, frame=job.frame, reduction=job.reduction,
                min_elevation=job.min_elevation, max_sun_elevation=job.max_sun_elevation,
                config=self._catalogue)  # fmt: skip
            fill_response(response, job, result)

        return self._serve(CATALOGUE_SERVICE, response, answer, PredictCatalogue.Response)

    def _predict(self, request: PredictEphemeris.Request,
                 response: PredictEphemeris.Response) -> list[EphemerisPoint]:
        """Validate ``request``, fill the estimate fields of ``response``; return points."""
        name = request.object_id
        with self._lock:
            orbit = self._orbits.get(name)
            failure = self._failures.get(name)
            site = self._sites.get(request.site_id) if request.site_id else None
            known = ", ".join(sorted(self._orbits)) or "none"
        if orbit is None:
            if failure is not None:
                raise ValueError(f"no converged estimate of {name!r} (newest: {failure[1]})")
            raise ValueError(f"unknown object {name!r} (known: {known})")
        start, stop = epoch_from_stamp(request.start), epoch_from_stamp(request.stop)
        response.estimate_epoch = stamp_from_epoch(orbit.epoch)
        response.estimate_age = float(start - orbit.epoch)
        response.stale = failure is not None and orbit.epoch < failure[0]
        response.stale_reason = failure[1] if response.stale else ""
        if request.site_id and site is None:
            raise ValueError(f"unknown site {request.site_id!r}")
        radec = self._radec_request(request)
        span = stop - start
        if span < 0.0:
            raise ValueError("stop is before start")
        if not (np.isfinite(request.step) and request.step > 0.0):
            raise ValueError(f"step must be a positive number of seconds, got {request.step}")
        count = point_count(span, request.step)
        if count > self._max_points:
            raise ValueError(f"{count} points requested, max_points is {self._max_points}")
        integrated = propagation_span(orbit.epoch, start, stop)
        if integrated > self._max_span:
            raise ValueError(
                f"request spans {integrated:.0f} s from the estimate epoch "
                f"{orbit.epoch.utc_iso(0)} to its farthest point, max_span is "
                f"{self._max_span:.0f} s")
        self.get_logger().info(
            f"predict_ephemeris {name!r}: {count} points, {integrated:.0f} s integrated"
            + (f", site {request.site_id!r}" if site is not None else "")
            + (f", RA/Dec {radec[1]} {radec[0]}" if radec is not None else ""))
        epochs = [start + k * request.step for k in range(count)]
        prediction = self._predictor.predict(orbit, epochs, site, radec)
        return [self._point(prediction, k, request.site_id) for k in range(count)]

    @staticmethod
    def _radec_request(request: PredictEphemeris.Request) -> tuple[str, str] | None:
        """``(reduction, frame)`` of the request's RA/Dec, None if ``radec_frame`` is ""."""
        if not request.radec_frame:
            if request.reduction:
                raise ValueError("reduction given without radec_frame (no RA/Dec requested)")
            return None
        if not request.site_id:
            raise ValueError("radec_frame needs a site_id (topocentric RA/Dec)")
        frame = RADEC_FRAME_IDS.get(request.radec_frame)
        if frame is None:
            raise ValueError(f"unknown radec_frame {request.radec_frame!r} (known: "
                             f"{', '.join(RADEC_FRAME_IDS)})")
        # ReductionError (a ValueError) names the known reductions: a refusal
        return check_reduction(request.reduction or DEFAULT_REDUCTIONS["RADEC"]), frame

    @staticmethod
    def _point(prediction: Prediction, k: int, site_id: str) -> EphemerisPoint:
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
            if prediction.angle_sigmas is not None:
                point.sigma_azimuth, point.sigma_elevation = map(
                    float, prediction.angle_sigmas[k])
        if prediction.radec is not None:
            point.has_radec = True
            point.right_ascension = float(prediction.radec.right_ascension[k])
            point.declination = float(prediction.radec.declination[k])
            if prediction.radec_sigmas is not None:
                point.sigma_right_ascension, point.sigma_declination = map(
                    float, prediction.radec_sigmas[k])
        return point


def main(args: list[str] | None = None) -> int:
    """Console-script entry point (``ros2 run geosync_propagator propagator_node``)."""
    return run_node(PropagatorNode, args, executor_factory=PropagatorNode.make_executor)
