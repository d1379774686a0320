"""fit_window: the start it picks, the gap it reports, faults as statuses, across a lost night.

Real scenarios from the simulator (two-body for speed): TDRS 8 seen from AMOS on five nights
with the third lost to clouds, fitted window by window through ``TrackingStore``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest
from scipy.stats import chi2

from geosync_estimator.core.batch import (
    STATUS_BAD_COVARIANCE,
    STATUS_DIVERGED,
    STATUS_INSUFFICIENT_DATA,
    STATUS_INTERNAL_ERROR,
    STATUS_OK,
    BatchSettings,
    covariance_defect,
    fit_space,
    judge_covariance,
)
from geosync_estimator.core.iod import IodError, circular_geo_iod
from geosync_estimator.core.measurements import Observations
from geosync_estimator.core.stm import map_covariance, unscented_covariance
from geosync_estimator.core.tracking import TrackedObservation, TrackingConfig, TrackingStore
from geosync_estimator.core.window_batch import fit_window
from geosync_estimator.core.window_fit import (
    START_IOD,
    START_PREVIOUS,
    PriorEstimate,
    WindowFitConfig,
    WindowFitOutcome,
    bridge_prior,
    gap_process_noise,
)
from geosync_propagator.core.constants import GM_DEFAULT
from geosync_propagator.core.elements import ElementError
from geosync_propagator.core.forces import (
    DEFAULT_AREA,
    DEFAULT_CR,
    DEFAULT_FORCES,
    DEFAULT_MASS,
    ForceModel,
)
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.evaluation import state_error, truth_states
from geosync_sim_sensor.core.scenario import Gap, NoiseSpec, ObjectSpec, Scenario, ScheduleSpec
from geosync_sim_sensor.core.simulator import Simulation, simulate

TWO_BODY = ObjectSpec(forces="twobody")
CONFIG = WindowFitConfig(forces="twobody", settings=BatchSettings(step=60.0))
# The third day (UTC) of a scenario starting 2005-07-02: AMOS's third night is lost.
CLOUDS = Gap("2005-07-04T00:00:00Z", "2005-07-05T00:00:00Z")
# A consistent estimate's squared Mahalanobis position distance is chi-square with 3 dof;
# P(d2 > 16.27) = 0.001.
D2_POSITION_999 = float(chi2.ppf(0.999, 3))
# Epoch differences are exact to well below a nanosecond (two-part Julian dates); the
# stamps' own resolution is 1 ns.
STAMP_S = 1e-9


def _scenario(obj: ObjectSpec = TWO_BODY, nights: int = 5,
              gaps: tuple[Gap, ...] = (CLOUDS,)) -> Simulation:
    return simulate(Scenario(objects=(obj,), noise=NoiseSpec(seed=5), schedule=ScheduleSpec(
        nights=nights, cadence_s=300.0, truth_step_s=300.0, gaps=gaps)))


def _tracked(sim: Simulation) -> list[TrackedObservation]:
    return [TrackedObservation(o.object_id, o.site_id,
                               Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec), o.azimuth,
                               o.elevation, o.sigma_azimuth, o.sigma_elevation)
            for o in sim.observations]  # fmt: skip


def _sites(sim: Simulation) -> dict[str, Site]:
    return {s.site_id: Site(s.latitude, s.longitude, s.height, s.site_id) for s in sim.sites}


def _fit(observations, sites, prior=None, config=CONFIG, space="hybrid") -> WindowFitOutcome:
    return fit_window(observations, [sites[o.site_id] for o in observations], space, prior,
                      config)  # fmt: skip


def _prior(outcome: WindowFitOutcome) -> PriorEstimate:
    r = outcome.result
    return PriorEstimate(outcome.epoch, r.cartesian, r.covariance_cartesian, r.method)


@dataclass
class Run:
    sim: Simulation
    sites: dict[str, Site]
    windows: list  # tracking.Window
    outcomes: list[WindowFitOutcome]


def _run(sim: Simulation) -> Run:
    """Windows and fits as the node makes them."""
    sites = _sites(sim)
    store = TrackingStore(TrackingConfig())
    for site_id, site in sites.items():
        store.set_site(site_id, site)
    windows = []
    for obs in _tracked(sim):
        verdict = store.add(obs, now=obs.epoch)  # observed live: the clock is the stamp
        assert verdict.accepted, verdict.reason
        windows += store.pop_ready()
    store.close_nights()
    windows += store.pop_ready()
    outcomes, prior = [], None
    for window in windows:
        outcome = _fit(window.observations, sites, prior)
        outcomes.append(outcome)
        if outcome.converged:
            prior = _prior(outcome)
    return Run(sim, sites, windows, outcomes)


@pytest.fixture(scope="module")
def cloudy() -> Run:
    """Five nights, the third lost."""
    return _run(_scenario())


def _night_epochs(run: Run) -> list[list[Epoch]]:
    """Epochs of each night (observations more than 3 h apart separate nights)."""
    nights: list[list[Epoch]] = []
    for obs in _tracked(run.sim):
        if not nights or obs.epoch - nights[-1][-1] > 3 * 3600.0:
            nights.append([])
        nights[-1].append(obs.epoch)
    return nights


def test_lost_night_windows_all_converge_within_their_covariance(cloudy):
    _check_windows_across_a_gap(cloudy, 86_400.0)


@pytest.mark.slow
def test_lost_week_windows_all_converge_within_their_covariance():
    """Eleven nights, nights 3-9 lost (a week of maintenance): a 7.6-day gap."""
    run = _run(_scenario(nights=11, gaps=(Gap("2005-07-04T00:00:00Z",
                                              "2005-07-11T00:00:00Z"),)))  # fmt: skip
    _check_windows_across_a_gap(run, 7 * 86_400.0)


def _check_windows_across_a_gap(run: Run, lost_s: float) -> None:
    """Windows (1, 2), (2, after), (after, after + 1) converge; the middle one bridges more
    than ``lost_s``."""
    nights = _night_epochs(run)
    assert len(nights) == 4  # nights 1, 2 and the two after the gap
    # windows (1, 2), (2, 3rd), (3rd, 4th): each ends with its second night's last observation
    assert [w.night_sizes for w in run.windows] == [
        (len(nights[0]), len(nights[1])), (len(nights[1]), len(nights[2])),
        (len(nights[2]), len(nights[3]))]  # fmt: skip
    for outcome, night in zip(run.outcomes, nights[1:], strict=True):
        assert outcome.status == STATUS_OK and outcome.converged, outcome.message
        assert abs(outcome.epoch - night[-1]) < STAMP_S
        truth = truth_states(TWO_BODY, [outcome.epoch])[0]
        error = state_error(outcome.result.cartesian, truth, outcome.result.covariance_cartesian)
        assert error.mahalanobis2_position < D2_POSITION_999, error
    first, second, third = run.outcomes
    assert (first.initial_guess, first.apriori_weighted) == (START_IOD, False)
    assert math.isnan(first.gap)
    for outcome in (second, third):
        assert (outcome.initial_guess, outcome.apriori_weighted) == (START_PREVIOUS, True)
    # The gap: previous estimate's epoch (a night's last observation) to the first
    # observation after it (the next night's first), the second across the lost nights.
    assert abs(second.gap - (nights[2][0] - nights[1][-1])) < STAMP_S
    assert abs(third.gap - (nights[3][0] - nights[2][-1])) < STAMP_S
    assert second.gap > lost_s and 86_400.0 > third.gap > 0.0


def test_prior_without_covariance_starts_but_does_not_weight(cloudy):
    first = cloudy.outcomes[0]
    prior = replace(_prior(first), covariance=None)
    outcome = _fit(cloudy.windows[1].observations, cloudy.sites, prior)
    assert outcome.converged, outcome.message
    assert (outcome.initial_guess, outcome.apriori_weighted) == (START_PREVIOUS, False)
    assert abs(outcome.gap - cloudy.outcomes[1].gap) < STAMP_S


def test_prior_of_the_same_window_is_a_start_not_an_a_priori(cloudy):
    """The node's method 'both': the Cartesian fit of a window after its hybrid fit."""
    first = cloudy.outcomes[0]
    outcome = _fit(cloudy.windows[0].observations, cloudy.sites, _prior(first),
                   space="cartesian")  # fmt: skip
    assert outcome.converged, outcome.message
    assert (outcome.initial_guess, outcome.apriori_weighted) == (START_PREVIOUS, False)
    assert "not weighted" in outcome.message
    # Its data only: the covariance of the hybrid fit of the same data. With exact partials
    # (two-body force and STM) the Cartesian covariance does not depend on the space; the
    # two minima differ by < step_tol = 1e-3 sigma (~0.05 m, moving the design matrix by
    # ~1e-12 relative) and the 60 s STM interpolation errs by ~1e-12: rtol 1e-3 is far from
    # both, and the a priori counted again (scale 2) would shrink it by a third.
    assert np.allclose(outcome.result.covariance_cartesian, first.result.covariance_cartesian,
                       rtol=1e-3, atol=1e-6 * np.abs(first.result.covariance_cartesian).max())


def test_prior_older_than_max_prior_age_gives_the_iod(cloudy):
    second = cloudy.outcomes[1]
    config = replace(CONFIG, max_prior_age=second.gap - 1.0)  # 1 s too short for this gap
    outcome = _fit(cloudy.windows[1].observations, cloudy.sites, _prior(cloudy.outcomes[0]),
                   config)  # fmt: skip
    assert outcome.converged, outcome.message
    assert (outcome.initial_guess, outcome.apriori_weighted) == (START_IOD, False)
    assert "max_prior_age" in outcome.message
    assert abs(outcome.gap - second.gap) < STAMP_S


@pytest.mark.parametrize("kind", ["unbound", "wrong longitude"])
def test_failed_fit_from_the_prior_falls_back_to_the_iod(cloudy, kind):
    prior = _prior(cloudy.outcomes[0])
    x = prior.cartesian
    if kind == "unbound":  # three times the circular speed: hyperbolic, no hybrid elements
        state = np.concatenate([x[:3], 3.0 * x[3:]])
        expected = "fit from previous estimate failed"
    else:  # a quarter turn away in longitude: the correction leaves the state space
        quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        state = np.concatenate([quarter @ x[:3], quarter @ x[3:]])
        expected = "fit from previous estimate DIVERGED"
    outcome = _fit(cloudy.windows[1].observations, cloudy.sites,
                   PriorEstimate(prior.epoch, state, None, prior.method))  # fmt: skip
    assert outcome.converged, outcome.message
    assert (outcome.initial_guess, outcome.apriori_weighted) == (START_IOD, False)
    assert expected in outcome.message


def test_exception_inside_is_an_internal_error(cloudy):
    window = cloudy.windows[0]
    outcome = _fit(window.observations, cloudy.sites, None,
                   replace(CONFIG, forces="twobody,warp"))  # fmt: skip
    assert outcome.status == STATUS_INTERNAL_ERROR and not outcome.converged
    assert outcome.message.startswith("internal error: ForceSpecError: ")
    assert outcome.result is None and outcome.force is None


def test_empty_and_tiny_windows_are_insufficient_data(cloudy):
    assert fit_window([], [], "hybrid", None, CONFIG).status == STATUS_INSUFFICIENT_DATA
    few = cloudy.windows[0].observations[:3]
    outcome = _fit(few, cloudy.sites, _prior(cloudy.outcomes[0]))
    assert outcome.status == STATUS_INSUFFICIENT_DATA, outcome.message


def test_iod_failure_is_a_status_not_an_exception():
    """An object at twice the geosynchronous radius is outside the IOD's basin: an iterate
    becomes hyperbolic (UnboundOrbitError), which reaches nobody as an exception."""
    far = replace(TWO_BODY, a_m=80e6, e=0.0, i_deg=5.0)
    sim = _scenario(far, nights=2, gaps=())
    observations, sites = _tracked(sim), _sites(sim)
    built = Observations.build([o.epoch for o in observations],
                               [o.azimuth for o in observations],
                               [o.elevation for o in observations],
                               [o.sigma_azimuth for o in observations],
                               [o.sigma_elevation for o in observations],
                               [sites[o.site_id] for o in observations])  # fmt: skip
    with pytest.raises(IodError) as caught:
        circular_geo_iod(built, observations[-1].epoch, GM_DEFAULT)
    assert isinstance(caught.value.__cause__, ElementError)
    outcome = _fit(observations, sites)
    assert outcome.status == STATUS_DIVERGED and outcome.initial_guess == START_IOD
    assert "UnboundOrbitError" in outcome.message and outcome.result is None


def _indefinite(covariance: np.ndarray) -> np.ndarray:
    """``covariance`` with its smallest eigenvalue made negative (still symmetric)."""
    values, vectors = np.linalg.eigh(covariance)
    values[0] = -values[0]
    return (vectors * values) @ vectors.T


def test_covariance_defects(cloudy):
    good = cloudy.outcomes[0].result
    for covariance in (good.covariance_cartesian, good.covariance_hybrid):
        assert covariance_defect(covariance) == ""  # the hybrid one is not symmetrised
    p = good.covariance_cartesian
    d = np.sqrt(np.diag(p))
    nan = p.copy()
    nan[2, 2] = math.nan
    assert "not finite" in covariance_defect(nan)
    zero = p.copy()
    zero[4, :] = zero[:, 4] = 0.0
    assert "non-positive variances" in covariance_defect(zero)
    # 1e-6 of the correlation scale: ~1e8 times the round-off bound 8 n eps kappa
    skew = p.copy()
    skew[0, 1] += 1e-6 * d[0] * d[1]
    assert "not symmetric" in covariance_defect(skew)
    assert "not positive definite" in covariance_defect(_indefinite(p))


@pytest.mark.parametrize("space", ["Cartesian", "hybrid"])
def test_converged_fit_with_a_defective_covariance_is_bad_covariance(cloudy, space):
    good = cloudy.outcomes[0].result
    field = "covariance_cartesian" if space == "Cartesian" else "covariance_hybrid"
    bad = replace(good, **{field: _indefinite(getattr(good, field))})
    judged = judge_covariance(bad)
    assert judged.status == STATUS_BAD_COVARIANCE and not judged.converged
    assert f"the {space} covariance is not positive definite" in judged.message
    assert judge_covariance(good) is good  # a sound covariance leaves the result as it is


def test_gap_process_noise_is_the_integrated_white_acceleration():
    """Q(dt) = int_0^dt F(s) G q G^T F(s)^T ds for the double integrator (F = [[I, sI],
    [0, I]], G = [0, I]): closed form against Gauss-Legendre quadrature, exact for the
    cubic integrand with 3 nodes (round-off ~ eps |Q|)."""
    dt, q = 2.5 * 86_400.0, 1e-13
    nodes, weights = np.polynomial.legendre.leggauss(3)
    quad = np.zeros((6, 6))
    for s, w in zip(0.5 * dt * (nodes + 1.0), 0.5 * dt * weights, strict=True):
        column = np.vstack([s * np.eye(3), np.eye(3)])  # F(s) G
        quad += w * q * column @ column.T
    expected = gap_process_noise(dt, q)
    # no cancellation (every term of an entry has one sign): the quadrature's 3 products of
    # <= 4 factors and 2 additions, and the closed form's few operations, round within
    # ~16 u relative in all: 16 eps = 32 u
    assert np.allclose(expected, quad, rtol=16 * np.finfo(float).eps, atol=0.0)
    assert np.array_equal(gap_process_noise(-dt, q), expected)


@pytest.mark.parametrize("forces", ["twobody", pytest.param(DEFAULT_FORCES,
                                                             marks=pytest.mark.slow)])
@pytest.mark.parametrize("space", ["hybrid", "cartesian"])
def test_prior_covariance_carried_across_the_gap_matches_the_unscented_mapping(cloudy, forces,
                                                                              space):
    """The STM mapping of the prior's covariance over a 1.5-day gap against the unscented
    transform through the full nonlinear dynamics (``stm.unscented_covariance``), compared
    as correlations ``(P - P_ut) / (sigma_i sigma_j)``.

    Bounds: the linear and unscented mappings differ by the second-order term, relative
    ~ sigma_r / r = 50 m / 4.2e7 m ~ 1.2e-6 (two-body: measured 1.0e-6), bound 1e-5. The
    full-force STM holds the perturbation part of A over each 600 s step (``stm``), a
    first-order error: |A_pert / A| (J2 (R/r)^2 ~ 2.4e-5) x n h / 2 (0.022) x n dt (9.5)
    x the along-track growth 3/2 n dt (14) ~ 7e-5; bound 2e-4 (measured 4.3e-5, and 4.4e-6
    with 60 s steps: linear in h as argued).
    """
    first = cloudy.outcomes[0]
    prior = _prior(first)
    dt = 216 * 600.0  # s, 1.5 days: whole gap steps, as unscented_covariance needs
    force = ForceModel.from_spec(prior.epoch + dt, forces, mass=DEFAULT_MASS,
                                 area=DEFAULT_AREA, cr=DEFAULT_CR)  # fmt: skip
    config = replace(CONFIG, forces=forces, apriori_scale=1.0, acceleration_psd=0.0)
    x, p = bridge_prior(prior, space, force, config)
    hybrid = fit_space("hybrid", force)
    t_prior = -dt
    y0 = hybrid.from_cartesian(t_prior, prior.cartesian)
    p0 = map_covariance(hybrid.state_jacobian(t_prior, prior.cartesian), prior.covariance)
    mean, p_ut = unscented_covariance(hybrid, force, y0, p0, t_prior, 0.0,
                                      step=config.gap_step)  # fmt: skip
    if space == "cartesian":
        p_ut = map_covariance(hybrid.cartesian_jacobian(0.0, mean), p_ut)
    sigma = np.sqrt(np.diag(p_ut))
    bound = 1e-5 if forces == "twobody" else 2e-4
    assert np.max(np.abs(p - p_ut) / np.outer(sigma, sigma)) < bound
    # the weighting on top: scale and process noise added exactly (round-off only)
    weighted = bridge_prior(prior, space, force, replace(config, apriori_scale=2.0,
                                                         acceleration_psd=1e-13))[1]
    q = gap_process_noise(dt, 1e-13)
    expected = 2.0 * p + (q if space == "cartesian" else map_covariance(
        hybrid.state_jacobian(0.0, x), q))
    # J (2 P + Q) J^T against 2 J P J^T + J Q J^T: each entry sums 36 products of 3 factors,
    # rounding ~ 2 * 36 eps of the largest term (the covariance's scale): 64 eps bound
    assert np.allclose(weighted, expected, rtol=64 * np.finfo(float).eps,
                       atol=64 * np.finfo(float).eps * np.abs(expected).max())
