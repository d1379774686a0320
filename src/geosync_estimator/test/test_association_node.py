"""association_node over real DDS: unlabelled tracklets in, decisions and relabelled out.

The last test initiates a new object from the simulator's unlabelled tracklets (two sites,
stars): INITIATED decisions, its latched OrbitEstimate, its later tracklets ASSIGNED to it,
the stars CLUTTER.

A real ``AssociationNode`` and a peer node in one process, talking over DDS: the peer
publishes the site and the catalogue (latched) and tracklets on ``detections``, and reads
``associations``, ``tracklets`` and ``/diagnostics``. The tracklets are noise-free samples
of the catalogue orbits' own two-body prediction (``predict_catalogue`` on a 60 s grid), so
the true pairs have d^2 ~ 0 (test_association) and the decisions are certain.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from scipy.stats import chi2

from geosync_estimator.association_node import (
    ASSOCIATIONS_TOPIC,
    DETECTIONS_TOPIC,
    DIAGNOSTICS_TOPIC,
    AssociationNode,
)
from geosync_msgs.msg import AngularObservation, Association, OrbitEstimate, SensorSite, Tracklet
from geosync_propagator.conversions import SRP_PRODUCT_FLOOR, stamp_from_epoch
from geosync_propagator.core.catalogue_prediction import CatalogueConfig, predict_catalogue
from geosync_propagator.core.constants import GM_EGM96
from geosync_propagator.core.elements import convert
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch
from geosync_propagator.ros_common import (
    LATCHED_QOS,
    ORBIT_ESTIMATES_TOPIC,
    SENSOR_SITES_TOPIC,
    TRACKLET_QOS,
    TRACKLETS_TOPIC,
)
from geosync_sim_sensor.conversions import site_to_msg, tracklet_to_msg
from geosync_sim_sensor.core.catalogue import (
    NETWORK_SITES,
    generate_population,
    semimajor_axis,
    survey_schedule,
)
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import ObjectSpec, Scenario
from geosync_sim_sensor.core.scenario_sections import Burn, DetectionsSpec
from geosync_sim_sensor.core.simulator import simulate

OGS = Site.from_degrees(28.3003, -16.5122, 2393.0, "OGS")
START = Epoch.from_utc_iso("2016-01-01T20:00:00Z")
SIGMA = 2.0 * math.pi / 648_000.0  # 2 arcsec, rad
#: Generous (the 2-core machine is shared): DDS delivery inside one process takes ms, one
#: association of 3 objects well under a second.
TIMEOUT_S = 60.0
# Two co-located clusters seen from OGS (generate_population(300, 1): clusters 6 and 8).
OBJECTS = [o.spec for o in generate_population(300, 1) if o.cluster in (6, 8)]
COVARIANCE = np.diag([100.0**2] * 3 + [0.01**2] * 3)  # m^2, m^2/s^2: 100 m, 1 cm/s


def _states() -> np.ndarray:
    return np.array([convert(np.array(o.keplerian), "keplerian", "cartesian", mu=GM_EGM96)
                     for o in OBJECTS])  # fmt: skip


def _estimate(name: str, state: np.ndarray, converged: bool = True) -> OrbitEstimate:
    msg = OrbitEstimate(object_id=name, method="cartesian", converged=converged,
                        status=OrbitEstimate.STATUS_OK if converged
                        else OrbitEstimate.STATUS_DIVERGED)  # fmt: skip
    msg.header.stamp = stamp_from_epoch(START)
    msg.header.frame_id = "gcrf"
    p, v = msg.cartesian.position, msg.cartesian.velocity
    p.x, p.y, p.z = (float(x) for x in state[:3])
    v.x, v.y, v.z = (float(x) for x in state[3:])
    msg.covariance_cartesian = COVARIANCE.ravel().tolist()
    return msg


def _tracklet(tracklet_id: str, angles: np.ndarray, first: int,
              site_id: str = "OGS") -> Tracklet:  # fmt: skip
    """A tracklet of the (K, 2) az/el ``angles``, minute ``first`` on, 60 s apart."""
    observations = []
    for k, (az, el) in enumerate(angles):
        obs = AngularObservation(site_id=site_id, azimuth=float(az % (2 * math.pi)),
                                 elevation=float(el), sigma_azimuth=SIGMA,
                                 sigma_elevation=SIGMA)  # fmt: skip
        obs.header.stamp = stamp_from_epoch(START + 60.0 * (first + k))
        obs.header.frame_id = f"{site_id}_enu"
        observations.append(obs)
    msg = Tracklet(tracklet_id=tracklet_id, site_id=site_id, observations=observations)
    msg.header = observations[0].header
    return msg


GEO_EPOCH = "2016-01-01T00:00:00Z"


def _geo_spec(object_id: str, longitude: float, i_deg: float = 0.1,
              maneuvers: tuple = ()) -> ObjectSpec:  # fmt: skip
    """A near-stationary two-body object at ``longitude`` deg east at GEO_EPOCH."""
    gmst = math.degrees(greenwich_sidereal_angle(Epoch.from_utc_iso(GEO_EPOCH)))
    return ObjectSpec(id=object_id, epoch=GEO_EPOCH, a_m=semimajor_axis(0.0, False), e=3e-4,
                      i_deg=i_deg, raan_deg=0.0, argp_deg=0.0, forces="twobody",
                      mean_anomaly_deg=(longitude + gmst) % 360.0,
                      maneuvers=maneuvers)  # fmt: skip

class _Peer:
    """The association node and a peer publishing its inputs and reading its outputs."""

    def __init__(self, context, idle_flush: float = 1.0, extra: tuple = ()) -> None:
        self.node = AssociationNode(context=context, parameter_overrides=[
            Parameter("forces", value="twobody"), Parameter("idle_flush", value=idle_flush),
            Parameter("scan_latency", value=600.0),
            Parameter("diagnostics_period", value=0.2), *extra])  # fmt: skip
        self.peer = rclpy.create_node("association_peer", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        for node in (self.node, self.peer):
            self.executor.add_node(node)
        self.sites = self.peer.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        self.estimates = self.peer.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                                    LATCHED_QOS)  # fmt: skip
        self.detections = self.peer.create_publisher(Tracklet, DETECTIONS_TOPIC, TRACKLET_QOS)
        self.associations: list[Association] = []
        self.relabelled: list[Tracklet] = []
        self.report: dict[str, str] = {}
        self.published: list[OrbitEstimate] = []
        self.peer.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                      self.published.append, LATCHED_QOS)  # fmt: skip
        self.peer.create_subscription(Association, ASSOCIATIONS_TOPIC,
                                      self.associations.append, TRACKLET_QOS)  # fmt: skip
        self.peer.create_subscription(Tracklet, TRACKLETS_TOPIC, self.relabelled.append,
                                      TRACKLET_QOS)  # fmt: skip
        self.peer.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_report, 10)
        self.spin_until(
            lambda: (
                self.detections.get_subscription_count() == 1
                and self.peer.count_subscribers(TRACKLETS_TOPIC) >= 1
                and self.node.count_subscribers(ASSOCIATIONS_TOPIC) >= 1
            )
        )

    def _on_report(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(": association"):
                self.report = {kv.key: kv.value for kv in status.values}

    def count(self, key: str) -> int:
        return int(self.report.get(key, "0"))

    def spin_until(self, done, timeout_s: float = TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        assert done()

    def close(self) -> None:
        self.executor.shutdown()
        for node in (self.node, self.peer):
            node.destroy_node()


def _publish_inputs(graph: _Peer, states: np.ndarray) -> None:
    graph.sites.publish(SensorSite(site_id="OGS", latitude=OGS.lat, longitude=OGS.lon,
                                   height=OGS.h))  # fmt: skip
    for o, state in zip(OBJECTS, states, strict=True):
        graph.estimates.publish(_estimate(o.id, state))
    graph.spin_until(lambda: "OGS" in graph.node._sites
                     and len(graph.node._catalogue) == len(OBJECTS))  # fmt: skip


def _catalogued(graph: _Peer) -> np.ndarray:
    """Publish the site and the catalogue; return its (objects, 50, 2) az/el from OGS on a
    60 s grid from START (the catalogue's own two-body prediction: d^2 ~ 0)."""
    states = _states()
    _publish_inputs(graph, states)
    orbits = [OrbitState(START, s, COVARIANCE) for s in states]
    return predict_catalogue(orbits, OGS, START, 60.0, 50,
                             config=CatalogueConfig(forces="twobody")).angles  # fmt: skip


def test_a_scan_is_decided_once_the_data_time_passes_its_latency(ros_context):
    """idle_flush 1 h: only data time closes scans. A tracklet at minute 30 waits while the
    next one is within scan_latency (600 s) of it, and is decided when one 15 min later
    arrives; that last one still waits (its own scan is open)."""
    graph = _Peer(ros_context, idle_flush=3600.0)
    try:
        angles = _catalogued(graph)
        graph.detections.publish(_tracklet("OGS-a", angles[0, 30:34], 30))
        graph.detections.publish(_tracklet("OGS-b", angles[1, 35:39], 35))  # +5 min
        graph.spin_until(lambda: graph.count("received") == 2)
        time.sleep(1.0)  # several timer periods (0.5 s): nothing is ready
        graph.spin_until(lambda: graph.count("pending") == 2)
        assert graph.associations == []
        graph.detections.publish(_tracklet("OGS-c", angles[2, 46:50], 46))  # +16 min
        graph.spin_until(lambda: len(graph.associations) == 2)
        assert {a.tracklet_id: a.object_id for a in graph.associations} == {
            "OGS-a": OBJECTS[0].id, "OGS-b": OBJECTS[1].id}  # fmt: skip
        graph.spin_until(lambda: graph.count("pending") == 1 and graph.count("batches") == 1)
    finally:
        graph.close()


def test_a_batch_spans_at_most_batch_span_of_data_time(ros_context):
    """Three tracklets ending at minutes 3, 23 and 49, all there when idle_flush (1 s) fires:
    with batch_span 600 s each batch takes those ending within 10 min of its earliest, so
    three batches (one would take all three without the bound), each tracklet ASSIGNED."""
    graph = _Peer(ros_context, extra=(Parameter("batch_span", value=600.0),))
    try:
        angles = _catalogued(graph)
        for n, first in enumerate((0, 20, 46)):
            graph.detections.publish(_tracklet(f"OGS-{n}", angles[n, first:first + 4],
                                               first))  # fmt: skip
        graph.spin_until(lambda: len(graph.associations) == 3 and graph.count("batches") == 3)
        assert {a.tracklet_id: (a.decision, a.object_id) for a in graph.associations} == {
            f"OGS-{n}": (Association.ASSIGNED, OBJECTS[n].id) for n in range(3)}
    finally:
        graph.close()


def test_a_tracklet_before_its_site_is_held_then_associated(ros_context):
    """DDS does not order delivery across topics: a tracklet that arrives before its
    SensorSite is held (counted pending and held_for_unknown_site), not rejected, and is
    associated once the site arrives (site_grace 60 s: far longer than the test's steps)."""
    graph = _Peer(ros_context, extra=(Parameter("site_grace", value=60.0),))
    try:
        states = _states()
        for o, state in zip(OBJECTS, states, strict=True):
            graph.estimates.publish(_estimate(o.id, state))
        graph.spin_until(lambda: len(graph.node._catalogue) == len(OBJECTS))
        orbits = [OrbitState(START, s, COVARIANCE) for s in states]
        pred = predict_catalogue(orbits, OGS, START, 60.0, 34,
                                 config=CatalogueConfig(forces="twobody"))  # fmt: skip
        graph.detections.publish(_tracklet("OGS-early", pred.angles[0, 30:34], 30))
        graph.spin_until(lambda: graph.count("held_for_unknown_site") == 1
                         and graph.count("pending") == 1)  # fmt: skip
        time.sleep(1.5)  # longer than idle_flush (1 s): a held tracklet is not decided
        assert graph.associations == [] and graph.count("rejected_unknown_site") == 0
        graph.sites.publish(SensorSite(site_id="OGS", latitude=OGS.lat, longitude=OGS.lon,
                                       height=OGS.h))  # fmt: skip
        graph.spin_until(lambda: len(graph.associations) == 1)
        a = graph.associations[0]
        assert (a.tracklet_id, a.decision, a.object_id) == ("OGS-early", Association.ASSIGNED,
                                                            OBJECTS[0].id)  # fmt: skip
        graph.spin_until(lambda: graph.count("held_for_unknown_site") == 0
                         and graph.count("assigned") == 1 and graph.count("pending") == 0)
        assert graph.count("rejected_unknown_site") == 0
    finally:
        graph.close()

def test_association_node_assigns_relabels_and_counts(ros_context):
    """Tracklets before the catalogue wait (no_catalogue); then the cluster members are
    assigned to their own objects and republished with their ids, a star is NEW, bad
    tracklets and a diverged estimate are counted by reason, nothing else published. The
    tracklet of a site that never comes is held site_grace (0.5 s), then rejected."""
    graph = _Peer(ros_context, extra=(Parameter("site_grace", value=0.5),))
    try:
        states = _states()
        config = CatalogueConfig(forces="twobody")
        orbits = [OrbitState(START, s, COVARIANCE) for s in states]
        pred = predict_catalogue(orbits, OGS, START, 60.0, 34, config=config)
        good = [_tracklet(f"OGS-{n}", pred.angles[n, 30:34], 30) for n in range(len(OBJECTS))]
        star = _tracklet("OGS-star", np.array([[1.0 + 1e-5 * k, 0.5] for k in range(4)]), 30)
        nan = _tracklet("OGS-nan", pred.angles[0, 30:34], 30)
        nan.observations[1].elevation = math.nan
        unknown = _tracklet("HAL-1", pred.angles[0, 30:34], 30, site_id="HAL")
        single = _tracklet("OGS-single", pred.angles[0, 30:31], 30)
        graph.sites.publish(SensorSite(site_id="OGS", latitude=OGS.lat, longitude=OGS.lon,
                                       height=OGS.h))  # fmt: skip
        graph.spin_until(lambda: "OGS" in graph.node._sites)
        sent = [*good, star, nan, unknown, single]
        for msg in sent:
            graph.detections.publish(msg)
        waiting = len(good) + 1
        graph.spin_until(lambda: graph.count("received") == len(sent)
                         and graph.count("no_catalogue") == waiting)  # fmt: skip
        time.sleep(1.5)  # longer than idle_flush: nothing may be decided without a catalogue
        # (catalogue_wait, 30 s by default from the first tracklet, is not over)
        graph.spin_until(lambda: graph.count("pending") == waiting
                         and graph.count("waiting_for_catalogue") == 1)  # fmt: skip
        assert graph.associations == [] and graph.relabelled == []
        for o, state in zip(OBJECTS, states, strict=True):
            graph.estimates.publish(_estimate(o.id, state))
        graph.estimates.publish(_estimate("DIVERGED", states[0] + 1e5, converged=False))
        graph.spin_until(lambda: len(graph.associations) == waiting
                         and len(graph.relabelled) == len(good))  # fmt: skip
        decisions = {a.tracklet_id: a for a in graph.associations}
        for n, o in enumerate(OBJECTS):
            a = decisions[f"OGS-{n}"]
            assert (a.decision, a.object_id, a.site_id, a.dof) == (Association.ASSIGNED, o.id,
                                                                   "OGS", 4)  # fmt: skip
            assert a.statistic < 1e-3 <= a.gate  # noise-free: d^2 ~ 0 (test_association)
            assert a.tracklet_stamp == good[n].header.stamp
        assert decisions["OGS-star"].decision == Association.NEW
        assert decisions["OGS-star"].object_id == ""
        by_id = {t.tracklet_id: t for t in graph.relabelled}
        for n, o in enumerate(OBJECTS):
            t = by_id[f"OGS-{n}"]
            assert t.object_id == o.id and {x.object_id for x in t.observations} == {o.id}
            assert [x.azimuth for x in t.observations] == [x.azimuth for x in good[n].observations]
        graph.spin_until(lambda: graph.count("assigned") == len(good))
        expected = {
            "received": len(sent),
            "assigned": len(good),
            "new": 1,
            "ambiguous": 0,
            "rejected_invalid_observation": 1,
            "rejected_unknown_site": 1,
            "rejected_too_few_observations": 1,
            "estimates_not_converged": 1,
            "catalogue_objects": len(OBJECTS),
            "pending": 0,
            "waiting_for_catalogue": 0,
            "batches": 1,
        }
        assert {k: graph.count(k) for k in expected} == expected
    finally:
        graph.close()


def test_a_fitted_srp_product_below_zero_is_used_within_3_sigma_else_refused(ros_context):
    """conversions.srp_product, as the node applies it: -0.01 +- 0.01 m^2/kg (1 sigma below
    zero) is catalogued (predicted without SRP); -0.05 +- 0.01 (5 sigma) and NaN are refused,
    counted estimates_rejected and estimates_rejected_srp."""
    graph = _Peer(ros_context)
    try:
        states = _states()
        for name, value, sigma in (("WITHIN", -0.01, 0.01), ("BELOW", -0.05, 0.01),
                                   ("NAN", math.nan, 0.01)):
            estimate = _estimate(name, states[0])
            estimate.srp_cr_area_to_mass = value
            estimate.srp_cr_area_to_mass_sigma = sigma
            graph.estimates.publish(estimate)
        graph.spin_until(lambda: graph.count("estimates_rejected") == 2
                         and graph.count("catalogue_objects") == 1)  # fmt: skip
        assert graph.count("estimates_rejected_srp") == 2
        assert graph.node._catalogue["WITHIN"].cr_area_to_mass == SRP_PRODUCT_FLOOR
    finally:
        graph.close()


@pytest.mark.slow
def test_a_survey_from_an_empty_catalogue_initiates_its_objects(ros_context):
    """No catalogue at all: the tracklets of one 4-h night of a near-stationary object from
    OGS and SAAO wait catalogue_wait (3 s of wall time from the first), then go NEW (no
    candidate: NaN d^2) into initiation, and the object is initiated: INITIATED decisions of
    one new id and its latched estimate; the tracklets decided after the promotion are
    ASSIGNED to it."""
    sim = simulate(Scenario(sites=(NETWORK_SITES[0], NETWORK_SITES[3]),
                            objects=(_geo_spec("UNCAT", 0.0),),
                            schedule=replace(survey_schedule(GEO_EPOCH, 1),
                                             night_length_h=4.0),
                            detections=DetectionsSpec(labelled=False)))  # fmt: skip
    graph = _Peer(ros_context, extra=(Parameter("catalogue_wait", value=3.0),))
    try:
        for site in sim.sites:
            graph.sites.publish(site_to_msg(site))
        graph.spin_until(lambda: len(graph.node._sites) == 2)
        for t in sim.tracklets:
            graph.detections.publish(tracklet_to_msg(t))
        graph.spin_until(lambda: graph.count("waiting_for_catalogue") == 1)
        ours = {t.tracklet_id for t in sim.tracklets}
        graph.spin_until(lambda: graph.published and graph.count("pending") == 0
                         and ours <= {a.tracklet_id for a in graph.associations})
        assert graph.count("waiting_for_catalogue") == 0
        assert graph.count("no_catalogue") >= 1 and graph.count("initiation_initiated") == 1
        initiated = [a for a in graph.associations if a.decision == Association.INITIATED]
        (new_id,) = {a.object_id for a in initiated}
        assert len(initiated) >= 3  # min_tracklets
        assert [e.object_id for e in graph.published] == [new_id]
        first = {a.tracklet_id: a for a in graph.associations
                 if a.decision in (Association.NEW, Association.ASSIGNED)}  # fmt: skip
        assert set(first) == ours
        assert all(a.object_id == new_id for a in first.values()
                   if a.decision == Association.ASSIGNED)  # fmt: skip
        assert all(math.isnan(a.statistic) and a.candidates == 0 for a in first.values()
                   if a.tracklet_id in {i.tracklet_id for i in initiated})  # fmt: skip
    finally:
        graph.close()


@pytest.mark.slow
def test_new_object_initiated_from_unlabelled_tracklets_and_stars_judged_clutter(ros_context):
    """A catalogued object and an uncatalogued one (near-stationary) over two 4-h nights
    from OGS and SAAO, with stars: night 1's tracklets of the new object are INITIATED into
    one new id (or, decided after its promotion, ASSIGNED to it) with a converged, latched
    estimate; night 2's are ASSIGNED to it; the stars
    get NEW, then CLUTTER once the data is more than initiation_horizon (3 h) past them."""
    epoch = GEO_EPOCH
    spec = _geo_spec

    sites = (NETWORK_SITES[0], NETWORK_SITES[3])
    sim = simulate(Scenario(sites=sites, objects=(spec("UNCAT", 0.0), spec("CAT", 10.0)),
                            schedule=replace(survey_schedule(epoch, 2), night_length_h=4.0),
                            detections=DetectionsSpec(labelled=False, false_per_hour=3.0)))
    truth = sim.detection_truth
    cat = sim.truth["CAT"]
    graph = _Peer(ros_context, extra=(Parameter("initiation_horizon", value=3 * 3600.0),))
    try:
        for site in sim.sites:
            graph.sites.publish(site_to_msg(site))
        first = Epoch.from_utc_posix(*divmod(int(cat.stamps_ns[0]), 10**9))
        catalogued = _estimate("CAT", cat.states[0])
        catalogued.header.stamp = stamp_from_epoch(first)
        graph.estimates.publish(catalogued)
        graph.spin_until(lambda: len(graph.node._sites) == 2 and graph.node._catalogue)
        nights = {}
        for t in sim.tracklets:  # the nights are ~20 h apart: split at 12 h
            late = t.observations[0].stamp_ns - sim.tracklets[0].observations[0].stamp_ns
            nights.setdefault(late > 12 * 3600 * 10**9, []).append(t)
        for t in nights[False]:
            graph.detections.publish(tracklet_to_msg(t))
        initiated = lambda: [a for a in graph.associations  # noqa: E731
                             if a.decision == Association.INITIATED]
        graph.spin_until(lambda: initiated() and graph.published)
        graph.spin_until(lambda: graph.count("pending") == 0 and graph.count("batches") >= 1)
        uncat = [t for t in nights[False] if truth[t.tracklet_id] == "UNCAT"]
        ids = {a.object_id for a in initiated()}
        assert len(ids) == 1
        (new_id,) = ids
        # Each is INITIATED (in the pool when the object was promoted) or, decided after,
        # ASSIGNED to the new object; the promotion needed at least min_tracklets (3).
        final = lambda: {a.tracklet_id: (a.decision, a.object_id)  # noqa: E731
                         for a in graph.associations if a.decision != Association.NEW}
        graph.spin_until(lambda: {t.tracklet_id for t in uncat} <= set(final()))
        assert {final()[t.tracklet_id][1] for t in uncat} == {new_id}
        assert len(initiated()) >= 3
        estimate = next(e for e in graph.published if e.object_id == new_id)
        assert estimate.converged and estimate.status == OrbitEstimate.STATUS_OK
        assert estimate.initial_guess == "track initiation"
        assert np.all(np.linalg.eigvalsh(np.reshape(estimate.covariance_cartesian, (6, 6))) > 0)
        assert np.all(np.linalg.eigvalsh(np.reshape(estimate.covariance_hybrid, (6, 6))) > 0)
        assert estimate.hybrid.delta_a != 0.0 and estimate.cartesian.position.x != 0.0
        # The INITIATED statistic is the confirming fit's chi2/dof, inside its 99.9 % gate.
        dof = 2 * estimate.observations_used - 6
        gate = chi2.ppf(0.999, dof) / dof
        assert all(a.dof == dof and a.gate == gate and a.statistic <= gate for a in initiated())
        for t in nights[True]:
            graph.detections.publish(tracklet_to_msg(t))
        later = [t for t in nights[True] if truth[t.tracklet_id] == "UNCAT"]
        stars = {t.tracklet_id for t in nights[False] if truth[t.tracklet_id] == CLUTTER}
        first_decision = lambda: {a.tracklet_id: a.object_id for a in graph.associations  # noqa: E731
                                  if a.decision in (Association.ASSIGNED, Association.NEW)}
        judged = lambda: {a.tracklet_id for a in graph.associations  # noqa: E731
                          if a.decision == Association.CLUTTER}
        graph.spin_until(lambda: {t.tracklet_id for t in later} <= set(first_decision())
                         and stars <= judged())  # fmt: skip
        # ASSIGNED to the new object (never to another): a true pair fails the 99.9 % gate
        # with probability 1e-3, so of <= 40 tracklets P(>= 2 misses) <= C(40, 2) 1e-6 =
        # 8e-4: at most one may stay NEW.
        owners = [first_decision()[t.tracklet_id] for t in later]
        assert set(owners) <= {new_id, ""} and owners.count("") <= 1, owners
        assert stars and not stars & {a.tracklet_id for a in initiated()}
        graph.spin_until(lambda: graph.count("initiation_initiated") == 1)
        assert graph.count("initiation_clutter") >= len(stars)
    finally:
        graph.close()


@pytest.mark.slow
def test_a_mispredicted_catalogued_objects_tracklets_are_matched_and_forwarded(ros_context):
    """CAT (twobody truth, no SRP) catalogued with C_r A/m 20 m^2/kg (catalogue forces
    twobody + SRP): 9e-5 m/s^2 of SRP that is not there moves its prediction by
    a t^2 / 2 = 5.8 km (30 arcsec) in 3 h, so its later tracklets go NEW and the pool
    confirms them; the catalogue match (C_r A/m searched up to 30 m^2/kg) finds CAT: no new
    id; each of the group's tracklets gets a MATCHED decision (object CAT, dof 6, the match
    gate) and is forwarded on ``tracklets`` relabelled CAT (counted ``matched``, a subset of
    ``new``). UNCAT, 10 deg away, is still initiated."""
    epoch = GEO_EPOCH
    spec = _geo_spec

    sim = simulate(Scenario(sites=(NETWORK_SITES[0], NETWORK_SITES[3]),
                            objects=(spec("UNCAT", 0.0), spec("CAT", 10.0)),
                            schedule=replace(survey_schedule(epoch, 1), night_length_h=4.0),
                            detections=DetectionsSpec(labelled=False)))  # fmt: skip
    truth = sim.detection_truth
    cat = sim.truth["CAT"]
    graph = _Peer(ros_context, extra=(Parameter("forces", value="twobody,srp"),))
    try:
        for site in sim.sites:
            graph.sites.publish(site_to_msg(site))
        catalogued = _estimate("CAT", cat.states[0])
        catalogued.header.stamp = stamp_from_epoch(
            Epoch.from_utc_posix(*divmod(int(cat.stamps_ns[0]), 10**9)))
        catalogued.srp_cr_area_to_mass = 20.0  # wrong: the truth has no SRP
        graph.estimates.publish(catalogued)
        graph.spin_until(lambda: len(graph.node._sites) == 2 and graph.node._catalogue)
        for t in sim.tracklets:
            graph.detections.publish(tracklet_to_msg(t))
        ours = {t.tracklet_id for t in sim.tracklets}
        graph.spin_until(lambda: ours <= {a.tracklet_id for a in graph.associations}
                         and graph.count("pending") == 0
                         and graph.count("initiation_matched_catalogue") >= 1)  # fmt: skip
        initiated = [a for a in graph.associations if a.decision == Association.INITIATED]
        assert {truth[a.tracklet_id] for a in initiated} == {"UNCAT"}
        assert len({a.object_id for a in initiated}) == 1
        assert graph.count("initiation_initiated") == 1
        matched = [a for a in graph.associations if a.decision == Association.MATCHED]
        graph.spin_until(lambda: graph.count("matched") == len(matched))
        new_cat = {a.tracklet_id for a in graph.associations if a.decision == Association.NEW
                   and truth[a.tracklet_id] == "CAT"}  # fmt: skip
        # a promoted group has >= min_tracklets (3), all CAT's, each first decided NEW
        assert 3 <= len(matched) and {a.tracklet_id for a in matched} <= new_cat
        gate = chi2.ppf(0.999, 6)  # the match test's gate (initiation_gate_probability)
        assert all((a.object_id, a.dof, a.gate) == ("CAT", 6, gate) for a in matched)
        # the statistic is the match's d^2, which passed that gate (exact: the test's own d^2)
        assert all(0.0 <= a.statistic <= gate for a in matched)
        assert graph.count("new") >= len(new_cat)  # MATCHED ones stay counted NEW
        assigned = graph.count("assigned")
        graph.spin_until(lambda: len(graph.relabelled) == assigned + len(matched))
        forwarded = {t.tracklet_id: t for t in graph.relabelled}
        for a in matched:
            t = forwarded[a.tracklet_id]
            assert t.object_id == "CAT" and {o.object_id for o in t.observations} == {"CAT"}
    finally:
        graph.close()


@pytest.mark.slow
def test_a_burners_tracklets_are_reacquired_under_the_maneuver_hypothesis(ros_context):
    """Three co-located objects (0.05 deg apart) seen from OGS in the morning and evening of
    2016-01-01 (stars too); one burns 0.1 m/s in-track at 06:00 UTC. Its evening tracklets
    fail the ordinary gate (3 dv t = 16 km against 2.4 km of in-track sigma from 1 cm/s)
    and are re-acquired: ASSIGNED to it with maneuver_hypothesis, republished, counted in
    assigned and reacquired; its neighbours (assigned in the same scans) keep theirs; with
    maneuver_sigma_v 0 they stay NEW."""
    epoch = GEO_EPOCH
    burn = (Burn("2016-01-01T06:00:00Z", (0.0, 0.1, 0.0)),)
    specs = tuple(_geo_spec(f"SLOT-{k}", 0.05 * k, i_deg=0.05, maneuvers=burn if k == 0 else ())
                  for k in range(3))  # fmt: skip
    sim = simulate(Scenario(sites=(NETWORK_SITES[0],), objects=specs,
                            schedule=replace(survey_schedule(epoch, 1), night_length_h=4.0),
                            detections=DetectionsSpec(labelled=False, false_per_hour=3.0)))
    truth = sim.detection_truth
    burn_ns = Epoch.from_utc_iso(burn[0].utc).posix_utc()[0] * 10**9
    after = {t.tracklet_id for t in sim.tracklets
             if truth[t.tracklet_id] == "SLOT-0" and t.stamp_ns > burn_ns}  # fmt: skip
    assert len(after) >= 6  # 4 evening hours of 30 min revisits
    n = len(sim.tracklets)

    def firsts(g: _Peer) -> dict[str, Association]:
        return {a.tracklet_id: a for a in g.associations if a.decision in
                (Association.ASSIGNED, Association.NEW, Association.AMBIGUOUS)}  # fmt: skip

    for sigma_v, reacquired in (([0.3, 0.3, 3.0], True), ([0.0], False)):
        graph = _Peer(ros_context, extra=(Parameter("maneuver_sigma_v", value=sigma_v),))
        decided = lambda g=graph: sum(g.count(k) for k in ("assigned", "new",  # noqa: E731
                                                           "ambiguous"))  # fmt: skip
        try:
            for site in sim.sites:
                graph.sites.publish(site_to_msg(site))
            for spec in specs:
                state = convert(np.array(spec.keplerian), "keplerian", "cartesian",
                                mu=GM_EGM96)  # fmt: skip
                estimate = _estimate(spec.id, state)
                estimate.header.stamp = stamp_from_epoch(Epoch.from_utc_iso(epoch))
                graph.estimates.publish(estimate)
            graph.spin_until(lambda g=graph: g.node._sites and len(g.node._catalogue) == 3)
            for t in sim.tracklets:
                graph.detections.publish(tracklet_to_msg(t))
            graph.spin_until(lambda g=graph, d=decided: g.count("received") == n == d()
                             and len(firsts(g)) == n)  # fmt: skip
            first = firsts(graph)
            hypothesis = {i for i, a in first.items() if a.maneuver_hypothesis}
            relabelled = {t.tracklet_id: t.object_id for t in graph.relabelled}
            if reacquired:
                # The burn's non-centrality is <= 7.3 (0.1 / 0.3)^2 = 0.8 (core.reacquisition),
                # a miss ncx2.sf(18.47, 4, 0.8) = 3.6e-3 per tracklet: for <= 16 tracklets
                # P(>= 2 misses) <= C(16, 2) 1.3e-5 = 1.6e-3, so at most one may stay NEW.
                assert hypothesis <= after and len(after - hypothesis) <= 1
                assert all(first[i].decision == Association.ASSIGNED
                           and first[i].object_id == relabelled[i] == "SLOT-0"
                           for i in hypothesis)  # fmt: skip
            else:
                assert not hypothesis and all(first[i].decision == Association.NEW
                                              for i in after)  # fmt: skip
            assert graph.count("reacquired") == len(hypothesis)
            # The neighbours' tracklets are never given to another object (ordinary pass).
            assert all(first[t.tracklet_id].decision != Association.ASSIGNED
                       or first[t.tracklet_id].object_id == truth[t.tracklet_id]
                       for t in sim.tracklets if truth[t.tracklet_id] in ("SLOT-1", "SLOT-2"))
            # Stars never pass the widened gate (their rates): NEW.
            assert all(first[t.tracklet_id].decision == Association.NEW for t in sim.tracklets
                       if truth[t.tracklet_id] == CLUTTER)  # fmt: skip
        finally:
            graph.close()
