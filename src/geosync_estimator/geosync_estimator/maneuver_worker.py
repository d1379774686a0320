"""The estimator node's maneuver steps on its fit worker thread (a mixin of EstimatorNode).

:class:`ManeuverWorker` holds what ``EstimatorNode._run_batch`` does around the window fits
for maneuvers (``core.maneuver_tracking``): each window restricted to the observations after
its object's latest burn, the batch's new nights tested together (``assess_windows``), the
counts and the track's cut of a detection, and the burn's estimate published as a
``ManeuverEvent`` (revision 0). With ``maneuver_locate`` a detected burn is located inside
its night (``core.burn_location``, through ``assess_windows``): the NightTest then carries
the located boundary (``first_post``, ``last_pre``), the pre-burn estimate updated with the
night's pre-burn part (``prior``) and the post-burn part's fit (``assessment.post_fit``),
which the cut, the restart, the burn's estimate and the event take as they are; the located
and the failed searches are counted (``located``, ``location_failed``) and the detection's
log line says where the burn was put, or why the search failed. When the window holds the
previous night and the object has the estimate before its prior (``_before``, no burn
between them; :func:`look_back`), the search covers the previous night too, against that
estimate (``assess_windows``' ``searches``; counted ``located_previous`` when the burn is
placed before the new night). The burn's direction
hypothesis is ``maneuver_burn_direction`` (:data:`BURN_DIRECTIONS`). A restarted track's
next window, while it holds every post-burn observation (``holds_post_burn_segment``), is
tested by one orbit through its nights instead (``core.post_burn.post_burn_tests``):
passing, it is fitted without a priori (the first converged multi-night post-burn estimate)
and the burn is estimated again from it and published with revision 1 (same object and gap);
failing, it is a new detection, located inside the night against the segment's fit
(``post_burn_detections``, one ``locate_burns`` call for the batch). A detection without a
converged post-burn fit (a located tail, a restart fit that failed) or a post-burn test's
detection whose located post-burn part spans less than ``LocationConfig.min_restart_span``
(``awaits_next_night``) does not restart the track from that part: its window is published
unfitted (``STATUS_INSUFFICIENT_DATA``, so no short-arc estimate reaches the association),
the event (revision 0) without a Δv, and the burn stays open, ``awaiting``: the object's
next window (the post-burn part and the next night) is fitted from the pre-burn estimate's
state without a priori and not tested; its first converged fit estimates the burn
(revision 1), and the window after it gets the post-burn test (passing: revision 2). A
window after a detection or an awaited burn's first fit that does not hold the whole
post-burn part (e.g. a burn located in the previous night, with 2-night windows) gets the
ordinary test instead, and its clear night stands for the post-burn test's pass. The pass
leaves the burn open for ``maneuver_refine_windows`` converged windows
(``core.burn_refinement``; 0: closed): each, tested by the ordinary test, not a detection,
re-estimates it, published as the next revision only if its dv covariance is tighter
(counted ``refined``, else ``refinement_kept_back``, logged). The open burn
(``_open_burns``: state, latest revision, windows left, dv trace) is durable with the
window's ``finish_fit`` (``StateStore`` table ``open_burns``), so a node killed in between
goes on after its restart. It uses the node's state (its lock, previous estimates,
histories, counters, parameters, logger and the ``maneuvers`` publisher), set up by
``EstimatorNode.__init__``; the module only keeps the node's module short.

Time: epochs are :class:`Epoch`; states GCRF (m, m/s).
"""

from __future__ import annotations

import math
import threading
from dataclasses import replace

import numpy as np

from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

from .core.batch import STATUS_INSUFFICIENT_DATA
from .core.burn_location import LocationConfig
from .core.burn_refinement import refined, refining
from .core.fit_workers import FitWorkers
from .core.maneuver_detection import DetectionConfig
from .core.maneuver_estimation import BurnEstimate, estimate_burn
from .core.maneuver_tracking import (
    NOT_ASSESSED,
    NightTest,
    ObjectHistory,
    assess_windows,
    assessable,
    awaits_next_night,
    holds_post_burn_segment,
    post_burn_detections,
    restart_job,
    restrict,
)
from .core.post_burn import PostBurnTest, post_burn_tests
from .core.state_store import PendingFit
from .core.tracking_records import Window
from .core.window_batch import WindowJob
from .core.window_fit import PriorEstimate, WindowFitConfig, WindowFitOutcome
from .maneuver_messages import maneuver_event

__all__ = ["BURN_DIRECTIONS", "ERROR_LOG_PERIOD_S", "ManeuverWorker", "location_note", "look_back"]

ERROR_LOG_PERIOD_S = 5.0  # s, least interval between two logs of one recurring error
#: ``maneuver_burn_direction`` -> ``estimate_burn(radial_free=...)``: any direction, no
#: radial component (stationkeeping), or chosen by the data among free / no radial / one
#: stationkeeping axis (``core.maneuver_estimation``, *Choosing the hypothesis*).
BURN_DIRECTIONS: dict[str, bool | None] = {"free": True, "no_radial": False, "auto": None}


def location_note(test: NightTest, new_night: int = 0) -> str:
    """Where the burn of the detection ``test`` was located in its night, for the log.

    ``new_night``: the index of the new night's first observation in the observations
    searched (> 0: the previous night was searched too, ``look_back``). "" when nothing was
    searched (``maneuver_locate`` off); else the plausible
    boundaries (indices of the searched observations, time order: the burn lies before the
    ``latest``-th and after the one before the ``earliest``-th), whether the burn was
    placed in the previous night (``earliest < new_night``), and the best one's statistic,
    or why the search failed.
    """
    if test.location_error:
        return (f"; not located inside the night ({test.location_error}): the burn is taken "
                "to lie before it")
    where = test.location
    if where is None:
        return ""
    nights = "the previous night and the new one" if new_night else "the night"
    if where.latest == 0:
        return f"; located before {nights} (no break inside is plausible)"
    placed = ("in the previous night" if where.earliest < new_night else
              "inside the new night" if new_night else "inside the night")  # fmt: skip
    s = float(where.statistic.min())
    return (f"; located {placed}: first post-burn observation #{where.latest} of {nights} "
            f"(0-based, the new night from #{new_night}; plausible breaks before "
            f"#{where.earliest} to #{where.latest}, best #{where.best}, of "
            f"{len(where.boundaries)} candidates, {len(where.failed)} more not fitted; S "
            f"{s:.1f}, {where.dof} dof)")


def look_back(window: Window, before: PriorEstimate | None, max_prior_age: float
              ) -> tuple[PriorEstimate, int] | None:  # fmt: skip
    """Return the search of ``window``'s burn over its previous night too, if it has one.

    ``before``: the object's estimate before the prior (``ManeuverWorker._before``). Returns
    ``(before, j)``, ``j`` the index of the previous night's first observation in
    ``window.observations`` (``assess_windows``' ``searches``), when the window (restricted
    at its object's cut) holds a previous night with observations (a fixed period may be
    empty) and ``before`` is usable for it as the prior is for the new night
    (``assessable``: with a covariance, older than that night's first observation, by at
    most ``max_prior_age`` s); else None.
    """
    sizes = window.night_sizes
    if before is None or len(sizes) < 2 or not sizes[-2]:
        return None
    end = len(window.observations) - sizes[-1]
    previous = replace(window, observations=window.observations[:end],
                       night_sizes=sizes[:-1])  # fmt: skip
    if assessable(previous, before, max_prior_age):
        return None
    return before, end - sizes[-2]


class ManeuverWorker:
    """The worker-side maneuver methods of ``EstimatorNode`` (module docstring)."""

    _lock: threading.Lock
    _previous: dict[str, PriorEstimate]
    _histories: dict[str, ObjectHistory]
    _new_cuts: list[tuple[str, Epoch]]
    _maneuvers: dict[str, int]
    _detection: bool
    _false_alarm: float
    _radial_free: bool | None
    _refine_windows: int
    _spaces: tuple[str, ...]
    _location: LocationConfig | None
    _max_prior_age: float
    _history_span: float
    _history_max: int
    _fit_workers: FitWorkers | None
    _closing: bool

    def _init_maneuvers(self) -> None:
        """Set up the maneuver state (called once by ``EstimatorNode.__init__``)."""
        #: per object: converged estimates, burns and the track's cut (maneuver_tracking)
        self._histories: dict[str, ObjectHistory] = {}
        self._new_cuts: list[tuple[str, Epoch]] = []  # for the executor: TrackingStore.cut
        self._maneuvers = {"detected": 0, "clear": 0, "failed": 0, "located": 0,
                           "located_previous": 0, "location_failed": 0, "refined": 0,
                           "refinement_kept_back": 0,
                           **dict.fromkeys(NOT_ASSESSED, 0)}  # fmt: skip
        #: per object: the converged estimate before ``_previous``, no burn between them, the
        #: previous night's search (``look_back``); in memory only: none after a restart
        self._before: dict[str, PriorEstimate] = {}
        #: per object: its new night's first index in the observations its latest detection
        #: searched, when the previous night was searched too (for the event's log line)
        self._looked_back: dict[str, int] = {}
        #: per object: the detection whose burn awaits a revision or is refined
        self._open_burns: dict[str, NightTest] = {}

    def _keep_before(self, object_id: str, previous: PriorEstimate | None,
                     fitted: PriorEstimate | None, ordinary: bool) -> None:
        """Update ``_before`` after a fit of ``object_id`` (worker; under the lock).

        ``previous``: the object's estimate before the fit; ``fitted``: the fit's estimate
        (None: it did not converge); ``ordinary``: not a restart after a detection nor the
        window that passed the post-burn test (a burn lies before it). An ordinary fit
        after an older estimate makes that one the look-back estimate; a second state space
        of the same window (same epoch) leaves it; anything else forgets it.
        """
        if fitted is None or previous is None or not ordinary:
            self._before.pop(object_id, None)
        elif previous.epoch < fitted.epoch:
            self._before[object_id] = previous

    def _history(self, object_id: str) -> ObjectHistory:
        """Return the history of ``object_id`` (new and empty at first); under the lock."""
        return self._histories.setdefault(object_id, ObjectHistory(self._history_span,
                                                                   self._history_max))

    def _restricted(self, fit: PendingFit, sites: tuple[Site, ...]
                    ) -> tuple[PendingFit, tuple[Site, ...]]:  # fmt: skip
        """``fit`` without the observations before its object's latest burn (worker)."""
        with self._lock:
            history = self._histories.get(fit.window.object_id)
            cut = None if history is None else history.cut
        window, dropped = restrict(fit.window, cut)
        return (replace(fit, window=window), sites[dropped:]) if dropped else (fit, sites)

    def _plan(self, part: list[tuple[PendingFit, tuple[Site, ...]]], config: WindowFitConfig,
              test: bool) -> tuple[list[tuple[PendingFit, tuple[Site, ...]]],
                                   list[NightTest | None], list[PostBurnTest | None],
                                   list[WindowJob | None], list[NightTest | None]]:  # fmt: skip
        """Return the windows of ``part`` to fit, their tests, jobs and awaited burns (worker).

        ``test``: the windows' new nights are tested (the batch's first space). A detected
        window is restricted to its post-burn observations and restarted
        (``restart_job``), unless the detection awaits its next night
        (``awaits_next_night``: then it comes back ``awaiting`` and its job is None, the
        window is not fitted); so is a later space of that window. The next window of an
        object whose open burn is awaiting is fitted from the pre-burn estimate's state
        (``restart_job`` of the open burn, returned as that window's awaited burn); one
        that passed the post-burn test is fitted without a priori from the test's joint
        fit; the others from the object's latest estimate.
        """
        none: list = [None] * len(part)
        tests, passed = self._assess(part, config) if test else (none, none)
        part = [self._restricted(fit, s) if t is not None and t.detected else (fit, s)
                for (fit, s), t in zip(part, tests, strict=True)]  # fmt: skip
        jobs: list[WindowJob | None] = []
        awaited: list[NightTest | None] = []
        with self._lock:
            for k, ((fit, s), t, ok) in enumerate(zip(part, tests, passed, strict=True)):
                w = fit.window
                opened = self._open_burns.get(w.object_id)
                if t is not None and t.detected:
                    if awaits_next_night(t, self._location):
                        tests[k] = replace(t, awaiting=True)
                        jobs.append(None)
                    else:
                        jobs.append(restart_job(w, s, t))
                    awaited.append(None)
                    continue
                if opened is not None and opened.awaiting:
                    later = w.end - opened.detected_at > 0.0  # holds a night after it
                    jobs.append(restart_job(w, s, opened) if later else None)
                    awaited.append(opened if later else None)
                    continue
                prior = self._previous.get(w.object_id)
                start = (prior if ok is None
                         else PriorEstimate.of_fit(ok.joint, prior, covariance=False))
                jobs.append(WindowJob(w.observations, s, start, w.epoch))
                awaited.append(None)
        return part, tests, passed, jobs, awaited

    def _assess(self, part: list[tuple[PendingFit, tuple[Site, ...]]],
                config: WindowFitConfig) -> tuple[list[NightTest | None],
                                                  list[PostBurnTest | None]]:  # fmt: skip
        """Test the new night of each window of ``part`` for a maneuver (worker; counted).

        A window of a restarted track that holds every post-burn observation (its open burn
        not yet refined: ``refine_left`` 0): by ``post_burn_tests`` (all in one call); the
        others by one ``assess_windows`` call (a fixed boundary's windows in lock-step,
        over the fit workers when there are).
        Returns per window the detection or clear ordinary test (None: not tested, no
        usable prior: ``assessable``, or the test failed, logged; then the window is
        fitted as without the test) and the passed post-burn test (else None). A
        detection cuts the object's windows at the night (``ObjectHistory.cut``; the
        track: by the executor at its next flush, durably with the window's
        ``finish_fit``).
        """
        tests: list[NightTest | None] = [None] * len(part)
        passed: list[PostBurnTest | None] = [None] * len(part)
        if not self._detection:
            return tests, passed
        items, searches, where, after, after_at = [], [], [], [], []
        for k, (fit, sites) in enumerate(part):
            w = fit.window
            with self._lock:
                prior = self._previous.get(w.object_id)
                before = self._before.get(w.object_id)
                opened = self._open_burns.get(w.object_id)
            if opened is not None and opened.awaiting:  # no post-burn estimate to test with
                continue
            # a refined burn passed its post-burn test: its windows get the ordinary one
            if (opened is not None and prior is not None and not opened.refine_left
                    and holds_post_burn_segment(w, opened.first_post)):
                j = len(w.observations) - w.night_sizes[-1]
                after.append((w.observations[:j], sites[:j], w.observations[j:], sites[j:],
                              prior, w.fit_epoch))  # fmt: skip
                after_at.append(k)
                continue
            reason = assessable(w, prior, self._max_prior_age)
            if reason:
                with self._lock:
                    self._maneuvers[reason] += 1
            else:
                items.append((w, sites, prior))
                searches.append(look_back(w, before, self._max_prior_age))
                where.append(k)
        answers = (assess_windows(items, DetectionConfig(self._false_alarm, config),
                                  self._fit_workers, self._location, searches)
                   if items else [])  # fmt: skip
        # per tested window: its new night's index in the observations its burn is searched
        # over (the previous night's size; 0: the new night alone)
        new_night = {k: 0 if look is None else part[k][0].window.night_sizes[-2]
                     for k, look in zip(where, searches, strict=True)}  # fmt: skip
        verdicts: list = (post_burn_tests(after, self._false_alarm, config,
                                          self._fit_workers or 0) if after else [])
        # the post-burn test's detections, located inside their nights (one call)
        burns = [i for i, v in enumerate(verdicts) if isinstance(v, PostBurnTest) and v.detected]
        found = post_burn_detections([(part[after_at[i]][0].window, part[after_at[i]][1],
                                       verdicts[i], after[i][4]) for i in burns],
                                     DetectionConfig(self._false_alarm, config),
                                     self._location) if burns else []  # fmt: skip
        for i, detection in zip(burns, found, strict=True):
            verdicts[i] = detection
        for k, answer in [*zip(where, answers, strict=True),
                          *zip(after_at, verdicts, strict=True)]:
            window = part[k][0].window
            if isinstance(answer, Exception):  # a failed test leaves the fit as it was
                with self._lock:
                    self._maneuvers["failed"] += 1
                self.get_logger().warn(f"{window.object_id}: window {window.sequence} not "
                                       f"tested for a maneuver: {type(answer).__name__}: "
                                       f"{answer}", throttle_duration_sec=ERROR_LOG_PERIOD_S)
                continue
            if isinstance(answer, PostBurnTest):  # passed (the detections are NightTests)
                passed[k] = answer
                with self._lock:
                    self._maneuvers["clear"] += 1
                continue
            tests[k] = answer
            with self._lock:
                self._maneuvers["detected" if answer.detected else "clear"] += 1
                if answer.detected:
                    where, offset = answer.location, new_night.get(k, 0)
                    self._maneuvers["located"] += where is not None and where.earliest > 0
                    self._maneuvers["located_previous"] += (where is not None
                                                            and where.earliest < offset)
                    if where is not None and offset:
                        self._looked_back[window.object_id] = offset
                    self._maneuvers["location_failed"] += bool(answer.location_error)
                    self._history(window.object_id).add_burn(answer.detected_at,
                                                             answer.first_post)  # fmt: skip
                    self._new_cuts.append((window.object_id, answer.first_post))
        return tests, passed

    def _after_fit(self, fit: PendingFit, outcome: WindowFitOutcome | str,
                   start: PriorEstimate | None, detection: NightTest | None,
                   passed: PostBurnTest | None, config: WindowFitConfig,
                   awaited: NightTest | None = None) -> dict:
        """Publish the events of a fitted window (worker): revision 0, 1, 2 or a refinement.

        ``start``: the estimate the fit was started from (its job's prior, for the C_r of
        the post-burn estimate, ``PriorEstimate.of_fit``); ``detection``: the window was
        restarted after it (or not fitted: ``awaiting``); ``passed``: its post-burn test
        passed, so the open burn of its object is estimated again from this fit and then
        refined (``refining``); ``awaited``: the open burn awaiting its first post-burn
        estimate, this fit; none of them: an ordinary window, which refines its object's
        open burn if it is being refined (:meth:`_refine`). Returns the keyword arguments
        of ``StateStore.finish_fit`` for the open burn.
        """
        oid = fit.window.object_id
        converged = isinstance(outcome, WindowFitOutcome) and outcome.converged
        if detection is not None:
            self._publish_event(fit, outcome, start, detection, config)
            # no post-burn estimate yet (awaiting, or the restart fit failed): the burn
            # stays open, with its pre-burn estimate, for the next window's first fit
            opened = detection if converged else replace(detection, awaiting=True)
        elif awaited is not None:
            if not converged:  # the next window tries again
                return {}
            opened = replace(awaited, awaiting=False, revision=awaited.revision + 1)
            self._publish_event(fit, outcome, start, awaited, config, opened.revision)
        elif passed is not None:
            with self._lock:
                test = self._open_burns.pop(oid, None)
            if test is None or not converged:
                return {"close_burn": True}
            return self._pass(fit, outcome, start, test, config)
        else:
            return self._refine(fit, outcome, start, config) if converged else {}
        return self._keep_open(oid, opened)

    def _pass(self, fit: PendingFit, outcome: WindowFitOutcome, start: PriorEstimate | None,
              test: NightTest, config: WindowFitConfig) -> dict:
        """Publish the burn ``test`` again from its post-burn test's passing window; refine it.

        Also the window that stands for the pass (:meth:`_refine`); ``refining`` opens the
        refinement. Returns the keyword arguments of ``StateStore.finish_fit`` for the open burn.
        """
        revision = test.revision + 1
        burn = self._publish_event(fit, outcome, start, test, config, revision)
        return self._keep_open(fit.window.object_id,
                               refining(test, burn, revision, self._refine_windows))

    def _keep_open(self, object_id: str, opened: NightTest | None) -> dict:
        """Store ``opened`` as the open burn of ``object_id`` (None: close it); worker.

        Returns the keyword arguments of ``StateStore.finish_fit`` that make it durable.
        """
        with self._lock:
            if opened is None:
                self._open_burns.pop(object_id, None)
                return {"close_burn": True}
            self._open_burns[object_id] = opened
        return {"open_burn": opened}

    def _refine(self, fit: PendingFit, outcome: WindowFitOutcome, start: PriorEstimate | None,
                config: WindowFitConfig) -> dict:
        """Refine the open burn of an ordinary converged window's object, if it is refined.

        An open burn not refined yet (``refine_left`` 0) takes this window as its post-burn
        test's pass instead (module docstring, :meth:`_pass`). Only the first state space's
        fit counts (a second one is the same window). The burn estimated from this fit is
        published as the next revision when ``refined`` says so (counted ``refined``), else
        kept back (counted ``refinement_kept_back``, logged at info); the open burn is then
        stored with one window less, or closed. Returns the keyword arguments of
        ``StateStore.finish_fit`` ({}: no burn refined).
        """
        oid = fit.window.object_id
        with self._lock:
            test = self._open_burns.get(oid)
        if test is None or test.awaiting or fit.space != self._spaces[0]:
            return {}
        if not test.refine_left:
            # a burn not yet refined whose window does not hold its whole post-burn part
            # (no post-burn test: e.g. a burn located in the previous night, or an awaited
            # one's first fit, with 2-night windows): this window, clear by the ordinary
            # test, stands for the test's pass (the next revision, and the refinement)
            return self._pass(fit, outcome, start, test, config)
        burn, note = self._estimate(outcome, start, test, config)
        publish, after = refined(test, burn)
        with self._lock:
            self._maneuvers["refined" if publish else "refinement_kept_back"] += 1
        if publish:
            self._announce(fit, test, burn, note, test.revision + 1)
        elif not self._closing:  # dv sigma: the root of the dv covariance's trace
            sigma = ("none" if burn is None
                     else f"{1e3 * math.sqrt(np.trace(burn.dv_covariance)):.2f} mm/s")
            self.get_logger().info(
                f"{oid}: maneuver refinement kept back in window {fit.window.sequence}: dv "
                f"sigma {sigma}{note}, not below revision {test.revision}'s "
                f"{1e3 * math.sqrt(test.dv_trace):.2f} mm/s; "
                f"{0 if after is None else after.refine_left} refinement window(s) left")
        return self._keep_open(oid, after)

    def _awaiting_outcome(self, fit: PendingFit, test: NightTest) -> WindowFitOutcome:
        """Return the outcome of a window not fitted: its burn ``test`` awaits the next night.

        ``STATUS_INSUFFICIENT_DATA`` (no estimate: the post-burn part does not fix an orbit
        good enough to restart from, ``awaits_next_night``), with why in its message.
        """
        span = test.detected_at - test.first_post
        least = "" if self._location is None else (
            f" (a restart needs {self._location.min_restart_span:.0f} s after a post-burn "
            "test's detection)")  # fmt: skip
        return WindowFitOutcome(
            STATUS_INSUFFICIENT_DATA,
            f"not fitted: the post-burn part of the burn detected in this window spans "
            f"{span:.0f} s{least} or has no converged fit; the track awaits its next night, "
            "whose first fit estimates the burn", fit.window.fit_epoch, None, "", False,
            float("nan"), 0.0, None)  # fmt: skip

    def _estimate(self, outcome: WindowFitOutcome | str, start: PriorEstimate | None,
                  test: NightTest, config: WindowFitConfig) -> tuple[BurnEstimate | None, str]:
        """Estimate the burn ``test`` from the window's fit ``outcome`` (fitted from ``start``).

        Returns the estimate (None: the fit did not converge, or the estimate failed) and
        the note of the event's log line saying which hypothesis, or why there is none.
        """
        if isinstance(outcome, WindowFitOutcome) and outcome.converged:
            post = PriorEstimate.of_fit(outcome.result, start)
            try:
                burn = estimate_burn(test.prior, post, test.last_pre, test.first_post, config,
                                     radial_free=self._radial_free)  # fmt: skip
            except Exception as error:  # noqa: BLE001 - the event is published without it
                return None, f"; burn not estimated: {type(error).__name__}: {error}"
            return burn, f" ({burn.hypothesis})"
        if test.awaiting:
            return None, "; burn not estimated yet: the track awaits its next night"
        return None, "; burn not estimated: the post-burn fit did not converge"

    def _publish_event(self, fit: PendingFit, outcome: WindowFitOutcome | str,
                       start: PriorEstimate | None, test: NightTest, config: WindowFitConfig,
                       revision: int = 0) -> BurnEstimate | None:
        """Estimate the burn ``test`` detected and publish its ManeuverEvent (worker).

        ``outcome``: the window's fit, the post-burn estimate (fitted from ``start``);
        ``revision`` of the event. Returns the burn's estimate (None: published without).
        """
        burn, note = self._estimate(outcome, start, test, config)
        self._announce(fit, test, burn, note, revision)
        return burn

    def _announce(self, fit: PendingFit, test: NightTest, burn: BurnEstimate | None,
                  note: str, revision: int) -> None:
        """Publish the ManeuverEvent of the burn ``test`` estimated as ``burn`` and log it.

        ``note``: what :meth:`_estimate` said; ``revision`` of the event.
        """
        oid = fit.window.object_id
        event = maneuver_event(oid, test, burn, fit.window.fit_epoch, revision)
        with self._lock:
            new_night = 0 if revision else self._looked_back.pop(oid, 0)
        if self._closing:
            return
        self._events.publish(event)
        a = test.assessment
        self.get_logger().warn(
            f"{oid}: maneuver {'re-estimated' if revision else 'detected'} (revision "
            f"{revision}) in window {fit.window.sequence} (residual chi2 "
            f"{a.residual_chi2:.1f} / gate {a.residual_gate:.1f}, elements "
            f"{a.element_group or 'n/a'}); burn between {test.last_pre.utc_iso()} and "
            f"{test.first_post.utc_iso()}"
            f"{location_note(test, new_night) if not revision else ''}, dv_ric "
            f"{np.round(event.dv_ric, 4).tolist()} m/s{note}")  # fmt: skip
