"""Maneuver detection and burn estimation on the simulator's burns (two-body, AMOS, TDRS 8).

Real scenarios: ``scenario_from_dict`` + ``simulate`` with one impulsive burn between the
second and the third night (2005-07-04T00:00Z, AMOS observes ~06-15 UTC), 2 arcsec noise.
The prior is the fit of nights 1-2; the third night is tested against it
(``assess_night``); the burn is estimated from the prior and a fit of nights 3-4 only
(``estimate_burn``). Two-body keeps the simulation and the fits fast; the force model is
the truth's, so the process noise only adds margin.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from geosync_estimator.core.batch import STATUS_OK, BatchSettings, FitResult, fit_batch
from geosync_estimator.core.fit_setup import FitSetup, InsufficientDataError
from geosync_estimator.core.iod import circular_geo_iod
from geosync_estimator.core.maneuver_detection import (
    EAST_WEST,
    ELEMENT_GROUPS,
    NORTH_SOUTH,
    DetectionConfig,
    ManeuverAssessment,
    NightProblem,
    assess_night,
    assess_nights,
    residual_statistic,
)
from geosync_estimator.core.maneuver_estimation import (
    CROSS_TRACK,
    IN_TRACK,
    BurnEstimate,
    estimate_burn,
)
from geosync_estimator.core.measurements import ARCSEC, MeasurementModel, Observations
from geosync_estimator.core.residuals import FLAG_OK
from geosync_estimator.core.window_fit import PriorEstimate, WindowFitConfig
from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import Simulation, simulate

START = Epoch.from_utc_iso("2005-07-02T00:00:00Z")
BURN_UTC = "2005-07-04T00:00:00Z"
DAY_S = 86_400.0
WINDOW = WindowFitConfig(forces="twobody", settings=BatchSettings(step=60.0))
CONFIG = DetectionConfig(window=WINDOW)
#: rad/s, mean motion of a geosynchronous orbit.
N_GEO = math.sqrt(GM_DEFAULT / A_GEO**3)
#: m/s, the issue's goal on |dv error|: 10 % of the burn or 5 mm/s, whichever is larger.
GOAL_ABS = 5e-3


def _simulate(dv: Sequence[float] | None, nights: int, seed: int,
              mean_anomaly_shift_deg: float = 0.0) -> Simulation:
    obj: dict = {"id": "TDRS-8", "forces": "twobody",
                 "mean_anomaly_deg": 12.5343 + mean_anomaly_shift_deg}  # the default + shift
    if dv is not None:
        obj["maneuvers"] = [{"utc": BURN_UTC, "dv_ric_mps": list(dv)}]
    return simulate(scenario_from_dict({
        "objects": [obj], "noise": {"seed": seed},
        "schedule": {"nights": nights, "cadence_s": 300.0, "truth_step_s": 300.0}}))  # fmt: skip


def _nights(sim: Simulation, days: Sequence[int]) -> Observations:
    """The observations of the UTC days ``days`` (day 0 = 2005-07-02; one night each)."""
    sites = {s.id: Site.from_degrees(s.latitude_deg, s.longitude_deg, s.height_m, s.id)
             for s in sim.scenario.sites}  # fmt: skip
    picked = [(Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec), o) for o in sim.observations]
    picked = [(e, o) for e, o in picked if int((e - START) // DAY_S) in days]
    return Observations.build([e for e, _ in picked], [o.azimuth for _, o in picked],
                              [o.elevation for _, o in picked],
                              [o.sigma_azimuth for _, o in picked],
                              [o.sigma_elevation for _, o in picked],
                              [sites[o.site_id] for _, o in picked])  # fmt: skip


def _fit(obs: Observations) -> FitResult:
    """Hybrid fit at the last observation, started from the circular GEO IOD."""
    epoch = obs.epochs[-1]
    force = ForceModel.from_spec(epoch, "twobody")
    start = circular_geo_iod(obs, epoch, force.mu).cartesian
    result = fit_batch(obs, "hybrid", force, epoch, start, WINDOW.settings)
    assert result.status == STATUS_OK, result.message
    return result


def _estimate(fit: FitResult) -> PriorEstimate:
    return PriorEstimate(fit.epoch, fit.cartesian, fit.covariance_cartesian)


def _pair(sim: Simulation) -> tuple[PriorEstimate, PriorEstimate, Epoch, Epoch]:
    """Pre-burn (nights 1-2) and post-burn (nights 3-4) estimates and the gap's ends."""
    before, after = _nights(sim, (0, 1)), _nights(sim, (2, 3))
    return _estimate(_fit(before)), _estimate(_fit(after)), before.epochs[-1], after.epochs[0]


def _burn_case(dv: Sequence[float]) -> tuple[Simulation, ManeuverAssessment, BurnEstimate]:
    sim = _simulate(dv, nights=4, seed=3)
    prior, post, last_pre, first_post = _pair(sim)
    assessment = assess_night(prior, _nights(sim, (2,)), CONFIG)
    return sim, assessment, estimate_burn(prior, post, last_pre, first_post, WINDOW)


@pytest.fixture(scope="module")
def in_track() -> tuple[Simulation, ManeuverAssessment, BurnEstimate]:
    return _burn_case((0.0, 0.05, 0.0))


@pytest.fixture(scope="module")
def cross_track() -> tuple[Simulation, ManeuverAssessment, BurnEstimate]:
    return _burn_case((0.0, 0.0, 0.05))


def _truth_epoch(sim: Simulation) -> Epoch:
    (burn,) = sim.truth["TDRS-8"].burns
    return Epoch.from_utc_iso(sim.scenario.objects[0].epoch) + burn.t_s


def _goal(dv: float) -> float:
    return max(0.1 * abs(dv), GOAL_ABS)


def test_in_track_burn_is_detected_at_the_first_night_after_it(in_track):
    _, a, _ = in_track
    assert a.detected
    # 5 cm/s in-track: ~3 dv t = 13 km along-track a day later, ~70 arcsec against 2 arcsec
    # noise: both tests fire, and the drift-rate group moves the most.
    assert a.residual_chi2 > a.residual_gate
    assert a.element_chi2[list(ELEMENT_GROUPS).index(EAST_WEST)] > a.element_gate
    assert a.element_group == EAST_WEST


def test_cross_track_burn_is_detected_as_north_south(cross_track):
    _, a, _ = cross_track
    assert a.detected
    assert a.element_group == NORTH_SOUTH
    assert a.element_chi2[list(ELEMENT_GROUPS).index(NORTH_SOUTH)] > a.element_gate


def test_gates_are_the_bonferroni_shares_of_the_budget(in_track):
    from scipy.stats import chi2

    _, a, _ = in_track
    share = CONFIG.false_alarm_probability / 4  # one residual test and three groups
    assert a.residual_gate == pytest.approx(chi2.isf(share, a.residual_dof), rel=1e-12)
    assert a.element_gate == pytest.approx(chi2.isf(share, 2), rel=1e-12)


def test_in_track_burn_is_estimated_within_the_goal(in_track):
    sim, _, burn = in_track
    truth = _truth_epoch(sim)
    assert burn.window[0] - truth <= 0.0 <= burn.window[1] - truth
    dv = burn.dv_ric
    assert abs(dv[1] - 0.05) <= _goal(0.05)
    assert abs(dv[2]) <= GOAL_ABS
    # Radial: a tangential burn's relative velocity turns radial as 2 dv sin(n dt) away
    # from the burn epoch (Clohessy-Wiltshire), so an epoch anywhere in the 99 % window
    # leaves at most 2 dv sin(n w) (w: the window's larger half-width), plus 3 sigma of
    # the estimate's own noise.
    w = max(truth - burn.window[0], burn.window[1] - truth)
    bound = 2 * 0.05 * math.sin(N_GEO * w) + 3 * math.sqrt(burn.dv_covariance[0, 0])
    assert abs(dv[0]) <= bound


def test_without_a_radial_component_the_epoch_of_a_tangential_burn_is_minutes(in_track):
    sim, _, free = in_track
    # The same pair under the stationkeeping hypothesis (no radial thrust): a wrong epoch
    # turns the jump radial at 2 dv n = 7.3 mm/s per 1,000 s, against sigma(dv_R) ~ 1 mm/s.
    prior, post, last_pre, first_post = _pair(sim)
    burn = estimate_burn(prior, post, last_pre, first_post, WINDOW, radial_free=False)
    truth = _truth_epoch(sim)
    assert burn.window[0] - truth <= 0.0 <= burn.window[1] - truth
    assert burn.window[1] - burn.window[0] < free.window[1] - free.window[0]
    # 99 % window of the epoch: dv_R within 2 dv sin(n w) + 3 sigma as above, now ~ mm/s.
    w = max(truth - burn.window[0], burn.window[1] - truth)
    bound = 2 * 0.05 * math.sin(N_GEO * w) + 3 * math.sqrt(burn.dv_covariance[0, 0])
    assert abs(burn.dv_ric[0]) <= bound
    assert abs(burn.dv_ric[0]) <= GOAL_ABS
    assert abs(burn.dv_ric[1] - 0.05) <= _goal(0.05)


def test_cross_track_burn_is_estimated_within_the_goal(cross_track):
    sim, _, burn = cross_track
    truth = _truth_epoch(sim)
    assert burn.window[0] - truth <= 0.0 <= burn.window[1] - truth
    error = burn.dv_ric - np.array([0.0, 0.0, 0.05])
    assert np.all(np.abs(error) <= _goal(0.05))
    # The error is consistent with the covariance: chi-square(3) at 99.9 % (16.27).
    assert error @ np.linalg.solve(burn.dv_covariance, error) <= 16.27


@pytest.mark.slow
def test_burn_free_nights_raise_no_false_alarm():
    # Rolling: each night against the fit of the two before it, three object-nights. With
    # the gates' budget of 1e-4 per object-night, a correct detector raises any alarm here
    # with probability <= 3e-4 (union bound); a miscalibrated one (e.g. a covariance too
    # small by a factor of a few) fires on most nights. bench/bench_maneuvers.py counts
    # false alarms over many more object-nights.
    sim = _simulate(None, nights=5, seed=11)
    alarms = []
    for day in range(2, 5):
        prior = _estimate(_fit(_nights(sim, (day - 2, day - 1))))
        a = assess_night(prior, _nights(sim, (day,)), CONFIG)
        assert np.all(np.isfinite(a.element_chi2)), a.message
        alarms.append(a.detected)
    assert not any(alarms)


def _with_foreign_tracklet(own: Observations, foreign: Observations) -> Observations:
    """``own`` and the first tracklet (4 observations at 300 s cadence) of ``foreign``."""
    one = foreign.subset(np.arange(4))
    return Observations.build(
        [*own.epochs, *one.epochs], np.r_[own.angle_1, one.angle_1],
        np.r_[own.angle_2, one.angle_2], np.r_[own.sigma_1, one.sigma_1],
        np.r_[own.sigma_2, one.sigma_2], [*own.site_list, *one.site_list])  # fmt: skip


def test_one_foreign_tracklet_in_a_good_night_is_no_burn(in_track):
    # A wrong tracklet handed over by the association (another object 0.1 deg along the
    # orbit: ~360 arcsec off against 2 arcsec noise, i.e. ~180 sigma per angle). The night's
    # own fit edits it (k-sigma editing: 4 of ~30 observations, below the edited-fraction
    # cap), and the residual test runs on the retained set only, so neither test fires. A
    # miss of the fix (residuals of all observations) gives chi2_r ~ 8 * 180^2 >> the gate.
    sim = _simulate(None, nights=3, seed=3)
    other = _simulate(None, nights=3, seed=4, mean_anomaly_shift_deg=0.1)
    prior = _estimate(_fit(_nights(sim, (0, 1))))
    own = _nights(sim, (2,))
    mixed = _with_foreign_tracklet(own, _nights(other, (2,)))
    a = assess_night(prior, mixed, CONFIG)
    assert a.post_fit is not None and a.post_fit.status == STATUS_OK, a.message
    assert a.post_fit.observations_rejected >= 4
    assert a.residual_dof == 2 * a.post_fit.observations_used < 2 * len(mixed)
    assert not a.detected, (a.residual_chi2, a.residual_gate, a.element_chi2)
    # The same foreign tracklet beside a real 5 cm/s in-track burn: still detected by both
    # tests (the burn displaces every observation, so the fit cannot edit it away).
    burnt, _, _ = in_track
    b = assess_night(_estimate(_fit(_nights(burnt, (0, 1)))),
                     _with_foreign_tracklet(_nights(burnt, (2,)), _nights(other, (2,))),
                     CONFIG)  # fmt: skip
    assert b.detected
    assert b.residual_chi2 > b.residual_gate
    assert b.element_group == EAST_WEST


EPS = float(np.finfo(np.float64).eps)
SIGMA = 2.0 * ARCSEC  # rad, the scenario's observation sigma


def _angle_round_off(span_s: float, step: float) -> float:
    """rad, lock-step vs one-object difference of a computed angle over a night fit's grid.

    test_catalogue_fit.py's derivation with this grid: <= 8 eps |r| per RK5 step (stage
    sums in another order), grown along-track by 3 n t < 10 over half a day, plus the 1e-6 m
    perturbation recovery, over the least GEO range 3.5e7 m; the light-time iterations stop
    below 1e-9 s (3.6e3 m/s x 1e-9 s).
    """
    position = 10.0 * (span_s / step + 4) * 8.0 * EPS * 4.3e7 + 1e-6
    return (position + 3.6e3 * 1e-9) / 3.5e7


def test_batched_assessment_equals_one_night_at_a_time(in_track):
    # A mixed batch at one t_c (a fixed boundary after the night): a burn, a burn-free night,
    # a burn-free night with a foreign tracklet (edited), a night too short to fit, a prior
    # without covariance; lock_step_min=1 evaluates every iteration together.
    burnt, _, _ = in_track
    clean = _simulate(None, nights=3, seed=5)
    other = _simulate(None, nights=3, seed=4, mean_anomaly_shift_deg=0.1)
    p_burnt, p_clean = (_estimate(_fit(_nights(s, (0, 1)))) for s in (burnt, clean))
    n_burnt, n_clean = _nights(burnt, (2,)), _nights(clean, (2,))
    epoch = max([*n_burnt.epochs, *n_clean.epochs], key=lambda e: e - START) + 600.0
    problems = [NightProblem(p_burnt, n_burnt, epoch), NightProblem(p_clean, n_clean, epoch),
                NightProblem(p_clean, _with_foreign_tracklet(n_clean, _nights(other, (2,))),
                             epoch),
                NightProblem(p_clean, n_clean.subset([0, 1]), epoch),
                NightProblem(PriorEstimate(p_clean.epoch, p_clean.cartesian), n_clean, epoch)]
    batch = assess_nights(problems, CONFIG, lock_step_min=1)
    assert isinstance(batch[3], InsufficientDataError)
    assert isinstance(batch[4], ValueError)
    assert [a.detected for a in batch[:3]] == [True, False, False]
    force = ForceModel.from_spec(epoch, "twobody")
    for p, many in zip(problems[:3], batch[:3], strict=True):
        one = assess_night(p.prior, p.observations, CONFIG, epoch)
        # the same bridge (same code, same force model values): bit for bit
        np.testing.assert_array_equal(many.prior_state, one.prior_state)
        np.testing.assert_array_equal(many.prior_covariance, one.prior_covariance)
        a, b = one.post_fit, many.post_fit
        assert (a.status, a.iterations) == (b.status, b.iterations) == (STATUS_OK, a.iterations)
        np.testing.assert_array_equal(a.flags, b.flags)
        n = len(p.observations)
        delta = _angle_round_off(epoch - p.observations.epochs[0], WINDOW.settings.step) / SIGMA
        # the night fits: a least-squares solution moves by <= sqrt(2N) x the largest
        # normalised residual change (projection), doubled for the iterations carrying it
        moved = 2 * math.sqrt(2 * n) * delta
        dy = a.state - b.state
        dy[0] = math.remainder(dy[0], 2 * math.pi)
        assert math.sqrt(dy @ np.linalg.solve(a.covariance, dy)) <= moved
        # the residual statistic of a fresh one-object evaluation (what the statistic was
        # before the batching): bit for bit the one-night path's (the same computation)
        setup = FitSetup.of(p.observations, "hybrid", force, epoch, one.prior_state,
                            WINDOW.settings)  # fmt: skip
        ev = setup.evaluate(MeasurementModel(p.observations, force.eop_policy), setup.params0)
        used = a.flags == FLAG_OK
        assert residual_statistic(ev, one.prior_covariance, used) == one.residual_chi2
        assert many.residual_dof == one.residual_dof == 2 * int(used.sum())
        # batched: r changes by <= delta per component (|dr| <= sqrt(2N) delta), so r^T S^-1
        # r by <= 2 sqrt(chi2) |dr| + |dr|^2 (S >= I); D's rows relatively by the
        # sensitivities' position bound over r plus 64 eps, so S by <= 2 that x ||D P D^T||,
        # and the form by <= chi2 x ||dS|| (||S^-1|| <= 1)
        d = ev.design[used, :, :6].reshape(-1, 6)
        lam = np.linalg.norm(d @ one.prior_covariance @ d.T, 2)
        dr = math.sqrt(2 * n) * delta
        chi = one.residual_chi2
        bound = 2 * math.sqrt(chi) * dr + dr**2 + chi * 2 * (delta * SIGMA + 64 * EPS) * lam
        assert abs(many.residual_chi2 - chi) <= bound
        # element statistics: quadratic forms of dy (moved <= `moved` formal sigmas of the
        # post fit, P_post <= P_c + P_post) -> <= 2 sqrt(chi2_e) moved + moved^2, plus the
        # post covariance's relative change (<= 2 kappa (dp / r + 64 eps), as the fits')
        rel = 2 * a.condition_number * (delta * SIGMA + 64 * EPS)
        e_bound = (2 * np.sqrt(one.element_chi2) * moved + moved**2
                   + one.element_chi2 * rel)  # fmt: skip
        np.testing.assert_array_less(np.abs(many.element_chi2 - one.element_chi2),
                                     e_bound + 1e-300)


def test_bad_input_is_refused():
    sim = _simulate(None, nights=2, seed=1)
    first, second = _nights(sim, (0,)), _nights(sim, (1,))
    fit = _fit(first)
    with pytest.raises(ValueError, match="covariance"):
        assess_night(PriorEstimate(fit.epoch, fit.cartesian), second, CONFIG)
    with pytest.raises(ValueError, match="precede"):
        assess_night(_estimate(fit), first, CONFIG)
    with pytest.raises(ValueError, match="gap"):
        estimate_burn(_estimate(fit), _estimate(fit), second.epochs[0], first.epochs[-1])
    with pytest.raises(ValueError, match="false_alarm"):
        DetectionConfig(false_alarm_probability=0.0)


@pytest.mark.parametrize(("dv", "axis", "name"), [((0.0, 0.05, 0.0), 1, IN_TRACK),
                                                  ((0.0, 0.0, 0.05), 2, CROSS_TRACK)])
def test_the_data_keep_a_one_axis_stationkeeping_burn(dv, axis, name):
    """``radial_free=None``: a 5 cm/s burn along one axis is estimated along it (its other
    components conditioned to 0, their covariance with them), and within the goal."""
    sim = _simulate(dv, nights=4, seed=3)
    prior, post, last_pre, first_post = _pair(sim)
    est = estimate_burn(prior, post, last_pre, first_post, WINDOW, radial_free=None)
    assert est.hypothesis == name
    other = [k for k in range(3) if k != axis]
    assert (est.dv_ric[other] == 0.0).all()  # known: set, not estimated
    cov = est.dv_covariance
    assert (cov[other, :] == 0.0).all() and (cov[:, other] == 0.0).all()
    assert cov[axis, axis] > 0.0
    assert abs(est.dv_ric[axis] - dv[axis]) < _goal(dv[axis])
