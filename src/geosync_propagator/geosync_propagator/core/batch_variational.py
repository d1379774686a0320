"""Variational equations of N objects: the full-force position gradient, vectorised.

The state transition matrix ``Phi(t, t0) = d x(t) / d x(t0)`` (GCRF Cartesian, (N, 6, 6))
obeys ``dPhi/dt = A Phi`` with ``A = [[0, I], [G, 0]]``: no force of the model depends on
the velocity, and ``G = d a / d r`` (N, 3, 3), s^-2, is the sum of

* two-body, analytic: ``-mu / r^3 (I - 3 r_hat r_hat^T)``;
* Sun and Moon point masses, analytic: ``-GM (I / |d|^3 - 3 d d^T / |d|^5)``, ``d = s - r``
  (the indirect term does not depend on r);
* the harmonics by forward differences of ``SphericalHarmonicGravity.acceleration_many``
  along the GCRF axes (the nominal and the 3 N displaced points in one call), rotated
  with the stage's matrix. Step ``GRADIENT_STEP_M`` = 1 m: truncation ``delta/2 |d^2 a|``
  relative to the gradient, ``(n+3) delta / (2 r) <= 7 / (2 * 4.2e7) = 8e-8`` for degree
  n <= 4 at GEO (terms ``r^-(n+2)``); round-off ``2 u |a_nm| / delta`` relative to
  ``(n+2) |a_nm| / r``: ``2 * 1.1e-16 * 4.2e7 / 4 = 2.3e-9``. The harmonic gradient is
  itself below 1e-3 of the two-body one at GEO, so G errs by < 1e-10 relative;
* solar radiation pressure is left out: ``|d a_SRP / d r| <= 2 |a_SRP| / |r - r_sun|``
  = 2 * 1e-6 / 1.5e11 = 1.3e-17 s^-2 in sunlight (``|a_SRP| <= 1e-6 m/s^2`` for
  C_r A/m <= 0.2 m^2/kg), against two-body ``2 mu / r^3 = 1.1e-8 s^-2`` at GEO: 1.2e-9
  relative. Crossing the penumbra (about 2 min, once a day in the eclipse seasons) the
  shadow function's gradient adds ``|a_SRP| / w`` (penumbra width w ~ 400 km at GEO):
  2.5e-12 s^-2, 2e-4 relative, for those minutes only: negligible for covariance mapping,
  stated here because it is not zero.

Integrated with the states by the same Runge-Kutta stages (``batch_propagation.rk_step_batch``),
the result is the derivative of the discrete RK5 map itself up to the error of ``G``
(internal differentiation: an explicit Runge-Kutta method commutes with linearisation).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.constants import GM_MOON, GM_SUN

__all__ = [
    "GRADIENT_STEP_M",
    "acceleration_gradient_batch",
    "harmonic_acceleration_gcrf",
    "variational_rates",
]

F64 = NDArray[np.float64]

GRADIENT_STEP_M = 1.0  # m, forward-difference step of the harmonic gradient (above)


def _point_mass_gradient(r: F64, body: F64, gm: float) -> F64:
    """``-GM (I / |d|^3 - 3 d d^T / |d|^5)`` (N, 3, 3), ``d = body - r``; body (3,) or (N, 3)."""
    d = np.asarray(body) - r
    dn2 = np.einsum("ni,ni->n", d, d)
    inv3 = 1.0 / (dn2 * np.sqrt(dn2))
    outer = d[:, :, None] * d[:, None, :] * (3.0 * inv3 / dn2)[:, None, None]
    return -gm * (np.eye(3)[None] * inv3[:, None, None] - outer)


def harmonic_acceleration_gcrf(gravity, matrix: F64, r: F64) -> F64:
    """Harmonic acceleration (M, 3), m/s^2 GCRF, at GCRF points ``r`` (M, 3), m.

    ``matrix``: GCRF -> ITRF, (3, 3) for all points, or (K, 3, 3) repeated over the M = q K
    points (point i uses matrix i mod K).
    """
    if matrix.size == 9:
        m = matrix.reshape(3, 3)
        return gravity.acceleration_many(r @ m.T) @ m
    m = np.tile(matrix.reshape(-1, 3, 3), (r.shape[0] // (matrix.size // 9), 1, 1))
    return (m.transpose(0, 2, 1) @ gravity.acceleration_many((m @ r[:, :, None])[:, :, 0])[
        :, :, None])[:, :, 0]  # fmt: skip


def acceleration_gradient_batch(force, env, r: F64) -> F64:
    """``G = d a / d r`` (N, 3, 3), s^-2, GCRF, of the force model at GCRF positions (N, 3), m.

    ``env`` is a ``batch_propagation.BatchEnvironment`` (one time for all objects or one
    each); the terms are those of the module docstring (SRP left out).
    """
    g = _point_mass_gradient(r, np.zeros(3), force.mu)  # two-body: d = -r
    if env.matrix is not None and force.gravity is not None:
        n, h = r.shape[0], GRADIENT_STEP_M
        points = np.broadcast_to(r, (4, n, 3)) + np.concatenate(
            [np.zeros((1, 1, 3)), h * np.eye(3)[:, None, :]]
        )  # nominal, +h e_x, e_y, e_z
        acc = harmonic_acceleration_gcrf(force.gravity, env.matrix, points.reshape(-1, 3))
        acc = acc.reshape(4, n, 3)
        g = g + np.moveaxis((acc[1:] - acc[0]) / h, 0, 2)  # [n, i, j] = da_i / dx_j
    if force.sun:
        g = g + _point_mass_gradient(r, env.sun, GM_SUN)
    if force.moon:
        g = g + _point_mass_gradient(r, env.moon, GM_MOON)
    return g


def variational_rates(force, env, phi: F64, r: F64) -> F64:
    """``dPhi/dt = [[0, I], [G, 0]] Phi`` (N, 6, 6) at GCRF positions ``r`` (N, 3), m."""
    out = np.empty_like(phi)
    out[:, :3] = phi[:, 3:]
    out[:, 3:] = acceleration_gradient_batch(force, env, r) @ phi[:, :3]
    return out
