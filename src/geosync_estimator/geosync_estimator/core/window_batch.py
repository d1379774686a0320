"""Fit windows as batches: every window closed at one epoch in lock-step, over processes.

:func:`fit_windows` does for many windows what :mod:`~.window_fit` describes for one (the
start bridged from the prior, else the circular GEO IOD; statuses, never an exception): the
windows whose estimates share an epoch (fixed windows closed at one boundary,
:mod:`~.tracking`) are one batch with one force model (each window with its prior's C_r,
``PriorEstimate.cr``, in the batched SRP term), fitted in lock-step by
``catalogue_fit.fit_batch_many`` -- round 1 from the priors, round 2 from the IOD for those
without a usable prior or whose round 1 failed. :func:`fit_window` is the batch of one.
With ``workers`` the batches are spread over processes (:mod:`~.fit_workers`).

Time: epochs are :class:`Epoch`; durations SI seconds; states GCRF (m, m/s).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.elements import ElementError
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

from .batch import (
    STATUS_DIVERGED,
    STATUS_INSUFFICIENT_DATA,
    STATUS_INTERNAL_ERROR,
    EstimationError,
    FitResult,
    InsufficientDataError,
    force_cache_size,
)
from .catalogue_fit import FitProblem, fit_batch_many
from .fit_setup import with_cr
from .fit_workers import FitWorkers
from .iod import circular_geo_iod
from .measurements import Observations
from .tracking import TrackedObservation
from .window_fit import (
    START_IOD,
    START_PREVIOUS,
    PriorEstimate,
    WindowFitConfig,
    WindowFitOutcome,
    bridge_prior,
    failure_text,
    prior_gap,
)


def fit_window(observations: Sequence[TrackedObservation], sites: Sequence[Site], space: str,
               prior: PriorEstimate | None, config: WindowFitConfig) -> WindowFitOutcome:
    """Fit one window of one object (module docstring); never raises.

    :func:`fit_windows` of this one window, at its last observation.

    Parameters
    ----------
    observations : sequence of TrackedObservation
        The window's observations, time-ordered (``tracking.Window.observations``).
    sites : sequence of Site
        The site of each observation.
    space : {"hybrid", "cartesian"}
        State space solved in.
    prior : PriorEstimate or None
        The object's latest converged estimate.
    config : WindowFitConfig
        Options.

    Returns
    -------
    WindowFitOutcome
        The status, the fit and how it was started.

    """
    return fit_windows([WindowJob(tuple(observations), tuple(sites), prior)], space, config)[0]


def observations_of(observations: Sequence[TrackedObservation],
                    sites: Sequence[Site]) -> Observations:
    """Return the fit's ``Observations`` of tracked ones (non-empty) seen from ``sites``."""
    angle_1, angle_2, sigma_1, sigma_2 = zip(*(o.angles for o in observations), strict=True)
    return Observations.build(
        [o.epoch for o in observations], angle_1, angle_2, sigma_1, sigma_2, list(sites),
        angle_types=[o.angle_type for o in observations],
        frames=[o.frame for o in observations],
        reductions=[o.reduction for o in observations])  # fmt: skip


@dataclass(frozen=True)
class WindowJob:
    """One window to fit (:func:`fit_windows`).

    Attributes
    ----------
    observations : tuple of TrackedObservation
        The window's observations, time-ordered (``tracking.Window.observations``).
    sites : tuple of Site
        The site of each observation.
    prior : PriorEstimate or None
        The object's latest converged estimate.
    epoch : Epoch or None
        Epoch of the estimate (``tracking.Window.epoch``: a fixed window's boundary); None:
        the last observation.

    """

    observations: tuple[TrackedObservation, ...]
    sites: tuple[Site, ...]
    prior: PriorEstimate | None = None
    epoch: Epoch | None = None


def fit_windows(jobs: Sequence[WindowJob], space: str, config: WindowFitConfig,
                workers: int | FitWorkers = 0) -> list[WindowFitOutcome]:
    """Fit many windows as batches; each outcome means what :func:`fit_window`'s does.

    The windows sharing an epoch are one batch: one force model (``epoch0`` = that epoch,
    its cache covering the longest window and the longest gap; each window bridged and
    fitted with its prior's C_r, ``WindowFitOutcome.force`` that model of its C_r,
    ``fit_setup.with_cr``) and one lock-step ``catalogue_fit.fit_batch_many`` per round.
    Round 1 fits the windows with a usable prior from it (bridged across the gap, module
    docstring); round 2 fits the rest, and those whose round 1 failed, from the circular GEO
    IOD. Never raises.

    Parameters
    ----------
    jobs : sequence of WindowJob
        The windows.
    space : {"hybrid", "cartesian"}
        State space solved in.
    config : WindowFitConfig
        Options.
    workers : int or FitWorkers
        0 or 1: fit here. More: spread each batch over that many processes (started for
        this call and stopped after it, with the shipped EOP table); a
        :class:`~.fit_workers.FitWorkers` is used as it is (kept alive by the caller).
        A worker that fails leaves ``STATUS_INTERNAL_ERROR`` with its reason for the
        windows it held.

    Returns
    -------
    list of WindowFitOutcome
        One per job, in order. ``seconds`` is the wall time of the batch the window was
        fitted in (of the chunk, with workers).

    """
    if isinstance(workers, int):
        if workers <= 1:
            return _fit_here(list(jobs), space, config)
        pool = FitWorkers(workers)
        try:
            return fit_windows(jobs, space, config, pool)
        finally:
            pool.close()
    chunks: list[tuple[list[int], tuple[list[WindowJob], str, WindowFitConfig]]] = []
    for group in _by_epoch(jobs).values():
        for part in range(min(workers.count, len(group))):
            indices = group[part::workers.count]
            chunks.append((indices, ([jobs[k] for k in indices], space, config)))
    answers = workers.run(_fit_chunk, [args for _, args in chunks], _chunk_failed)
    outcomes: list[WindowFitOutcome | None] = [None] * len(jobs)
    for (indices, _), answer in zip(chunks, answers, strict=True):
        for k, outcome in zip(indices, answer, strict=True):
            outcomes[k] = outcome
    return outcomes  # every index is in exactly one chunk


def _fit_chunk(args: tuple[list[WindowJob], str, WindowFitConfig]) -> list[WindowFitOutcome]:
    """Fit one chunk in a worker process."""
    return _fit_here(*args)


def _chunk_failed(args: tuple[list[WindowJob], str, WindowFitConfig],
                  reason: str) -> list[WindowFitOutcome]:
    """Return the outcomes of a chunk whose worker process failed (``reason``)."""
    outcomes = []
    for job in args[0]:
        attempt = _Attempt(job)
        attempt.epoch = _estimate_epoch(job)
        outcomes.append(attempt.finish(STATUS_INTERNAL_ERROR, "internal error: worker "
                                       f"process failed: {reason}", math.nan))  # fmt: skip
    return outcomes


def _estimate_epoch(job: WindowJob) -> Epoch | None:
    """Epoch of the job's estimate: its own, else its last observation's (None if empty)."""
    return job.epoch or (job.observations[-1].epoch if job.observations else None)


def _by_epoch(jobs: Sequence[WindowJob]) -> dict[tuple[float, ...], list[int]]:
    """Group the jobs' indices by the epoch of their estimate (empty windows alone).

    Whatever their priors' C_r: each window is fitted with its own (``FitProblem.cr``).
    """
    groups: dict[tuple[float, ...], list[int]] = {}
    for k, job in enumerate(jobs):
        epoch = _estimate_epoch(job)
        key = epoch.tt_jd() if epoch else (math.nan, float(k))
        groups.setdefault(key, []).append(k)
    return groups


def _fit_here(jobs: list[WindowJob], space: str,
              config: WindowFitConfig) -> list[WindowFitOutcome]:
    """Fit every batch of ``jobs`` in this process."""
    outcomes: list[WindowFitOutcome | None] = [None] * len(jobs)
    for indices in _by_epoch(jobs).values():
        group = [jobs[k] for k in indices]
        for k, outcome in zip(indices, _fit_batch(group, space, config), strict=True):
            outcomes[k] = outcome
    return outcomes  # every index is in exactly one group


class _Attempt:
    """What :func:`_fit_batch` knows of one window while it fits it."""

    def __init__(self, job: WindowJob) -> None:
        self.job = job
        self.epoch: Epoch | None = None
        self.gap = math.nan
        self.notes: list[str] = []
        self.observations: Observations | None = None
        self.force: ForceModel | None = None
        self.initial_guess, self.weighted = "", False
        self.result: FitResult | None = None
        self.start: tuple[NDArray[np.float64], NDArray[np.float64] | None] | None = None
        self.outcome: WindowFitOutcome | None = None

    @property
    def cr(self) -> float | None:
        """The C_r of the window's fit: its prior's (``PriorEstimate.cr``; None: configured)."""
        return None if self.job.prior is None else self.job.prior.cr

    def finish(self, status: int, message: str, seconds: float) -> WindowFitOutcome:
        self.outcome = WindowFitOutcome(status, "; ".join([message, *self.notes]), self.epoch,
                                        self.result, self.initial_guess, self.weighted,
                                        self.gap, seconds, self.force)  # fmt: skip
        return self.outcome

    def prepare(self) -> None:
        """Epoch, gap and observations (``InsufficientDataError`` for an empty window)."""
        observations = self.job.observations
        if not observations:
            raise InsufficientDataError("empty window", len(observations))
        self.epoch = _estimate_epoch(self.job)
        if self.job.prior is not None:
            self.gap = prior_gap(self.job.prior, observations)
        self.observations = observations_of(observations, self.job.sites)

    def cache_sizes(self, config: WindowFitConfig) -> tuple[int, int]:
        """Force-model stage times of the window (at the fit's step) and of the gap."""
        # the window at the fit's step (None: the smallest default step, Cartesian 60 s)
        window = force_cache_size(self.epoch - self.job.observations[0].epoch,
                                  config.settings.step or 60.0)  # fmt: skip
        prior = self.job.prior
        return window, (0 if prior is None
                        else force_cache_size(self.epoch - prior.epoch, config.gap_step))

    def bridge(self, space: str, config: WindowFitConfig) -> bool:
        """Set the start from the prior (round 1); False if there is none to use."""
        prior = self.job.prior
        if prior is None:
            return False
        if self.gap > config.max_prior_age:
            self.notes.append(f"previous estimate not used: gap {self.gap:.0f} s > "
                              f"max_prior_age {config.max_prior_age:.0f} s")  # fmt: skip
            return False
        try:
            x0, p_ap = bridge_prior(prior, space, self.force, config)
        except (EstimationError, ElementError) as error:
            self.notes.append(failure_text(START_PREVIOUS, error))
            return False
        if p_ap is not None and not prior.epoch < self.epoch:
            p_ap = None
            self.notes.append("previous estimate not weighted: not older than the window's "
                              "end, its information is this window's")  # fmt: skip
        self.initial_guess, self.weighted, self.start = START_PREVIOUS, p_ap is not None, (
            x0, p_ap)  # fmt: skip
        return True

    def iod(self) -> None:
        """Set the start from the circular GEO IOD (round 2)."""
        self.initial_guess, self.weighted, self.result = START_IOD, False, None
        x0 = circular_geo_iod(self.observations, self.epoch, self.force.mu,
                              self.force.eop_policy).cartesian  # fmt: skip
        self.start = x0, None


def _fail(attempt: _Attempt, error: Exception) -> None:
    """End ``attempt`` with the status of ``error`` (what :func:`fit_window` promises)."""
    if isinstance(error, InsufficientDataError):
        attempt.finish(STATUS_INSUFFICIENT_DATA, str(error), math.nan)
    elif isinstance(error, EstimationError):
        attempt.finish(STATUS_DIVERGED, failure_text(attempt.initial_guess or "the start",
                                                      error), math.nan)  # fmt: skip
    else:
        attempt.finish(STATUS_INTERNAL_ERROR, f"internal error: {type(error).__name__}: "
                       f"{error}", math.nan)  # fmt: skip


def _guarded(attempt: _Attempt, step: Callable[[], bool | None]) -> bool:
    """Run ``step()`` of ``attempt``; an exception ends it (:func:`_fail`): False."""
    try:
        return step() is not False
    except Exception as error:  # noqa: BLE001 - any fault becomes a status, never escapes
        _fail(attempt, error)
        return False


def _solve(attempts: list[_Attempt], space: str, force: ForceModel, epoch: Epoch,
           config: WindowFitConfig) -> list[FitResult | Exception]:
    """One lock-step ``fit_batch_many`` of ``attempts`` from their starts, with ``force``.

    Each with its prior's C_r (``PriorEstimate.cr``). If it raises, each window is fitted
    alone, so one window's fault is not its batch's.
    """
    if not attempts:
        return []
    problems = [FitProblem(a.observations, a.start[0], a.start[1], cr=a.cr) for a in attempts]
    try:
        return list(fit_batch_many(problems, space, force, epoch, config.settings))
    except Exception as error:  # noqa: BLE001 - becomes the windows' status
        if len(attempts) == 1:
            return [error]
        return [answer for a in attempts
                for answer in _solve([a], space, force, epoch, config)]  # fmt: skip


def _fit_batch(jobs: list[WindowJob], space: str,
               config: WindowFitConfig) -> list[WindowFitOutcome]:
    """Fit windows of one epoch as one batch (:func:`fit_windows`); never raises."""
    started = time.perf_counter()
    attempts = [_Attempt(job) for job in jobs]

    def live() -> list[_Attempt]:
        return [a for a in attempts if a.outcome is None]

    for attempt in attempts:
        _guarded(attempt, attempt.prepare)
    if live():
        epoch = live()[0].epoch
        windows, gaps = zip(*(a.cache_sizes(config) for a in live()), strict=True)
        try:
            force = ForceModel.from_spec(epoch, config.forces, mass=config.mass,
                                         area=config.area, cr=config.cr,
                                         cache_size=max(windows) + max(gaps))  # fmt: skip
        except Exception as error:  # noqa: BLE001 - any fault becomes a status
            for attempt in live():
                _fail(attempt, error)
            force = None
        for attempt in live():  # the force model of its prior's C_r (fitted and bridged with)
            attempt.force = with_cr(force, attempt.cr)
        first = [a for a in live() if _guarded(a, lambda a=a: a.bridge(space, config))]
        for attempt, answer in zip(first, _solve(first, space, force, epoch, config),
                                   strict=True):  # fmt: skip
            if isinstance(answer, FitResult):
                attempt.result = answer
                if answer.converged:
                    attempt.finish(answer.status, answer.message, math.nan)
                else:
                    attempt.notes.append(failure_text(START_PREVIOUS, answer))
            elif isinstance(answer, EstimationError | ElementError) and not isinstance(
                    answer, InsufficientDataError):  # fmt: skip
                attempt.notes.append(failure_text(START_PREVIOUS, answer))
            else:
                _fail(attempt, answer)
        second = [a for a in live() if _guarded(a, a.iod)]
        for attempt, answer in zip(second, _solve(second, space, force, epoch, config),
                                   strict=True):  # fmt: skip
            if isinstance(answer, FitResult):
                attempt.result = answer
                attempt.finish(answer.status, answer.message, math.nan)
            else:
                _fail(attempt, answer)
    seconds = time.perf_counter() - started
    return [replace(a.outcome, seconds=seconds) for a in attempts]
