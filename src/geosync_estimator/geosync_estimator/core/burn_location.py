"""Locating a detected burn inside its night: where pre-burn data end and post-burn data begin.

``maneuver_detection`` tests a new night against the prior and, on a detection, the restart
assumed the burn fell in the gap before the night. Stationkeeping burns are planned at fixed
times of day and north-south burns at the orbit's node, so with a network (or a long
night) they often fall inside an observed night: the night then holds pre-burn tracklets
that the restart would fit with the post-burn ones (an orbit of neither side), and the
reported burn interval (the gap before the night) would miss the burn.

:func:`locate_burns` finds the boundary. A candidate boundary ``k`` is the index of the
night's first post-burn observation (time order): ``k = 0`` (the burn before the night) and
every break between two consecutive observations more than ``boundary_gap`` apart (between
tracklets). For each candidate the hypothesis "the burn lies in the break before
observation k" gives

    S(k) = chi2_pre(k) + chi2_post(k) + d2_join(k),

* ``chi2_pre(k) = r^T (I + D P_c D^T)^-1 r`` over the observations before ``k`` at the prior
  bridged to ``t_c`` (``maneuver_detection.residual_statistic``, the detection's residual
  test restricted to them): chi-square(2 k) when they are pre-burn;
* ``chi2_post(k)``: the residual chi-square of a fit of the observations from ``k`` on alone
  (no a priori; ``fit_consistency.residual_chi2``): chi-square(2 (N - k) - p) when they are
  post-burn (``p``: the fit's parameters);
* ``d2_join(k)``: the position continuity of an impulsive burn in that break
  (``maneuver_estimation.continuity_statistic``): the least Mahalanobis distance, over burn
  epochs in the break (for ``k = 0``: from the prior's epoch to the night), between the
  positions of the pre-burn estimate (the fit of the observations before ``k`` with the
  bridged prior as a priori; for ``k = 0`` the prior) and of the post fit. To first order
  it is what one fit of the whole night -- the pre-burn orbit, and after the break that
  orbit plus an impulsive dv solve-for -- costs over the two separate fits: chi-square(3)
  at the true epoch (``CONTINUITY_DOF``), at most that minimised over the break.

Why the third term: a free post fit (6 parameters) bends through a pre-burn tracklet next
to the break almost for free, which moved small burns a tracklet or a night early (session
7: 2 of the weeks-long benchmark's 4 false alarms and 2 of its misses); joined to the
pre-burn orbit at the wrong break, the post-burn orbit must bend by the burn's
displacement over the time between the breaks (a 0.2 m/s in-track burn: ~700 m after 1 h).

Under its own hypothesis every ``S(k)`` is chi-square(2 N - p + 3) (``BurnLocation.dof``):
the same distribution for all ``k`` (the minimum over a long break, e.g. the gap before the
night, is up to about one degree of freedom lower), so the ``S`` compare the hypotheses
directly (-2 ln of the profile likelihood of the boundary, up to one constant). A **tail**
-- the part from a break spanning less than ``min_post_span``, too short to be fitted alone
(one or two tracklets of a few minutes do not fix a GEO orbit) -- is not fitted: its
``chi2_post`` is taken as its expectation ``max(2 m - p, 0)`` (m: its observations; exact
when ``2 m <= p``, the tail then fitted exactly) and its ``d2_join`` as its expectation 3,
so that a burn in the night's last hour is still located, not moved to the last break that
can be fitted. The boundary ``best`` minimises ``S``; the plausible ones are
those with ``S <= S(best) + chi2.ppf(0.99, 1)`` (the 99 % likelihood interval of one
parameter, as ``maneuver_estimation``'s epoch window), ``earliest`` and ``latest`` the first
and last of them. The burn then lies after observation ``earliest - 1`` (or in the gap before
the night when ``earliest`` is 0) and before observation ``latest``: the observations from
``latest`` on are post-burn (the restart's), those before ``earliest`` pre-burn, the ones in
between are in neither fit.

Every hypothesis counts every observation of the night, and the location's fits do not edit:
the night's own fit (``ManeuverAssessment.post_fit``) must not choose them, because its
k-sigma editing removes exactly a short post-burn tail (up to 20 % of the night) as outliers.
Linearisation: ``chi2_pre`` is first order in the prior's
uncertainty (hundreds of metres against a GEO range of ~38,000 km: second-order terms are
below 1e-5 of the residuals); the post fits are full Gauss-Newton fits from the bridged
prior. A candidate whose post or pre fit fails or does not converge, or whose continuity
cannot be evaluated, is not a hypothesis (reported in ``BurnLocation.failed``); ``k = 0``
always is one (else the night cannot be located). Cost: two fits per candidate (its post
and its pre fit, each batch in lock-step) and two propagations with the full STM across
its break.

Outputs besides the boundary: ``post_fit``, the fit from ``latest`` (the restart's start and
post-burn estimate; None when ``latest`` starts a tail: the night has no post-burn part
that fixes an orbit, and the restart waits for the next night), and ``pre_fit``, a fit of
the observations before ``earliest`` with the bridged prior as its a priori (the pre-burn
estimate updated with the night's pre-burn part, for the burn's estimate), both hybrid at
``t_c`` (``pre_fit`` is the pre fit of ``earliest``).

Time: epochs are :class:`Epoch`; durations SI seconds; states GCRF (m, m/s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from geosync_propagator.core.elements import ElementError
from geosync_propagator.core.timescales import Epoch

from .batch import STATUS_OK, FitResult
from .catalogue_fit import LOCK_STEP_MIN, FitProblem, fit_batch_many_with_starts
from .fit_consistency import residual_chi2
from .fit_setup import EstimationError, with_cr
from .maneuver_detection import (
    DetectionConfig,
    NightProblem,
    by_common_epoch,
    night_force,
    residual_statistic,
)
from .maneuver_estimation import continuity_statistic
from .optimiser import Evaluation
from .window_fit import PriorEstimate, bridge_prior_with_cr

__all__ = ["BurnLocation", "LocationConfig", "locate_burns"]

#: S above its minimum bounding the plausible boundaries (99 %, one parameter).
PLAUSIBLE_S = float(chi2.ppf(0.99, 1))
#: Degrees of freedom of the continuity term (the position at the burn: module docstring).
CONTINUITY_DOF = 3


@dataclass(frozen=True)
class LocationConfig:
    """Which breaks of a night are candidate boundaries (module docstring).

    Attributes
    ----------
    boundary_gap : float
        [s] Least interval between consecutive observations that is a break between
        tracklets (longer than a tracklet's cadence, shorter than a scan's revisit).
    min_post_span : float
        [s] Least span of the observations from a boundary on that is fitted alone (a
        shorter part is a tail: module docstring).
    min_restart_span : float
        [s] Least span of a located post-burn part whose fit restarts the track at once
        (where a restart is chosen: the post-burn test's detections). A shorter one-arc
        fit predicts the next night too poorly to associate it inside a co-located cluster
        (measured: a 1.5 h arc handed its object's tracklets to a neighbour 0.05 deg away),
        so the track awaits its next night, predicted from the pre-burn estimate.

    """

    boundary_gap: float = 300.0
    min_post_span: float = 3600.0
    min_restart_span: float = 4.0 * 3600.0

    def __post_init__(self) -> None:
        if not self.boundary_gap > 0.0:
            raise ValueError(f"boundary_gap must be > 0 s: {self.boundary_gap!r}")
        if not self.min_post_span >= 0.0:
            raise ValueError(f"min_post_span must be >= 0 s: {self.min_post_span!r}")
        if not self.min_restart_span >= 0.0:
            raise ValueError(f"min_restart_span must be >= 0 s: {self.min_restart_span!r}")


@dataclass(frozen=True)
class BurnLocation:
    """Where a detected night's burn lies (module docstring); indices into the night.

    Attributes
    ----------
    best, earliest, latest : int
        The boundary minimising ``S``, the first and the last plausible one.
    boundaries : ndarray (M,) of int
        The candidate boundaries that were hypotheses (ascending; 0 first; tails last).
    statistic : ndarray (M,)
        ``S`` of each (dimensionless), with ``dof`` degrees of freedom.
    dof : int
        ``2 N - p + CONTINUITY_DOF`` (N: the observations counted).
    failed : tuple of (int, str)
        Candidates left out and why (their post or pre fit failed or did not converge, or
        their continuity could not be evaluated).
    post_fit : FitResult or None
        The fit of the observations from ``latest`` on (converged), hybrid at ``t_c``; None
        when ``latest`` starts a tail.
    pre_fit : FitResult or None
        The fit of the observations before ``earliest`` with the bridged prior as a priori
        (None when ``earliest`` is 0 or that fit did not converge).
    continuity : ndarray (M,) or None
        The continuity term of each boundary's ``S`` (dimensionless; a tail's: its
        expectation ``CONTINUITY_DOF``).

    """

    best: int
    earliest: int
    latest: int
    boundaries: NDArray[np.intp]
    statistic: NDArray[np.float64]
    dof: int
    failed: tuple[tuple[int, str], ...]
    post_fit: FitResult | None
    pre_fit: FitResult | None = field(default=None)
    continuity: NDArray[np.float64] | None = field(default=None)

    def pre_estimate(self, prior: PriorEstimate) -> PriorEstimate:
        """Return the pre-burn estimate: ``pre_fit`` as a PriorEstimate, else ``prior`` itself."""
        fit = self.pre_fit
        if fit is None:
            return prior
        return PriorEstimate.of_fit(fit, prior)


def candidate_boundaries(epochs: Sequence[Epoch], config: LocationConfig
                         ) -> tuple[list[int], list[int]]:  # fmt: skip
    """Return the candidate boundaries of ``epochs`` (time-ordered): fitted ones, tails.

    Fitted: 0 and the breaks whose later part spans ``min_post_span`` or more; tails: the
    later breaks (module docstring).
    """
    breaks = [k for k in range(1, len(epochs)) if epochs[k] - epochs[k - 1] > config.boundary_gap]
    fitted = [k for k in breaks if epochs[-1] - epochs[k] >= config.min_post_span]
    return [0, *fitted], breaks[len(fitted):]


def _check_order(problem: NightProblem) -> None:
    """Raise ValueError unless the night's observations are in time order."""
    epochs = problem.observations.epochs
    if any(b - a < 0.0 for a, b in zip(epochs, epochs[1:], strict=False)):
        raise ValueError("the night's observations must be in time order")


def locate_burns(problems: Sequence[NightProblem], config: DetectionConfig,
                 location: LocationConfig | None = None, *,
                 lock_step_min: int = LOCK_STEP_MIN) -> list[BurnLocation | Exception]:
    """Locate the burn in each detected night (``NightProblem``: prior, night, ``t_c``).

    The nights sharing ``t_c`` are fitted in one lock-step batch. Never raises for one
    night: its answer is then the error (ValueError for a night out of time order or a
    prior that cannot be tested, ElementError from the bridge; an EstimationError when not
    even ``k = 0`` could be fitted).
    """
    location = location or LocationConfig()
    return by_common_epoch(problems, lambda group: _locate_batch(group, config, location,
                                                                 lock_step_min), _check_order)


@dataclass
class _Night:
    """One night's hypotheses while its batch is fitted."""

    problem: NightProblem
    x_c: NDArray[np.float64]  # bridged prior, GCRF at t_c
    p_c: NDArray[np.float64]  # its hybrid covariance
    cr: tuple[NDArray[np.float64], float] | None  # its C_r term (residual_statistic's cr)
    boundaries: list[int]  # candidate k fitted
    tails: list[int]  # candidate k not fitted (tails)
    first: int  # index of its first post fit in the batch's post fits
    first_pre: int  # index of its first pre fit in the batch's pre fits

    @property
    def later(self) -> list[int]:
        """The candidates after the night's start (each has a pre fit), in order."""
        return [k for k in self.boundaries + self.tails if k]


def _locate_batch(problems: list[NightProblem],
                  config: DetectionConfig, location: LocationConfig,
                  lock_step_min: int) -> list[BurnLocation | Exception]:
    """:func:`locate_burns` of nights sharing ``t_c`` (checked)."""
    epoch = problems[0].common_epoch()
    window = replace(config.window, apriori_scale=1.0)
    force = night_force(epoch, problems, window)  # each night with its prior's C_r
    settings = replace(window.settings, k_sigma=None)
    out: list[BurnLocation | Exception | None] = [None] * len(problems)
    nights: dict[int, _Night] = {}
    posts: list[FitProblem] = []
    pres: list[FitProblem] = []
    for i, problem in enumerate(problems):
        try:
            bridged = bridge_prior_with_cr(problem.prior, "hybrid", force, window)
        except ElementError as error:
            out[i] = error
            continue
        obs, x_c = problem.observations, bridged.state
        boundaries, tails = candidate_boundaries(obs.epochs, location)
        nights[i] = _Night(problem, x_c, bridged.covariance, bridged.cr_term(settings),
                           boundaries, tails, len(posts), len(pres))  # type: ignore[arg-type]
        posts += [FitProblem(obs.subset(np.arange(k, len(obs))), x_c, cr=problem.prior.cr)
                  for k in boundaries]
        pres += [FitProblem(obs.subset(np.arange(k)), x_c, bridged.covariance, x_c,
                            problem.prior.cr) for k in nights[i].later]
    post_fits = fit_batch_many_with_starts(posts, "hybrid", force, epoch, settings,
                                           lock_step_min=lock_step_min)  # fmt: skip
    pre_fits = [fit for fit, _ in fit_batch_many_with_starts(pres, "hybrid", force, epoch,
                                                             settings,
                                                             lock_step_min=lock_step_min)]
    for i, night in nights.items():
        mine = post_fits[night.first:night.first + len(night.boundaries)]
        before = dict(zip(night.later, pre_fits[night.first_pre:], strict=False))
        out[i] = _hypotheses(night, mine, before, with_cr(force, night.problem.prior.cr),
                             window.gap_step)
    return out  # type: ignore[return-value]


def _converged(fit: FitResult | EstimationError) -> FitResult | None:
    return fit if isinstance(fit, FitResult) and fit.status == STATUS_OK else None


def _why(fit: FitResult | EstimationError) -> str:
    return str(fit) if isinstance(fit, EstimationError) else fit.status_name


def _hypotheses(night: _Night, answers: list[tuple[FitResult | EstimationError,
                                                   Evaluation | Exception | None]],
                pre_fits: dict[int, FitResult | EstimationError], force, step: float,
                ) -> BurnLocation | Exception:  # fmt: skip
    """``S`` of each candidate of ``night`` from its post and pre fits (module docstring)."""
    full, start = answers[0]
    if not isinstance(start, Evaluation):  # the bridged prior cannot be evaluated
        return start if isinstance(start, Exception) else full  # type: ignore[return-value]
    problem = night.problem
    epochs, n = problem.observations.epochs, len(problem.observations)
    if _converged(full) is None:
        return EstimationError(f"the night's fit (the burn before the night) failed: "
                               f"{_why(full)}", n)  # fmt: skip
    dof = residual_chi2(full)[1]  # 2 n - p: the same under every hypothesis
    ks, s, joins, failed, fits = [], [], [], [], []
    for k, (fit, _) in zip(night.boundaries, answers, strict=True):
        pre = problem.prior if k == 0 else _converged(pre_fits[k])
        if _converged(fit) is None or pre is None:
            failed.append((k, _why(fit) if _converged(fit) is None
                           else f"the pre-burn fit: {_why(pre_fits[k])}"))
            continue
        if k:
            pre = PriorEstimate.of_fit(pre, problem.prior)
        try:
            join = continuity_statistic(pre, PriorEstimate.of_fit(fit, problem.prior), force,
                                        epochs[k - 1] if k else problem.prior.epoch,
                                        epochs[k], step)[1]  # fmt: skip
        except (ElementError, ValueError) as error:
            if not k:
                return error
            failed.append((k, f"the continuity at the break: {error}"))
            continue
        ks.append(k)
        s.append(residual_chi2(fit)[0] + join)
        joins.append(join)
        fits.append(fit)
    for k in night.tails:  # chi2_post and the continuity: their expectations (docstring)
        ks.append(k)
        s.append(max(dof - 2 * k, 0) + CONTINUITY_DOF)
        joins.append(float(CONTINUITY_DOF))
        fits.append(None)
    pre_k = np.arange(n)
    stat = np.array([value + (residual_statistic(start, night.p_c, pre_k < k, night.cr)
                              if k else 0.0) for k, value in zip(ks, s, strict=True)])
    best = int(np.argmin(stat))
    plausible = np.flatnonzero(stat <= stat[best] + PLAUSIBLE_S)
    lo, hi = int(plausible[0]), int(plausible[-1])
    pre_fit = _converged(pre_fits[ks[lo]]) if ks[lo] else None
    return BurnLocation(ks[best], ks[lo], ks[hi], np.array(ks, dtype=np.intp), stat,
                        dof + CONTINUITY_DOF, tuple(failed), fits[hi], pre_fit,
                        np.array(joins))
