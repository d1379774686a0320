"""A north-south burn with both nodes in the gap is reported with its mirror solution.

``maneuver_estimation``, *The node ambiguity*: a plane change leaves the pre- and post-burn
orbits crossing at both ends of the line through the burn point and the Earth's centre,
so the opposite normal dv half an orbit later gives the same post-burn orbit. The
estimate must report both and span both in its epoch window; one of the two is the truth.
"""

from __future__ import annotations

import math

import numpy as np
from test_maneuver import GOAL_ABS, WINDOW, _goal, _pair, _truth_epoch

from geosync_estimator.core.maneuver_estimation import CROSS_TRACK, estimate_burn
from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import Simulation, simulate

#: m/s, a stationkeeping plane change: the velocity turned, its speed kept (in-track part
#: -dv^2 / 2v), so the two nodes' solutions are exactly equivalent.
DV = 1.0
V_GEO = math.sqrt(GM_DEFAULT / A_GEO)
#: 1.5 h after the last pre-burn observation (2005-07-03T14:50Z); the gap ends at
#: 2005-07-04T06:05Z, so the other node, ~12 h later, also lies in the gap.
BURN_UTC = "2005-07-03T16:20:00Z"


def _plane_change(utc: str) -> Simulation:
    dv = [0.0, -(DV**2) / (2.0 * V_GEO), DV]
    obj = {"id": "TDRS-8", "forces": "twobody", "mean_anomaly_deg": 12.5343,
           "maneuvers": [{"utc": utc, "dv_ric_mps": dv}]}  # fmt: skip
    return simulate(scenario_from_dict({
        "objects": [obj], "noise": {"seed": 5},
        "schedule": {"nights": 4, "cadence_s": 300.0, "truth_step_s": 300.0}}))  # fmt: skip


def test_both_nodes_in_the_gap_give_the_estimate_and_its_mirror():
    sim = _plane_change(BURN_UTC)
    prior, post, last_pre, first_post = _pair(sim)
    burn = estimate_burn(prior, post, last_pre, first_post, WINDOW, radial_free=None)
    truth = _truth_epoch(sim)
    assert burn.hypothesis == CROSS_TRACK and burn.mirror is not None
    epochs = [burn.epoch, burn.mirror[0]]
    dvs = [burn.dv_ric, burn.mirror[1]]
    # The window spans both solutions and the truth.
    for t in (*epochs, truth):
        assert burn.window[0] - t <= 0.0 <= burn.window[1] - t
    # Half an orbit apart (pi / n = 11.97 h at GEO, to the hour the search allows).
    assert abs(abs(epochs[1] - epochs[0]) - math.pi * math.sqrt(A_GEO**3 / GM_DEFAULT)) < 3600
    # One is the truth: position continuity fixes a node crossing to the along-track sigma
    # over the speed (the estimate's own 1-sigma, ``burn.sigma``; 10 sigma, or a minute at
    # least); its dv within the goal. The other is its mirror: the normal dv reversed.
    k = int(np.argmin([abs(t - truth) for t in epochs]))
    assert abs(epochs[k] - truth) <= max(10.0 * burn.sigma, 60.0)
    true_dv = np.array([0.0, -(DV**2) / (2.0 * V_GEO), DV])
    assert np.all(np.abs(dvs[k] - true_dv) <= _goal(DV))
    mirrored = true_dv * np.array([1.0, 1.0, -1.0])
    assert np.all(np.abs(dvs[1 - k] - mirrored) <= _goal(DV))


def test_an_in_track_burn_has_no_mirror():
    from test_maneuver import _simulate

    sim = _simulate((0.0, 0.05, 0.0), nights=4, seed=3)
    prior, post, last_pre, first_post = _pair(sim)
    burn = estimate_burn(prior, post, last_pre, first_post, WINDOW, radial_free=None)
    assert burn.mirror is None
    assert abs(burn.dv_ric[1] - 0.05) <= max(_goal(0.05), GOAL_ABS)
