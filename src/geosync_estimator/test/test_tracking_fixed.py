"""TrackingStore in fixed-window mode: a network that watches objects around the clock."""

from __future__ import annotations

import math

import pytest

from geosync_estimator.core import tracking as tr
from geosync_estimator.core.tracking import (
    PERIOD_ORIGIN,
    TrackedObservation,
    TrackingConfig,
    TrackingConfigError,
    TrackingStore,
)
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

DAY = 86_400.0
HOUR = 3600.0
DAY0 = 2009  # the period index of 2005-07-02 (days since 2000-01-01)
T0 = PERIOD_ORIGIN + DAY0 * DAY  # boundary DAY0 (SI days after the origin, module docstring)
#: s; the store's boundaries are its reference + (origin - reference) + k period: |origin -
#: reference| ~ DAY0 days = 1.7e8 s, where a float64 is 3e-8 s apart, and a handful of
#: roundings of that size (< 3e-7 s) separate them from T0 + k DAY computed here.
EPOCH_TOL_S = 1e-6
SITES = ("AMOS", "TEIDE", "SSO")  # Hawaii, Canary Islands, Australia: the clock covered
SIGMA = 1e-5


def _obs(t_s: float, object_id: str = "TDRS-8", site_id: str = "AMOS") -> TrackedObservation:
    return TrackedObservation(object_id, site_id, T0 + t_s, 1.0, 0.5, SIGMA, SIGMA)


def _near(epoch: Epoch, expected: Epoch) -> bool:
    return abs(epoch - expected) < EPOCH_TOL_S


def _store(**config) -> TrackingStore:
    store = TrackingStore(TrackingConfig(window_mode="fixed", **config))
    for site_id, lat, lon in (("AMOS", 20.7, -156.3), ("TEIDE", 28.3, -16.5),
                              ("SSO", -31.3, 149.1)):  # fmt: skip
        store.set_site(site_id, Site.from_degrees(lat, lon, 2000.0, site_id))
    return store


def _around_the_clock(days: float, spacing_s: float = 600.0, start_s: float = 60.0,
                      object_id: str = "TDRS-8") -> list[TrackedObservation]:
    """One observation per ``spacing_s`` for ``days``, the three sites taking turns."""
    count = round(days * DAY / spacing_s)
    return [_obs(start_s + k * spacing_s, object_id, SITES[k % 3]) for k in range(count)]


def test_around_the_clock_silence_never_closes_but_fixed_periods_do():
    observations = _around_the_clock(3.0)
    silence = TrackingStore(TrackingConfig())
    fixed = _store(close_latency=0.0)
    for store in (silence, fixed):
        for site in SITES:
            store.set_site(site, fixed.sites[site])
        assert all(store.add(o).accepted for o in observations)
    assert silence.pop_ready() == []  # no 3 h silence: one endless night
    windows = fixed.pop_ready()
    # the observations of day 2 close boundaries DAY0+1 (window: day 0 alone, the one
    # before was empty) and DAY0+2 (days 0, 1); day 2 is still open
    assert [(w.sequence, w.night_sizes) for w in windows] == [(1, (0, 144)), (2, (144, 144))]
    assert _near(windows[0].epoch, T0 + DAY) and _near(windows[1].epoch, T0 + 2 * DAY)
    assert [w.fit_epoch for w in windows] == [w.epoch for w in windows]
    assert fixed.closed_boundary == DAY0 + 2
    assert fixed.retained == 2 * 144  # day 0 pruned: the next window is days 1 and 2


def test_windows_closed_at_one_boundary_share_its_epoch():
    store = _store()
    for oid in ("A", "B", "C"):
        store.add(_obs(3 * HOUR, oid))
    store.add(_obs(DAY + 2 * HOUR, "D"))  # beyond boundary 1 + latency (30 min): closes it
    windows = store.pop_ready()
    assert sorted(w.object_id for w in windows) == ["A", "B", "C"]
    assert len({w.epoch for w in windows}) == 1 and _near(windows[0].epoch, T0 + DAY)


def test_a_period_closes_by_the_clock_by_any_stamp_or_on_demand():
    store = _store(close_latency=HOUR)
    store.add(_obs(2 * HOUR))
    store.advance_clock(T0 + 3650 * DAY)  # a replay of old data: the wall clock is not live
    assert store.pop_ready() == [] and store.closed_boundary == DAY0
    store.advance_clock(T0 + DAY + HOUR - 1.0)  # not yet past end + latency
    assert store.pop_ready() == []
    store.advance_clock(T0 + DAY + HOUR + EPOCH_TOL_S)
    (window,) = store.pop_ready()
    assert _near(window.epoch, T0 + DAY)

    store = _store(close_latency=HOUR)
    store.add(_obs(2 * HOUR))
    store.add(_obs(DAY + HOUR - 1.0, "OTHER"))  # within the latency: still open
    assert store.pop_ready() == []
    store.add(_obs(DAY + HOUR + EPOCH_TOL_S, "OTHER"))  # another object: the replay clock
    (window,) = store.pop_ready()
    assert window.object_id == "TDRS-8"

    store = _store()
    store.add(_obs(2 * HOUR))
    store.close_nights()  # end of a replay: the period of the latest observation closes
    (window,) = store.pop_ready()
    assert _near(window.epoch, T0 + DAY)
    with pytest.raises(ValueError, match="every object"):
        store.close_nights("TDRS-8")


def test_when_every_site_is_silent_the_clock_closes_the_last_window_with_data():
    store = _store(close_latency=HOUR)  # N = 2: the last window holding day 0 ends day 2
    store.add(_obs(23 * HOUR))
    store.advance_clock(T0 + 2 * DAY + HOUR + EPOCH_TOL_S)  # 2 periods + latency: live
    assert [w.night_sizes for w in store.pop_ready()] == [(0, 1), (1, 0)]
    assert store.retained == 0


def test_late_observations_are_fitted_next_or_refused_counted():
    store = _store(close_latency=0.0)
    store.add(_obs(HOUR))
    store.add(_obs(DAY + HOUR))  # closes boundary 1
    (first,) = store.pop_ready()  # periods -1 and 0
    # late, into day 0 (closed): the next window (periods 0 and 1) covers it
    late = store.add(_obs(2 * HOUR))
    assert late.accepted and store.late_into_closed == 1
    store.add(_obs(2 * DAY + HOUR))  # closes boundary 2: days 0 and 1
    (second,) = store.pop_ready()
    assert second.night_sizes == (2, 1) and _obs(2 * HOUR) in second.observations
    # day 0 is now behind every window still to close: refused, counted
    assert store.add(_obs(3 * HOUR)).reason == tr.REASON_STALE
    assert store.rejected == {tr.REASON_STALE: 1} and store.late_into_closed == 1
    assert first.observations == (_obs(HOUR),)


def test_a_gap_of_days_makes_no_empty_windows():
    store = _store(close_latency=0.0, nights_per_window=1)
    store.add(_obs(HOUR))
    store.add(_obs(10 * DAY + HOUR))  # ten days later: closes boundaries 1..10
    (window,) = store.pop_ready()  # only boundary 1 has anything in its window
    assert _near(window.epoch, T0 + DAY) and window.sequence == 1
    assert store.closed_boundary == DAY0 + 10
    store.add(_obs(11 * DAY + HOUR))
    (window,) = store.pop_ready()
    assert _near(window.epoch, T0 + 11 * DAY) and window.sequence == 2
    assert window.observations == (_obs(10 * DAY + HOUR),)


def test_alignment_and_period_place_the_boundaries():
    store = _store(window_period=12 * HOUR, window_alignment=6 * HOUR, close_latency=0.0)
    store.add(_obs(HOUR))  # period [-6 h, 6 h) of T0
    store.add(_obs(7 * HOUR))  # closes the boundary at T0 + 6 h
    (window,) = store.pop_ready()
    assert _near(window.epoch, T0 + 6 * HOUR)


def test_changes_restore_the_same_windows_as_an_uninterrupted_store():
    observations = [o for oid in ("A", "B") for o in _around_the_clock(4.0, 1800.0,
                                                                      object_id=oid)]
    observations.sort(key=lambda o: o.epoch)
    half = len(observations) * 5 // 8  # inside day 2
    whole = _store()
    for o in observations:
        whole.add(o)
    whole.close_nights()

    first = _store()
    for o in observations[:half]:
        first.add(o)
    early = first.pop_ready()
    changes = first.pop_changes()
    assert changes.closed_boundary == DAY0 + 2
    kept = [(t, o) for t, o in changes.added if t >= changes.marks[o.object_id].horizon]
    second = _store()
    second.restore(first.reference, changes.marks, kept, changes.closed_boundary)
    assert second.retained == first.retained
    for o in observations[half:]:
        assert second.add(o).accepted
    second.close_nights()
    def order(windows):  # objects in any order at one boundary (a restored dict's)
        return sorted(windows, key=lambda w: (w.epoch.tt_jd(), w.object_id))

    assert order(early + second.pop_ready()) == order(whole.pop_ready())


@pytest.mark.parametrize(
    "config",
    [{"window_mode": "nightly"}, {"window_period": 0.0}, {"window_period": math.inf},
     {"window_alignment": math.nan}, {"close_latency": -1.0}],
)  # fmt: skip
def test_bad_fixed_config_is_refused(config):
    with pytest.raises(TrackingConfigError):
        TrackingConfig(**config)


def test_silence_mode_windows_keep_the_last_observation_as_epoch():
    window = tr.Window("X", (_obs(0.0), _obs(60.0)), (2,), 1)
    assert window.epoch is None and window.fit_epoch == T0 + 60.0
    assert isinstance(window.fit_epoch, Epoch)
