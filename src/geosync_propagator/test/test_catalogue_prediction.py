"""Catalogue predictions (core.catalogue_prediction, core.angle_rates) against the
one-object prediction.Predictor and the observation model."""

from __future__ import annotations

import math
from dataclasses import replace

import erfa
import numpy as np
import pytest

from geosync_propagator.core.angle_rates import angle_rates
from geosync_propagator.core.catalogue_prediction import (
    CatalogueConfig,
    CataloguePredictionError,
    SiteGrid,
    predict_catalogue,
    predict_catalogue_sites,
)
from geosync_propagator.core.constants import A_GEO, AU, GM_DEFAULT
from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.ephemeris import HermiteTrajectory
from geosync_propagator.core.forces import DEFAULT_AREA, DEFAULT_CR, DEFAULT_MASS, ForceModel
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.observation import ObservationGeometry, Site, radec_rates
from geosync_propagator.core.prediction import (
    FD_ANGLE_STEP,
    OrbitState,
    Predictor,
    PredictorConfig,
)
from geosync_propagator.core.reductions import ReductionError
from geosync_propagator.core.timescales import Epoch

EPOCH0 = Epoch.from_utc_iso("2005-07-02T00:00:00Z")
START = EPOCH0 + 7200.0
SITE = Site.from_degrees(20.7, -156.26, 3058.0, "haleakala")
U = np.finfo(np.float64).eps / 2
N_MEAN = math.sqrt(GM_DEFAULT / A_GEO**3)
RHO_MIN = 3.58e7  # m, GEO seen from the ground
STEP = 600.0
# the Predictor's Cartesian model with its integrator (RK5) and step
RK5_CONFIG = CatalogueConfig(method="rk5", step=STEP)
# Epochs on the grid start - k 600 s, before start: both propagations then run the same
# RK5 steps, so the states agree to round-off: test_batch_propagation's bound for <= 1 day,
# 1.4e-5 m / 2 (288 -> 144 steps, linear in the step count and quadratic in the span: < 1e-5)
STATE_ROUNDOFF_M = 1.0e-5
# the reception -> transmit Taylor step (catalogue_prediction docstring) and the light-time
# stop (1 ns x 3.1 km/s, either run)
PROVIDER_M = 3e-7 + 2 * 3.1e-6
ANGLE_TOL = (STATE_ROUNDOFF_M + PROVIDER_M) / RHO_MIN + 4 * math.pi * U
# Predictor sigmas: its central-difference partials err by <= 4e-9 relative (prediction.
# FD_ANGLE_STEP) and its FD transition matrices by eps r / delta = 1e-8 relative of the
# largest entries (ephemeris.FD_DELTA); ours by the G error (1.3e-9, batch_variational).
SIGMA_RELATIVE = 4e-9 + 1e-8 + 1.3e-9 + 1e-9


def _orbits() -> list[OrbitState]:
    """Three GEO objects near the site's meridian at START, with covariances."""
    sidereal = greenwich_sidereal_angle(START)
    lon = SITE.lon + sidereal + np.array([-0.6, 0.0, 0.9])  # GCRF right ascension at START
    vc = math.sqrt(GM_DEFAULT / A_GEO)
    rng = np.random.default_rng(12)
    orbits = []
    for i, (lo, dt) in enumerate(zip(lon, (-1200.0, 0.0, -21_600.0), strict=True)):
        state = np.array([A_GEO * math.cos(lo), A_GEO * math.sin(lo), 0.0,
                          -vc * math.sin(lo), 0.9995 * vc * math.cos(lo), 0.005 * vc])  # fmt: skip
        root = rng.normal(size=(6, 6)) * np.array([100.0, 100, 100, 0.01, 0.01, 0.01])
        covariance = root @ root.T + np.diag([1e4, 1e4, 1e4, 1e-4, 1e-4, 1e-4]) * (i + 1)
        orbits.append(OrbitState(START + dt, state, covariance))
    return orbits


def _reference(orbit: OrbitState, epochs, radec=None):
    return Predictor(PredictorConfig(model="cartesian", step=STEP)).predict(
        orbit, epochs, SITE, radec
    )


def test_azel_and_sigmas_equal_the_one_object_predictor() -> None:
    orbits = _orbits()
    cp = predict_catalogue(orbits, SITE, START, 300.0, 13, config=RK5_CONFIG)
    assert cp.angles.shape == (3, 13, 2) and cp.covariance.shape == (3, 13, 4, 4)
    assert np.array_equal(cp.ages, np.array([START - o.epoch for o in orbits]))
    for i, orbit in enumerate(orbits):
        p = _reference(orbit, cp.epochs)
        azel = np.stack([p.angles.azimuth, p.angles.elevation], axis=1)
        assert np.max(np.abs(cp.angles[i] - azel)) <= ANGLE_TOL
        assert np.max(np.abs(cp.range[i] - p.angles.range)) <= STATE_ROUNDOFF_M + PROVIDER_M
        sigmas = np.sqrt(np.stack([cp.covariance[i, :, 0, 0], cp.covariance[i, :, 1, 1]], 1))
        assert np.max(np.abs(sigmas / p.angle_sigmas - 1.0)) <= SIGMA_RELATIVE
        assert np.all(
            np.linalg.eigvalsh(cp.covariance[i]) > -1e-12 * np.abs(cp.covariance[i]).max()
        )


def test_radec_sigmas_and_rates_equal_the_predictor() -> None:
    orbits = _orbits()
    cp = predict_catalogue(
        orbits, SITE, START, 300.0, 7, angle_type="RADEC", frame="EME2000", config=RK5_CONFIG
    )
    for i, orbit in enumerate(orbits):
        p = _reference(orbit, cp.epochs, ("astrometric", "EME2000"))
        assert np.max(np.abs(cp.angles[i] - p.radec.values())) <= ANGLE_TOL
        sigmas = np.sqrt(np.stack([cp.covariance[i, :, 0, 0], cp.covariance[i, :, 1, 1]], 1))
        assert np.max(np.abs(sigmas / p.radec_sigmas - 1.0)) <= SIGMA_RELATIVE
        # rates: observation.radec_rates of the reference's own prediction. The transmit
        # velocities differ by the Taylor step's o |a_D| <= 0.14 * 3e-5 m/s and the state
        # round-off (2 n x 1e-5 m/s), seen over rho; positions move the rate by
        # |rate| dr / rho (|rate| < 1e-4 rad/s)
        tol = (0.14 * 3e-5 + 2 * N_MEAN * STATE_ROUNDOFF_M) / RHO_MIN + 1e-4 * ANGLE_TOL
        assert np.max(np.abs(cp.rates[i] - radec_rates(p.radec))) <= tol


def test_azel_rates_equal_time_differences_of_the_predictor() -> None:
    orbits = _orbits()[1:2]
    cp = predict_catalogue(orbits, SITE, START, 1800.0, 5, config=RK5_CONFIG)
    delta = 5.0  # s
    for k, epoch in enumerate(cp.epochs):
        p = _reference(orbits[0], [epoch + -delta, epoch + delta])
        az, el = p.angles.azimuth, p.angles.elevation
        numeric = np.array([(az[1] - az[0]) / (2 * delta), (el[1] - el[0]) / (2 * delta)])
        # truncation delta^2/6 |angle'''| (GEO angles move as A sin(n t), A <= 0.02 rad:
        # 25/6 * 0.02 n^3 = 3e-14), angle noise 1e-13 rad / delta; our rates omit the
        # precession-nutation rate of the frame, <= 5e-12 rad/s (module docstring), in
        # azimuth divided by cos(elevation), and the Taylor step (1.2e-13 rad/s)
        tol = 3e-14 + 1e-13 / delta + 1.2e-13 + 5e-12 / math.cos(el[0])
        assert np.all(np.abs(cp.rates[0, k] - numeric) <= tol)


@pytest.mark.parametrize(("angle_type", "reduction", "frame"),
                         [("AZEL", "geometric", "GCRF"), ("AZEL", "apparent", "GCRF"),
                          ("RADEC", "astrometric", "EME2000")])  # fmt: skip
def test_jacobian_equals_central_differences(angle_type, reduction, frame) -> None:
    orbit = _orbits()[0]
    force = ForceModel.from_spec(orbit.epoch, "twobody,gravity4x4,sun,moon")
    model = make_model("cartesian", SiderealClock(0.0))
    epochs = [orbit.epoch + 3600.0 * k for k in range(4)]
    t = np.array([e - orbit.epoch for e in epochs])
    states = HermiteTrajectory(model, force, orbit.state, 0.0, t[-1], step=STEP)(t)
    geometry = ObservationGeometry(SITE, epochs)

    def evaluate(x):
        r, v = x[:, :3], x[:, 3:]
        a = -(GM_DEFAULT / np.linalg.norm(r, axis=1) ** 3)[:, None] * r

        def provider(_epochs, o):
            return np.hstack([r + o[:, None] * v + 0.5 * o[:, None] ** 2 * a, v + o[:, None] * a])

        return angle_rates(geometry, provider, angle_type, reduction, frame)

    result = evaluate(states)
    numeric = np.empty((len(epochs), 4, 6))
    for j, h in enumerate(FD_ANGLE_STEP):
        d = np.zeros(6)
        d[j] = h
        plus, minus = evaluate(states + d), evaluate(states - d)
        diff = np.hstack([plus.angles - minus.angles, plus.rates - minus.rates])
        diff[:, 0] = math.pi - np.mod(math.pi - diff[:, 0], 2 * math.pi)
        numeric[:, :, j] = diff / (2 * h)
    # angle rows: FD error 4e-9 relative (prediction.FD_ANGLE_STEP), and for "apparent" the
    # reduction Jacobian's first order in beta (beta^2 = 1.06e-8, reductions); rate rows:
    # ours omits the change of J L with the state, relative (|V_earth| + |v|) / c = 1.1e-4
    # of the rows ("geometric": |v| / c = 1e-5), and FD error h^2 / rho^2 = 8e-10
    beta = (3.1e3 + (0.0 if reduction == "geometric" else 3.0e4)) / 299_792_458.0
    scale = np.max(np.abs(result.jacobian), axis=2, keepdims=True)
    angle = 4e-9 + (1.06e-8 if reduction == "apparent" else 0.0)
    relative = np.array([angle, angle, beta + 1e-9, beta + 1e-9])[None, :, None]
    assert np.all(np.abs(result.jacobian - numeric) <= relative * scale)


def test_visibility_and_darkness() -> None:
    orbits = _orbits()
    cp = predict_catalogue(orbits, SITE, START, 3600.0, 25, min_elevation=0.5)
    assert np.array_equal(cp.visible, cp.elevation >= 0.5)
    assert cp.visible.any() and not cp.visible.all()
    dark = predict_catalogue(orbits, SITE, START, 3600.0, 25, max_sun_elevation=-0.2)
    # Sun from erfa.epv00 (geocentre -> Sun = -heliocentric Earth), independent of DE421:
    # differs by the Sun's light time and DE421 vs VSOP (< 1e-4 rad); points within 1e-3 rad
    # of the threshold are not judged
    geometry = ObservationGeometry(SITE, dark.epochs)
    helio, _ = erfa.epv00(*geometry.epoch_array.tdb_jd())
    sun = -helio["p"] * AU
    enu = np.einsum("nij,nj->ni", geometry.gcrf_to_enu, sun - geometry.site_gcrf)
    sun_el = np.arctan2(enu[:, 2], np.hypot(enu[:, 0], enu[:, 1]))
    clear = np.abs(sun_el + 0.2) > 1e-3
    expected = (dark.elevation >= 0.0) & (sun_el <= -0.2)[None, :]
    assert np.array_equal(dark.visible[:, clear], expected[:, clear])
    assert dark.visible.any()
    assert np.any((dark.elevation >= 0.0) & ~dark.visible)  # daylight points are not visible


def test_without_covariance_and_bad_input() -> None:
    orbit = _orbits()[1]
    bare = OrbitState(orbit.epoch, orbit.state, None)
    cp = predict_catalogue([bare, orbit], SITE, START, 600.0, 3)
    assert cp.has_covariance.tolist() == [False, True]
    assert not np.any(cp.covariance[0]) and np.all(cp.covariance[1, :, 0, 0] > 0.0)
    bad = [({"step": 0.0}, CataloguePredictionError), ({"count": 0}, CataloguePredictionError),
           ({"angle_type": "XY"}, CataloguePredictionError),
           ({"frame": "EME2000"}, CataloguePredictionError),
           ({"min_elevation": 2.0}, CataloguePredictionError),
           ({"reduction": "bogus"}, ReductionError)]  # fmt: skip
    for kwargs, error in bad:
        options = {"step": 600.0, "count": 3, **kwargs}
        with pytest.raises(error):
            predict_catalogue([orbit], SITE, START, **options)
    with pytest.raises(CataloguePredictionError):
        predict_catalogue([], SITE, START, 600.0, 3)


OGS = Site.from_degrees(28.3, -16.51, 2390.0, "ogs")


def _grids() -> list[SiteGrid]:
    """Haleakala from START, OGS (RA/Dec) from 1500 s later (the shared run starts at START)."""
    return [SiteGrid(SITE, START, 7), SiteGrid(OGS, START + 1500.0, 5, "RADEC", "EME2000")]


def test_sites_share_one_propagation_with_each_grids_numbers() -> None:
    orbits = _orbits()
    first, second = predict_catalogue_sites(orbits, _grids(), 600.0, config=RK5_CONFIG)
    # the earliest grid is the shared run's own start: the same trajectory, the same
    # operations as predict_catalogue on it alone, the same bits
    alone = predict_catalogue(orbits, SITE, START, 600.0, 7, config=RK5_CONFIG)
    for name in ("angles", "rates", "covariance", "range", "elevation", "ages"):
        assert np.array_equal(getattr(first, name), getattr(alone, name)), name
    # the later grid: its own run starts 1500 s later, so its RK5 steps lie elsewhere; each
    # run errs by RK5's truncation at 600 s, < 0.33 m over 2 days (CatalogueConfig), so
    # they differ by < 0.66 m, seen from >= RHO_MIN; the STMs ride on the same stages, so
    # their relative error is the state's relative to the orbit, 0.66 m / A_GEO
    own = predict_catalogue(orbits, OGS, START + 1500.0, 600.0, 5, angle_type="RADEC",
                            frame="EME2000", config=RK5_CONFIG)  # fmt: skip
    assert second.epochs == own.epochs and np.array_equal(second.ages, own.ages)
    assert np.max(np.abs(second.angles - own.angles)) <= 0.66 / RHO_MIN + ANGLE_TOL
    variances = np.diagonal(second.covariance, axis1=2, axis2=3)
    own_variances = np.diagonal(own.covariance, axis1=2, axis2=3)
    assert np.max(np.abs(variances / own_variances - 1.0)) <= 2 * 0.66 / A_GEO + SIGMA_RELATIVE
    assert np.max(np.abs(second.angles - first.angles[:, :5])) > 1e-3  # another site


def test_sites_refuse_no_grids_and_bad_grids() -> None:
    orbits = _orbits()
    with pytest.raises(CataloguePredictionError, match="no site grids"):
        predict_catalogue_sites(orbits, [], 600.0)
    with pytest.raises(CataloguePredictionError, match="count"):
        predict_catalogue_sites(orbits, [SiteGrid(SITE, START, 3), SiteGrid(OGS, START, 0)],
                                600.0)  # fmt: skip
    with pytest.raises(CataloguePredictionError, match="frame"):
        predict_catalogue_sites(orbits, [SiteGrid(SITE, START, 3, "AZEL", "EME2000")], 600.0)


def test_an_orbits_own_srp_product_replaces_the_configured_one() -> None:
    product = 3.0 * DEFAULT_CR * DEFAULT_AREA / DEFAULT_MASS  # m^2/kg, three times TDRS 8's
    orbits = _orbits()
    own = [OrbitState(o.epoch, o.state, o.covariance, product) for o in orbits]
    cp = predict_catalogue(own, SITE, START, 1800.0, 5, config=RK5_CONFIG)
    # the same C_r A / m as a per-object C_r: the products differ by <= 2 ulp (x m / a * a /
    # m), an SRP acceleration of 2.3e-7 m/s^2 by 1e-22 m/s^2: 1e-14 m in a day
    cr = product * DEFAULT_MASS / DEFAULT_AREA
    given = predict_catalogue(orbits, SITE, START, 1800.0, 5, config=RK5_CONFIG, cr=cr)
    assert np.max(np.abs(cp.angles - given.angles)) <= 1e-14 / RHO_MIN + 4 * math.pi * U
    # and not the configured product: 2 x 4.6e-6 N/m^2 x 0.052 m^2/kg more SRP, 0.5 a t^2
    # >= 0.5 x 4.8e-7 x 7200^2 = 12 m along track for the object 2 h old: far above round-off
    default = predict_catalogue(orbits, SITE, START, 1800.0, 5, config=RK5_CONFIG)
    assert np.max(np.abs(cp.angles - default.angles)) > 1e-7
    # the one-object predictor: the same C_r as a configured one, the same bits
    config = PredictorConfig(model="cartesian", step=STEP)
    expected = Predictor(replace(config, cr=cr)).predict(orbits[0], cp.epochs, SITE)
    served = Predictor(config).predict(own[0], cp.epochs, SITE)
    assert np.array_equal(served.states, expected.states)
    assert np.array_equal(served.angles.azimuth, expected.angles.azimuth)
    assert np.array_equal(served.angle_sigmas, expected.angle_sigmas)


def test_an_invalid_srp_product_is_refused() -> None:
    orbit = _orbits()[0]
    for bad in (0.0, -0.01, math.nan):
        with pytest.raises(ValueError, match="cr_area_to_mass"):
            OrbitState(orbit.epoch, orbit.state, orbit.covariance, bad)
