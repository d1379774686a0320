"""The estimator's maneuver decision logic without ROS: tests, restarts, the cut, the history.

Pure core: ``maneuver_tracking`` (which windows are tested, the restricted window and its
restart, the bounded history), ``TrackingStore.cut`` (the track after a burn) and its
durability in the ``StateStore`` (schema version 4).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from geosync_estimator.core import maneuver_tracking as mt
from geosync_estimator.core.batch import BatchSettings
from geosync_estimator.core.burn_location import LocationConfig
from geosync_estimator.core.characterisation import ACTIVE, ElementRecord
from geosync_estimator.core.fit_setup import InsufficientDataError
from geosync_estimator.core.fit_workers import FitWorkers
from geosync_estimator.core.maneuver_detection import DetectionConfig
from geosync_estimator.core.post_burn import post_burn_tests
from geosync_estimator.core.state_store import PendingFit, StateStore
from geosync_estimator.core.tracking import (
    REASON_STALE,
    TrackedObservation,
    TrackingConfig,
    TrackingStore,
    Window,
)
from geosync_estimator.core.window_batch import fit_window
from geosync_estimator.core.window_fit import (
    START_IOD,
    START_PREVIOUS,
    PriorEstimate,
    WindowFitConfig,
)
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

T0 = Epoch.from_utc_iso("2005-07-02T06:00:00Z")
DAY = 86_400.0
AMOS = Site.from_degrees(20.7083, -156.2567, 3058.0, "AMOS")


def _obs(t_s: float, object_id: str = "OBJ") -> TrackedObservation:
    return TrackedObservation(object_id, "AMOS", T0 + t_s, 1.0, 0.5, 1e-5, 1e-5)


def _store(**config) -> TrackingStore:
    store = TrackingStore(TrackingConfig(**config))
    store.set_site("AMOS", AMOS)
    return store


def _night(store: TrackingStore, day: int, count: int = 4) -> None:
    for k in range(count):
        assert store.add(_obs(day * DAY + 600.0 * k)).accepted


def _window(days: tuple[int, ...], count: int = 3) -> Window:
    obs = tuple(_obs(d * DAY + 600.0 * k) for d in days for k in range(count))
    return Window("OBJ", obs, (count,) * len(days), 7)


def test_restrict_drops_the_observations_before_the_cut_and_their_nights():
    window = _window((0, 1, 2))
    assert mt.restrict(window, None) == (window, 0)
    assert mt.restrict(window, T0 - 1.0) == (window, 0)
    cut, dropped = mt.restrict(window, T0 + DAY)  # the first observation of night 2
    assert dropped == 3 and cut.night_sizes == (3, 3) and cut.sequence == 7
    assert cut.observations == window.observations[3:]
    part, dropped = mt.restrict(window, T0 + DAY + 1.0)  # inside night 2: part of it stays
    assert dropped == 4 and part.night_sizes == (2, 3)


def test_a_window_holds_the_post_burn_segment_while_its_first_night_is_the_cut():
    window = mt.restrict(_window((0, 1, 2)), T0 + DAY)[0]  # post-burn nights 1, 2
    assert mt.holds_post_burn_segment(window, T0 + DAY)
    assert not mt.holds_post_burn_segment(_window((1, 2)), T0 + DAY + 600.0)  # cut later
    assert not mt.holds_post_burn_segment(_window((2, 3)), T0 + DAY)  # night 1 has left
    assert not mt.holds_post_burn_segment(_window((1,)), T0 + DAY)  # no night before it


def test_only_windows_with_a_usable_prior_are_tested():
    window = _window((0, 1))
    state = np.array([4.2e7, 0.0, 0.0, 0.0, 3074.6, 0.0])
    with_cov = PriorEstimate(T0 + 0.5 * DAY, state, np.eye(6))
    assert mt.assessable(window, None, 1e9) == mt.NO_PRIOR
    assert mt.assessable(window, PriorEstimate(T0, state), 1e9) == mt.NO_COVARIANCE
    assert mt.assessable(window, with_cov, 1e9) == ""
    assert mt.assessable(window, with_cov, 0.25 * DAY) == mt.TOO_OLD  # gap 0.5 day
    later = PriorEstimate(T0 + DAY, state, np.eye(6))  # the night's first observation
    assert mt.assessable(window, later, 1e9) == mt.NOT_OLDER
    empty = Window("OBJ", window.observations, (6, 0), 1)  # a fixed period without data
    assert mt.assessable(empty, with_cov, 1e9) == mt.EMPTY_NIGHT


def test_the_history_is_bounded_replaces_an_epoch_and_keeps_burns_inside_it():
    history = mt.ObjectHistory(span=10 * DAY, max_records=3)
    hybrid, cov = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]), np.eye(6) * 1e-10

    def rec(day: float, lam: float = 1.0) -> ElementRecord:
        return ElementRecord(T0 + day * DAY, hybrid + [lam - 1.0, 0, 0, 0, 0, 0], cov)

    assert history.add(rec(0)) == T0
    history.add_burn(T0 + 0.5 * DAY, T0 + 0.4 * DAY)
    history.add(rec(1))
    history.add(rec(1, lam=1.1))  # the other space's estimate of the same window
    assert [r.hybrid[0] for r in history.records] == [1.0, 1.1]
    assert history.characterise().verdict == ACTIVE and history.characterise().burns == 1
    history.add(rec(2))
    assert history.add(rec(3)) == T0 + DAY  # at most 3: the first one is forgotten ...
    assert history.burns == [] and history.cut == T0 + 0.4 * DAY  # ... and the burn in it
    assert history.add(rec(14)) == T0 + 14 * DAY  # 10 days: only the newest is left
    assert len(history.records) == 1
    with pytest.raises(ValueError, match="span"):
        mt.ObjectHistory(span=0.0, max_records=1)


def test_a_cut_track_makes_post_burn_windows_only_and_refuses_earlier_arrivals(tmp_path):
    """Silence mode, three nights per window: the window of nights (0, 1, 2) was emitted
    and night 2 had the burn. After the cut, the next window is nights (2, 3), shorter than
    three (the post-burn nights), then (2, 3, 4); the cut survives a restart (state store)
    and applying it again there changes nothing."""
    store = _store(nights_per_window=3)
    state = StateStore(tmp_path, settings=store.config.window_settings())
    for day in range(4):
        _night(store, day)
    (first,) = store.pop_ready()
    assert first.night_sizes == (4, 4, 4)
    cut = T0 + 2 * DAY
    assert store.cut("OBJ", cut) == 4  # night 1 (night 0 was pruned with the window)
    assert store.cut("OBJ", cut) == 0  # idempotent
    assert store.add(_obs(2 * DAY - 600.0)).reason == REASON_STALE
    state.commit(store.reference, store.pop_changes())
    state.close()
    saved = StateStore(tmp_path, settings=store.config.window_settings()).load()
    restored = _store(nights_per_window=3)
    restored.restore(saved.reference, saved.marks, saved.observations)
    assert saved.marks["OBJ"].restarted
    assert restored.cut("OBJ", cut) == 0
    for s in (store, restored):
        _night(s, 4)
        (window,) = s.pop_ready()
        assert window.night_sizes == (4, 4) and window.start - cut >= 0.0
        _night(s, 5)
        assert s.pop_ready()[0].night_sizes == (4, 4, 4)


def test_a_cut_in_fixed_mode_keeps_earlier_periods_out_of_later_windows():
    store = _store(window_mode="fixed", close_latency=0.0, nights_per_window=2)
    for day in range(3):
        _night(store, day)
    store.pop_ready()
    store.cut("OBJ", T0 + 2 * DAY)
    _night(store, 3)
    (window,) = store.pop_ready()  # the midnight before day 3: the periods of days 1, 2
    assert window.night_sizes == (0, 4) and window.start - (T0 + 2 * DAY) >= 0.0


def test_the_maneuver_bookkeeping_is_durable_in_one_transaction(tmp_path):
    state = StateStore(tmp_path)
    window = _window((0,))
    prior = PriorEstimate(T0, np.array([4.2e7, 0.0, 0.0, 0.0, 3074.6, 0.0]), None)
    records = [ElementRecord(T0 + k * DAY, np.arange(6.0) + k, np.eye(6) * (k + 1))
               for k in range(3)]  # fmt: skip
    state.save_prior("OBJ", prior)
    for k, record in enumerate(records):
        state.finish_fit(PendingFit(window, "hybrid"), None, record=record,
                         keep_from=records[max(k - 1, 0)].epoch)  # keep two at most
    state.finish_fit(PendingFit(window, "hybrid"), None, drop_prior=True, cut=T0 + DAY,
                     burn=T0 + 1.5 * DAY)  # fmt: skip
    state.close()
    saved = StateStore(tmp_path).load()
    assert saved.priors == {} and saved.cuts == {"OBJ": T0 + DAY}
    assert saved.burns == {"OBJ": [T0 + 1.5 * DAY]}
    assert [r.epoch for r in saved.history["OBJ"]] == [r.epoch for r in records[1:]]
    for got, want in zip(saved.history["OBJ"], records[1:], strict=True):
        assert np.array_equal(got.hybrid, want.hybrid)  # JSON round-trips doubles exactly
        assert np.array_equal(got.covariance, want.covariance)


# --- one real burn: the test and the restart job (two-body, 2 arcsec, as bench_maneuvers) --
BURN_UTC = "2005-07-04T00:00:00Z"
FIT = WindowFitConfig(forces="twobody", settings=BatchSettings(step=60.0))


@pytest.fixture(scope="module")
def burner():
    sim = simulate(scenario_from_dict({
        "objects": [{"id": "OBJ", "forces": "twobody",
                     "maneuvers": [{"utc": BURN_UTC, "dv_ric_mps": [0.0, 0.05, 0.0]}]}],
        "noise": {"seed": 5}, "schedule": {"nights": 3, "cadence_s": 600.0}}))  # fmt: skip
    start = Epoch.from_utc_iso("2005-07-02T00:00:00Z")
    nights: dict[int, list[TrackedObservation]] = {}
    for o in sim.observations:
        epoch = Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec)
        nights.setdefault(int((epoch - start) // DAY), []).append(TrackedObservation(
            "OBJ", "AMOS", epoch, o.azimuth, o.elevation, o.sigma_azimuth, o.sigma_elevation))
    site = {s.site_id: Site(s.latitude, s.longitude, s.height, s.site_id) for s in sim.sites}
    return [tuple(nights[k]) for k in sorted(nights)], site["AMOS"]


def _prior(nights, site: Site) -> PriorEstimate:
    """The converged estimate of the first two nights (the pre-burn prior)."""
    r = fit_window(nights[0] + nights[1], [site] * (len(nights[0]) + len(nights[1])),
                   "hybrid", None, FIT).result  # fmt: skip
    return PriorEstimate(r.epoch, r.cartesian, r.covariance_cartesian)


def test_a_burn_night_is_detected_and_its_restart_job_is_post_burn_only(burner):
    nights, site = burner
    prior = _prior(nights, site)
    window = Window("OBJ", nights[1] + nights[2], (len(nights[1]), len(nights[2])), 2)
    sites = (site,) * len(window.observations)
    assert mt.assessable(window, prior, FIT.max_prior_age) == ""
    test = mt.assess_window(window, sites, prior, DetectionConfig(window=FIT))
    assert test.detected
    assert test.last_pre == nights[1][-1].epoch and test.first_post == nights[2][0].epoch
    post, dropped = mt.restrict(window, test.first_post)
    assert dropped == len(nights[1]) and post.observations == nights[2]
    job = mt.restart_job(post, sites[dropped:], test)
    assert job.prior is not None and job.prior.covariance is None  # a start, no a priori
    assert job.prior.epoch == test.assessment.post_fit.epoch
    assert job.observations == nights[2] and job.epoch is None
    assert mt.restart_label(START_PREVIOUS) == "post-burn restart from the night's own fit"
    assert mt.restart_label(START_IOD) == "post-burn restart from the circular GEO IOD"
    assert math.isfinite(test.assessment.residual_chi2)


def test_a_post_burn_detection_is_a_night_test_from_the_segment_to_the_night(burner):
    nights, site = burner
    window = Window("OBJ", nights[1] + nights[2], (len(nights[1]), len(nights[2])), 2)
    segment, night = nights[1], nights[2]
    r = fit_window(segment, [site] * len(segment), "hybrid", None, FIT).result
    start = PriorEstimate(r.epoch, r.cartesian, r.covariance_cartesian)
    (found,) = post_burn_tests([(segment, [site] * len(segment), night, [site] * len(night),
                                 start, None)], 1e-4, FIT)  # fmt: skip
    assert found.detected  # the 5 cm/s burn between nights 1 and 2
    test = mt.post_burn_detection(window, found, 1e-4)
    assert test.detected and test.assessment.residual_chi2 == found.statistic
    assert (test.assessment.residual_dof, test.assessment.residual_gate) == (6, found.gate)
    assert test.assessment.element_group == "" and np.isnan(test.assessment.element_chi2).all()
    assert test.assessment.post_fit is found.night  # the restart of the new burn
    assert (test.last_pre, test.first_post, test.detected_at) == (
        segment[-1].epoch, night[0].epoch, night[-1].epoch)
    assert test.prior.epoch == found.segment.epoch and test.prior.covariance is not None
    assert test.location is None and not mt.awaits_next_night(test, None)
    # located against the segment's fit (every 300 s step of the night is a candidate
    # break: its float steps exceed boundary_gap by round-off); the 5 cm/s burn before the
    # night is plausible there (earliest 0: last_pre, the pre-burn estimate the segment's
    # fit), the restart starts at the latest plausible break, from the location's fit
    sites = (site,) * len(window.observations)
    (where,) = mt.post_burn_detections([(window, sites, found, start)],
                                       DetectionConfig(1e-4, FIT), LocationConfig())
    assert where.location is not None and where.location.earliest == 0
    assert (where.last_pre, where.first_post) == (test.last_pre,
                                                  night[where.location.latest].epoch)
    assert where.assessment.post_fit is where.location.post_fit is not None
    assert where.assessment.residual_chi2 == found.statistic
    np.testing.assert_array_equal(where.prior.cartesian, test.prior.cartesian)
    # the hours after first_post restart the track; a longer least span, or no converged
    # post-burn fit, awaits the next night
    span = where.detected_at - where.first_post
    assert span >= LocationConfig().min_restart_span, span
    assert not mt.awaits_next_night(where, LocationConfig())
    longer = LocationConfig(min_restart_span=span + 1.0)
    assert mt.awaits_next_night(where, longer)
    assert not mt.awaits_next_night(replace(where, assessment=replace(
        where.assessment, message="")), longer)  # the ordinary test's: a restart
    tail = replace(where, assessment=replace(where.assessment, post_fit=None))
    assert mt.awaits_next_night(tail, None)
    # awaiting, the next window starts from the pre-burn estimate's state, no a priori
    job = mt.restart_job(window, sites, replace(where, awaiting=True))
    assert job.prior.covariance is None and job.prior.epoch == where.prior.epoch
    np.testing.assert_array_equal(job.prior.cartesian, where.prior.cartesian)


@pytest.mark.slow
def test_windows_are_assessed_together_and_over_worker_processes(burner):
    # The burn window at a fixed boundary (1 h after its night), its copy with the night cut
    # to 2 observations (too few for the night's fit: the error in its slot, from a worker
    # as a RuntimeError naming it), the burn window again: in the worker processes each
    # chunk runs the same deterministic
    # computation (2 windows per chunk: below LOCK_STEP_MIN, evaluated one at a time as
    # here), so the answers are bit for bit those of this process.
    nights, site = burner
    prior = _prior(nights, site)
    boundary = nights[2][-1].epoch + 3600.0
    window = Window("OBJ", nights[1] + nights[2], (len(nights[1]), len(nights[2])), 2,
                    boundary)  # fmt: skip
    short = Window("OBJ", nights[1] + nights[2][:2], (len(nights[1]), 2), 2, boundary)
    items = [(w, (site,) * len(w.observations), prior) for w in (window, short, window)]
    config = DetectionConfig(window=FIT)
    here = mt.assess_windows(items, config)
    assert isinstance(here[1], InsufficientDataError)
    assert here[0].detected and here[0].assessment.epoch == boundary
    assert here[0].first_post == nights[2][0].epoch
    assert here[0].detected_at == nights[2][-1].epoch  # the detection: the night's end
    pool = FitWorkers(2)
    try:
        there = mt.assess_windows(items, config, pool)
    finally:
        pool.close()
    assert isinstance(there[1], RuntimeError)  # the original named (it does not pickle)
    assert str(there[1]) == f"InsufficientDataError: {here[1]}"
    for a, b in ((here[0], there[0]), (here[2], there[2])):
        assert (a.assessment.residual_chi2, a.first_post, a.last_pre) == (
            b.assessment.residual_chi2, b.first_post, b.last_pre)
        np.testing.assert_array_equal(a.assessment.element_chi2, b.assessment.element_chi2)
        np.testing.assert_array_equal(a.assessment.post_fit.state, b.assessment.post_fit.state)
