"""Catalogue matching of a confirmed initiation fit (core.initiation_matching).

The "truth" is the catalogue dynamics itself (``CatalogueConfig``'s force model and RK8
step, the true C_r A/m): the test is of the gate's widening, not of the integrator. The fit's
and the catalogue's errors are drawn from their stated covariances with a fixed seed, so
``d^2`` is chi-square (6 dof) plus the non-centrality the module docstring bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from geosync_estimator.core.initiation_matching import match_catalogue
from geosync_propagator.core.batch_epochs import propagate_to_epoch
from geosync_propagator.core.catalogue_prediction import CatalogueConfig
from geosync_propagator.core.constants import A_GEO, GM_EGM96
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch

T0 = Epoch.from_utc_iso("2016-01-01T00:00:00Z")
SPAN = 2.0 * 86_400.0  # s, catalogue epoch to the fit's epoch (two nights)
CONFIG = CatalogueConfig()
DEFAULT_BETA = CONFIG.cr * CONFIG.area / CONFIG.mass
# 1-sigma: catalogue estimate 100 m / 1 cm/s, two-night initiation fit 300 m / 3 cm/s
P_CAT = np.diag([100.0**2] * 3 + [0.01**2] * 3)
P_FIT = np.diag([300.0**2] * 3 + [0.03**2] * 3)
GATE = chi2.ppf(0.999, 6)


def _geo(longitude_deg: float) -> np.ndarray:
    """Circular equatorial GEO state (GCRF) at ``longitude_deg`` of right ascension."""
    lam = math.radians(longitude_deg)
    v = math.sqrt(GM_EGM96 / A_GEO)
    return np.array([A_GEO * math.cos(lam), A_GEO * math.sin(lam), 0.0,
                     -v * math.sin(lam), v * math.cos(lam), 0.0])  # fmt: skip


def _propagate(state: np.ndarray, beta: float, seconds: float) -> np.ndarray:
    force = ForceModel.from_spec(T0, CONFIG.forces, mass=CONFIG.mass, area=CONFIG.area,
                                 cr=CONFIG.cr)  # fmt: skip
    x, _phi = propagate_to_epoch(force, state[None], [0.0], seconds, CONFIG.step,
                                 method=CONFIG.method, mass=1.0, area=1.0, cr=[beta])
    return x[0]


def _case(true_beta: float, catalogued_beta: float | None, offset_deg: float = 0.0,
          seed: int = 1):  # fmt: skip
    """(fit epoch, fit state, catalogue) of an object at 0 deg, the fit's object at offset."""
    rng = np.random.default_rng(seed)
    x0 = _geo(0.0)
    catalogue = {"CAT": OrbitState(T0, x0 + rng.multivariate_normal(np.zeros(6), P_CAT),
                                   P_CAT, catalogued_beta)}  # fmt: skip
    fit = _propagate(_geo(offset_deg), true_beta, SPAN)
    return T0 + SPAN, fit + rng.multivariate_normal(np.zeros(6), P_FIT), catalogue


def test_a_catalogued_object_with_the_wrong_area_to_mass_is_matched():
    # true 20 m^2/kg, catalogued with the default product (0.05 m^2/kg): 20 <= 30 bound
    epoch, fit, catalogue = _case(20.0, None)
    found = match_catalogue(epoch, fit, P_FIT, catalogue, CONFIG)
    assert found is not None and found.object_id == "CAT"
    # beta within the searched [1e-3, 30]: the profiled d^2 is chi-square with 5-6 dof,
    # within the 99.9 % gate (22.46) but with probability 1e-3 (fixed seed)
    assert found.statistic <= GATE
    # without the SRP and burn widening the same pair is far outside: the widening is what
    # matches it (20 m^2/kg over 2 days moves the object by ~hundreds of km)
    assert match_catalogue(epoch, fit, P_FIT, catalogue, CONFIG, sigma_v=0.0,
                           area_to_mass_max=0.0) is None  # fmt: skip


def test_a_correctly_catalogued_object_matches_with_no_widening():
    epoch, fit, catalogue = _case(DEFAULT_BETA, None)
    found = match_catalogue(epoch, fit, P_FIT, catalogue, CONFIG, sigma_v=0.0,
                            area_to_mass_max=0.0)  # fmt: skip
    assert found is not None and found.statistic <= GATE  # chi-square(6), 99.9 %


@pytest.mark.parametrize("beta", [DEFAULT_BETA, 20.0])
def test_a_new_object_half_a_degree_away_is_not_matched(beta):
    # 0.5 deg = 368 km in longitude at the same semi-major axis: no SRP error < 30 m^2/kg
    # and no single burn of a few sigma_v explains it (module docstring)
    epoch, fit, catalogue = _case(beta, None, offset_deg=0.5)
    assert match_catalogue(epoch, fit, P_FIT, catalogue, CONFIG) is None


def test_a_burn_since_the_catalogue_epoch_is_covered():
    # in-track 20 cm/s burn half a day after the catalogue epoch: 3 dv t = 78 km by the fit
    rng = np.random.default_rng(2)
    x0 = _geo(0.0)
    burn = _propagate(x0, DEFAULT_BETA, 0.5 * 86_400.0)
    burn[3:] += 0.2 * burn[3:] / np.linalg.norm(burn[3:])
    force = ForceModel.from_spec(T0, CONFIG.forces, mass=CONFIG.mass, area=CONFIG.area,
                                 cr=CONFIG.cr)  # fmt: skip
    x, _ = propagate_to_epoch(force, burn[None], [0.5 * 86_400.0], SPAN, CONFIG.step,
                              method=CONFIG.method, mass=1.0, area=1.0,
                              cr=[DEFAULT_BETA])  # fmt: skip
    fit = x[0] + rng.multivariate_normal(np.zeros(6), P_FIT)
    catalogue = {"CAT": OrbitState(T0, x0 + rng.multivariate_normal(np.zeros(6), P_CAT), P_CAT)}
    epoch = T0 + SPAN
    found = match_catalogue(epoch, fit, P_FIT, catalogue, CONFIG)
    # 20 cm/s in-track against sigma 0.3 m/s: non-centrality <= 7.3 (0.2/0.3)^2 = 3.2;
    # without both widenings the 78 km are ~100 sigma of the 2-day-old catalogue orbit
    assert found is not None and found.object_id == "CAT"
    assert match_catalogue(epoch, fit, P_FIT, catalogue, CONFIG, sigma_v=0.0,
                           area_to_mass_max=0.0) is None  # fmt: skip


def test_the_nearest_of_two_candidates_is_chosen():
    epoch, fit, catalogue = _case(DEFAULT_BETA, None)
    catalogue["NEIGHBOUR"] = OrbitState(T0, _geo(0.5), P_CAT)
    found = match_catalogue(epoch, fit, P_FIT, catalogue, CONFIG)
    assert found is not None and found.object_id == "CAT"


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"area_to_mass_max": -1.0}, "area_to_mass_max"),
    ({"gate_probability": 1.0}, "gate_probability"),
    ({"covariance": np.eye(5)}, "covariance"),
    ({"state": np.full(6, np.nan)}, "finite"),
])
def test_bad_input_is_refused_by_name(kwargs, match):
    epoch, fit, catalogue = _case(DEFAULT_BETA, None)
    args = {"state": fit, "covariance": P_FIT} | kwargs
    with pytest.raises(ValueError, match=match):
        match_catalogue(epoch, args.pop("state"), args.pop("covariance"), catalogue, CONFIG,
                        **args)  # fmt: skip


def test_an_empty_catalogue_matches_nothing():
    epoch, fit, _catalogue = _case(DEFAULT_BETA, None)
    assert match_catalogue(epoch, fit, P_FIT, {}, CONFIG) is None


def test_an_orbit_at_the_fits_own_epoch_is_matched_without_a_beta_search():
    # zero span: the state does not depend on C_r A/m (d x / d beta = 0 exactly), so the
    # profile keeps beta (was 0/0 = NaN, then a propagation error); d^2 is then the plain
    # chi-square(6) of the two errors, within the 99.9 % gate (fixed seed)
    rng = np.random.default_rng(3)
    x = _geo(0.0)
    epoch = T0 + SPAN
    catalogue = {"CAT": OrbitState(epoch, x + rng.multivariate_normal(np.zeros(6), P_CAT),
                                   P_CAT),
                 "OTHER": OrbitState(T0, _geo(10.0), P_CAT)}  # fmt: skip
    found = match_catalogue(epoch, x + rng.multivariate_normal(np.zeros(6), P_FIT), P_FIT,
                            catalogue, CONFIG)  # fmt: skip
    assert found is not None and found.object_id == "CAT" and found.statistic <= GATE
