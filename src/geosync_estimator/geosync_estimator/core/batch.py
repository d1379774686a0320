"""Weighted Gauss-Newton / Levenberg-Marquardt batch least squares of one object.

:func:`fit_batch` is the single-problem driver of the estimator's three parts (Orekit's
shape): the optimiser (``optimiser.Optimiser``: iteration, editing, convergence, status),
the measurement side (``fit_setup.FitSetup``: parameter layout, propagation with the state
space's model and STM, predictions, design matrix) and the result
(``fit_result.assemble_result``). ``catalogue_fit.fit_batch_many`` drives the same parts for
many objects in lock-step.

Each iteration propagates the epoch state with its STM (``stm.propagate_trajectory``),
predicts every observation with the shared model (``measurements.MeasurementModel``: az/el
and RA/Dec mixed, each with its frame and reduction, light time included), forms the
design matrix::

    H_k = d(angles)/d(r_transmit) . d(r)/d(y)(t_k - tau_k) . Phi(t_k - tau_k, t0)

and solves the (Jacobi-scaled) normal equations ``(H^T W H + Lambda_0 [+ mu D]) dy = H^T W r
+ Lambda_0 (y_ap - y)``. Residuals are observed minus computed with the first angle
(azimuth or right ascension) wrapped to (-pi, pi].

Optional solve-for parameters (``BatchSettings``), appended to the state in this order:

* a constant (angle_1, angle_2) bias per site, rad (partial: 1);
* a time-tag bias ``b = t_tag - t_true`` per track or per site, s: the model is evaluated at
  ``t_tag - b``, linearised as ``f(t_tag) - b df/dt`` (partial ``-df/dt``,
  ``MeasurementModel`` rates). The neglected term ``b^2 |d2f/dt2| / 2`` is, for a GPS
  track (topocentric rate <= 2e-4 rad/s, changing by its own size in no less than an hour,
  so ``|d2f/dt2| <~ 6e-8 rad/s^2``) and ``|b| <= 0.3 s``, below 3e-9 rad = 0.6 mas; at GEO
  (rates <= 7.3e-5 rad/s, changing over hours) it is smaller still;
* the SRP coefficient C_r (dimensionless; needs SRP in the force model, whose ``cr`` is the
  a priori value). Its partial is a forward difference of the propagation: the trajectory
  is propagated again with ``C_r + dC`` (``stm.SrpScaledForce``; SRP is linear in C_r, so
  the acceleration difference is exact) and ``d r / d C_r = (r' - r) / dC`` at the transmit
  times. ``dC = CR_STEP`` = 1e-3: the truncation error is ``dC |d2r/dC2| / 2``, where the
  second derivative comes only from the change of the other forces along the displaced
  trajectory (relative size ``|dr| / |r|`` ~ 1e-7 for the metre-level ``dC`` displacement
  at GPS/GEO radius); the round-off of the difference, ``eps |r| / dC`` ~ 6e-6 m per unit
  C_r against a sensitivity of km per unit, is ~1e-9 relative. Optionally C_r is a
  *consider* parameter instead: not estimated, its a priori sigma mapped into the state
  covariance, ``P_c = P + S sigma_c^2 S^T`` with ``S = -P H_x^T W H_c`` (Tapley, Schutz &
  Born, *Statistical Orbit Determination*, Sec. 6.3).

Convergence (after evaluating the residuals at the current state): the last correction is
below ``step_tol`` formal sigmas (``sqrt(dy^T N dy / n)``), the set of edited observations
did not change, and either the weighted RMS changed by less than ``rms_rtol`` relative or
it is below ``rms_floor`` (noise-free data). The reported state is the last evaluated one
(its residuals and RMS are the reported ones). Status codes equal ``OrbitEstimate.msg``'s.

The covariance is the inverse of the Jacobi-scaled normal matrix, unscaled. A normal matrix
that cannot be inverted makes the fit SINGULAR; a converged fit whose covariance, in either
state space, is not finite, symmetric and positive definite (:func:`covariance_defect`) is
BAD_COVARIANCE, never OK.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.elements import ElementError
from geosync_propagator.core.timescales import Epoch

from .fit_result import FitResult, assemble_result, covariance_defect, judge_covariance
from .fit_setup import (
    CONSIDERED_CR,
    CR_STEP,
    MIN_OBSERVATIONS,
    BatchSettings,
    EstimationError,
    FitSetup,
    InsufficientDataError,
    fit_space,
)
from .fit_setup import check_observations as _check_observations
from .measurements import MeasurementModel, Observations
from .optimiser import (
    STATUS_BAD_COVARIANCE,
    STATUS_DIVERGED,
    STATUS_INSUFFICIENT_DATA,
    STATUS_INTERNAL_ERROR,
    STATUS_MAX_ITERATIONS,
    STATUS_NAMES,
    STATUS_OK,
    STATUS_SINGULAR,
    Evaluation,
    Optimiser,
)
from .stm import SrpScaledForce, propagate_trajectory

__all__ = [
    "CONSIDERED_CR",
    "MIN_OBSERVATIONS",
    "STATUS_BAD_COVARIANCE",
    "STATUS_DIVERGED",
    "STATUS_INSUFFICIENT_DATA",
    "STATUS_INTERNAL_ERROR",
    "STATUS_MAX_ITERATIONS",
    "STATUS_NAMES",
    "STATUS_OK",
    "STATUS_SINGULAR",
    "BatchSettings",
    "EstimationError",
    "FitPrediction",
    "FitResult",
    "InsufficientDataError",
    "_check_observations",
    "covariance_defect",
    "fit_batch",
    "fit_space",
    "force_cache_size",
    "judge_covariance",
    "predict_fit",
    "try_evaluate",
]


def force_cache_size(span_s: float, step: float = 60.0) -> int:
    """ForceModel ``cache_size`` that keeps every stage time of a fit's grid memoised.

    Six RK5 stages per step plus the node itself; with it, iterations after the first
    skip the Earth-rotation and ephemeris evaluations (about 80 % of a propagation).
    """
    return 7 * (math.ceil(abs(span_s) / step) + 4)



def try_evaluate(setup: FitSetup, model: MeasurementModel,
                 params: NDArray[np.float64]) -> Evaluation | None:  # fmt: skip
    """``setup.evaluate(model, params)``, None when ``params`` cannot be evaluated."""
    try:
        return setup.evaluate(model, params)
    except (ElementError, ValueError):
        return None


def fit_batch(
    observations: Observations,
    space_name: str,
    force,
    epoch: Epoch,
    initial_cartesian: ArrayLike,
    settings: BatchSettings | None = None,
    apriori_covariance: ArrayLike | None = None,
    apriori_cartesian: ArrayLike | None = None,
) -> FitResult:
    """Fit the orbit at ``epoch`` to angles-only observations.

    Parameters
    ----------
    observations : Observations
        Validated observations (any number of sites).
    space_name : {"hybrid", "cartesian"}
        State space solved in.
    force : ForceModel
        Full force model (its ``epoch0`` is the time origin; ``mu`` the central term).
        Give it ``cache_size=force_cache_size(span)`` for fast iterations.
    epoch : Epoch
        Epoch of the estimate.
    initial_cartesian : array_like (6,)
        Starting GCRF state at ``epoch`` (m, m/s), e.g. from ``iod.circular_geo_iod``.
    settings : BatchSettings, optional
        Options.
    apriori_covariance : array_like (6, 6), optional
        A priori covariance of the state in the coordinates of ``fit_space(space_name,
        force)`` at ``epoch`` (adds information).
    apriori_cartesian : array_like (6,), optional
        A priori state (GCRF); default ``initial_cartesian``.

    Raises
    ------
    InsufficientDataError
        Fewer than ``MIN_OBSERVATIONS`` observations or all at one instant.
    EstimationError
        Non-finite or non-elliptic starting or a priori state, bad a priori covariance.

    """
    started = time.perf_counter()
    setup = FitSetup.of(observations, space_name, force, epoch, initial_cartesian, settings,
                        apriori_covariance, apriori_cartesian)  # fmt: skip
    model = MeasurementModel(observations, force.eop_policy)
    try:
        first = setup.evaluate(model, setup.params0)
    except (ElementError, ValueError) as err:
        raise EstimationError(f"cannot evaluate the starting state ({err})",
                              setup.x_start) from err  # fmt: skip
    opt = Optimiser(setup.settings, setup.space, setup.apriori, setup.information, first)
    while not opt.done:
        opt.accept(try_evaluate(setup, model, opt.propose()))
    return assemble_result(setup, opt, started)


@dataclass(frozen=True)
class FitPrediction:
    """A fit's orbit and position covariance at other epochs (``predict_fit``).

    Attributes
    ----------
    states : ndarray (K, 6)
        GCRF states, m and m/s.
    position_covariance : ndarray (K, 3, 3)
        GCRF position covariance, m^2, from all the fit's parameters (state, solved and
        considered C_r; biases of the angles and time tags do not move the orbit).

    """

    states: NDArray[np.float64]
    position_covariance: NDArray[np.float64]


def predict_fit(result: FitResult, force, epochs: list[Epoch],
                settings: BatchSettings | None = None) -> FitPrediction:  # fmt: skip
    """Propagate ``result`` to ``epochs`` and map its covariance there.

    ``P_r(t) = G P G^T`` with ``G = [d r(t)/d y0 | d r(t)/d C_r | 0]`` (``stm`` position
    sensitivity; the C_r column as in the fit, a forward difference with ``CR_STEP``).

    Parameters
    ----------
    result : FitResult
        A fit of :func:`fit_batch` with ``force``.
    force : ForceModel
        The fit's force model (C_r: the fitted value if solved, else its own).
    epochs : list of Epoch
        Where to predict.
    settings : BatchSettings, optional
        The fit's settings (STM kind and step).

    """
    settings = settings or BatchSettings()
    space = fit_space(result.method, force)
    step = settings.step if settings.step is not None else space.default_step
    t0 = result.epoch - force.epoch0
    t = np.array([e - force.epoch0 for e in epochs])
    lo, hi = min(float(t.min()), t0), max(float(t.max()), t0)
    names = result.parameter_names
    cr = result.parameter("cr")[0] if "cr" in names else None
    traj = propagate_trajectory(space, force if cr is None else SrpScaledForce(force, cr),
                                force.epoch0, result.state, t0, lo, hi, stm=settings.stm,
                                step=step)  # fmt: skip
    states = traj.state_at(t)
    g = np.zeros((t.size, 3, 6 + len(names)))
    g[:, :, :6] = traj.position_sensitivity_at(t)
    for k, name in enumerate(names):
        if name in ("cr", CONSIDERED_CR):
            cr_now = float(result.parameters[k])
            shifted = propagate_trajectory(space, SrpScaledForce(force, cr_now + CR_STEP),
                                           force.epoch0, result.state, t0, lo, hi,
                                           stm="two-body", step=step)  # fmt: skip
            g[:, :, 6 + k] = (shifted.state_at(t)[:, :3] - states[:, :3]) / CR_STEP
    return FitPrediction(states, g @ result.covariance_full @ np.transpose(g, (0, 2, 1)))

