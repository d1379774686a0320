"""Analytic Jacobians between hybrid elements and GCRF Cartesian states.

``d(cartesian)/d(hybrid)``: its top three rows are the paper's dR_ECI/dX of Eq. (18), the
derivative of the (corrected) Eq. (12). ``d(hybrid)/d(cartesian)`` is derived independently
(not by matrix inversion) from the definitions, so the inverse property is a real check:

* ``delta_a`` from vis-viva ``1/a = 2/r - v^2/mu``: ``da/dr = 2 a^2 r^T / r^3``,
  ``da/dv = 2 a^2 v^T / mu`` (the corrected Eq. A2).
* ``q1 = w_x / (1 + w_z)``, ``q2 = -w_y / (1 + w_z)`` with ``w = H/|H|``, ``H = r x v``.
* ``ex = e . f(q)``, ``ey = e . g(q)`` with ``e = ((v^2 - mu/r) r - (r.v) v)/mu``.
* ``lambda = atan2(r . g(q), r . f(q)) - G``.

Rows and columns are ordered as in ``elements.COMPONENTS``; units follow the element sets
(m, m/s, rad, dimensionless).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .constants import A_GEO, GM_DEFAULT
from .elements import hub_from_cartesian, hub_from_hybrid


def _frame_derivatives(q1: ArrayLike, q2: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """f, g and df/dq1, df/dq2, dg/dq1, dg/dq2, each (..., 3) for q1, q2 of shape (...).

    ``f`` and ``g`` are ``elements.equinoctial_frame``'s expressions, elementwise.
    """
    q1, q2 = np.asarray(q1, dtype=np.float64), np.asarray(q2, dtype=np.float64)
    q11, q22, q12 = q1 * q1, q2 * q2, q1 * q2
    k = 1.0 / (1.0 + q11 + q22)
    f = np.stack([(1.0 - q11 + q22) * k, 2.0 * q12 * k, -2.0 * q1 * k], axis=-1)
    g = np.stack([2.0 * q12 * k, (1.0 + q11 - q22) * k, 2.0 * q2 * k], axis=-1)
    zero, two, k = np.zeros_like(q1), np.full_like(q1, 2.0), k[..., None]
    t1, t2 = (2.0 * q1)[..., None], (2.0 * q2)[..., None]
    df1 = (np.stack([-2.0 * q1, 2.0 * q2, -two], axis=-1) - t1 * f) * k
    df2 = (np.stack([2.0 * q2, 2.0 * q1, zero], axis=-1) - t2 * f) * k
    dg1 = (np.stack([2.0 * q2, 2.0 * q1, zero], axis=-1) - t1 * g) * k
    dg2 = (np.stack([2.0 * q1, -2.0 * q2, two], axis=-1) - t2 * g) * k
    return f, g, df1, df2, dg1, dg2


def cartesian_wrt_hybrid(
    y: ArrayLike, g: ArrayLike, mu: float = GM_DEFAULT
) -> NDArray[np.float64]:
    """Jacobian d(x y z vx vy vz)/d(lambda delta_a ex ey q1 q2), shape (6, 6) or (N, 6, 6).

    Parameters
    ----------
    y : array_like (6,) or (N, 6)
        Hybrid elements (rad, -, -, -, -, -); one row per Jacobian.
    g : float or array_like (N,)
        Greenwich sidereal angle G(t) (rad) of each row.
    mu : float
        Gravitational parameter (m^3/s^2).

    Returns
    -------
    ndarray (6, 6) or (N, 6, 6)
        Rows GCRF position (m) and velocity (m/s); columns hybrid elements. One NumPy
        pass serves all N rows (e.g. every node of a trajectory); tested equal to
        row-by-row calls within 1e-15 relative.

    Raises
    ------
    ElementError
        For the first row outside the hybrid set's domain (``hub_from_hybrid``).

    """
    y = np.asarray(y, dtype=np.float64)
    if y.ndim == 1:
        return cartesian_wrt_hybrid(y[None], g, mu)[0]
    gs = np.broadcast_to(np.asarray(g, dtype=np.float64), y.shape[:1])
    lam, da, ex, ey, q1, q2 = y.T
    ok = (np.hypot(q1, q2) <= 1.0) & (np.hypot(ex, ey) < 1.0) & (da > -1.0)
    if not np.all(ok):
        bad = int(np.flatnonzero(~ok)[0])
        hub_from_hybrid(y[bad], float(gs[bad]))  # raises the scalar form's error
    s = lam + gs
    a = A_GEO * (1.0 + da)
    da1 = 1.0 + da
    cs, sn = np.cos(s), np.sin(s)
    p = a * (1.0 - ex * ex - ey * ey)
    w = 1.0 + ex * cs + ey * sn
    r = p / w
    k = np.sqrt(mu / p)
    big_x, big_y = r * cs, r * sn
    u, v = -k * (ey + sn), k * (ex + cs)
    f, gv, df1, df2, dg1, dg2 = _frame_derivatives(q1, q2)
    # in-plane partials d(X, Y, U, V)/d(lambda, delta_a, ex, ey); U, V = velocity components
    dr_dl = -r * (ey * cs - ex * sn) / w
    dr_dex = (-2.0 * a * ex - r * cs) / w
    dr_dey = (-2.0 * a * ey - r * sn) / w
    dk_dex, dk_dey = k * a * ex / p, k * a * ey / p
    plane = np.stack([
        np.stack([dr_dl * cs - big_y, big_x / da1, dr_dex * cs, dr_dey * cs], axis=1),
        np.stack([dr_dl * sn + big_x, big_y / da1, dr_dex * sn, dr_dey * sn], axis=1),
        np.stack([-k * cs, -0.5 * u / da1, -dk_dex * (ey + sn), -dk_dey * (ey + sn) - k],
                 axis=1),
        np.stack([-k * sn, -0.5 * v / da1, dk_dex * (ex + cs) + k, dk_dey * (ex + cs)],
                 axis=1),
    ], axis=1)  # (N, 4, 4)  # fmt: skip
    jac = np.empty((y.shape[0], 6, 6))
    jac[:, 0:3, 0:4] = f[:, :, None] * plane[:, None, 0] + gv[:, :, None] * plane[:, None, 1]
    jac[:, 3:6, 0:4] = f[:, :, None] * plane[:, None, 2] + gv[:, :, None] * plane[:, None, 3]
    jac[:, 0:3, 4] = big_x[:, None] * df1 + big_y[:, None] * dg1
    jac[:, 0:3, 5] = big_x[:, None] * df2 + big_y[:, None] * dg2
    jac[:, 3:6, 4] = u[:, None] * df1 + v[:, None] * dg1
    jac[:, 3:6, 5] = u[:, None] * df2 + v[:, None] * dg2
    return jac


def _skew(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix [a x] with [a x] b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def hybrid_wrt_cartesian(
    x: ArrayLike, mu: float = GM_DEFAULT
) -> NDArray[np.float64]:
    """Jacobian d(lambda delta_a ex ey q1 q2)/d(x y z vx vy vz), shape (6, 6).

    Parameters
    ----------
    x : array_like (6,)
        GCRF position (m) and velocity (m/s).
    mu : float
        Gravitational parameter (m^3/s^2).

    Returns
    -------
    ndarray (6, 6)
        Independent of the sidereal angle (lambda = s - G shifts by a constant).

    """
    xv = np.asarray(x, dtype=np.float64)
    rv, vv = xv[0:3], xv[3:6]
    _, a, _, _, q1, q2 = hub_from_cartesian(xv, mu)
    rn = math.sqrt(rv @ rv)
    v2 = vv @ vv
    hvec = np.cross(rv, vv)
    hn = math.sqrt(hvec @ hvec)
    w = hvec / hn
    # d w / d(r, v)  (3 x 6)
    dw_dh = (np.eye(3) - np.outer(w, w)) / hn
    dw = np.hstack([dw_dh @ -_skew(vv), dw_dh @ _skew(rv)])
    c = 1.0 / (1.0 + w[2])
    dq1 = c * dw[0] - w[0] * c * c * dw[2]
    dq2 = -c * dw[1] + w[1] * c * c * dw[2]
    f, g, df1, df2, dg1, dg2 = _frame_derivatives(q1, q2)
    df = np.outer(df1, dq1) + np.outer(df2, dq2)  # (3, 6)
    dg = np.outer(dg1, dq1) + np.outer(dg2, dq2)
    # eccentricity vector
    rdv = rv @ vv
    ecc = ((v2 - mu / rn) * rv - rdv * vv) / mu
    de_dr = ((v2 - mu / rn) * np.eye(3) + mu * np.outer(rv, rv) / rn**3 - np.outer(vv, vv)) / mu
    de_dv = (2.0 * np.outer(rv, vv) - rdv * np.eye(3) - np.outer(vv, rv)) / mu
    de = np.hstack([de_dr, de_dv])
    # true longitude s = atan2(r.g, r.f)
    xc, yc = rv @ f, rv @ g
    dxc = np.concatenate([f, np.zeros(3)]) + rv @ df
    dyc = np.concatenate([g, np.zeros(3)]) + rv @ dg
    jac = np.empty((6, 6))
    jac[0] = (xc * dyc - yc * dxc) / (xc * xc + yc * yc)
    jac[1, 0:3] = 2.0 * a * a * rv / rn**3 / A_GEO
    jac[1, 3:6] = 2.0 * a * a * vv / mu / A_GEO
    jac[2] = f @ de + ecc @ df
    jac[3] = g @ de + ecc @ dg
    jac[4] = dq1
    jac[5] = dq2
    return jac
