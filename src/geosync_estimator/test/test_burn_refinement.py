"""``core.burn_refinement``: which later estimates of a burn are published, and when it closes.

Real estimates: TDRS 8 (two-body) with a 5 cm/s in-track burn between nights 2 and 3
(``test_maneuver``'s scenario); the pre-burn estimate is the fit of nights 1-2, the post-burn
ones fits of night 3 alone and of nights 3-4 (``_estimate``/``_fit``), so the burn estimated
from the longer arc has the tighter dv covariance.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_maneuver import BURN_UTC, CONFIG, WINDOW, _estimate, _fit, _nights, _simulate

from geosync_estimator.core.burn_refinement import REFINE_WINDOWS, refined, refining
from geosync_estimator.core.maneuver_detection import assess_night
from geosync_estimator.core.maneuver_estimation import BurnEstimate, estimate_burn
from geosync_estimator.core.maneuver_tracking import NightTest


@pytest.fixture(scope="module")
def burns() -> tuple[NightTest, BurnEstimate, BurnEstimate]:
    """The detection, and the burn estimated from one post-burn night and from two."""
    sim = _simulate((0.0, 0.05, 0.0), nights=4, seed=3)
    before = _nights(sim, (0, 1))
    prior = _estimate(_fit(before))
    night = _nights(sim, (2,))
    assessment = assess_night(prior, night, CONFIG)
    assert assessment.detected, BURN_UTC
    test = NightTest(assessment, prior, before.epochs[-1], night.epochs[0], night.epochs[-1])
    one, two = (estimate_burn(prior, _estimate(_fit(_nights(sim, days))), test.last_pre,
                              test.first_post, WINDOW, radial_free=None)
                for days in ((2,), (2, 3)))  # fmt: skip
    return test, one, two


def _trace(burn: BurnEstimate) -> float:
    return float(np.trace(burn.dv_covariance))


def test_the_longer_arc_gives_the_tighter_estimate(burns):
    """The premise of the rule: a second post-burn night shrinks the dv covariance (the
    information of two nights is at least that of one, for the same pre-burn estimate)."""
    _, one, two = burns
    assert _trace(two) < _trace(one)


def test_a_tighter_estimate_is_published_and_a_wider_one_is_not(burns):
    test, one, two = burns
    opened = refining(test, one, revision=1)
    assert (opened.revision, opened.refine_left, opened.dv_trace) == (1, REFINE_WINDOWS,
                                                                      _trace(one))
    publish, after = refined(opened, two)
    assert publish and after.revision == 2 and after.dv_trace == _trace(two)
    assert after.refine_left == REFINE_WINDOWS - 1
    publish, later = refined(after, one)  # wider than the published one: kept back
    assert not publish and later.revision == 2 and later.dv_trace == _trace(two)
    publish, _ = refined(later, None)  # an estimate that failed is never published
    assert not publish


def test_the_burn_closes_after_its_windows(burns):
    test, one, two = burns
    state = refining(test, None, revision=1, windows=2)  # revision 1 without a dv
    assert state.dv_trace == float("inf")
    publish, state = refined(state, one)  # any estimate beats none
    assert publish and state is not None and state.refine_left == 1
    publish, state = refined(state, two)
    assert publish and state is None  # the last window: closed after publishing
    assert refining(test, one, revision=1, windows=0) is None


def test_bad_input_is_refused(burns):
    test, one, _ = burns
    with pytest.raises(ValueError, match="windows"):
        refining(test, one, revision=1, windows=-1)
    with pytest.raises(ValueError, match="not being refined"):
        refined(replace(test, refine_left=0), one)
