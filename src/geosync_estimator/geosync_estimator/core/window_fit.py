"""Fitting one tracking window: its prior, the start, the gap's bridge, the outcome.

What the estimator node runs for each ready window, without ROS (the fits themselves:
``window_batch.fit_window`` and, for many windows at once, ``window_batch.fit_windows``).
The previous converged estimate of the object (:class:`PriorEstimate`) is the state the
node keeps per object, durably, between windows and across restarts.

Start: with a prior no older than ``max_prior_age``, the prior is propagated across the
gap to the window's epoch (the last observation, or a fixed window's boundary) with its
covariance and used as the start and the a priori of the batch; if that fit fails, or
there is no usable prior, the fit starts from ``iod.circular_geo_iod`` without a priori.
A prior not older than the window's end (the other space's fit of the same window with the
node's ``method: both``, or a later window's) already holds this window's information: it
is the start only, never the a priori.

A priori weighting. The prior's GCRF covariance ``P`` is mapped to the window epoch by the
state transition matrix of the full force model (``stm.propagate_trajectory``, hybrid
elements, ``gap_step``) and then

    P_ap = apriori_scale * Phi P Phi^T + Q(dt),
    Q(dt) = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]]   (dt = window epoch - prior epoch)

* ``apriori_scale``: consecutive windows share nights (a window of N nights moves by one
  night, so N - 1 of the prior's N nights are fitted again). Their information must not be
  counted twice: dividing the prior's information by N (``apriori_scale = N``) leaves
  about one night's worth, that of the night that left the window.
* ``Q``: white-noise acceleration of power spectral density ``q`` (m^2/s^3; Bar-Shalom,
  Li & Kirubarajan, *Estimation with Applications to Tracking and Navigation*, Sec. 6.2.2)
  for what the force model misses, growing with the gap. The default 1e-13 m^2/s^3 is an
  unmodelled acceleration of ``sqrt(q / 1 day)`` ~ 1e-9 m/s^2 sustained over a day
  (0.5 % of TDRS 8's 2.4e-7 m/s^2 of solar radiation pressure): 15 m after a one-day gap,
  90 m after a week.
* C_r (with SRP): the gap is bridged with the C_r the prior was fitted with
  (``PriorEstimate.cr``; ``fit_setup.with_cr`` on a batch's shared force model, or
  ``WindowFitConfig.for_prior`` for a model of its own), and its uncertainty is added as
  a consider covariance ``sigma_cr^2 s s^T`` (``s = dx / dC_r`` at the window epoch;
  :func:`cr_uncertainty`: the prior's ``cr_sigma``, or the fits' C_r a priori sigma for a
  prior whose C_r is unknown).

Outcome. Whatever happens inside (batch, IOD, force model, propagation), the outcome is
a status (``batch.STATUS_*``), never an exception: an estimation error is the status of
the fit it stopped (``INSUFFICIENT_DATA``, ``DIVERGED``); any other exception is
``STATUS_INTERNAL_ERROR`` with its class and message. A converged fit's covariance is
judged by ``batch.judge_covariance`` (``STATUS_BAD_COVARIANCE``).

Time: epochs are :class:`Epoch`; durations are SI seconds; states GCRF (m, m/s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.forces import (
    DEFAULT_AREA,
    DEFAULT_CR,
    DEFAULT_FORCES,
    DEFAULT_MASS,
    ForceModel,
)
from geosync_propagator.core.timescales import Epoch

from .batch import (
    CR_STEP,
    STATUS_OK,
    BatchSettings,
    FitResult,
    fit_space,
)
from .fit_setup import with_cr
from .stm import SrpScaledForce, map_covariance, propagate_trajectory
from .tracking import TrackedObservation

__all__ = [
    "START_IOD",
    "START_PREVIOUS",
    "PriorEstimate",
    "WindowFitConfig",
    "WindowFitOutcome",
    "Bridged",
    "bridge_prior",
    "bridge_prior_with_cr",
    "cr_uncertainty",
    "failure_text",
    "gap_process_noise",
    "prior_gap",
]

START_PREVIOUS = "previous estimate"
START_IOD = "circular GEO IOD"
DAY_S = 86_400.0


@dataclass(frozen=True)
class PriorEstimate:
    """The latest converged estimate of one object.

    Attributes
    ----------
    epoch : Epoch
        Epoch of the state.
    cartesian : NDArray[np.float64]
        (6,) GCRF position (m) and velocity (m/s) at ``epoch``.
    covariance : NDArray[np.float64] | None
        (6, 6) covariance of ``cartesian`` (m^2, m^2/s, m^2/s^2), or None if unknown.
    method : str
        State space of the fit that produced it ("hybrid" or "cartesian").
    cr : float or None
        The SRP coefficient C_r the fit solved with the state (``BatchSettings.solve_cr``:
        with the force model's area and mass fixed it carries the object's area-to-mass
        ratio), dimensionless; None: the configured one (``WindowFitConfig.cr``). Whatever
        carries this estimate across a gap uses it (``fit_setup.with_cr``, in
        :func:`bridge_prior_with_cr` and the batches' ``FitProblem.cr``; or
        :meth:`WindowFitConfig.for_prior`).
    cr_sigma : float
        1-sigma of ``cr`` (>= 0; 0 with ``cr`` None): its consider covariance is added to
        the bridged prior (:func:`bridge_prior`, :func:`cr_uncertainty`).

    """

    epoch: Epoch
    cartesian: NDArray[np.float64]
    covariance: NDArray[np.float64] | None = None
    method: str = "hybrid"
    cr: float | None = None
    cr_sigma: float = 0.0

    def __post_init__(self) -> None:
        state = np.asarray(self.cartesian, dtype=float)
        if state.shape != (6,) or not np.all(np.isfinite(state)):
            raise ValueError(f"PriorEstimate.cartesian must be 6 finite values: {state!r}")
        if self.covariance is not None:
            cov = np.asarray(self.covariance, dtype=float)
            if cov.shape != (6, 6) or not np.all(np.isfinite(cov)):
                raise ValueError("PriorEstimate.covariance must be a finite 6x6 matrix")
        if self.cr is not None and not (np.isfinite(self.cr) and self.cr > 0.0):
            raise ValueError(f"PriorEstimate.cr must be finite and > 0: {self.cr!r}")
        if not (np.isfinite(self.cr_sigma) and self.cr_sigma >= 0.0) or (
                self.cr is None and self.cr_sigma):  # fmt: skip
            raise ValueError(f"PriorEstimate.cr_sigma must be >= 0 (0 without cr): "
                             f"{self.cr_sigma!r}")  # fmt: skip

    @classmethod
    def of_fit(cls, fit: FitResult, fitted_with: PriorEstimate | None = None,
               covariance: bool = True) -> PriorEstimate:
        """Return the estimate of ``fit``: its GCRF state, covariance and C_r.

        The C_r and its sigma the fit solved, when it solved a positive one; else (not
        solved, or a non-positive value, not physical) that of ``fitted_with``, the
        estimate whose C_r the fit's force model had (``WindowFitConfig.for_prior``), or
        the configured one (None). ``covariance`` False: without the covariance (a start,
        never an a priori).
        """
        cr, sigma = (fit.parameter("cr") if "cr" in fit.parameter_names
                     else (None, 0.0))  # fmt: skip
        if cr is None or not (np.isfinite(cr) and cr > 0.0 and np.isfinite(sigma)):
            cr, sigma = ((None, 0.0) if fitted_with is None
                         else (fitted_with.cr, fitted_with.cr_sigma))  # fmt: skip
        return cls(fit.epoch, fit.cartesian,
                   fit.covariance_cartesian if covariance else None, fit.method, cr,
                   sigma)  # fmt: skip


@dataclass(frozen=True)
class WindowFitConfig:
    """How windows are fitted (units in brackets; module docstring for the weighting).

    Attributes
    ----------
    forces : str
        ``ForceModel.from_spec`` spelling of the force model.
    mass, area, cr : float
        Spacecraft mass [kg], SRP area [m^2], reflectivity C_r, for ``srp``.
    settings : BatchSettings
        Batch options.
    max_prior_age : float
        [s] A prior whose gap (:attr:`WindowFitOutcome.gap`) exceeds this is not used: the
        window starts from the IOD. Default 30 days.
    acceleration_psd : float
        [m^2/s^3] ``q`` of the gap's process noise ``Q``. Default 1e-13.
    apriori_scale : float
        Factor (>= 1) on the propagated prior covariance; the node's ``nights_per_window``.
    gap_step : float
        [s] Fixed RK5 step of the propagation across the gap, in hybrid elements (600 s:
        5e-6 m in two days, ``PredictorConfig.step``).

    """

    forces: str = DEFAULT_FORCES
    mass: float = DEFAULT_MASS
    area: float = DEFAULT_AREA
    cr: float = DEFAULT_CR
    settings: BatchSettings = field(default_factory=BatchSettings)
    max_prior_age: float = 30.0 * DAY_S
    acceleration_psd: float = 1e-13
    apriori_scale: float = 2.0
    gap_step: float = 600.0

    def __post_init__(self) -> None:
        if not self.max_prior_age >= 0.0:
            raise ValueError(f"max_prior_age must be >= 0 s: {self.max_prior_age!r}")
        if not self.acceleration_psd >= 0.0:
            raise ValueError(f"acceleration_psd must be >= 0 m^2/s^3: {self.acceleration_psd!r}")
        if not self.apriori_scale >= 1.0:
            raise ValueError(f"apriori_scale must be >= 1: {self.apriori_scale!r}")
        if not self.gap_step > 0.0:
            raise ValueError(f"gap_step must be > 0 s: {self.gap_step!r}")

    def for_prior(self, prior: PriorEstimate | None) -> WindowFitConfig:
        """Return the configuration with the C_r ``prior`` was fitted with (self: none).

        What carries ``prior`` across a gap (the window fit, the maneuver tests, the burn's
        estimate) models the object's own SRP: a high area-to-mass object's solved C_r
        can be 80 times the configured one, an unmodelled 1.7e-5 m/s^2 (60 km in a day).
        """
        return self if prior is None or prior.cr is None else replace(self, cr=prior.cr)


@dataclass(frozen=True)
class WindowFitOutcome:
    """What ``window_batch.fit_window`` did.

    Attributes
    ----------
    status : int
        ``batch.STATUS_*`` (also ``STATUS_INTERNAL_ERROR``).
    message : str
        The fit's message, with why an earlier start failed; an exception's class and text.
    epoch : Epoch or None
        Epoch of the estimate: the window's epoch (``WindowJob.epoch``, a fixed window's
        boundary), else its last observation (None for an empty window).
    result : FitResult or None
        The fit reported (None when no fit ran to its end).
    initial_guess : str
        ``START_PREVIOUS`` or ``START_IOD`` (the start of ``result``); "" if none was made.
    apriori_weighted : bool
        The prior's propagated covariance was the a priori of ``result``.
    gap : float
        [s] From the prior's epoch to the first observation after it in the window (the
        window's start when windows do not overlap); NaN without a prior.
    seconds : float
        [s] Wall time of the whole call.
    force : ForceModel or None
        The force model fitted with (``epoch0`` = ``epoch``); None if it could not be built.

    """

    status: int
    message: str
    epoch: Epoch | None
    result: FitResult | None
    initial_guess: str
    apriori_weighted: bool
    gap: float
    seconds: float
    force: ForceModel | None

    @property
    def converged(self) -> bool:
        """True only for ``STATUS_OK``."""
        return self.status == STATUS_OK


def gap_process_noise(dt: float, psd: float) -> NDArray[np.float64]:
    """``Q(dt)`` (6, 6) of white-noise acceleration of PSD ``psd`` [m^2/s^3] over ``dt`` [s].

    GCRF position/velocity order; |dt| is used (a gap bridged backwards grows the same).
    """
    t = abs(dt)
    eye = np.eye(3)
    return psd * np.block([[t**3 / 3.0 * eye, t**2 / 2.0 * eye],
                           [t**2 / 2.0 * eye, t * eye]])  # fmt: skip


def prior_gap(prior: PriorEstimate, observations: Sequence[TrackedObservation]) -> float:
    """[s] Prior epoch to the first observation after it (the window end if none is)."""
    after = [o.epoch - prior.epoch for o in observations if o.epoch - prior.epoch > 0.0]
    return min(after) if after else observations[-1].epoch - prior.epoch


def bridge_prior(prior: PriorEstimate, space: str, force: ForceModel, config: WindowFitConfig
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Carry the prior across the gap to ``force.epoch0`` (module docstring).

    ``force`` with the prior's own C_r (``PriorEstimate.cr``, ``fit_setup.with_cr``; a
    force model of another C_r can be shared by priors of different C_r).

    Returns
    -------
    state : ndarray (6,)
        GCRF state (m, m/s) at ``force.epoch0``, propagated with ``force`` (of the prior's
        C_r) in hybrid elements (RK5, ``config.gap_step``).
    apriori_covariance : ndarray (6, 6) or None
        ``apriori_scale Phi P Phi^T + Q + sigma_cr^2 s s^T`` in the coordinates of
        ``batch.fit_space(space, force)`` at ``force.epoch0`` (``s``: the state's
        sensitivity to C_r, ``sigma_cr``: :func:`cr_uncertainty`, with SRP in ``force``);
        None when the prior has no covariance.

    Raises
    ------
    ElementError
        The prior is not a bound orbit (no hybrid elements).

    """
    bridged = bridge_prior_with_cr(prior, space, force, config)
    return bridged.state, bridged.covariance


class Bridged(NamedTuple):
    """:func:`bridge_prior` with the C_r part of its covariance (``bridge_prior_with_cr``)."""

    state: NDArray[np.float64]  # (6,) GCRF, m and m/s, at force.epoch0
    covariance: NDArray[np.float64] | None  # (6, 6) fit coordinates, with the C_r term
    cr_sensitivity: NDArray[np.float64] | None  # (6,) s = dx/dC_r, fit coordinates
    cr_sigma: float  # cr_uncertainty (0: no C_r term, s None)

    def cr_term(self, settings: BatchSettings) -> tuple[NDArray[np.float64], float] | None:
        """``(s, sigma_cr)`` for a test whose model solves C_r (``settings``), else None."""
        if self.cr_sensitivity is None or not settings.solve_cr:
            return None
        return self.cr_sensitivity, self.cr_sigma


def bridge_prior_with_cr(prior: PriorEstimate, space: str, force: ForceModel,
                         config: WindowFitConfig) -> Bridged:
    """:func:`bridge_prior`, also returning ``s`` and ``sigma_cr`` of its C_r term.

    What a test of new observations against the bridged prior needs when its model solves
    C_r too: the joint covariance of (state, C_r) is ``[[P, sigma^2 s], [sigma^2 s^T,
    sigma^2]]`` (``maneuver_detection.residual_statistic``).
    """
    force = with_cr(force, prior.cr)
    hybrid = fit_space("hybrid", force)
    t_prior = prior.epoch - force.epoch0
    y_prior = hybrid.from_cartesian(t_prior, prior.cartesian)
    trajectory = propagate_trajectory(hybrid, force, force.epoch0, y_prior, t_prior,
                                      min(t_prior, 0.0), max(t_prior, 0.0), stm="full",
                                      step=config.gap_step)  # fmt: skip
    x = trajectory.state_at(0.0)[0]
    if prior.covariance is None:
        return Bridged(x, None, None, 0.0)
    p_x = _bridged_covariance(prior, hybrid, trajectory, t_prior, x, config)
    jacobian = fit_space(space, force).state_jacobian(0.0, x)
    sigma = cr_uncertainty(prior, config)
    if not (sigma > 0.0 and getattr(force, "srp", False)):
        return Bridged(x, map_covariance(jacobian, p_x), None, 0.0)
    s = _cr_sensitivity(hybrid, force, y_prior, t_prior, x, config)
    p_x = p_x + sigma**2 * np.outer(s, s)
    return Bridged(x, map_covariance(jacobian, p_x), jacobian @ s, sigma)


def cr_uncertainty(prior: PriorEstimate, config: WindowFitConfig) -> float:
    """1-sigma of the C_r ``prior`` is carried with (dimensionless; 0: none).

    The prior's own ``cr_sigma`` when it carries the C_r it was fitted with. A prior
    without one (a catalogue entry, an initiation) while the fits solve C_r
    (``BatchSettings.solve_cr``): the object's C_r is unknown, so it gets the fits' own a
    priori sigma (``cr_sigma``; none given: 0) around the configured one. Its consider
    covariance then projects the SRP signature out of what is tested against it: a high
    area-to-mass object's first night is not a burn merely because its A/m differs.
    """
    if prior.cr is not None:
        return prior.cr_sigma
    settings = config.settings
    return float(settings.cr_sigma) if settings.solve_cr and settings.cr_sigma else 0.0


def _bridged_covariance(prior: PriorEstimate, hybrid, trajectory, t_prior: float,
                        x: NDArray[np.float64], config: WindowFitConfig
                        ) -> NDArray[np.float64]:  # fmt: skip
    """``apriori_scale Phi P Phi^T + Q`` (GCRF, 6x6) at ``epoch0`` (module docstring)."""
    p_hybrid = map_covariance(hybrid.state_jacobian(t_prior, prior.cartesian), prior.covariance)
    phi = trajectory.stm_at(0.0)[0]
    y = hybrid.from_cartesian(0.0, x)
    p_x = map_covariance(hybrid.cartesian_jacobian(0.0, y), map_covariance(phi, p_hybrid))
    return config.apriori_scale * p_x + gap_process_noise(t_prior, config.acceleration_psd)


def _cr_sensitivity(hybrid, force: ForceModel, y_prior: NDArray[np.float64], t_prior: float,
                    x: NDArray[np.float64], config: WindowFitConfig) -> NDArray[np.float64]:
    """``s = dx(epoch0) / dC_r`` (GCRF, m and m/s per unit C_r) of the bridged state.

    By a forward difference of ``CR_STEP`` (SRP is linear in C_r,
    so the difference's truncation is second order in the small SRP displacement: as for
    the fits' C_r column, ``batch``). The correlation of C_r with the state at the prior's
    epoch is not kept (``PriorEstimate`` holds the state's marginal covariance).
    """
    shifted = propagate_trajectory(hybrid, SrpScaledForce(force, float(force.cr) + CR_STEP),
                                   force.epoch0, y_prior, t_prior, min(t_prior, 0.0),
                                   max(t_prior, 0.0), stm="two-body",
                                   step=config.gap_step)  # fmt: skip
    return (shifted.state_at(0.0)[0] - x) / CR_STEP


def failure_text(name: str, error: Exception | FitResult) -> str:
    """Say why the fit from start ``name`` failed (a fit's status, or an exception)."""
    if isinstance(error, FitResult):
        return f"fit from {name} {error.status_name}: {error.message}"
    return f"fit from {name} failed: {error}"
