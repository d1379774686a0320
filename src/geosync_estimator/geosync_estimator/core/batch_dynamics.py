"""Equations of motion of K objects at once: hybrid elements and Cowell, shape (K, 6).

The lock-step catalogue fit (``catalogue_fit``) propagates every active object on one grid;
these are its rates, evaluated across objects with numpy at one time ``t`` (SI seconds, TT,
after the force model's ``epoch0``):

* :func:`hybrid_rates_many`: the hybrid model of ``dynamics.HybridModel`` (the paper's Eqs.
  8a-f with Eqs. 4a-c and 12, corrected as there: hub, GCRF state and equinoctial frame of
  ``elements.cartesian_and_frame_from_hub``, LVLH projection of the perturbation of
  ``_ElementModel._evaluate``) and the first row of its two-body A (``_hybrid_a_row``,
  Eqs. 10b-e corrected), each operation applied to all K objects in the scalar code's
  order, so the results equal ``HybridSpace.rates_and_a_row`` to round-off (tested);
* :func:`cartesian_rates_many`: ``batch_propagation.batch_derivatives``.

The perturbation (GCRF, m/s^2, central term excluded) comes from the propagator's batched
forces (``batch_forces.perturbation_batch``: ``ForceModel.perturbation``'s terms in its
order, harmonics, Sun, Moon, SRP, with the environment memoised per ``t``); the total
acceleration (the Hermite interpolants' node derivatives) is ``perturbation - mu r/|r|^3``
as ``batch_propagation.batch_rates`` forms it.

An object whose elements leave the hybrid set's domain (what makes ``elements`` raise an
``ElementError`` one object at a time: inclination above 90 deg, ``e >= 1``, ``delta_a <=
-1``, or not finite) is flagged in ``valid`` and evaluated at a stand-in state (zero
elements) so that nothing non-finite reaches the force model.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.batch_forces import perturbation_batch
from geosync_propagator.core.batch_propagation import batch_derivatives
from geosync_propagator.core.constants import A_GEO

from .state_space import HybridSpace

__all__ = ["HybridRates", "cartesian_rates_many", "hybrid_rates_many", "srp_parameters"]

F64 = NDArray[np.float64]


class HybridRates(NamedTuple):
    """:func:`hybrid_rates_many` of K objects (rows); ``valid`` (K,) flags usable rows."""

    rates: F64  # (K, 6) element rates, units of the set per second
    cartesian: F64  # (K, 6) GCRF state, m and m/s
    perturbation: F64  # (K, 3) GCRF perturbing acceleration, m/s^2
    acceleration: F64  # (K, 3) GCRF total acceleration (central term + perturbation), m/s^2
    a_row: F64  # (K, 6) first row of the two-body A
    valid: NDArray[np.bool_]


def srp_parameters(force, k: int, cr: F64 | None = None) -> F64 | None:
    """``C_r A / m`` (K,), m^2/kg, of ``force``'s SRP for K objects; None without SRP.

    ``cr`` (K,): each object's own C_r (``stm.SrpScaledForce``'s role: the force model
    with another C_r); default ``force.cr`` for all.
    """
    if not force.srp:
        return None
    coefficient = np.full(k, float(force.cr)) if cr is None else np.asarray(cr, dtype=float)
    return coefficient * float(force.area) / float(force.mass)


def cartesian_rates_many(force, t: float, y: F64, cram: F64 | None
                         ) -> tuple[F64, NDArray[np.bool_]]:  # fmt: skip
    """Cowell rates (K, 6) of GCRF states ``y`` (K, 6) and the finite-state mask (K,)."""
    valid = np.all(np.isfinite(y), axis=1)
    safe = np.where(valid[:, None], y, _STAND_IN_CARTESIAN)
    return batch_derivatives(force, t, safe, cram), valid


_STAND_IN_CARTESIAN = np.array([A_GEO, 0.0, 0.0, 0.0, 3074.66, 0.0])  # m, m/s: a GEO state


def _frame(q1: F64, q2: F64) -> tuple[F64, ...]:
    """``elements.equinoctial_frame`` element-wise: f, g, w on GCRF axes (9 arrays)."""
    q11, q22, q12 = q1 * q1, q2 * q2, q1 * q2
    k = 1.0 / (1.0 + q11 + q22)
    return ((1.0 - q11 + q22) * k, 2.0 * q12 * k, -2.0 * q1 * k,
            2.0 * q12 * k, (1.0 + q11 - q22) * k, 2.0 * q2 * k,
            2.0 * q1 * k, -2.0 * q2 * k, (1.0 - q11 - q22) * k)  # fmt: skip


def hybrid_rates_many(space: HybridSpace, t: float, y: F64, force, cram: F64 | None
                      ) -> HybridRates:  # fmt: skip
    """Hybrid rates, GCRF states, perturbations and two-body A rows of K objects at ``t``.

    Parameters
    ----------
    space : HybridSpace
        The set's clock (``G(t)``) and ``mu``.
    t : float
        SI seconds after ``force.epoch0``.
    y : ndarray (K, 6)
        Hybrid elements ``lambda delta_a ex ey q1 q2``.
    force : ForceModel
        The perturbations (no RIC term: ``perturbation_batch`` refuses none but ignores it).
    cram : ndarray (K,) or None
        ``C_r A / m`` per object (:func:`srp_parameters`), None without SRP.

    """
    mu, omega = space.mu, space.clock.omega
    cols = np.ascontiguousarray(y.T)  # (6, K): each element contiguous, faster ufuncs
    lam, da, ex, ey, q1, q2 = cols
    with np.errstate(invalid="ignore"):
        valid = (np.isfinite(cols).all(axis=0) & (np.hypot(q1, q2) <= 1.0)
                 & (np.hypot(ex, ey) < 1.0) & (da > -1.0))  # fmt: skip
    if not valid.all():
        cols[:, ~valid] = 0.0
    s = lam + space.clock.angle(t)
    a = A_GEO * (1.0 + da)
    p = a * (1.0 - ex * ex - ey * ey)
    cs, sn = np.cos(s), np.sin(s)
    r = p / (1.0 + ex * cs + ey * sn)
    k = np.sqrt(mu / p)
    px, py = r * cs, r * sn
    ux, uy = -k * (ey + sn), k * (ex + cs)
    fx, fy, fz, gx, gy, gz, wx, wy, wz = _frame(q1, q2)
    xt = np.empty((6, y.shape[0]))  # the GCRF states, element-major; x = xt.T (K, 6)
    for row, (e1, e2, f1, f2) in enumerate(((px, py, fx, gx), (px, py, fy, gy), (px, py, fz, gz),
                                            (ux, uy, fx, gx), (ux, uy, fy, gy),
                                            (ux, uy, fz, gz))):  # fmt: skip
        np.add(e1 * f1, e2 * f2, out=xt[row])
    x = xt.T
    rx, ry, rz = xt[0], xt[1], xt[2]
    rn2 = rx * rx + ry * ry + rz * rz
    pert = perturbation_batch(force, t, x[:, :3], cram)
    total = pert - (force.mu / (rn2 * np.sqrt(rn2)))[:, None] * x[:, :3]
    ax, ay, az = pert[:, 0], pert[:, 1], pert[:, 2]
    af = ax * fx + ay * fy + az * fz
    ag = ax * gx + ay * gy + az * gz
    ah = ax * wx + ay * wy + az * wz
    ar, at = cs * af + sn * ag, cs * ag - sn * af
    h = np.sqrt(mu * p)
    c_h = q2 * sn - q1 * cs
    rh, pr = r / h, p / r
    c = r / (2.0 * h) * (1.0 + q1 * q1 + q2 * q2) * ah
    rates = np.empty((6, y.shape[0]))
    rates[0] = h / (r * r) + rh * c_h * ah - omega
    rates[1] = 2.0 * A_GEO * (da + 1.0) ** 2 / h * ((ex * sn - ey * cs) * ar + pr * at)
    rates[2] = rh * (pr * sn * ar + (ex + (1.0 + pr) * cs) * at - ey * c_h * ah)
    rates[3] = rh * (-pr * cs * ar + (ey + (1.0 + pr) * sn) * at + ex * c_h * ah)
    rates[4] = c * sn
    rates[5] = c * cs
    hr2p = h / (r * r * p)
    a_row = np.zeros((6, y.shape[0]))
    a_row[0] = 2.0 * h / (r * p) * (ey * cs - ex * sn)
    a_row[1] = -1.5 * h / (r * r * (1.0 + da))
    a_row[2] = hr2p * (3.0 * a * ex + 2.0 * r * cs)
    a_row[3] = hr2p * (3.0 * a * ey + 2.0 * r * sn)
    return HybridRates(rates.T, x, pert, total, a_row.T, valid)
