"""TrackingStore: edge validation by reason, ordering, night splitting, window readiness."""

from __future__ import annotations

import math

import pytest

from geosync_estimator.core import tracking as tr
from geosync_estimator.core.tracking import (
    TrackedObservation,
    TrackingConfig,
    TrackingConfigError,
    TrackingStore,
)
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

T0 = Epoch.from_utc_iso("2005-07-02T06:00:00Z")
HOUR = 3600.0
DAY = 86_400.0
SIGMA = 1e-5  # rad


def _obs(t_s: float, object_id="TDRS-8", site_id="AMOS", az=1.0, el=0.5,
         saz=SIGMA, sel=SIGMA) -> TrackedObservation:
    return TrackedObservation(object_id, site_id, T0 + t_s, az, el, saz, sel)


def _store(**config) -> TrackingStore:
    store = TrackingStore(TrackingConfig(**config))
    store.set_site("AMOS", Site.from_degrees(20.7083, -156.2567, 3058.0, "AMOS"))
    store.set_site("MSSS", Site.from_degrees(20.7, -156.26, 3000.0, "MSSS"))
    return store


def _night(store, day: int, count: int = 5, spacing_s: float = 600.0, **kw):
    return [store.add(_obs(day * DAY + k * spacing_s, **kw)) for k in range(count)]


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        ({"az": math.nan}, tr.REASON_NON_FINITE),
        ({"el": math.inf}, tr.REASON_NON_FINITE),
        ({"saz": math.nan}, tr.REASON_NON_FINITE),
        ({"az": -1e-9}, tr.REASON_AZIMUTH_RANGE),
        ({"az": 2.0 * math.pi}, tr.REASON_AZIMUTH_RANGE),
        ({"el": math.pi / 2 + 1e-9}, tr.REASON_ELEVATION_RANGE),
        ({"el": -math.pi / 2 - 1e-9}, tr.REASON_ELEVATION_RANGE),
        ({"saz": 0.0}, tr.REASON_SIGMA),
        ({"sel": -1e-6}, tr.REASON_SIGMA),
        ({"object_id": ""}, tr.REASON_EMPTY_ID),
        ({"site_id": "NOWHERE"}, tr.REASON_UNKNOWN_SITE),
    ],
)
def test_each_bad_value_is_rejected_with_its_reason(fields, reason):
    store = _store()
    verdict = store.add(_obs(0.0, **fields))
    assert not verdict.accepted and verdict.reason == reason
    assert store.rejected == {reason: 1} and store.accepted == 0


def test_limits_are_inclusive_where_the_message_says_so():
    store = _store()
    assert store.add(_obs(0.0, az=0.0, el=math.pi / 2)).accepted
    assert store.add(_obs(1.0, el=-math.pi / 2)).accepted


def test_duplicate_needs_same_object_site_and_stamp():
    store = _store()
    assert store.add(_obs(10.0)).accepted
    assert store.add(_obs(10.0)).reason == tr.REASON_DUPLICATE
    assert store.add(_obs(10.0 + 1e-7)).reason == tr.REASON_DUPLICATE  # within 1 us
    assert store.add(_obs(10.0, site_id="MSSS")).accepted  # other site
    assert store.add(_obs(10.0, object_id="OTHER")).accepted  # other object
    assert store.add(_obs(10.001)).accepted  # 1 ms later
    assert store.rejected == {tr.REASON_DUPLICATE: 2} and store.accepted == 4


def test_far_future_stamp_is_rejected_relative_to_newest_accepted():
    store = _store(max_future_s=2 * HOUR)
    assert store.add(_obs(0.0)).accepted
    assert store.add(_obs(2 * HOUR + 1.0)).reason == tr.REASON_FUTURE
    assert store.add(_obs(1.5 * HOUR)).accepted
    assert store.add(_obs(3.4 * HOUR)).accepted  # within 2 h of the newest (1.5 h)
    # the newest accepted is store-wide: another object is judged against it too
    assert store.add(_obs(6.0 * HOUR, object_id="OTHER")).reason == tr.REASON_FUTURE


def test_out_of_order_arrivals_are_kept_in_order_and_counted():
    store = _store()
    for t in (0.0, 600.0, 1800.0):
        store.add(_obs(t))
    verdict = store.add(_obs(1200.0))
    assert verdict.accepted and verdict.out_of_order
    assert store.out_of_order == 1 and store.accepted == 4
    (night,) = store.nights("TDRS-8")
    assert [o.epoch - T0 for o in night] == pytest.approx([0.0, 600.0, 1200.0, 1800.0])


def test_nights_split_at_the_gap():
    store = _store(gap_s=3 * HOUR)
    for t in (0.0, 2 * HOUR, 5 * HOUR, 8 * HOUR + 1.0, 9 * HOUR):  # 3 h exactly: same night
        store.add(_obs(t))
    assert [len(n) for n in store.nights("TDRS-8")] == [3, 2]
    assert store.pop_ready() == []  # nights_per_window = 2 and only one closed


def test_window_of_two_closed_nights_slides_by_one():
    store = _store()
    _night(store, 0)
    _night(store, 1)
    assert store.pop_ready() == []  # night 1 still open
    _night(store, 2, count=1)  # closes night 1
    (w1,) = store.pop_ready()
    assert w1.object_id == "TDRS-8" and w1.sequence == 1 and w1.night_sizes == (5, 5)
    assert w1.start - T0 == pytest.approx(0.0) and w1.end - T0 == pytest.approx(DAY + 2400.0)
    assert [o.epoch for o in w1.observations] == sorted(o.epoch for o in w1.observations)
    store.add(_obs(2 * DAY + 600.0))
    assert store.pop_ready() == []
    store.close_nights()  # on demand: closes night 2
    (w2,) = store.pop_ready()
    assert w2.sequence == 2 and w2.night_sizes == (5, 2)
    assert w2.start - T0 == pytest.approx(DAY)
    # the next window is nights (2, 3): nights 0 and 1 were pruned, late arrivals there are
    # refused; one in night 2 is kept (it is not fitted again until night 3 closes)
    assert store.add(_obs(1200.0 + 1.0)).reason == tr.REASON_STALE
    assert store.add(_obs(DAY + 300.0)).reason == tr.REASON_STALE
    assert store.add(_obs(2 * DAY + 300.0)).accepted
    assert [len(n) for n in store.nights("TDRS-8")] == [3]


def test_one_night_windows_and_objects_are_independent():
    store = _store(nights_per_window=1)
    _night(store, 0, object_id="A")
    _night(store, 0, object_id="B", count=3)
    _night(store, 1, object_id="A", count=1)
    (window,) = store.pop_ready()
    assert window.object_id == "A" and window.night_sizes == (5,)
    store.close_nights("B")
    (window,) = store.pop_ready()
    assert window.object_id == "B" and window.night_sizes == (3,)
    assert sorted(store.object_ids()) == ["A"]  # B's only night was used and pruned


@pytest.mark.parametrize(
    "config",
    [{"gap_s": 0.0}, {"gap_s": math.nan}, {"nights_per_window": 0}, {"max_future_s": -1.0}],
)
def test_bad_config_is_refused(config):
    with pytest.raises(TrackingConfigError):
        TrackingConfig(**config)
