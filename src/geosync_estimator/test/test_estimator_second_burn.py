"""estimator_node over real DDS: a second burn inside the night after a restart is located
there, and one with too little of its night left awaits the next night for its estimate.

Two GEO objects (TDRS 8's orbit, two-body truth, 2 arcsec noise; AMOS tracklets of 4
observations 60 s apart every 30 min, ``test_burn_location``'s schedule, 06:04-14:37 UTC)
over five nights (0-4, from 2005-07-02), windows of two nights. Each makes two 3 m/s
north-south burns (stationkeeping N-S burns are metres per second), each inside a night, so
the tracklet breaks around it are its located boundary (a tracklet one break off is ~3 m/s x
1,800 s = 5 km, ~30 arcsec, 15 sigma per angle, from the side it does not belong to:
``test_estimator_maneuvers``'s in-night test):

* SECOND (``SECOND_BURNS``): at 12:00 in night 2 (detected by the ordinary test of window
  (1, 2); the restart fits night 2 from 12:04 on), then 19 h later at 07:00 in night 3,
  inside the night after the restart: window (2, 3) is tested by one orbit through the
  post-burn observations (``core.post_burn``), fails it, and the burn is located inside
  night 3 against the segment's fit (about 7 h of night 3 after it: the track restarts
  there);
* SHORT (``SHORT_BURNS``): at 09:40 in night 2, then at 12:00 in night 3: its post-burn
  part (12:04-14:37, 2.6 h) is shorter than ``LocationConfig.min_restart_span`` (4 h), so
  window (2, 3) is not fitted, the event is published without a dv, and window (3, 4)
  (that part and night 4), fitted from the pre-burn estimate's state without a priori, is
  the burn's first post-burn estimate (revision 1), across a node restart between nights 3
  and 4 (the open burn and its state are durable, ``state_dir``).

False alarms: the one clear test here is SECOND's post-burn test of window (3, 4) (windows
(0, 1) have no prior, SHORT's window (3, 4) awaits its estimate, the others detect), at
1e-4: a spurious event fails this with probability <= 1e-4; the seed is fixed, so a pass
is reproducible. One graph serves the module's tests (each asserts one behaviour).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from test_burn_location import CADENCE_S, TRACK_GAP_S, TRACK_S
from test_estimator_maneuvers import (
    DV_NORTH,
    DV_Z,
    PARAMETERS,
    _epochs,
    _fit_all,
    _node_and_peer,
    night_of,
    stamp,
)

from geosync_estimator.core.burn_location import LocationConfig
from geosync_estimator.core.maneuver_tracking import START_POST_BURN
from geosync_estimator.estimator_node import EstimatorNode
from geosync_msgs.msg import ManeuverEvent, OrbitEstimate
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

SECOND_BURNS = ("2005-07-04T12:00:00Z", "2005-07-05T07:00:00Z")
SHORT_BURNS = ("2005-07-04T09:40:00Z", "2005-07-05T12:00:00Z")
NIGHTS = 5
#: windows per object: (0, 1), (1, 2), (2, 3), (3, 4)
FITS = 2 * (NIGHTS - 1)

pytestmark = pytest.mark.slow  # one graph of five nights (~8 fits and 4 locations)


def _scenario() -> dict:
    return {
        "objects": [
            {"id": "SECOND", "forces": "twobody",
             "maneuvers": [{"utc": t, "dv_ric_mps": list(DV_NORTH)} for t in SECOND_BURNS]},
            {"id": "SHORT", "forces": "twobody", "mean_anomaly_deg": 15.5343,
             "maneuvers": [{"utc": t, "dv_ric_mps": list(DV_NORTH)} for t in SHORT_BURNS]}],
        "noise": {"seed": 3},
        "schedule": {"nights": NIGHTS, "cadence_s": CADENCE_S, "track_s": TRACK_S,
                     "track_gap_s": TRACK_GAP_S, "truth_step_s": 300.0},
    }  # fmt: skip


def _break(sim, object_id: str, night: int, burn: Epoch) -> tuple[Epoch, Epoch]:
    """The observations of ``object_id``'s ``night`` around ``burn`` (last pre, first post)."""
    epochs = _epochs(o for o in sim.observations
                     if o.object_id == object_id and night_of(o) == night)  # fmt: skip
    k = next(k for k, e in enumerate(epochs) if e - burn > 0.0)
    assert 0 < k and epochs[k] - epochs[k - 1] > LocationConfig().boundary_gap  # a break
    return epochs[k - 1], epochs[k]


#: the graph's outcome, run by the first test that asks (``run``)
_RUN: list[tuple] = []


@pytest.fixture
def run(ros_context, tmp_path) -> tuple[object, list[dict[str, str]], list[OrbitEstimate],
                                        list[ManeuverEvent]]:  # fmt: skip
    """The five nights through the node: (simulation, its two diagnostics, estimates, events).

    Run once, in the first test's own domain (``ros_context``); the others reuse its
    outcome (they start no node).
    """
    if not _RUN:
        _RUN.append(_graph(ros_context, tmp_path))
    return _RUN[0]


def _graph(ros_context, state_dir: Path) -> tuple:
    """Nights 0-3 through a node, then nights 4 through a new one on the same ``state_dir``
    (SHORT's burn awaits its estimate across the restart; SECOND's its revision 1)."""
    sim = simulate(scenario_from_dict(_scenario()))
    parameters = {**PARAMETERS, "state_dir": str(state_dir)}
    node, peer = _node_and_peer(ros_context, sim, parameters)
    try:
        early = _fit_all(node, peer, sim, FITS - 2,
                         [o for o in sim.observations if night_of(o) < NIGHTS - 1])
        peer.spin_until(lambda: len(peer.events) == 4, 10.0)  # both objects' two detections
        node.destroy_node()
        peer.executor.remove_node(node)
        node = EstimatorNode(context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in parameters.items()])  # fmt: skip
        peer.executor.add_node(node)
        later = _fit_all(node, peer, sim, 2,
                         [o for o in sim.observations if night_of(o) == NIGHTS - 1])
        peer.spin_until(lambda: len(peer.events) >= 6, 10.0)  # the two revisions 1
        peer.executor.spin_once(timeout_sec=1.0)  # a seventh event would have come with them
    finally:
        node.destroy_node()
        peer.node.destroy_node()
    return sim, [early, later], list(peer.estimates), list(peer.events)


def _of(items, object_id: str) -> list:
    return sorted((e for e in items if e.object_id == object_id),
                  key=lambda e: (stamp(e.header.stamp) - Epoch.from_utc_iso(SECOND_BURNS[0]),
                                 getattr(e, "revision", 0)))  # fmt: skip


def _burns(events: list[ManeuverEvent]) -> dict[tuple[int, int, int, int], list]:
    """Events by burn (the contract's key: the gap's two stamps), each by revision."""
    burns: dict[tuple[int, int, int, int], list] = {}
    for e in events:
        key = (e.last_pre_burn_stamp.sec, e.last_pre_burn_stamp.nanosec,
               e.first_post_burn_stamp.sec, e.first_post_burn_stamp.nanosec)
        burns.setdefault(key, []).append(e)
    return {k: sorted(v, key=lambda e: e.revision) for k, v in sorted(burns.items())}


def _assert_gap(event: ManeuverEvent, gap: tuple[Epoch, Epoch]) -> None:
    """The event's gap is the break around the burn exactly (1e-6 s: stamp round-off)."""
    assert abs(stamp(event.last_pre_burn_stamp) - gap[0]) < 1e-6
    assert abs(stamp(event.first_post_burn_stamp) - gap[1]) < 1e-6


def _assert_dv(event: ManeuverEvent, burn: Epoch) -> None:
    """The 99 % epoch window holds the truth (1 seed in 100 fails: fixed seed) and the
    cross-track dv is Gaussian about the truth with the event's sigma (linearised; 99.9 %)."""
    assert stamp(event.burn_epoch_min) - burn <= 0.0 <= stamp(event.burn_epoch_max) - burn
    cov = np.reshape(event.dv_covariance, (3, 3))
    assert abs(event.dv_ric[2] - DV_NORTH[2]) <= DV_Z * math.sqrt(cov[2, 2]), (
        event.dv_ric, np.sqrt(np.diag(cov)))


def test_the_counts_say_four_burns_located_in_their_nights(run):
    _, (early, later), estimates, _ = run
    assert early["maneuvers_detected"] == "4", early
    assert early["maneuvers_located_in_night"] == "4", early
    assert later["restored"] != "0" and later["maneuvers_detected"] == "0", later
    for values in (early, later):
        assert values["maneuver_location_failures"] == "0", values
        assert values["maneuver_assessment_failures"] == "0", values
        # no window mixes pre- and post-burn observations: each converged one passes the
        # residual chi-square test at 1e-4 (7 of them: <= 7e-4 by the union bound)
        assert values["fits_inconsistent"] == "0", [e.message for e in estimates]
    # all but SHORT's window (2, 3), which awaits the next night
    assert (early["fits_converged"], later["fits_converged"]) == (str(FITS - 3), "2"), [
        e.message for e in estimates]


def test_a_second_burn_in_the_night_after_a_restart_is_located_there(run):
    sim, _, estimates, events = run
    first, second = (Epoch.from_utc_iso(t) for t in SECOND_BURNS)
    gaps = [_break(sim, "SECOND", 2, first), _break(sim, "SECOND", 3, second)]
    burns = _burns(_of(events, "SECOND"))
    assert len(burns) == 2, burns  # exactly two burns
    (one,), (detected, revised) = burns.values()  # the first is replaced before revision 1
    _assert_gap(one, gaps[0])
    _assert_dv(one, first)
    assert (detected.revision, revised.revision) == (0, 1)
    assert (revised.last_pre_burn_stamp, revised.first_post_burn_stamp) == (
        detected.last_pre_burn_stamp, detected.first_post_burn_stamp)
    # [last_pre, first_post] brackets the second burn inside night 3 (not the gap before
    # it). Against the segment's fit (a 2.6 h arc 16 h earlier, a wide covariance) the
    # tracklet 4-7 min after the burn (0.7-1.3 km, 4-7 arcsec off the pre-burn orbit) may
    # be plausible on either side: the gap then spans two breaks (measured: 06:37-07:34);
    # the next one (34-37 min after it: 6-7 km, >= 30 arcsec, 15 sigma per angle, S up by
    # ~8 x 15^2 on the wrong side) is not: first_post at most one tracklet period late
    night3 = _epochs(o for o in sim.observations if o.object_id == "SECOND" and night_of(o) == 3)
    last_pre, first_post = stamp(detected.last_pre_burn_stamp), stamp(
        detected.first_post_burn_stamp)  # fmt: skip
    assert night3[0] - last_pre <= 0.0 and last_pre - gaps[1][0] <= 0.0
    assert 0.0 <= first_post - gaps[1][1] <= TRACK_GAP_S + TRACK_S + 1e-6  # s: round-off
    _assert_dv(detected, second)
    _assert_dv(revised, second)
    # detected by the post-burn test (its statistic in the residual fields, 6 dof)
    assert detected.residual_dof == 6 and detected.element_group == ""
    windows = _of(estimates, "SECOND")
    assert len(windows) == NIGHTS - 1 and all(e.converged for e in windows)
    # the windows after each burn start at its located first post-burn observation: no
    # window after the second burn's detection holds a pre-burn observation of it
    for e, start in zip(windows[1:], [gaps[0][1], first_post, first_post], strict=True):
        assert abs(stamp(e.window_start) - start) < 1e-6, (e.window_start, start)
    assert windows[2].initial_guess.startswith(START_POST_BURN)
    assert not windows[2].apriori_weighted


def test_a_burn_with_too_little_night_left_is_estimated_from_the_next_night(run):
    sim, _, estimates, events = run
    first, second = (Epoch.from_utc_iso(t) for t in SHORT_BURNS)
    gaps = [_break(sim, "SHORT", 2, first), _break(sim, "SHORT", 3, second)]
    night3 = _epochs(o for o in sim.observations if o.object_id == "SHORT" and night_of(o) == 3)
    assert night3[-1] - gaps[1][1] < LocationConfig().min_restart_span  # the case
    burns = _burns(_of(events, "SHORT"))
    assert len(burns) == 2, burns
    (one,), (detected, estimated) = burns.values()
    _assert_gap(one, gaps[0])
    assert (detected.revision, estimated.revision) == (0, 1)
    # at detection, at once: stamped at night 3's end, no dv (NaN), the gap its window
    assert abs(stamp(detected.header.stamp) - night3[-1]) < 1e-6
    assert np.isnan(detected.dv_ric).all()
    _assert_gap(detected, gaps[1])
    _assert_gap(estimated, gaps[1])
    assert estimated.residual_chi2 == detected.residual_chi2  # the detection, restored
    windows = _of(estimates, "SHORT")
    assert len(windows) == NIGHTS - 1
    waiting, post = windows[2], windows[3]
    # window (2, 3) is not fitted: no short-arc estimate for the association to predict from
    assert not waiting.converged and waiting.status == OrbitEstimate.STATUS_INSUFFICIENT_DATA
    assert "awaits its next night" in waiting.message, waiting.message
    # window (3, 4): night 3's post-burn part and night 4, fitted without a priori
    assert post.converged and not post.apriori_weighted, post.message
    assert abs(stamp(post.window_start) - gaps[1][1]) < 1e-6
    assert abs(stamp(estimated.post_burn_epoch) - stamp(post.header.stamp)) < 1e-6
    _assert_dv(estimated, second)
    # the goal: max(10 %, 5 mm/s) of the burn's size
    error = float(np.linalg.norm(np.asarray(estimated.dv_ric) - DV_NORTH))
    assert error <= max(0.1 * np.linalg.norm(DV_NORTH), 0.005), estimated.dv_ric
