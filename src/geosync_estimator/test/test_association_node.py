"""association_node over real DDS: unlabelled tracklets in, decisions and relabelled out.

A real ``AssociationNode`` and a peer node in one process, talking over DDS: the peer
publishes the site and the catalogue (latched) and tracklets on ``detections``, and reads
``associations``, ``tracklets`` and ``/diagnostics``. The tracklets are noise-free samples
of the catalogue orbits' own two-body prediction (``predict_catalogue`` on a 60 s grid), so
the true pairs have d^2 ~ 0 (test_association) and the decisions are certain.
"""

from __future__ import annotations

import math
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from geosync_estimator.association_node import (
    ASSOCIATIONS_TOPIC,
    DETECTIONS_TOPIC,
    DIAGNOSTICS_TOPIC,
    AssociationNode,
)
from geosync_msgs.msg import AngularObservation, Association, OrbitEstimate, SensorSite, Tracklet
from geosync_propagator.conversions import stamp_from_epoch
from geosync_propagator.core.catalogue_prediction import CatalogueConfig, predict_catalogue
from geosync_propagator.core.constants import GM_EGM96
from geosync_propagator.core.elements import convert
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
from geosync_sim_sensor.core.catalogue import generate_population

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


class _Peer:
    """The association node and a peer publishing its inputs and reading its outputs."""

    def __init__(self, context, idle_flush: float = 1.0) -> None:
        self.node = AssociationNode(context=context, parameter_overrides=[
            Parameter("forces", value="twobody"), Parameter("idle_flush", value=idle_flush),
            Parameter("scan_latency", value=600.0),
            Parameter("diagnostics_period", value=0.2)])  # fmt: skip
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


def test_a_scan_is_decided_once_the_data_time_passes_its_latency(ros_context):
    """idle_flush 1 h: only data time closes scans. A tracklet at minute 30 waits while the
    next one is within scan_latency (600 s) of it, and is decided when one 15 min later
    arrives; that last one still waits (its own scan is open)."""
    graph = _Peer(ros_context, idle_flush=3600.0)
    try:
        states = _states()
        _publish_inputs(graph, states)
        orbits = [OrbitState(START, s, COVARIANCE) for s in states]
        pred = predict_catalogue(orbits, OGS, START, 60.0, 50,
                                 config=CatalogueConfig(forces="twobody"))  # fmt: skip
        graph.detections.publish(_tracklet("OGS-a", pred.angles[0, 30:34], 30))
        graph.detections.publish(_tracklet("OGS-b", pred.angles[1, 35:39], 35))  # +5 min
        graph.spin_until(lambda: graph.count("received") == 2)
        time.sleep(1.0)  # several timer periods (0.5 s): nothing is ready
        graph.spin_until(lambda: graph.count("pending") == 2)
        assert graph.associations == []
        graph.detections.publish(_tracklet("OGS-c", pred.angles[2, 46:50], 46))  # +16 min
        graph.spin_until(lambda: len(graph.associations) == 2)
        assert {a.tracklet_id: a.object_id for a in graph.associations} == {
            "OGS-a": OBJECTS[0].id, "OGS-b": OBJECTS[1].id}  # fmt: skip
        graph.spin_until(lambda: graph.count("pending") == 1 and graph.count("batches") == 1)
    finally:
        graph.close()


def test_association_node_assigns_relabels_and_counts(ros_context):
    """Tracklets before the catalogue wait (no_catalogue); then the cluster members are
    assigned to their own objects and republished with their ids, a star is NEW, bad
    tracklets and a diverged estimate are counted by reason, nothing else published."""
    graph = _Peer(ros_context)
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
        graph.spin_until(lambda: graph.count("pending") == waiting)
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
            "batches": 1,
        }
        assert {k: graph.count(k) for k in expected} == expected
    finally:
        graph.close()
