"""Sun and Moon: DE421 geocentric positions and point-mass perturbations.

Positions come from JPL DE421 (Folkner et al. 2008) as packaged by ``de421`` (Chebyshev
coefficient arrays, read with ``jplephem.ephem.Ephemeris``). DE421 axes are the ICRF,
which the GCRF shares by definition (IERS Conventions (2010) ch. 2), so the geocentric
vectors are GCRF vectors. They are geometric (no light time, no aberration): what
Newtonian gravitation acts on. The ephemeris time argument is TDB (``Epoch.tdb_jd``,
TDB - TT < 1.7 ms, i.e. < 2 m of lunar motion if it were ignored). The BCRS-to-GCRS
scale change (~1e-8) is neglected.

Geocentric Moon = DE421 'moon' series (it is geocentric in DE4xx); Earth w.r.t. the
solar-system barycentre = EMB - Moon / (1 + EMRAT).
"""

from __future__ import annotations

import math

import de421
import numpy as np
from jplephem.ephem import DateError, Ephemeris
from numpy.typing import NDArray

__all__ = [
    "EphemerisRangeError",
    "SunMoonEphemeris",
    "point_mass_perturbation",
    "point_mass_perturbation_xyz",
]

_KM = 1000.0


class EphemerisRangeError(ValueError):
    """A TDB epoch lies outside the packaged DE421 (JD 2414992.5-2524624.5, 1899-2200).

    ``value`` is the offending TDB JD.
    """

    def __init__(self, jd_tdb: float, start: float, end: float) -> None:
        super().__init__(
            f"TDB JD {jd_tdb:.6f} is outside DE421 coverage JD {start:.1f} .. {end:.1f}"
        )
        self.value = jd_tdb
        self.start = start
        self.end = end


class SunMoonEphemeris:
    """Geocentric Sun and Moon positions (m, GCRF) from DE421.

    The coefficient arrays are loaded on first use (about 12 MB for the three series).
    """

    _shared: Ephemeris | None = None

    def __init__(self) -> None:
        if SunMoonEphemeris._shared is None:
            SunMoonEphemeris._shared = Ephemeris(de421)
        self._eph = SunMoonEphemeris._shared
        self._earth_share = 1.0 / (1.0 + float(self._eph.EMRAT))

    def _position_km(
        self, name: str, jd1: float | NDArray[np.float64], jd2: float | NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Position of a DE421 series, km: (3,) for scalar dates, (3, N) for arrays."""
        try:
            km = self._eph.position(name, jd1, jd2)
        except DateError as err:
            jd = np.asarray(jd1) + np.asarray(jd2)
            inside = (jd >= self._eph.jalpha) & (jd <= self._eph.jomega)
            raise EphemerisRangeError(
                float(jd.flat[np.argmin(inside)]), float(self._eph.jalpha),
                float(self._eph.jomega),
            ) from err  # fmt: skip
        return km[:, 0] if np.ndim(jd1) == 0 and np.ndim(jd2) == 0 else km

    def moon(
        self, jd1_tdb: float | NDArray[np.float64], jd2_tdb: float | NDArray[np.float64] = 0.0
    ) -> NDArray[np.float64]:
        """Geocentric Moon position, m, GCRF, at TDB JD ``jd1 + jd2``.

        Shape (3,) for scalar dates; (N, 3) for date arrays (one vectorised DE421 call,
        element k equal to the scalar result at date k).
        """
        km = self._position_km("moon", jd1_tdb, jd2_tdb)
        return km.T * _KM if km.ndim == 2 else km * _KM

    def sun_moon(
        self, jd1_tdb: float | NDArray[np.float64], jd2_tdb: float | NDArray[np.float64] = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Geocentric Sun and Moon positions, m, GCRF, at TDB JD; shapes as :meth:`moon`."""
        moon = self._position_km("moon", jd1_tdb, jd2_tdb)
        earth = self._position_km("earthmoon", jd1_tdb, jd2_tdb) - moon * self._earth_share
        sun = self._position_km("sun", jd1_tdb, jd2_tdb) - earth
        if moon.ndim == 2:
            return sun.T * _KM, moon.T * _KM
        return sun * _KM, moon * _KM


def point_mass_perturbation(
    r: NDArray[np.float64], s: NDArray[np.float64], gm: float
) -> NDArray[np.float64]:
    """Third-body perturbation on a satellite, direct minus indirect term.

    ``a = GM [ (s - r)/|s - r|^3 - s/|s|^3 ]`` (Montenbruck & Gill eq. 3.37).

    Parameters
    ----------
    r : ndarray (3,)
        Geocentric satellite position, m, GCRF.
    s : ndarray (3,)
        Geocentric position of the body, m, GCRF.
    gm : float
        Body's gravitational parameter, m^3/s^2.

    Returns
    -------
    ndarray (3,)
        Acceleration relative to the Earth's centre, m/s^2, GCRF.

    """
    rx, ry, rz = np.asarray(r, dtype=np.float64).tolist()
    sx, sy, sz = np.asarray(s, dtype=np.float64).tolist()
    return np.array(point_mass_perturbation_xyz(rx, ry, rz, sx, sy, sz, gm))


def point_mass_perturbation_xyz(
    x: float, y: float, z: float, sx: float, sy: float, sz: float, gm: float
) -> tuple[float, float, float]:
    """:func:`point_mass_perturbation` on plain floats (the force model's hot path).

    ``(x, y, z)`` satellite and ``(sx, sy, sz)`` body position, m, GCRF; returns m/s^2.
    """
    dx, dy, dz = sx - x, sy - y, sz - z
    dn = math.sqrt(dx * dx + dy * dy + dz * dz)
    sn = math.sqrt(sx * sx + sy * sy + sz * sz)
    kd = dn * dn * dn
    ks = sn * sn * sn
    return gm * (dx / kd - sx / ks), gm * (dy / kd - sy / ks), gm * (dz / kd - sz / ks)
