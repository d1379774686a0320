"""ROS 2 node: correlate unidentified tracklets with the catalogue (issue 12, item 2).

Subscribes ``detections`` (``geosync_msgs/Tracklet`` with an empty ``object_id``; remap the
sensor's ``tracklets`` onto it), ``orbit_estimates`` (latched: the catalogue, the newest
converged estimate per object) and ``sensor_sites`` (latched). Publishes one
``geosync_msgs/Association`` per accepted tracklet on ``associations`` and every ASSIGNED
(and later MATCHED) tracklet again on ``tracklets`` with its ``object_id`` (and its
observations') set, so that the estimator ingests it unchanged. All numerics are in
``core.association``; the initiation side is ``association_initiation``.

Batching: a tracklet waits until its scan can have closed: until the newest observation
received from its site is ``scan_latency`` s (data time) past the tracklet's last
observation, or until no tracklet has arrived for ``idle_flush`` s (wall time: the end of a
night or of a replay). A batch spans at most ``batch_span`` s of data time (the ready
tracklets ending within it of the earliest; the rest wait for the next batch, 0:
unbounded), so that its decisions do not depend on the replay speed (a bag played at once
would otherwise be one batch, and initiation would see nights ahead). The ready tracklets
are associated together, on a thread of their
own (one batch at a time: the executor keeps receiving tracklets, and acknowledging them to
their writers, while a batch is decided; one object per tracklet in each scan,
``core.association``). A tracklet arriving after its scan was decided is decided with the
next batch (on its own scan).

Bad input is rejected with a reason, counted and logged (rate-limited), never raised:
tracklets (``core.association.tracklet_problems``: empty id, unknown site, < 2
observations, NaN or out of range, mixed, unordered), estimates (empty id, non-finite
state, bad covariance, an unusable fitted C_r A/m: ``conversions.srp_product``, counted
also ``estimates_rejected_srp``; not converged ones are counted apart) and sites.

Empty catalogue: tracklets that arrive while the catalogue is empty are counted
``no_catalogue`` and kept (``waiting_for_catalogue`` 1) until an estimate arrives (it
restarts the ``idle_flush`` clock, so that the rest of a latched catalogue, delivered as a
burst, is there before they are decided) or ``catalogue_wait`` s (wall) have passed since
the first tracklet; after that wait, with
still no catalogue, they are decided NEW (NaN statistic, no candidate) and go to track
initiation, so that a survey can start from nothing (the first objects are initiated; later
tracklets are associated with them). ``pending`` counts them, and also the tracklets of
the batch being decided (``batch_in_flight``, running for ``batch_running_s`` s of wall
time), so that ``received`` is partitioned at every moment and a supervisor sees a long
batch progress. A tracklet of a site not known yet is held up to ``site_grace`` s (wall)
for its ``SensorSite`` (DDS does not order delivery across topics), then checked as any
other (``rejected_unknown_site`` if the site never came); held ones are counted in
``pending`` and in ``held_for_unknown_site``.

``/diagnostics`` (``association`` status, every ``diagnostics_period`` s): ``received``,
``assigned``, ``new``, ``ambiguous``, ``no_catalogue`` (waiting), ``pending``,
``rejected_<reason>``, ``catalogue_objects``, ``estimates_rejected``,
``estimates_not_converged``, ``sites``, ``sites_rejected``, ``waiting_for_catalogue``,
``batches``,
``last_batch_s`` (wall s of the last association), ``ack_timeouts`` (a batch's messages not
acknowledged by every reader within ``ack_timeout``; the batch thread publishes in runs of
``ACK_BATCH`` and waits for the acknowledgements in between, as the playback does),
``failures`` and ``failed_tracklets`` (an association that raised, e.g. an epoch outside
the EOP table: its tracklets are counted and logged, not retried).

Re-acquisition after a burn (``core.reacquisition``): the tracklets a batch leaves NEW are
tried again against the catalogued objects that got no ASSIGNED tracklet of their scan,
each covariance widened by one burn of sigma ``maneuver_sigma_v`` (m/s per RIC axis, or
one value for all; default 0.3, 0.3, 3.0; zeros disable the pass) at a time uniform since
its estimate, with the same gate and assignment. A re-acquired tracklet is published like
an ASSIGNED one (``Association`` ASSIGNED with ``maneuver_hypothesis`` true, the tracklet
on ``tracklets``) and counted in ``assigned`` and in ``reacquired``;
``reacquisition_failures`` counts a pass that raised (its tracklets stay NEW),
``last_reacquisition_s`` the wall s of the last pass.

Track initiation and no duplicates (``association_initiation``, whose docstring has the
decisions and counters): every NEW tracklet joins a bounded pool; a confirmed group becomes
a new object ``NEW-<site>-<tracklet id>`` (INITIATED decisions, its latched estimate, this
node catalogues it at once), or is a catalogued object mispredicted (an estimator's, or
one initiated here earlier; e.g. a high area-to-mass one, or after a burn the
re-acquisition missed): MATCHED decisions, and its tracklets FORWARDED on ``tracklets``
relabelled as ASSIGNED ones are (counted ``matched``). Unlinked ones get CLUTTER after
``initiation_horizon``.

Accounting: ``received = assigned + new + ambiguous + rejected_<reason> + failed_tracklets
+ pending`` at every moment (each tracklet's FIRST decision, or why it has none);
``matched`` is a counted subset of ``new`` (a NEW first decision, later MATCHED). The
tracklets republished on ``tracklets`` number ``assigned + matched``.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher

from geosync_estimator.association_initiation import Initiation
from geosync_estimator.association_messages import (
    all_new,
    first_decision,
    relabelled,
    tracklet_record,
)
from geosync_estimator.association_parameters import declare_association, declare_initiation
from geosync_estimator.core.association import Association as Decision
from geosync_estimator.core.association import (
    AssociationError,
    associate,
    tracklet_problems,
)
from geosync_estimator.core.reacquisition import DEFAULT_SIGMA_V, reacquire, sigma_v_ric
from geosync_msgs.msg import Association, OrbitEstimate, SensorSite, Tracklet
from geosync_propagator.conversions import SrpProductError, orbit_state_from_estimate
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.ros_common import (
    ASSOCIATIONS_TOPIC,
    LATCHED_QOS,
    OBSERVATION_KEEP_ALL_QOS,
    ORBIT_ESTIMATES_TOPIC,
    SENSOR_SITES_TOPIC,
    TRACKLET_QOS,
    TRACKLETS_TOPIC,
    declare_checked,
    declare_eop_file,
    describe_exception,
    guarded,
    run_node,
)
from geosync_sim_sensor.core.records import TrackletRecord

DETECTIONS_TOPIC = "detections"
ACK_BATCH = 50  # messages published between waits for the readers' acknowledgements
ACK_SLICE = Duration(seconds=0.2)
DIAGNOSTICS_TOPIC = "/diagnostics"
NANOSECONDS = 1_000_000_000


class _Counts(Counter):
    """Counters updated by the executor and the batch thread: updates and copies atomic."""

    def __init__(self) -> None:
        super().__init__()
        self._guard = threading.Lock()

    def add(self, key: str, n: int = 1) -> None:
        with self._guard:
            self[key] += n

    def put(self, key: str, value: float) -> None:
        with self._guard:
            self[key] = value

    def snapshot(self) -> dict[str, float]:
        with self._guard:
            return dict(self)


class AssociationNode(Node):
    """Buffers tracklets, associates them in batches, publishes the decisions (module doc).

    Attributes
    ----------
    counts : collections.Counter
        The ``/diagnostics`` counters (module docstring).

    """

    def __init__(self, **node_options) -> None:
        super().__init__("association", **node_options)
        declare_eop_file(self)
        self.config = declare_association(self)
        self.ack_timeout = declare_checked(self, "ack_timeout", 60.0, "s (wall), longest wait "
                                           "for the readers of associations and tracklets "
                                           "to acknowledge a batch's messages",
                                           (0.1, 86_400.0))  # fmt: skip
        self.site_grace = declare_checked(self, "site_grace", 5.0, "s (wall), hold a tracklet "
                                          "of a not yet known site this long for its "
                                          "SensorSite", (0.0, 3600.0))  # fmt: skip
        self.scan_latency = declare_checked(self, "scan_latency", 600.0, "s of data time "
                                            "after a tracklet before its scan is closed",
                                            (0.0, 86_400.0))  # fmt: skip
        self.batch_span = declare_checked(self, "batch_span", 10_800.0, "s of data time, "
                                          "longest span of one batch (0: unbounded)",
                                          (0.0, 1e9))  # fmt: skip
        self.idle_flush = declare_checked(self, "idle_flush", 5.0, "s of wall time without "
                                          "tracklets after which every waiting one is "
                                          "associated", (0.01, 3600.0))  # fmt: skip
        sigma_v = declare_checked(self, "maneuver_sigma_v", list(DEFAULT_SIGMA_V),
                                  "m/s, burn sigma per RIC axis (or one value) of the "
                                  "re-acquisition pass; zeros disable it")  # fmt: skip
        try:
            self.maneuver_sigma_v = sigma_v_ric(sigma_v)
        except AssociationError as error:
            raise ValueError(f"parameter 'maneuver_sigma_v': {error}") from None
        self.catalogue_wait = declare_checked(self, "catalogue_wait", 30.0, "s (wall) after "
                                              "the first tracklet to wait for a catalogue; "
                                              "then, with none, tracklets are decided NEW "
                                              "(into initiation)", (0.0, 1e9))  # fmt: skip
        self.initiation = declare_initiation(self, self.config.catalogue, self.maneuver_sigma_v)
        self._initiation = Initiation(self.initiation, self.get_logger())
        period = declare_checked(self, "diagnostics_period", 1.0, "s between /diagnostics",
                                 (0.01, 3600.0))  # fmt: skip
        self.counts = _Counts()
        # The batches run on their own thread, so that the executor keeps taking tracklets
        # (and acknowledging them to their writers) while one is decided: a batch of a whole
        # night with initiation can take tens of seconds.
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="association")
        self._batch: Future | None = None
        self._in_flight = (0, 0.0)  # tracklets of the batch being decided, its monotonic start
        self._unacked = 0  # messages the batch thread published since its last drain
        self._closing = False
        self._lock = threading.Lock()
        self._pending: list[tuple[TrackletRecord, Tracklet]] = []
        # (monotonic s of arrival, tracklet) of a site not known yet, for up to site_grace
        self._held: list[tuple[float, Tracklet]] = []
        self._newest: dict[str, int] = {}  # site -> newest observation stamp, POSIX ns
        self._last_arrival = time.monotonic()
        self._first_arrival: float | None = None  # monotonic s of the first tracklet
        self._catalogue: dict[str, OrbitState] = {}
        self._sites: dict[str, Site] = {}
        self._associations = self.create_publisher(Association, ASSOCIATIONS_TOPIC,
                                                   TRACKLET_QOS)  # fmt: skip
        self._tracklets = self.create_publisher(Tracklet, TRACKLETS_TOPIC, TRACKLET_QOS)
        self._estimates = self.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                                LATCHED_QOS)  # fmt: skip
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        # Sites first: rclpy serves ready subscriptions in creation order, and a source
        # publishes a site and its first tracklets back to back (site_grace covers the rest).
        self.create_subscription(SensorSite, SENSOR_SITES_TOPIC, self._on_site, LATCHED_QOS)
        self.create_subscription(Tracklet, DETECTIONS_TOPIC, self._on_tracklet,
                                 OBSERVATION_KEEP_ALL_QOS)  # fmt: skip
        self.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC, self._on_estimate,
                                 LATCHED_QOS)  # fmt: skip
        self.create_timer(min(0.5, self.idle_flush), self._on_timer)
        self.create_timer(period, self._publish_diagnostics)

    def _reject(self, what: str, reason: str, detail: str) -> None:
        self.counts.add(f"rejected_{reason}", 1)
        self.get_logger().error(f"rejected {what}: {detail}", throttle_duration_sec=10.0)

    @guarded
    def _on_tracklet(self, msg: Tracklet) -> None:
        self.counts.add("received", 1)
        with self._lock:
            if self._first_arrival is None:
                self._first_arrival = time.monotonic()
            if msg.site_id not in self._sites and msg.site_id and self.site_grace > 0.0:
                self._held.append((time.monotonic(), msg))  # until its site (site_grace)
                return
        self._accept(msg)

    def _accept(self, msg: Tracklet) -> None:
        """Check one received tracklet and queue it for association, or reject it."""
        record = tracklet_record(msg)
        with self._lock:
            sites = dict(self._sites)
        problems = tracklet_problems(record, sites)
        if problems:
            self._reject(f"tracklet {msg.tracklet_id!r}", problems[0].split(":")[0],
                         problems[0])  # fmt: skip
            return
        with self._lock:
            if not self._catalogue:
                self.counts.add("no_catalogue", 1)  # kept until the catalogue arrives
            self._pending.append((record, msg))
            last = record.observations[-1].stamp_ns
            self._newest[record.site_id] = max(self._newest.get(record.site_id, last), last)
            self._last_arrival = time.monotonic()

    @guarded
    def _on_estimate(self, estimate: OrbitEstimate) -> None:
        if not (estimate.converged and estimate.status == OrbitEstimate.STATUS_OK):
            self.counts.add("estimates_not_converged", 1)
            return
        try:
            orbit = orbit_state_from_estimate(estimate)
        except ValueError as error:
            self.counts.add("estimates_rejected", 1)
            if isinstance(error, SrpProductError):
                self.counts.add("estimates_rejected_srp", 1)
            self.get_logger().error(f"rejected estimate of {estimate.object_id!r}: {error}",
                                    throttle_duration_sec=10.0)  # fmt: skip
            return
        with self._lock:
            if not self._catalogue:  # the rest of a latched catalogue's burst is due
                self._last_arrival = time.monotonic()
            served = self._catalogue.get(estimate.object_id)
            if served is None or served.epoch <= orbit.epoch:
                self._catalogue[estimate.object_id] = orbit

    @guarded
    def _on_site(self, msg: SensorSite) -> None:
        try:
            if not msg.site_id:
                raise ValueError("empty site_id")
            site = Site(msg.latitude, msg.longitude, msg.height, msg.site_id)
        except ValueError as error:
            self.counts.add("sites_rejected", 1)
            self.get_logger().error(f"rejected site {msg.site_id!r}: {error}",
                                    throttle_duration_sec=10.0)  # fmt: skip
            return
        with self._lock:
            self._sites[msg.site_id] = site
        self._release_held(lambda held: held.site_id == msg.site_id)

    def _release_held(self, release: Callable[[Tracklet], bool]) -> None:
        """Accept (or reject, as unknown_site) the held tracklets ``release`` selects."""
        with self._lock:
            taken = [m for _, m in self._held if release(m)]
            self._held = [(t, m) for t, m in self._held if not release(m)]
        for held in taken:
            self._accept(held)

    def _ready(self) -> list[tuple[TrackletRecord, Tracklet]]:
        """Take the tracklets whose scans have closed (module docstring); lock held."""
        if self._waiting_for_catalogue():
            return []
        idle = time.monotonic() - self._last_arrival >= self.idle_flush
        latency = int(self.scan_latency * NANOSECONDS)
        ready = [p for p in self._pending if idle or p[0].observations[-1].stamp_ns
                 + latency <= self._newest[p[0].site_id]]  # fmt: skip
        if ready and self.batch_span > 0.0:  # data time: the replay speed changes nothing
            limit = min(p[0].observations[-1].stamp_ns for p in ready) + int(
                self.batch_span * NANOSECONDS)
            ready = [p for p in ready if p[0].observations[-1].stamp_ns <= limit]
        taken = {id(p[1]) for p in ready}
        self._pending = [p for p in self._pending if id(p[1]) not in taken]
        return ready

    def _waiting_for_catalogue(self) -> bool:
        """No catalogue yet, and ``catalogue_wait`` not over since the first tracklet."""
        return not self._catalogue and (self._first_arrival is None or time.monotonic()
                                        - self._first_arrival < self.catalogue_wait)

    @guarded
    def _on_timer(self) -> None:
        with self._lock:
            deadline = time.monotonic() - self.site_grace
            late = {id(m) for t, m in self._held if t <= deadline}
        self._release_held(lambda held: id(held) in late)
        if self._batch is not None and not self._batch.done():
            return  # one batch at a time; the tracklets arriving meanwhile wait for the next
        with self._lock:
            ready = self._ready()
            catalogue, sites = dict(self._catalogue), dict(self._sites)
        if ready:
            with self._lock:
                self._in_flight = (len(ready), time.monotonic())
            self._batch = self._worker.submit(self._decide, ready, catalogue, sites)
            self._batch.add_done_callback(self._batch_done)

    def _batch_done(self, future: Future) -> None:
        with self._lock:
            self._in_flight = (0, 0.0)
        error = None if future.cancelled() else future.exception()
        if error is not None:  # _decide catches what it expects: this is a defect, logged
            self.counts.add("failures", 1)
            self.get_logger().error(f"association batch failed: {describe_exception(error)}")

    def _decide(self, ready: list[tuple[TrackletRecord, Tracklet]],
                catalogue: dict[str, OrbitState], sites: dict[str, Site]) -> None:
        """Associate, re-acquire, initiate one batch and publish it (the batch thread)."""
        started = time.monotonic()
        records = [r for r, _ in ready]
        try:
            results = (associate(records, sites, catalogue, self.config) if catalogue
                       else all_new(records))  # fmt: skip
        except (AssociationError, ValueError) as error:  # e.g. an epoch outside the EOP table
            self.counts.add("failures", 1)
            self.counts.add("failed_tracklets", len(ready))
            self.get_logger().error(
                f"association of {len(ready)} tracklets failed (counted "
                f"failed_tracklets): {describe_exception(error)}"
            )
            return
        self.counts.add("batches", 1)
        self.counts.put("last_batch_s", round(time.monotonic() - started, 3))
        reacquired = self._reacquire(records, results, sites, catalogue) if catalogue else {}
        gate = self.config.gate
        fresh = []
        for k, ((record, msg), result) in enumerate(zip(ready, results, strict=True)):
            result = reacquired.get(k, result)
            self.counts.add(result.decision.lower(), 1)
            decision = first_decision(msg, result, gate)
            decision.maneuver_hypothesis = k in reacquired
            self.counts.add("reacquired", int(k in reacquired))
            self._send(self._associations, decision)
            if result.decision == Association.ASSIGNED:
                self._send(self._tracklets, relabelled(msg, result.object_id))
            elif result.decision == Association.NEW:
                fresh.append((record, msg, decision))
        self._initiate(fresh, sites)
        self._drain()

    def _send(self, publisher: Publisher, msg: Association | Tracklet) -> None:
        """Publish from the batch thread, pacing on the readers' acknowledgements.

        A batch publishes thousands of messages at once into writers ``TRACKLET_QOS`` deep
        (100): without pacing a reliable KEEP_LAST writer overwrites samples a slow reader
        has not acknowledged yet (lost for it). After every ``ACK_BATCH`` (< the depth)
        messages the thread waits until every matched reader holds them all.
        """
        publisher.publish(msg)
        self._unacked += 1
        if self._unacked >= ACK_BATCH:
            self._drain()

    def _drain(self) -> None:
        """Wait until every reader acknowledged everything sent (``ack_timeout`` at most)."""
        deadline = time.monotonic() + self.ack_timeout
        pending = [self._associations, self._tracklets]
        while pending and time.monotonic() < deadline and not self._closing:
            pending = [p for p in pending if not p.wait_for_all_acked(ACK_SLICE)]
        if pending and not self._closing:
            self.counts.add("ack_timeouts", 1)
            self.get_logger().error(f"readers of {[p.topic_name for p in pending]} did not "
                                    f"acknowledge within {self.ack_timeout} s (counted "
                                    "ack_timeouts): messages may be lost for them")  # fmt: skip
        self._unacked = 0

    def _reacquire(
        self,
        records: list[TrackletRecord],
        results: list[Decision],
        sites: dict[str, Site],
        catalogue: dict[str, OrbitState],
    ) -> dict[int, Decision]:
        """Re-acquire the batch's NEW tracklets (module docstring): index -> ASSIGNED one."""
        started = time.monotonic()
        try:
            found = reacquire(records, results, sites, catalogue, self.maneuver_sigma_v,
                              self.config)  # fmt: skip
        except (AssociationError, ValueError) as error:  # e.g. an epoch outside the EOP table
            self.counts.add("reacquisition_failures", 1)
            self.get_logger().error(f"re-acquisition of a batch failed (its tracklets stay "
                                    f"NEW): {describe_exception(error)}")  # fmt: skip
            return {}
        self.counts.put("last_reacquisition_s", round(time.monotonic() - started, 3))
        return {k: a for k, a in found.items() if a.decision == Association.ASSIGNED}

    def _initiate(self, fresh: list[tuple[TrackletRecord, Tracklet, Association]],
                  sites: dict[str, Site]) -> None:  # fmt: skip
        """Pool the NEW tracklets, link and promote; publish what it decided (module doc)."""
        started = time.monotonic()
        with self._lock:
            catalogue = dict(self._catalogue)
        out = self._initiation.step(fresh, sites, self.config, catalogue)
        self.counts.put("last_initiation_s", round(time.monotonic() - started, 3))
        for key, value in self._initiation.counts.items():
            self.counts.put(key, value)
        for estimate in out.estimates:
            self._estimates.publish(estimate)
        with self._lock:
            self._catalogue.update(out.catalogued)
        for decision in out.decisions:
            self._send(self._associations, decision)
        for msg in out.forwarded:
            self._send(self._tracklets, msg)

    @guarded
    def destroy_node(self) -> None:
        """Finish the batch in flight (its decisions are published), then destroy the node."""
        self._closing = True
        self._worker.shutdown(wait=True, cancel_futures=True)
        super().destroy_node()

    def _publish_diagnostics(self) -> None:
        with self._lock:
            values = self.counts.snapshot()
            in_flight, since = self._in_flight
            values["pending"] = len(self._pending) + len(self._held) + in_flight
            values["batch_in_flight"] = in_flight
            values["batch_running_s"] = round(time.monotonic() - since, 1) if in_flight else 0.0
            values["held_for_unknown_site"] = len(self._held)
            values["pool"] = len(self._initiation)
            values["waiting_for_catalogue"] = int(self._waiting_for_catalogue())
            values["catalogue_objects"] = len(self._catalogue)
            values["sites"] = len(self._sites)
        failed = values.get("failures", 0) > 0
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if failed else DiagnosticStatus.OK,
            name=f"{self.get_fully_qualified_name()}: association",
            message="association failures (see log)" if failed else "ok",
            hardware_id="geosync",
            values=[KeyValue(key=k, value=str(v)) for k, v in sorted(values.items())],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)


def main(args: list[str] | None = None) -> int:
    """Run the association node until SIGINT/SIGTERM (exit 0) or a bad configuration (2)."""
    return run_node(AssociationNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
