"""Characterisation on the simulator's truths: stationkept, drifting and inclined objects.

Element histories are the simulator's true trajectories (default forces, so the natural
drift and precession are in them), sampled daily over four days and converted to hybrid
elements, with a covariance of a typical converged fit (1-sigma 1e-6 rad in longitude, 40 m
in the semimajor axis: ``delta_a`` 1e-6; 1e-6 in the other elements), so each rule meets
real motion, not made-up numbers.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from geosync_estimator.core.characterisation import (
    ACTIVE,
    DRIFT_KEPT,
    DRIFTING,
    INCLINATION_KEPT,
    LIBRATING,
    ElementRecord,
    characterise,
)
from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_propagator.core.elements import convert
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import ObjectSpec
from geosync_sim_sensor.core.scenario_sections import StationkeepingSpec
from geosync_sim_sensor.core.schedule import candidate_stamps
from geosync_sim_sensor.core.simulator import TruthTrajectory

COVARIANCE = np.diag(np.full(6, 1e-6) ** 2)
BASE = ObjectSpec()


def _history(obj: ObjectSpec, days: int = 4) -> tuple[list[ElementRecord], TruthTrajectory]:
    sec, nanosec = Epoch.from_utc_iso(obj.epoch).posix_utc()
    truth = TruthTrajectory(obj, candidate_stamps(sec * 10**9 + nanosec, days * 86_400.0,
                                                  86_400.0))  # fmt: skip
    records = [ElementRecord(e, convert(x, "cartesian", "hybrid",
                                        g=greenwich_sidereal_angle(e), mu=truth.force.mu),
                             COVARIANCE)
               for e, x in zip(truth.epochs, truth.states, strict=True)]  # fmt: skip
    return records, truth


def _geo(longitude_offset_deg: float = 0.0, a_m: float = A_GEO, i_deg: float = 0.02,
         **kw) -> ObjectSpec:  # fmt: skip
    # TDRS 8's epoch; the mean anomaly sets the longitude (raan + argp + M - G at epoch).
    return replace(
        BASE,
        a_m=a_m,
        e=1e-4,
        i_deg=i_deg,
        mean_anomaly_deg=BASE.mean_anomaly_deg + longitude_offset_deg,
        **kw,
    )


def test_a_stationkept_object_is_active():
    records, truth = _history(_geo())
    lon = math.degrees(records[0].hybrid[0])
    kept = _geo(stationkeeping=StationkeepingSpec(longitude_deg=lon, box_deg=0.05,
                                                  inclination_max_deg=0.05))  # fmt: skip
    records, truth = _history(kept)
    result = characterise(records)
    assert result.verdict == ACTIVE
    assert result.inclination_max <= INCLINATION_KEPT
    assert abs(result.drift_rate) <= DRIFT_KEPT
    # With the burns the planner executed (if any fell in the four days) it stays active.
    assert characterise(records, burns=len(truth.burns) + 1).verdict == ACTIVE


def test_a_drifting_object_is_drifting():
    # 50 km above GEO: -3/2 n (50 km / A) = -0.64 deg/day, 13x the kept bound.
    result = characterise(_history(_geo(a_m=A_GEO + 50e3))[0])
    assert result.verdict == DRIFTING
    assert result.drift_rate < -DRIFT_KEPT
    expected = -1.5 * math.sqrt(GM_DEFAULT / A_GEO**3) * 50e3 / A_GEO
    # The mean drift over four days follows the Keplerian value to the size of the
    # perturbations' own drift (J2 and the luni-solar terms: a few per cent at GEO).
    assert result.drift_rate == pytest.approx(expected, rel=0.05)


def test_an_inclined_object_with_slow_drift_is_librating():
    # TDRS 8 (i = 2.65 deg), no burns: not N-S kept, drift within the kept bound.
    result = characterise(_history(BASE)[0])
    assert result.verdict == LIBRATING
    assert result.inclination_min > INCLINATION_KEPT
    assert result.stable_point_deg in (75.1, -105.3)


def test_one_epoch_uses_the_semimajor_axis_drift():
    records, _ = _history(_geo(a_m=A_GEO + 50e3), days=1)
    assert characterise(records).verdict == DRIFTING


def test_bad_history_is_refused():
    records, _ = _history(BASE, days=2)
    with pytest.raises(ValueError, match="at least one"):
        characterise([])
    with pytest.raises(ValueError, match="distinct"):
        characterise([records[0], records[0]])
    with pytest.raises(ValueError, match="burns"):
        characterise(records, burns=-1)
    bad = ElementRecord(records[0].epoch, np.full(6, np.nan), COVARIANCE)
    with pytest.raises(ValueError, match="finite"):
        characterise([bad])
