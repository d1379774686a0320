"""Maneuver detection: a new night of a known object against its previous converged estimate.

:func:`assess_night` runs two tests of the hypothesis "no burn since the prior" (the prior:
the object's last converged estimate, GCRF state and covariance at its epoch, a
``window_fit.PriorEstimate``). Everything is evaluated at the common epoch ``t_c``: the
estimate epoch of the object's window (a fixed window's boundary, shared by the batch; in
silence mode the new night's last observation, the default). :func:`assess_nights` tests
many nights, those sharing ``t_c`` in one lock-step batch:

a. **Residual chi-square.** The prior is carried to ``t_c`` with the full-force STM and the
   white-noise-acceleration process noise of the gap (``window_fit.bridge_prior`` with
   ``apriori_scale`` 1: the prior's information is not re-used here), giving
   ``P_c = Phi P Phi^T + Q(dt)`` in hybrid elements. The night's residuals ``r`` (N, 2,
   over their sigmas) and design matrix ``D`` (over sigmas) at that state give

       chi2_r = r^T (I + D P_c D^T)^-1 r,   dof = 2 N,

   chi-square with 2 N dof without a burn, to first order (the mapped prior covariance plus
   the unit measurement noise). A burn of 5 cm/s in-track moves the object ~3 dv t = 13 km
   along-track after a day (Clohessy-Wiltshire secular term), some 70 arcsec at GEO range.

   The N observations are those the night's own fit (test b) RETAINED after its k-sigma
   editing (all of them if that fit raised or did not converge). Trade-off: a single wrong
   tracklet in an otherwise good night (another object handed over by the association)
   would otherwise fire the test through residuals the night's fit rejects; on the other
   hand a burn cannot hide by being edited. A burn displaces EVERY observation of the night
   coherently from the prior's prediction (one new orbit), and the night fit has no a
   priori: it absorbs the displacement in its state, so its residuals stay at the noise
   level and its editing (relative to the night's own orbit, capped at a fraction of the
   night) keeps the observations; the retained ones still carry the full displacement
   relative to the prior. Editing can remove only a minority that disagrees with the rest
   of the night, never the burn, which is the whole night.
b. **Hybrid elements before and after.** The new night is fitted alone (``fit_batch``, no
   a priori, started from the bridged prior), at ``t_c``. The difference of the two
   estimates of the same propagated state, ``dy = y_post - y_pre(t_c)``, is tested per
   element group with the Mahalanobis distance weighted by ``P_c + P_post`` (the two
   estimates come from disjoint observations: independent). The natural dynamics (drift,
   libration, precession, luni-solar and SRP terms) is in the propagation of the prior, so
   what remains without a burn is the two fits' noise and the force-model error; the latter
   is the process noise ``Q(dt)`` already in ``P_c`` (``WindowFitConfig.acceleration_psd``,
   default 1e-13 m^2/s^3: an unmodelled 1e-9 m/s^2, 15 m after a day). Groups (2 dof each):
   east-west ``(lambda, delta_a)`` (longitude and drift rate: tangential burns), north-south
   ``(q1, q2)`` (inclination vector: cross-track burns), eccentricity ``(ex, ey)``.

Gates: the false-alarm budget ``false_alarm_probability`` per object-night (default 1e-4,
ten times below the goal of 1 per 1,000 object-nights, so that model mismatch of the
chi-square tails has room) is shared Bonferroni-style among the four tests (one residual,
three groups): each gated at ``chi2.isf(p / 4, dof)``; the union's false-alarm probability
is then at most ``p``.

Time: epochs are :class:`Epoch`, durations SI seconds; states GCRF (m, m/s).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from geosync_propagator.core.elements import DELTA_A, EX, EY, INC1, INC2, LAMBDA, ElementError
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.timescales import Epoch

from .batch import STATUS_OK, FitResult, fit_space, force_cache_size
from .catalogue_fit import LOCK_STEP_MIN, FitProblem, fit_batch_many_with_starts
from .fit_setup import EstimationError
from .measurements import Observations
from .optimiser import Evaluation
from .residuals import FLAG_OK
from .window_fit import Bridged, PriorEstimate, WindowFitConfig, bridge_prior_with_cr

__all__ = [
    "ECCENTRICITY",
    "EAST_WEST",
    "ELEMENT_GROUPS",
    "NORTH_SOUTH",
    "DetectionConfig",
    "ManeuverAssessment",
    "NightProblem",
    "assess_night",
    "assess_nights",
    "by_common_epoch",
    "element_statistics",
    "night_force",
    "residual_statistic",
]

EAST_WEST = "EAST_WEST"
NORTH_SOUTH = "NORTH_SOUTH"
ECCENTRICITY = "ECCENTRICITY"
#: Hybrid element indices of each group (``elements`` order), the ManeuverEvent.msg order.
ELEMENT_GROUPS: dict[str, tuple[int, int]] = {
    EAST_WEST: (LAMBDA, DELTA_A),
    NORTH_SOUTH: (INC1, INC2),
    ECCENTRICITY: (EX, EY),
}
N_TESTS = 1 + len(ELEMENT_GROUPS)


@dataclass(frozen=True)
class DetectionConfig:
    """How nights are tested (module docstring).

    Attributes
    ----------
    false_alarm_probability : float
        Budget per object-night (dimensionless, (0, 1)), shared by the four tests.
    window : WindowFitConfig
        Force model, batch settings and process noise (``acceleration_psd``, m^2/s^3) of
        the prior's bridge and of the new night's fit (its ``apriori_scale`` is not used).

    """

    false_alarm_probability: float = 1e-4
    window: WindowFitConfig = field(default_factory=WindowFitConfig)

    def __post_init__(self) -> None:
        if not 0.0 < self.false_alarm_probability < 1.0:
            raise ValueError("false_alarm_probability must be in (0, 1): "
                             f"{self.false_alarm_probability!r}")  # fmt: skip

    @property
    def test_probability(self) -> float:
        """The false-alarm probability of each of the four tests (Bonferroni share)."""
        return self.false_alarm_probability / N_TESTS


@dataclass(frozen=True)
class ManeuverAssessment:
    """What :func:`assess_night` found (ManeuverEvent.msg's detection fields).

    Attributes
    ----------
    detected : bool
        A gate was exceeded.
    epoch : Epoch
        The common epoch ``t_c`` (the night's last observation).
    residual_chi2, residual_gate : float
        Test a (dimensionless) and its gate; ``residual_dof`` = 2 N (N: the observations
        the night's fit retained, else all).
    element_chi2 : ndarray (3,)
        Test b per group, ``ELEMENT_GROUPS`` order (NaN when the night's fit failed).
    element_gate : float
        Gate of each group (2 dof).
    element_group : str
        The group with the largest ``element_chi2 / element_gate`` ("" without a fit).
    false_alarm_probability : float
        The budget the gates were set for.
    prior_state, prior_covariance : ndarray (6,), (6, 6)
        The prior carried to ``epoch``: GCRF state (m, m/s); hybrid covariance with Q.
    post_fit : FitResult or None
        The night's own fit (None if it raised); its status says whether it converged.
    message : str
        Why test b is missing, else "".

    """

    detected: bool
    epoch: Epoch
    residual_chi2: float
    residual_dof: int
    residual_gate: float
    element_chi2: NDArray[np.float64]
    element_gate: float
    element_group: str
    false_alarm_probability: float
    prior_state: NDArray[np.float64]
    prior_covariance: NDArray[np.float64]
    post_fit: FitResult | None
    message: str = ""


def residual_statistic(start: Evaluation, covariance: NDArray[np.float64],
                       used: NDArray[np.bool_] | None = None,
                       cr: tuple[NDArray[np.float64], float] | None = None) -> float:
    """Test a: ``r^T (I + D P D^T)^-1 r`` at the bridged prior (module docstring).

    ``start`` is the evaluation of the night at that state (the night fit's first one),
    ``covariance`` (6, 6) the state's in the fit's coordinates at its epoch; ``used`` (N,)
    selects the observations in the statistic (default: all). ``cr`` ``(s, sigma)``: the
    C_r term of the bridged prior (``window_fit.Bridged.cr_term``) when the night's model
    solves C_r (its design's last column): ``D`` and ``P`` are then those of (state, C_r),
    ``P = [[P_x, sigma^2 s], [sigma^2 s^T, sigma^2]]``, so an unknown C_r moves the
    prediction over the night as well as at ``t_c`` (a 2 m^2/kg object's SRP, 9e-6 m/s^2,
    bends a night's 8 h arc by ~4 km).
    """
    keep = slice(None) if used is None else used
    r = start.normalised[keep].reshape(-1)
    d = start.design[keep, :, :6].reshape(r.size, 6)
    p = covariance
    if cr is not None:
        sens, sigma = cr
        d = np.hstack([d, start.design[keep, :, -1].reshape(r.size, 1)])
        cross = sigma**2 * sens[:, None]
        p = np.block([[covariance, cross], [cross.T, np.array([[sigma**2]])]])
    s = np.eye(r.size) + d @ p @ d.T
    return float(r @ np.linalg.solve(s, r))


def element_statistics(space, t: float, prior_state: NDArray[np.float64],
                       prior_covariance: NDArray[np.float64], post: FitResult
                       ) -> NDArray[np.float64]:  # fmt: skip
    """Test b: per-group Mahalanobis distance of ``post`` from the prior (both at ``t``).

    ``space`` is the hybrid state space, ``prior_covariance`` hybrid (6, 6), ``post`` a
    hybrid fit at ``t`` (s since the space's epoch).
    """
    dy = space.difference(post.state, space.from_cartesian(t, prior_state))
    s = prior_covariance + post.covariance_hybrid
    return np.array([float(dy[list(g)] @ np.linalg.solve(s[np.ix_(g, g)], dy[list(g)]))
                     for g in ELEMENT_GROUPS.values()])  # fmt: skip


@dataclass(frozen=True)
class NightProblem:
    """One object-night to test (:func:`assess_nights`).

    Attributes
    ----------
    prior : PriorEstimate
        The previous converged estimate, with a covariance, older than every observation.
    observations : Observations
        The new night of the object (only it: never the prior's nights).
    epoch : Epoch or None
        The common epoch ``t_c`` (the window's estimate epoch); None: the night's last
        observation.

    """

    prior: PriorEstimate
    observations: Observations
    epoch: Epoch | None = None

    def common_epoch(self) -> Epoch:
        """``t_c``: ``epoch``, else the night's last observation."""
        if self.epoch is not None:
            return self.epoch
        return max(self.observations.epochs, key=lambda e: e - self.prior.epoch)

    def check(self) -> None:
        """Raise ValueError for a prior without covariance or not older than the night."""
        if self.prior.covariance is None:
            raise ValueError("the prior needs a covariance to be tested against")
        if not min(e - self.prior.epoch for e in self.observations.epochs) > 0.0:
            raise ValueError("the prior's epoch must precede every observation of the night")
        if self.common_epoch() - max(self.observations.epochs,
                                     key=lambda e: e - self.prior.epoch) < 0.0:  # fmt: skip
            raise ValueError("the common epoch must not precede the night's last observation")


def assess_night(
    prior: PriorEstimate, observations: Observations, config: DetectionConfig | None = None,
    epoch: Epoch | None = None,
) -> ManeuverAssessment:
    """Test the new night ``observations`` of one object against its ``prior``.

    :func:`assess_nights` of this one night, raising its error.

    Parameters
    ----------
    prior : PriorEstimate
        The previous converged estimate (GCRF state and covariance at its epoch; the
        covariance is required). Its epoch must precede the night's first observation.
    observations : Observations
        The new night of the object (only it: never the prior's nights).
    config : DetectionConfig, optional
        Gates, force model, settings.
    epoch : Epoch, optional
        The common epoch ``t_c`` (default: the night's last observation; not earlier).

    Raises
    ------
    ValueError
        The prior has no covariance, or is not older than the night.
    ElementError, EstimationError
        The prior is not a bound prograde orbit; too few observations for a fit.

    """
    (answer,) = assess_nights([NightProblem(prior, observations, epoch)], config)
    if isinstance(answer, Exception):
        raise answer
    return answer


def assess_nights(problems: Sequence[NightProblem], config: DetectionConfig | None = None,
                  *, lock_step_min: int = LOCK_STEP_MIN
                  ) -> list[ManeuverAssessment | Exception]:  # fmt: skip
    """Test many object-nights; the nights sharing ``t_c`` as one lock-step batch.

    Per batch: one force model (``epoch0 = t_c``, its cache covering the longest night and
    the longest gap), each prior bridged with it with its own C_r (``PriorEstimate.cr``),
    and the nights' own fits in lock-step, each with its prior's C_r
    (``catalogue_fit.fit_batch_many_with_starts``), whose first evaluations (at the bridged
    priors) give the residual statistics. Each answer equals :func:`assess_night` of the
    same night to round-off (``fit_batch_many``'s bound).

    Returns
    -------
    list of ManeuverAssessment or Exception
        In order: the assessment, or what :func:`assess_night` would raise (ValueError,
        ElementError, EstimationError).

    """
    config = config or DetectionConfig()
    return by_common_epoch(problems, lambda group: _assess_batch(group, config, lock_step_min))


def by_common_epoch(problems: Sequence[NightProblem], batch: Callable[[list[NightProblem]], list],
                    check: Callable[[NightProblem], None] | None = None) -> list:
    """Answer each problem by ``batch`` of the problems sharing its ``t_c``, in order.

    Whatever their priors' C_r (``PriorEstimate.cr``): a batch has one force model, and
    each problem is bridged and fitted with its own C_r (``catalogue_fit.FitProblem.cr``).

    A problem whose ``NightProblem.check`` (then ``check``, if given) raises ValueError is
    answered by that error and left out of the batches.
    """
    out: list = [None] * len(problems)
    groups: dict[tuple[float, ...], list[int]] = {}
    for k, problem in enumerate(problems):
        try:
            problem.check()
            if check is not None:
                check(problem)
        except ValueError as error:
            out[k] = error
            continue
        key = problem.common_epoch().tt_jd()
        groups.setdefault(key, []).append(k)
    for indices in groups.values():
        for k, answer in zip(indices, batch([problems[k] for k in indices]), strict=True):
            out[k] = answer
    return out


def night_force(epoch: Epoch, problems: Sequence[NightProblem], window: WindowFitConfig
                ) -> ForceModel:  # fmt: skip
    """Return the force model of a batch of nights sharing ``t_c`` = ``epoch`` (``epoch0``).

    Its cache covers the longest night (back from ``t_c``) and the longest gap to a prior.
    """
    spans = [epoch - min(p.observations.epochs, key=lambda e: e - epoch) for p in problems]
    gaps = [epoch - p.prior.epoch for p in problems]
    return ForceModel.from_spec(
        epoch, window.forces, mass=window.mass, area=window.area, cr=window.cr,
        cache_size=force_cache_size(max(spans)) + force_cache_size(max(gaps),
                                                                   window.gap_step))  # fmt: skip


def _assess_batch(problems: list[NightProblem], config: DetectionConfig,
                  lock_step_min: int) -> list[ManeuverAssessment | Exception]:
    """:func:`assess_nights` of nights sharing ``t_c`` (checked)."""
    epoch = problems[0].common_epoch()
    window = replace(config.window, apriori_scale=1.0)
    force = night_force(epoch, problems, window)
    out: list[ManeuverAssessment | Exception | None] = [None] * len(problems)
    bridged: dict[int, Bridged] = {}
    for k, problem in enumerate(problems):
        try:
            bridged[k] = bridge_prior_with_cr(problem.prior, "hybrid", force, window)
        except (ElementError, EstimationError) as error:
            out[k] = error
    ks = list(bridged)
    fits = fit_batch_many_with_starts(
        [FitProblem(problems[k].observations, bridged[k].state, cr=problems[k].prior.cr)
         for k in ks], "hybrid", force, epoch, window.settings,
        lock_step_min=lock_step_min)  # fmt: skip
    space = fit_space("hybrid", force)
    for k, (post, start) in zip(ks, fits, strict=True):
        if isinstance(start, Exception):  # the starting state cannot be evaluated
            out[k] = start
        elif start is None:  # the night cannot be fitted at all (too few observations)
            out[k] = post
        else:
            out[k] = _assessment(config, epoch, space, bridged[k], post, start)
    return out  # type: ignore[return-value]


def _assessment(config: DetectionConfig, epoch: Epoch, space, bridged: Bridged,
                post: FitResult | EstimationError, start: Evaluation) -> ManeuverAssessment:
    """Both tests of one night from its bridged prior, its own fit and its first evaluation."""
    x_c, p_c = bridged.state, bridged.covariance
    message = ""
    element = np.full(len(ELEMENT_GROUPS), np.nan)
    used = None
    if isinstance(post, EstimationError):
        message, post = f"the night's own fit failed: {post}", None
    elif post.status == STATUS_OK:
        element = element_statistics(space, 0.0, x_c, p_c, post)
        used = post.flags == FLAG_OK
    else:
        message = f"the night's own fit did not converge: {post.status_name}"
    chi2_r = residual_statistic(start, p_c, used, bridged.cr_term(config.window.settings))
    dof = int(start.normalised.size if used is None else 2 * used.sum())
    gate_r = float(chi2.isf(config.test_probability, dof))
    gate_e = float(chi2.isf(config.test_probability, 2))
    group = "" if np.isnan(element).all() else list(ELEMENT_GROUPS)[int(np.nanargmax(element))]
    detected = bool(chi2_r > gate_r or np.any(element > gate_e))  # NaN: no vote
    return ManeuverAssessment(detected, epoch, chi2_r, dof, gate_r, element, gate_e, group,
                              config.false_alarm_probability, x_c, p_c, post, message)
