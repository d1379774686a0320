"""The maneuver tests of a high area-to-mass object carry the C_r its prior solved.

A piece of GEO debris with C_r A/m ~ 2 m^2/kg feels ~9e-6 m/s^2 of solar radiation
pressure, 38 times what the configured spacecraft (TDRS 8, C_r A/m 0.052 m^2/kg) does.
Bridged with the configured C_r, its prior misses the next night by tens of km and every
night "detects" a burn (session 6's pipeline run: 11 of its 22 false alarms). The prior's
fit solves C_r (``BatchSettings.solve_cr``; the force model's area and mass fixed, so C_r
carries the ratio), ``PriorEstimate.of_fit`` keeps it with its sigma, and everything that
carries the prior across the gap uses it (``fit_setup.with_cr``). Objects of different C_r
share one batch: each fit carries its own (``catalogue_fit.FitProblem.cr``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_maneuver import BURN_UTC, _nights

from geosync_estimator.core.batch import CR_STEP, STATUS_OK, BatchSettings, FitResult, fit_batch
from geosync_estimator.core.burn_location import locate_burns
from geosync_estimator.core.catalogue_fit import LOCK_STEP_MIN
from geosync_estimator.core.iod import circular_geo_iod
from geosync_estimator.core.maneuver_detection import (
    DetectionConfig,
    NightProblem,
    assess_nights,
    by_common_epoch,
)
from geosync_estimator.core.measurements import Observations
from geosync_estimator.core.tracking import TrackedObservation
from geosync_estimator.core.window_batch import WindowJob, _by_epoch, fit_windows
from geosync_estimator.core.window_fit import PriorEstimate, WindowFitConfig, bridge_prior
from geosync_propagator.core.forces import DEFAULT_AREA, DEFAULT_CR, DEFAULT_MASS, ForceModel
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import Simulation, simulate

FORCES = "twobody,srp"
#: The debris: 30 m^2 on 20 kg, C_r 1.3: C_r A/m = 1.95 m^2/kg.
MASS, AREA, CR = 20.0, 30.0, 1.3
#: The C_r that gives the debris' SRP with the configured area and mass (the solved one).
CR_EQUIVALENT = CR * AREA / MASS / (DEFAULT_AREA / DEFAULT_MASS)
SETTINGS = BatchSettings(step=60.0, solve_cr=True, cr_sigma=50.0)
WINDOW = WindowFitConfig(forces=FORCES, settings=SETTINGS)
CONFIG = DetectionConfig(window=WINDOW)


def _debris(nights: int, seed: int, dv: tuple[float, float, float] | None = None
            ) -> Simulation:  # fmt: skip
    """The debris observed on ``nights`` nights; ``dv`` (RIC, m/s): a burn at BURN_UTC."""
    obj: dict = {"id": "TDRS-8", "forces": FORCES, "mass_kg": MASS, "area_m2": AREA, "cr": CR}
    if dv is not None:
        obj["maneuvers"] = [{"utc": BURN_UTC, "dv_ric_mps": list(dv)}]
    return simulate(scenario_from_dict({
        "objects": [obj], "noise": {"seed": seed},
        "schedule": {"nights": nights, "cadence_s": 300.0, "truth_step_s": 300.0}}))  # fmt: skip


def _force(epoch, cr: float = DEFAULT_CR) -> ForceModel:
    """The configured spacecraft's force model (TDRS 8's area and mass) with C_r ``cr``."""
    return ForceModel.from_spec(epoch, FORCES, mass=DEFAULT_MASS, area=DEFAULT_AREA, cr=cr)


def _solved_fit(obs: Observations) -> FitResult:
    """Hybrid fit solving C_r (a priori the configured one, sigma 50: no information)."""
    epoch = obs.epochs[-1]
    force = _force(epoch)
    start = circular_geo_iod(obs, epoch, force.mu).cartesian
    result = fit_batch(obs, "hybrid", force, epoch, start, SETTINGS)
    assert result.status == STATUS_OK, result.message
    return result


@pytest.fixture(scope="module")
def debris() -> tuple[Simulation, PriorEstimate]:
    sim = _debris(nights=4, seed=21)
    return sim, PriorEstimate.of_fit(_solved_fit(_nights(sim, (0, 1))))


def test_the_estimate_of_a_fit_keeps_the_solved_cr(debris):
    _, prior = debris
    # Two nights fix C_r A/m of a 2 m^2/kg object to well under 1 %: the solved value must
    # be the equivalent C_r within 5 of its own sigmas (a Gaussian estimate, 5.7e-7 odds).
    assert prior.cr is not None and prior.cr_sigma > 0.0
    assert abs(prior.cr - CR_EQUIVALENT) < 5.0 * prior.cr_sigma, (prior.cr, prior.cr_sigma)
    assert WINDOW.for_prior(prior).cr == prior.cr
    assert WINDOW.for_prior(replace(prior, cr=None, cr_sigma=0.0)) is WINDOW


def test_a_fit_that_did_not_solve_cr_keeps_the_cr_it_was_fitted_with(debris):
    sim, prior = debris
    obs = _nights(sim, (2,))
    epoch = obs.epochs[-1]
    force = _force(epoch, prior.cr)
    fit = fit_batch(obs, "hybrid", force, epoch, bridge_prior(prior, "hybrid", force,
                                                               WINDOW)[0],
                    BatchSettings(step=60.0))  # fmt: skip
    assert PriorEstimate.of_fit(fit).cr is None  # the configured one
    kept = PriorEstimate.of_fit(fit, prior, covariance=False)
    assert (kept.cr, kept.cr_sigma, kept.covariance) == (prior.cr, prior.cr_sigma, None)


def test_burn_free_debris_nights_are_clear_with_the_solved_cr(debris):
    sim, prior = debris
    nights = [_nights(sim, (day,)) for day in (2, 3)]
    # Night 3 against the two-night prior, night 4 against the same prior (a two-day gap).
    # With the gates' budget of 1e-4 per object-night, a correct test raises an alarm here
    # with probability <= 2e-4 (union bound) in each of the two cases that model the
    # object's C_r: its solved one, or an unknown one (a prior without C_r while the fits
    # solve it: the consider covariance of the fits' a priori sigma, 50). Bridged with the
    # configured C_r as if it were known, the same nights miss the prediction by tens of
    # km and both are detected.
    unknown = replace(prior, cr=None, cr_sigma=0.0)
    for case in (prior, unknown):
        clear = assess_nights([NightProblem(case, n) for n in nights], CONFIG)
        assert not any(a.detected for a in clear), [a.residual_chi2 for a in clear]
    known = DetectionConfig(window=replace(WINDOW, settings=replace(SETTINGS, cr_sigma=None)))
    wrong = assess_nights([NightProblem(unknown, n) for n in nights], known)
    assert all(a.detected for a in wrong), [a.residual_chi2 for a in wrong]


def test_a_burn_is_still_detected_against_a_prior_of_unknown_cr():
    # The consider covariance of an unknown C_r removes one direction (the SRP signature)
    # from the residual test, not its power against a burn: a 10 cm/s in-track burn of the
    # debris (twice the goal's 5 cm/s) between nights 2 and 3 is detected at night 3
    # against the two-night prior without C_r, as against the one with it.
    sim = _debris(nights=3, seed=22, dv=(0.0, 0.1, 0.0))
    fitted = PriorEstimate.of_fit(_solved_fit(_nights(sim, (0, 1))))
    night = _nights(sim, (2,))
    for case in (fitted, replace(fitted, cr=None, cr_sigma=0.0)):
        (a,) = assess_nights([NightProblem(case, night)], CONFIG)
        assert a.detected, (case.cr, a.residual_chi2, a.residual_gate, a.element_chi2)


@pytest.mark.parametrize("lock_step_min", [1, LOCK_STEP_MIN])
def test_nights_of_different_cr_in_one_call_equal_each_alone(debris, lock_step_min):
    sim, prior = debris
    night = _nights(sim, (2,))
    configured = replace(prior, cr=None, cr_sigma=0.0)
    problems = [NightProblem(prior, night), NightProblem(configured, night)]
    # one batch for both C_r (each problem's own in the lock-step fit, FitProblem.cr)
    batches: list[int] = []
    by_common_epoch(problems, lambda group: batches.append(len(group)) or [None] * len(group))
    assert batches == [2]
    together = assess_nights(problems, CONFIG, lock_step_min=lock_step_min)
    for problem, a in zip((prior, configured), together, strict=True):
        # alone with a force model of its own C_r (WindowFitConfig.for_prior), not the
        # shared one: the batch's SrpScaledForce differs from it by a few eps of the SRP
        # term (9e-6 m/s^2 here: < 1e-9 m after a day), the lock-step fit from the one-by-one
        # fit by round-off (assess_nights' bound: ~1e-9 relative); 1e-6 leaves a wide margin.
        own = DetectionConfig(window=WINDOW.for_prior(problem))
        (alone,) = assess_nights([NightProblem(problem, night)], own)
        np.testing.assert_allclose(a.residual_chi2, alone.residual_chi2, rtol=1e-6)
        np.testing.assert_allclose(a.prior_state, alone.prior_state, rtol=0, atol=1e-6)
    # and the C_r was each one's own: the configured one misses the night by tens of km
    assert np.linalg.norm(together[0].prior_state[:3] - together[1].prior_state[:3]) > 1e4


def test_burn_locations_of_different_cr_in_one_call_equal_each_alone(debris):
    sim, prior = debris
    night = _nights(sim, (2,))
    problems = [NightProblem(prior, night), NightProblem(replace(prior, cr=None, cr_sigma=0.0),
                                                         night)]  # fmt: skip
    together = locate_burns(problems, CONFIG, lock_step_min=1)
    for problem, a in zip(problems, together, strict=True):
        own = DetectionConfig(window=WINDOW.for_prior(problem.prior))
        (alone,) = locate_burns([problem], own, lock_step_min=1)
        # as above: round-off of the lock-step fits and of SrpScaledForce
        assert (a.best, a.earliest, a.latest) == (alone.best, alone.earliest, alone.latest)
        np.testing.assert_allclose(a.statistic, alone.statistic, rtol=1e-6)


def _tracked(obs: Observations) -> tuple[tuple[TrackedObservation, ...], tuple]:
    """The window's TrackedObservation and site of each of ``obs``."""
    return tuple(TrackedObservation("TDRS-8", site.name, epoch, a1, a2, s1, s2)
                 for epoch, a1, a2, s1, s2, site in zip(
                     obs.epochs, obs.angle_1, obs.angle_2, obs.sigma_1, obs.sigma_2,
                     obs.site_list, strict=True)), tuple(obs.site_list)  # fmt: skip


def test_windows_of_different_fixed_cr_are_one_batch_each_with_its_own(debris):
    sim, prior = debris
    fixed = replace(WINDOW, settings=BatchSettings(step=60.0))
    window = _tracked(_nights(sim, (2, 3)))
    # the solved C_r and 3 % more: C_r A/m 1.95 and 2.01 m^2/kg, 2.6e-7 m/s^2 apart
    jobs = [WindowJob(*window, p) for p in (prior, replace(prior, cr=1.03 * prior.cr))]
    assert list(_by_epoch(jobs).values()) == [[0, 1]]
    together = fit_windows(jobs, "hybrid", fixed)
    for job, a in zip(jobs, together, strict=True):
        (alone,) = fit_windows([job], "hybrid", fixed.for_prior(job.prior))
        assert a.converged and alone.converged, (a.message, alone.message)
        assert a.force.cr == alone.force.cr == job.prior.cr
        # each fit stops within step_tol formal sigmas of its minimum, and the two minima
        # differ by round-off only (the lock-step fit, SrpScaledForce): 2 step_tol sigma
        sigma = np.sqrt(np.diag(alone.result.covariance_cartesian))
        bound = 2.0 * fixed.settings.step_tol * sigma
        assert np.all(np.abs(a.result.cartesian - alone.result.cartesian) <= bound)
    # each C_r was honoured: the two fits of the same night are more than one formal sigma
    # apart somewhere, 500 times the bound above (a shared C_r would put them within it)
    gap = np.abs(together[0].result.cartesian - together[1].result.cartesian)
    assert np.any(gap > sigma), gap / sigma


def test_the_bridge_adds_the_cr_consider_covariance(debris):
    sim, prior = debris
    epoch = _nights(sim, (2,)).epochs[-1]
    config = replace(WINDOW.for_prior(prior), apriori_scale=1.0, acceleration_psd=0.0)
    force = _force(epoch, prior.cr)
    x, p_with = bridge_prior(prior, "cartesian", force, config)
    _, p_without = bridge_prior(replace(prior, cr_sigma=0.0), "cartesian", force, config)
    # Independent sensitivity: a central difference of the bridged state over C_r +- h, each
    # side propagated with its own force model. SRP is linear in C_r and its displacement
    # (~0.6 km per unit C_r after a day) is 1e-5 of the orbit radius, so the second-order
    # term of the forward difference in the bridge is ~1e-5 h relative; the fixed RK5 grid
    # is the same on every side, so round-off (~1e-16 of 4e7 m on a ~1 m difference) is
    # ~1e-8 relative. rtol 1e-4 bounds both.
    h = 10.0 * CR_STEP
    sides = [bridge_prior(replace(prior, cr=prior.cr + s, cr_sigma=0.0), "cartesian",
                          _force(epoch, prior.cr + s), config)[0]
             for s in (h, -h)]  # fmt: skip
    s = (sides[0] - sides[1]) / (2.0 * h)
    expected = prior.cr_sigma**2 * np.outer(s, s)
    scale = np.sqrt(np.outer(np.diag(expected), np.diag(expected)))
    np.testing.assert_allclose((p_with - p_without) / scale, expected / scale, rtol=0,
                               atol=1e-4)  # fmt: skip
    assert np.allclose(bridge_prior(prior, "cartesian", force, config)[0], x, rtol=0, atol=0)


def test_a_bad_cr_is_refused(debris):
    _, prior = debris
    for cr, sigma in ((0.0, 0.0), (-1.0, 0.0), (float("nan"), 0.0), (1.0, -1.0),
                      (1.0, float("inf")), (None, 1.0)):  # fmt: skip
        with pytest.raises(ValueError, match="cr"):
            replace(prior, cr=cr, cr_sigma=sigma)
