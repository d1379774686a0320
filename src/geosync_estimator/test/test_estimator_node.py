"""estimator_node in-process: parameters, edge validation counted by reason, a full fit."""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from geosync_estimator import estimator_node
from geosync_estimator.core import tracking as tr
from geosync_estimator.estimator_node import (
    CLOSE_NIGHTS_SERVICE,
    DIAGNOSTICS_TOPIC,
    EstimatorNode,
    shard_of,
)
from geosync_msgs.msg import AngularObservation, OrbitEstimate, SensorSite
from geosync_propagator.conversions import epoch_from_stamp, stamp_from_epoch
from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.ephemeris import propagate_states
from geosync_propagator.core.jacobians import cartesian_wrt_hybrid, hybrid_wrt_cartesian
from geosync_propagator.core.observation import Site, predict_azel
from geosync_propagator.core.timescales import Epoch
from geosync_propagator.graph import node_command
from geosync_propagator.ros_common import (
    LATCHED_QOS,
    OBSERVATION_QOS,
    OBSERVATIONS_TOPIC,
    ORBIT_ESTIMATES_TOPIC,
    SENSOR_SITES_TOPIC,
)

AMOS = Site.from_degrees(20.7083, -156.2567, 3058.0, "AMOS")
T0 = Epoch.from_utc_iso("2005-07-02T06:00:00Z")
SIGMA = 2.0 * math.pi / (180.0 * 3600.0)  # 2 arcsec, rad
FAST = {"forces": "twobody"}


def _observation(epoch: Epoch, object_id="TDRS-8", site_id="AMOS", az=1.0, el=0.5,
                 sigma=SIGMA) -> AngularObservation:
    msg = AngularObservation(object_id=object_id, site_id=site_id, azimuth=float(az),
                             elevation=float(el), sigma_azimuth=sigma, sigma_elevation=sigma)
    msg.header.stamp = stamp_from_epoch(epoch)
    msg.header.frame_id = f"{site_id}_enu"
    return msg


class _Graph:
    def __init__(self, context, **parameters):
        overrides = [Parameter(k, value=v) for k, v in {**FAST, **parameters}.items()]
        self.node = EstimatorNode(context=context, parameter_overrides=overrides)
        self.peer = rclpy.create_node("test_peer", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.observations = self.peer.create_publisher(AngularObservation, OBSERVATIONS_TOPIC,
                                                       OBSERVATION_QOS)  # fmt: skip
        self.estimates: list[OrbitEstimate] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.peer.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                      self.estimates.append, LATCHED_QOS)  # fmt: skip
        self.peer.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                      self.diagnostics.append, 10)  # fmt: skip
        sites = self.peer.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        sites.publish(SensorSite(site_id="AMOS", latitude=AMOS.lat, longitude=AMOS.lon,
                                 height=AMOS.h))  # fmt: skip
        self.spin_until(lambda: "AMOS" in self.node._store.sites
                        and self.observations.get_subscription_count() > 0)

    def spin_until(self, done, timeout_s=20.0):
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        assert done()

    def close(self):
        self.node.destroy_node()
        self.peer.destroy_node()

    def diagnostic_values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.diagnostics[-1].status[0].values}


@pytest.mark.parametrize(
    ("parameters", "error"),
    [
        ({"night_gap": 0.0}, "night_gap"),
        ({"nights_per_window": 0}, "nights_per_window"),
        ({"method": "kalman"}, "kalman"),
        ({"forces": "twobody,warp"}, "warp"),
        ({"shard_index": 2, "shard_count": 2}, "shard_index"),
        ({"shard_count": 0}, "shard_count"),
        ({"solve_cr": True, "forces": "twobody,gravity4x4"}, "solve_cr needs srp"),
        ({"cr_sigma": -1.0}, "cr_sigma"),
    ],
)
def test_invalid_parameters_are_rejected_at_start_up(ros_context, parameters, error):
    overrides = [Parameter(k, value=v) for k, v in parameters.items()]
    with pytest.raises(ValueError, match=error):
        EstimatorNode(context=ros_context, parameter_overrides=overrides)


# the 2030 stamp is past pyerfa's leap-second horizon too: its "dubious year" is expected
@pytest.mark.filterwarnings("ignore:ERFA function:erfa.ErfaWarning")
def test_bad_observations_are_counted_by_reason_on_the_topic(ros_context):
    graph = _Graph(ros_context, site_grace=0.0)  # unknown sites are rejected at once
    try:
        sent = [
            _observation(T0),
            _observation(T0 + 60.0, az=float("nan")),
            _observation(T0),  # duplicate
            _observation(T0 + 120.0, site_id="NOWHERE"),
            _observation(T0 + 180.0, el=2.0),
            _observation(T0 + 240.0, sigma=0.0),
            _observation(T0 - 30.0),  # late but valid
        ]
        bad_stamp = _observation(T0 + 300.0)
        bad_stamp.header.stamp.nanosec = 1_500_000_000
        sent.append(bad_stamp)
        sent.append(_observation(Epoch.from_utc_iso("2030-01-01T00:00:00Z")))  # no EOP yet
        for msg in sent:
            graph.observations.publish(msg)
        store = graph.node._store
        graph.spin_until(lambda: store.accepted + sum(store.rejected.values()) == len(sent))
        assert store.accepted == 2 and store.out_of_order == 1
        assert store.rejected == {tr.REASON_NON_FINITE: 1, tr.REASON_DUPLICATE: 1,
                                  tr.REASON_UNKNOWN_SITE: 1, tr.REASON_ELEVATION_RANGE: 1,
                                  tr.REASON_SIGMA: 1, tr.REASON_BAD_STAMP: 1,
                                  tr.REASON_EOP: 1}  # fmt: skip
        # the counters reach /diagnostics within a period
        graph.diagnostics.clear()
        graph.spin_until(lambda: bool(graph.diagnostics), timeout_s=5.0)
        values = graph.diagnostic_values()
        assert values["accepted"] == "2" and values["rejected"] == "7"
        assert values["rejected.outside_eop_table"] == "1"
        assert values["rejected.non_finite"] == "1" and values["rejected.duplicate"] == "1"
        assert values["rejected.unknown_site"] == "1" and values["fits_run"] == "0"
    finally:
        graph.close()


def _radec(epoch: Epoch, ra=4.0, dec=-0.1, sigma=SIGMA, frame_id="gcrf", reduction="",
           angle_type=AngularObservation.ANGLE_RADEC) -> AngularObservation:
    msg = AngularObservation(object_id="TDRS-8", site_id="AMOS", angle_type=angle_type,
                             reduction=reduction, right_ascension=float(ra),
                             declination=float(dec), sigma_right_ascension=sigma,
                             sigma_declination=sigma)  # az/el stay 0: unused for RADEC
    msg.header.stamp = stamp_from_epoch(epoch)
    msg.header.frame_id = frame_id
    return msg


def test_bad_radec_observations_are_counted_by_reason(ros_context):
    """RA/Dec messages over DDS: good ones (both frames, every reduction) are stored with
    their type, frame and reduction; each bad one is refused with its own reason."""
    graph = _Graph(ros_context)
    try:
        good = [_radec(T0), _radec(T0 + 60.0, frame_id="eme2000", reduction="apparent"),
                _radec(T0 + 120.0, ra=0.0, dec=math.pi / 2, reduction="geometric")]
        bad = [_radec(T0 + 180.0, ra=2.0 * math.pi), _radec(T0 + 240.0, dec=-1.6),
               _radec(T0 + 300.0, ra=float("nan")), _radec(T0 + 360.0, sigma=0.0),
               _radec(T0 + 420.0, frame_id="AMOS_enu"), _radec(T0 + 480.0, frame_id="GCRF"),
               _radec(T0 + 540.0, reduction="topocentric"), _radec(T0 + 600.0, angle_type=2)]
        for msg in good + bad:
            graph.observations.publish(msg)
        store = graph.node._store
        graph.spin_until(lambda: store.accepted + sum(store.rejected.values())
                         == len(good) + len(bad))  # fmt: skip
        assert store.accepted == len(good)
        assert store.rejected == {tr.REASON_RA_RANGE: 1, tr.REASON_DEC_RANGE: 1,
                                  tr.REASON_NON_FINITE: 1, tr.REASON_SIGMA: 1,
                                  tr.REASON_FRAME: 2, tr.REASON_REDUCTION: 1,
                                  tr.REASON_ANGLE_TYPE: 1}  # fmt: skip
        (night,) = store.nights("TDRS-8")
        assert [(o.angle_type, o.frame, o.reduction, o.right_ascension) for o in night] == [
            ("RADEC", "GCRF", "astrometric", 4.0), ("RADEC", "EME2000", "apparent", 4.0),
            ("RADEC", "GCRF", "geometric", 0.0)]
        graph.diagnostics.clear()
        graph.spin_until(lambda: bool(graph.diagnostics), timeout_s=5.0)
        values = graph.diagnostic_values()
        assert values[f"rejected.{tr.REASON_FRAME}"] == "2"
        assert values[f"rejected.{tr.REASON_REDUCTION}"] == "1"
    finally:
        graph.close()


def test_an_observation_arriving_before_its_site_is_held_for_it(ros_context):
    graph = _Graph(ros_context, site_grace=1.0)
    try:
        store = graph.node._store
        graph.observations.publish(_observation(T0, site_id="LATE"))
        graph.observations.publish(_observation(T0, site_id="NEVER"))
        graph.spin_until(lambda: len(graph.node._held) == 2)
        assert store.accepted == 0 and not store.rejected
        sites = graph.peer.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        sites.publish(SensorSite(site_id="LATE", latitude=AMOS.lat, longitude=AMOS.lon,
                                 height=AMOS.h))  # fmt: skip
        graph.spin_until(lambda: store.accepted == 1)
        assert store.accepted == 1 and not store.rejected
        graph.spin_until(lambda: bool(store.rejected), timeout_s=5.0)  # after site_grace
        assert store.rejected == {tr.REASON_UNKNOWN_SITE: 1} and not graph.node._held
    finally:
        graph.close()


def test_objects_of_other_shards_are_skipped(ros_context):
    ids = [f"OBJ-{k}" for k in range(20)]
    mine = [i for i in ids if shard_of(i, 3) == 1]
    assert 0 < len(mine) < len(ids)
    graph = _Graph(ros_context, shard_index=1, shard_count=3)
    try:
        for i in ids:
            graph.observations.publish(_observation(T0, object_id=i))
        store = graph.node._store
        graph.spin_until(lambda: store.accepted + graph.node._skipped_other_shard == len(ids))
        assert sorted(store.object_ids()) == sorted(mine)
    finally:
        graph.close()


def test_two_nights_of_noise_free_observations_give_a_converged_estimate(
        ros_context, twobody_scenario):
    sc = twobody_scenario  # TDRS 8 from AMOS, two nights, 180 s spacing, two-body truth
    graph = _Graph(ros_context)
    try:
        epochs = [sc.epoch + t for t in sc.times]
        az, el = sc.observations.azimuth, sc.observations.elevation
        order = np.arange(len(epochs))
        for k in (10, 50, 200, 250):  # a few arrive one place late
            order[[k, k + 1]] = order[[k + 1, k]]
        for k in [*order, *order[100:105]]:  # and five are sent twice
            graph.observations.publish(_observation(epochs[k], az=az[k], el=el[k]))
        store = graph.node._store
        graph.spin_until(lambda: store.accepted + sum(store.rejected.values())
                         == len(epochs) + 5)  # fmt: skip
        assert store.rejected == {tr.REASON_DUPLICATE: 5}, store.rejected
        assert store.accepted == len(epochs) and store.out_of_order == 4
        assert graph.estimates == []  # the second night is still open
        client = graph.peer.create_client(Trigger, CLOSE_NIGHTS_SERVICE)
        future = client.call_async(Trigger.Request())
        graph.spin_until(future.done)
        assert future.result().success, future.result().message
        started = time.monotonic()
        # the fit runs in the worker: observations keep being received meanwhile
        for k in range(10):
            graph.observations.publish(_observation(epochs[-1] + 3600.0 + 60.0 * k,
                                                    object_id="OTHER"))  # fmt: skip
        graph.spin_until(lambda: store.accepted == len(epochs) + 10)
        assert graph.node.fits_pending() == 1 and graph.estimates == []
        graph.spin_until(lambda: bool(graph.estimates), timeout_s=120.0)
        elapsed = time.monotonic() - started
        (estimate,) = graph.estimates
        assert estimate.converged and estimate.status == OrbitEstimate.STATUS_OK, estimate.message
        assert estimate.object_id == "TDRS-8" and estimate.method == "hybrid"
        assert estimate.observations_used == len(epochs) and estimate.observations_rejected == 0
        assert estimate.window_start == stamp_from_epoch(epochs[0])
        assert estimate.window_end == estimate.header.stamp == stamp_from_epoch(epochs[-1])
        assert estimate.residual_rms < 1e-3 * SIGMA / 2.0  # < 1 mas on perfect data
        cowell = make_model("cartesian", SiderealClock(0.0), sc.force.mu)
        truth = propagate_states(cowell, sc.force, sc.truth, [sc.times[-1]])[0]
        c = estimate.cartesian
        position = np.array([c.position.x, c.position.y, c.position.z])
        velocity = np.array([c.velocity.x, c.velocity.y, c.velocity.z])
        assert np.linalg.norm(position - truth[:3]) < 1.0  # m
        assert np.linalg.norm(velocity - truth[3:]) < 1e-4  # m/s
        cov = np.reshape(estimate.covariance_cartesian, (6, 6))
        cov_h = np.reshape(estimate.covariance_hybrid, (6, 6))  # the fit's inv(normal)
        np.linalg.cholesky(cov)  # raises unless positive definite
        np.linalg.cholesky(0.5 * (cov_h + cov_h.T))
        # The Cartesian covariance is J sym(P_h) J^T (J = d cart/d hybrid at the fit's clock
        # angle); mapping it back with the independently derived K = d hybrid/d cart at the
        # published state must give sym(P_h). Element-wise bound: |K J - I| <= eps |K||J|
        # with eps = 1e-13 (test_jacobians.test_jacobians_are_inverses, ~206 u) gives
        # eps (|K||J||P| + |P||J|^T|K|^T) + eps^2 |K||J||P||J|^T|K|^T; the two triple
        # products and the symmetrisation round within gamma_13 of their magnitudes. J is
        # recomputed at the published G for its magnitudes only (the bound, not the value).
        k = hybrid_wrt_cartesian(np.concatenate([position, velocity]), sc.force.mu)
        y = [getattr(estimate.hybrid, name) for name in
             ("longitude", "delta_a", "ex", "ey", "q1", "q2")]  # fmt: skip
        j = cartesian_wrt_hybrid(y, estimate.hybrid.greenwich_angle, sc.force.mu)
        sym_h = 0.5 * (cov_h + cov_h.T)
        eps, u = 1e-13, np.finfo(np.float64).eps / 2
        ak, akj, ap = np.abs(k), np.abs(k) @ np.abs(j), np.abs(sym_h)
        full = akj @ ap @ akj.T
        gamma = 13 * u / (1 - 13 * u)
        bound = (eps * (akj @ ap + ap @ akj.T) + eps**2 * full
                 + gamma * (full + ak @ np.abs(cov) @ ak.T))  # fmt: skip
        assert np.all(np.abs(k @ cov @ k.T - sym_h) <= bound), np.abs(k @ cov @ k.T - sym_h)
        graph.diagnostics.clear()
        graph.spin_until(lambda: bool(graph.diagnostics), timeout_s=5.0)
        values = graph.diagnostic_values()
        assert values["fits_run"] == "1" and values["fits_converged"] == "1"
        assert float(values["last_fit_seconds"]) < elapsed + 1.0
        print(f"fit of {len(epochs)} observations: {values['last_fit_seconds']} s in the "
              f"worker, {elapsed:.2f} s until received")
    finally:
        graph.close()


def test_method_both_publishes_one_estimate_per_state_space(ros_context, twobody_scenario):
    sc = twobody_scenario
    graph = _Graph(ros_context, method="both")
    try:
        epochs = [sc.epoch + t for t in sc.times]
        for k, epoch in enumerate(epochs):
            graph.observations.publish(_observation(epoch, az=sc.observations.azimuth[k],
                                                    el=sc.observations.elevation[k]))
        store = graph.node._store
        graph.spin_until(lambda: store.accepted == len(epochs))
        future = graph.peer.create_client(Trigger, CLOSE_NIGHTS_SERVICE).call_async(
            Trigger.Request())
        graph.spin_until(future.done)
        graph.spin_until(lambda: len(graph.estimates) == 2, timeout_s=120.0)
        by_method = {e.method: e for e in graph.estimates}
        assert set(by_method) == {"hybrid", "cartesian"}
        assert all(e.converged for e in graph.estimates)
        # with exact partials both spaces reach the same least-squares solution
        positions = [np.array([e.cartesian.position.x, e.cartesian.position.y,
                               e.cartesian.position.z]) for e in by_method.values()]
        assert np.linalg.norm(positions[0] - positions[1]) < 0.01  # m
    finally:
        graph.close()


def _nightly_observations(scenario, days=(0, 1, 2)):
    """TDRS 8 from AMOS on nights ``days`` (06-14 UTC, every 300 s), noise-free, two-body."""
    night = np.arange(6 * 3600.0, 14 * 3600.0 + 1.0, 300.0)
    times = np.concatenate([night + day * 86_400.0 for day in days])
    epochs = [scenario.epoch + t for t in times]
    cowell = make_model("cartesian", SiderealClock(0.0), scenario.force.mu)

    def provider(eps, offsets):
        t = np.array([e - scenario.epoch for e in eps]) + offsets
        return propagate_states(cowell, scenario.force, scenario.truth, t)

    pred = predict_azel(AMOS, epochs, provider)
    return times, epochs, pred.azimuth % (2 * math.pi), pred.elevation, cowell


def test_second_window_starts_from_the_previous_estimate(ros_context, twobody_scenario):
    sc = twobody_scenario
    times, epochs, az, el, cowell = _nightly_observations(sc)
    graph = _Graph(ros_context, method="cartesian")
    try:
        for k, epoch in enumerate(epochs):  # night 2's first observation closes night 1
            graph.observations.publish(_observation(epoch, az=az[k], el=el[k]))
        graph.spin_until(lambda: graph.node._store.accepted == len(epochs))
        graph.spin_until(lambda: len(graph.estimates) == 1, timeout_s=120.0)
        client = graph.peer.create_client(Trigger, CLOSE_NIGHTS_SERVICE)
        future = client.call_async(Trigger.Request())
        graph.spin_until(lambda: future.done() and len(graph.estimates) == 2, timeout_s=120.0)
        first, second = graph.estimates
        per_night = len(epochs) // 3
        assert first.observations_used == second.observations_used == 2 * per_night
        assert second.window_start == stamp_from_epoch(epochs[per_night])
        for estimate in (first, second):
            assert estimate.converged and estimate.method == "cartesian", estimate.message
            t = next(tk for tk, e in zip(times, epochs, strict=True)
                     if stamp_from_epoch(e) == estimate.header.stamp)  # fmt: skip
            truth = propagate_states(cowell, sc.force, sc.truth, [t])[0]
            c = estimate.cartesian
            assert np.linalg.norm([c.position.x - truth[0], c.position.y - truth[1],
                                   c.position.z - truth[2]]) < 1.0  # fmt: skip
        # only the first window needed an IOD; the second started from the first estimate,
        # its covariance the a priori, across the gap from night 2's last observation to
        # night 3's first
        assert (first.initial_guess, first.apriori_weighted) == ("circular GEO IOD", False)
        assert math.isnan(first.gap_since_previous)
        assert (second.initial_guess, second.apriori_weighted) == ("previous estimate", True)
        gap = epochs[2 * per_night] - epochs[2 * per_night - 1]
        assert abs(second.gap_since_previous - gap) < 1e-9  # s, the stamps' resolution
        assert second.iterations <= first.iterations
        print(f"iterations: first (IOD start) {first.iterations}, "
              f"second (previous estimate) {second.iterations}")
    finally:
        graph.close()


@pytest.mark.slow
def test_full_force_model_fit_with_the_default_parameters(ros_context, full_scenario):
    """The paper's case with the node's default forces (gravity 4x4, Sun, Moon, SRP)."""
    sc = full_scenario
    graph = _Graph(ros_context, forces="twobody,gravity4x4,sun,moon,srp")
    try:
        epochs = [sc.epoch + t for t in sc.times]
        for k, epoch in enumerate(epochs):
            graph.observations.publish(_observation(epoch, az=sc.observations.azimuth[k],
                                                    el=sc.observations.elevation[k]))
        graph.spin_until(lambda: graph.node._store.accepted == len(epochs))
        graph.node._store.close_nights()
        graph.node._dispatch()
        graph.spin_until(lambda: bool(graph.estimates), timeout_s=300.0)
        (estimate,) = graph.estimates
        assert estimate.converged, estimate.message
        cowell = make_model("cartesian", SiderealClock(0.0), sc.force.mu)
        truth = propagate_states(cowell, sc.force, sc.truth, [sc.times[-1]])[0]
        c = estimate.cartesian
        assert np.linalg.norm([c.position.x - truth[0], c.position.y - truth[1],
                               c.position.z - truth[2]]) < 0.1  # m  # fmt: skip
        print(f"full-force fit: {estimate.iterations} iterations, "
              f"residual RMS {estimate.residual_rms:.3g} rad")
    finally:
        graph.close()


def test_config_file_matches_the_declared_defaults_and_updates_are_refused(ros_context):
    import yaml

    path = Path(estimator_node.__file__).parents[1] / "config" / "estimator.yaml"
    values = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
    node = EstimatorNode(context=ros_context)
    try:
        declared = {name: node.get_parameter(name).value for name in values}
        assert declared == values
        result = node.set_parameters([Parameter("night_gap", value=600.0)])[0]
        assert not result.successful and "restart" in result.reason
        assert node.get_parameter("night_gap").value == values["night_gap"]
    finally:
        node.destroy_node()


def test_future_is_judged_against_the_nodes_ros_clock(ros_context):
    """use_sim_time: no /clock yet -> no check; then the replayed clock is the reference."""
    from rosgraph_msgs.msg import Clock

    graph = _Graph(ros_context, use_sim_time=True, max_future=3600.0)
    try:
        store = graph.node._store
        day_later = T0 + 86_400.0
        graph.observations.publish(_observation(day_later))  # clock still 0: accepted
        graph.spin_until(lambda: store.accepted == 1)
        clock = graph.peer.create_publisher(Clock, "/clock", 10)
        clock.publish(Clock(clock=stamp_from_epoch(T0)))
        graph.spin_until(lambda: graph.node._now() is not None)
        assert graph.node._now() - T0 == pytest.approx(0.0, abs=1e-6)
        for epoch in (T0 + 3600.0 + 1.0, T0 + 3000.0, T0 - 30 * 86_400.0):
            graph.observations.publish(_observation(epoch))
        graph.spin_until(lambda: store.accepted + sum(store.rejected.values()) == 4)
        assert store.rejected == {tr.REASON_FUTURE: 1} and store.accepted == 3
    finally:
        graph.close()


def test_caps_and_counters_reach_the_diagnostics(ros_context):
    graph = _Graph(ros_context, max_observations_per_object=3, max_observations=4,
                   shard_count=2, shard_index=shard_of("TDRS-8", 2))
    try:
        other = next(f"X{k}" for k in range(100) if shard_of(f"X{k}", 2) != shard_of("TDRS-8", 2))
        mine = next(f"Y{k}" for k in range(100) if shard_of(f"Y{k}", 2) == shard_of("TDRS-8", 2))
        sent = [_observation(T0 + 60.0 * k) for k in range(5)]
        sent += [_observation(T0, object_id=other), _observation(T0, object_id=mine),
                 _observation(T0 + 60.0, object_id=mine)]
        for msg in sent:
            graph.observations.publish(msg)
        graph.spin_until(lambda: graph.node._received == len(sent))
        graph.diagnostics.clear()
        graph.spin_until(lambda: bool(graph.diagnostics), timeout_s=5.0)
        values = graph.diagnostic_values()
        assert values["received"] == str(len(sent)) and values["accepted"] == "4"
        assert values["rejected.object_full"] == "2" and values["rejected.store_full"] == "1"
        assert values["skipped_other_shard"] == "1" and values["retained"] == "4"
        assert int(values["received"]) == sum(int(values[k]) for k in (
            "accepted", "rejected", "skipped_other_shard", "held_for_unknown_site"))
        assert values["callback_errors"] == "0" and values["fit_queue_full"] == "False"
    finally:
        graph.close()


def _bad_estimate(object_id: str = "TDRS-8") -> OrbitEstimate:
    msg = OrbitEstimate(object_id=object_id, converged=True, method="hybrid")
    msg.header.stamp = stamp_from_epoch(T0)
    msg.cartesian.position.x = float("nan")  # a broken latched estimate from elsewhere
    return msg


def test_an_exception_in_a_callback_is_counted_and_the_node_keeps_running(ros_context):
    graph = _Graph(ros_context)
    try:
        graph.node._on_estimate(_bad_estimate())  # the handler itself never raises
        published = graph.peer.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                                LATCHED_QOS)  # fmt: skip
        published.publish(_bad_estimate())  # and over DDS, from the executor
        graph.spin_until(lambda: graph.node._callback_errors == 2)
        graph.observations.publish(_observation(T0))
        graph.spin_until(lambda: graph.node._store.accepted == 1)
        graph.diagnostics.clear()
        graph.spin_until(lambda: bool(graph.diagnostics), timeout_s=5.0)
        assert graph.diagnostic_values()["callback_errors"] == "2"
        assert "TDRS-8" not in graph.node._previous
    finally:
        graph.close()


def _publish_scenario(graph, sc, object_id="TDRS-8") -> int:
    epochs = [sc.epoch + t for t in sc.times]
    for k, epoch in enumerate(epochs):
        graph.observations.publish(_observation(epoch, object_id=object_id,
                                                az=sc.observations.azimuth[k],
                                                el=sc.observations.elevation[k]))
    return len(epochs)


def test_a_full_fit_queue_holds_windows_back_until_fits_end(ros_context, twobody_scenario):
    graph = _Graph(ros_context, max_pending_fits=1, diagnostics_period=0.1)
    try:
        ids = ["A", "B", "C"]
        count = sum(_publish_scenario(graph, twobody_scenario, i) for i in ids)
        graph.spin_until(lambda: graph.node._store.accepted == count)
        future = graph.peer.create_client(Trigger, CLOSE_NIGHTS_SERVICE).call_async(
            Trigger.Request())
        graph.spin_until(future.done)
        assert "3 window(s)" in future.result().message
        # one fit submitted, two waiting: the first report after close_nights shows it
        # (a two-body fit of 322 observations, ~1 s, is far longer than the 0.1 s period;
        # whichever fit is running, one is pending and the others ran or wait)
        graph.diagnostics.clear()
        graph.spin_until(lambda: bool(graph.diagnostics), timeout_s=5.0)
        values = graph.diagnostic_values()
        assert values["fits_pending"] == "1" and values["fit_queue_full"] == "True"
        assert int(values["windows_waiting"]) + int(values["fits_run"]) == 2
        graph.spin_until(lambda: len(graph.estimates) == 3, timeout_s=180.0)
        assert sorted(e.object_id for e in graph.estimates) == ids
        graph.spin_until(lambda: graph.node.fits_pending() == 0)  # published, then done
        assert not graph.node._waiting
    finally:
        graph.close()


def test_state_dir_restores_observations_sites_and_latched_estimates(ros_context, tmp_path,
                                                                     twobody_scenario):
    sc = twobody_scenario
    graph = _Graph(ros_context, state_dir=str(tmp_path))
    try:
        count = _publish_scenario(graph, sc)
        graph.spin_until(lambda: graph.node._committed == count)  # the timer commits
        latched = graph.peer.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                              LATCHED_QOS)  # fmt: skip
        estimate = OrbitEstimate(object_id="PRIOR-1", converged=True, method="cartesian")
        estimate.header.stamp = stamp_from_epoch(T0)
        estimate.cartesian.position.x, estimate.cartesian.velocity.y = 4.2e7, 3074.7
        estimate.covariance_cartesian = np.eye(6).ravel().tolist()
        # a solved C_r A/m (m^2/kg; sigma > 0): the prior's C_r for the node's A/m
        estimate.srp_cr_area_to_mass, estimate.srp_cr_area_to_mass_sigma = 2.0, 0.01
        latched.publish(estimate)
        older = OrbitEstimate(object_id="PRIOR-1", converged=True, method="hybrid")
        older.header.stamp = stamp_from_epoch(T0 - 60.0)
        latched.publish(older)  # older than the kept one: ignored
        graph.spin_until(lambda: "PRIOR-1" in graph.node._previous)
        graph.executor.spin_once(timeout_sec=0.5)
    finally:
        graph.close()  # a clean stop (the suite test kills instead)
    restarted = EstimatorNode(context=ros_context, parameter_overrides=[
        Parameter("state_dir", value=str(tmp_path)), Parameter("forces", value="twobody")])
    try:
        assert restarted._restored == count and set(restarted._store.sites) == {"AMOS"}
        assert [len(n) for n in restarted._store.nights("TDRS-8")] == [count // 2] * 2
        prior = restarted._previous["PRIOR-1"]
        assert prior.epoch == epoch_from_stamp(estimate.header.stamp)
        assert prior.method == "cartesian" and np.array_equal(prior.covariance, np.eye(6))
        mass, area = restarted._mass, restarted._area  # the arithmetic of the node's own
        assert (prior.cr, prior.cr_sigma) == (2.0 * mass / area, 0.01 * mass / area)
        restarted._on_close_nights(Trigger.Request(), Trigger.Response())
        assert restarted.fits_pending() == 1  # the restored nights form the window
    finally:
        restarted.destroy_node()


@pytest.mark.parametrize(("content", "error"), [
    (None, "No such file"),
    ("this is not a finals2000A line\n", "bad.txt:1"),
])
def test_a_bad_eop_file_refuses_start_up_with_exit_code_2(tmp_path, content, error):
    path = tmp_path / "bad.txt"
    if content is not None:
        path.write_text(content)
    result = subprocess.run(node_command("estimator_node", {"eop_file": json.dumps(str(path))}),
                            capture_output=True, text=True, timeout=60)  # fmt: skip
    assert result.returncode == 2, result.stdout + result.stderr
    assert error in result.stdout + result.stderr


def test_an_eop_file_replaces_the_table(ros_context, tmp_path):
    from geosync_propagator.core.timescales import IERS_A_FILE, EopTable, set_eop_file

    lines = Path(IERS_A_FILE).read_text().splitlines(keepends=True)
    short = tmp_path / "finals2000A.short"
    short.write_text("".join(lines[:14_000]))  # daily rows from 1973: ends in 2011
    try:
        node = EstimatorNode(context=ros_context, parameter_overrides=[
            Parameter("eop_file", value=str(short))])
        node.destroy_node()
        assert EopTable.default().span_mjd == EopTable(short).span_mjd
        assert EopTable.default().span_mjd != EopTable(IERS_A_FILE).span_mjd
    finally:
        set_eop_file(IERS_A_FILE)  # the process-wide default of the other tests


def test_windows_not_fitted_before_a_stop_are_fitted_after_the_restart(ros_context, tmp_path,
                                                                       twobody_scenario):
    graph = _Graph(ros_context, state_dir=str(tmp_path), max_pending_fits=1)
    try:
        count = sum(_publish_scenario(graph, twobody_scenario, i) for i in ("A", "B"))
        graph.spin_until(lambda: graph.node._store.accepted == count)
        graph.node._on_close_nights(Trigger.Request(), Trigger.Response())
        assert graph.node.fits_pending() == 1 and len(graph.node._waiting) == 1
    finally:
        graph.close()  # A's running fit ends (its prior is kept); B's window stays pending
    graph = _Graph(ros_context, state_dir=str(tmp_path), max_pending_fits=1)
    try:
        assert graph.node._restored == count // 2  # the second nights (the next windows') ...
        assert list(graph.node._previous) == ["A"]  # ... A's fit was kept ...
        graph.spin_until(lambda: any(e.object_id == "B" for e in graph.estimates),
                         timeout_s=120.0)  # ... and B's window was queued again
        (estimate,) = [e for e in graph.estimates if e.object_id == "B"]
        assert estimate.converged and estimate.observations_used == count // 2
    finally:
        graph.close()


def test_shards_keep_one_state_file_each_and_a_file_in_use_is_refused(ros_context, tmp_path):
    def shard(index: int) -> EstimatorNode:
        return EstimatorNode(context=ros_context, parameter_overrides=[
            Parameter("state_dir", value=str(tmp_path)), Parameter("shard_count", value=2),
            Parameter("shard_index", value=index)])

    nodes = [shard(0), shard(1)]  # one directory, two files
    try:
        assert sorted(p.name for p in tmp_path.glob("*.db3")) == [
            "estimator_state_shard0of2.db3", "estimator_state_shard1of2.db3"]
        with pytest.raises(ValueError, match="in use by another process"):
            shard(0)
    finally:
        for node in nodes:
            node.destroy_node()


@pytest.mark.slow  # ~10 s: several commits wait their busy timeout
def test_a_failed_commit_is_counted_and_retried_without_loss(ros_context, tmp_path):
    import sqlite3

    from geosync_estimator.core.state_store import FILE_NAME, StateStore

    graph = _Graph(ros_context, state_dir=str(tmp_path))
    try:
        blocker = sqlite3.connect(tmp_path / FILE_NAME, isolation_level=None)
        blocker.execute("BEGIN IMMEDIATE")  # another writer holds the database
        for k in range(5):
            graph.observations.publish(_observation(T0 + 60.0 * k))
        # each commit waits the busy timeout (BUSY_TIMEOUT_S), then fails: counted, kept
        graph.spin_until(lambda: graph.node._callback_errors >= 1
                         and graph.node._store.accepted == 5, timeout_s=60.0)  # fmt: skip
        assert graph.node._committed == 0
        blocker.execute("ROLLBACK")
        blocker.close()
        graph.spin_until(lambda: graph.node._committed == 5)  # retried at the next flush
    finally:
        graph.close()
    saved = StateStore(tmp_path).load()
    assert [o.epoch for _, o in saved.observations] == [T0 + 60.0 * k for k in range(5)]


def test_a_cloudy_night_is_bridged_and_every_window_is_fitted(ros_context, twobody_scenario):
    """Five nights, the third lost to clouds: windows (1, 2), (2, 4), (4, 5), all converged.

    Before, "future" was measured from the newest accepted observation, so the silence made
    every later observation a ``future_stamp``; now the node's clock (the wall clock, long
    after these 2005 stamps) is the reference.
    """
    sc = twobody_scenario
    times, epochs, az, el, cowell = _nightly_observations(sc, days=(0, 1, 3, 4))
    graph = _Graph(ros_context, method="cartesian")
    try:
        for k, epoch in enumerate(epochs):
            graph.observations.publish(_observation(epoch, az=az[k], el=el[k]))
        graph.spin_until(lambda: graph.node._store.accepted == len(epochs))
        assert not graph.node._store.rejected
        future = graph.peer.create_client(Trigger, CLOSE_NIGHTS_SERVICE).call_async(
            Trigger.Request())
        graph.spin_until(lambda: future.done() and len(graph.estimates) == 3, timeout_s=300.0)
        days = [[round((epoch_from_stamp(stamp) - sc.epoch) / 86_400.0 - 0.25)
                 for stamp in (e.window_start, e.window_end)] for e in graph.estimates]
        assert days == [[0, 1], [1, 3], [3, 4]]
        for estimate in graph.estimates:
            assert estimate.converged, estimate.message
            t = epoch_from_stamp(estimate.header.stamp) - sc.epoch
            truth = propagate_states(cowell, sc.force, sc.truth, [t])[0]
            c = estimate.cartesian
            # noise-free data, the truth's dynamics: 1 m across the 3.6e7 m line of sight is
            # 6 mas, 1/350 of the 2 arcsec sigma; a bridged gap fitted wrongly is km off
            assert np.linalg.norm([c.position.x - truth[0], c.position.y - truth[1],
                                   c.position.z - truth[2]]) < 1.0  # fmt: skip
        assert math.isnan(graph.estimates[0].gap_since_previous)
        assert graph.estimates[2].gap_since_previous > 0.0
    finally:
        graph.close()
