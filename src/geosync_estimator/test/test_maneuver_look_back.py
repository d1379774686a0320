"""``maneuver_worker.look_back``: when a detected burn is searched over the previous night too.

Windows of hand-made observations (the values do not matter, only epochs and night sizes):
the search is (the estimate before the prior, the previous night's first index) exactly
when the window holds a non-empty previous night (after a cut; a fixed period may be empty)
and that estimate is usable for it as a prior is for a new night (``assessable``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from geosync_estimator.core.maneuver_tracking import restrict
from geosync_estimator.core.tracking import TrackedObservation, Window
from geosync_estimator.core.window_fit import PriorEstimate
from geosync_estimator.maneuver_worker import look_back
from geosync_propagator.core.timescales import Epoch

T0 = Epoch.from_utc_iso("2005-07-02T06:00:00Z")
DAY = 86_400.0
MAX_AGE_S = 30 * DAY
STATE = np.array([4.2e7, 0.0, 0.0, 0.0, 3074.7, 0.0])  # m, m/s: a GEO state (unused)


def _window(nights: Sequence[Sequence[float]]) -> Window:
    """A window whose night k holds observations at ``nights[k]`` hours after day k 06:00."""
    obs = tuple(TrackedObservation("OBJ", "SITE", T0 + (k * DAY + 3600.0 * h), 1.0, 0.5,
                                   1e-5, 1e-5)
                for k, hours in enumerate(nights) for h in hours)  # fmt: skip
    return Window("OBJ", obs, tuple(len(n) for n in nights), 3)


def _before(at_s: float, covariance: bool = True) -> PriorEstimate:
    """An estimate ``at_s`` s after T0 (with a covariance, or none)."""
    return PriorEstimate(T0 + at_s, STATE, np.eye(6) if covariance else None)


def test_the_previous_night_is_searched_against_an_older_estimate():
    window = _window([[0.0, 1.0, 2.0], [0.0, 1.0, 2.0, 3.0]])
    before = _before(-DAY)
    assert look_back(window, before, MAX_AGE_S) == (before, 0)
    three, half = _window([[0.0], [0.0, 1.0], [0.0, 1.0, 2.0]]), _before(0.5 * DAY)
    assert look_back(three, half, MAX_AGE_S) == (half, 1)


@pytest.mark.parametrize(
    ("nights", "before"),
    [
        ([[0.0, 1.0]], _before(-DAY)),  # no previous night in the window
        ([[0.0, 1.0], [0.0]], None),  # no estimate before the prior
        ([[0.0, 1.0], [], [0.0]], _before(-DAY)),  # fixed mode: an empty previous period
        ([[0.0, 1.0], [0.0]], _before(0.0)),  # not older than the previous night
        ([[0.0, 1.0], [0.0]], _before(-DAY, covariance=False)),
        ([[0.0, 1.0], [0.0]], _before(-MAX_AGE_S - 1.0)),  # older than max_prior_age
    ],
)
def test_no_search_without_a_usable_previous_night(nights, before):
    assert look_back(_window(nights), before, MAX_AGE_S) is None


def test_a_window_cut_inside_its_previous_night_searches_from_the_cut():
    """Restricted at a cut (``restrict``), the previous night's part after it is searched,
    against an estimate older than the cut only."""
    window, dropped = restrict(_window([[0.0, 1.0, 2.0], [0.0, 1.0]]), T0 + 1.5 * 3600.0)
    assert dropped == 2 and window.night_sizes == (1, 2)
    older = _before(3600.0)
    assert look_back(window, older, MAX_AGE_S) == (older, 0)
    assert look_back(window, _before(2.0 * 3600.0), MAX_AGE_S) is None
