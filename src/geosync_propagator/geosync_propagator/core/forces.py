"""Perturbing force model: switchable Earth harmonics, Sun, Moon, SRP, constant RIC.

``ForceModel.perturbation(t, r, v)`` sums the enabled perturbations (GCRF, m/s^2) at
``t`` seconds (SI, TT) after ``epoch0``. The central term ``-mu r/|r|^3`` is **not** part
of it; ``acceleration`` adds it for Cowell integration, and element-space dynamics use
``force_model.mu`` themselves.

State-independent quantities (GCRF -> ITRF rotation, Sun and Moon positions) are
memoised per ``t`` in a bounded insertion-ordered dict: a Runge-Kutta step evaluates
several states at the same stage times (and a fixed-step grid revisits them when the
caller integrates several states or finite-difference Jacobians), so repeated ``t`` cost
only the state-dependent arithmetic. Values are computed exactly at each ``t``; there is
no interpolation error.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.constants import GM_DEFAULT, GM_MOON, GM_SUN
from geosync_propagator.core.frames import gcrf_to_itrf_matrix, ric_matrix
from geosync_propagator.core.gravity import (
    GravityField,
    SphericalHarmonicGravity,
    egm96_path,
    load_gfc,
)
from geosync_propagator.core.srp import ShadowModel, srp_acceleration
from geosync_propagator.core.third_body import SunMoonEphemeris, point_mass_perturbation
from geosync_propagator.core.timescales import EopPolicy, Epoch

__all__ = ["ForceModel", "ForceModelError", "ForceSpecError"]

_GRAVITY_TOKEN = re.compile(r"^gravity(\d+)x(\d+)$")
_SPEC_TOKENS = ("twobody", "gravityNxM", "sun", "moon", "srp")


class ForceModelError(ValueError):
    """Invalid force-model parameter; ``value`` is the offending value."""

    def __init__(self, message: str, value: object) -> None:
        super().__init__(f"{message}: {value!r}")
        self.value = value


class ForceSpecError(ForceModelError):
    """Unknown or repeated token in a force-model spec string; ``value`` is the token."""


@dataclass(frozen=True)
class _Environment:
    """State-independent quantities at one t (None where not needed)."""

    gcrf_to_itrf: NDArray[np.float64] | None
    r_sun: NDArray[np.float64] | None
    r_moon: NDArray[np.float64] | None


class ForceModel:
    """Sum of the selected perturbing accelerations, in GCRF.

    Parameters
    ----------
    epoch0 : Epoch
        Reference epoch; ``t`` arguments are SI seconds after it.
    mu : float
        Earth gravitational parameter, m^3/s^2, for the central term and the harmonics.
    gravity_degree, gravity_order : int
        Harmonic truncation N x M (0 = no harmonics; order defaults to degree).
    sun, moon : bool
        Point-mass lunisolar perturbations (DE421, with the indirect term).
    srp : bool
        Cannonball solar radiation pressure; needs ``mass``, ``area`` and ``cr``.
    mass : float, optional
        Spacecraft mass, kg.
    area : float, optional
        Cross-section facing the Sun, m^2.
    cr : float, optional
        Reflectivity coefficient C_r (1..2).
    shadow : {"conical", "cylindrical"}
        Earth shadow model for SRP.
    ric_acceleration : array_like (3,), optional
        Constant acceleration (radial, in-track, cross-track), m/s^2 (paper Fig. 2).
    gravity_field : GravityField, optional
        Coefficients; default the shipped EGM96 to degree 20.
    eop_policy : {"raise", "zero"}
        EOP behaviour outside the IERS table (see ``Epoch.eop``).
    cache_size : int
        Number of distinct ``t`` whose environment is memoised.

    """

    def __init__(
        self,
        epoch0: Epoch,
        mu: float = GM_DEFAULT,
        gravity_degree: int = 0,
        gravity_order: int | None = None,
        sun: bool = False,
        moon: bool = False,
        srp: bool = False,
        mass: float | None = None,
        area: float | None = None,
        cr: float | None = None,
        shadow: ShadowModel = "conical",
        ric_acceleration: ArrayLike | None = None,
        gravity_field: GravityField | None = None,
        eop_policy: EopPolicy = "raise",
        cache_size: int = 64,
    ) -> None:
        if not isinstance(epoch0, Epoch):
            raise ForceModelError("epoch0 must be an Epoch", epoch0)
        if not (math.isfinite(mu) and mu > 0.0):
            raise ForceModelError("mu must be positive and finite", mu)
        if shadow not in ("conical", "cylindrical"):
            raise ForceModelError("shadow must be 'conical' or 'cylindrical'", shadow)
        if cache_size < 1:
            raise ForceModelError("cache_size must be >= 1", cache_size)
        self.epoch0 = epoch0
        self.mu = float(mu)
        self.sun = bool(sun)
        self.moon = bool(moon)
        self.srp = bool(srp)
        self.shadow: ShadowModel = shadow
        self.eop_policy: EopPolicy = eop_policy
        self._cache_size = int(cache_size)
        self._cache: dict[float, _Environment] = {}

        self.gravity: SphericalHarmonicGravity | None = None
        if gravity_degree > 0:
            field = gravity_field if gravity_field is not None else load_gfc(egm96_path())
            self.gravity = SphericalHarmonicGravity(field, gravity_degree, gravity_order, mu)

        self._cr_a_m = 0.0
        if self.srp:
            for name, value in (("mass", mass), ("area", area), ("cr", cr)):
                if value is None or not (math.isfinite(value) and value > 0.0):
                    raise ForceModelError(f"srp needs a positive finite {name}", value)
            self._cr_a_m = float(cr) * float(area) / float(mass)
        self.mass, self.area, self.cr = mass, area, cr

        self.ric_acceleration: NDArray[np.float64] | None = None
        if ric_acceleration is not None:
            a_ric = np.asarray(ric_acceleration, dtype=np.float64)
            if a_ric.shape != (3,) or not np.all(np.isfinite(a_ric)):
                raise ForceModelError("ric_acceleration must be 3 finite values", a_ric)
            self.ric_acceleration = a_ric

        self._ephemeris = SunMoonEphemeris() if (self.sun or self.moon or self.srp) else None

    @classmethod
    def from_spec(
        cls,
        epoch0: Epoch,
        spec: str,
        mass: float | None = None,
        area: float | None = None,
        cr: float | None = None,
        **kwargs: object,
    ) -> ForceModel:
        """Build from the CLI spelling, e.g. ``"twobody,gravity4x4,sun,moon,srp"``.

        Tokens (comma separated, case-insensitive): ``twobody`` (point-mass Earth; always
        implied), ``gravityNxM`` (harmonics to degree N, order M, M <= N), ``sun``,
        ``moon``, ``srp`` (needs ``mass``, ``area``, ``cr``). Other keyword arguments go
        to the constructor (``mu``, ``shadow``, ``ric_acceleration``, ...).

        Raises
        ------
        ForceSpecError
            For an unknown, empty or repeated token.

        """
        options: dict[str, object] = {}
        seen: set[str] = set()
        for raw in spec.split(","):
            token = raw.strip().lower()
            match = _GRAVITY_TOKEN.match(token)
            key = "gravity" if match else token
            if key in seen:
                raise ForceSpecError("force-model token given twice", raw.strip())
            seen.add(key)
            if match:
                options["gravity_degree"] = int(match.group(1))
                options["gravity_order"] = int(match.group(2))
            elif token in ("sun", "moon", "srp"):
                options[token] = True
            elif token != "twobody":
                raise ForceSpecError(
                    f"unknown force-model token (known: {', '.join(_SPEC_TOKENS)})",
                    raw.strip(),
                )
        return cls(epoch0, mass=mass, area=area, cr=cr, **options, **kwargs)  # type: ignore[arg-type]

    def environment(self, t: float) -> _Environment:
        """GCRF->ITRF matrix and geocentric Sun/Moon (m, GCRF) at ``t``, memoised."""
        env = self._cache.get(t)
        if env is not None:
            return env
        epoch = self.epoch0 + t
        matrix = (
            gcrf_to_itrf_matrix(epoch, eop_policy=self.eop_policy)
            if self.gravity is not None and self.gravity.degree >= 2
            else None
        )
        r_sun = r_moon = None
        if self._ephemeris is not None:
            jd1, jd2 = epoch.tdb_jd()
            if self.sun or self.srp:
                r_sun, r_moon = self._ephemeris.sun_moon(jd1, jd2)
            else:
                r_moon = self._ephemeris.moon(jd1, jd2)
        env = _Environment(matrix, r_sun, r_moon)
        if len(self._cache) >= self._cache_size:
            del self._cache[next(iter(self._cache))]
        self._cache[t] = env
        return env

    def perturbation(
        self, t: float, r: NDArray[np.float64], v: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Perturbing acceleration, m/s^2, GCRF (central term excluded).

        Parameters
        ----------
        t : float
            SI seconds since ``epoch0``.
        r, v : ndarray (3,)
            GCRF position (m) and velocity (m/s); ``v`` is used only by the RIC term.

        """
        env = self.environment(float(t))
        acc = np.zeros(3)
        if env.gcrf_to_itrf is not None:
            m = env.gcrf_to_itrf
            x, y, z = m @ r
            acc += m.T @ np.array(self.gravity.acceleration_xyz(x, y, z))  # type: ignore[union-attr]
        if self.sun:
            acc += point_mass_perturbation(r, env.r_sun, GM_SUN)  # type: ignore[arg-type]
        if self.moon:
            acc += point_mass_perturbation(r, env.r_moon, GM_MOON)  # type: ignore[arg-type]
        if self.srp:
            acc += srp_acceleration(r, env.r_sun, self._cr_a_m, self.shadow)  # type: ignore[arg-type]
        if self.ric_acceleration is not None:
            acc += ric_matrix(r, v).T @ self.ric_acceleration
        return acc

    def acceleration(
        self, t: float, r: NDArray[np.float64], v: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Total acceleration ``-mu r/|r|^3 + perturbation`` (m/s^2, GCRF), for Cowell."""
        rn = math.sqrt(float(r @ r))
        return -self.mu / (rn * rn * rn) * r + self.perturbation(t, r, v)
