"""Shared scenario: TDRS 8 (the paper's Table 1) seen from AMOS (Maui) for two nights.

Two-body force fixtures keep the default run fast; the full force model scenario
(gravity 4x4, Sun, Moon, SRP) is used by the slow tests only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from geosync_estimator.core.batch import force_cache_size
from geosync_estimator.core.measurements import ARCSEC, Observations
from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.elements import convert
from geosync_propagator.core.ephemeris import propagate_states
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.observation import Site, predict_azel
from geosync_propagator.core.timescales import Epoch

EPOCH = "2005-07-02T00:00:00"
# Table 1 of the paper: TDRS 8 osculating elements at 2005-07-02 00:00 UTC.
TDRS8_KEPLER = (42_163_920.3, 0.00027562, math.radians(2.6491), math.radians(263.9230),
                math.radians(189.3889), math.radians(12.5343))
TDRS8_SRP = {"mass": 1733.4973, "area": 65.65, "cr": 1.38251}
AMOS = Site.from_degrees(20.7083, -156.2567, 3058.0, "AMOS")
FULL_FORCES = "gravity4x4,sun,moon,srp"
# Maui is UTC-10 h: 06:00-14:00 UTC is 20:00-04:00 local, dark in July.
NIGHT_S = (6 * 3600.0, 14 * 3600.0)


@dataclass
class Scenario:
    epoch: Epoch
    force: ForceModel
    truth: np.ndarray  # GCRF state at epoch
    observations: Observations
    times: np.ndarray  # s since epoch


def night_times(spacing_s: float) -> np.ndarray:
    night = np.arange(NIGHT_S[0], NIGHT_S[1] + 1.0, spacing_s)
    return np.concatenate([night, 86_400.0 + night])


def make_scenario(spec: str, spacing_s: float = 180.0, noise_arcsec: float = 0.0,
                  seed: int = 1, kepler=TDRS8_KEPLER) -> Scenario:
    epoch = Epoch.from_utc_iso(EPOCH)
    force = ForceModel.from_spec(epoch, spec, **TDRS8_SRP,
                                 cache_size=force_cache_size(2 * 86_400.0))
    truth = convert(np.array(kepler), "keplerian", "cartesian", mu=force.mu)
    cowell = make_model("cartesian", SiderealClock(0.0), force.mu)
    times = night_times(spacing_s)
    epochs = [epoch + t for t in times]

    def provider(eps, offsets):
        t = np.array([e - epoch for e in eps]) + offsets
        return propagate_states(cowell, force, truth, t, step=60.0)

    pred = predict_azel(AMOS, epochs, provider)
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, noise_arcsec * ARCSEC, (2, times.size))
    sigma = max(noise_arcsec, 2.0) * ARCSEC
    obs = Observations.build(epochs, pred.azimuth + noise[0], pred.elevation + noise[1],
                             sigma, sigma, AMOS)
    return Scenario(epoch, force, truth, obs, times)


def perturbed_start(truth: np.ndarray, pos_m: float = 3000.0, vel_ms: float = 0.2,
                    seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return truth + np.concatenate([rng.normal(0.0, pos_m / math.sqrt(3), 3),
                                   rng.normal(0.0, vel_ms / math.sqrt(3), 3)])


@pytest.fixture(scope="session")
def twobody_scenario() -> Scenario:
    return make_scenario("twobody")


@pytest.fixture(scope="session")
def twobody_noisy() -> Scenario:
    return make_scenario("twobody", noise_arcsec=2.0, seed=3)


@pytest.fixture(scope="session")
def full_scenario() -> Scenario:
    return make_scenario(FULL_FORCES)


@pytest.fixture(scope="session")
def full_noisy() -> Scenario:
    return make_scenario(FULL_FORCES, noise_arcsec=2.0, seed=3)


@pytest.fixture(scope="session")
def scenario_factory():
    return make_scenario


@pytest.fixture(scope="session")
def start_factory():
    return perturbed_start
