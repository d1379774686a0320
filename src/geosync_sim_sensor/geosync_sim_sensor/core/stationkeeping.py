"""A deterministic stationkeeping planner: east-west and north-south burns, as operators do.

The box is in the paper's angles, the ones the hybrid elements and the catalogue use:
the **mean longitude** ``lambda = raan + argp + M - G(t)`` (GCRF osculating Keplerian
elements, ``G`` the Greenwich mean sidereal angle of Eq. 1h) and the GCRF inclination. (It
differs from the geographic longitude by the precession since J2000, 0.2 deg in 2016, and
from the true-equator inclination by up to 0.1 deg: operators use the true-of-date frame; we
keep the stack's frame so that a controlled satellite is bounded in its own elements.)

Once a day at ``check_hour_utc`` (UTC clock) the planner forecasts the coasting truth (the
object's own force model, from the current state) over the next day at hourly samples,
fits ``lambda(t) = c0 + c1 t + lambda'' t^2 / 2`` plus once- and twice-daily harmonics
(the short-period terms of the osculating elements) by least squares with the tesseral
acceleration ``lambda'' = -k sin 2 (L - lambda_s)`` of the slot ``L`` known
(``catalogue.libration_constant``, zero without a tesseral gravity term), and:

* **East-west** (in-track burn, now): if the forecast parabola leaves ``L +- box`` within
  the day (or, already outside, moves further out), the drift rate is reset so that the
  parabola's apex lies at ``TARGET_FRACTION`` of the box on the far side (zero drift when
  beyond it: the box is regained as the parabola returns),
  ``lambda'_new = s sqrt(2 |lambda''| max(0, s (far - c0)))``, ``s = -sign(lambda'')``:
  the classical E-W cycle, 2 sqrt(4 box / |lambda''|) long (3 weeks at 0.0017 deg/day^2
  and 0.05 deg). Gauss: ``d lambda' = -3 dv / a`` (``da = 2 dv / n``,
  ``d lambda' = -1.5 n da / a``), so ``dv_i = -a (lambda'_new - c1) / 3``: ~0.1 m/s.
* **North-south** (cross-track burn, at the next node): if the inclination exceeds
  ``inclination_max_deg``, the velocity is rotated about the radius at the next node
  (argument of latitude 0 or 180 deg) so that the orbit pole becomes the GCRF pole: i -> 0
  (operators often overshoot to -i_max to double the cycle; the yearly Δv is the same,
  ~50 m/s/yr for the 0.75-0.95 deg/yr luni-solar drift); one burn of ``v i`` ~ m/s every
  ``i_max / (0.85 deg/yr)`` (3 weeks at 0.05 deg).

Burn sizes agree with the operators' figures (E-W: cm/s to dm/s every 1-3 weeks; N-S:
~2-3 m/s per 0.05 deg, ~50 m/s per year; Soop 1994, *Handbook of Geostationary Orbits*).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.constants import OMEGA_EARTH, SECONDS_PER_DAY
from geosync_propagator.core.dynamics import SiderealClock
from geosync_propagator.core.elements import convert
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.frames import greenwich_sidereal_angle, ric_matrix
from geosync_sim_sensor.core.catalogue import STABLE_LONGITUDES_DEG, libration_constant
from geosync_sim_sensor.core.maneuvers import PendingBurn, Segment, constant
from geosync_sim_sensor.core.scenario_sections import StationkeepingSpec

__all__ = ["FORECAST_HOURS", "TARGET_FRACTION", "StationkeepingPlanner", "plane_change"]

FORECAST_HOURS = 24  # h, the forecast of each check (hourly samples, 0..24 h)
TARGET_FRACTION = 0.9  # of the box half width: the apex of the E-W parabola
_MIN_NODE_LEAD_S = 600.0  # s, a node nearer than this is skipped for the next one


def plane_change(state: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the RIC Δv (m/s) rotating the velocity about the radius onto the equator.

    At a node the radius lies in the equator, and the rotation by the signed angle from the
    orbit pole to the GCRF pole, about the radius, makes the orbit equatorial; |v| and the
    position are kept (no change of a, e).
    """
    r, v = state[:3], state[3:]
    r_hat = r / np.linalg.norm(r)
    h = np.cross(r, v)
    h_hat = h / np.linalg.norm(h)
    z = np.array([0.0, 0.0, 1.0])
    theta = math.atan2(float(r_hat @ np.cross(h_hat, z)), float(h_hat @ z))
    rotated = (v * math.cos(theta) + np.cross(r_hat, v) * math.sin(theta)
               + r_hat * float(r_hat @ v) * (1.0 - math.cos(theta)))
    return ric_matrix(r, v) @ (rotated - v)


def _time_to_node(state: NDArray[np.float64], mu: float) -> float:
    """Return the time (s) to the next node (argument of latitude 0 or pi), > the lead."""
    r, v = state[:3], state[3:]
    h = np.cross(r, v)
    node = np.cross([0.0, 0.0, 1.0], h)
    node /= np.linalg.norm(node)
    u = math.atan2(float(h @ np.cross(node, r)) / float(np.linalg.norm(h)), float(node @ r))
    rate = float(np.linalg.norm(h)) / float(r @ r)  # du/dt, rad/s
    dt = (math.pi - u % math.pi) / rate
    return dt if dt > _MIN_NODE_LEAD_S else dt + math.pi / rate


class StationkeepingPlanner:
    """The daily planner of one controlled object (module docstring).

    Parameters
    ----------
    spec : StationkeepingSpec
        Box, inclination limit and check time.
    force : ForceModel
        The truth's force model (its ``epoch0`` is t = 0; its gravity field says whether
        the tesseral ``lambda''`` applies).

    """

    def __init__(self, spec: StationkeepingSpec, force: ForceModel) -> None:
        self.spec = spec
        self.mu = force.mu
        self.clock = SiderealClock(greenwich_sidereal_angle(force.epoch0,
                                                            eop_policy=force.eop_policy))
        sec, nanosec = force.epoch0.posix_utc()
        self._posix0 = sec + nanosec * 1e-9
        tesseral = force.gravity is not None and force.gravity.order >= 2
        k = math.radians(libration_constant()) / SECONDS_PER_DAY**2  # rad/s^2
        offset = math.radians(spec.longitude_deg - STABLE_LONGITUDES_DEG["L1"])
        self.acceleration = -k * math.sin(2.0 * offset) if tesseral else 0.0  # rad/s^2

    def next_check(self, t_s: float) -> float:
        """Return the first ``check_hour_utc`` instant after ``t_s`` (s since the epoch)."""
        phase = self.spec.check_hour_utc * 3600.0
        days = math.floor((self._posix0 + t_s - phase) / SECONDS_PER_DAY) + 1
        return days * SECONDS_PER_DAY + phase - self._posix0

    def mean_longitude(self, t_s: float, state: NDArray[np.float64],
                       segment: Segment) -> tuple[float, float]:
        """Return (lambda - L rad, drift rad/s) at ``t_s`` fitted to the day's forecast."""
        tau = np.arange(FORECAST_HOURS + 1) * 3600.0
        kep = convert(segment(t_s, state, t_s + tau), "cartesian", "keplerian", mu=self.mu)
        angle = kep[:, 3] + kep[:, 4] + kep[:, 5] - self.clock.angle(t_s + tau)
        offset = np.unwrap(np.remainder(angle - math.radians(self.spec.longitude_deg)
                                        + math.pi, 2.0 * math.pi) - math.pi)
        w = OMEGA_EARTH * tau
        design = np.column_stack([np.ones_like(tau), tau, np.cos(w), np.sin(w),
                                  np.cos(2.0 * w), np.sin(2.0 * w)])
        coef = np.linalg.lstsq(design, offset - 0.5 * self.acceleration * tau**2, rcond=None)[0]
        return float(coef[0]), float(coef[1])

    def plan(self, t_s: float, state: NDArray[np.float64],
             segment: Segment) -> list[PendingBurn]:
        """Return the E-W burn (now) and N-S burn (next node) this check decides."""
        burns = []
        c0, c1 = self.mean_longitude(t_s, state, segment)
        box = math.radians(self.spec.box_deg)
        if self._leaves_box(c0, c1, box):
            s = -math.copysign(1.0, self.acceleration if self.acceleration else c0)
            far = s * TARGET_FRACTION * box
            rate = s * math.sqrt(2.0 * abs(self.acceleration) * max(0.0, s * (far - c0)))
            a = float(convert(state, "cartesian", "keplerian", mu=self.mu)[0])
            burns.append(PendingBurn(t_s, constant([0.0, -a * (rate - c1) / 3.0, 0.0]),
                                     "east-west"))
        i_max = self.spec.inclination_max_deg
        h = np.cross(state[:3], state[3:])
        if i_max is not None and math.acos(h[2] / np.linalg.norm(h)) > math.radians(i_max):
            burns.append(PendingBurn(t_s + _time_to_node(state, self.mu), plane_change,
                                     "north-south"))
        return burns

    def _leaves_box(self, c0: float, c1: float, box: float) -> bool:
        """Whether ``c0 + c1 t + lambda'' t^2 / 2`` leaves [-box, box] within a day.

        A parabola already outside counts only if it goes further out: one returning by
        itself (after an apex a little beyond the far edge) needs no burn.
        """
        day = SECONDS_PER_DAY
        times = [0.0, day]
        if self.acceleration and 0.0 < -c1 / self.acceleration < day:
            times.append(-c1 / self.acceleration)
        path = [c0 + c1 * t + 0.5 * self.acceleration * t * t for t in times]
        return max(path) > max(box, c0) or min(path) < min(-box, c0)
