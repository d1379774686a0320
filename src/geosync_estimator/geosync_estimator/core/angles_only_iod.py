"""General angles-only initial orbit: an attributable's admissible region, then a fit.

For objects outside the basin of ``iod.circular_geo_iod`` (drifting faster than about
1 deg/day, or eccentric): an admissible-region method (Milani et al. 2004, "Orbit
determination with very short arcs. I. Admissible regions", Celest. Mech. 90; Tommei,
Milani & Rossi 2007 for the Earth-orbit case).

1. The anchor tracklet's **attributable in the GCRF**: the observed unit lines of sight
   ``u_k`` (``MeasurementModel.line_of_sight``) and the site's GCRF positions ``s_k`` are
   fitted by straight lines in time; at their mid time ``t_a``: ``u``, ``u_dot`` (made
   orthogonal to ``u``), ``s``, ``s_dot``. The line fit's curvature error is that of
   ``core.association`` (<= 2.4e-5 rad in ``u`` over a 3-minute tracklet; the rate is free
   of it for symmetric spacing); the slope of the site's position is its velocity to
   ``omega^3 R mean(tau^2) / 6`` < 3 mm/s.
2. **Hypotheses** ``(rho, rho_dot)`` (topocentric range and range rate, m and m/s) on a
   grid: ``r = s + rho u``, ``v = s_dot + rho_dot u + rho u_dot``. Admissible: a bound
   orbit with ``|a / A - 1| <= max_delta_a`` and ``e <= max_eccentricity`` (``A`` =
   ``constants.A_GEO``), which bounds ``|r|`` to ``A (1 -+ max_delta_a)(1 -+ e_max)`` and
   so the range grid. A star (zero inertial rate: ``v`` ~ the site's 0.46 km/s, far below
   the 3.07 km/s of a GEO orbit) has no admissible hypothesis: ``e`` ~ 0.8 for every one.
3. **Ranking**: every admissible hypothesis is propagated (two-body, ``propagate_batch_at``,
   RK5 at ``RANKING_STEP``) to every observation, and scored by the sum of squared
   angles between its geometric line of sight (no light time: <= 0.13 s x 3.1 km/s =
   0.4 km, 2.3 arcsec, the same for every hypothesis) and the observed one, in sigmas.
4. **Refinement** of the best one by Levenberg-Marquardt on all six hybrid elements, with
   ``iod.circular_geo_iod``'s two-body model (light time, every angle type).

Grid resolution: a range step of ``range_step`` and a range-rate step of
``range_rate_step`` put the best node within half a step of the truth; the refinement's
basin (two-body, two nights) is far wider than that (tested by ``test_angles_only_iod``).

Units: SI (m, m/s, s, rad); states GCRF; epochs UTC ``Epoch``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from geosync_propagator.core.batch_propagation import propagate_batch_at
from geosync_propagator.core.constants import A_GEO
from geosync_propagator.core.dynamics import SiderealClock
from geosync_propagator.core.elements import ElementError, convert
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.timescales import Epoch

from .batch import _check_observations
from .iod import IodError, IodResult, kepler_hybrid_states
from .measurements import MeasurementModel, Observations
from .residuals import residuals

__all__ = [
    "RANKING_STEP",
    "AdmissibleRegion",
    "GcrfAttributable",
    "admissible_hypotheses",
    "admissible_region_iod",
    "gcrf_attributable",
]

F64 = NDArray[np.float64]
RANKING_STEP = 600.0  # s, RK5 two-body step of the ranking: ~1e-3 m over 2 days at GEO


@dataclass(frozen=True)
class AdmissibleRegion:
    """Bounds and grid of the hypotheses (module docstring).

    Attributes
    ----------
    max_delta_a : float
        Largest ``|a / A - 1|`` (0.05: drifts up to 27 deg/day).
    max_eccentricity : float
        Largest eccentricity (0.2).
    range_step : float
        m, range grid step (50 km).
    range_rate_step : float
        m/s, range-rate grid step (10 m/s).
    max_range_rate : float
        m/s, largest ``|rho_dot|`` (1000 m/s: a GEO-band orbit with e <= 0.2 moves
        radially at <= e v = 0.6 km/s, plus the site's 0.46 km/s).

    """

    max_delta_a: float = 0.05
    max_eccentricity: float = 0.2
    range_step: float = 50e3
    range_rate_step: float = 10.0
    max_range_rate: float = 1000.0

    def __post_init__(self) -> None:
        for name in ("max_delta_a", "max_eccentricity", "range_step", "range_rate_step",
                     "max_range_rate"):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0: {value!r}")
        if self.max_delta_a >= 1.0 or self.max_eccentricity >= 1.0:
            raise ValueError("max_delta_a and max_eccentricity must be < 1")


@dataclass(frozen=True)
class GcrfAttributable:
    """A tracklet's GCRF line of sight and site at its mid time ``epoch`` (module doc).

    ``u`` (3,) unit vector, ``u_dot`` (3,) 1/s (orthogonal to ``u``), ``site`` (3,) m,
    ``site_velocity`` (3,) m/s.
    """

    epoch: Epoch
    u: F64
    u_dot: F64
    site: F64
    site_velocity: F64


def gcrf_attributable(model: MeasurementModel, index: Sequence[int]) -> GcrfAttributable:
    """Return the GCRF attributable of the observations ``index`` (>= 2 instants) of ``model``.

    Raises
    ------
    ValueError
        Fewer than two distinct instants.

    """
    obs = model.observations
    index = list(index)
    first = obs.epochs[index[0]]
    t = np.array([obs.epochs[k] - first for k in index])
    if t.size < 2 or np.ptp(t) <= 0.0:
        raise ValueError(f"an attributable needs two instants: {index!r}")
    sight = [model.line_of_sight(k) for k in index]
    u_k = np.array([s[0] for s in sight])
    s_k = np.array([s[1] for s in sight])
    mid = float(t.mean())
    tau = t - mid
    denominator = float(tau @ tau)
    u = u_k.mean(axis=0)
    u_dot = tau @ (u_k - u) / denominator
    norm = float(np.linalg.norm(u))
    u /= norm
    u_dot = (u_dot - (u_dot @ u) * u) / norm
    site = s_k.mean(axis=0)
    site_velocity = tau @ (s_k - site) / denominator
    return GcrfAttributable(first + mid, u, u_dot, site, site_velocity)


def admissible_hypotheses(att: GcrfAttributable, mu: float,
                          region: AdmissibleRegion) -> F64:  # fmt: skip
    """GCRF states (H, 6) at ``att.epoch`` of the admissible grid hypotheses (may be empty)."""
    b = float(att.site @ att.u)
    c = float(att.site @ att.site)

    def range_at(radius: float) -> float:
        return -b + math.sqrt(max(b * b - c + radius * radius, 0.0))

    r_min = A_GEO * (1.0 - region.max_delta_a) * (1.0 - region.max_eccentricity)
    r_max = A_GEO * (1.0 + region.max_delta_a) * (1.0 + region.max_eccentricity)
    rho = np.arange(range_at(r_min), range_at(r_max) + region.range_step, region.range_step)
    rho_dot = np.arange(-region.max_range_rate, region.max_range_rate + region.range_rate_step,
                        region.range_rate_step)  # fmt: skip
    rr, rd = (g.reshape(-1) for g in np.meshgrid(rho, rho_dot, indexing="ij"))
    r = att.site + rr[:, None] * att.u
    v = att.site_velocity + rd[:, None] * att.u + rr[:, None] * att.u_dot
    radius = np.linalg.norm(r, axis=1)
    speed2 = np.einsum("ij,ij->i", v, v)
    energy = 2.0 / radius - speed2 / mu
    with np.errstate(divide="ignore"):
        a = np.where(energy > 0.0, 1.0 / energy, np.inf)
    e_vec = ((speed2 - mu / radius)[:, None] * r
             - np.einsum("ij,ij->i", r, v)[:, None] * v) / mu  # fmt: skip
    e = np.linalg.norm(e_vec, axis=1)
    keep = (np.abs(a / A_GEO - 1.0) <= region.max_delta_a) & (e <= region.max_eccentricity)
    return np.hstack([r[keep], v[keep]])


def _rank(model: MeasurementModel, att: GcrfAttributable, states: F64, mu: float) -> F64:
    """Sum of squared line-of-sight misses (in sigmas) of each hypothesis (module doc)."""
    obs = model.observations
    t = np.array([e - att.epoch for e in obs.epochs])
    sight = [model.line_of_sight(k) for k in range(len(obs))]
    u_k = np.array([s[0] for s in sight])
    s_k = np.array([s[1] for s in sight])
    sigma = 0.5 * (obs.sigma_1 + obs.sigma_2)
    force = ForceModel.from_spec(att.epoch, "twobody", mu=mu)
    cost = np.zeros(states.shape[0])
    for sign in (1.0, -1.0):  # forward and backward from the anchor
        side = np.flatnonzero(sign * t >= 0.0)
        if side.size == 0:
            continue
        flipped = states * np.array([1.0, 1.0, 1.0, sign, sign, sign])
        at = propagate_batch_at(force, flipped, RANKING_STEP, sign * t[side])  # (K, H, 6)
        los = at[..., :3] - s_k[side, None, :]
        los /= np.linalg.norm(los, axis=-1, keepdims=True)
        miss = np.linalg.norm(los - u_k[side, None, :], axis=-1) / sigma[side, None]
        cost += (miss**2).sum(axis=0)
    return cost


def admissible_region_iod(observations: Observations, anchor: Sequence[int], epoch: Epoch,
                          mu: float, region: AdmissibleRegion | None = None,
                          eop_policy: str = "raise") -> IodResult:  # fmt: skip
    """Determine an initial GCRF state at ``epoch`` from angles only (module docstring).

    Parameters
    ----------
    observations : Observations
        Every observation of the object (several tracklets, sites, nights).
    anchor : sequence of int
        Indices of one tracklet's observations (>= 2 instants): the attributable.
    epoch : Epoch
        Epoch of the result.
    mu : float
        m^3/s^2, gravitational parameter.
    region : AdmissibleRegion, optional
        Bounds and grid (default ``AdmissibleRegion()``).
    eop_policy : {"raise", "zero"}
        EOP behaviour outside the IERS table.

    Raises
    ------
    InsufficientDataError
        Too few observations or all at one instant.
    IodError
        No admissible hypothesis (e.g. a star), or the refinement left the bound orbits.

    """
    _check_observations(observations)
    region = region or AdmissibleRegion()
    model = MeasurementModel(observations, eop_policy)  # type: ignore[arg-type]
    att = gcrf_attributable(model, anchor)
    states = admissible_hypotheses(att, mu, region)
    if states.shape[0] == 0:
        raise IodError("no admissible near-geosynchronous orbit", "anchor tracklet")
    best = states[int(np.argmin(_rank(model, att, states, mu)))]
    g0 = greenwich_sidereal_angle(epoch, eop_policy=eop_policy)
    omega = SiderealClock(g0).omega
    dt_obs = np.array([e - epoch for e in observations.epochs])
    observed, sigma = observations.values(), observations.sigmas()
    try:
        g_a = greenwich_sidereal_angle(att.epoch, eop_policy=eop_policy)
        y_a = convert(best, "cartesian", "hybrid", g_a, mu)
        x0 = kepler_hybrid_states(y_a, g_a, np.array([epoch - att.epoch]), mu, omega)[0]
        y0 = convert(x0, "cartesian", "hybrid", g0, mu)

        def resid(y: F64) -> F64:
            pred = model.predict(lambda index, offsets: kepler_hybrid_states(
                y, g0, dt_obs[index] + offsets, mu, omega))
            return (residuals(observed, pred.computed) / sigma).reshape(-1)

        sol = least_squares(resid, y0, method="lm", x_scale=np.full(6, 1e-4))
        y = sol.x.copy()
        if not np.all(np.isfinite(y)):
            raise IodError("initial orbit determination failed", sol.message)
        y[0] %= 2.0 * math.pi
        x = kepler_hybrid_states(y, g0, np.zeros(1), mu, omega)[0]
    except ElementError as error:
        raise IodError("initial orbit determination left the bound orbits",
                       f"{type(error).__name__}: {error}") from error  # fmt: skip
    rms = float(np.sqrt(np.mean(sol.fun**2)))
    return IodResult(epoch, x, y, rms, str(sol.message))
