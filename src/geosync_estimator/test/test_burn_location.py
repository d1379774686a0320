"""A detected burn located inside its night (``core.burn_location``), on simulated burns.

Real scenarios: one object (TDRS 8, two-body) seen from AMOS (~06-15 UTC) in tracklets of
4 observations 60 s apart every 30 min, 2 arcsec noise; the prior is the fit of nights 1-2,
the third night (2005-07-04) is the one tested. The burn falls inside it (10:10 UTC, a
stationkeeping burn's fixed time of day) or in the gap before it (00:00 UTC).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2
from test_maneuver import CONFIG, _estimate, _fit, _nights

from geosync_estimator.core.burn_location import (
    PLAUSIBLE_S,
    BurnLocation,
    LocationConfig,
    candidate_boundaries,
    locate_burns,
)
from geosync_estimator.core.maneuver_detection import NightProblem, assess_night
from geosync_estimator.core.maneuver_tracking import assess_and_locate
from geosync_estimator.core.measurements import Observations
from geosync_estimator.core.window_fit import PriorEstimate
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import Simulation, simulate

IN_NIGHT = "2005-07-04T10:10:00Z"
BEFORE_NIGHT = "2005-07-04T00:00:00Z"
#: s, the scenario's tracklets: 4 observations 60 s apart, a new one every 1,800 s.
CADENCE_S, TRACK_S, TRACK_GAP_S = 60.0, 240.0, 1560.0


def _simulate(dv: Sequence[float], burn_utc: str) -> Simulation:
    obj = {"id": "TDRS-8", "forces": "twobody", "mean_anomaly_deg": 12.5343,
           "maneuvers": [{"utc": burn_utc, "dv_ric_mps": list(dv)}]}
    return simulate(scenario_from_dict({
        "objects": [obj], "noise": {"seed": 3},
        "schedule": {"nights": 3, "cadence_s": CADENCE_S, "track_s": TRACK_S,
                     "track_gap_s": TRACK_GAP_S, "truth_step_s": 300.0}}))  # fmt: skip


def _case(dv: Sequence[float], burn_utc: str, location: LocationConfig | None = None
          ) -> tuple[PriorEstimate, Observations, BurnLocation]:  # fmt: skip
    """The prior, the tested night and the location of its detected burn."""
    sim = _simulate(dv, burn_utc)
    prior = _estimate(_fit(_nights(sim, (0, 1))))
    night = _nights(sim, (2,))
    assessment = assess_night(prior, night, CONFIG)
    assert assessment.detected
    (found,) = locate_burns([NightProblem(prior, night)], CONFIG, location)
    assert isinstance(found, BurnLocation), found
    return prior, night, found


@pytest.fixture(scope="module")
def north_south() -> tuple[PriorEstimate, Observations, BurnLocation]:
    """A 3 m/s cross-track burn at 10:10 UTC (north-south burns are metres per second)."""
    return _case((0.0, 0.0, 3.0), IN_NIGHT)


def _break_after(night: Observations, utc: str) -> int:
    """Index of the first observation after ``utc``."""
    t = Epoch.from_utc_iso(utc)
    return next(k for k, e in enumerate(night.epochs) if e - t > 0.0)


def test_candidates_are_the_breaks_between_tracklets(north_south):
    _, night, found = north_south
    fitted, tails = candidate_boundaries(night.epochs, LocationConfig())
    gaps = np.diff([e - night.epochs[0] for e in night.epochs])
    # the tracklets' own spacing (60 s) is no break, the 1,560 s between them is one, and
    # every such break is a candidate
    assert [j for j in range(1, len(night)) if gaps[j - 1] > 300.0] == fitted[1:] + tails
    assert all(gaps[j - 1] > TRACK_GAP_S - 1.0 for j in fitted[1:] + tails)
    assert fitted[0] == 0 and len(fitted) > 10 and len(tails) == 2  # 30-min tracklet period
    # the fitted ones leave at least min_post_span (3,600 s) after them, the tails less
    span = LocationConfig().min_post_span
    assert all(night.epochs[-1] - night.epochs[j] >= span for j in fitted)
    assert all(night.epochs[-1] - night.epochs[j] < span for j in tails)
    assert list(found.boundaries) == fitted + tails and not found.failed


def test_a_burn_inside_the_night_is_located_at_its_break(north_south):
    """A 3 m/s burn displaces the next tracklet (30 min later) by ~3 m/s x 1,800 s = 5 km
    (~30 arcsec at 36,000 km, 15 sigma per angle): one break off costs S ~ 8 x 15^2, far
    beyond the plausible interval's 6.6, so the interval is the true break alone."""
    _, night, found = north_south
    k = _break_after(night, IN_NIGHT)
    assert found.best == found.earliest == found.latest == k
    stat = dict(zip(found.boundaries, found.statistic, strict=True))
    assert stat[k] == found.statistic.min()
    assert sorted(stat.values())[1] - stat[k] > PLAUSIBLE_S
    # under its own hypothesis S is chi-square(2N - 6 + 3) (the fits' residuals and the
    # position continuity at the burn): within its 1e-4 quantile
    assert found.dof == 2 * len(night) - 6 + 3
    assert stat[k] < chi2.isf(1e-4, found.dof)


def test_the_located_fits_hold_one_side_each(north_south):
    """The post fit is the part from the break, the pre fit the part before it, each at
    the noise: the RMS of n >= 36 angle pairs of 2 arcsec noise has a relative sd of
    1/sqrt(4 n) <= 8 %, so 1.5 x 2 arcsec is > 6 sd away for a fit of one side."""
    _, night, found = north_south
    assert len(found.post_fit.residuals) == len(night) - found.latest
    assert found.post_fit.rms_arcsec < 1.5 * 2.0
    assert found.pre_fit is not None and len(found.pre_fit.residuals) == found.earliest
    assert found.pre_fit.rms_arcsec < 1.5 * 2.0


def test_a_burn_in_the_nights_tail_is_located_there():
    """At 12:50 UTC the night (to 14:37) has four post-burn tracklets left, 1.5 h: with
    ``min_post_span`` 2 h a tail, not fitted alone. Its expected chi-square stands in for
    its fit, and the burn is still located at its break (every other break puts >= 14 min
    of 3 m/s drift, >= 2.5 km, on the wrong side); there is no post-burn fit to restart
    from. (A tail of one or two tracklets is edited out of the night's own fit as an
    outlier -- under 20 % of the night -- so it never fires the test by itself.)"""
    burn = "2005-07-04T12:50:00Z"
    _, night, found = _case((0.0, 0.0, 3.0), burn, LocationConfig(min_post_span=7200.0))
    k = _break_after(night, burn)
    assert night.epochs[-1] - night.epochs[k] < 7200.0
    assert found.best == found.earliest == found.latest == k
    assert found.post_fit is None and found.pre_fit is not None


def test_a_burn_before_the_night_stays_before_it():
    """Every break after the night's start puts post-burn tracklets on the prior's side,
    each ~(3 m/s x 10 h) off it: only k = 0 is plausible."""
    _, _, found = _case((0.0, 0.0, 3.0), BEFORE_NIGHT)
    assert found.best == found.earliest == found.latest == 0
    assert found.pre_fit is None


def test_a_small_in_track_burn_is_located_within_a_tracklet_of_its_break():
    """0.2 m/s in-track moves the object by only ~0.2 m/s x t (360 m, 2 arcsec, after 30
    min), so the residuals alone leave the break uncertain by several tracklets (a free
    post fit bends through pre-burn tracklets next to it: without the continuity term the
    plausible interval reached 5 tracklets early). The continuity term joins the post-burn
    orbit to the pre-burn one at the candidate break: two tracklets (1 h) early, the true
    orbits are dv/n (4 sin n t - 3 n t) = 686 m apart in-track at the true break
    (Clohessy-Wiltshire, n t = 0.26 rad), against in-track sigmas of ~200 m (the 4.5 h
    post-burn arc) and ~70 m (the pre-burn part), so d2 ~ 686^2 / (200^2 + 70^2) = 10.5 >
    PLAUSIBLE_S (6.6): the interval is the break within one tracklet. At the true break the
    term is chi-square(3) (here within its 1e-3 quantile: the seeded noise makes the
    outcome deterministic up to round-off)."""
    _, night, found = _case((0.0, 0.2, 0.0), IN_NIGHT)
    k = _break_after(night, IN_NIGHT)
    per_tracklet = round(TRACK_S / CADENCE_S)
    assert k - per_tracklet <= found.earliest <= k <= found.latest <= k + per_tracklet
    continuity = dict(zip(found.boundaries, found.continuity, strict=True))
    assert continuity[k] < chi2.isf(1e-3, 3)
    assert continuity[k - 2 * per_tracklet] > PLAUSIBLE_S


def test_bad_input_is_an_answer_not_an_exception(north_south):
    prior, night, _ = north_south
    shuffled = night.subset(np.arange(len(night))[::-1])
    later = replace(prior, epoch=night.epochs[-1] + 1.0)
    answers = locate_burns([NightProblem(prior, shuffled), NightProblem(later, night)], CONFIG)
    assert [type(a) for a in answers] == [ValueError] * 2
    assert "time order" in str(answers[0]) and "precede" in str(answers[1])
    for bad in ({"boundary_gap": 0.0}, {"min_post_span": -1.0}):
        with pytest.raises(ValueError):
            LocationConfig(**bad)


def test_a_burn_detected_a_night_late_is_located_in_the_night_before():
    """The burn (3 m/s cross-track, 10:10 UTC on day 1) lies in the night before the one
    tested (day 2, against a fit of days 0-1 that absorbed it): searched over days 1-2
    against the estimate before them (day 0's fit), it is located at its break in day 1."""
    sim = _simulate((0.0, 0.0, 3.0), "2005-07-03T10:10:00Z")
    before = _estimate(_fit(_nights(sim, (0,))))
    prior = _estimate(_fit(_nights(sim, (0, 1))))
    night, searched = _nights(sim, (2,)), _nights(sim, (1, 2))
    plain = assess_and_locate([NightProblem(prior, night)], CONFIG, LocationConfig())
    (answer,) = assess_and_locate([NightProblem(prior, night)], CONFIG, LocationConfig(),
                                  [NightProblem(before, searched)])
    assessment, found = answer
    assert assessment.detected and isinstance(found, BurnLocation)
    k = _break_after(searched, "2005-07-03T10:10:00Z")
    assert found.best == found.earliest == found.latest == k
    # without the look-back the burn is put before the tested night (its first break)
    assert plain[0][1].latest == 0
