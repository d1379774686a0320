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
    "srp_acceleration_xyz",
]

ShadowModel = Literal["conical", "cylindrical"]


def _floats(a: NDArray[np.float64]) -> list[float]:
    return np.asarray(a, dtype=np.float64).tolist()


def shadow_fraction_cylindrical(r: NDArray[np.float64], r_sun: NDArray[np.float64]) -> float:
    """Illuminated fraction (0 or 1), cylindrical umbra of radius ``R_EARTH_SHADOW``.

    Parameters
    ----------
    r, r_sun : ndarray (3,)
        Geocentric satellite and Sun positions, m, GCRF.

    """
    return _cylindrical(*_floats(r), *_floats(r_sun))


def _cylindrical(x: float, y: float, z: float, sx: float, sy: float, sz: float) -> float:
    """:func:`shadow_fraction_cylindrical` on plain floats."""
    sn = math.sqrt(sx * sx + sy * sy + sz * sz)
    ux, uy, uz = sx / sn, sy / sn, sz / sn
    along = x * ux + y * uy + z * uz
    if along >= 0.0:
        return 1.0
    px, py, pz = x - along * ux, y - along * uy, z - along * uz
    return 0.0 if math.sqrt(px * px + py * py + pz * pz) < R_EARTH_SHADOW else 1.0


def shadow_fraction_conical(r: NDArray[np.float64], r_sun: NDArray[np.float64]) -> float:
    """Illuminated fraction in [0, 1], conical umbra/penumbra (M&G eqs. 3.85-3.87).

    Parameters
    ----------
    r, r_sun : ndarray (3,)
        Geocentric satellite and Sun positions, m, GCRF.

    """
    return _conical(*_floats(r), *_floats(r_sun))


def _conical(x: float, y: float, z: float, sx: float, sy: float, sz: float) -> float:
    """:func:`shadow_fraction_conical` on plain floats."""
    tx, ty, tz = sx - x, sy - y, sz - z  # satellite -> Sun
    d_sun = math.sqrt(tx * tx + ty * ty + tz * tz)
    d_earth = math.sqrt(x * x + y * y + z * z)
    a = math.asin(min(1.0, R_SUN / d_sun))  # apparent solar radius
    b = math.asin(min(1.0, R_EARTH_SHADOW / d_earth))  # apparent Earth radius
    cos_c = -(x * tx + y * ty + z * tz) / (d_earth * d_sun)
    c = math.acos(max(-1.0, min(1.0, cos_c)))  # Sun-Earth angular separation
    if c >= a + b:
        return 1.0
    if c <= b - a:
        return 0.0
    if c <= a - b:  # annular: Earth disc entirely inside the solar disc
        return 1.0 - (b * b) / (a * a)
    u = (c * c + a * a - b * b) / (2.0 * c)
    v = math.sqrt(max(0.0, a * a - u * u))
    area = (
        a * a * math.acos(max(-1.0, min(1.0, u / a)))
        + b * b * math.acos(max(-1.0, min(1.0, (c - u) / b)))
        - c * v
    )
    return 1.0 - area / (math.pi * a * a)


_SHADOW = {"conical": _conical, "cylindrical": _cylindrical}


def shadow_fraction(
    r: NDArray[np.float64], r_sun: NDArray[np.float64], model: ShadowModel = "conical"
) -> float:
    """Illuminated fraction with the selected shadow model (see module docstring)."""
    if model not in _SHADOW:
        raise ValueError(f"unknown shadow model {model!r}; use 'conical' or 'cylindrical'")
    return _SHADOW[model](*_floats(r), *_floats(r_sun))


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
    if model not in _SHADOW:
        raise ValueError(f"unknown shadow model {model!r}; use 'conical' or 'cylindrical'")
    return np.array(srp_acceleration_xyz(*_floats(r), *_floats(r_sun), cr_area_over_mass, model))


def srp_acceleration_xyz(
    x: float, y: float, z: float, sx: float, sy: float, sz: float,
    cr_area_over_mass: float, model: ShadowModel = "conical",
) -> tuple[float, float, float]:  # fmt: skip
    """:func:`srp_acceleration` on plain floats (the force model's hot path).

    ``(x, y, z)`` satellite and ``(sx, sy, sz)`` Sun position, m, GCRF; returns m/s^2.
    ``model`` must be a valid :data:`ShadowModel` (not re-checked here).
    """
    nu = _SHADOW[model](x, y, z, sx, sy, sz)
    if nu <= 0.0:
        return 0.0, 0.0, 0.0
    dx, dy, dz = x - sx, y - sy, z - sz
    dn = math.sqrt(dx * dx + dy * dy + dz * dz)
    k = nu * SOLAR_PRESSURE_1AU * cr_area_over_mass * AU * AU / (dn * dn * dn)
    return dx * k, dy * k, dz * k
