"""estimator_node over real DDS: a burn is detected, the track restarts, the burn is published
at detection (revision 0) and again from the first converged two-night post-burn window
(revision 1).

Two GEO objects (TDRS 8's orbit, one shifted 3 deg east; two-body truth, 2 arcsec noise,
300 s cadence, AMOS) are simulated by the sim_sensor core for four nights; BURNER makes a
5 cm/s in-track burn between nights 2 and 3 (at 2005-07-04T00:00 UTC), CLEAN none. The
observations go to a real in-process ``EstimatorNode`` (windows of two nights: (1, 2), (2,
3), (3, 4)) from a peer node, which also receives the estimates and the ManeuverEvents.

False alarms: each tested object-night is gated at a false-alarm probability of 1e-4
(``maneuver_false_alarm_probability``, shared Bonferroni-style by the four tests, so the
union's is at most 1e-4; the post-burn likelihood-ratio test spends all of it). This test
makes three burn-free tests (CLEAN nights 3 and 4, BURNER night 4 by one orbit through the
post-burn nights 3 and 4), so a spurious event fails it with
probability <= 3e-4 (union bound), given the chi-square calibration that
bench/bench_maneuvers.py measures; the seeds are fixed, so a pass is reproducible.

The same harness runs a burn inside an observed night (located at its tracklet break,
``maneuver_locate``) across a node restart, and one late in a night, detected a night later
and placed in that night by the search over the previous night (the look-back); and the
maneuver parameters' bad values and the retired ``maneuver_radial_free`` refuse start-up.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sqlite3
import subprocess
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_processes import spin_until
from scipy.stats import chi2, norm
from std_srvs.srv import Trigger
from test_burn_location import CADENCE_S, IN_NIGHT, TRACK_GAP_S, TRACK_S

from geosync_estimator.core.burn_location import LocationConfig
from geosync_estimator.core.maneuver_tracking import START_POST_BURN
from geosync_estimator.core.state_store import FILE_NAME
from geosync_estimator.core.tracking import TrackedObservation
from geosync_estimator.core.window_batch import fit_window
from geosync_estimator.core.window_fit import START_PREVIOUS, WindowFitConfig
from geosync_estimator.estimator_node import CLOSE_NIGHTS_SERVICE, DIAGNOSTICS_TOPIC, EstimatorNode
from geosync_estimator.maneuver_messages import CR_PARAMETER, fill_srp
from geosync_msgs.msg import AngularObservation, ManeuverEvent, OrbitEstimate, SensorSite
from geosync_propagator.conversions import epoch_from_stamp
from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_propagator.core.forces import DEFAULT_AREA, DEFAULT_CR, DEFAULT_MASS, ForceModel
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_propagator.graph import NodeProcess, node_command
from geosync_propagator.ros_common import (
    LATCHED_QOS,
    MANEUVERS_TOPIC,
    OBSERVATION_QOS,
    OBSERVATIONS_TOPIC,
    ORBIT_ESTIMATES_TOPIC,
    SENSOR_SITES_TOPIC,
)
from geosync_sim_sensor.conversions import observation_to_msg, site_to_msg
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

BURN_UTC = "2005-07-04T00:00:00Z"
BURN = Epoch.from_utc_iso(BURN_UTC)
BURN_IN_NIGHT = Epoch.from_utc_iso(IN_NIGHT)
DAY = 86_400.0
DV_RIC = np.array([0.0, 0.05, 0.0])  # m/s, in-track
PARAMETERS = {"forces": "twobody", "diagnostics_period": 0.2}
#: s (wall): each batch is a few two-body fits and one test per night; generous when loaded.
FIT_TIMEOUT_S = 300.0
#: Two-sided 99.9 % normal quantile (3.29) for the radial noise.
DV_Z = float(norm.isf(0.0005))
#: rad/s, the mean motion of a geosynchronous orbit.
N_GEO = math.sqrt(GM_DEFAULT / A_GEO**3)


def scenario(nights: int, burn_utc: str, cadence_s: float = 300.0,
             dv_ric: Sequence[float] = tuple(DV_RIC), **schedule: float) -> dict:
    """BURNER (``dv_ric`` m/s at ``burn_utc``) and CLEAN over ``nights`` nights from
    2005-07-02; ``schedule``: more of its keys (tracklets: ``track_s``, ``track_gap_s``)."""
    return {
        "objects": [
            {"id": "BURNER", "forces": "twobody",
             "maneuvers": [{"utc": burn_utc, "dv_ric_mps": list(dv_ric)}]},
            {"id": "CLEAN", "forces": "twobody", "mean_anomaly_deg": 15.5343}],
        "noise": {"seed": 3},
        "schedule": {"nights": nights, "cadence_s": cadence_s, "truth_step_s": 300.0,
                     **schedule},
    }  # fmt: skip


class Peer:
    """A peer node publishing sites and observations, receiving estimates and events."""

    def __init__(self, context, sim, executor: SingleThreadedExecutor) -> None:
        self.node = rclpy.create_node("maneuver_peer", context=context)
        self.executor = executor
        executor.add_node(self.node)
        self.observations = self.node.create_publisher(AngularObservation, OBSERVATIONS_TOPIC,
                                                       OBSERVATION_QOS)  # fmt: skip
        self.estimates: list[OrbitEstimate] = []
        self.events: list[ManeuverEvent] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                      self.estimates.append, LATCHED_QOS)  # fmt: skip
        self.node.create_subscription(ManeuverEvent, MANEUVERS_TOPIC, self.events.append,
                                      LATCHED_QOS)  # fmt: skip
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                      self.diagnostics.append, 10)  # fmt: skip
        self.sites = self.node.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        for s in sim.sites:
            self.sites.publish(site_to_msg(s))
        self.closer = self.node.create_client(Trigger, CLOSE_NIGHTS_SERVICE)
        self.republish = self.node.create_publisher(OrbitEstimate, ORBIT_ESTIMATES_TOPIC,
                                                    LATCHED_QOS)  # fmt: skip

    def spin_until(self, done, timeout_s: float = 60.0) -> None:
        assert spin_until(self.executor, done, timeout_s), self.values()

    def values(self) -> dict[str, str]:
        if not self.diagnostics:
            return {}
        return {kv.key: kv.value for kv in self.diagnostics[-1].status[0].values}

    def readers(self) -> list:
        """The observation readers in the graph (their endpoint info)."""
        return self.node.get_subscriptions_info_by_topic(OBSERVATIONS_TOPIC)

    def publish(self, observations) -> None:
        for o in observations:
            self.observations.publish(observation_to_msg(o))

    def close_nights(self) -> None:
        self.spin_until(self.closer.service_is_ready)
        future = self.closer.call_async(Trigger.Request())
        self.spin_until(future.done)

    def wait_values(self, done) -> dict[str, str]:
        """Wait for a /diagnostics report (a fresh one) that satisfies ``done``."""
        self.diagnostics.clear()
        self.spin_until(lambda: bool(self.values()) and done(self.values()), FIT_TIMEOUT_S)
        return self.values()


def night_of(o) -> int:
    """Night index (0-based, the UTC day after 2005-07-02) of a simulator record."""
    return int((Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec)
                - Epoch.from_utc_iso("2005-07-02T00:00:00Z")) // 86_400.0)  # fmt: skip


def stamp(t) -> Epoch:
    return epoch_from_stamp(t)


def check_event(event: ManeuverEvent, first_post: Epoch) -> None:
    """The event's burn window holds the truth and its dv is within its covariance."""
    assert event.object_id == "BURNER"
    assert stamp(event.last_pre_burn_stamp) - BURN < 0.0
    assert stamp(event.first_post_burn_stamp) - BURN > 0.0
    assert abs(stamp(event.first_post_burn_stamp) - first_post) < 1e-6  # s, stamp round-off
    assert stamp(event.burn_epoch_min) - BURN <= 0.0 <= stamp(event.burn_epoch_max) - BURN
    # In-track and cross-track: the estimate is Gaussian about the truth with the event's
    # covariance (linearised; they follow from the change of the drift rate and of the
    # inclination vector, not from the epoch), so d2 ~ chi-square(m) over the m of them
    # estimated; a component the chosen hypothesis fixes (maneuver_burn_direction "auto":
    # no radial part, one axis; variance 0) is exactly 0, as the truth's. The 99.9 %
    # quantile of chi-square(m) fails a correct estimate once in 1,000 seeds.
    error = np.asarray(event.dv_ric) - DV_RIC
    cov = np.reshape(event.dv_covariance, (3, 3))
    free = 1 + np.flatnonzero(np.diag(cov)[1:] > 0.0)
    assert np.all(error[np.diag(cov) == 0.0] == 0.0), (event.dv_ric, cov)
    d2 = float(error[free] @ np.linalg.solve(cov[np.ix_(free, free)], error[free]))
    assert d2 <= chi2.ppf(0.999, len(free)), (event.dv_ric, np.sqrt(np.diag(cov)), d2)
    # Radial: the covariance is at the estimated epoch, whose error turns the in-track jump
    # radial by 2 dv_I sin(n dt_b) (maneuver_estimation, Limits); the truth is in the 99 %
    # window, so |dt_b| is at most the farther edge's distance, plus the radial noise.
    epoch = stamp(event.burn_epoch)
    dt_max = max(epoch - stamp(event.burn_epoch_min), stamp(event.burn_epoch_max) - epoch)
    bound = (2.0 * DV_RIC[1] * abs(math.sin(min(N_GEO * dt_max, math.pi / 2)))
             + DV_Z * math.sqrt(cov[0, 0]))  # fmt: skip
    assert abs(error[0]) <= bound, (event.dv_ric, bound, dt_max)
    assert (event.residual_chi2 > event.residual_gate
            or max(event.element_chi2) > event.element_gate)  # fmt: skip
    assert event.false_alarm_probability == pytest.approx(1e-4)


@pytest.fixture(scope="module")
def four_nights():
    return simulate(scenario_from_dict(scenario(4, BURN_UTC)))


def _node_and_peer(context, sim, parameters: dict) -> tuple[EstimatorNode, Peer]:
    """An in-process estimator with ``parameters`` and a peer, both on one executor."""
    overrides = [Parameter(k, value=v) for k, v in parameters.items()]
    node = EstimatorNode(context=context, parameter_overrides=overrides)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return node, Peer(context, sim, executor)


def _fit_all(node: EstimatorNode, peer: Peer, sim, fits: int = 6,
             observations: Sequence | None = None) -> dict[str, str]:
    """Send ``observations`` (default: all of ``sim``) to ``node``, close the nights, wait
    for its ``fits`` fits: its diagnostics."""
    observations = sim.observations if observations is None else observations
    peer.spin_until(lambda: len(node._store.sites) == len(sim.sites)
                    and peer.observations.get_subscription_count() > 0)  # fmt: skip
    published = len(peer.estimates)
    peer.publish(observations)
    peer.spin_until(lambda: node._received == len(observations))
    peer.close_nights()
    peer.spin_until(lambda: len(peer.estimates) == published + fits, FIT_TIMEOUT_S)
    return peer.wait_values(lambda v: v["fits_run"] == str(fits))


@pytest.mark.slow
def test_a_burn_is_detected_once_and_the_track_restarts_after_it(ros_context, four_nights):
    sim = four_nights
    node, peer = _node_and_peer(ros_context, sim, PARAMETERS)
    executor = peer.executor
    try:
        values = _fit_all(node, peer, sim)
        peer.spin_until(lambda: len(peer.events) >= 2, 10.0)
        executor.spin_once(timeout_sec=1.0)  # a third event would have arrived with them
        published = list(peer.estimates)
        # a pre-burn estimate (e.g. latched by an earlier run) never becomes the prior again
        kept = node._previous["BURNER"]
        stale, other = (min((e for e in published if e.object_id == o),
                            key=lambda e: stamp(e.header.stamp) - BURN)
                        for o in ("BURNER", "CLEAN"))  # their windows 1
        del node._previous["BURNER"], node._previous["CLEAN"]
        for e in (stale, other):
            peer.republish.publish(e)
        peer.spin_until(lambda: "CLEAN" in node._previous)
        executor.spin_once(timeout_sec=0.5)
        assert "BURNER" not in node._previous
        node._previous["BURNER"] = kept
    finally:
        node.destroy_node()
        peer.node.destroy_node()
    first_post = min(Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec)
                     for o in sim.observations if o.object_id == "BURNER" and night_of(o) == 2)
    assert len(peer.events) == 2, [(e.object_id, e.header.stamp) for e in peer.events]
    detected, revised = sorted(peer.events, key=lambda e: e.revision)
    assert (detected.revision, revised.revision) == (0, 1)
    for e in (detected, revised):  # the same burn: the contract's key
        check_event(e, first_post)
        assert (e.last_pre_burn_stamp, e.first_post_burn_stamp) == (
            detected.last_pre_burn_stamp, detected.first_post_burn_stamp)
    # revision 1 comes from the two post-burn nights: it knows the burn better
    assert np.trace(np.reshape(revised.dv_covariance, (3, 3))) < np.trace(
        np.reshape(detected.dv_covariance, (3, 3)))
    assert stamp(revised.post_burn_epoch) - stamp(detected.post_burn_epoch) > 0.5 * DAY
    assert values["maneuvers_detected"] == "1" and values["maneuver_nights_clear"] == "3"
    assert values["maneuver_not_assessed.no_prior"] == "2", values  # the first windows
    assert values["maneuver_assessment_failures"] == "0"
    assert values["fits_converged"] == "6", [e.message for e in published]
    # no window mixes pre- and post-burn data: each passes the residual chi-square test at
    # 1e-4, so six clean windows fail this with probability <= 6e-4 (union bound)
    assert values["fits_inconsistent"] == "0", [e.message for e in published]
    estimates = {o: sorted((e for e in published if e.object_id == o),
                           key=lambda e: stamp(e.header.stamp) - BURN)
                 for o in ("BURNER", "CLEAN")}  # fmt: skip
    before, restart, after = estimates["BURNER"]
    # the window of the detection holds the post-burn night only, fitted without a priori
    assert abs(stamp(restart.window_start) - first_post) < 1e-6  # s, stamp round-off
    assert restart.initial_guess.startswith(START_POST_BURN) and not restart.apriori_weighted
    # ... and so does every later window; the first one, holding every post-burn night,
    # passed the post-burn test and is fitted from its joint fit without a priori
    assert abs(stamp(after.window_start) - first_post) < 1e-6
    assert after.initial_guess == START_PREVIOUS and not after.apriori_weighted
    assert before.characterisation in ("ACTIVE", "DRIFTING", "LIBRATING")
    assert before.maneuvers_detected == 0
    for e in (restart, after):
        assert (e.characterisation, e.maneuvers_detected) == ("ACTIVE", 1), e.characterisation
    assert [e.characterisation_estimates for e in estimates["BURNER"]] == [1, 2, 3]
    assert all(e.maneuvers_detected == 0 and e.characterisation for e in estimates["CLEAN"])
    assert all(e.initial_guess == START_PREVIOUS for e in estimates["CLEAN"][1:])
    for e in published:  # no solve_cr: the configured C_r A/m (the same arithmetic)
        assert e.srp_cr_area_to_mass == DEFAULT_CR * DEFAULT_AREA / DEFAULT_MASS
        assert e.srp_cr_area_to_mass_sigma == 0.0
        assert np.isfinite(e.drift_rate) and e.drift_rate_sigma > 0.0


@pytest.mark.slow
def test_a_window_across_an_undetected_burn_is_published_as_inconsistent(ros_context,
                                                                         four_nights):
    """With maneuver detection off, BURNER's window (2, 3) holds both sides of the burn: it
    converges (the fit absorbs what it can), but its residual chi-square fails the test and
    the estimate says so. Its window (3, 4), post-burn data weighted by that estimate as its
    a priori, fails too (measured chi2 3092 against 536); BURNER's window (1, 2) and CLEAN's
    three pass.

    Why (2, 3) must fail: one orbit through both nights cannot follow a 5 cm/s in-track
    burn, which moves the object 3 dv t ~ 6.5 km along-track half a day after it (~30
    arcsec at GEO range) against 2 arcsec noise. The four clean windows fail at 1e-4 each:
    <= 4e-4 for the test (union bound).
    """
    node, peer = _node_and_peer(ros_context, four_nights,
                                {**PARAMETERS, "maneuver_detection": False})
    try:
        values = _fit_all(node, peer, four_nights)
    finally:
        node.destroy_node()
        peer.node.destroy_node()
    flagged = sorted((e for e in peer.estimates if "residual chi2" in e.message),
                     key=lambda e: stamp(e.window_start) - BURN)
    assert values["fits_inconsistent"] == str(len(flagged)), values
    assert {e.object_id for e in flagged} == {"BURNER"}, [
        (e.object_id, e.message) for e in peer.estimates]
    assert all(e.converged for e in flagged)  # still published as fits, saying so
    # the first flagged window is the one across the burn; none before it
    assert stamp(flagged[0].window_start) - BURN < 0.0 < stamp(flagged[0].window_end) - BURN
    assert all(stamp(e.window_end) - BURN > 0.0 for e in flagged)
    assert not peer.events  # detection was off


def _cut_committed(state_dir: Path) -> bool:
    """The detection's cut is in the state file (committed with its post-burn estimate)."""
    path = state_dir / FILE_NAME
    if not path.exists():
        return False
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        try:
            return db.execute("SELECT count(*) FROM cuts").fetchone()[0] == 1
        except sqlite3.OperationalError:  # the table is not created yet
            return False


@pytest.mark.slow
def test_a_restart_after_a_detection_keeps_the_cut(ros_context, tmp_path):
    """Windows of three nights over five; the burn is between nights 3 and 4. The window
    (2, 3, 4) detects it; the estimator is SIGKILLed once the cut is committed (perhaps
    before its tracking store was cut: the restart must cut it again) and restarted on the
    same state_dir. Night 5 then makes the window (4, 5), the post-burn nights (without the
    durable cut: (3, 4, 5), pre-burn night 3 back in): it passes the post-burn test, is
    fitted without a priori, and the burn awaiting its revision 1 (durable with the cut) is
    published again from it, with the burn still in the characterisation's history."""
    sim = simulate(scenario_from_dict(scenario(5, "2005-07-05T00:00:00Z", cadence_s=600.0)))
    burner = [o for o in sim.observations if o.object_id == "BURNER"]
    first_post = min(Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec)
                     for o in burner if night_of(o) == 3)  # fmt: skip
    command = node_command("estimator_node", {
        **PARAMETERS, "nights_per_window": 3, "state_dir": json.dumps(str(tmp_path))})
    executor = SingleThreadedExecutor(context=ros_context)
    peer = Peer(ros_context, sim, executor)
    estimator = NodeProcess(command)
    try:
        peer.spin_until(lambda: peer.observations.get_subscription_count() > 0, FIT_TIMEOUT_S)
        peer.publish([o for o in burner if night_of(o) < 4])
        peer.wait_values(lambda v: v["received"] == str(sum(night_of(o) < 4 for o in burner)))
        peer.close_nights()
        peer.spin_until(lambda: len(peer.events) == 1 and _cut_committed(tmp_path),
                        FIT_TIMEOUT_S)  # fmt: skip
        old = {bytes(i.endpoint_gid) for i in peer.readers()}
        os.killpg(estimator.pid, signal.SIGKILL)
        estimator.process.wait(10.0)
        estimator = NodeProcess(command)
        # the killed reader may still count as matched: wait for the new one and its reports
        peer.spin_until(lambda: {bytes(i.endpoint_gid) for i in peer.readers()} - old,
                        FIT_TIMEOUT_S)  # fmt: skip
        peer.wait_values(lambda v: "restored" in v)
        executor.spin_once(timeout_sec=1.0)  # matching completes with the discovery
        peer.publish([o for o in burner if night_of(o) == 4])
        peer.wait_values(lambda v: v["received"] == str(sum(night_of(o) == 4 for o in burner)))
        peer.close_nights()
        peer.spin_until(lambda: any(e.window_end.sec > first_post.posix_utc()[0] + DAY
                                    for e in peer.estimates), FIT_TIMEOUT_S)  # fmt: skip
        values = peer.wait_values(lambda v: v["fits_run"] == "1")
        peer.spin_until(lambda: len(peer.events) == 2, 10.0)
    finally:
        estimator.stop()
        peer.node.destroy_node()
    assert values["restored"] != "0" and values["maneuvers_detected"] == "0", values
    detected, revised = peer.events  # nothing detected again after the restart
    assert (detected.revision, revised.revision) == (0, 1)
    assert (revised.last_pre_burn_stamp, revised.first_post_burn_stamp) == (
        detected.last_pre_burn_stamp, detected.first_post_burn_stamp)
    assert revised.residual_chi2 == detected.residual_chi2  # the detection, restored
    last = max(peer.estimates, key=lambda e: stamp(e.header.stamp) - BURN)
    assert last.converged, last.message
    assert abs(stamp(last.window_start) - first_post) < 1e-6  # s: night 4 first, not 3
    assert last.initial_guess == START_PREVIOUS and not last.apriori_weighted
    assert (last.characterisation, last.maneuvers_detected) == ("ACTIVE", 1)
    assert last.characterisation_estimates == 3  # windows (1-3), (4), (4, 5)


def test_srp_area_to_mass_is_the_solved_cr_or_the_configured_one(four_nights):
    """``fill_srp``: a fit of one BURNER window (two-body; C_r not solved) gives the
    configured value with sigma 0; the same result with a solved C_r (the parameter as a
    solve_cr fit reports it) gives C_r and its sigma times the force model's A/m."""
    nights: dict[int, list[TrackedObservation]] = {}
    for o in four_nights.observations:
        if o.object_id == "BURNER":
            nights.setdefault(night_of(o), []).append(TrackedObservation(
                o.object_id, o.site_id, Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec),
                o.azimuth, o.elevation, o.sigma_azimuth, o.sigma_elevation))  # fmt: skip
    (s,) = four_nights.sites
    site = Site(s.latitude, s.longitude, s.height, s.site_id)
    window = nights[0] + nights[1]
    result = fit_window(window, [site] * len(window), "hybrid", None,
                        WindowFitConfig(forces="twobody")).result  # fmt: skip
    force = ForceModel.from_spec(result.epoch, "twobody,srp", mass=1000.0, area=20.0, cr=1.3)
    msg = OrbitEstimate()
    fill_srp(msg, result, force, 1.3, 20.0, 1000.0)
    assert (msg.srp_cr_area_to_mass, msg.srp_cr_area_to_mass_sigma) == (1.3 * 20.0 / 1000.0, 0.0)
    solved = replace(result, parameter_names=[CR_PARAMETER], parameters=np.array([1.1]),
                     parameter_sigmas=np.array([0.05]))  # fmt: skip
    fill_srp(msg, solved, force, 1.3, 20.0, 1000.0)
    assert msg.srp_cr_area_to_mass == 1.1 * (20.0 / 1000.0)  # the same arithmetic
    assert msg.srp_cr_area_to_mass_sigma == 0.05 * (20.0 / 1000.0)


def _epochs(records) -> list[Epoch]:
    """The epochs of simulator records, time-ordered."""
    return sorted((Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec) for o in records),
                  key=lambda e: e - BURN)  # fmt: skip


#: m/s, a north-south (cross-track) burn: stationkeeping N-S burns are metres per second.
DV_NORTH = (0.0, 0.0, 3.0)


@pytest.mark.slow
def test_a_burn_inside_a_night_is_located_there_and_survives_a_restart(ros_context, tmp_path):
    """BURNER makes a 3 m/s cross-track burn at 10:10 UTC, inside the AMOS night of
    2005-07-04 (night 2), seen in tracklets of 4 observations 60 s apart every 30 min
    (``test_burn_location``'s schedule). The window (1, 2) detects it and locates it at the
    break before the first tracklet after the burn: the next tracklet is displaced by ~3 m/s
    x 1,800 s = 5 km (~30 arcsec, 15 sigma per angle), so one break off costs S ~ 8 x 15^2,
    far beyond the plausible interval's 6.6: the interval is that break alone
    (``test_burn_location``), and the event's stamps are the observations around it. The
    restarted window holds the night's post-burn tracklets only. The node is then destroyed
    and a new one started on the same state_dir: night 3 makes the window (2, 3), from the
    located cut on, which passes the post-burn test, and the restored open burn (stored
    without its location) is published again with the located stamps (revision 1)."""
    sim = simulate(scenario_from_dict(scenario(
        4, IN_NIGHT, CADENCE_S, DV_NORTH, track_s=TRACK_S, track_gap_s=TRACK_GAP_S)))
    night = _epochs(o for o in sim.observations if o.object_id == "BURNER" and night_of(o) == 2)
    after = next(k for k, e in enumerate(night) if e - BURN_IN_NIGHT > 0.0)
    first_post, last_pre = night[after], night[after - 1]
    assert after > 0 and first_post - last_pre > LocationConfig().boundary_gap  # a break
    parameters = {**PARAMETERS, "state_dir": str(tmp_path)}
    early = [o for o in sim.observations if night_of(o) < 3]
    node, peer = _node_and_peer(ros_context, sim, parameters)
    try:
        values = _fit_all(node, peer, sim, 4, early)
        peer.spin_until(lambda: len(peer.events) == 1, 10.0)
        published = list(peer.estimates)
        node.destroy_node()
        peer.executor.remove_node(node)
        node = EstimatorNode(context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in parameters.items()])  # fmt: skip
        peer.executor.add_node(node)
        later = _fit_all(node, peer, sim, 2, [o for o in sim.observations if night_of(o) == 3])
        peer.spin_until(lambda: len(peer.events) == 2, 10.0)
    finally:
        node.destroy_node()
        peer.node.destroy_node()
    assert values["maneuvers_detected"] == "1", values
    assert values["maneuvers_located_in_night"] == "1", values
    assert values["maneuver_location_failures"] == "0", values
    assert values["fits_converged"] == "4", [e.message for e in published]
    # the restarted window mixes no pre-burn tracklet: it passes the residual test (1e-4)
    assert values["fits_inconsistent"] == "0", [e.message for e in published]
    detected, revised = peer.events
    assert (detected.revision, revised.revision) == (0, 1)
    for e in (detected, revised):  # 1e-6 s: stamp round-off
        assert abs(stamp(e.last_pre_burn_stamp) - last_pre) < 1e-6
        assert abs(stamp(e.first_post_burn_stamp) - first_post) < 1e-6
        # the 99 % window of the epoch holds the truth (fails 1 seed in 100: fixed seed)
        assert stamp(e.burn_epoch_min) - BURN_IN_NIGHT <= 0.0
        assert stamp(e.burn_epoch_max) - BURN_IN_NIGHT >= 0.0
        # cross-track: Gaussian about the truth with the event's sigma (linearised)
        cov = np.reshape(e.dv_covariance, (3, 3))
        assert abs(e.dv_ric[2] - DV_NORTH[2]) <= DV_Z * math.sqrt(cov[2, 2]), (
            e.dv_ric, np.sqrt(np.diag(cov)))
    # the pre-burn estimate is the prior updated with the night's pre-burn tracklets, at the
    # night's estimate epoch (the detecting window's), as the restart's post-burn one
    assert detected.pre_burn_epoch == detected.post_burn_epoch
    assert revised.residual_chi2 == detected.residual_chi2  # the detection, restored
    burner = sorted((e for e in [*published, *peer.estimates[len(published):]]
                     if e.object_id == "BURNER"), key=lambda e: stamp(e.header.stamp) - BURN)
    before, restart, post = burner
    # the restarted window: night 2 from the located first post-burn observation on only
    assert restart.converged and restart.initial_guess.startswith(START_POST_BURN)
    assert not restart.apriori_weighted
    assert abs(stamp(restart.window_start) - first_post) < 1e-6
    assert restart.observations_used + restart.observations_rejected == len(night) - after
    # its gap is from the estimate tested (window (0, 1)'s), not from the located one
    assert restart.gap_since_previous == pytest.approx(first_post - stamp(before.header.stamp),
                                                       abs=1e-6)  # fmt: skip
    # after the restart the cut holds: window (2, 3) starts at the located observation
    assert later["restored"] != "0" and later["maneuvers_detected"] == "0", later
    assert post.converged and abs(stamp(post.window_start) - first_post) < 1e-6
    assert post.initial_guess == START_PREVIOUS and not post.apriori_weighted


#: A 3 m/s cross-track burn 37 min before the last observation of the AMOS night of
#: 2005-07-04 (night 2, to 14:37 UTC): two tracklets (14:04, 14:34) after it.
LATE_IN_NIGHT = "2005-07-04T14:00:00Z"


@pytest.mark.slow
def test_a_burn_late_in_a_night_detected_a_night_later_is_placed_in_that_night(ros_context):
    """BURNER burns at 14:00 UTC in night 2 (``LATE_IN_NIGHT``; ``test_burn_location``'s
    tracklets). Its window (1, 2) passes the test of night 2 against window (0, 1)'s
    estimate (the post-burn tail of two tracklets is too little: residual chi2 174 against
    the gate 213, elements 16.7 against 21.2, measured by the core on test_burn_location's
    one-object scenario, same schedule and seed; checked here by the counters); the
    window (2, 3) detects it at night 3. Night 3 searched alone would put the burn in the
    gap before night 3, after the true one; the node searches nights 2 and 3 against the
    estimate before the prior (window (0, 1)'s: no burn between) and places it at the
    break 13:37 / 14:04 in night 2: one event (nothing after the detection can make a second
    one: no window follows), counted in the previous night, and the restart fits night 2's
    tail and night 3."""
    late = Epoch.from_utc_iso(LATE_IN_NIGHT)
    sim = simulate(scenario_from_dict(scenario(
        4, LATE_IN_NIGHT, CADENCE_S, DV_NORTH, track_s=TRACK_S, track_gap_s=TRACK_GAP_S)))
    burner = [o for o in sim.observations if o.object_id == "BURNER"]
    night = _epochs(o for o in burner if night_of(o) == 2)
    after = next(k for k, e in enumerate(night) if e - late > 0.0)
    first_post, last_pre = night[after], night[after - 1]
    assert 0 < after < len(night) and first_post - last_pre > LocationConfig().boundary_gap
    node, peer = _node_and_peer(ros_context, sim, PARAMETERS)
    try:
        values = _fit_all(node, peer, sim)
        peer.spin_until(lambda: len(peer.events) >= 1, 10.0)
        peer.executor.spin_once(timeout_sec=1.0)  # a second event would have come with it
    finally:
        node.destroy_node()
        peer.node.destroy_node()
    # night 2 passed (BURNER's and CLEAN's), as did CLEAN's night 3: detected at night 3
    assert values["maneuvers_detected"] == "1" and values["maneuver_nights_clear"] == "3", values
    assert values["maneuvers_located_in_previous_night"] == "1", values
    assert values["maneuvers_located_in_night"] == "1", values
    assert values["maneuver_location_failures"] == "0", values
    assert values["fits_converged"] == "6", [e.message for e in peer.estimates]
    (event,) = peer.events
    assert event.object_id == "BURNER" and event.revision == 0
    pre, post = stamp(event.last_pre_burn_stamp), stamp(event.first_post_burn_stamp)
    assert pre - late < 0.0 < post - late  # the burn between them, inside night 2
    # At its break exactly (1e-6 s: stamp round-off): one tracklet later leaves the 14:04
    # tracklet (4-7 min after the burn: 3 m/s x 240-420 s = 0.7-1.3 km, 4-7 arcsec, 2-3.5
    # sigma per angle, 8 angles) on the pre-burn side, one earlier puts the 13:34 one in the
    # post-burn fit (~3 m/s x 1,560 s = 4.7 km, ~25 arcsec, off it): S grows by tens, far
    # beyond the plausible interval's chi2.ppf(0.99, 1) = 6.6.
    assert abs(pre - last_pre) < 1e-6 and abs(post - first_post) < 1e-6
    restart = max((e for e in peer.estimates if e.object_id == "BURNER"),
                  key=lambda e: stamp(e.header.stamp) - late)  # window (2, 3)
    assert restart.converged and restart.initial_guess.startswith(START_POST_BURN)
    assert abs(stamp(restart.window_start) - first_post) < 1e-6  # night 2 from the break on
    assert (restart.observations_used + restart.observations_rejected
            == len(night) - after + sum(night_of(o) == 3 for o in burner))  # fmt: skip


@pytest.mark.parametrize(
    ("parameters", "error"),
    [
        ({"maneuver_burn_direction": "sideways"}, "maneuver_burn_direction.*sideways"),
        ({"maneuver_boundary_gap": 0.0}, "maneuver_boundary_gap"),
        ({"maneuver_min_post_span": -1.0}, "maneuver_min_post_span"),
        ({"maneuver_min_restart_span": -1.0}, "maneuver_min_restart_span"),
        ({"maneuver_radial_free": True}, "maneuver_radial_free.*retired.*burn_direction"),
    ],
)
def test_bad_maneuver_parameters_refuse_start_up(ros_context, parameters, error):
    overrides = [Parameter(k, value=v) for k, v in parameters.items()]
    with pytest.raises(ValueError, match=error):
        EstimatorNode(context=ros_context, parameter_overrides=overrides)


def test_a_params_file_with_the_retired_parameter_refuses_start_up(tmp_path):
    """rclpy ignores an undeclared parameter of a params file; the node refuses this one
    (and says what replaced it) rather than run with another burn direction than asked."""
    path = tmp_path / "old.yaml"
    path.write_text("/**:\n  ros__parameters:\n    maneuver_radial_free: false\n")
    done = subprocess.run(node_command("estimator_node", params_file=path),
                          capture_output=True, text=True, timeout=FIT_TIMEOUT_S)
    assert done.returncode == 2, done.stderr
    assert "maneuver_radial_free" in done.stderr and "maneuver_burn_direction" in done.stderr
