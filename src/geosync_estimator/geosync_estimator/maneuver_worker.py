"""The estimator node's maneuver steps on its fit worker thread (a mixin of EstimatorNode).

:class:`ManeuverWorker` holds what ``EstimatorNode._run_batch`` does around the window fits
for maneuvers (``core.maneuver_tracking``): each window restricted to the observations after
its object's latest burn, the batch's new nights tested together (``assess_windows``), the
counts and the track's cut of a detection, and the burn's estimate published as a
``ManeuverEvent``. It uses the node's state (its lock, previous estimates, histories,
counters, parameters, logger and the ``maneuvers`` publisher), set up by
``EstimatorNode.__init__``; the module only keeps the node's module short.

Time: epochs are :class:`Epoch`; states GCRF (m, m/s).
"""

from __future__ import annotations

import threading
from dataclasses import replace

import numpy as np

from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

from .core.fit_workers import FitWorkers
from .core.maneuver_detection import DetectionConfig
from .core.maneuver_estimation import estimate_burn
from .core.maneuver_tracking import (
    NightTest,
    ObjectHistory,
    assess_windows,
    assessable,
    restrict,
)
from .core.state_store import PendingFit
from .core.window_fit import PriorEstimate, WindowFitConfig, WindowFitOutcome
from .maneuver_messages import maneuver_event

__all__ = ["ERROR_LOG_PERIOD_S", "ManeuverWorker"]

ERROR_LOG_PERIOD_S = 5.0  # s, least interval between two logs of one recurring error


class ManeuverWorker:
    """The worker-side maneuver methods of ``EstimatorNode`` (module docstring)."""

    _lock: threading.Lock
    _previous: dict[str, PriorEstimate]
    _histories: dict[str, ObjectHistory]
    _new_cuts: list[tuple[str, Epoch]]
    _maneuvers: dict[str, int]
    _detection: bool
    _false_alarm: float
    _radial_free: bool
    _max_prior_age: float
    _history_span: float
    _history_max: int
    _fit_workers: FitWorkers | None
    _closing: bool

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

    def _assess(self, part: list[tuple[PendingFit, tuple[Site, ...]]],
                config: WindowFitConfig) -> list[NightTest | None]:
        """Test the new night of each window of ``part`` for a maneuver (worker; counted).

        One ``assess_windows`` call for all (a fixed boundary's windows in lock-step, over
        the fit workers when there are). None when not tested (detection off, no usable
        prior: ``assessable``) or when the test failed (logged); then the window is fitted
        as without the test. A detection cuts the object's windows at the night
        (``ObjectHistory.cut``; the track: by the executor at its next flush, durably with
        the window's ``finish_fit``).
        """
        tests: list[NightTest | None] = [None] * len(part)
        if not self._detection:
            return tests
        items, where = [], []
        for k, (fit, sites) in enumerate(part):
            with self._lock:
                prior = self._previous.get(fit.window.object_id)
            reason = assessable(fit.window, prior, self._max_prior_age)
            if reason:
                with self._lock:
                    self._maneuvers[reason] += 1
            else:
                items.append((fit.window, sites, prior))
                where.append(k)
        if not items:
            return tests
        answers = assess_windows(items, DetectionConfig(self._false_alarm, config),
                                 self._fit_workers)  # fmt: skip
        for k, answer in zip(where, answers, strict=True):
            window = part[k][0].window
            if isinstance(answer, Exception):  # a failed test leaves the fit as it was
                with self._lock:
                    self._maneuvers["failed"] += 1
                self.get_logger().warn(f"{window.object_id}: window {window.sequence} not "
                                       f"tested for a maneuver: {type(answer).__name__}: "
                                       f"{answer}", throttle_duration_sec=ERROR_LOG_PERIOD_S)
                continue
            tests[k] = answer
            with self._lock:
                self._maneuvers["detected" if answer.detected else "clear"] += 1
                if answer.detected:
                    self._history(window.object_id).add_burn(answer.detected_at,
                                                             answer.first_post)  # fmt: skip
                    self._new_cuts.append((window.object_id, answer.first_post))
        return tests

    def _publish_event(self, fit: PendingFit, outcome: WindowFitOutcome | str,
                       test: NightTest, config: WindowFitConfig) -> None:
        """Estimate the burn ``test`` detected and publish its ManeuverEvent (worker)."""
        oid = fit.window.object_id
        burn, note = None, ""
        if isinstance(outcome, WindowFitOutcome) and outcome.converged:
            r = outcome.result
            post = PriorEstimate(r.epoch, r.cartesian, r.covariance_cartesian, r.method)
            try:
                burn = estimate_burn(test.prior, post, test.last_pre, test.first_post, config,
                                     radial_free=self._radial_free)  # fmt: skip
            except Exception as error:  # noqa: BLE001 - the event is published without it
                note = f"; burn not estimated: {type(error).__name__}: {error}"
        else:
            note = "; burn not estimated: the post-burn fit did not converge"
        event = maneuver_event(oid, test, burn, fit.window.fit_epoch)
        if self._closing:
            return
        self._events.publish(event)
        a = test.assessment
        self.get_logger().warn(
            f"{oid}: maneuver detected in window {fit.window.sequence} (residual chi2 "
            f"{a.residual_chi2:.1f} / gate {a.residual_gate:.1f}, elements "
            f"{a.element_group or 'n/a'}); burn between {test.last_pre.utc_iso()} and "
            f"{test.first_post.utc_iso()}, dv_ric {np.round(event.dv_ric, 4).tolist()} m/s"
            f"{note}")  # fmt: skip
