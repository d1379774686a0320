"""The post-burn test (core.post_burn) and the burn's revision-1 re-estimate.

A two-body object seen by the simulator's default network for four nights (day 0 =
2005-07-02), a 5 cm/s in-track burn on day 2 at 00:00 UTC (between nights 1 and 2) or
none. "The restart" is the fit of one night alone, what the estimator restarts a track
from after a detection.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2, norm

from geosync_estimator.core.batch import BatchSettings
from geosync_estimator.core.maneuver_estimation import estimate_burn
from geosync_estimator.core.post_burn import post_burn_test, post_burn_tests
from geosync_estimator.core.tracking_records import TrackedObservation
from geosync_estimator.core.window_batch import fit_window
from geosync_estimator.core.window_fit import PriorEstimate, WindowFitConfig
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

START = Epoch.from_utc_iso("2005-07-02T00:00:00Z")
BURN_UTC = "2005-07-04T00:00:00Z"
DV = (0.0, 0.05, 0.0)  # m/s RIC, the smallest burn
FIT = WindowFitConfig(forces="twobody", settings=BatchSettings(step=60.0))
P_FA = 1e-4  # the estimator's default false-alarm probability per object-night
DAY_S = 86_400.0

Night = list[tuple[TrackedObservation, Site]]


def _nights(dv: tuple[float, float, float] | None, seed: int) -> list[Night]:
    obj: dict = {"id": "OBJ", "forces": "twobody"}
    if dv is not None:
        obj["maneuvers"] = [{"utc": BURN_UTC, "dv_ric_mps": list(dv)}]
    sim = simulate(scenario_from_dict({"objects": [obj], "noise": {"seed": seed},
                                       "schedule": {"nights": 4, "cadence_s": 600.0}}))
    sites = {s.site_id: Site(s.latitude, s.longitude, s.height, s.site_id) for s in sim.sites}
    out: dict[int, Night] = {}
    for o in sim.observations:
        e = Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec)
        out.setdefault(int((e - START) // DAY_S), []).append(
            (TrackedObservation("OBJ", o.site_id, e, o.azimuth, o.elevation, o.sigma_azimuth,
                                o.sigma_elevation), sites[o.site_id]))  # fmt: skip
    return [out[k] for k in sorted(out)]


def _fit(*nights: Night) -> PriorEstimate:
    pairs = [p for n in nights for p in n]
    outcome = fit_window([o for o, _ in pairs], [s for _, s in pairs], "hybrid", None, FIT)
    assert outcome.converged, outcome.message
    r = outcome.result
    return PriorEstimate(r.epoch, r.cartesian, r.covariance_cartesian)


def _item(segment: Night, night: Night, start: PriorEstimate):
    return ([o for o, _ in segment], [s for _, s in segment], [o for o, _ in night],
            [s for _, s in night], start, None)


@pytest.fixture(scope="module")
def quiet() -> list[Night]:
    return _nights(None, seed=7)


@pytest.fixture(scope="module")
def burner() -> list[Night]:
    return _nights(DV, seed=7)


def test_a_burn_free_night_after_a_restart_passes_and_gives_the_joint_fit(quiet):
    segment, night = quiet[1], quiet[2]
    test = post_burn_test(*_item(segment, night, _fit(segment))[:5], P_FA, FIT)
    # Without a burn LR ~ chi2(6): above the gate with probability P_FA = 1e-4 by
    # construction, so this fixed seed passes unless the statistic is wrong.
    assert test.dof == 6 and test.gate == pytest.approx(chi2.isf(P_FA, 6))
    assert not test.detected and 0.0 <= test.statistic < test.gate
    # the joint fit holds both nights and knows the orbit better than the one-night restart
    assert test.joint.residuals.shape[0] == len(segment) + len(night)
    assert np.trace(test.joint.covariance_cartesian[:3, :3]) < np.trace(
        test.segment.covariance_cartesian[:3, :3])


def test_a_5_cm_s_burn_after_a_restart_is_detected(burner):
    # nights 1 (segment, pre-burn) and 2 (post-burn): one orbit cannot hold both. 5 cm/s
    # in-track moves the object ~3 dv t = 13 km along-track a day later, ~70 arcsec
    # against 2 arcsec noise: LR is thousands against a gate of 28.
    segment, night = burner[1], burner[2]
    (test,) = post_burn_tests([_item(segment, night, _fit(segment))], P_FA, FIT)
    assert test.detected and test.statistic > test.gate
    assert test.night.residuals.shape[0] == len(night)  # the restart of the new burn


def test_the_revision_1_estimate_from_the_joint_fit_meets_the_goal(burner):
    pre = _fit(burner[0], burner[1])
    last_pre, first_post = burner[1][-1][0].epoch, burner[2][0][0].epoch
    restart = _fit(burner[2])  # revision 0: the detecting night alone
    test = post_burn_test(*_item(burner[2], burner[3], restart)[:5], P_FA, FIT)
    assert not test.detected  # no burn between nights 2 and 3: the window has converged
    joint = PriorEstimate(test.joint.epoch, test.joint.cartesian,
                          test.joint.covariance_cartesian)  # fmt: skip
    first = estimate_burn(pre, restart, last_pre, first_post, FIT, radial_free=None)
    second = estimate_burn(pre, joint, last_pre, first_post, FIT, radial_free=None)
    goal = max(0.1 * np.linalg.norm(DV), 5e-3)  # the goal, m/s
    error = second.dv_ric - np.array(DV)
    assert np.linalg.norm(error) < goal
    # honest: the in-track error (the one component estimated: the data keep an in-track
    # burn) within the two-sided 99.9 % interval of its reported sigma
    assert second.hypothesis == first.hypothesis == "in-track"
    assert abs(error[1]) < norm.isf(0.0005) * np.sqrt(second.dv_covariance[1, 1])
    # and the two-night post-burn estimate knows the burn better than the one-night one
    assert second.dv_covariance[1, 1] < first.dv_covariance[1, 1]


def test_a_failed_fit_and_a_bad_probability_are_refused(quiet):
    segment, night = quiet[1], quiet[2]
    start = _fit(segment)
    with pytest.raises(ValueError, match="night fit did not converge"):
        post_burn_test(*_item(segment, night[:2], start)[:5], P_FA, FIT)
    with pytest.raises(ValueError, match="false_alarm_probability"):
        post_burn_test(*_item(segment, night, start)[:5], 0.0, FIT)
