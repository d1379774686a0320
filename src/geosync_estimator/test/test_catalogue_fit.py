"""Lock-step catalogue fits: fit_batch_many equals fit_batch, rates and trajectories likewise."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from geosync_estimator.core.batch import (
    STATUS_DIVERGED,
    STATUS_OK,
    BatchSettings,
    EstimationError,
    FitResult,
    InsufficientDataError,
    fit_batch,
    fit_space,
    force_cache_size,
)
from geosync_estimator.core.batch_dynamics import hybrid_rates_many, srp_parameters
from geosync_estimator.core.batch_trajectory import propagate_trajectories
from geosync_estimator.core.catalogue_fit import (
    LOCK_STEP_MIN,
    FitProblem,
    _LockStep,
    fit_batch_many,
)
from geosync_estimator.core.fit_setup import CR_STEP, FitSetup, with_cr
from geosync_estimator.core.measurements import ARCSEC
from geosync_estimator.core.stm import SrpScaledForce, propagate_trajectory
from geosync_propagator.core.forces import ForceModel

EPS = float(np.finfo(np.float64).eps)
RHO_MIN = 3.5e7  # m, least range from a ground site to a GEO satellite
R_MAX = 4.3e7  # m, largest geocentric radius of the scenarios' orbits (TDRS 8: 4.22e7 m)
V_MAX = 3.6e3  # m/s, speed of a GEO satellite relative to a site (3.07e3 + 0.47e3)
SIGMA = 2.0 * ARCSEC  # rad, the scenarios' observation sigma (conftest.make_scenario)
SPAN_S = 2 * 86_400.0  # s, the scenarios' two nights (the grid covers them)
# m, the perturbation recovered as a_total + mu r/|r|^3 (batch_dynamics docstring): <= 1e-6 m
RECOVERY_M = 1e-6
# Along-track growth of a position error over two days: a radial error e turns into a drift
# of 3 n t e (the delta_a drift), 3 x 2 pi x 2 revolutions = 38 -> 40.
DRIFT_GAIN = 40.0
# Each RK5 step combines stages in another order in the batch (a (K n)-vector tensordot,
# not a 6-vector matmul): sum |b_i| = 1.645 and the stage sums |a_ij| <= 24, so <= 8 eps
# |r| per step for the position is generous for the rounding of ~7 terms of size |r|.
STEP_ROUNDING = 8.0


def position_round_off(step: float) -> float:
    """m, the bound on one object's position difference between the two paths (above)."""
    n_steps = SPAN_S / step + 4
    return DRIFT_GAIN * n_steps * STEP_ROUNDING * EPS * R_MAX + RECOVERY_M


def angle_round_off(step: float) -> float:
    """rad, the bound on a computed angle's difference: position over range, plus the light
    time (both paths stop the iteration below 1e-9 s, which moves the transmit state by at
    most V_MAX x 1e-9 s)."""
    return (position_round_off(step) + V_MAX * 1e-9) / RHO_MIN


def _states(k: int, seed: int = 5) -> np.ndarray:
    """Hybrid elements of k GEO-like objects (longitude anywhere, small e and i)."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.0, 2 * math.pi, k), rng.normal(0.0, 2e-3, k),
                            rng.normal(0.0, 3e-4, k), rng.normal(0.0, 3e-4, k),
                            rng.normal(0.0, 0.06, k), rng.normal(0.0, 0.06, k)])


def test_hybrid_rates_many_equal_one_object_rates(full_scenario):
    """Vectorised hybrid rates, GCRF states and A rows = HybridSpace.rates_and_a_row.

    Both evaluate the same formulas element-wise; they differ by the perturbation recovery
    (<= 4 eps |a_central| absolute, batch_dynamics) and by ulps of np vs math functions.
    The rates are sums of terms of size <= 3 (r/h) |a| (the LVLH coefficients r/h, (r/h)
    (1 + p/r + e) and 2 A (1 + delta_a)^2 (e + p/r)/h are all <= 3 r/h at GEO), plus for
    lambda the two-body part h/r^2 - omega; 64 eps of those scales bounds ~30 roundings.
    """
    force = full_scenario.force
    space = fit_space("hybrid", force)
    y = _states(6)
    y[5] = [0.1, 0.0, 0.0, 1.2, 0.0, 0.0]  # e = 1.2: outside the domain, flagged
    for t in (0.0, 3600.0, 86_400.0):
        batch = hybrid_rates_many(space, t, y, force, srp_parameters(force, y.shape[0]))
        assert batch.valid.tolist() == [True] * 5 + [False]
        for k in range(5):
            rates, x, pert, a_row = space.rates_and_a_row(t, y[k], force)
            r = float(np.linalg.norm(x[:3]))
            h = float(np.linalg.norm(np.cross(x[:3], x[3:])))
            a_central = force.mu / r**2
            np.testing.assert_allclose(batch.cartesian[k], x, rtol=0,
                                       atol=64 * EPS * np.abs(x).max())
            np.testing.assert_allclose(batch.perturbation[k], pert, rtol=0,
                                       atol=4 * EPS * a_central + 64 * EPS * np.abs(pert).max())
            scale = np.full(6, 3 * r / h * np.linalg.norm(pert))
            scale[0] += h / r**2 + space.clock.omega
            bound = 3 * r / h * 4 * EPS * a_central + 64 * EPS * scale
            np.testing.assert_array_less(np.abs(batch.rates[k] - rates), bound)
            # A row: products of ~10 roundings; entry 0 is 2h/(rp) (ey cos s - ex sin s)
            e = math.hypot(y[k, 2], y[k, 3])
            row_scale = np.abs(a_row) + np.array([2 * h / r**2 * e, 0, 0, 0, 0, 0])
            np.testing.assert_array_less(np.abs(batch.a_row[k] - a_row),
                                         64 * EPS * row_scale + 1e-300)


@pytest.mark.parametrize(("space_name", "scenario"), [("hybrid", "full_scenario"),
                                                     ("cartesian", "twobody_scenario")])
def test_batch_trajectory_equals_one_at_a_time(request, space_name, scenario):
    """K objects on one grid = K stm.propagate_trajectory runs (states, sensitivities).

    Hybrid with the full force model (the perturbation recovery and LVLH projection);
    Cartesian two-body (its forces are batch_propagation's, tested there; 60 s steps).
    """
    force = request.getfixturevalue(scenario).force
    space = fit_space(space_name, force)
    t0 = 43_200.0
    y_h = _states(3)
    hybrid = fit_space("hybrid", force)
    y0 = np.array([space.from_cartesian(t0, hybrid.to_cartesian(t0, y)) for y in y_h])
    step = space.default_step
    t_lo, t_hi = 0.0, 86_400.0
    batch = propagate_trajectories(space, force, y0, t0, t_lo, t_hi, step,
                                   srp_parameters(force, 3))  # fmt: skip
    assert batch.valid.all()
    t = np.linspace(t_lo, t_hi, 17)
    dp = position_round_off(step)
    for k in range(3):
        one = propagate_trajectory(space, force, force.epoch0, y0[k], t0, t_lo, t_hi,
                                   step=step)  # fmt: skip
        np.testing.assert_array_equal(batch.nodes, one.nodes)
        obj = np.full(t.size, k)
        np.testing.assert_allclose(batch.state_at(obj, t)[:, :3], one.state_at(t)[:, :3],
                                   rtol=0, atol=dp)  # fmt: skip
        # sensitivities: the same products on states dp apart; relative dp/r, plus the
        # STM's own rounding, far below it
        ref = one.position_sensitivity_at(t)
        np.testing.assert_allclose(batch.position_sensitivity_at(obj, t), ref, rtol=0,
                                   atol=(dp / R_MAX + 64 * EPS) * np.abs(ref).max())


def _diverging_start(truth: np.ndarray) -> np.ndarray:
    """The truth turned 90 deg in longitude: Gauss-Newton leaves the state space (DIVERGED)."""
    c, s = math.cos(math.radians(90.0)), math.sin(math.radians(90.0))
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return np.concatenate([rot @ truth[:3], rot @ truth[3:]])


def _assert_same_fit(one: FitResult, many: FitResult, step: float) -> None:
    """The lock-step result equals the one-object fit to round-off.

    Per evaluation the computed angles differ by at most ``angle_round_off`` (normalised:
    over sigma); a weighted least-squares solution moves by at most sqrt(2N) times the
    largest normalised residual change in formal sigmas (||P dr|| <= ||dr|| for the
    projection P), doubled for the iterations carrying it. The covariance is the inverse of
    the scaled normal matrix, whose entries differ relatively by the sensitivities'
    dp / r + 64 eps: relative change <= 2 kappa (that) in correlation units.
    """
    assert (one.status, one.iterations) == (many.status, many.iterations), (one.message,
                                                                            many.message)
    np.testing.assert_array_equal(one.flags, many.flags)
    if not one.converged:
        # A diverging iterate amplifies any difference by its own growth, which no a priori
        # bound limits: the same status after the same number of iterations is the claim.
        assert many.message == one.message
        return
    n = one.residuals.shape[0]
    moved = 2 * math.sqrt(2 * n) * angle_round_off(step) / SIGMA
    dy = one.state - many.state
    if one.method == "hybrid":
        dy[0] = math.remainder(dy[0], 2 * math.pi)
    p = one.covariance
    assert math.sqrt(dy @ np.linalg.solve(p, dy)) <= moved
    d = np.sqrt(np.diag(p))
    rel = np.abs(many.covariance - p) / np.outer(d, d)
    assert rel.max() <= 2 * one.condition_number * (position_round_off(step) / R_MAX + 64 * EPS)
    # residuals: the angle difference itself plus the solution's move (<= moved sigma)
    np.testing.assert_allclose(many.residuals, one.residuals, rtol=0,
                               atol=angle_round_off(step) + moved * SIGMA)


@pytest.mark.parametrize("space_name", ["hybrid", "cartesian"])
def test_fit_batch_many_equals_fit_batch(twobody_noisy, start_factory, space_name):
    """A mixed batch: plain, shorter window, a priori, diverging, too few observations.

    Two-body forces keep it fast; the full force model's batched rates and trajectories
    are compared above.
    """
    sc = twobody_noisy
    obs = sc.observations
    n = len(obs)
    shorter = obs.subset(np.arange(n // 4, n))  # another span: the shared grid covers both
    space = fit_space(space_name, sc.force)
    t0 = sc.epoch - sc.force.epoch0
    jac = space.state_jacobian(t0, sc.truth)
    p_ap = jac @ np.diag([1e4, 1e4, 1e4, 1e-2, 1e-2, 1e-2]) @ jac.T  # (100 m, 0.1 m/s)^2
    problems = [
        FitProblem(obs, start_factory(sc.truth, seed=11)),
        FitProblem(shorter, start_factory(sc.truth, seed=12)),
        FitProblem(obs, start_factory(sc.truth, seed=13), p_ap, sc.truth),
        FitProblem(obs, _diverging_start(sc.truth)),
        FitProblem(obs.subset([0, 1, 2]), sc.truth),
    ]
    settings = BatchSettings()
    # lock_step_min=1: every iteration evaluated together, down to the last object
    many = fit_batch_many(problems, space_name, sc.force, sc.epoch, settings, lock_step_min=1)
    assert len(many) == len(problems)
    assert isinstance(many[4], InsufficientDataError)
    with pytest.raises(InsufficientDataError):
        fit_batch(problems[4].observations, space_name, sc.force, sc.epoch, sc.truth)
    step = space.default_step
    for p, result in zip(problems[:4], many[:4], strict=True):
        one = fit_batch(p.observations, space_name, sc.force, sc.epoch, p.initial_cartesian,
                        settings, p.apriori_covariance, p.apriori_cartesian)  # fmt: skip
        _assert_same_fit(one, result, step)
    assert [r.status for r in many[:4]] == [STATUS_OK] * 3 + [STATUS_DIVERGED]


def test_fit_batch_many_empty_and_all_insufficient(twobody_scenario):
    """No problem, or none with enough data: nothing propagated, errors in their slots."""
    sc = twobody_scenario
    assert fit_batch_many([], "hybrid", sc.force, sc.epoch) == []
    out = fit_batch_many([FitProblem(sc.observations.subset([0, 1]), sc.truth)], "hybrid",
                         sc.force, sc.epoch)  # fmt: skip
    assert isinstance(out[0], InsufficientDataError)


def _cr_epsilon(sc) -> float:
    """eps_c: the relative error of a C_r column (``test_fit_batch_many_with_cr_...``)."""
    space = fit_space("hybrid", sc.force)
    t0 = sc.epoch - sc.force.epoch0
    t = np.array([e - sc.force.epoch0 for e in sc.observations.epochs])
    y0 = space.from_cartesian(t0, sc.truth)
    ends = [propagate_trajectory(space, SrpScaledForce(sc.force, cr), sc.force.epoch0, y0, t0,
                                 t.min() - 1.0, t.max()).state_at(t)[:, :3]
            for cr in (sc.force.cr, sc.force.cr + CR_STEP)]  # fmt: skip
    d_r_min = np.linalg.norm(ends[1] - ends[0], axis=1).min() / CR_STEP
    return 2 * RECOVERY_M / (CR_STEP * d_r_min)


def _assert_same_cr_fit(one: FitResult, many: FitResult, space, settings: BatchSettings,
                        eps_c: float) -> None:
    """A hybrid fit (``space``) with C_r solved or considered equals the one-object fit.

    The bound: ``test_fit_batch_many_with_cr_equals_fit_batch``.
    """
    assert (one.status, one.iterations, one.parameter_names) == (
        many.status, many.iterations, many.parameter_names)
    n = one.residuals.shape[0]
    kappa = one.condition_number
    r_max = np.abs(one.residuals / SIGMA).max()
    bound = (2 * math.sqrt(2 * n) * angle_round_off(space.default_step) / SIGMA
             + math.sqrt(kappa) * eps_c * math.sqrt(2 * n) * r_max)  # fmt: skip
    full = one.covariance_full
    dx = np.concatenate([space.difference(many.state, one.state),
                         many.parameters - one.parameters])
    if settings.solve_cr:
        assert math.sqrt(dx @ np.linalg.solve(full, dx)) <= bound
    else:  # the considered C_r is fixed: the state alone, in its own covariance
        assert math.sqrt(dx[:6] @ np.linalg.solve(one.covariance, dx[:6])) <= bound
    d = np.sqrt(np.diag(full))
    assert (np.abs(many.covariance_full - full) / np.outer(d, d)).max() <= (
        2 * kappa * (eps_c + position_round_off(space.default_step) / R_MAX + 64 * EPS))


@pytest.mark.parametrize("settings", [BatchSettings(solve_cr=True, cr_sigma=0.5),
                                      BatchSettings(consider_cr=True, cr_sigma=0.3)])
def test_fit_batch_many_with_cr_equals_fit_batch(scenario_factory, start_factory, settings):
    """C_r solved or considered in lock-step (C_r + CR_STEP propagation of all objects).

    Its partial is a difference over CR_STEP of two propagations, each carrying the
    perturbation recovery's error (<= RECOVERY_M, batch_dynamics) independently: the C_r
    column differs relatively by eps_c = 2 RECOVERY_M / (CR_STEP min |d r / d C_r|). A
    Gauss-Newton fixed point solves H^T W r = 0, so a design error dH moves it by P dH^T W r:
    in formal sigmas at most sqrt(kappa) eps_c ||r||_2 (<= sqrt(kappa) eps_c sqrt(2N) max
    |r / sigma|), besides the state's own round-off (``angle_round_off``). The covariance
    moves relatively by <= 2 kappa eps_c in correlation units.
    """
    sc = scenario_factory("srp", spacing_s=600.0, noise_arcsec=2.0, seed=4)
    problems = [FitProblem(sc.observations, start_factory(sc.truth, seed=s)) for s in (1, 2)]
    many = fit_batch_many(problems, "hybrid", sc.force, sc.epoch, settings, lock_step_min=1)
    space, eps_c = fit_space("hybrid", sc.force), _cr_epsilon(sc)
    for p, result in zip(problems, many, strict=True):
        one = fit_batch(p.observations, "hybrid", sc.force, sc.epoch, p.initial_cartesian,
                        settings)  # fmt: skip
        _assert_same_cr_fit(one, result, space, settings, eps_c)


#: Each object's own C_r in one batch: the configured one (None), lower, higher and far higher
#: (C_r A/m from 0.04 to 0.57 m^2/kg with TDRS 8's area and mass: up to 2.6e-6 m/s^2 of SRP,
#: km after a day, so a C_r that is not each object's own fails every bound below).
OWN_CR = (None, 1.0, 2.5, 15.0)


def _force_of(sc, cr: float | None) -> ForceModel:
    """The scenario's force model with C_r ``cr`` (None: its own), the reference of a fit."""
    if cr is None:
        return sc.force
    return ForceModel.from_spec(sc.epoch, "srp", mass=sc.force.mass, area=sc.force.area,
                                cr=cr, cache_size=force_cache_size(SPAN_S))  # fmt: skip


@pytest.mark.parametrize("lock_step_min", [1, LOCK_STEP_MIN])
def test_objects_of_different_fixed_cr_share_a_batch(scenario_factory, start_factory,
                                                     lock_step_min):
    """Each object's own C_r (FitProblem.cr) in one batch = fit_batch with a force model of
    that C_r, in lock-step (1) and one at a time (LOCK_STEP_MIN > the 4 objects).

    Lock-step: each object's C_r A / m in the batched SRP term is the force model's own
    product (the same two roundings, batch_dynamics.srp_parameters), so the paths differ
    only in the order of sums, ``_assert_same_fit``'s bound. One at a time: SrpScaledForce
    adds (C_r / C_r0 - 1) times the SRP term to the force model's, which differs from the
    product with C_r by a few eps of the SRP acceleration (<= 2.6e-6 m/s^2): over the two
    days' 1.7e5 s that is < 1e-20 x 3e10 = 1e-10 m, far inside the same bound.
    """
    sc = scenario_factory("srp", spacing_s=600.0, noise_arcsec=2.0, seed=4)
    problems = [FitProblem(sc.observations, start_factory(sc.truth, seed=s), cr=c)
                for s, c in enumerate(OWN_CR)]  # fmt: skip
    many = fit_batch_many(problems, "hybrid", sc.force, sc.epoch, BatchSettings(),
                          lock_step_min=lock_step_min)  # fmt: skip
    step = fit_space("hybrid", sc.force).default_step
    states = []
    for p, result in zip(problems, many, strict=True):
        one = fit_batch(p.observations, "hybrid", _force_of(sc, p.cr), sc.epoch,
                        p.initial_cartesian)  # fmt: skip
        _assert_same_fit(one, result, step)
        assert result.converged, result.message
        states.append(result.cartesian)
    # the C_r was honoured: the highest one's orbit is not the configured one's
    assert np.linalg.norm(states[3][:3] - states[0][:3]) > 1e3


@pytest.mark.parametrize("lock_step_min", [1, LOCK_STEP_MIN])
def test_objects_solving_cr_from_their_own_share_a_batch(scenario_factory, start_factory,
                                                         lock_step_min):
    """Solved C_r with each object's own as a priori and start (its sigma 0.1: information
    that moves the solution) = fit_batch with a force model of that C_r, whose a priori
    that is (``_assert_same_cr_fit``'s bound; one at a time as argued above)."""
    sc = scenario_factory("srp", spacing_s=600.0, noise_arcsec=2.0, seed=4)
    settings = BatchSettings(solve_cr=True, cr_sigma=0.1)
    problems = [FitProblem(sc.observations, start_factory(sc.truth, seed=s), cr=c)
                for s, c in enumerate(OWN_CR[:3])]  # fmt: skip
    many = fit_batch_many(problems, "hybrid", sc.force, sc.epoch, settings,
                          lock_step_min=lock_step_min)  # fmt: skip
    space, eps_c = fit_space("hybrid", sc.force), _cr_epsilon(sc)
    for p, result in zip(problems, many, strict=True):
        one = fit_batch(p.observations, "hybrid", _force_of(sc, p.cr), sc.epoch,
                        p.initial_cartesian, settings)  # fmt: skip
        _assert_same_cr_fit(one, result, space, settings, eps_c)
    # each a priori was its own: with sigma 0.1 the solved values stay apart
    solved = [r.parameter("cr")[0] for r in many]
    assert solved[1] < solved[0] < solved[2], solved


def test_an_own_cr_equal_to_the_force_models_or_without_srp_changes_nothing(twobody_scenario,
                                                                            scenario_factory):
    """FitSetup.own_cr is None for the force model's own C_r and for a force without SRP
    (whose C_r changes nothing); a C_r not finite and positive is refused."""
    sc = scenario_factory("srp")
    of = {c: FitSetup.of(sc.observations, "hybrid", sc.force, sc.epoch, sc.truth, cr=c)
          for c in (None, sc.force.cr, 2.0)}  # fmt: skip
    assert (of[None].own_cr, of[sc.force.cr].own_cr, of[2.0].own_cr) == (None, None, 2.0)
    plain = twobody_scenario
    assert FitSetup.of(plain.observations, "hybrid", plain.force, plain.epoch, plain.truth,
                       cr=2.0).own_cr is None  # fmt: skip
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(EstimationError, match="C_r"):
            FitSetup.of(sc.observations, "hybrid", sc.force, sc.epoch, sc.truth, cr=bad)


def test_the_force_model_of_an_own_cr_survives_pickle(scenario_factory):
    """with_cr's model travels back from a fit worker (WindowFitOutcome.force): rebuilt
    from the same force model and C_r, it computes the very same bits."""
    sc = scenario_factory("srp")
    assert with_cr(sc.force, None) is sc.force and with_cr(sc.force, sc.force.cr) is sc.force
    model = with_cr(sc.force, 2.0)
    restored = pickle.loads(pickle.dumps(model))
    assert restored.cr == 2.0 and restored.mass == sc.force.mass
    r, v = sc.truth[:3], sc.truth[3:]
    np.testing.assert_array_equal(restored.perturbation(600.0, r, v),
                                  model.perturbation(600.0, r, v))


def test_start_outside_the_state_space_is_an_error_in_its_slot(twobody_scenario):
    """A start the space cannot hold is refused as fit_batch refuses it, in its slot only."""
    sc = twobody_scenario
    bad = np.concatenate([sc.truth[:3], 3 * sc.truth[3:]])  # hyperbolic: no hybrid set
    out = fit_batch_many([FitProblem(sc.observations, bad),
                          FitProblem(sc.observations, sc.truth)], "hybrid", sc.force,
                         sc.epoch, lock_step_min=1)  # fmt: skip
    assert type(out[0]).__name__ == "EstimationError"
    assert isinstance(out[1], FitResult) and out[1].converged
    with pytest.raises(EstimationError):
        fit_batch_many([], "hybrid", sc.force, sc.epoch, lock_step_min=0)


def test_small_batches_are_evaluated_one_at_a_time(twobody_scenario, start_factory):
    """Below lock_step_min active objects the trials are evaluated alone: fit_batch's code on
    fit_batch's inputs, so the very bits of fit_batch."""
    sc = twobody_scenario
    problems = [FitProblem(sc.observations, start_factory(sc.truth, seed=s)) for s in (1, 2)]
    many = fit_batch_many(problems, "hybrid", sc.force, sc.epoch)
    assert len(problems) < LOCK_STEP_MIN
    for p, result in zip(problems, many, strict=True):
        one = fit_batch(p.observations, "hybrid", sc.force, sc.epoch, p.initial_cartesian)
        np.testing.assert_array_equal(result.state, one.state)
        np.testing.assert_array_equal(result.covariance_full, one.covariance_full)


def test_chunked_propagation_equals_one_run(twobody_noisy, start_factory):
    """Cartesian batches run in chunks (CARTESIAN_CHUNK); chunks of 2 give the evaluations
    of one run of all: the same per-object arithmetic, rounded alike up to the order of the
    stage sums (angle_round_off)."""
    sc = twobody_noisy
    setups = {i: FitSetup.of(sc.observations, "cartesian", sc.force, sc.epoch,
                             start_factory(sc.truth, seed=20 + i)) for i in range(3)}  # fmt: skip
    trials = {i: s.params0 for i, s in setups.items()}
    whole = _LockStep(setups, None, 1).evaluate(trials)
    chunked = _LockStep(setups, 2, 1).evaluate(trials)
    for i in setups:
        np.testing.assert_allclose(chunked[i].normalised, whole[i].normalised, rtol=0,
                                   atol=angle_round_off(60.0) / SIGMA)
        np.testing.assert_allclose(chunked[i].design, whole[i].design, rtol=0,
                                   atol=(position_round_off(60.0) / R_MAX + 64 * EPS)
                                   * np.abs(whole[i].design).max())
