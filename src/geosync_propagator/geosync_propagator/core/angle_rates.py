"""Optical angles, their rates and the 4 x 6 Jacobian of both, for many points at once.

What tracklet association needs of a prediction: the two angles (az/el, or RA/Dec in a
frame) of ``observation``'s light-time model, their time derivatives, and
``d(angle_1, angle_2, rate_1, rate_2) / d x(t)`` with respect to the GCRF state at the
reception epoch, to map a state covariance.

With ``x`` the line of sight in the angles' own frame (RA/Dec: ``B los``; az/el: the ENU
vector reordered as (N, E, U), so that ``azimuth = atan2(x_2, x_1)`` like right ascension)
and ``A = d(angles)/dx`` (``observation.radec_wrt_los``):

* angle rates ``A x_dot``, with ``x_dot = B J L (v_sat - v_site)`` for RA/Dec
  (``observation.radec_rates``) and, for az/el, ``E M (J L (v_sat - v_site) - w x los)``:
  the site's frame turns with the Earth (``w`` its GCRF rotation vector, ``d(M x)/dt =
  -M (w x x)`` for a fixed GCRF x; precession-nutation rates, 1e-12 rad/s, are left out);
* ``dx/dr = C = (frame) J L`` (``J`` the reduction Jacobian, ``L`` the light-time one:
  exactly ``observation.radec_wrt_position``'s chain), ``dx/dv = -tau C``: the transmit
  state ``x(t - tau) ~ x(t) - tau (v, a)``, as ``prediction.angle_partials`` perturbs it;
* ``d x_dot / dv = C``; ``d x_dot / dr = -(E M)[w x] J L`` for az/el (the frame rotation)
  and 0 for RA/Dec. Left out: the change of ``J L`` with r and v, relative size
  ``|v_sat| / c = 1e-5`` of the kept terms, and ``-tau dv/dr = -tau G``, ``tau |G| <=
  0.12 * 1.1e-8``;
* the second derivatives of the angles, ``d(A x_dot)/dx``, analytic (``_rate_wrt_los``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .frames import earth_rotation
from .observation import (
    ObservationGeometry,
    StateProvider,
    light_time_jacobian,
    radec_wrt_los,
)
from .reductions import Reduction, reduction_jacobian

__all__ = ["AngleRates", "angle_rates"]

F64 = NDArray[np.float64]
_NEU = [1, 0, 2]  # ENU -> (N, E, U), a permutation of the rows


@dataclass(frozen=True)
class AngleRates:
    """Angles, rates and their Jacobian at N points.

    Attributes
    ----------
    angles : ndarray (N, 2)
        rad: (azimuth, elevation) or (right ascension, declination), the first in
        [0, 2 pi), light-time corrected with the reduction.
    rates : ndarray (N, 2)
        rad/s, their time derivatives.
    jacobian : ndarray (N, 4, 6)
        ``d(angle_1, angle_2, rate_1, rate_2) / d x(t)``, x the GCRF state at reception
        (rad/m, rad/(m/s), rad/(s m), rad/m).
    range : ndarray (N,)
        m, ``c tau``.
    elevation : ndarray (N,)
        rad, for visibility: the az/el elevation itself, or for RA/Dec the elevation of
        the geometric line of sight (the reduction moves it by < 21 arcsec).

    """

    angles: F64
    rates: F64
    jacobian: F64
    range: F64
    elevation: F64


def _rate_wrt_los(x: F64, x_dot: F64) -> F64:
    """``d(A(x) x_dot) / dx`` (N, 2, 3), rad/(s m), at x (N, 3) m and x_dot (N, 3) m/s.

    ``rate_1 = (x_1 x2' - x_2 x1') / d^2``, ``rate_2 = (x3' d^2 - x_3 (x_1 x1' + x_2 x2'))
    / (|x|^2 d)`` with ``d = hypot(x_1, x_2)``, differentiated term by term.
    """
    x1, x2, x3 = x[:, 0], x[:, 1], x[:, 2]
    v1, v2, v3 = x_dot[:, 0], x_dot[:, 1], x_dot[:, 2]
    d2 = x1 * x1 + x2 * x2
    d = np.sqrt(d2)
    r2 = d2 + x3 * x3
    rate1 = (x1 * v2 - x2 * v1) / d2
    out = np.zeros((x.shape[0], 2, 3))
    out[:, 0, 0] = (v2 - 2.0 * rate1 * x1) / d2
    out[:, 0, 1] = (-v1 - 2.0 * rate1 * x2) / d2
    numerator = v3 * d2 - x3 * (x1 * v1 + x2 * v2)
    denominator = r2 * d
    rate2 = numerator / denominator
    dn = np.stack([2.0 * x1 * v3 - x3 * v1, 2.0 * x2 * v3 - x3 * v2, -(x1 * v1 + x2 * v2)], 1)
    dd = np.stack([2.0 * x1 * d + r2 * x1 / d, 2.0 * x2 * d + r2 * x2 / d, 2.0 * x3 * d], 1)
    out[:, 1] = (dn - rate2[:, None] * dd) / denominator[:, None]
    return out


def angle_rates(
    geometry: ObservationGeometry,
    provider: StateProvider,
    angle_type: str,
    reduction: Reduction,
    frame: str = "GCRF",
    rotation: F64 | None = None,
) -> AngleRates:
    """Angles, rates and Jacobian (module docstring) for the points of ``geometry``.

    Parameters
    ----------
    geometry : ObservationGeometry
        Site and reception epochs (possibly ``repeated`` for many satellites).
    provider : StateProvider
        GCRF states at shifted epochs (light time).
    angle_type : {"AZEL", "RADEC"}
        Which pair.
    reduction : {"geometric", "astrometric", "apparent"}
        As ``ObservationGeometry.predict`` / ``predict_radec``.
    frame : {"GCRF", "EME2000"}
        RA/Dec frame.
    rotation : ndarray (N, 3), optional
        The Earth's rotation vector in GCRF, rad/s, at each point (az/el only; computed
        from ``geometry.epoch_array`` when not given, which needs an unrepeated geometry).

    """
    if angle_type == "RADEC":
        p = geometry.predict_radec(provider, reduction, frame)
        rho, tau, state = p.rho, p.light_time, p.state_transmit
        to_frame = np.broadcast_to(p.frame_matrix, (rho.shape[0], 3, 3))
        jred = None if reduction == "geometric" else p.reduction_jacobian
        x = p.line_of_sight
        angles = p.values()
    elif angle_type == "AZEL":
        p = geometry.predict(provider, reduction=reduction)
        tau, state = p.light_time, p.state_transmit
        rho = state[:, :3] - geometry.site_gcrf
        to_frame = geometry.gcrf_to_enu[:, _NEU]
        jred = None
        if reduction != "geometric":
            jred = reduction_jacobian(rho, reduction, geometry.motion)
        x = p.rho_enu[:, _NEU]
        angles = np.stack([p.azimuth, p.elevation], axis=1)
    else:
        raise ValueError(f"angle_type must be 'AZEL' or 'RADEC', got {angle_type!r}")
    unit = rho / np.linalg.norm(rho, axis=1)[:, None]
    light = light_time_jacobian(unit, state[:, 3:])
    # C = (frame) J L; J = I for "geometric"
    c = (to_frame if jred is None else to_frame @ jred) @ light
    relative = state[:, 3:] - geometry.site_velocity_gcrf
    x_dot = np.einsum("nij,nj->ni", c, relative)
    n = rho.shape[0]
    a = radec_wrt_los(x)
    jac = np.empty((n, 4, 6))
    if angle_type == "AZEL":
        if rotation is None:
            rot = earth_rotation(geometry.epoch_array)
            rotation = np.asarray(rot.omega)[:, None] * rot.c2tirs[:, 2, :]
        los = np.einsum("nji,nj->ni", to_frame, x)  # frame rotations are orthogonal
        x_dot = x_dot - np.einsum("nij,nj->ni", to_frame, np.cross(rotation, los))
        # rows of (frame)[w x] are (frame row) x w: f . (w x y) = y . (f x w)
        turn = np.cross(to_frame, rotation[:, None, :])
        dxdot_dr = -((turn if jred is None else turn @ jred) @ light)
    rates = np.einsum("nij,nj->ni", a, x_dot)
    ab_c = np.concatenate([a, _rate_wrt_los(x, x_dot)], axis=1) @ c  # (A C; B C)
    jac[:, :, :3] = ab_c
    if angle_type == "AZEL":
        jac[:, 2:, :3] += a @ dxdot_dr
    jac[:, :2, 3:] = -tau[:, None, None] * ab_c[:, :2]
    jac[:, 2:, 3:] = -tau[:, None, None] * jac[:, 2:, :3] + ab_c[:, :2]
    if angle_type == "AZEL":
        elevation = angles[:, 1]
    else:
        enu = np.einsum("nij,nj->ni", geometry.gcrf_to_enu, rho)
        elevation = np.arctan2(enu[:, 2], np.hypot(enu[:, 0], enu[:, 1]))
    return AngleRates(angles, rates, jac, p.range, elevation)
