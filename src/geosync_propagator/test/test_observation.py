"""Topocentric az/el/range with light time (geosync_propagator.core.observation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geosync_propagator.core.constants import SPEED_OF_LIGHT
from geosync_propagator.core.frames import earth_rotation, gcrf_to_itrf_matrix
from geosync_propagator.core.observation import (
    ObservationGeometry,
    ObservationValueError,
    Site,
    predict_azel,
)
from geosync_propagator.core.timescales import Epoch

EPOCH = Epoch.from_utc_iso("2005-07-02T06:00:00")
AMOS = Site.from_degrees(20.7083, -156.2567, 3058.0)
ARCSEC = math.pi / 648_000.0
U = np.finfo(np.float64).eps / 2  # unit round-off


def _angle_tolerance(point_norm_m: float, range_m: float) -> float:
    """rad: round-off of a direction rebuilt from a GCRF point of norm ``point_norm_m``.

    The point goes ENU -> ITRF -> GCRF here and GCRF -> ITRF -> ENU in ``predict_azel``
    (four 3x3 rotations, gamma_3 each, and two 2-term sums: site + offset and its
    difference) and the ITRF matrix is itself rounded to ~2 ulps per entry: <= 22 u of the
    point's norm in the line of sight, whose angle is that over the range.
    """
    return 22 * U * point_norm_m / range_m


def _static(r_gcrf):
    def provider(epochs, offsets):
        return np.tile(np.concatenate([r_gcrf, np.zeros(3)]), (len(epochs), 1))
    return provider


def _point_in_enu(site, enu_offset, epoch=EPOCH):
    """GCRF position of site + enu_offset (m) at epoch."""
    m = gcrf_to_itrf_matrix(epoch)
    return m.T @ (site.itrf + site.enu.T @ np.asarray(enu_offset, dtype=np.float64))


def test_straight_above_is_zenith():
    point = _point_in_enu(AMOS, [0.0, 0.0, 3.6e7])
    pred = predict_azel(AMOS, EPOCH, _static(point))
    tol = _angle_tolerance(float(np.linalg.norm(point)), 3.6e7)
    assert abs(pred.elevation[0] - 0.5 * math.pi) <= tol
    # the same 22 u of |point| (1e-7 m) along the line of sight, x10
    assert abs(pred.range[0] - 3.6e7) < 1e-6


@pytest.mark.parametrize(("enu", "az_deg"), [([0, 1e6, 0], 0.0), ([1e6, 0, 0], 90.0),
                                             ([0, -1e6, 0], 180.0), ([-1e6, 0, 0], 270.0),
                                             ([-1.0, 1e6, 0], 360.0)])
def test_known_geometry_compass_points(enu, az_deg):
    """Points in the horizontal plane: el = 0, azimuth from north toward east in [0, 2 pi)."""
    point = _point_in_enu(AMOS, enu)
    pred = predict_azel(AMOS, EPOCH, _static(point))
    tol = _angle_tolerance(float(np.linalg.norm(point)), 1e6)
    assert abs(pred.elevation[0]) <= tol
    expected = math.radians(az_deg)
    if az_deg == 360.0:
        assert 2 * math.pi - 2e-6 < pred.azimuth[0] < 2 * math.pi
    else:
        diff = abs(pred.azimuth[0] - expected)
        assert min(diff, 2 * math.pi - diff) <= tol + math.ulp(2 * math.pi)


def test_light_time_solves_its_equation_to_a_nanosecond():
    """Satellite moving at 3.07 km/s: c tau = |r(t - tau) - site| to < 1 ns (brief: < 1 us)."""
    r0 = _point_in_enu(AMOS, [1e7, 2e7, 3e7])
    v = np.array([3070.0, -100.0, 50.0])

    def moving(epochs, offsets):
        t = np.array([e - EPOCH for e in epochs]) + offsets
        return np.hstack([r0 + t[:, None] * v, np.tile(v, (t.size, 1))])

    epochs = [EPOCH + dt for dt in (0.0, 100.0, 1000.0)]
    pred = predict_azel(AMOS, epochs, moving)
    site = np.array([gcrf_to_itrf_matrix(e).T @ AMOS.itrf for e in epochs])
    t = np.array([e - EPOCH for e in epochs]) - pred.light_time
    lhs = np.linalg.norm(r0 + t[:, None] * v - site, axis=1)
    assert np.all(np.abs(lhs / SPEED_OF_LIGHT - pred.light_time) < 1e-9)
    assert pred.iterations <= 4
    # ignoring light time would move the satellite by |v| tau ~ 140 m
    assert np.all(pred.light_time > 0.1)


def test_aberration_is_the_diurnal_shift_of_az_el():
    """``aberration=True`` (apparent) moves az/el by the diurnal aberration only.

    Bound: |w| / c = 0.32" at most (466 m/s at the equator, below 8 km) plus the second
    order 3 beta^2 (test_reductions); the annual term the old flag added was up to 21".
    """
    r = _point_in_enu(AMOS, [1e7, 2e7, 3e7])
    off = predict_azel(AMOS, EPOCH, _static(r))
    on = predict_azel(AMOS, EPOCH, _static(r), aberration=True)
    u = [np.array([math.sin(p.azimuth[0]) * math.cos(p.elevation[0]),
                   math.cos(p.azimuth[0]) * math.cos(p.elevation[0]),
                   math.sin(p.elevation[0])]) for p in (off, on)]
    angle = float(np.linalg.norm(u[0] - u[1]))
    assert 0.05 * ARCSEC < angle < 466.0 / SPEED_OF_LIGHT + 3 * 1.03e-4**2


def test_bad_site_and_provider():
    with pytest.raises(ObservationValueError):
        Site(math.nan, 0.0, 0.0)
    with pytest.raises(ObservationValueError):
        Site(2.0, 0.0, 0.0)

    def broken(epochs, offsets):
        return np.full((len(epochs), 6), np.nan)

    with pytest.raises(ObservationValueError):
        predict_azel(AMOS, EPOCH, broken)


def test_geometry_vectorised_equals_per_epoch_path():
    """The EpochArray-built geometry gives the per-Epoch path's bits (two sites, 2 days).

    Epochs repeat out of order (each distinct epoch's rotation is computed once and indexed
    per observation: the same bits wherever it lands).
    """
    epoch0 = Epoch.from_utc_iso("2005-07-02T06:00:00")
    base = [epoch0 + t for t in np.arange(0.0, 2 * 86_400.0, 997.3)]
    epochs = base + base[::-3]
    sites = [Site.from_degrees(20.7083, -156.2567, 3058.0, "AMOS"),
             Site.from_degrees(-31.0, 149.0, 1100.0, "SSO")]  # fmt: skip
    per_obs = [sites[k % 2] for k in range(len(epochs))]
    geometry = ObservationGeometry(per_obs, epochs)
    rot = earth_rotation(epochs)  # the per-Epoch path: scalar time scales and EOP
    r_itrf = np.array([s.itrf for s in per_obs])
    enu = np.array([s.enu for s in per_obs])
    r_tirs = np.einsum("nji,nj->ni", rot.pom, r_itrf)
    v_tirs = np.asarray(rot.omega)[:, None] * np.stack(
        (-r_tirs[:, 1], r_tirs[:, 0], np.zeros(len(epochs))), axis=1)
    assert np.array_equal(geometry.gcrf_to_enu, enu @ rot.matrix)
    assert np.array_equal(geometry.site_gcrf, np.einsum("nji,nj->ni", rot.matrix, r_itrf))
    assert np.array_equal(geometry.site_velocity_gcrf,
                          np.einsum("nji,nj->ni", rot.c2tirs, v_tirs))  # fmt: skip
    tdb = np.array([e.tdb_jd() for e in epochs]).T
    assert np.array_equal(np.array(geometry.epoch_array.tdb_jd()), tdb)
