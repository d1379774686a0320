"""The optimiser as a state machine, on a linear least-squares problem it must solve exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geosync_estimator.core.batch import fit_space
from geosync_estimator.core.fit_setup import BatchSettings
from geosync_estimator.core.optimiser import (
    STATUS_DIVERGED,
    STATUS_MAX_ITERATIONS,
    STATUS_OK,
    Evaluation,
    Optimiser,
)

EPS = float(np.finfo(np.float64).eps)
N_OBS = 40


class Linear:
    """Residuals ``(b - A p) / 1`` of a 6-parameter linear model: a real, exactly solvable
    least-squares problem (no propagation); ``A`` (N, 2, 6), ``b`` (N, 2)."""

    def __init__(self, seed: int = 3) -> None:
        rng = np.random.default_rng(seed)
        self.a = rng.normal(size=(N_OBS, 2, 6))
        self.truth = rng.normal(size=6)
        self.b = self.a @ self.truth + 1e-3 * rng.normal(size=(N_OBS, 2))

    def evaluate(self, params: np.ndarray) -> Evaluation:
        raw = self.b - self.a @ params
        return Evaluation(params.copy(), raw, self.a.copy(), raw)

    def solution(self) -> np.ndarray:
        return np.linalg.lstsq(self.a.reshape(-1, 6), self.b.reshape(-1), rcond=None)[0]


@pytest.fixture
def cartesian(twobody_scenario):
    return fit_space("cartesian", twobody_scenario.force)  # add/difference: plain


def _run(opt: Optimiser, problem: Linear) -> None:
    while not opt.done:
        opt.accept(problem.evaluate(opt.propose()))


def test_gauss_newton_solves_a_linear_problem_in_one_step(cartesian):
    """One Gauss-Newton step lands on the least-squares solution (to the round-off of a
    6x6 solve of condition kappa: kappa n eps relative); it converges at the third
    evaluation (the step and the RMS change are judged one evaluation later)."""
    problem = Linear()
    opt = Optimiser(BatchSettings(k_sigma=None), cartesian, np.zeros(6), np.zeros((6, 6)),
                    problem.evaluate(np.zeros(6)))  # fmt: skip
    _run(opt, problem)
    assert opt.status == STATUS_OK, opt.message
    assert opt.iterations == 3
    best = problem.solution()
    kappa = np.linalg.cond(problem.a.reshape(-1, 6))
    np.testing.assert_allclose(opt.current.params, best, rtol=0,
                               atol=kappa**2 * 6 * EPS * np.abs(best).max() * 10)
    with pytest.raises(RuntimeError):
        opt.propose()
    with pytest.raises(RuntimeError):
        opt.accept(problem.evaluate(best))


def test_gauss_newton_trial_that_cannot_be_evaluated_diverges(cartesian):
    problem = Linear()
    opt = Optimiser(BatchSettings(), cartesian, np.zeros(6), np.zeros((6, 6)),
                    problem.evaluate(np.zeros(6)))  # fmt: skip
    opt.propose()
    opt.accept(None)
    assert (opt.done, opt.status) == (True, STATUS_DIVERGED)
    assert opt.message == "correction left the state space"
    np.testing.assert_array_equal(opt.current.params, np.zeros(6))  # the last good state


def test_levenberg_marquardt_retries_with_more_damping(cartesian):
    """A rejected trial (None) makes LM damp by 10 and propose a shorter step in the same
    direction family; it then converges to the same solution."""
    problem = Linear()
    settings = BatchSettings(levenberg_marquardt=True, k_sigma=None)
    opt = Optimiser(settings, cartesian, np.zeros(6), np.zeros((6, 6)),
                    problem.evaluate(np.zeros(6)))  # fmt: skip
    first = opt.propose()
    opt.accept(None)
    assert not opt.done
    second = opt.propose()
    assert np.linalg.norm(second) < np.linalg.norm(first)
    _run(opt, problem)
    assert opt.status == STATUS_OK
    # Converged: the last correction is below step_tol formal sigmas per parameter
    # (sqrt(dy N dy / 6)). On a linear problem a step damped by mu (<= 1 here) leaves
    # mu / (1 + mu) <= 1/2 of the error, so the error is at most the last step: 2 x bound.
    err = opt.current.params - problem.solution()
    assert math.sqrt(err @ opt.normal @ err / 6) <= 2 * settings.step_tol


def test_iteration_limit_and_a_priori_information(cartesian):
    """max_iterations=1 stops at the first evaluation (MAX_ITERATIONS, no step taken); a
    strong a priori pulls the solution to it: (A^T A + L) p = A^T b + L y_ap exactly."""
    problem = Linear()
    opt = Optimiser(BatchSettings(max_iterations=1), cartesian, np.zeros(6),
                    np.zeros((6, 6)), problem.evaluate(np.zeros(6)))  # fmt: skip
    assert (opt.done, opt.status, opt.iterations) == (True, STATUS_MAX_ITERATIONS, 1)
    y_ap = np.ones(6)
    info = 1e4 * np.eye(6)
    opt = Optimiser(BatchSettings(k_sigma=None), cartesian, y_ap, info,
                    problem.evaluate(np.zeros(6)))  # fmt: skip
    _run(opt, problem)
    a = problem.a.reshape(-1, 6)
    expected = np.linalg.solve(a.T @ a + info, a.T @ problem.b.reshape(-1) + info @ y_ap)
    assert opt.status == STATUS_OK
    # a 6x6 solve of condition <= (1e4 + |A|^2) / 1e4 ~ 1: round-off ~ 10 n eps
    np.testing.assert_allclose(opt.current.params, expected, rtol=0,
                               atol=1e3 * EPS * np.abs(expected).max())
    assert math.isfinite(opt.condition_number)
