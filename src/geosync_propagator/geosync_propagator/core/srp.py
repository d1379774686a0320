"""Solar radiation pressure (cannonball) with cylindrical or conical Earth shadow.

``a = nu P_sun C_r (A/m) (AU / |r - r_sun|)^2 u``, ``u = (r - r_sun)/|r - r_sun|``
(directed away from the Sun; Montenbruck & Gill, *Satellite Orbits*, eq. 3.75 for a
sphere), with ``nu`` the illuminated fraction of the solar disc (1 = full Sun, 0 = umbra).

Shadow models (vectors geocentric, GCRF, m):

* ``"cylindrical"``: umbra iff the satellite is on the night side and within the Earth
  radius of the Earth-Sun line (M&G sec. 3.4.2); ``nu`` is 0 or 1.
* ``"conical"``: apparent radii of Sun and Earth and their separation seen from the
  satellite, area of the overlapping discs (M&G sec. 3.4.2, eqs. 3.85-3.87); gives
  penumbra fractions in (0, 1).

Earth radius for shadows: ``R_EARTH_SHADOW`` (WGS84 equatorial, no atmosphere).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.constants import AU, R_EARTH_SHADOW, R_SUN, SOLAR_PRESSURE_1AU

__all__ = [
    "ShadowModel",
    "shadow_fraction",
    "shadow_fraction_conical",
    "shadow_fraction_cylindrical",
    "srp_acceleration",
]

ShadowModel = Literal["conical", "cylindrical"]


def _norm(a: NDArray[np.float64]) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def shadow_fraction_cylindrical(r: NDArray[np.float64], r_sun: NDArray[np.float64]) -> float:
    """Illuminated fraction (0 or 1), cylindrical umbra of radius ``R_EARTH_SHADOW``.

    Parameters
    ----------
    r, r_sun : ndarray (3,)
        Geocentric satellite and Sun positions, m, GCRF.

    """
    u = r_sun / _norm(r_sun)
    along = float(r @ u)
    if along >= 0.0:
        return 1.0
    perp = r - along * u
    return 0.0 if _norm(perp) < R_EARTH_SHADOW else 1.0


def shadow_fraction_conical(r: NDArray[np.float64], r_sun: NDArray[np.float64]) -> float:
    """Illuminated fraction in [0, 1], conical umbra/penumbra (M&G eqs. 3.85-3.87).

    Parameters
    ----------
    r, r_sun : ndarray (3,)
        Geocentric satellite and Sun positions, m, GCRF.

    """
    to_sun = r_sun - r
    d_sun, d_earth = _norm(to_sun), _norm(r)
    a = math.asin(min(1.0, R_SUN / d_sun))  # apparent solar radius
    b = math.asin(min(1.0, R_EARTH_SHADOW / d_earth))  # apparent Earth radius
    cos_c = -float(r @ to_sun) / (d_earth * d_sun)
    c = math.acos(max(-1.0, min(1.0, cos_c)))  # Sun-Earth angular separation
    if c >= a + b:
        return 1.0
    if c <= b - a:
        return 0.0
    if c <= a - b:  # annular: Earth disc entirely inside the solar disc
        return 1.0 - (b * b) / (a * a)
    x = (c * c + a * a - b * b) / (2.0 * c)
    y = math.sqrt(max(0.0, a * a - x * x))
    area = (
        a * a * math.acos(max(-1.0, min(1.0, x / a)))
        + b * b * math.acos(max(-1.0, min(1.0, (c - x) / b)))
        - c * y
    )
    return 1.0 - area / (math.pi * a * a)


def shadow_fraction(
    r: NDArray[np.float64], r_sun: NDArray[np.float64], model: ShadowModel = "conical"
) -> float:
    """Illuminated fraction with the selected shadow model (see module docstring)."""
    if model == "conical":
        return shadow_fraction_conical(r, r_sun)
    if model == "cylindrical":
        return shadow_fraction_cylindrical(r, r_sun)
    raise ValueError(f"unknown shadow model {model!r}; use 'conical' or 'cylindrical'")


def srp_acceleration(
    r: NDArray[np.float64],
    r_sun: NDArray[np.float64],
    cr_area_over_mass: float,
    model: ShadowModel = "conical",
) -> NDArray[np.float64]:
    """Cannonball solar radiation pressure acceleration.

    Parameters
    ----------
    r, r_sun : ndarray (3,)
        Geocentric satellite and Sun positions, m, GCRF.
    cr_area_over_mass : float
        ``C_r * A / m``, m^2/kg (C_r = 1 absorbing, 2 mirror).
    model : {"conical", "cylindrical"}
        Earth shadow model.

    Returns
    -------
    ndarray (3,)
        Acceleration, m/s^2, GCRF, pointing away from the Sun.

    """
    nu = shadow_fraction(r, r_sun, model)
    if nu <= 0.0:
        return np.zeros(3)
    d = r - r_sun
    dn = _norm(d)
    return d * (nu * SOLAR_PRESSURE_1AU * cr_area_over_mass * AU * AU / (dn * dn * dn))
