"""Catalogue predictions: many objects' angles, rates and covariance for one site, at once.

For N orbit estimates (GCRF state and optional 6x6 covariance, each at its own epoch), one
site and the grid ``start + k step`` (K points), every object's light-time-corrected angles
(az/el, or RA/Dec in GCRF/EME2000) with the request's reduction, their rates, the 4x4
covariance of ``(angle_1, angle_2, rate_1, rate_2)`` and a visibility flag: what tasking and
tracklet association (issue 12) need, in one vectorised run:

1. every estimate is brought to ``start`` with its STM (``batch_epochs``), the covariance
   with it: ``P(start) = Phi P Phi^T``;
2. all objects are propagated together on one Cowell grid (RK8 by default) with their STMs
   (``batch_propagation.BatchTrajectory``, quintic Hermite between nodes);
3. at each output time the angles, rates and their Jacobian ``H`` (4 x 6) follow from
   ``observation``'s light-time model (``angle_rates``), with the state at the transmit
   time from the reception state by ``x(t + o) = (r + o v + o^2/2 a, v + o a)``,
   ``a = -mu r / r^3``: the omitted ``o^2/2 |a_D| + o^3/6 |jerk|`` is ``0.5 * 0.14^2 * 3e-5
   + 0.14^3 / 6 * 1.6e-5 = 3e-7 m`` at GEO (``|o| <= 0.14 s``), 1e-14 rad of angle;
4. ``C = (H Phi) P(start) (H Phi)^T``.

Times are processed in chunks (``CHUNK_POINTS`` object-points at once) to bound memory.
:func:`predict_catalogue_sites` does steps 1 and 2 once for several sites' grids
(:class:`SiteGrid`: site, start, count, angle kind) and 3 and 4 per grid, on the one
trajectory: what a night's association at a network needs. An orbit's own
``cr_area_to_mass`` (``prediction.OrbitState``) is its SRP product in both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .angle_rates import angle_rates
from .batch_epochs import propagate_to_epoch
from .batch_propagation import BatchTrajectory, srp_parameters
from .forces import DEFAULT_AREA, DEFAULT_CR, DEFAULT_FORCES, DEFAULT_MASS, ForceModel
from .frames import earth_rotation
from .observation import ANGLE_TYPES, FRAMES, ObservationGeometry, Site
from .prediction import DEFAULT_REDUCTIONS, OrbitState
from .reductions import Reduction, check_reduction
from .timescales import Epoch

__all__ = [
    "CHUNK_POINTS",
    "CatalogueConfig",
    "CataloguePrediction",
    "CataloguePredictionError",
    "SiteGrid",
    "predict_catalogue",
    "predict_catalogue_sites",
]

F64 = NDArray[np.float64]
CHUNK_POINTS = 65_536  # object-points per chunk: ~60 MB of (P, 6, 6) work arrays


class CataloguePredictionError(ValueError):
    """Invalid catalogue prediction input; ``value`` is the offending value."""

    def __init__(self, message: str, value: object) -> None:
        super().__init__(f"{message}: {value!r}")
        self.value = value


@dataclass(frozen=True)
class CatalogueConfig:
    """Dynamics of catalogue predictions.

    Attributes
    ----------
    forces : str
        ``ForceModel.from_spec`` spelling.
    mass, area, cr : float
        kg, m^2, -: the SRP parameters of every object (the estimates carry none).
    method : {"rk8", "rk5"}
        Fixed-step method of the Cowell grid (``integrators.FIXED_STEP_METHODS``).
    step : float
        s, grid step. RK8 at 2880 s: 8.5e-3 m from an RK5 60 s run after 2 days at GEO
        (RK5 at 600 s: 0.33 m; bench/bench_catalogue_propagation.py), and the quintic
        Hermite between nodes errs by ``(n h)^6 r / 46080`` = 0.08 m (1800 s: 2e-4 m and
        5e-3 m): far below any estimate's uncertainty (1 arcsec is 170 m at GEO range).

    """

    forces: str = DEFAULT_FORCES
    mass: float = DEFAULT_MASS
    area: float = DEFAULT_AREA
    cr: float = DEFAULT_CR
    method: str = "rk8"
    step: float = 2880.0


@dataclass(frozen=True)
class CataloguePrediction:
    """What :func:`predict_catalogue` returns: N objects x K times.

    Attributes
    ----------
    epochs : list of K Epoch
        The grid.
    angles, rates : ndarray (N, K, 2)
        rad and rad/s (angle types as ``angle_rates.AngleRates``).
    covariance : ndarray (N, K, 4, 4)
        Of (angle_1, angle_2, rate_1, rate_2); zero for an object without covariance.
    range : ndarray (N, K)
        m, site to object.
    elevation : ndarray (N, K)
        rad (``AngleRates.elevation``).
    visible : ndarray (N, K) bool
        Elevation >= the minimum, and the site dark if asked.
    has_covariance : ndarray (N,) bool
    ages : ndarray (N,)
        s, ``start - epoch`` of each estimate (negative: predicted backwards).

    """

    epochs: list[Epoch]
    angles: F64
    rates: F64
    covariance: F64
    range: F64
    elevation: F64
    visible: NDArray[np.bool_]
    has_covariance: NDArray[np.bool_]
    ages: F64


def _taylor_provider(states: F64, mu: float):
    """States at ``t + o`` from states (P, 6) at t: the two-body Taylor step (docstring)."""
    r, v = states[:, :3], states[:, 3:]
    rn = np.linalg.norm(r, axis=1)
    a = -(mu / (rn * rn * rn))[:, None] * r

    def provider(_epochs, offsets: F64) -> F64:
        o = offsets[:, None]
        return np.hstack([r + o * v + (0.5 * o * o) * a, v + o * a])

    return provider


def _sun_elevation(force: ForceModel, geometry: ObservationGeometry, t: F64) -> F64:
    """Geometric elevation (K,), rad, of the Sun at the site at times t (s after start)."""
    force.prepare(t)
    sun = np.array([force.environment(x).sun for x in t.tolist()])
    enu = np.einsum("nij,nj->ni", geometry.gcrf_to_enu, sun - geometry.site_gcrf)
    return np.arctan2(enu[:, 2], np.hypot(enu[:, 0], enu[:, 1]))


@dataclass(frozen=True)
class SiteGrid:
    """One site's output grid of :func:`predict_catalogue_sites`: ``start + k step``, k < count.

    Attributes
    ----------
    site : Site
        The observer.
    start : Epoch
        First output time.
    count : int
        Number of outputs K >= 1.
    angle_type : {"AZEL", "RADEC"}
        Which angle pair (``observation.ANGLE_TYPES``).
    frame : {"GCRF", "EME2000"}
        RA/Dec frame (must be "GCRF" for AZEL).
    reduction : {"geometric", "astrometric", "apparent"}, optional
        Default ``prediction.DEFAULT_REDUCTIONS[angle_type]``.

    """

    site: Site
    start: Epoch
    count: int
    angle_type: str = "AZEL"
    frame: str = "GCRF"
    reduction: Reduction | None = None


def predict_catalogue(
    orbits: Sequence[OrbitState],
    site: Site,
    start: Epoch,
    step: float,
    count: int,
    *,
    angle_type: str = "AZEL",
    frame: str = "GCRF",
    reduction: Reduction | None = None,
    min_elevation: float = 0.0,
    max_sun_elevation: float | None = None,
    config: CatalogueConfig | None = None,
    mass: ArrayLike | None = None,
    area: ArrayLike | None = None,
    cr: ArrayLike | None = None,
) -> CataloguePrediction:
    """Predict N orbits at ``start + k step`` (k < ``count``) for ``site`` (module docstring).

    One :class:`SiteGrid` of :func:`predict_catalogue_sites` (see there for the parameters).
    """
    grid = SiteGrid(site, start, count, angle_type, frame, reduction)
    return predict_catalogue_sites(orbits, [grid], step, min_elevation=min_elevation,
                                   max_sun_elevation=max_sun_elevation, config=config,
                                   mass=mass, area=area, cr=cr)[0]  # fmt: skip


def _check_grid(grid: SiteGrid) -> Reduction:
    """Refuse a bad angle type or frame; return the grid's reduction."""
    if grid.angle_type not in ANGLE_TYPES:
        raise CataloguePredictionError(f"angle_type must be one of {ANGLE_TYPES}",
                                       grid.angle_type)  # fmt: skip
    if grid.frame not in FRAMES or (grid.angle_type == "AZEL" and grid.frame != "GCRF"):
        raise CataloguePredictionError("frame must be GCRF or EME2000 (RADEC only)", grid.frame)
    return check_reduction(grid.reduction or DEFAULT_REDUCTIONS[grid.angle_type])


def _srp_product(orbits: Sequence[OrbitState], force: ForceModel, cfg: CatalogueConfig,
                 mass: ArrayLike | None, area: ArrayLike | None,
                 cr: ArrayLike | None) -> dict[str, object]:  # fmt: skip
    """Return the SRP keywords of the batch propagators: per object ``C_r A / m`` (m^2/kg).

    From ``mass``, ``area``, ``cr`` (default the config's; ``srp_parameters`` checks them),
    replaced by an orbit's own ``cr_area_to_mass``; passed as ``cr`` with unit mass and area
    (cannonball SRP depends on the product alone; ``x * 1.0 / 1.0`` is ``x`` exactly). None
    without SRP in the force model.
    """
    product = srp_parameters(force, cfg.mass if mass is None else mass,
                             cfg.area if area is None else area,
                             cfg.cr if cr is None else cr, len(orbits))  # fmt: skip
    if product is None:
        return {}
    own = [o.cr_area_to_mass for o in orbits]
    product = np.array([x if c is None else c for x, c in zip(product.tolist(), own,
                                                              strict=True)])  # fmt: skip
    return {"mass": 1.0, "area": 1.0, "cr": product}


def predict_catalogue_sites(
    orbits: Sequence[OrbitState],
    grids: Sequence[SiteGrid],
    step: float,
    *,
    min_elevation: float = 0.0,
    max_sun_elevation: float | None = None,
    config: CatalogueConfig | None = None,
    mass: ArrayLike | None = None,
    area: ArrayLike | None = None,
    cr: ArrayLike | None = None,
) -> list[CataloguePrediction]:
    """Predict N orbits on several sites' grids from ONE propagation (module docstring).

    The estimates are brought to the earliest grid start and propagated together once over
    the union of the grids (the Cowell run with STMs is most of the cost); each grid's
    angles, rates and covariance are then evaluated from that trajectory. A single grid
    gives exactly :func:`predict_catalogue`'s numbers; several give each grid's up to the
    Cowell truncation of a grid shifted by its start offset.

    Parameters
    ----------
    orbits : sequence of N OrbitState
        GCRF states (m, m/s), optional 6x6 covariances, each at its epoch; an orbit's own
        ``cr_area_to_mass`` replaces its SRP product.
    grids : sequence of SiteGrid
        The sites, output grids and angle kinds (>= 1).
    step : float
        s between outputs (> 0), every grid.
    min_elevation : float
        rad, visibility threshold.
    max_sun_elevation : float, optional
        rad: also require the Sun's geometric elevation at the site at or below this.
    config : CatalogueConfig, optional
        Forces, default SRP parameters and the grid step.
    mass, area, cr : array_like (N,) or scalar, optional
        Per-object SRP parameters (default the config's).

    Returns
    -------
    list of CataloguePrediction
        One per grid, in order.

    Raises
    ------
    CataloguePredictionError
        For no orbits or grids, a bad step/count/angle type/frame/elevation;
        ``ReductionError`` for an unknown reduction.

    """
    cfg = config or CatalogueConfig()
    n = len(orbits)
    if n == 0:
        raise CataloguePredictionError("no orbits to predict", n)
    if not grids:
        raise CataloguePredictionError("no site grids to predict", grids)
    if not (math.isfinite(step) and step > 0.0) or any(g.count < 1 for g in grids):
        raise CataloguePredictionError("need step > 0 and count >= 1",
                                       (step, [g.count for g in grids]))  # fmt: skip
    if not (math.isfinite(min_elevation) and abs(min_elevation) <= 0.5 * math.pi):
        raise CataloguePredictionError("min_elevation must be in [-pi/2, pi/2] rad",
                                       min_elevation)  # fmt: skip
    reductions = [_check_grid(g) for g in grids]
    start = min((g.start for g in grids), key=lambda e: e - grids[0].start)
    offsets = [g.start - start for g in grids]  # s, >= 0
    force = ForceModel.from_spec(start, cfg.forces, mass=cfg.mass, area=cfg.area, cr=cfg.cr)
    srp = _srp_product(orbits, force, cfg, mass, area, cr)
    ages = np.array([start - o.epoch for o in orbits])
    x0, phi0 = propagate_to_epoch(force, np.array([o.state for o in orbits]), -ages, 0.0,
                                  cfg.step, method=cfg.method, **srp)  # fmt: skip
    has_cov = np.array([o.covariance is not None for o in orbits])
    p0 = np.zeros((n, 6, 6))
    for i, o in enumerate(orbits):
        if o.covariance is not None:
            p0[i] = phi0[i] @ o.covariance @ phi0[i].T
    last = max(off + (g.count - 1) * float(step) for off, g in zip(offsets, grids, strict=True))
    n_steps = max(1, math.ceil(last / cfg.step - 1e-12))
    trajectory = BatchTrajectory(force, x0, cfg.step, n_steps, stm=True, method=cfg.method, **srp)
    return [_evaluate(trajectory, force, g, chosen, off, float(step), p0, has_cov, ages + off,
                      min_elevation, max_sun_elevation)
            for g, chosen, off in zip(grids, reductions, offsets, strict=True)]  # fmt: skip


def _evaluate(trajectory: BatchTrajectory, force: ForceModel, grid: SiteGrid,
              reduction: Reduction, offset: float, step: float, p0: F64,
              has_cov: NDArray[np.bool_], ages: F64, min_elevation: float,
              max_sun_elevation: float | None) -> CataloguePrediction:  # fmt: skip
    """One grid's angles, rates and covariance from the shared trajectory (module docstring).

    ``offset`` (s) is the grid's start after the trajectory's; ``p0`` (N, 6, 6) the
    covariances at the trajectory's start.
    """
    n, count, site, angle_type = p0.shape[0], grid.count, grid.site, grid.angle_type
    t = np.arange(count) * step
    epochs = [grid.start + x for x in t.tolist()]
    shape = (n, count)
    angles, rates = np.empty((*shape, 2)), np.empty((*shape, 2))
    cov, rng, elev = np.zeros((*shape, 4, 4)), np.empty(shape), np.empty(shape)
    dark = np.ones(count, dtype=bool)
    per_chunk = max(1, CHUNK_POINTS // n)
    for k0 in range(0, count, per_chunk):
        k1 = min(count, k0 + per_chunk)
        kc = k1 - k0
        base = ObservationGeometry(site, epochs[k0:k1])
        if max_sun_elevation is not None:
            dark[k0:k1] = _sun_elevation(force, base, offset + t[k0:k1]) <= max_sun_elevation
        rotation = None
        if angle_type == "AZEL":
            rot = earth_rotation(base.epoch_array)
            axis = np.asarray(rot.omega)[:, None] * rot.c2tirs[:, 2, :]
            rotation = np.repeat(axis, n, axis=0)
        states, phi = trajectory(offset + t[k0:k1])  # (kc, N, 6), (kc, N, 6, 6): time-major
        result = angle_rates(base.repeated(n), _taylor_provider(states.reshape(-1, 6),
                             force.mu), angle_type, reduction, grid.frame,
                             rotation)  # fmt: skip
        angles[:, k0:k1] = np.swapaxes(result.angles.reshape(kc, n, 2), 0, 1)
        rates[:, k0:k1] = np.swapaxes(result.rates.reshape(kc, n, 2), 0, 1)
        rng[:, k0:k1] = result.range.reshape(kc, n).T
        elev[:, k0:k1] = result.elevation.reshape(kc, n).T
        if has_cov.any():
            hphi = (result.jacobian @ phi.reshape(-1, 6, 6)).reshape(kc, n, 4, 6)
            block = hphi @ p0[None] @ np.swapaxes(hphi, 2, 3)
            cov[:, k0:k1] = np.swapaxes(0.5 * (block + np.swapaxes(block, 2, 3)), 0, 1)
    visible = (elev >= min_elevation) & dark[None, :]
    return CataloguePrediction(epochs, angles, rates, cov, rng, elev, visible, has_cov, ages)
