"""``estimator_node``: batch orbit fits of every tracked object, night by night.

Subscribes to ``observations``, ``tracklets`` and ``sensor_sites``; validates each
observation at the edge (one inside a ``Tracklet`` exactly as one published alone) and
keeps it in a :class:`~geosync_estimator.core.tracking.TrackingStore` (an observation naming
a site not known yet is held up to ``site_grace`` for its ``SensorSite``, then rejected as
``unknown_site``). Observations are received keep-all; that a burst is not lost
is the writers' flow control (they wait for this reader's acknowledgements, see
``ros_common.OBSERVATION_KEEP_ALL_QOS``). Each time a night of an object closes and its
window (the last ``nights_per_window`` closed nights) is ready, the window is fitted
from the object's previous estimate propagated across the gap, or from the circular GEO
IOD when there is none, it is too old, or the first attempt fails. Every fit,
converged or not, is published on ``orbit_estimates`` (latched); ``/diagnostics`` carries the
counters once per ``diagnostics_period``. The ``close_nights`` service (std_srvs/Trigger)
closes every open night now (end of a replay).

Windows (``window_mode``, :mod:`~geosync_estimator.core.tracking`): "silence" (default) ends
an object's night after a ``night_gap`` silence of it and estimates at the window's last
observation; "fixed" (a network watching objects around the clock) cuts time into periods of
``window_period`` aligned to ``window_alignment`` after 2000-01-01T00:00 UTC, closes a period
when the node's clock or any observation's stamp passes its end + ``close_latency`` (or on
``close_nights``), and estimates every window closed at a boundary at that boundary.

Batches: the worker thread takes every ready window (at most ``max_pending_fits``, at most
one per object and state space) and fits them as ONE batch,
``core.window_batch.fit_windows``: the windows sharing an epoch in lock-step on one grid.
Callbacks keep receiving meanwhile; each estimate is published as soon as its batch ends;
windows made ready during a batch form the next one. ``workers`` > 1 spreads each batch over
that many processes (``core.fit_workers``, forkserver: never a fork of this process), kept
alive between batches; a worker that dies leaves STATUS_INTERNAL_ERROR with its reason for
the windows it held, and new processes for the next batch. 0 or 1: in the worker thread.

Liveness: an observation stamped more than ``max_future`` after the node's clock
(``get_clock().now()``: ROS time, so ``use_sim_time`` + ``/clock`` works for replays; while
that clock reads zero, i.e. no ``/clock`` yet, nothing is refused as future) is rejected as
``future_stamp``; past stamps are fine (replays of old bags). Other observations never
matter, so silence of any length only delays the next window.

Bounds: at most ``max_observations_per_object`` and ``max_observations`` retained
observations (beyond: ``object_full`` / ``store_full``); fitted nights beyond the window are
pruned. At most ``max_pending_fits`` windows are in flight (the batch being fitted); further
ready windows wait (``windows_waiting``, ``fit_queue_full`` in ``/diagnostics``) for the next
batch.

Durability (``state_dir``): with a directory, the accepted observations, sites, window
bookkeeping, windows not fitted yet and the latest converged estimate per object are kept in
``<state_dir>/estimator_state.db3`` (``estimator_state_shard<k>of<n>.db3`` with shards;
:mod:`~geosync_estimator.core.state_store`; one process per file) and restored at
start-up (``restored`` in ``/diagnostics``; pending windows are queued again). Accepted
observations are committed in batches (every ``COMMIT_PERIOD_S`` = 50 ms or
``COMMIT_BATCH`` = 256 observations, and before each ``/diagnostics``); one counts as
``accepted`` only once committed, so ``kill -9`` loses at most the uncommitted batch, which
was never reported as accepted (a replay sends it again). The latched ``orbit_estimates``
are read too: a converged estimate of this shard's object newer than the stored one
replaces it.

Maneuvers (``maneuver_detection``, :mod:`~geosync_estimator.core.maneuver_tracking`; the
worker-side steps in :mod:`~geosync_estimator.maneuver_worker`): before a window is fitted,
its new night (the last) is tested against the object's previous converged estimate
(``core.maneuver_tracking.assess_windows``: one more fit per object-night, the batch's
nights of one epoch in lock-step, over the ``workers`` processes when there are; windows
without a usable prior with covariance are not tested and counted by reason). Without a
detection the window is fitted exactly as without the test. On a detection: the window is
fitted from its post-burn observations only, started from the night's own fit or the IOD,
never with the pre-burn estimate as a priori (``initial_guess`` "post-burn restart ...");
the object's track is cut at the night's first observation (or the located first post-burn
one, below; ``TrackingStore.cut``, durable with the estimate: a restart keeps it), so no
later window holds a pre-burn observation; the burn is estimated
(``core.maneuver_estimation.estimate_burn``, its direction by ``maneuver_burn_direction``)
and published as a ``ManeuverEvent`` on ``maneuvers`` (latched, revision 0). The next
window, while it holds every post-burn observation, is tested by one orbit through its
nights (``core.post_burn``, a likelihood ratio, not against the one-night restart estimate);
passing, it is fitted without a priori and the burn is estimated again from it and published
with revision 1 (the burn awaiting it is durable); failing, it is a new burn, located inside
the night against the segment's fit. A burn without a converged post-burn fit (a located
tail, a failed restart), or a post-burn test's detection with less than
``maneuver_min_restart_span`` (4 h) of its night after it, awaits the next night: its
window is published unfitted (STATUS_INSUFFICIENT_DATA), its event without a dv, and the
next window, fitted from the pre-burn estimate's state without a priori, estimates the burn
(revision 1; the post-burn test's pass after it: revision 2) (``maneuver_worker``). Every
converged estimate carries the object's characterisation (``core.characterisation``) over
its history (``history_span``, ``history_max_estimates``; durable), and C_r A/m (fitted with
``solve_cr``, else that of the fit's force model: the configured C_r, or its prior's,
below). ``/diagnostics``:
``maneuvers_detected``, ``maneuver_nights_clear``, ``maneuver_assessment_failures``,
``maneuver_not_assessed`` (and per reason),
``maneuvers_located_in_night``, ``maneuvers_located_in_previous_night``,
``maneuver_location_failures``, ``maneuvers_refined`` and
``maneuver_refinements_kept_back`` (later post-burn windows' estimates of a burn published
as revisions, or kept back as not tighter: ``maneuver_refine_windows``).

The object's own C_r (``solve_cr``): a converged estimate keeps the C_r its fit solved and
its sigma (``PriorEstimate.of_fit``; a fit that solved none, or a non-positive one, keeps its
start's), durably with the estimate; whatever carries the estimate across a gap models the
object's SRP with it (``fit_setup.with_cr``, ``WindowFitConfig.for_prior``): the next
window's start and a priori (the C_r sigma's consider covariance added to the bridged one),
the maneuver tests, the
burn's location and estimate and the post-burn test. The configured ``cr`` is only the
first window's (and a C_r a priori's centre, ``cr_sigma``, is the prior's C_r). A latched
estimate's solved C_r A/m (``srp_cr_area_to_mass_sigma`` > 0) is taken back as C_r for this
node's ``mass`` and ``area``.

The burn inside the night (``maneuver_locate``, ``core.burn_location``): a detected night is
searched for the break between tracklets (consecutive observations more than
``maneuver_boundary_gap`` apart) that best separates pre- from post-burn observations; the
part after a break is fitted alone when it spans ``maneuver_min_post_span`` or more, a
shorter tail counts its expected chi-square. Located inside the night,
the burn lies between the last observation before the earliest plausible break and the
first after the latest one: those are the event's ``last_pre_burn_stamp`` and
``first_post_burn_stamp``, the window is fitted from that first post-burn observation on
(and the track cut there), and the burn is estimated from the pre-burn estimate updated
with the night's pre-burn part (so the event's ``pre_burn_epoch`` is the night's estimate
epoch) to the post-burn fit; counted ``maneuvers_located_in_night``. Located at a tail, the
night has no post-burn fit: the restarted window (the tail) starts from the circular GEO
IOD, and if it does not converge the pre-burn estimate is forgotten as after any failed
restart. A night that cannot be searched keeps the burn before the night
(``maneuver_location_failures``, logged).

The night before (look-back): a burn late in a night often passes that night's test (the
window fit absorbs its short post-burn tail, or edits it out) and is detected only at the
next night; searched there alone it would be put in the gap before that night, missing the
true burn. So when the window holds the previous night (after any cut; a fixed period may
be empty: then not) and the object has the estimate before its prior (the converged one
the prior's fit followed, with no burn between: a detection, a restart, the post-burn
window, a failed fit or a latched estimate replacing the prior forget it; kept in memory
only, so after a node restart there is no look-back until the next ordinary fit), usable
for that night as the prior is for the new one, a detected burn is searched over the
previous night and the new one against it (``maneuver_tracking.assess_windows``'
``searches``). Located there, the event's stamps, the cut and the restart are that search's;
placed before the new night (``earliest`` plausible break in the previous night, or before
it) it is counted ``maneuvers_located_in_previous_night`` (also in
``maneuvers_located_in_night`` when inside the searched nights) and the log line says "in
the previous night".

Callbacks never raise: an unexpected exception is logged with its class, message and
place (rate-limited), counted as ``callback_errors`` (``worker_errors`` for the fit worker)
and the node keeps running.

Tracklets: a ``Tracklet`` belongs to the shard of its ``object_id`` (all its observations
are skipped by the others). Each observation goes through the single-observation path, but
one whose object_id or site_id is not the tracklet's is rejected alone
(``tracklet_mismatch``), all of a tracklet with an empty ``tracklet_id`` as ``empty_id``, and
those of an unidentified tracklet (``object_id`` "", the shard of "") are counted as
``unidentified`` and kept out of the store and the fits (no data association yet).

``/diagnostics`` counters: ``received`` (every observation the callbacks saw, alone or in a
tracklet) = ``accepted`` + ``rejected`` + ``skipped_other_shard`` + ``held_for_unknown_site``
+ ``unidentified`` at every report (uncommitted ones are committed first);
``tracklets_received`` counts Tracklet messages; ``late_into_closed`` the accepted
observations stamped in a closed fixed period (fitted in the next window); ``batches``,
``last_batch_size`` (windows) and ``last_batch_seconds`` (wall) describe the batches,
``last_fit_seconds`` is the last batch's wall time per window.

Parameters (SI units):
  night_gap (s, 10800.0), nights_per_window (int, 2), window_mode ("silence" | "fixed",
  "silence"), window_period (s, 86400.0), window_alignment (s, 0.0), close_latency (s,
  1800.0), workers (int, 0), max_future (s, 86400.0),
  method ("hybrid" | "cartesian", "hybrid"), forces (str, "twobody,gravity4x4,sun,moon,srp"),
  mass (kg, 1733.4973), area (m^2, 65.65), cr (1.38251), step (s, 60.0),
  max_iterations (int, 25), solve_cr (bool, false), cr_sigma (0.0: none),
  shard_index (int, 0), shard_count (int, 1),
  diagnostics_period (s, 1.0), site_grace (s, 5.0), max_observations_per_object (int,
  50000), max_observations (int, 1000000), max_pending_fits (int, 2048: windows per batch),
  max_prior_age (s,
  2592000.0 = 30 days: an older previous estimate is not used), maneuver_detection (bool,
  true), maneuver_false_alarm_probability (1e-4 per object-night; also that of the residual
  chi-square test of every converged fit, ``core.fit_consistency``: a failing one is still
  published, its message saying so, counted ``fits_inconsistent``), maneuver_burn_direction
  ("free" | "no_radial" | "auto", "auto": any direction, no radial component (stationkeeping),
  or chosen by the data among free, no radial and one stationkeeping axis), maneuver_locate
  (bool, true), maneuver_boundary_gap (s, 300.0, > 0), maneuver_min_post_span (s, 3600.0,
  >= 0), maneuver_min_restart_span (s, 14400.0, >= 0: a post-burn test's detection whose
  located post-burn part spans less awaits the next night), maneuver_refine_windows (int, 3,
  >= 0: converged post-burn windows after the post-burn test's pass that refine the burn's
  estimate; 0 = none), history_span (s, 5184000.0 =
  60 days), history_max_estimates (int, 60), state_dir (str, "", memory only), eop_file
  (str, finals2000A path; "" = the table shipped by astropy-iers-data; a bad file refuses
  start-up, exit code 2). A retired parameter still
  given (``maneuver_radial_free``, now ``maneuver_burn_direction``) refuses start-up, as
  does a bad value of any (exit code 2).
"""

from __future__ import annotations

import functools
import math
import threading
import time
import traceback
import zlib
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from geosync_msgs.msg import AngularObservation, ManeuverEvent, OrbitEstimate, SensorSite, Tracklet
from geosync_propagator.conversions import epoch_from_stamp
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import PredictorConfig
from geosync_propagator.core.timescales import EopTable, Epoch
from geosync_propagator.ros_common import (
    LATCHED_QOS,
    MANEUVERS_TOPIC,
    OBSERVATION_KEEP_ALL_QOS,
    OBSERVATIONS_TOPIC,
    ORBIT_ESTIMATES_TOPIC,
    SENSOR_SITES_TOPIC,
    TRACKLETS_TOPIC,
    declare_checked,
    declare_eop_file,
    run_node,
)

from .core.batch import STATUS_INTERNAL_ERROR, BatchSettings
from .core.burn_location import LocationConfig
from .core.burn_refinement import REFINE_WINDOWS
from .core.characterisation import ElementRecord
from .core.fit_consistency import residual_consistency
from .core.fit_workers import FitWorkers
from .core.maneuver_tracking import (
    NOT_ASSESSED,
    NightTest,
    restart_label,
)
from .core.state_store import FILE_NAME, PendingFit, StateStore
from .core.tracking import (
    RADEC_FRAME_IDS,
    REASON_BAD_STAMP,
    REASON_EMPTY_ID,
    REASON_EOP,
    REASONS,
    WINDOW_MODES,
    Changes,
    TrackedObservation,
    TrackingConfig,
    TrackingStore,
    Window,
)
from .core.window_batch import fit_windows
from .core.window_fit import PriorEstimate, WindowFitConfig, WindowFitOutcome
from .estimate_messages import estimate_base, estimate_message
from .maneuver_messages import fill_characterisation
from .maneuver_worker import BURN_DIRECTIONS, ERROR_LOG_PERIOD_S, ManeuverWorker

METHODS = ("hybrid", "cartesian", "both")  # "both": one fit and one estimate per space
DIAGNOSTICS_TOPIC = "/diagnostics"
CLOSE_NIGHTS_SERVICE = "close_nights"
REJECTION_LOG_PERIOD_S = 5.0
#: Most observations held for unknown sites at once; beyond it they are rejected at once.
MAX_HELD = 10_000
#: s, longest an accepted observation waits for its batch to be committed (with state_dir).
COMMIT_PERIOD_S = 0.05
#: Observations per committed batch at most (a full batch is committed at once).
COMMIT_BATCH = 256
#: ns of clock time between two full conversions of the node's clock (``_now``).
CLOCK_REFRESH_NS = 1_000_000_000
#: Rejection of an observation of a tracklet that names another object or site (counted by
#: the node beside the store's ``REASONS``).
REASON_TRACKLET_MISMATCH = "tracklet_mismatch"
#: Parameters the node no longer has, and what replaced them: given (a params file, ``-p``),
#: they refuse start-up (rclpy would silently ignore an undeclared one).
RETIRED_PARAMETERS = {"maneuver_radial_free": "maneuver_burn_direction ('free' for true, "
                                              "'no_radial' for false, or 'auto')"}


def shard_of(object_id: str, shard_count: int) -> int:
    """Stable shard of ``object_id``: CRC-32 of its UTF-8 bytes modulo ``shard_count``."""
    return zlib.crc32(object_id.encode("utf-8")) % shard_count


def state_file_name(shard_index: int, shard_count: int) -> str:
    """File of the durable state in ``state_dir``: one per shard, so shards may share it."""
    if shard_count == 1:
        return FILE_NAME
    return FILE_NAME.replace(".db3", f"_shard{shard_index}of{shard_count}.db3")


#: ``AngularObservation.angle_type`` -> ``observation.ANGLE_TYPES``.
ANGLE_TYPES_BY_CODE = {AngularObservation.ANGLE_AZEL: "AZEL",
                       AngularObservation.ANGLE_RADEC: "RADEC"}


def tracked_observation(msg: AngularObservation, epoch: Epoch) -> TrackedObservation:
    """Return the tracking store's observation of ``msg`` received at ``epoch``.

    An unknown ``angle_type`` code, or a RADEC ``header.frame_id`` other than "gcrf" /
    "eme2000", is carried as a name the store refuses (``unknown_angle_type``,
    ``unknown_frame``), never guessed.
    """
    angle_type = ANGLE_TYPES_BY_CODE.get(msg.angle_type, f"code {msg.angle_type}")
    frame = (RADEC_FRAME_IDS.get(msg.header.frame_id, f"frame_id {msg.header.frame_id!r}")
             if angle_type == "RADEC" else "GCRF")
    return TrackedObservation(
        msg.object_id, msg.site_id, epoch, msg.azimuth, msg.elevation, msg.sigma_azimuth,
        msg.sigma_elevation, angle_type, msg.reduction, frame, msg.right_ascension,
        msg.declination, msg.sigma_right_ascension, msg.sigma_declination)


def prior_from_estimate(msg: OrbitEstimate, mass: float, area: float) -> PriorEstimate:
    """Return the :class:`PriorEstimate` (GCRF state at the stamp) of an estimate.

    The covariance is kept only if ``covariance_cartesian`` holds 36 finite values. A
    solved C_r (``srp_cr_area_to_mass_sigma`` > 0, a finite positive
    ``srp_cr_area_to_mass``, m^2/kg) becomes the estimate's C_r for this node's ``mass``
    (kg) and ``area`` (m^2): ``C_r = (C_r A/m) m / A``, so the SRP acceleration it was
    fitted with is kept, and its sigma likewise; else the configured C_r (None).
    """
    c = msg.cartesian
    state = np.array([c.position.x, c.position.y, c.position.z,
                      c.velocity.x, c.velocity.y, c.velocity.z])  # fmt: skip
    cov = np.asarray(msg.covariance_cartesian, dtype=float)
    covariance = cov.reshape(6, 6) if cov.size == 36 and np.all(np.isfinite(cov)) else None
    cram, sigma = msg.srp_cr_area_to_mass, msg.srp_cr_area_to_mass_sigma
    solved = (math.isfinite(cram) and cram > 0.0 and math.isfinite(sigma) and sigma > 0.0)
    return PriorEstimate(epoch_from_stamp(msg.header.stamp), state, covariance, msg.method,
                         *((cram * mass / area, sigma * mass / area) if solved else ()))


def _guarded(service: bool = False) -> Callable[[Callable], Callable]:
    """Make a node callback never raise (module docstring): log, count, keep running.

    A service callback (``service=True``, arguments ``request, response``) answers
    ``success=False`` with the exception as its message.
    """

    def decorate(method: Callable) -> Callable:
        @functools.wraps(method)
        def guarded(self: EstimatorNode, *args):
            try:
                return method(self, *args)
            except Exception as error:  # noqa: BLE001 - a callback must never raise
                text = self._report_error("callback", method.__name__, error)
                if not service:
                    return None
                response = args[-1]
                response.success, response.message = False, text
                return response

        return guarded

    return decorate


class EstimatorNode(ManeuverWorker, Node):
    """Tracks observations per object and publishes one batch fit per closed night."""

    def __init__(self, **node_options) -> None:
        super().__init__("estimator", **node_options)
        self._refuse_retired()
        positive = (1e-6, 1e9)
        self._tracking = TrackingConfig(
            gap_s=self._declare("night_gap", 10_800.0,
                                "s, a silence longer than this separates two nights", positive),
            nights_per_window=self._declare_int("nights_per_window", 2,
                                                "closed nights per fit window", 1, 1000),
            max_future_s=self._declare("max_future", 86_400.0,
                                       "s, reject stamps this far after the node's clock",
                                       positive),
            max_per_object=self._declare_int("max_observations_per_object", 50_000,
                                             "most retained observations of one object", 1,
                                             2**31 - 1),
            max_total=self._declare_int("max_observations", 1_000_000,
                                        "most retained observations in total", 1, 2**31 - 1),
            window_mode=self._declare("window_mode", "silence",
                                      f"how nights are cut, one of {WINDOW_MODES}"),
            window_period=self._declare("window_period", 86_400.0,
                                        "s, fixed mode: the length of a period", (1.0, 3.2e8)),
            window_alignment=self._declare("window_alignment", 0.0,
                                           "s, fixed mode: boundaries are this long after "
                                           "2000-01-01T00:00 UTC + k window_period",
                                           (-3.2e8, 3.2e8)),
            close_latency=self._declare("close_latency", 1800.0,
                                        "s, fixed mode: a period closes once the clock or a "
                                        "stamp passes its end by this", (0.0, 3.2e8)),
        )  # fmt: skip
        self._method = self._declare("method", "hybrid", f"state space fitted, one of {METHODS}")
        if self._method not in METHODS:
            raise ValueError(f"method {self._method!r} is not one of {METHODS}")
        self._spaces = ("hybrid", "cartesian") if self._method == "both" else (self._method,)
        self._forces = self._declare("forces", PredictorConfig.forces, "force-model list")
        self._mass = self._declare("mass", PredictorConfig.mass, "kg, spacecraft mass", positive)
        self._area = self._declare("area", PredictorConfig.area, "m^2, SRP area", positive)
        self._cr = self._declare("cr", PredictorConfig.cr, "reflectivity coefficient C_r",
                                 (0.0, 2.0))
        self._settings = BatchSettings(
            step=self._declare("step", 60.0, "s, fixed RK5 step",
                               (1.0, 3600.0)),
            max_iterations=self._declare_int("max_iterations", 25, "batch iteration limit",
                                             1, 1000),
            solve_cr=self._declare("solve_cr", False, "estimate each object's SRP "
                                   "coefficient C_r (a priori: cr)"),
            cr_sigma=self._declare("cr_sigma", 0.0, "a priori 1-sigma of a solved C_r; 0 = "
                                   "no a priori information", (0.0, 1e6)) or None,
        )  # fmt: skip
        if self._settings.solve_cr and "srp" not in self._forces.split(","):
            raise ValueError(f"solve_cr needs srp in forces ({self._forces!r})")
        self._shard_index = self._declare_int("shard_index", 0, "this node's shard", 0, 65535)
        self._shard_count = self._declare_int("shard_count", 1, "number of shards", 1, 65536)
        if self._shard_index >= self._shard_count:
            raise ValueError(f"shard_index {self._shard_index} must be < shard_count "
                             f"{self._shard_count}")  # fmt: skip
        # The latched sensor_sites sample and the first observations come from different
        # writers, so an observation can arrive before its site (seen with a bag replayed as
        # fast as possible): it is held this long for the site, then rejected.
        self._site_grace = self._declare(
            "site_grace", 5.0, "s (wall), hold observations of a not yet known site this long",
            (0.0, 3600.0))
        period = self._declare("diagnostics_period", 1.0, "s, /diagnostics period",
                               (0.01, 3600.0))
        self._max_pending = self._declare_int(
            "max_pending_fits", 2048, "most windows in flight (one batch); more ready windows "
            "wait for the next batch", 1, 1_000_000)
        workers = self._declare_int("workers", 0, "processes per batch; 0 or 1 = the worker "
                                    "thread", 0, 256)
        self._max_prior_age = self._declare(
            "max_prior_age", WindowFitConfig.max_prior_age,
            "s, a previous estimate whose gap to the window exceeds this is not used (IOD)",
            (0.0, 3.2e9))
        self._detection = self._declare(
            "maneuver_detection", True, "test each new night of an object against its "
            "previous converged estimate; on a burn, restart its track")
        self._false_alarm = self._declare(
            "maneuver_false_alarm_probability", 1e-4, "false-alarm probability per "
            "object-night of the maneuver tests (dimensionless)", (1e-12, 0.5))
        direction = self._declare(
            "maneuver_burn_direction", "auto", "burn estimate's direction, one of "
            f"{tuple(BURN_DIRECTIONS)}: any, no radial component (stationkeeping burns), or "
            "chosen by the data among free, no radial and one stationkeeping axis")
        if direction not in BURN_DIRECTIONS:
            raise ValueError(f"parameter 'maneuver_burn_direction': {direction!r} is not one "
                             f"of {tuple(BURN_DIRECTIONS)}")  # fmt: skip
        self._radial_free = BURN_DIRECTIONS[direction]
        locate = self._declare(
            "maneuver_locate", True, "locate a detected burn inside its night (the break "
            "between tracklets that best separates pre- from post-burn observations)")
        location = LocationConfig(
            boundary_gap=self._declare(
                "maneuver_boundary_gap", LocationConfig.boundary_gap, "s, least interval "
                "between consecutive observations that is a break between tracklets",
                positive),
            min_post_span=self._declare(
                "maneuver_min_post_span", LocationConfig.min_post_span, "s, least span of "
                "the night's observations after a break that is fitted alone (a shorter "
                "tail counts its expected chi-square)", (0.0, 1e9)),
            min_restart_span=self._declare(
                "maneuver_min_restart_span", LocationConfig.min_restart_span, "s, least span "
                "of a post-burn test's located post-burn part that restarts the track (a "
                "shorter one awaits the next night for the burn's estimate)",
                (0.0, 1e9)))  # fmt: skip
        self._location = location if locate else None
        self._refine_windows = self._declare_int(
            "maneuver_refine_windows", REFINE_WINDOWS, "converged post-burn windows that "
            "refine a burn's estimate after its post-burn test's pass (a revision each when "
            "its dv covariance is tighter); 0 = none", 0, 1_000_000)
        self._history_span = self._declare(
            "history_span", 60.0 * 86_400.0, "s, converged estimates (and burns) kept per "
            "object for its characterisation", (86_400.0, 3.2e9))
        self._history_max = self._declare_int(
            "history_max_estimates", 60, "most converged estimates kept per object", 1,
            100_000)
        state_dir = self._declare("state_dir", "", "directory of the durable state; '' = none")
        eop_file = declare_eop_file(self)
        # Refuse a bad force spec now, not at the first fit (ForceSpecError is a ValueError).
        try:
            ForceModel.from_spec(Epoch.from_utc_iso("2005-07-02T00:00:00Z"), self._forces,
                                 mass=self._mass, area=self._area, cr=self._cr)  # fmt: skip
        except ValueError as error:
            raise ValueError(f"parameter 'forces' ({self._forces!r}): {error}") from None

        self._store = TrackingStore(self._tracking)
        # StateStoreError (a ValueError): exit code 2. Shards keep one file each.
        settings = self._tracking.window_settings()
        self._state = (StateStore(state_dir, state_file_name(self._shard_index,
                                                             self._shard_count), settings)
                       if state_dir else None)  # fmt: skip
        self._clock_base: tuple[int, Epoch | None] = (0, None)  # (clock ns, its epoch)
        self._received = 0
        self._committed = 0  # accepted observations committed (all of them without state)
        self._restored = 0
        self._skipped_other_shard = 0
        self._tracklets_received = 0
        self._unidentified = 0  # observations of unidentified tracklets
        self._held: list[tuple[float, TrackedObservation]] = []  # (monotonic s, obs)
        self._waiting: deque[PendingFit] = deque()  # ready, not submitted (max_pending_fits)
        self._unsaved: deque[tuple[Changes, list[PendingFit]]] = deque()  # not committed yet
        self._lock = threading.Lock()  # guards the fields below (written by the worker)
        self._callback_errors = 0
        self._worker_errors = 0
        #: latest converged estimate per object (the fit's prior)
        self._previous: dict[str, PriorEstimate] = {}
        self._init_maneuvers()
        self._fits_run = 0
        self._fits_converged = 0
        self._fits_inconsistent = 0  # converged, but failing the residual chi-square test
        self._last_rms = float("nan")
        self._last_fit_seconds = float("nan")
        self._last_message = ""
        self._pending: set[Future] = set()  # the batch in flight (one at most)
        self._in_flight = 0  # windows of that batch
        self._batches = 0
        self._last_batch_size = 0
        self._last_batch_seconds = float("nan")
        self._closing = False
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="estimator_fit")
        self._fit_workers = FitWorkers(workers, eop_file) if workers > 1 else None
        if self._state is not None:
            self._restore(self._state)

        self._estimates = self.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                                LATCHED_QOS)  # fmt: skip
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._events = self.create_publisher(ManeuverEvent, MANEUVERS_TOPIC, LATCHED_QOS)
        # Sites first: when a site and an observation are ready in the same wait, the
        # executor takes them in creation order, so the site is known before it is needed.
        self.create_subscription(SensorSite, SENSOR_SITES_TOPIC, self._on_site, LATCHED_QOS)
        # Keep all: a burst deeper than the publishers' 1000 is not dropped (ros_common).
        self.create_subscription(AngularObservation, OBSERVATIONS_TOPIC, self._on_observation,
                                 OBSERVATION_KEEP_ALL_QOS)  # fmt: skip
        self.create_subscription(Tracklet, TRACKLETS_TOPIC, self._on_tracklet,
                                 OBSERVATION_KEEP_ALL_QOS)
        self.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC, self._on_estimate,
                                 LATCHED_QOS)  # fmt: skip
        self.create_service(Trigger, CLOSE_NIGHTS_SERVICE, self._on_close_nights)
        self.create_timer(period, self._publish_diagnostics)
        self.create_timer(COMMIT_PERIOD_S, self._on_commit_timer)
        self.add_on_set_parameters_callback(self._on_set_parameters)

    # --- parameters ----------------------------------------------------------------------
    def _refuse_retired(self) -> None:
        """Raise ValueError if a retired parameter was given (``RETIRED_PARAMETERS``)."""
        # rclpy has no public view of the overrides (params files, -p, parameter_overrides)
        given = sorted(set(self._parameter_overrides) & set(RETIRED_PARAMETERS))
        if given:
            raise ValueError("; ".join(f"parameter {name!r} is retired: use "
                                       f"{RETIRED_PARAMETERS[name]}" for name in given))

    def _declare(self, name: str, default, description: str,
                 floating: tuple[float, float] | None = None):
        return declare_checked(self, name, default, description, floating=floating)

    def _declare_int(self, name: str, default: int, description: str, low: int, high: int):
        return declare_checked(self, name, default, description, integer=(low, high))

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        names = ", ".join(p.name for p in parameters)
        return SetParametersResult(
            successful=False,
            reason=f"{names}: estimator parameters are read at start-up; restart the node")

    # --- start-up ------------------------------------------------------------------------
    def _restore(self, state: StateStore) -> None:
        """Rebuild the store, the priors and the fit queue from the durable state."""
        saved = state.load()
        for site_id, site in saved.sites.items():
            self._store.set_site(site_id, site)
        self._restored = self._store.restore(saved.reference, saved.marks, saved.observations,
                                             saved.closed_boundary)  # fmt: skip
        self._previous.update(saved.priors)
        for oid in {*saved.history, *saved.cuts}:
            history = self._history(oid)
            history.records = saved.history.get(oid, [])
            history.burns = saved.burns.get(oid, [])
            history.cut = saved.cuts.get(oid)
        self._open_burns.update(saved.open_burns)
        for oid, cut in saved.cuts.items():  # a kill -9 may have come before the cut's commit
            self._store.cut(oid, cut)
        self._waiting.extend(saved.pending)
        self.get_logger().info(
            f"restored from {state.path}: {self._restored} observations of "
            f"{len(self._store.object_ids())} objects, {len(saved.sites)} sites, "
            f"{len(saved.priors)} estimates, {len(saved.pending)} fits to run")

    # --- callbacks (executor thread) -----------------------------------------------------
    def _report_error(self, kind: str, where: str, error: Exception) -> str:
        """Log ``error`` as what it is (class, message, place; rate-limited) and count it."""
        frames = traceback.extract_tb(error.__traceback__)
        place = "".join(f", {f.filename.rsplit('/', 1)[-1]}:{f.lineno}" for f in frames[-1:])
        text = f"{type(error).__name__}: {error} (in {where}{place})"
        with self._lock:
            if kind == "callback":
                self._callback_errors += 1
            else:
                self._worker_errors += 1
        self.get_logger().error(f"{kind} error: {text}",
                                throttle_duration_sec=ERROR_LOG_PERIOD_S)  # fmt: skip
        return text

    @_guarded()
    def _on_site(self, msg: SensorSite) -> None:
        try:
            site = Site(msg.latitude, msg.longitude, msg.height, msg.site_id)
        except ValueError as error:
            self.get_logger().error(f"rejected site {msg.site_id!r}: {error}")
            return
        self._store.set_site(msg.site_id, site)
        if self._state is not None:
            self._state.save_site(msg.site_id, site)
        self._release_held(lambda since, obs: obs.site_id == msg.site_id)

    def _release_held(self, release: Callable[[float, TrackedObservation], bool]) -> None:
        """Add the held observations for which ``release(since, obs)`` holds (oldest first)."""
        keep, ready = [], []
        for item in self._held:
            (ready if release(*item) else keep).append(item)
        if not ready:
            return
        self._held = keep
        now = self._now()
        for _, obs in ready:
            self._add(obs, now)
        self._dispatch()

    def _expire_held(self) -> None:
        """Give observations held longer than site_grace to the store (-> unknown_site)."""
        deadline = time.monotonic() - self._site_grace
        if self._held and self._held[0][0] < deadline:
            self._release_held(lambda since, obs: since < deadline)

    def _now(self) -> Epoch | None:
        """Return the node's clock as an epoch; None while it reads zero (no /clock yet).

        The clock is converted (``epoch_from_stamp``, ~0.14 ms) once per CLOCK_REFRESH_NS of
        clock time and advanced by the elapsed POSIX seconds in between: exact but for a
        leap second inside that second (then <= 1 s off, for under 1 s).
        """
        now = self.get_clock().now()
        if now.nanoseconds == 0:
            return None
        base_ns, base = self._clock_base
        if base is None or not 0 <= now.nanoseconds - base_ns < CLOCK_REFRESH_NS:
            base_ns, base = now.nanoseconds, epoch_from_stamp(now.to_msg())
            self._clock_base = base_ns, base
        return base + (now.nanoseconds - base_ns) * 1e-9

    def _add(self, obs: TrackedObservation, now: Epoch | None) -> None:
        verdict = self._store.add(obs, now)
        if not verdict.accepted:
            self._log_rejection(obs.object_id, obs.site_id, verdict.reason)

    def _log_rejection(self, object_id: str, site_id: str, reason: str) -> None:
        self.get_logger().warn(
            f"rejected observation of {object_id!r} from {site_id!r}: {reason} "
            f"({sum(self._store.rejected.values())} rejected so far)",
            throttle_duration_sec=REJECTION_LOG_PERIOD_S)

    @_guarded()
    def _on_observation(self, msg: AngularObservation) -> None:
        self._ingest(msg, self._now())
        self._dispatch()

    @_guarded()
    def _on_tracklet(self, msg: Tracklet) -> None:
        """Ingest each observation of ``msg`` as if alone, but for the tracklet's own rules."""
        self._tracklets_received += 1
        if shard_of(msg.object_id, self._shard_count) != self._shard_index:
            self._received += len(msg.observations)
            self._skipped_other_shard += len(msg.observations)
            return
        now = self._now()  # once per tracklet: ~15 % of an observation's cost (cProfile)
        for obs in msg.observations:
            reason = (REASON_EMPTY_ID if not msg.tracklet_id
                      else REASON_TRACKLET_MISMATCH
                      if (obs.object_id, obs.site_id) != (msg.object_id, msg.site_id)
                      else "")  # fmt: skip
            if reason:
                self._received += 1
                self._store.count_rejection(reason)
                self._log_rejection(obs.object_id, obs.site_id,
                                    f"{reason} in tracklet {msg.tracklet_id!r}")
            elif not msg.object_id:
                self._received += 1
                self._unidentified += 1
            else:
                self._ingest(obs, now)
        self._dispatch()

    def _ingest(self, msg: AngularObservation, now: Epoch | None) -> None:
        """Count, validate and store (or hold for its site) one observation; no commit.

        ``now`` is the node's clock (``_now``) when the message arrived.
        """
        self._received += 1
        if shard_of(msg.object_id, self._shard_count) != self._shard_index:
            self._skipped_other_shard += 1
            return
        try:
            epoch = epoch_from_stamp(msg.header.stamp)
        except ValueError:
            self._store.count_rejection(REASON_BAD_STAMP)
            self._log_rejection(msg.object_id, msg.site_id, REASON_BAD_STAMP)
            return
        # The fit needs UT1 and polar motion at every observation: the range test of
        # EopTable.at (span_mjd, inclusive) without its interpolation (46 us, not 300 us).
        start, end = EopTable.default().span_mjd
        if not start <= epoch.mjd_utc() <= end:
            self._store.count_rejection(REASON_EOP)
            self._log_rejection(msg.object_id, msg.site_id, REASON_EOP)
            return
        obs = tracked_observation(msg, epoch)
        self._expire_held()
        if (obs.site_id and obs.site_id not in self._store.sites and self._site_grace > 0.0
                and len(self._held) < MAX_HELD):
            self._held.append((time.monotonic(), obs))  # until its site arrives (site_grace)
            return
        self._add(obs, now)

    @_guarded()
    def _on_estimate(self, msg: OrbitEstimate) -> None:
        """Keep a latched estimate (an earlier run's or this node's) if converged and newest."""
        if not msg.converged or shard_of(msg.object_id, self._shard_count) != self._shard_index:
            return
        prior = prior_from_estimate(msg, self._mass, self._area)
        with self._lock:
            current = self._previous.get(msg.object_id)
            if current is not None and not current.epoch < prior.epoch:
                return
            history = self._histories.get(msg.object_id)
            if history is not None and history.cut is not None and prior.epoch < history.cut:
                return  # a pre-burn estimate: never a prior after the burn
            self._previous[msg.object_id] = prior
            self._before.pop(msg.object_id, None)  # what lies between them is not known
        if self._state is not None:
            self._state.save_prior(msg.object_id, prior)

    @_guarded(service=True)
    def _on_close_nights(self, request: Trigger.Request,
                         response: Trigger.Response) -> Trigger.Response:
        self._store.close_nights()
        count = self._flush()
        response.success = True
        response.message = f"closed every open night; {count} window(s) queued for fitting"
        return response

    def _dispatch(self) -> None:
        """Commit now without state_dir, else once a batch is full (the timer does the rest)."""
        if self._state is None or self._store.accepted - self._committed >= COMMIT_BATCH:
            self._flush()

    @_guarded()
    def _on_commit_timer(self) -> None:
        self._flush()

    def _flush(self) -> int:
        """Commit the accepted observations and emitted windows; submit fits. Returns windows.

        Batches are committed oldest first; one whose commit raises (disk full, I/O error)
        stays queued with the later ones and is tried again at the next flush, so nothing
        is counted as accepted, or fitted, before it is durable.
        """
        now = self._now()
        if now is not None:
            self._store.advance_clock(now)  # fixed mode: periods the clock has passed
        with self._lock:
            cuts, self._new_cuts = self._new_cuts, []
        for object_id, epoch in cuts:  # burns the worker detected (already durable)
            self._store.cut(object_id, epoch)
        windows = self._store.pop_ready()
        emitted = [PendingFit(window, space) for window in windows for space in self._spaces]
        self._unsaved.append((self._store.pop_changes(), emitted))
        while self._unsaved:
            changes, fits = self._unsaved[0]
            if self._state is not None and (changes.added or changes.marks or fits):
                self._state.commit(self._store.reference, changes, fits)
            self._unsaved.popleft()
            self._committed += len(changes.added)
            self._waiting.extend(fits)
        self._submit_waiting()
        return len(windows)

    def _submit_waiting(self) -> None:
        """Submit the waiting windows as one batch if none is in flight (module docstring).

        At most ``max_pending_fits`` windows and one per object and state space (a second
        window of an object needs the first one's estimate as its prior): the others wait.
        """
        if self._closing or not self._waiting:
            return
        with self._lock:
            if self._pending:
                return
            batch: list[PendingFit] = []
            later: list[PendingFit] = []
            taken: set[tuple[str, str]] = set()
            while self._waiting and len(batch) < self._max_pending:
                fit = self._waiting.popleft()
                key = (fit.window.object_id, fit.space)
                (later if key in taken else batch).append(fit)
                taken.add(key)
            self._waiting.extendleft(reversed(later))
            sites = [tuple(self._store.sites[o.site_id] for o in fit.window.observations)
                     for fit in batch]  # fmt: skip
            future = self._worker.submit(self._run_batch, batch, sites)
            self._pending.add(future)
            self._in_flight = len(batch)
        future.add_done_callback(self._forget)

    def _forget(self, future: Future) -> None:
        with self._lock:
            self._pending.discard(future)
            self._in_flight = 0
        error = None if future.cancelled() else future.exception()
        if error is not None:
            self._report_error("worker", "fit", error)

    # --- fitting (worker thread) ---------------------------------------------------------
    def _run_batch(self, batch: list[PendingFit], sites: list[tuple[Site, ...]]) -> None:
        """Fit one batch, space by space; publish each estimate and forget it durably.

        Spaces in the order of ``method`` ("both": hybrid first, so each Cartesian fit
        starts from the hybrid estimate of its window, as the node always did). In the
        first space the windows' new nights are tested for a maneuver first (one fit per
        object-night, all of the batch in one call: ``_assess``); a window with a detection
        is fitted restarted (``maneuver_tracking.restart_job``), or not fitted when its burn
        awaits the next night (``_plan``: published with ``_awaiting_outcome``), the others
        exactly as without the test.
        """
        started = time.perf_counter()
        config = WindowFitConfig(forces=self._forces, mass=self._mass, area=self._area,
                                 cr=self._cr, settings=self._settings,
                                 apriori_scale=float(self._tracking.nights_per_window),
                                 max_prior_age=self._max_prior_age)  # fmt: skip
        for space in self._spaces:
            part = [self._restricted(fit, s)
                    for fit, s in zip(batch, sites, strict=True) if fit.space == space]
            if not part:
                continue
            part, tests, passed, jobs, awaited = self._plan(part, config,
                                                            space == self._spaces[0])
            run = [job for job in jobs if job is not None]
            try:
                fitted: list[WindowFitOutcome | str] = list(
                    fit_windows(run, space, config, self._fit_workers or 0)) if run else []
            except Exception as error:  # noqa: BLE001 - never raises, but the node survives
                fitted = [self._report_error("worker", "fit_windows", error)] * len(run)
            answers = iter(fitted)
            for (fit, _), job, test, ok, first in zip(part, jobs, tests, passed, awaited,
                                                      strict=True):  # fmt: skip
                burn = test if test is not None and test.detected else None
                if job is None:  # a burn awaiting the next night (ManeuverWorker._plan)
                    with self._lock:
                        pending = burn or self._open_burns[fit.window.object_id]
                    outcome, prior = self._awaiting_outcome(fit, pending), None
                else:
                    outcome, prior = next(answers), job.prior
                done = self._publish_fit(fit, outcome, prior, burn,
                                         ok is not None or first is not None)  # fmt: skip
                done.update(self._after_fit(fit, outcome, prior, burn, ok, config, first))
                if self._state is not None:
                    self._state.finish_fit(fit, **done)
        seconds = time.perf_counter() - started
        with self._lock:
            self._batches += 1
            self._last_batch_size = len(batch)
            self._last_batch_seconds = seconds
            self._last_fit_seconds = seconds / len(batch)

    def _publish_fit(self, fit: PendingFit, outcome: WindowFitOutcome | str,
                     start: PriorEstimate | None = None, restart: NightTest | None = None,
                     post_burn: bool = False) -> dict:
        """Publish the estimate of one fitted window, whatever happens (worker thread).

        ``outcome`` is the window's ``fit_windows`` outcome, or the text of an error that
        stopped its batch; ``start`` the estimate the fit was started from (its job's
        prior: the C_r of the fit's force model, ``fit_setup.with_cr``; the new
        estimate's C_r when the fit solved none, ``PriorEstimate.of_fit``); ``restart`` the
        detection the window was restarted after;
        ``post_burn``: the window passed the post-burn test (so neither is followed by the
        look-back estimate ``_before``: a burn lies before them). An
        exception while turning it into a message is reported (``worker_errors``) and
        published as STATUS_INTERNAL_ERROR with its class and message. Only publishing
        itself can still raise: ``_forget`` reports that from the future, which is always
        read. Returns the keyword arguments of ``StateStore.finish_fit`` (what to store).
        """
        window, space = fit.window, fit.space
        done: dict = {}
        inconsistent = False
        try:
            if isinstance(outcome, str):
                raise RuntimeError(outcome)
            estimate, result = self._message(window, space, outcome, restart), outcome.result
            if estimate.converged:
                test = residual_consistency(result, self._false_alarm)
                if not test.consistent:  # published, but nobody is left unaware of it
                    inconsistent = True
                    estimate.message = f"{estimate.message}; {test.describe()}"
                record = ElementRecord(result.epoch, result.hybrid, result.covariance_hybrid)
                with self._lock:
                    history = self._history(window.object_id)
                    done = {"record": record, "keep_from": history.add(record)}
                    verdict, count = history.characterise(), len(history.records)
                fill_characterisation(estimate, verdict, count)
        except Exception as error:  # noqa: BLE001 - the worker must survive any failure
            text = self._report_error("worker", "_message", error)
            estimate, result = self._failure(window, space, STATUS_INTERNAL_ERROR,
                                             f"internal error: {text}"), None  # fmt: skip
        with self._lock:
            self._fits_run += 1
            self._fits_inconsistent += inconsistent
            self._last_message = estimate.message
            if result is not None:
                self._last_rms = result.rms_rad
            fitted = PriorEstimate.of_fit(result, start) if estimate.converged else None
            self._keep_before(window.object_id, self._previous.get(window.object_id), fitted,
                              restart is None and not post_burn)  # fmt: skip
            if fitted is not None:
                self._fits_converged += 1
                self._previous[window.object_id] = fitted
            elif restart is not None:  # never start a later window from the pre-burn prior
                self._previous.pop(window.object_id, None)
            done["prior"] = self._previous.get(window.object_id)
        if restart is not None:
            done.update(drop_prior=not estimate.converged, cut=restart.first_post,
                        burn=restart.detected_at)
        if not self._closing:
            self._estimates.publish(estimate)
            text = (f"{window.object_id}: window {window.sequence} "
                    f"({len(window.observations)} obs, from "
                    f"{estimate.initial_guess or 'no start'}, gap "
                    f"{estimate.gap_since_previous:.0f} s): {estimate.message}")
            # one call site per severity: rclpy refuses a second severity at a call site
            if estimate.converged and not inconsistent:
                self.get_logger().info(text)
            else:
                self.get_logger().warn(text)
        return done

    def _message(self, window: Window, space: str, outcome: WindowFitOutcome,
                 restart: NightTest | None = None) -> OrbitEstimate:
        """Return the estimate message of ``outcome`` (the fit of ``window`` in ``space``).

        ``restart``: the detection the window was restarted after (its start, and the gap
        from the pre-burn estimate).
        """
        if outcome.result is None or outcome.force is None:
            msg = self._failure(window, space, outcome.status, outcome.message)
        else:
            # the C_r of the fit's force model: the prior's (fit_setup.with_cr)
            msg = estimate_message(window.object_id, window.start, window.end,
                                   outcome.result, outcome.force, outcome.force.cr,
                                   self._area, self._mass)  # fmt: skip
            msg.status, msg.converged = int(outcome.status), outcome.converged
            msg.message = outcome.message
        msg.initial_guess = outcome.initial_guess
        msg.apriori_weighted = outcome.apriori_weighted
        msg.gap_since_previous = float(outcome.gap)
        if restart is not None:
            msg.initial_guess = restart_label(outcome.initial_guess)
            # from the estimate tested (still the object's latest: this fit's comes after),
            # not restart.prior, which a burn located inside the night updated to t_c, to the
            # window's first observation after it (OrbitEstimate.msg): a burn located in the
            # previous night (the look-back) puts first_post before that estimate
            with self._lock:
                tested = self._previous.get(window.object_id, restart.prior)
            after = [o.epoch for o in window.observations if o.epoch - tested.epoch > 0.0]
            msg.gap_since_previous = float(after[0] - tested.epoch) if after else np.nan
        return msg

    # --- messages ------------------------------------------------------------------------
    def _failure(self, window: Window, space: str, status: int, message: str) -> OrbitEstimate:
        msg = estimate_base(window.object_id, window.start, window.end, window.fit_epoch,
                            space)  # fmt: skip
        msg.status, msg.converged, msg.message = status, False, message
        msg.observations_rejected = len(window.observations)
        return msg

    @_guarded()
    def _publish_diagnostics(self) -> None:
        self._expire_held()
        self._flush()  # so that received = accepted + rejected + skipped + held
        store = self._store
        with self._lock:
            values = {
                "received": self._received,
                "accepted": self._committed,
                "restored": self._restored,
                "out_of_order": store.out_of_order,
                "rejected": sum(store.rejected.values()),
                **{f"rejected.{reason}": store.rejected.get(reason, 0)
                   for reason in (*REASONS, REASON_TRACKLET_MISMATCH)},
                "skipped_other_shard": self._skipped_other_shard,
                "held_for_unknown_site": len(self._held),
                "unidentified": self._unidentified,
                "tracklets_received": self._tracklets_received,
                "late_into_closed": store.late_into_closed,
                "objects": len(store.object_ids()),
                "retained": store.retained,
                "fits_run": self._fits_run,
                "fits_converged": self._fits_converged,
                "fits_inconsistent": self._fits_inconsistent,
                "fits_pending": self._in_flight,
                "windows_waiting": len(self._waiting),
                "fit_queue_full": self._in_flight >= self._max_pending,
                "batches": self._batches,
                "last_batch_size": self._last_batch_size,
                "last_batch_seconds": self._last_batch_seconds,
                "callback_errors": self._callback_errors,
                "worker_errors": self._worker_errors,
                "last_rms_rad": self._last_rms,
                "last_fit_seconds": self._last_fit_seconds,
                "maneuvers_detected": self._maneuvers["detected"],
                "maneuver_nights_clear": self._maneuvers["clear"],
                "maneuver_assessment_failures": self._maneuvers["failed"],
                "maneuver_not_assessed": sum(self._maneuvers[r] for r in NOT_ASSESSED),
                "maneuvers_located_in_night": self._maneuvers["located"],
                "maneuvers_located_in_previous_night": self._maneuvers["located_previous"],
                "maneuver_location_failures": self._maneuvers["location_failed"],
                "maneuvers_refined": self._maneuvers["refined"],
                "maneuver_refinements_kept_back": self._maneuvers["refinement_kept_back"],
                **{f"maneuver_not_assessed.{r}": self._maneuvers[r] for r in NOT_ASSESSED},
            }
            message = self._last_message
            failed = self._fits_run > self._fits_converged
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if failed else DiagnosticStatus.OK,
            name=f"{self.get_fully_qualified_name()}: orbit estimation",
            hardware_id="geosync_estimator",
            message=message or "no fit yet",
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])  # fmt: skip
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def fits_pending(self) -> int:
        """Windows in flight (the batch being fitted)."""
        with self._lock:
            return self._in_flight

    def destroy_node(self) -> None:
        """Stop the worker (a running batch finishes), the fit processes, and destroy.

        With ``state_dir`` the last batch is committed and the dropped fits stay pending
        there (they run after the next start).
        """
        self._closing = True
        self._worker.shutdown(wait=True, cancel_futures=True)
        if self._fit_workers is not None:
            self._fit_workers.close()
        if self._state is not None:
            self._flush()
            self._state.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console-script entry point (``ros2 run geosync_estimator estimator_node``)."""
    return run_node(EstimatorNode, args)
