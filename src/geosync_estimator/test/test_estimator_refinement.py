"""estimator_node over real DDS: a burn's estimate is refined by the post-burn windows after
its post-burn test's pass (``maneuver_refine_windows``, ``core.burn_refinement``), across a
SIGKILL and restart of the node in the middle of the refinement; an estimate that is not
tighter is kept back; none with ``maneuver_refine_windows`` 0, and a negative count refuses
start-up.

BURNER (``test_estimator_maneuvers``' scenario: TDRS 8's orbit, two-body truth, 2 arcsec
noise, 300 s cadence, AMOS) makes a 5 cm/s in-track burn at 2005-07-04T00:00 UTC, between
nights 1 and 2 (0-based, from 2005-07-02), and is observed for seven nights; windows of two
nights. Window (1, 2) detects the burn (revision 0, from night 2's restart fit), window
(2, 3) passes the post-burn test (revision 1, the first two-night post-burn estimate), and
the windows (3, 4), (4, 5) and (5, 6), ordinary tests against their prior, each re-estimate
the burn (``maneuver_refine_windows`` 3, the default): published as the next revision when
its dv covariance is tighter than the latest published one, else kept back; after (5, 6)
the burn closes. The node is SIGKILLed once window (3, 4) and its open burn (two windows
left) are committed, and restarted on the same ``state_dir``; nights 5 and 6 then come.

False alarms: the burn-free tests are the post-burn test of (2, 3) and the ordinary tests of
nights 4, 5 and 6 at 1e-4 each: a spurious detection fails this with probability <= 4e-4
(union bound); the seed is fixed, so a pass is reproducible.
"""

from __future__ import annotations

import json
import math
import sqlite3
from dataclasses import replace
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from estimator_process import kill_and_restart, start_estimator
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from scipy.stats import chi2
from test_estimator_maneuvers import (
    BURN_UTC,
    DAY,
    DV_RIC,
    DV_Z,
    FIT_TIMEOUT_S,
    N_GEO,
    PARAMETERS,
    Peer,
    _fit_all,
    _node_and_peer,
    check_event,
    night_of,
    scenario,
    stamp,
)

from geosync_estimator.core.burn_refinement import REFINE_WINDOWS
from geosync_estimator.core.state_store import FILE_NAME
from geosync_estimator.estimator_node import EstimatorNode
from geosync_msgs.msg import ManeuverEvent
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

NIGHTS = 7
#: the nights before the kill: windows (0, 1) to (3, 4)
BEFORE_KILL = 5


@pytest.fixture(scope="module")
def burner() -> tuple[object, list, Epoch]:
    """The simulation, BURNER's observations over the seven nights, its first post-burn one."""
    sim = simulate(scenario_from_dict(scenario(NIGHTS, BURN_UTC)))
    observations = [o for o in sim.observations if o.object_id == "BURNER"]
    first_post = min(Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec)
                     for o in observations if night_of(o) == 2)  # fmt: skip
    return sim, observations, first_post


def _track(state_dir: Path) -> list | None:
    """The committed open burn's ``track`` entry ([awaiting, revision, refine_left,
    dv_trace]), None without one (or before the file and its tables exist)."""
    path = state_dir / FILE_NAME
    if not path.exists():
        return None
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        try:
            rows = db.execute("SELECT detection FROM open_burns").fetchall()
        except sqlite3.OperationalError:  # the table is not created yet
            return None
    return json.loads(rows[0][0])["track"] if rows else None


def _trace(event: ManeuverEvent) -> float:
    """m^2/s^2, the trace of the event's RIC dv covariance."""
    return float(np.trace(np.reshape(event.dv_covariance, (3, 3))))


def _send(peer: Peer, observations: list) -> None:
    """Publish ``observations`` to the node (its reader matched), close the nights."""
    peer.publish(observations)
    peer.wait_values(lambda v: v["received"] == str(len(observations)))
    peer.close_nights()


@pytest.mark.slow
def test_later_windows_refine_the_burn_across_a_restart(ros_context, tmp_path, burner):
    sim, observations, first_post = burner
    peer = Peer(ros_context, sim, SingleThreadedExecutor(context=ros_context))
    command, estimator = start_estimator(peer, {**PARAMETERS, "state_dir": str(tmp_path)},
                                         FIT_TIMEOUT_S)  # fmt: skip
    try:
        _send(peer, [o for o in observations if night_of(o) < BEFORE_KILL])
        # window (3, 4) refined the burn and its open burn is durable: two windows left
        peer.spin_until(lambda: (_track(tmp_path) or [0, 0, 0])[2] == REFINE_WINDOWS - 1,
                        FIT_TIMEOUT_S)  # fmt: skip
        early = peer.wait_values(lambda v: v["fits_run"] == str(BEFORE_KILL - 1))
        before_kill = len(peer.events)
        estimator = kill_and_restart(peer, estimator, command, FIT_TIMEOUT_S)
        _send(peer, [o for o in observations if night_of(o) >= BEFORE_KILL])
        peer.spin_until(lambda: _track(tmp_path) is None, FIT_TIMEOUT_S)  # closed
        # a report after the last window's refinement (counted before its commit)
        later = peer.wait_values(lambda v: v["fits_run"] == str(NIGHTS - BEFORE_KILL))
        peer.executor.spin_once(timeout_sec=1.0)  # a last event would have come with the fit
    finally:
        estimator.stop()
        peer.node.destroy_node()
    assert early["maneuvers_detected"] == "1" and later["restored"] != "0", (early, later)
    assert later["maneuvers_detected"] == "0", later  # nothing detected again
    for values in (early, later):
        assert values["fits_converged"] == values["fits_run"], values
        assert values["maneuver_assessment_failures"] == "0", values
    # every window after the pass refined the burn: published or kept back, three in all
    refined = [int(v["maneuvers_refined"]) for v in (early, later)]
    kept = [int(v["maneuver_refinements_kept_back"]) for v in (early, later)]
    assert [r + k for r, k in zip(refined, kept, strict=True)] == [1, REFINE_WINDOWS - 1]
    events = list(peer.events)
    assert len(events) == 2 + sum(refined) and before_kill == 2 + refined[0], [
        e.revision for e in events]
    assert sum(refined) >= 1  # at least one refinement published (revision 2 or more)
    # one burn, its revisions 0, 1, 2, ... in order, across the restart
    assert [e.revision for e in events] == list(range(len(events)))
    for e in events:
        check_event(e, first_post)  # the same burn, consistent with its covariance
        assert (e.last_pre_burn_stamp, e.first_post_burn_stamp) == (
            events[0].last_pre_burn_stamp, events[0].first_post_burn_stamp)
    # the rule: each revision is tighter than the one before (revision 1 than the
    # detection's: two post-burn nights against one)
    traces = [_trace(e) for e in events]
    assert all(b < a for a, b in pairwise(traces)), traces
    # the goal, max(10 %, 5 mm/s) of the burn's size, for the last revision. The scenario
    # supports it: where check_event's bounds hold, the in-track and cross-track error is
    # at most sqrt(chi2.ppf(0.999, 2) x their trace) (|e|^2 <= lambda_max d2 <= trace d2)
    # and the radial one at most its epoch term 2 dv_I sin(n dt) plus DV_Z sigma_R (0 when
    # the hypothesis fixes it: no radial part, sigma 0); their root sum square is under the
    # goal (asserted), so the goal fails only with them
    last = events[-1]
    cov = np.reshape(last.dv_covariance, (3, 3))
    dt = max(stamp(last.burn_epoch) - stamp(last.burn_epoch_min),
             stamp(last.burn_epoch_max) - stamp(last.burn_epoch))
    radial = 0.0 if cov[0, 0] == 0.0 else (
        2.0 * DV_RIC[1] * abs(math.sin(min(N_GEO * dt, math.pi / 2)))
        + DV_Z * math.sqrt(cov[0, 0]))  # fmt: skip
    bound = math.hypot(math.sqrt(chi2.ppf(0.999, 2) * np.trace(cov[1:, 1:])), radial)
    goal = max(0.1 * float(np.linalg.norm(DV_RIC)), 0.005)
    assert bound < goal, (bound, goal)
    assert float(np.linalg.norm(np.asarray(last.dv_ric) - DV_RIC)) <= goal, last.dv_ric
    # each revision from a later window's estimate (a night on at least)
    posts = [stamp(e.post_burn_epoch) for e in events]
    assert all(b - a > 0.5 * DAY for a, b in pairwise(posts)), posts


@pytest.mark.slow
def test_no_refinement_with_zero_windows(ros_context, burner):
    """``maneuver_refine_windows`` 0: the old behaviour, the burn closes at its post-burn
    test's pass (revision 1), and window (3, 4) publishes no revision."""
    sim, observations, first_post = burner
    node, peer = _node_and_peer(ros_context, sim, {**PARAMETERS, "maneuver_refine_windows": 0})
    try:
        values = _fit_all(node, peer, sim, BEFORE_KILL - 1, [o for o in observations
                                                             if night_of(o) < BEFORE_KILL])
        peer.spin_until(lambda: len(peer.events) >= 2, 10.0)
        peer.executor.spin_once(timeout_sec=1.0)  # a third event would have come with them
        open_burns = dict(node._open_burns)
    finally:
        node.destroy_node()
        peer.node.destroy_node()
    assert values["fits_converged"] == str(BEFORE_KILL - 1), values
    assert (values["maneuvers_refined"], values["maneuver_refinements_kept_back"]) == ("0", "0")
    assert [e.revision for e in peer.events] == [0, 1]
    for e in peer.events:
        check_event(e, first_post)
    assert open_burns == {}


@pytest.mark.slow
def test_a_refinement_not_tighter_is_kept_back(ros_context, burner):
    """After revision 1 (windows up to (2, 3)) the open burn's dv trace is set to 0, below
    any estimate's (as if revision 1 had been tighter than every later one): window (3, 4)
    then re-estimates the burn, keeps it back (counted, no event) and leaves the burn open
    at revision 1 with one window less."""
    sim, observations, _ = burner
    node, peer = _node_and_peer(ros_context, sim, PARAMETERS)
    try:
        _fit_all(node, peer, sim, BEFORE_KILL - 2,
                 [o for o in observations if night_of(o) < BEFORE_KILL - 1])
        # revision 1 published, then the burn stored refining (the worker, after the event)
        peer.spin_until(lambda: len(peer.events) == 2 and getattr(
            node._open_burns.get("BURNER"), "refine_left", 0) == REFINE_WINDOWS, 10.0)
        with node._lock:
            opened = node._open_burns["BURNER"]
            node._open_burns["BURNER"] = replace(opened, dv_trace=0.0)
        night = [o for o in observations if night_of(o) == BEFORE_KILL - 1]
        peer.publish(night)
        peer.spin_until(lambda: node._received == len(observations) - sum(
            night_of(o) >= BEFORE_KILL for o in observations))  # fmt: skip
        peer.close_nights()
        values = peer.wait_values(lambda v: v["maneuver_refinements_kept_back"] == "1")
        peer.executor.spin_once(timeout_sec=1.0)  # an event would have come with the fit
        after = node._open_burns["BURNER"]
    finally:
        node.destroy_node()
        peer.node.destroy_node()
    assert opened.revision == 1
    assert values["maneuvers_refined"] == "0" and values["fits_converged"] == str(
        BEFORE_KILL - 1), values
    assert [e.revision for e in peer.events] == [0, 1]
    assert (after.revision, after.refine_left, after.dv_trace) == (1, REFINE_WINDOWS - 1, 0.0)


def test_a_negative_refinement_count_refuses_start_up(ros_context):
    overrides = [Parameter("maneuver_refine_windows", value=-1)]
    with pytest.raises(ValueError, match="maneuver_refine_windows"):
        EstimatorNode(context=ros_context, parameter_overrides=overrides)


#: A 3 m/s north-south burn 37 min before night 2's last observation (14:37 UTC): night 2's
#: window passes (its tail absorbed), night 3's detects it and locates it in night 2.
LATE_BURN_UTC = "2005-07-04T14:00:00Z"
LATE_DV = (0.0, 0.0, 3.0)


@pytest.mark.slow
def test_a_burn_without_a_post_burn_test_is_refined_after_its_next_window(ros_context):
    """The burn is detected in window (2, 3) and located in night 2's last 37 min (revision
    0, from the restart fit of night 2's tail and night 3). Window (3, 4) no longer holds
    the whole post-burn part (two-night windows), so no post-burn test comes; its clear
    ordinary test stands for the pass (revision 1) and opens the refinement, which windows
    (4, 5) and (5, 6) use (published when tighter). Before this the burn never got a
    revision after its detection."""
    sim = simulate(scenario_from_dict(scenario(NIGHTS, LATE_BURN_UTC, dv_ric=LATE_DV)))
    node, peer = _node_and_peer(ros_context, sim, PARAMETERS)
    try:
        _fit_all(node, peer, sim, NIGHTS - 1,
                 [o for o in sim.observations if o.object_id == "BURNER"])
        # the last window's refinement is counted after its estimate is published
        values = peer.wait_values(lambda v: int(v["maneuvers_refined"])
                                  + int(v["maneuver_refinements_kept_back"]) >= 2)
        peer.executor.spin_once(timeout_sec=1.0)  # a later event would have come with them
        opened = node._open_burns.get("BURNER")
    finally:
        node.destroy_node()
        peer.node.destroy_node()
    assert values["maneuvers_detected"] == "1" and values["fits_converged"] == values[
        "fits_run"], values
    assert values["maneuvers_located_in_previous_night"] == "1", values  # the case
    events = list(peer.events)
    revisions = [e.revision for e in events]
    assert revisions == list(range(len(events))) and len(events) >= 2, revisions
    truth = np.asarray(LATE_DV)
    goal = max(0.1 * float(np.linalg.norm(truth)), 0.005)
    for e in events:  # the same burn, its gap the detection's
        assert (e.last_pre_burn_stamp, e.first_post_burn_stamp) == (
            events[0].last_pre_burn_stamp, events[0].first_post_burn_stamp)
        # 3 m/s: the goal is 0.3 m/s, against sigmas of mm/s (one-site nights)
        assert float(np.linalg.norm(np.asarray(e.dv_ric) - truth)) <= goal, e.dv_ric
    # the refinement windows: (4, 5) and (5, 6) used, one left; the published ones tighter
    refined = int(values["maneuvers_refined"])
    kept = int(values["maneuver_refinements_kept_back"])
    assert refined + kept == 2 and len(events) == 2 + refined, values
    traces = [_trace(e) for e in events[1:]]
    assert all(b < a for a, b in pairwise(traces)), traces
    assert opened is not None and opened.refine_left == REFINE_WINDOWS - 2
