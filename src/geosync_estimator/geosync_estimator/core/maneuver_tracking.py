"""Maneuvers in the estimator's window stream: which nights are tested, the restart, history.

The decision logic the estimator node runs around :mod:`~.maneuver_detection` (pure, no ROS):

* **Which windows are tested** (:func:`assessable`). A window's new night (its last one) is
  tested against the object's previous converged estimate (the prior) when there is one,
  with a covariance, older than the night's first observation and no older than
  ``max_prior_age``; else the window is not assessed (the reason is counted) and fitted as
  always.
* **The test** (:func:`assess_windows`): ``assess_nights`` of the windows' new nights
  alone, at each window's estimate epoch (a fixed boundary's windows: one lock-step batch),
  optionally over the fit worker processes.
* **The burn inside the night** (``location``, a :class:`~.burn_location.LocationConfig`;
  None: off). A detected night is searched for the tracklet break that best separates
  pre- from post-burn observations (``burn_location.locate_burns``, in the same process as
  the test). Located after the night's start, the test's ``first_post`` is the first
  observation after the latest plausible break, ``last_pre`` the last before the earliest,
  ``prior`` the prior updated with the night's pre-burn part, and the assessment's
  ``post_fit`` the fit of the post-burn part; ``NightTest.location`` keeps what was found
  (or ``location_error`` why the night could not be searched: then the burn is taken to lie
  before the night, as without the search).
* **The restart** after a detection (:func:`restrict`, :func:`restart_job`). The window is
  cut at ``first_post`` (the new night's first observation, or the located one): the
  window fitted holds the post-burn observations only, started from the post-burn fit
  (``ManeuverAssessment.post_fit``, which used no a priori) as a start without covariance,
  or from the circular GEO IOD when that fit did not converge; never with the pre-burn
  prior as a priori. The node cuts the object's track there too (``TrackingStore.cut``,
  durable), so every later window holds post-burn observations only. The burn lies
  between ``last_pre`` (the last observation before the new night: the window's previous
  night, else the prior's epoch; or the located one) and ``first_post``.
* **Awaiting the next night** (:func:`awaits_next_night`). A post-burn part without a
  converged fit (a located tail), or, for a post-burn test's detection, one spanning less
  than ``LocationConfig.min_restart_span``, does not restart the track: its window is not
  fitted, and the next window (the part and the next night) is fitted from the pre-burn
  estimate's state without a priori (``restart_job`` of the open burn, ``awaiting``); its
  first converged fit is the post-burn estimate.
* **After the restart** (:func:`holds_post_burn_segment`): while the window still holds
  every post-burn observation, its new night is tested by one orbit through it and the
  nights before it (``post_burn.post_burn_test``) instead of against the one-night restart
  estimate; the window passing is the first converged multi-night post-burn estimate.
  Failing, it is a new burn (:func:`post_burn_detections`), located inside the night
  against the segment's fit as a detection of the ordinary test is against the prior.
* **History** (:class:`ObjectHistory`): each object's converged estimates (hybrid elements
  and covariance, :class:`~.characterisation.ElementRecord`) and detected burns over the
  last ``span`` seconds (at most ``max_records`` estimates), the input of
  ``characterisation.characterise``.

Time: epochs are :class:`Epoch`; durations SI seconds; states GCRF (m, m/s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

from .batch import STATUS_OK
from .burn_location import BurnLocation, LocationConfig, locate_burns
from .characterisation import Characterisation, ElementRecord, characterise
from .fit_workers import FitWorkers
from .maneuver_detection import DetectionConfig, ManeuverAssessment, NightProblem, assess_nights
from .post_burn import PostBurnTest
from .tracking_records import Window
from .window_batch import WindowJob, observations_of
from .window_fit import START_IOD, PriorEstimate

__all__ = [
    "NOT_ASSESSED",
    "START_POST_BURN",
    "NightTest",
    "ObjectHistory",
    "assessable",
    "awaits_next_night",
    "restart_job",
    "restart_label",
    "restrict",
    "assess_and_locate",
    "assess_window",
    "assess_windows",
    "located",
    "holds_post_burn_segment",
    "post_burn_detection",
    "post_burn_detections",
]

#: ``ManeuverAssessment.message`` of a detection by the post-burn test.
POST_BURN_MESSAGE = ("post-burn test: residual_chi2 is the likelihood ratio of one orbit "
                     "through the post-burn nights, residual_dof its dof")

#: Why a window is not assessed (``assessable``), the keys of the node's counters.
NO_PRIOR = "no_prior"
NO_COVARIANCE = "prior_without_covariance"
NOT_OLDER = "prior_not_older_than_night"
TOO_OLD = "prior_too_old"
EMPTY_NIGHT = "empty_night"
NOT_ASSESSED = (NO_PRIOR, NO_COVARIANCE, NOT_OLDER, TOO_OLD, EMPTY_NIGHT)
#: ``OrbitEstimate.initial_guess`` of a window restarted after a detected burn.
START_POST_BURN = "post-burn restart"
#: s, history records closer than this share an epoch (the two spaces of one window).
SAME_EPOCH_S = 1e-6


def _night_start(window: Window) -> int:
    """Index of the first observation of the window's last night."""
    return len(window.observations) - window.night_sizes[-1]


def assessable(window: Window, prior: PriorEstimate | None, max_prior_age: float) -> str:
    """Return why ``window``'s new night is not tested against ``prior`` ("" if it is).

    ``max_prior_age`` [s]: the window fit's bound on the gap (``WindowFitConfig``).
    """
    if prior is None:
        return NO_PRIOR
    if prior.covariance is None:
        return NO_COVARIANCE
    if not window.night_sizes[-1]:
        return EMPTY_NIGHT
    gap = window.observations[_night_start(window)].epoch - prior.epoch
    if not gap > 0.0:
        return NOT_OLDER
    if gap > max_prior_age:
        return TOO_OLD
    return ""


@dataclass(frozen=True)
class NightTest:
    """One window's new night tested against the prior (:func:`assess_window`).

    Attributes
    ----------
    assessment : ManeuverAssessment
        What ``assess_night`` found.
    prior : PriorEstimate
        The pre-burn estimate tested against.
    last_pre, first_post : Epoch
        The last observation before the night (the prior's epoch if the window has none)
        and the night's first: a burn lies between them.
    detected_at : Epoch
        The night's last observation (the detection time; ``assessment.epoch`` is ``t_c``,
        a fixed window's boundary).
    location : BurnLocation or None
        The burn located inside the night (module docstring); None when not searched.
    location_error : str
        Why a detected night could not be searched ("" otherwise).
    awaiting : bool
        An open burn (the node's) without a post-burn estimate yet: the track awaits its
        next window, whose first converged fit estimates the burn (:func:`awaits_next_night`).
    revision : int
        The latest ``ManeuverEvent.revision`` published for the burn (an open burn's).
    refine_left : int
        Converged post-burn windows the open burn is still refined with
        (``burn_refinement``; 0: not refining).
    dv_trace : float
        [m^2/s^2] Trace of the RIC dv covariance of the latest revision published with a dv
        (inf: none yet).

    """

    assessment: ManeuverAssessment
    prior: PriorEstimate
    last_pre: Epoch
    first_post: Epoch
    detected_at: Epoch
    location: BurnLocation | None = None
    location_error: str = ""
    awaiting: bool = False
    revision: int = 0
    refine_left: int = 0
    dv_trace: float = float("inf")

    @property
    def detected(self) -> bool:
        """A gate was exceeded."""
        return self.assessment.detected


def assess_window(window: Window, sites: Sequence[Site], prior: PriorEstimate,
                  config: DetectionConfig, location: LocationConfig | None = None
                  ) -> NightTest:  # fmt: skip
    """Test the new night of ``window`` (``assessable`` said yes) against ``prior``.

    ``sites`` are the sites of ``window.observations``, in order. :func:`assess_windows` of
    this one window (``location``: a detected burn is located inside the night), raising
    what ``assess_night`` raises (a prior that is not a bound orbit, a night too short).
    """
    (answer,) = assess_windows([(window, sites, prior)], config, location=location)
    if isinstance(answer, Exception):
        raise answer
    return answer


def assess_windows(items: Sequence[tuple[Window, Sequence[Site], PriorEstimate]],
                   config: DetectionConfig, workers: FitWorkers | None = None,
                   location: LocationConfig | None = None,
                   searches: Sequence[tuple[PriorEstimate, int] | None] | None = None
                   ) -> list[NightTest | Exception]:  # fmt: skip
    """Test the new night of each (window, its sites, prior) (``assessable`` said yes).

    ``t_c`` is each window's ``fit_epoch`` (the estimate's epoch), so the windows of a fixed
    boundary are one lock-step batch (``maneuver_detection.assess_nights``). With
    ``workers`` the windows are dealt round-robin over its processes (a chunk whose process
    failed: a RuntimeError with the reason for each of its windows; an error of one window
    there: a RuntimeError naming the original). ``location``: the burn of a detected night
    is located inside it (module docstring). ``searches[i]`` (estimate, j): window i's
    burn is searched over its observations from index j on (the night before the new one
    and it) against that estimate (the one before them: ``assess_and_locate``'s
    ``searches``); its epoch must precede observation j. Never raises: each answer is the
    test or what ``assess_night`` would raise.
    """
    problems, wide = [], []
    for i, (window, sites, prior) in enumerate(items):
        k = _night_start(window)
        problems.append(NightProblem(prior, observations_of(window.observations[k:], sites[k:]),
                                     window.fit_epoch))  # fmt: skip
        search = searches[i] if searches else None
        wide.append(None if search is None else NightProblem(
            search[0], observations_of(window.observations[search[1]:], sites[search[1]:]),
            window.fit_epoch))  # fmt: skip
    if workers is None or workers.count < 2 or len(problems) < 2:
        answers = assess_and_locate(problems, config, location, wide)
    else:
        count = min(workers.count, len(problems))
        chunks = [(problems[part::count], config, location, wide[part::count])
                  for part in range(count)]  # fmt: skip
        answered = workers.run(_assess_chunk, chunks, _chunk_failed)
        answers = [None] * len(problems)
        for part, chunk in enumerate(answered):
            answers[part::count] = chunk
    tests: list[NightTest | Exception] = []
    for i, ((window, _, prior), answer) in enumerate(zip(items, answers, strict=True)):
        if isinstance(answer, Exception):
            tests.append(answer)
            continue
        k = _night_start(window)
        if wide[i] is not None and isinstance(answer[1], BurnLocation):
            prior, k = searches[i]  # type: ignore[index]
        last_pre = window.observations[k - 1].epoch if k else prior.epoch
        test = NightTest(answer[0], prior, last_pre, window.observations[k].epoch,
                         window.observations[-1].epoch)
        tests.append(located(test, window.observations[k:], answer[1]))
    return tests


Located = tuple[ManeuverAssessment, BurnLocation | Exception | None]


def assess_and_locate(problems: Sequence[NightProblem], config: DetectionConfig,
                      location: LocationConfig | None,
                      searches: Sequence[NightProblem | None] | None = None
                      ) -> list[Located | Exception]:  # fmt: skip
    """``assess_nights``, and the burn of each detected night located (``locate_burns``).

    ``searches[k]``: where the burn of night k is searched when it is detected (None or
    absent: the night itself against its prior); e.g. the night before it and it against
    the estimate that preceded both (a burn late in a night may pass that night's test
    and be detected only at the next night, after the window fit absorbed its post-burn
    tail). Each answer: (the assessment, its location or why it failed, None when not
    searched), or the error of ``assess_nights``. ``location`` None: nothing is searched.
    """
    answers: list[Located | Exception] = []
    search: list[int] = []
    for k, a in enumerate(assess_nights(problems, config)):
        answers.append(a if isinstance(a, Exception) else (a, None))
        if location is not None and not isinstance(a, Exception) and a.detected:
            search.append(k)
    if search:
        found = locate_burns([(searches[k] if searches and searches[k] else problems[k])
                              for k in search], config, location)  # fmt: skip
        for k, where in zip(search, found, strict=True):
            answers[k] = (answers[k][0], where)  # type: ignore[index]
    return answers


def located(test: NightTest, night: Sequence, where: BurnLocation | Exception | None
            ) -> NightTest:  # fmt: skip
    """``test`` with its burn located inside ``night`` (its observations) at ``where``.

    None: ``test`` unchanged; an error: ``test`` with ``location_error`` (the burn before the
    night); a location at 0 keeps the gap before the night (module docstring).
    """
    if where is None:
        return test
    if isinstance(where, Exception):
        return replace(test, location_error=f"{type(where).__name__}: {where}")
    assessment = replace(test.assessment, post_fit=where.post_fit)
    last_pre = night[where.earliest - 1].epoch if where.earliest else test.last_pre
    return replace(test, assessment=assessment, prior=where.pre_estimate(test.prior),
                   last_pre=last_pre, first_post=night[where.latest].epoch, location=where)


def _assess_chunk(args: tuple[list[NightProblem], DetectionConfig, LocationConfig | None,
                              list[NightProblem | None]]) -> list[Located | Exception]:
    """``assess_and_locate`` of one chunk in a worker process.

    An error comes back as a RuntimeError with the original's type name and text, so that
    an exception that does not unpickle cannot break the whole pool (``EstimationError``
    and ``ElementError`` do unpickle now; others raised inside a fit need not, and the
    node treats every error of a test alike); so does an error of a location.
    """
    out: list[Located | Exception] = []
    for a in assess_and_locate(*args):
        if isinstance(a, Exception):
            out.append(RuntimeError(f"{type(a).__name__}: {a}"))
        elif isinstance(a[1], Exception):
            out.append((a[0], RuntimeError(f"{type(a[1]).__name__}: {a[1]}")))
        else:
            out.append(a)
    return out


def _chunk_failed(args: tuple[list[NightProblem], DetectionConfig, LocationConfig | None,
                              list[NightProblem | None]],
                  reason: str) -> list[Located | Exception]:
    """Return the answers of a chunk whose worker process failed (``reason``)."""
    return [RuntimeError(f"worker process failed: {reason}")] * len(args[0])


def holds_post_burn_segment(window: Window, first_post: Epoch) -> bool:
    """Whether ``window`` (restricted at the cut) holds every post-burn night and a new one.

    True when its first observation is ``first_post`` (the burn's first post-burn one: no
    post-burn night has left the window) and there are observations before its new night:
    then the new night is tested by ``post_burn.post_burn_test`` against the nights before
    it in the window (module docstring of :mod:`~.post_burn`).
    """
    return (bool(window.observations) and window.observations[0].epoch - first_post == 0.0
            and window.night_sizes[-1] > 0 and _night_start(window) > 0)  # fmt: skip


def post_burn_detection(window: Window, test: PostBurnTest, false_alarm_probability: float,
                        fitted_with: PriorEstimate | None = None,
                        where: BurnLocation | Exception | None = None
                        ) -> NightTest:  # fmt: skip
    """Return the detection of ``test`` (detected) on ``window``'s new night as a NightTest.

    The pre-burn estimate is the fit of the nights before the new one (``test.segment``,
    its C_r that of ``fitted_with``, the start of the test's fits, unless it solved one),
    the restart the night's own fit; the statistic and gate go in the residual fields, the
    element fields are NaN, and ``prior_state`` / ``prior_covariance`` are those of the
    one-orbit fit (``test.joint``, the no-burn hypothesis at the window's epoch), the
    message ``POST_BURN_MESSAGE``. ``where``: the burn located inside the new night against
    the segment's fit (:func:`post_burn_detections`; :func:`located`).
    """
    k = _night_start(window)
    seg, joint = test.segment, test.joint
    assessment = ManeuverAssessment(
        True, joint.epoch, test.statistic, test.dof, test.gate, np.full(3, np.nan), np.nan,
        "", false_alarm_probability, joint.cartesian, joint.covariance_hybrid, test.night,
        POST_BURN_MESSAGE)  # fmt: skip
    found = NightTest(assessment, PriorEstimate.of_fit(seg, fitted_with),
                      window.observations[k - 1].epoch, window.observations[k].epoch,
                      window.observations[-1].epoch)  # fmt: skip
    return located(found, window.observations[k:], where)


def post_burn_detections(items: Sequence[tuple[Window, Sequence[Site], PostBurnTest,
                                               PriorEstimate | None]],
                         config: DetectionConfig, location: LocationConfig | None = None
                         ) -> list[NightTest]:  # fmt: skip
    """:func:`post_burn_detection` of each (window, its sites, detected test, start).

    ``location``: each burn is located inside its window's new night against the segment's
    fit (the pre-burn estimate: ``locate_burns`` of ``NightProblem(segment fit, the night,
    the window's epoch)``, all in one call; ``config.false_alarm_probability`` is the
    detections'), as the ordinary test's detections are against the prior (a second burn
    hours after a restart: the night then holds pre- and post-burn observations). None:
    the burn is taken to lie before the night.
    """
    found: list[BurnLocation | Exception | None] = [None] * len(items)
    if location is not None and items:
        found = locate_burns([NightProblem(
            PriorEstimate.of_fit(test.segment, start),
            observations_of(w.observations[_night_start(w):], sites[_night_start(w):]),
            w.fit_epoch) for w, sites, test, start in items], config, location)  # fmt: skip
    return [post_burn_detection(w, test, config.false_alarm_probability, start, where)
            for (w, _, test, start), where in zip(items, found, strict=True)]  # fmt: skip


def awaits_next_night(test: NightTest, location: LocationConfig | None) -> bool:
    """Whether the detection ``test`` does not restart its track from a post-burn fit.

    True when the post-burn part has no converged fit (a located tail, or a night whose own
    fit failed), or, for a post-burn test's detection located inside its night, when that
    part spans less than ``location.min_restart_span`` (a short arc predicts the next night
    too poorly to associate it inside a cluster: ``LocationConfig``). The track then awaits
    its next window, started from the pre-burn estimate; its first converged fit is the
    post-burn estimate the burn is estimated from.
    """
    post = test.assessment.post_fit
    if post is None or post.status != STATUS_OK:
        return True
    return (location is not None and test.location is not None
            and test.assessment.message == POST_BURN_MESSAGE
            and test.detected_at - test.first_post < location.min_restart_span)  # fmt: skip


def restrict(window: Window, cut: Epoch | None) -> tuple[Window, int]:
    """Return ``window`` without its observations before ``cut`` and how many were dropped.

    ``night_sizes`` lose their leading nights (or part of the first kept one); the window
    keeps its sequence and epoch. None, or nothing before ``cut``: ``window`` itself.
    """
    if cut is None:
        return window, 0
    drop = sum(1 for o in window.observations if o.epoch - cut < 0.0)
    if not drop:
        return window, 0
    sizes, left = [], drop
    for size in window.night_sizes:
        taken = min(size, left)
        left -= taken
        if size - taken or sizes:
            sizes.append(size - taken)
    return replace(window, observations=window.observations[drop:],
                   night_sizes=tuple(sizes)), drop  # fmt: skip


def restart_job(window: Window, sites: Sequence[Site], test: NightTest) -> WindowJob:
    """Return the fit of ``window`` after a detection: post-burn observations, no a priori.

    ``window`` and ``sites`` are already restricted to the post-burn observations
    (:func:`restrict` at ``test.first_post``). Start: the night's own converged fit as a
    state without covariance (so never an a priori); a detection that awaits its next night
    (``test.awaiting``, :func:`awaits_next_night`; ``window`` then holds the next night):
    the pre-burn estimate's state, without covariance (its own short part's fit, if any, is
    not used); else none (the circular GEO IOD).
    """
    post = test.assessment.post_fit
    if test.awaiting:
        start = replace(test.prior, covariance=None)
    elif post is not None and post.status == STATUS_OK:
        start = PriorEstimate.of_fit(post, test.prior, covariance=False)
    else:
        start = None
    return WindowJob(window.observations, tuple(sites), start, window.epoch)


def restart_label(initial_guess: str) -> str:
    """``OrbitEstimate.initial_guess`` of a restarted window fitted from ``initial_guess``."""
    source = "the circular GEO IOD" if initial_guess == START_IOD else "the night's own fit"
    return f"{START_POST_BURN} from {source}" if initial_guess else ""


@dataclass
class ObjectHistory:
    """One object's converged estimates and detected burns, bounded (module docstring).

    Attributes
    ----------
    span : float
        [s] Records and burns older than the newest record by more are forgotten.
    max_records : int
        Most records kept (the newest).
    records : list of ElementRecord
        Time-ordered, distinct epochs.
    burns : list of Epoch
        Detection epochs, time-ordered.
    cut : Epoch or None
        First post-burn observation of the latest burn (the track's cut).

    """

    span: float
    max_records: int
    records: list[ElementRecord] = field(default_factory=list)
    burns: list[Epoch] = field(default_factory=list)
    cut: Epoch | None = None

    def __post_init__(self) -> None:
        if not self.span > 0.0:
            raise ValueError(f"span must be > 0 s: {self.span!r}")
        if self.max_records < 1:
            raise ValueError(f"max_records must be >= 1: {self.max_records!r}")

    def add_burn(self, detected: Epoch, cut: Epoch) -> None:
        """Record a burn detected at ``detected`` and the track's cut at ``cut``."""
        self.burns = sorted([*self.burns, detected], key=lambda e: e - detected)
        self.cut = cut

    def add(self, record: ElementRecord) -> Epoch:
        """Add a converged estimate (replacing one at its epoch); return the oldest kept.

        Records and burns before the returned epoch are forgotten (the bound).
        """
        kept = [r for r in self.records if abs(r.epoch - record.epoch) >= SAME_EPOCH_S]
        kept = sorted([*kept, record], key=lambda r: r.epoch - record.epoch)
        newest = kept[-1].epoch
        kept = [r for r in kept if newest - r.epoch <= self.span][-self.max_records:]
        self.records = kept
        self.burns = [b for b in self.burns if not b - kept[0].epoch < 0.0]
        return kept[0].epoch

    def characterise(self) -> Characterisation:
        """``characterisation.characterise`` of the records and the burns (not empty)."""
        return characterise(self.records, len(self.burns))
