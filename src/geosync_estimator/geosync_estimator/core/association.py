"""Correlation of unidentified tracklets with a catalogue of orbit estimates (issue 12).

Every tracklet (one site, >= 2 observations of one angle type, frame and reduction) is
compared with every catalogued object it could be, and a night's tracklets are assigned
together, one object per tracklet at most in each scan.

Attributable
    A tracklet's angles and rates at its mid time with their covariance
    (:mod:`.association_attributables`).
Predicted attributables
    One grid of ``step`` s per (site, angle type, frame, reduction) covering its tracklets,
    all evaluated from ONE catalogue propagation (``predict_catalogue_sites``: the Cowell
    run with STMs is most of the cost), never once per tracklet-object pair. Between nodes
    the angles are the cubic Hermite interpolants of the nodes' angles and rates
    (``scipy.interpolate.CubicHermiteSpline``); the covariance is interpolated linearly.
    Interpolation error bound: ``|y''''| h^4 / 384``. The apparent motion of a GEO-like
    object from a ground site is a sum of harmonics of the sidereal day of total amplitude
    ``APPARENT_AMPLITUDE`` = 2 rad (parallax 0.18, inclination <= 0.26, eccentricity 2e <=
    0.6 rad, azimuth as a coordinate amplified by ``1/cos(el) <= 1.8``), so ``|y''''| <=
    A omega^4 = 5.7e-17 rad/s^4`` and with ``DEFAULT_STEP`` = 600 s the error is ``<= 1.9e-8
    rad`` (0.004 arcsec, 0.2 % of a 2 arcsec sigma); the same amplitude bounds
    ``|y''| <= A omega^2 = ANGULAR_ACCELERATION_MAX``.
Statistic and gate
    ``d^2 = r^T (C_trk + C_pred)^-1 r``, ``r`` the residual attributable (angle_1 wrapped to
    (-pi, pi]); chi-square with ``DOF`` = 4 if the tracklet is that object; gated at the
    ``gate_probability`` quantile (``scipy.stats.chi2``; 99.9 %: 18.47).
Pre-gate
    At the grid node nearest ``t_m`` each tracklet's direction (its attributable extrapolated
    linearly to the node) is compared with every object's predicted direction by a k-d tree
    (``scipy.spatial.cKDTree``), with a radius per object that cannot lose a gated pair: if
    ``d^2 <= g`` then, for ``M = [I, dt I]``, ``|M r|^2 <= g lambda_max(M S M^T)``; the arc
    between two directions is at most ``sqrt(2)`` times the norm of their angle difference,
    the chord at most the arc, and the linear extrapolation misses the curvature by at most
    ``ANGULAR_ACCELERATION_MAX (dt^2 + mean tau^2) / 2``.
Assignment
    Per scan, one object per tracklet, by ``linear_sum_assignment``
    (:mod:`.association_assignment`), with ambiguity flags.
Groups
    AMBIGUOUS tracklets that one object could have made (same rivals, at most one a scan)
    are decided together on the group's likelihood under an independent and a common
    prediction-error model, gated with 4n dof (:mod:`.association_groups`,
    ``AssociationConfig.group_decisions``).

Times: observation stamps are UTC POSIX ns (``ObservationRecord``); each tracklet's first
observation becomes an ``Epoch``, the offsets inside a tracklet are POSIX differences (a
tracklet across a leap second, 23:59:60, would be 1 s off). Angles in rad, rates in rad/s,
as ``AngularObservation`` (azimuth from north toward east).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicHermiteSpline
from scipy.spatial import cKDTree
from scipy.stats import chi2

from geosync_propagator.core.catalogue_prediction import (
    CatalogueConfig,
    CataloguePrediction,
    SiteGrid,
    predict_catalogue_sites,
)
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.records import TrackletRecord, observation_problems

from .association_assignment import assign, scans
from .association_attributables import Attributable, Fitted, fit_tracklets, wrap
from .association_groups import GroupInput, decide_groups

__all__ = [
    "AMBIGUOUS",
    "ANGULAR_ACCELERATION_MAX",
    "CATALOGUE_DYNAMICS",
    "APPARENT_AMPLITUDE",
    "ASSIGNED",
    "DEFAULT_STEP",
    "DOF",
    "NEW",
    "Association",
    "AssociationConfig",
    "AssociationError",
    "Attributable",
    "associate",
    "attributables",
    "tracklet_problems",
]

F64 = NDArray[np.float64]
ASSIGNED, NEW, AMBIGUOUS = "ASSIGNED", "NEW", "AMBIGUOUS"  # Association.msg constants
DOF = 4  # (angle_1, angle_2, rate_1, rate_2)
OMEGA_SIDEREAL = 7.292115e-5  # rad/s, Earth rotation rate (IERS Conventions 2010)
APPARENT_AMPLITUDE = 2.0  # rad, bound on the apparent motion's harmonics (module docstring)
ANGULAR_ACCELERATION_MAX = APPARENT_AMPLITUDE * OMEGA_SIDEREAL**2  # rad/s^2, 1.1e-8
DEFAULT_STEP = 600.0  # s, prediction grid: Hermite error <= 1.9e-8 rad (module docstring)
# The catalogue propagation (with STMs, most of the association's time): RK8 at 2880 s,
# CatalogueConfig's default: 8.5e-3 m after 2 days, the quintic Hermite between its nodes
# 0.08 m (CatalogueConfig): 2e-9 rad at GEO range, 1e-4 of a 2 arcsec sigma. Not so for an
# object of high area-to-mass ratio crossing the Earth's shadow: any fixed step straddles
# the SRP switch-off (bench_association's 66 objects with C_r A/m > 1 m^2/kg: d^2 differs
# from a 300 s run's by up to 1.04, 0.60 at 1200 s; decisions unchanged).
CATALOGUE_DYNAMICS = CatalogueConfig()


class AssociationError(ValueError):
    """Invalid association input; ``value`` is the offending value."""

    def __init__(self, message: str, value: object) -> None:
        super().__init__(f"{message}: {value!r}")
        self.value = value


@dataclass(frozen=True)
class AssociationConfig:
    """Association settings.

    Attributes
    ----------
    gate_probability : float
        Chi-square gate quantile in (0, 1) (0.999).
    ambiguity_margin : float
        Cost margin (d^2 units) below which an alternative assignment makes a decision
        AMBIGUOUS (``2 ln 100``).
    step : float
        s, catalogue prediction grid step (``DEFAULT_STEP``).
    catalogue : CatalogueConfig
        Dynamics of the predictions; default ``CATALOGUE_DYNAMICS`` (RK8 step 2880 s).
    group_decisions : bool
        Decide linked groups of AMBIGUOUS tracklets together (:mod:`.association_groups`;
        True).

    """

    gate_probability: float = 0.999
    ambiguity_margin: float = 2.0 * math.log(100.0)
    step: float = DEFAULT_STEP
    catalogue: CatalogueConfig = field(default_factory=lambda: CATALOGUE_DYNAMICS)
    group_decisions: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.gate_probability < 1.0:
            raise AssociationError("gate_probability must be in (0, 1)", self.gate_probability)
        if not (math.isfinite(self.ambiguity_margin) and self.ambiguity_margin >= 0.0):
            raise AssociationError("ambiguity_margin must be finite and >= 0",
                                   self.ambiguity_margin)  # fmt: skip
        if not (math.isfinite(self.step) and self.step > 0.0):
            raise AssociationError("step must be > 0 s", self.step)

    @property
    def gate(self) -> float:
        """The gate on d^2: the chi-square quantile with ``DOF`` degrees of freedom."""
        return float(chi2.ppf(self.gate_probability, DOF))


@dataclass(frozen=True)
class Association:
    """The decision on one tracklet (``geosync_msgs/Association``).

    ``statistic`` is d^2 of ``object_id`` (NEW: the smallest d^2 found, NaN if no candidate
    passed the pre-gate); ``runner_up_*`` the best other candidate ("" / NaN if none);
    ``candidates`` the objects whose d^2 was evaluated.
    """

    tracklet_id: str
    site_id: str
    epoch: Epoch
    decision: str
    object_id: str
    statistic: float
    runner_up_id: str
    runner_up_statistic: float
    candidates: int


def tracklet_problems(tracklet: TrackletRecord, sites: Mapping[str, Site]) -> list[str]:
    """Return why ``tracklet`` cannot be associated (empty if it can), short reasons first.

    Reasons: ``empty_id``, ``unknown_site``, ``too_few_observations`` (< 2),
    ``invalid_observation`` (``observation_problems``: NaN, range, ...),
    ``mixed_observations`` (another site, angle type, frame or reduction),
    ``unordered_times`` (not strictly increasing).
    """
    obs = tracklet.observations
    if not tracklet.tracklet_id:
        return ["empty_id"]
    if tracklet.site_id not in sites:
        return [f"unknown_site: {tracklet.site_id!r}"]
    if len(obs) < 2:
        return [f"too_few_observations: {len(obs)}"]
    bad = [p for o in obs for p in observation_problems(o)]
    if bad:
        return [f"invalid_observation: {bad[0]}"]
    kinds = {(o.site_id, o.angle_type, o.frame, o.effective_reduction) for o in obs}
    if len(kinds) > 1 or obs[0].site_id != tracklet.site_id:
        return [f"mixed_observations: {sorted(kinds)}"]
    stamps = [o.stamp_ns for o in obs]
    if any(later <= earlier for earlier, later in itertools.pairwise(stamps)):
        return ["unordered_times: observation stamps not strictly increasing"]
    return []


def attributables(tracklets: Sequence[TrackletRecord]) -> Attributable:
    """Return the attributables of valid tracklets (``tracklet_problems`` empty).

    Raises
    ------
    AssociationError
        If ``tracklets`` is empty.

    """
    if not tracklets:
        raise AssociationError("no tracklets", tracklets)
    return fit_tracklets(tracklets).attributable


def _unit(angles: F64, angle_type: str) -> F64:
    """Return unit vectors (..., 3) of (angle_1, angle_2): az/el (ENU) or RA/Dec."""
    a1, a2 = angles[..., 0], angles[..., 1]
    c2 = np.cos(a2)
    if angle_type == "AZEL":
        return np.stack([np.sin(a1) * c2, np.cos(a1) * c2, np.sin(a2)], axis=-1)
    return np.stack([np.cos(a1) * c2, np.sin(a1) * c2, np.sin(a2)], axis=-1)


@dataclass
class _Pairs:
    """Candidate pairs: tracklet index, object index, d^2."""

    tracklet: list[NDArray[np.intp]] = field(default_factory=list)
    obj: list[NDArray[np.intp]] = field(default_factory=list)
    d2: list[F64] = field(default_factory=list)
    residual: list[F64] = field(default_factory=list)  # (P, 4) residual attributables
    prediction_covariance: list[F64] = field(default_factory=list)  # (P, 4, 4)


def _group_grid(fit: Fitted, rows: NDArray[np.intp], site: Site, angle_type: str, frame: str,
                reduction: str, h: float) -> tuple[SiteGrid, F64]:  # fmt: skip
    """Return the prediction grid of the tracklets ``rows`` of one site and angle kind.

    From their first observation, step ``h`` (s), past their last; with each one's first
    observation (s after the grid's start).
    """
    start = min((fit.first[j] for j in rows), key=lambda e: e - fit.first[rows[0]])
    base = np.array([fit.first[j] - start for j in rows])  # s, first obs after start
    last = float(np.max(base + fit.mid[rows] + fit.tau[rows].max(axis=1)))
    count = max(2, math.floor(last / h) + 2)
    return SiteGrid(site, start, count, angle_type, frame, reduction), base


def _group_pairs(
    fit: Fitted,
    rows: NDArray[np.intp],
    grid: SiteGrid,
    base: F64,
    pred: CataloguePrediction,
    config: AssociationConfig,
    pairs: _Pairs,
) -> None:
    """Candidates and d^2 of the tracklets ``rows`` of one site and angle kind.

    ``grid`` and ``base`` (s, each one's first observation after the grid's start) are
    :func:`_group_grid`'s, ``pred`` the catalogue prediction on that grid.
    """
    h, count, angle_type = config.step, grid.count, grid.angle_type
    nodes = np.arange(count) * h
    unwrapped = pred.angles.copy()
    unwrapped[..., 0] = np.unwrap(unwrapped[..., 0], axis=1)
    spline = CubicHermiteSpline(
        nodes, np.moveaxis(unwrapped, 1, 0), np.moveaxis(pred.rates, 1, 0), axis=0
    )
    gate = config.gate
    t_mid = base + fit.mid[rows]  # s after start
    node = np.clip(np.rint(t_mid / h).astype(np.intp), 0, count - 1)
    dt = nodes[node] - t_mid
    att = fit.attributable
    extrapolated = att.values[rows, :2] + att.values[rows, 2:] * dt[:, None]
    # lambda_max of M C M^T, M = [I, dt I], bounded by its trace (2x2: <= trace).
    c = att.covariance[rows]
    trk = (c[:, 0, 0] + c[:, 1, 1] + 2 * dt * (c[:, 0, 2] + c[:, 1, 3])
           + dt * dt * (c[:, 2, 2] + c[:, 3, 3]))  # fmt: skip
    curvature = (
        0.5
        * ANGULAR_ACCELERATION_MAX
        * (dt * dt + (fit.tau[rows] ** 2).sum(axis=1) / fit.valid[rows].sum(axis=1))
    )
    dirs = _unit(extrapolated, angle_type)
    found_t, found_o = [], []
    for k in np.unique(node):
        here = np.flatnonzero(node == k)
        cp = pred.covariance[:, max(k - 1, 0) : k + 2].max(axis=1)  # t_m within a step of k
        spread = np.abs(dt[here]).max()
        pred_trace = (cp[:, 0, 0] + cp[:, 1, 1] + 2 * spread * np.abs(cp[:, 0, 2] + cp[:, 1, 3])
                      + spread * spread * (cp[:, 2, 2] + cp[:, 3, 3]))  # fmt: skip
        radius = (np.sqrt(2.0 * gate * (pred_trace + trk[here].max()))
                  + curvature[here].max())  # fmt: skip
        tree = cKDTree(dirs[here])
        hits = tree.query_ball_point(_unit(pred.angles[:, k], angle_type), radius)
        for i, found in enumerate(hits):
            if found:
                found_t.append(here[found])
                found_o.append(np.full(len(found), i))
    if not found_t:
        return
    local, obj = np.concatenate(found_t), np.concatenate(found_o)
    j = rows[local]
    t_obs = (base[local] + fit.mid[j])[:, None] + fit.tau[j]  # (P, K) s after start
    interval = np.clip(np.searchsorted(nodes, t_obs, side="right") - 1, 0, count - 2)
    x = t_obs - nodes[interval]
    coef = spline.c[:, interval, obj[:, None], :]  # (4, P, K, 2)
    predicted = ((coef[0] * x[..., None] + coef[1]) * x[..., None] + coef[2]) * x[..., None] \
        + coef[3]  # fmt: skip
    diff = fit.angles[j] - predicted
    diff[..., 0] = wrap(diff[..., 0])
    diff = np.where(fit.valid[j][..., None], diff, 0.0)
    r = np.hstack([(fit.wa[j] * diff).sum(axis=1), (fit.wb[j] * diff).sum(axis=1)])
    k0 = np.clip(np.floor(t_mid[local] / h).astype(np.intp), 0, count - 2)
    u = (t_mid[local] / h - k0)[:, None, None]
    cov_pred = (1.0 - u) * pred.covariance[obj, k0] + u * pred.covariance[obj, k0 + 1]
    s = att.covariance[j] + cov_pred
    d2 = np.einsum("pi,pi->p", r, np.linalg.solve(s, r[..., None])[..., 0])
    pairs.tracklet.append(j)
    pairs.obj.append(obj)
    pairs.d2.append(d2)
    pairs.residual.append(r)
    pairs.prediction_covariance.append(cov_pred)


def _decide_groups(fit: Fitted, tracklets: Sequence[TrackletRecord], scan: NDArray[np.intp],
                   pairs: _Pairs, j: NDArray[np.intp], obj: NDArray[np.intp], d2: F64,
                   owner: NDArray[np.intp], ambiguous: NDArray[np.bool_],
                   config: AssociationConfig) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """Return owner and AMBIGUOUS flags after the group decision (:mod:`.association_groups`)."""
    att = fit.attributable
    mid = np.array([e - att.epochs[0] for e in att.epochs])  # s after the first mid time
    _, site = np.unique([t.site_id for t in tracklets], return_inverse=True)
    data = GroupInput(scan, site.ravel(), mid, att.covariance, j, obj, d2,
                      np.concatenate(pairs.residual), np.concatenate(pairs.prediction_covariance))
    return decide_groups(data, owner, ambiguous, config.gate_probability,
                         config.ambiguity_margin)  # fmt: skip


def associate(
    tracklets: Sequence[TrackletRecord],
    sites: Mapping[str, Site],
    catalogue: Mapping[str, OrbitState],
    config: AssociationConfig | None = None,
    srp: Mapping[str, tuple[float, float, float]] | None = None,
) -> list[Association]:
    """Associate a night's tracklets with the catalogue (module docstring).

    Parameters
    ----------
    tracklets : sequence of TrackletRecord
        Valid tracklets (``tracklet_problems`` empty); their ``object_id`` is ignored.
    sites : mapping site_id -> Site
        The observing sites.
    catalogue : mapping object_id -> OrbitState
        GCRF states (m, m/s) with 6x6 covariances at their epochs; an orbit's own
        ``cr_area_to_mass`` (m^2/kg, e.g. the estimate's fitted C_r A/m) is its SRP product.
    config : AssociationConfig, optional
        Gate, ambiguity margin, prediction grid and dynamics (default ``AssociationConfig()``).
    srp : mapping object_id -> (mass kg, area m^2, C_r), optional
        Per-object SRP parameters for the orbits without their own ``cr_area_to_mass``
        (default the catalogue config's for every object).

    Returns
    -------
    list of Association
        One per tracklet, in the input order.

    Raises
    ------
    AssociationError
        For an empty catalogue or an invalid tracklet (naming it and why).

    """
    config = config or AssociationConfig()
    if not catalogue:
        raise AssociationError("empty catalogue", catalogue)
    for t in tracklets:
        problems = tracklet_problems(t, sites)
        if problems:
            raise AssociationError(f"tracklet {t.tracklet_id!r}: {problems[0]}", t)
    if not tracklets:
        return []
    ids = list(catalogue)
    orbits = [catalogue[i] for i in ids]
    default = (config.catalogue.mass, config.catalogue.area, config.catalogue.cr)
    spacecraft = np.array([(srp or {}).get(i, default) for i in ids], dtype=np.float64)
    fit = fit_tracklets(tracklets)
    kinds: dict[tuple[str, str, str, str], list[int]] = {}
    for j, t in enumerate(tracklets):
        o = t.observations[0]
        kinds.setdefault((t.site_id, o.angle_type, o.frame, o.effective_reduction), []).append(j)
    groups = [(np.array(rows), *_group_grid(fit, np.array(rows), sites[site_id], angle_type,
                                            frame, reduction, config.step))
              for (site_id, angle_type, frame, reduction), rows in kinds.items()]  # fmt: skip
    predictions = predict_catalogue_sites(orbits, [g[1] for g in groups], config.step,
                                          min_elevation=-0.5 * math.pi,
                                          config=config.catalogue, mass=spacecraft[:, 0],
                                          area=spacecraft[:, 1], cr=spacecraft[:, 2])  # fmt: skip
    pairs = _Pairs()
    for (rows, grid, base), pred in zip(groups, predictions, strict=True):
        _group_pairs(fit, rows, grid, base, pred, config, pairs)
    n = len(tracklets)
    j, obj, d2 = (
        np.concatenate(p) if p else np.array([], dtype=kind)
        for p, kind in ((pairs.tracklet, np.intp), (pairs.obj, np.intp), (pairs.d2, np.float64))
    )
    scan = scans(tracklets)
    owner, ambiguous = assign(scan, j, obj, d2, config.gate, config.ambiguity_margin)
    if config.group_decisions and ambiguous.any():
        owner, ambiguous = _decide_groups(fit, tracklets, scan, pairs, j, obj, d2, owner,
                                          ambiguous, config)  # fmt: skip
    order = np.lexsort((d2, j))
    j, obj, d2 = j[order], obj[order], d2[order]
    starts = np.searchsorted(j, np.arange(n + 1))
    result = []
    for k, t in enumerate(tracklets):
        cand_o, cand_d = obj[starts[k] : starts[k + 1]], d2[starts[k] : starts[k + 1]]
        chosen = owner[k]
        if chosen >= 0:
            statistic = float(cand_d[cand_o == chosen][0])
            others = np.flatnonzero(cand_o != chosen)
        else:
            statistic = float(cand_d[0]) if cand_d.size else math.nan
            others = np.arange(1, cand_d.size)
        runner = (ids[cand_o[others[0]]], float(cand_d[others[0]])) if others.size \
            else ("", math.nan)  # fmt: skip
        decision = NEW if chosen < 0 else AMBIGUOUS if ambiguous[k] else ASSIGNED
        result.append(Association(t.tracklet_id, t.site_id, fit.attributable.epochs[k],
                                  decision, ids[chosen] if chosen >= 0 else "", statistic,
                                  *runner, int(cand_d.size)))  # fmt: skip
    return result
