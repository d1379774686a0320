"""After a detected burn: test the next night by one orbit through the post-burn nights.

After a detection the track restarts from the detecting night's own fit (one night, often
one site, no a priori). Testing the next night against that estimate with the linearised
tests of :mod:`~.maneuver_detection` fails for two reasons measured on the weeks-long core
run (session 5): the one-night covariance is large (tens of km radially), so the
first-order mapping of ``P_c`` over a day (and the residual test's ``D P_c D^T``) is no
longer the distribution of the prediction error; and the one-night fit can be wrong (a
night mixing pre- and post-burn data). :func:`post_burn_test` replaces them, until the
first multi-night post-burn window has converged, by the likelihood-ratio test of "one
orbit through the post-burn segment and the new night" against "an orbit each":

    LR = chi2_joint - chi2_segment - chi2_night,

each ``chi2`` the sum of squared normalised residuals ``(r / sigma)^2`` (both angles) of a
fit without a priori (``window_batch.fit_windows`` from ``start`` as a state without
covariance, else the circular GEO IOD), all three over the same observations: those the
two separate fits retained after their editing. Without a burn between the segment and
the night, ``LR`` is chi-square with ``dof`` = the solve-for parameters of one fit (6: the
12 parameters of two orbits against the 6 of one), to first order about the joint
solution (the separate fits are full non-linear fits, so the prior's linearisation does
not enter). The joint fit is evaluated on the separately retained observations even when
its own editing dropped some: it minimised over a subset, so ``LR`` can only grow (never
hides a burn). Gate: ``chi2.isf(false_alarm_probability, dof)`` (one test, the whole
budget). The unmodelled accelerations of ``WindowFitConfig.acceleration_psd`` (15 m after
a day) are negligible against the angles' noise (1 arcsec = 180 m at GEO range).

A passing night leaves the joint fit: the first converged multi-night post-burn estimate,
the one the burn is re-estimated from (``ManeuverEvent`` revision 1) and the prior of the
ordinary tests afterwards. A detection restarts the track from the night's own fit.

Time: epochs are :class:`Epoch`; states GCRF (m, m/s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

from .batch import FitResult
from .fit_workers import FitWorkers
from .residuals import FLAG_OK
from .tracking_records import TrackedObservation
from .window_batch import WindowJob, fit_windows
from .window_fit import PriorEstimate, WindowFitConfig

__all__ = ["PostBurnTest", "post_burn_test", "post_burn_tests"]


@dataclass(frozen=True)
class PostBurnTest:
    """What :func:`post_burn_test` found.

    Attributes
    ----------
    detected : bool
        ``statistic > gate``.
    statistic : float
        ``LR`` (dimensionless, module docstring).
    dof : int
        Its degrees of freedom (the solve-for parameters of one fit).
    gate : float
        ``chi2.isf(false_alarm_probability, dof)``.
    joint : FitResult
        The fit of the segment and the night together (converged).
    night : FitResult
        The night's own fit (converged): the restart of a detection.
    segment : FitResult
        The segment's own fit (converged): the pre-burn estimate of a detection.

    """

    detected: bool
    statistic: float
    dof: int
    gate: float
    joint: FitResult
    night: FitResult
    segment: FitResult


def _normalised(fit: FitResult, observations: Sequence[TrackedObservation]
                ) -> NDArray[np.float64]:  # fmt: skip
    """Residuals over sigmas (N, 2) of ``fit`` (its ``residuals``: all observations)."""
    sigmas = np.array([o.angles[2:] for o in observations], dtype=float)
    return fit.residuals / sigmas


def _dof(fit: FitResult) -> int:
    return fit.state.size + len(fit.parameter_names)


def _jobs(segment: Sequence[TrackedObservation], segment_sites: Sequence[Site],
          night: Sequence[TrackedObservation], night_sites: Sequence[Site],
          start: PriorEstimate, epoch: Epoch | None) -> list[WindowJob]:
    """Return the three fits of one test: segment, night, joint (no a priori)."""
    seed = replace(start, covariance=None)
    return [WindowJob(tuple(segment), tuple(segment_sites), seed),
            WindowJob(tuple(night), tuple(night_sites), seed),
            WindowJob((*segment, *night), (*segment_sites, *night_sites), seed, epoch)]


def _verdict(segment: Sequence[TrackedObservation], night: Sequence[TrackedObservation],
             fits: Sequence, false_alarm_probability: float) -> PostBurnTest | Exception:
    """Return the test from the outcomes of ``_jobs`` (a ValueError naming a failed fit)."""
    for name, outcome in zip(("segment", "night", "joint"), fits, strict=True):
        if not outcome.converged:
            return ValueError(f"the {name} fit did not converge: {outcome.message}")
    seg, own, joint = (outcome.result for outcome in fits)
    dof = _dof(joint)
    if _dof(seg) != dof or _dof(own) != dof:
        return ValueError("the three fits solve for different parameters")
    used = np.concatenate([seg.flags == FLAG_OK, own.flags == FLAG_OK])
    separate = np.concatenate([_normalised(seg, segment), _normalised(own, night)])
    together = _normalised(joint, [*segment, *night])
    statistic = float(np.sum(together[used] ** 2) - np.sum(separate[used] ** 2))
    gate = float(chi2.isf(false_alarm_probability, dof))
    return PostBurnTest(statistic > gate, statistic, dof, gate, joint, own, seg)


def post_burn_tests(items: Sequence[tuple[Sequence[TrackedObservation], Sequence[Site],
                                          Sequence[TrackedObservation], Sequence[Site],
                                          PriorEstimate, Epoch | None]],
                    false_alarm_probability: float, config: WindowFitConfig,
                    workers: int | FitWorkers = 0) -> list[PostBurnTest | Exception]:
    """:func:`post_burn_test` of many (segment, its sites, night, its sites, start, epoch).

    All fits in one ``fit_windows`` call (lock-step batches by epoch, over ``workers``).
    Never raises: each answer is the test, or a ValueError saying which fit failed.
    """
    if not 0.0 < false_alarm_probability < 1.0:
        raise ValueError(f"false_alarm_probability must be in (0, 1): "
                         f"{false_alarm_probability!r}")  # fmt: skip
    jobs = [job for item in items for job in _jobs(*item)]
    outcomes = fit_windows(jobs, "hybrid", config, workers)
    n = 3  # fits per test: segment, night, joint (_jobs)
    return [_verdict(item[0], item[2], outcomes[n * k:n * (k + 1)], false_alarm_probability)
            for k, item in enumerate(items)]  # fmt: skip


def post_burn_test(segment: Sequence[TrackedObservation], segment_sites: Sequence[Site],
                   night: Sequence[TrackedObservation], night_sites: Sequence[Site],
                   start: PriorEstimate, false_alarm_probability: float,
                   config: WindowFitConfig | None = None, epoch: Epoch | None = None,
                   ) -> PostBurnTest:  # fmt: skip
    """Test ``night`` against one orbit through the post-burn ``segment`` (module docstring).

    Parameters
    ----------
    segment, night : sequence of TrackedObservation
        The post-burn observations already held (time-ordered) and the new night's (all
        after them).
    segment_sites, night_sites : sequence of Site
        The site of each observation.
    start : PriorEstimate
        Start of the three fits (its covariance is not used): the segment's estimate.
    false_alarm_probability : float
        Per object-night, (0, 1).
    config : WindowFitConfig, optional
        Force model and settings (``apriori_scale`` unused: no a priori).
    epoch : Epoch, optional
        Epoch of the joint fit (default: the night's last observation).

    Raises
    ------
    ValueError
        A fit did not converge; a probability outside (0, 1).

    """
    (answer,) = post_burn_tests([(segment, segment_sites, night, night_sites, start, epoch)],
                                false_alarm_probability, config or WindowFitConfig())
    if isinstance(answer, Exception):
        raise answer
    return answer
