"""Gauss-Newton / Levenberg-Marquardt iteration of one least-squares problem, step by step.

The optimiser of the batch estimator (Orekit's ``BatchLSEstimator`` role), separate from the
measurement model and the state space: it sees only :class:`Evaluation` objects (normalised
residuals and design matrix at given parameters) and asks for the next parameters to
evaluate. Driven as a state machine::

    opt = Optimiser(settings, space, apriori, information, first_evaluation)
    while not opt.done:
        opt.accept(evaluate(opt.propose()))  # None: the trial could not be evaluated

so that one problem (``batch.fit_batch``) or many in lock-step
(``catalogue_fit.fit_batch_many``, all trials of an iteration evaluated together) run the
same code.

Each iteration (after evaluating the residuals at the current parameters): the weighted RMS
(DIVERGED when it is not finite or exceeds ``divergence_factor`` times the best so far);
k-sigma editing from ``edit_from_iteration`` on; the normal equations ``N = H^T W H +
Lambda_0`` and ``g = H^T W r + Lambda_0 (y_ap - y)``; convergence (the last correction below
``step_tol`` formal sigmas ``sqrt(dy^T N dy / n)``, the edited set unchanged, and the
weighted RMS changed by less than ``rms_rtol`` relative or below ``rms_floor``); the
iteration limit; SINGULAR when a parameter has no information or the Jacobi-scaled normal
matrix's condition number reaches ``condition_limit``; then the step ``(N_s + mu I) dy_s =
g_s`` of the scaled system (``mu = 0`` for Gauss-Newton). Levenberg-Marquardt accepts a
trial only when it does not raise the cost ``r^T W r + dy_ap^T Lambda_0 dy_ap`` (then ``mu
/= 10``), else retries with ``mu *= 10`` up to ``lm_max`` (DIVERGED beyond); Gauss-Newton
takes every step, and a trial that cannot be evaluated (it left the state space) is
DIVERGED. Status codes equal ``OrbitEstimate.msg``'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .residuals import FLAG_OK, edit_outliers, weighted_rms
from .state_space import StateSpace

if TYPE_CHECKING:
    from .fit_setup import BatchSettings

__all__ = [
    "STATUS_BAD_COVARIANCE",
    "STATUS_DIVERGED",
    "STATUS_INSUFFICIENT_DATA",
    "STATUS_INTERNAL_ERROR",
    "STATUS_MAX_ITERATIONS",
    "STATUS_NAMES",
    "STATUS_OK",
    "STATUS_SINGULAR",
    "Evaluation",
    "Optimiser",
    "parameter_difference",
]

# Status codes: the OrbitEstimate.msg constants.
STATUS_OK = 0
STATUS_MAX_ITERATIONS = 1
STATUS_DIVERGED = 2
STATUS_SINGULAR = 3
STATUS_INSUFFICIENT_DATA = 4
STATUS_INTERNAL_ERROR = 5  # an exception in the estimator itself (window_fit.fit_window)
STATUS_BAD_COVARIANCE = 6  # converged, but the covariance is not symmetric positive definite
STATUS_NAMES = {0: "OK", 1: "MAX_ITERATIONS", 2: "DIVERGED", 3: "SINGULAR",
                4: "INSUFFICIENT_DATA", 5: "INTERNAL_ERROR", 6: "BAD_COVARIANCE"}  # fmt: skip


@dataclass
class Evaluation:
    """Residuals and design matrix of N observations at one parameter vector.

    Attributes
    ----------
    params : ndarray (n,)
        The parameters (state in its space, then the solve-fors).
    normalised : ndarray (N, 2)
        Residuals over sigmas (dimensionless).
    design : ndarray (N, 2, n)
        d(computed angles)/d(params) over sigmas.
    raw : ndarray (N, 2)
        Observed minus computed, rad (first angle wrapped).
    consider : ndarray (N, 2) or None
        d(angles)/d(C_r) over sigmas of a consider C_r.

    """

    params: NDArray[np.float64]
    normalised: NDArray[np.float64]
    design: NDArray[np.float64]
    raw: NDArray[np.float64]
    consider: NDArray[np.float64] | None = None


def parameter_difference(space: StateSpace, y_ref: NDArray[np.float64],
                         params: NDArray[np.float64]) -> NDArray[np.float64]:  # fmt: skip
    """``y_ref - params``: the state's in its space (longitude wrapped), the others' plainly."""
    out = y_ref - params
    out[:6] = space.difference(y_ref[:6], params[:6])
    return out


class Optimiser:
    """The iteration of one problem (module docstring) as a state machine.

    Parameters
    ----------
    settings : BatchSettings
        Iteration, editing and convergence options.
    space : StateSpace
        The state's space (``add`` and ``difference`` of the first six parameters).
    apriori : ndarray (n,)
        A priori parameters ``y_ap``.
    information : ndarray (n, n)
        A priori information ``Lambda_0`` (zeros: none).
    first : Evaluation
        The evaluation at the starting parameters.

    Attributes
    ----------
    done : bool
        True once a status is final.
    status, message : int, str
        The outcome (``STATUS_MAX_ITERATIONS`` until decided otherwise).
    current : Evaluation
        The last accepted evaluation (the reported state, residuals and RMS).
    normal : ndarray (n, n)
        The last normal matrix (identity before the first).
    flags : ndarray (N,) of int8
        ``residuals.FLAG_*`` of the current editing.
    condition_number : float
        Of the last Jacobi-scaled normal matrix whose step was solved (NaN before).
    iterations : int
        Evaluations of accepted parameters, the first included.
    history : list of float
        Weighted RMS of every accepted evaluation.

    """

    def __init__(self, settings: BatchSettings, space: StateSpace, apriori: NDArray[np.float64],
                 information: NDArray[np.float64], first: Evaluation) -> None:  # fmt: skip
        self.settings = settings
        self.space = space
        self.apriori = apriori
        self.information = information
        self.current = first
        n = first.params.size
        self.n_params = n
        self.flags = np.zeros(first.normalised.shape[0], dtype=np.int8)
        self.history: list[float] = []
        self.status, self.message = STATUS_MAX_ITERATIONS, "iteration limit reached"
        self.done = False
        self.normal = np.eye(n)
        self.condition_number = math.nan
        self.iterations = 0
        self._mu = settings.lm_initial if settings.levenberg_marquardt else 0.0
        self._last_step_sigma = math.inf
        self._best_rms = math.inf
        self._used = self.flags == FLAG_OK
        self._cost_now = math.inf
        self._scaled = self._scale = self._grad = self._dy = self._trial = np.zeros(0)
        self._iterate()

    def propose(self) -> NDArray[np.float64]:
        """Return the parameters to evaluate next (a fresh array).

        Raises
        ------
        RuntimeError
            If the optimiser is done.

        """
        if self.done:
            raise RuntimeError(f"the optimiser is done ({self.message})")
        return self._trial.copy()

    def accept(self, evaluation: Evaluation | None) -> None:
        """Take the evaluation of the proposed parameters (None: it could not be evaluated)."""
        if self.done:
            raise RuntimeError(f"the optimiser is done ({self.message})")
        if not self.settings.levenberg_marquardt:
            if evaluation is None:
                self._finish(STATUS_DIVERGED, "correction left the state space")
            else:
                self._take(evaluation)
            return
        if evaluation is not None and self._cost(evaluation) <= self._cost_now:
            self._mu = max(self._mu / 10.0, 1e-12)
            self._take(evaluation)
            return
        self._mu *= 10.0
        if self._mu > self.settings.lm_max:
            self._finish(STATUS_DIVERGED, "no damped step decreases the cost")
        else:
            self._solve()

    def _finish(self, status: int, message: str) -> None:
        self.status, self.message, self.done = status, message, True

    def _cost(self, evaluation: Evaluation) -> float:
        dy = parameter_difference(self.space, self.apriori, evaluation.params)
        return float(np.sum(evaluation.normalised[self._used] ** 2)
                     + dy @ self.information @ dy)  # fmt: skip

    def _take(self, evaluation: Evaluation) -> None:
        """Accept the step to ``evaluation`` and run the next iteration."""
        dy = self._dy
        self._last_step_sigma = float(math.sqrt(max(dy @ self.normal @ dy, 0.0)
                                                / self.n_params))  # fmt: skip
        self.current = evaluation
        self._iterate()

    def _edit(self, rms_w: float) -> bool:
        """k-sigma editing of this iteration; True if the edited set changed."""
        s = self.settings
        if s.k_sigma is None or self.iterations < s.edit_from_iteration:
            return False
        new_flags = edit_outliers(self.current.normalised, s.k_sigma, rms_w,
                                  s.max_rejected_fraction)  # fmt: skip
        changed = bool(np.any(new_flags != self.flags))
        self.flags = new_flags
        return changed

    def _converged(self, rms_w: float, flags_changed: bool) -> bool:
        s = self.settings
        rel_change = (abs(rms_w - self.history[-2]) / max(rms_w, 1e-300)
                      if len(self.history) > 1 else math.inf)  # fmt: skip
        return (self._last_step_sigma < s.step_tol and not flags_changed
                and (rel_change < s.rms_rtol or rms_w < s.rms_floor))  # fmt: skip

    def _iterate(self) -> None:
        """One iteration at ``current``: judge it, form the normal equations, solve."""
        s, ev = self.settings, self.current
        self.iterations += 1
        rms_w = weighted_rms(ev.normalised, self.flags == FLAG_OK)
        self.history.append(rms_w)
        if not math.isfinite(rms_w) or rms_w > s.divergence_factor * self._best_rms:
            self._finish(STATUS_DIVERGED,
                         f"weighted RMS grew to {rms_w:.3g} (best {self._best_rms:.3g})")
            return
        self._best_rms = min(self._best_rms, rms_w)
        flags_changed = self._edit(rms_w)
        self._used = used = self.flags == FLAG_OK
        a = ev.design[used].reshape(-1, self.n_params)
        b = ev.normalised[used].reshape(-1)
        self.normal = a.T @ a + self.information
        grad = a.T @ b + self.information @ parameter_difference(self.space, self.apriori,
                                                                 ev.params)  # fmt: skip
        if self._converged(rms_w, flags_changed):
            self._finish(STATUS_OK, f"converged in {self.iterations} iterations")
            return
        if self.iterations >= s.max_iterations:
            self.done = True
            return
        scale = np.sqrt(np.diag(self.normal))
        if not np.all(scale > 0.0):
            self._finish(STATUS_SINGULAR, "a parameter has no information")
            return
        scaled = self.normal / np.outer(scale, scale)
        self.condition_number = cond = float(np.linalg.cond(scaled))
        if not cond < s.condition_limit:
            self._finish(STATUS_SINGULAR, f"normal matrix condition number {cond:.3g}")
            return
        self._scaled, self._scale, self._grad = scaled, scale, grad
        self._cost_now = self._cost(ev)
        self._solve()

    def _solve(self) -> None:
        """Solve the (damped) scaled normal equations for the step and its trial parameters."""
        try:
            step_scaled = np.linalg.solve(self._scaled + self._mu * np.eye(self.n_params),
                                          self._grad / self._scale)  # fmt: skip
        except np.linalg.LinAlgError:
            self._finish(STATUS_SINGULAR, "normal matrix is singular")
            return
        self._dy = dy = step_scaled / self._scale
        params = self.current.params
        self._trial = np.concatenate([self.space.add(params[:6], dy[:6]), params[6:] + dy[6:]])
