"""Force terms of the batched propagation, evaluated across N objects with numpy.

Each mirrors its scalar counterpart term by term (``gravity.py``, ``third_body``, ``srp``),
and :func:`perturbation_batch` sums them as ``ForceModel.perturbation`` does (same terms,
same order; the RIC term is not offered):

* the harmonics of a ``SphericalHarmonicGravity`` (its ``acceleration_many``: the V/W
  recursion of Montenbruck & Gill eqs. (3.29)-(3.33), same tables, vectorised over points);
* Sun and Moon point masses with the indirect term (``third_body``);
* cannonball SRP with the conical or cylindrical shadow of ``srp.py``, with a per-object
  ``C_r A / m``.

Element-wise numpy ufuncs are correctly rounded like the Python float arithmetic of the
scalar path (``arcsin``/``arccos`` may differ by an ulp from ``math``); sums taken in another
order differ by round-off (``test/test_batch_propagation.py`` bounds them).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.batch_variational import harmonic_acceleration_gcrf
from geosync_propagator.core.constants import (
    AU,
    GM_MOON,
    GM_SUN,
    R_EARTH_SHADOW,
    R_SUN,
    SOLAR_PRESSURE_1AU,
)
from geosync_propagator.core.gravity import SphericalHarmonicGravity

__all__ = [
    "BatchPropagationError",
    "gravity_acceleration_batch",
    "perturbation_batch",
    "perturbation_in",
    "srp_acceleration_batch",
    "third_body_batch",
]

F64 = NDArray[np.float64]


class BatchPropagationError(ValueError):
    """Invalid input to the batched propagation; ``value`` is the offending value."""

    def __init__(self, message: str, value: object) -> None:
        super().__init__(f"{message}: {value!r}")
        self.value = value


def gravity_acceleration_batch(gravity: SphericalHarmonicGravity, r_itrf: ArrayLike) -> F64:
    """Perturbing harmonic acceleration (N, 3), m/s^2 ITRF, at ITRF points (N, 3), m.

    ``SphericalHarmonicGravity.acceleration_many``: the recursion of the scalar model
    (same tables) over all points at once, the terms summed as one matrix product.
    """
    r = np.asarray(r_itrf, dtype=np.float64)
    if r.ndim != 2 or r.shape[1] != 3:
        raise BatchPropagationError("r_itrf must have shape (N, 3)", r.shape)
    return gravity.acceleration_many(r)


def third_body_batch(r: F64, body: F64, gm: float) -> F64:
    """Point-mass perturbation (N, 3), m/s^2 GCRF, direct minus indirect term.

    ``r`` (N, 3) satellites and ``body`` (3,) or (N, 3) the body, geocentric GCRF, m;
    ``third_body.point_mass_perturbation_xyz`` element-wise.
    """
    s = np.asarray(body, dtype=np.float64)
    d = s - r
    dn = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    kd = dn * dn * dn
    if s.ndim == 1:  # one body for all: its indirect term once (the same floats)
        sn = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
        return gm * (d / kd[:, None] - s / (sn * sn * sn))
    sn = np.sqrt(s[:, 0] * s[:, 0] + s[:, 1] * s[:, 1] + s[:, 2] * s[:, 2])
    ks = sn * sn * sn
    return gm * (d / kd[:, None] - s / ks[:, None])


def _conical(r: F64, s: F64) -> F64:
    """``srp._conical`` element-wise: illuminated fraction (N,) in [0, 1].

    The full-Sun test ``c >= a + b`` is made first on ``cos c`` (with a 1e-9 margin, so no
    object near the boundary is decided by it) and the disc-overlap formulae are evaluated
    only for the others (near or in the Earth's shadow): the same values, fewer operations.
    """
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    tx, ty, tz = s[:, 0] - x, s[:, 1] - y, s[:, 2] - z
    d_sun = np.sqrt(tx * tx + ty * ty + tz * tz)
    d_earth = np.sqrt(x * x + y * y + z * z)
    a = np.arcsin(np.minimum(1.0, R_SUN / d_sun))
    b = np.arcsin(np.minimum(1.0, R_EARTH_SHADOW / d_earth))
    cos_c = -(x * tx + y * ty + z * tz) / (d_earth * d_sun)
    out = np.ones_like(x)
    near = np.flatnonzero(cos_c > np.cos(a + b) - 1e-9)  # a, b <= pi/2: cos monotonic
    if near.size == 0:
        return out
    a, b = a[near], b[near]
    c = np.arccos(np.maximum(-1.0, np.minimum(1.0, cos_c[near])))
    with np.errstate(divide="ignore", invalid="ignore"):  # c = 0 only in the umbra branch
        u = (c * c + a * a - b * b) / (2.0 * c)
        v = np.sqrt(np.maximum(0.0, a * a - u * u))
        area = (
            a * a * np.arccos(np.maximum(-1.0, np.minimum(1.0, u / a)))
            + b * b * np.arccos(np.maximum(-1.0, np.minimum(1.0, (c - u) / b)))
            - c * v
        )
        partial = 1.0 - area / (math.pi * a * a)
    annular = 1.0 - (b * b) / (a * a)
    out[near] = np.where(
        c >= a + b, 1.0, np.where(c <= b - a, 0.0, np.where(c <= a - b, annular, partial))
    )
    return out


def _cylindrical(r: F64, s: F64) -> F64:
    """``srp._cylindrical`` element-wise: illuminated fraction (N,), 0 or 1."""
    sn = np.sqrt(s[:, 0] * s[:, 0] + s[:, 1] * s[:, 1] + s[:, 2] * s[:, 2])
    u = s / sn[:, None]
    along = r[:, 0] * u[:, 0] + r[:, 1] * u[:, 1] + r[:, 2] * u[:, 2]
    p = r - along[:, None] * u
    off = np.sqrt(p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1] + p[:, 2] * p[:, 2])
    return np.where((along < 0.0) & (off < R_EARTH_SHADOW), 0.0, 1.0)


_SHADOW = {"conical": _conical, "cylindrical": _cylindrical}


def srp_acceleration_batch(
    r: F64, r_sun: F64, cr_area_over_mass: F64, model: str = "conical"
) -> F64:
    """Cannonball SRP (N, 3), m/s^2 GCRF: ``srp.srp_acceleration_xyz`` element-wise.

    ``r`` (N, 3) satellites and ``r_sun`` (3,) or (N, 3), geocentric GCRF, m;
    ``cr_area_over_mass`` (N,) ``C_r A / m``, m^2/kg; ``model`` the shadow model.
    """
    if model not in _SHADOW:
        raise BatchPropagationError("shadow must be 'conical' or 'cylindrical'", model)
    s = np.broadcast_to(r_sun, r.shape)
    nu = _SHADOW[model](r, s)
    d = r - s
    dn = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    k = nu * SOLAR_PRESSURE_1AU * cr_area_over_mass * AU * AU / (dn * dn * dn)
    return np.where(nu[:, None] <= 0.0, 0.0, d * k[:, None])


def perturbation_in(force, matrix: F64 | None, sun: F64 | None, moon: F64 | None, r: F64,
                    cr_area_over_mass: F64 | None = None) -> F64:  # fmt: skip
    """Perturbing acceleration (N, 3), m/s^2 GCRF, central term excluded, in an environment.

    ``ForceModel.perturbation``'s terms in its order (harmonics, Sun, Moon, SRP) for N GCRF
    positions ``r`` (N, 3), m. The environment: ``matrix`` GCRF -> ITRF, (3, 3) or (9,) for
    all objects or (N, 3, 3) one each (``batch_variational.harmonic_acceleration_gcrf``),
    ``sun`` and ``moon`` geocentric, m, GCRF, (3,) or (N, 3); ``cr_area_over_mass`` (N,)
    ``C_r A / m``, m^2/kg (needed with SRP). The RIC term of ``force`` is ignored.
    """
    if matrix is not None and force.gravity is not None:
        pert = harmonic_acceleration_gcrf(force.gravity, matrix, r)
    else:
        pert = np.zeros_like(r)
    if force.sun:
        pert += third_body_batch(r, sun, GM_SUN)
    if force.moon:
        pert += third_body_batch(r, moon, GM_MOON)
    if force.srp:
        pert += srp_acceleration_batch(r, sun, cr_area_over_mass, force.shadow)
    return pert


def perturbation_batch(force, t: float, r: F64, cr_area_over_mass: F64 | None = None) -> F64:
    """Perturbing acceleration (N, 3), m/s^2 GCRF, of N positions ``r`` (N, 3), m, at ``t``.

    ``t`` in SI seconds (TT) after ``force.epoch0``; the environment is the force model's
    own (``ForceModel.environment``: memoised, ``force.prepare`` the times first for many
    of them); :func:`perturbation_in` in it.
    """
    env = force.environment(float(t))
    return perturbation_in(force, None if env.matrix is None else np.array(env.matrix),
                           env.r_sun, env.r_moon, r, cr_area_over_mass)  # fmt: skip
