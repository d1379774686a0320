"""New catalogue objects from uncorrelated (NEW) tracklets (issue 12, item 3).

A :class:`TrackletPool` keeps the tracklets that matched no catalogued object and, each time
it is asked (:meth:`TrackletPool.initiate`), links them into new objects:

Admissibility
    A tracklet is kept for linking only if some near-geosynchronous orbit explains its
    angles and rates (``angles_only_iod.admissible_hypotheses``: ``|a/A - 1| <=
    max_delta_a``, ``e <= max_eccentricity``). A star (the simulator's clutter, fixed in
    RA/Dec) has none. An inadmissible tracklet waits for the horizon and becomes CLUTTER.
Chains and groups (cheap; ``core.tracklet_chains``)
    Same-site chains of tracklets whose straight-line extrapolations agree, and a pair
    pre-gate on their pseudo sub-satellite points across sites and nights.
    A pair with fewer than ``min_tracklets`` tracklets is completed by a third chain gated
    against both.
Initial orbit and confirmation
    ``iod.circular_geo_iod`` first, ``angles_only_iod.admissible_region_iod`` if that
    fails or its weighted RMS exceeds ``iod_rms_max``; then ``batch.fit_batch`` with the
    full force model and no editing. Promoted only if the fit is OK (converged, positive
    definite covariance), its residual chi-square ``sum (r / sigma)^2`` is within the
    ``gate_probability`` quantile of chi-square with ``2 N - 6`` degrees of freedom (the
    residuals of a correct model with the stated sigmas), the tracklets span
    ``>= 2`` sites or nights (``night_s`` apart), and the largest position sigma is at most
    ``max_position_sigma``. A wrong link (two objects, or clutter) leaves residuals of
    many sigmas on some observations and fails the chi-square gate.
Not a duplicate
    Before a confirmed group is promoted, its fit is tested against the catalogue passed to
    :meth:`TrackletPool.initiate` (``core.initiation_matching.match_catalogue``: 6-D
    Mahalanobis distance at the fit's epoch, widened for an unmodelled C_r A/m up to
    ``match_area_to_mass_max`` and a burn of ``match_sigma_v``). A match is returned with
    ``matched`` True and the catalogued object's id (no new id), counted
    ``matched_catalogue``, not ``initiated``. The objects promoted earlier in the same call
    are tested too: one call may see several nights of one object (a long batch), and the
    first night's fit, with the default SRP, may mispredict a high area-to-mass object's
    next night so much that ``_absorb`` leaves it (GEO-D-0026 of the weeks-long benchmark,
    C_r A/m 3.2 m^2/kg: d^2 27 already 2.5 h later, beyond the pre-gate a day later), while
    the match's C_r A/m profile takes it. A group matching such an object joins it (its
    tracklets are added to that object's ``tracklets``; counted ``merged``). Two fits whose
    covariances understate their errors (the default SRP's bias) can still fail the match.
Clutter and bounds
    A tracklet not linked ``horizon_s`` (data time: the newest observation seen) after its
    mid time is judged CLUTTER. The pool holds at most ``capacity`` tracklets; beyond, the
    oldest are judged CLUTTER early and counted ``dropped``. Every group tried is
    remembered (by its tracklet ids) so that it is never fitted twice.

Object ids: ``NEW-<site>-<tracklet id>`` of the group's first tracklet (deterministic,
unique: tracklet ids are unique per site). Units: SI; epochs UTC; states GCRF.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from geosync_propagator.core.constants import A_GEO, NANOSECONDS_PER_SECOND, TWO_PI
from geosync_propagator.core.forces import (
    DEFAULT_AREA,
    DEFAULT_CR,
    DEFAULT_FORCES,
    DEFAULT_MASS,
    ForceModel,
)
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.records import TrackletRecord

from .angles_only_iod import (
    AdmissibleRegion,
    admissible_hypotheses,
    admissible_region_iod,
    gcrf_attributable,
)
from .association import (
    ASSIGNED,
    AssociationConfig,
    AssociationError,
    associate,
    attributables,
)
from .batch import (
    STATUS_OK,
    BatchSettings,
    EstimationError,
    FitResult,
    fit_batch,
    force_cache_size,
)
from .fit_consistency import residual_chi2
from .initiation_matching import AREA_TO_MASS_MAX, CatalogueMatch, match_catalogue
from .iod import circular_geo_iod
from .measurements import MeasurementModel, Observations
from .reacquisition import DEFAULT_SIGMA_V
from .tracklet_chains import Key, PoolEntry, chains, compatibility

__all__ = ["Initiated", "InitiationConfig", "TrackletPool", "observations_of"]

F64 = NDArray[np.float64]
# m, m/s: the admissibility test's grid. The node nearest a true state is <= 250 km and
# 25 m/s off; the velocity error is <= 250 km x 7.3e-5 rad/s (the line of sight's rate) +
# 25 = 43 m/s, so a changes by <= 2 x 43 / 3075 + 250 / 42164 = 3.4 % and e by about as
# much: every object with |a/A - 1| <= max_delta_a - 0.034 and e <= max_eccentricity -
# 0.034 (with the defaults: drift <= 8.6 deg/day, e <= 0.166) has an admissible node, at
# 1/100 of the IOD grid's cost.
ADMISSIBILITY_STEPS = (500e3, 50.0)
IOD_TRACKLETS = 12  # tracklets besides the first whose end points the IOD uses


@dataclass(frozen=True)
class InitiationConfig:
    """Track-initiation settings (module docstring); SI units.

    Attributes
    ----------
    horizon_s : float
        s of data time after which an unlinked tracklet is CLUTTER (2 days).
    chain_gap_s : float
        s, largest gap between chained tracklets of one site (3600).
    link_probability : float
        Two-sided probability of the chain gate's noise term (0.999).
    max_drift : float
        rad/s, largest longitude drift of a near-GEO object (3 deg/day).
    max_eccentricity, max_inclination : float
        Of the pair pre-gate (0.05, 0.35 rad = 20 deg).
    min_tracklets : int
        Tracklets of a promoted group (3).
    night_s : float
        s, tracklets this far apart count as different nights (12 h: longer than a night).
    gate_probability : float
        Chi-square quantile of the confirming fit (0.999).
    iod_rms_max : float
        Weighted RMS (sigmas) above which the circular IOD is not trusted (5: its two-body
        model is wrong by a few km over two nights, ~ 2 sigmas; 0: always the general IOD).
    max_position_sigma : float
        m, largest position sigma of a promoted fit (10 km).
    capacity : int
        Pool size bound (10000).
    forces : str
        Force model of the confirming fit; ``mass``, ``area``, ``cr`` its SRP data.

    region : AdmissibleRegion
        Of the admissibility test and the general IOD.
    match_area_to_mass_max : float
        m^2/kg, unmodelled C_r A/m bound of the catalogue match (30).
    match_sigma_v : tuple of float
        m/s per RIC axis, burn hypothesis of the catalogue match (``DEFAULT_SIGMA_V``).

    """

    horizon_s: float = 2.0 * 86_400.0
    chain_gap_s: float = 3600.0
    link_probability: float = 0.999
    max_drift: float = math.radians(3.0) / 86_400.0
    max_eccentricity: float = 0.05
    max_inclination: float = math.radians(20.0)
    min_tracklets: int = 3
    night_s: float = 12.0 * 3600.0
    gate_probability: float = 0.999
    iod_rms_max: float = 5.0
    max_position_sigma: float = 10e3
    capacity: int = 10_000
    forces: str = DEFAULT_FORCES
    mass: float = DEFAULT_MASS
    area: float = DEFAULT_AREA
    cr: float = DEFAULT_CR
    region: AdmissibleRegion = field(default_factory=AdmissibleRegion)
    match_area_to_mass_max: float = AREA_TO_MASS_MAX
    match_sigma_v: tuple[float, float, float] = DEFAULT_SIGMA_V

    def __post_init__(self) -> None:
        positive = ("horizon_s", "chain_gap_s", "night_s", "max_position_sigma", "mass", "area")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0: {value!r}")
        for name in ("max_drift", "max_eccentricity", "max_inclination", "iod_rms_max", "cr",
                     "match_area_to_mass_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0: {value!r}")
        for name in ("link_probability", "gate_probability"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ValueError(f"{name} must be in (0, 1): {getattr(self, name)!r}")
        if self.min_tracklets < 3 or self.capacity < 1:
            raise ValueError(f"min_tracklets must be >= 3 and capacity >= 1: "
                             f"{self.min_tracklets!r}, {self.capacity!r}")


@dataclass(frozen=True)
class Initiated:
    """A promoted object: its id, its tracklets (site_id, tracklet_id), the confirming fit.

    ``iod`` names the initial orbit the fit started from: "circular" or
    "admissible_region". ``matched``: the group is the catalogued object ``object_id``
    (``initiation_matching``), not a new one; ``match`` its match test (d^2 and gate).
    """

    object_id: str
    tracklets: list[Key]
    fit: FitResult
    chi2_per_dof: float
    iod: str
    matched: bool = False
    match: CatalogueMatch | None = None


def observations_of(tracklets: Sequence[TrackletRecord],
                    sites: Mapping[str, Site]) -> Observations:  # fmt: skip
    """Return the observations of valid ``tracklets`` as one :class:`Observations`."""
    obs = [o for t in tracklets for o in t.observations]
    angles = np.array([o.angles for o in obs])
    return Observations.build([Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec) for o in obs],
                              angles[:, 0], angles[:, 1], angles[:, 2], angles[:, 3],
                              [sites[o.site_id] for o in obs], [o.angle_type for o in obs],
                              [o.frame for o in obs], [o.effective_reduction for o in obs])


def _orbit(fit: FitResult) -> OrbitState:
    """Return the orbit (GCRF state, covariance at its epoch) of a confirming fit."""
    return OrbitState(fit.epoch, np.asarray(fit.cartesian, float),
                      np.asarray(fit.covariance_cartesian, float))  # fmt: skip


def _iod_sample(records: Sequence[TrackletRecord]) -> list[int]:
    """Return the indices (into ``observations_of(records)``) of the IOD's observations.

    The first tracklet whole (the general IOD's attributable), then the first and last
    observation of at most ``IOD_TRACKLETS`` tracklets spread evenly over the rest, the
    last one included: the IOD needs the arc's geometry, not every point (its numerical
    Jacobian costs one two-body prediction per observation and parameter); the confirming
    fit uses them all.
    """
    starts = np.cumsum([0] + [len(r.observations) for r in records])
    chosen = np.unique(np.linspace(1, len(records) - 1, min(IOD_TRACKLETS, len(records) - 1))
                       .round().astype(int)) if len(records) > 1 else []  # fmt: skip
    index = list(range(starts[1]))
    for k in chosen:
        index += sorted({int(starts[k]), int(starts[k + 1] - 1)})
    return index


class TrackletPool:
    """NEW tracklets waiting to be linked into new objects (module docstring)."""

    def __init__(self, config: InitiationConfig | None = None, mu: float = 3.986004415e14,
                 eop_policy: str = "raise") -> None:  # fmt: skip
        self.config = config or InitiationConfig()
        self.mu = mu
        self.eop_policy = eop_policy
        self._entries: dict[Key, PoolEntry] = {}
        self._tried: set[frozenset[Key]] = set()
        self._newest_ns = -(2**62)
        self.counts = {"linked": 0, "initiated": 0, "clutter": 0, "iod_failures": 0,
                       "fit_rejected": 0, "dropped": 0, "iod_circular": 0,
                       "iod_admissible_region": 0, "matched_catalogue": 0,
                       "merged": 0}  # fmt: skip

    def __len__(self) -> int:
        return len(self._entries)

    def add(self, tracklets: Sequence[TrackletRecord], sites: Mapping[str, Site]
            ) -> list[Key]:  # fmt: skip
        """Add valid NEW tracklets; return the (site, id) judged CLUTTER to keep ``capacity``."""
        if not tracklets:
            return []
        att = attributables(tracklets)
        model = MeasurementModel(observations_of(tracklets, sites),
                                 self.eop_policy)  # type: ignore[arg-type]  # one geometry
        starts = np.cumsum([0] + [len(t.observations) for t in tracklets])
        for k, t in enumerate(tracklets):
            mid_ns = round(float(np.mean([o.stamp_ns for o in t.observations])))
            admissible, lon, lat = self._geometry(model, range(starts[k], starts[k + 1]))
            self._entries[(t.site_id, t.tracklet_id)] = PoolEntry(
                t, mid_ns, att.values[k], att.covariance[k], admissible, lon, lat)
            self._newest_ns = max(self._newest_ns, t.observations[-1].stamp_ns)
        excess = len(self._entries) - self.config.capacity
        if excess <= 0:
            return []
        oldest = sorted(self._entries, key=lambda key: self._entries[key].mid_ns)[:excess]
        for key in oldest:
            del self._entries[key]
        self._prune()
        self.counts["dropped"] += excess
        self.counts["clutter"] += excess
        return oldest

    def _geometry(self, model: MeasurementModel, index: range) -> tuple[bool, float, float]:
        """Return the admissibility and pseudo sub-satellite longitude, latitude (rad).

        Of the tracklet whose observations are ``index`` in ``model`` (module docstring);
        admissibility on the coarse grid ``ADMISSIBILITY_STEPS``.
        """
        att = gcrf_attributable(model, index)
        coarse = replace(self.config.region, range_step=ADMISSIBILITY_STEPS[0],
                         range_rate_step=ADMISSIBILITY_STEPS[1])  # fmt: skip
        admissible = admissible_hypotheses(att, self.mu, coarse).shape[0] > 0
        b = float(att.site @ att.u)
        rho = -b + math.sqrt(max(b * b - float(att.site @ att.site) + A_GEO**2, 0.0))
        r = att.site + rho * att.u
        g = greenwich_sidereal_angle(att.epoch, eop_policy=self.eop_policy)
        longitude = math.remainder(math.atan2(r[1], r[0]) - g, TWO_PI)
        return admissible, longitude, math.asin(r[2] / float(np.linalg.norm(r)))

    def expire(self) -> list[Key]:
        """Remove and return the tracklets older than the horizon (CLUTTER)."""
        limit = self._newest_ns - round(self.config.horizon_s * NANOSECONDS_PER_SECOND)
        old = [key for key, e in self._entries.items() if e.mid_ns < limit]
        for key in old:
            del self._entries[key]
        self.counts["clutter"] += len(old)
        if old:
            self._prune()
        return old

    def remove(self, keys: Sequence[Key]) -> None:
        """Forget tracklets decided elsewhere (e.g. assigned to a promoted object)."""
        for key in keys:
            self._entries.pop(key, None)
        self._prune()

    def _prune(self) -> None:
        """Forget the tried groups that hold a tracklet no longer pooled (bounded memory)."""
        pooled = self._entries.keys()
        self._tried = {group for group in self._tried if group <= pooled}

    def _spread(self, keys: Sequence[Key]) -> bool:
        """At least two sites, or tracklets ``night_s`` apart."""
        mids = [self._entries[key].mid_ns for key in keys]
        return (len({key[0] for key in keys}) >= 2
                or (max(mids) - min(mids)) / NANOSECONDS_PER_SECOND >= self.config.night_s)

    def initiate(self, sites: Mapping[str, Site],
                 association: AssociationConfig | None = None,
                 catalogue: Mapping[str, OrbitState] | None = None
                 ) -> list[Initiated]:  # fmt: skip
        """Link, fit and promote what the pool supports now; promoted tracklets leave it.

        A confirmed group that matches an orbit of ``catalogue`` is returned as that object
        (``matched``; module docstring), propagated with ``association``'s catalogue
        dynamics; one that matches an object promoted earlier in this call joins it. After
        each promotion the pool's other tracklets are associated with the group's orbit
        (``core.association.associate`` with ``association``); those assigned to it join
        its ``tracklets``. So one object is never initiated twice from one pool.
        """
        association = association or AssociationConfig()
        c = self.config
        found = sorted(chains(self._entries, c.chain_gap_s, c.link_probability),
                       key=lambda ch: self._entries[ch[0]].mid_ns)  # fmt: skip
        if not found:
            return []
        compatible = compatibility(found, self._entries, c.max_drift, c.max_eccentricity,
                                   c.max_inclination) <= 1.0  # fmt: skip
        gone: set[Key] = set()
        promoted: list[Initiated] = []
        fresh: dict[str, Initiated] = {}  # the new objects promoted in this call
        known = dict(catalogue or {})  # what a confirmed group may be: catalogue and fresh

        def free(m: int) -> bool:
            return not gone.intersection(found[m])

        for i, a in enumerate(found):
            for j in np.flatnonzero(compatible[i, i + 1:]) + i + 1:
                if not free(i):
                    break
                b = found[j]
                if not free(j) or not self._spread(a + b):
                    continue
                groups = [[j]] if len(a) + len(b) >= c.min_tracklets else [
                    [j, m] for m in np.flatnonzero(compatible[i] & compatible[j])
                    if m not in (i, j) and free(m)]
                for extra in groups:
                    keys = sorted(a + [key for m in extra for key in found[m]],
                                  key=lambda key: self._entries[key].mid_ns)
                    result = self._confirm(keys, sites)
                    if result is None:
                        continue
                    if known:
                        result = self._match(result, known, association)
                    gone.update(result.tracklets)
                    result.tracklets.extend(self._absorb(result, gone, sites, association))
                    gone.update(result.tracklets)
                    if result.object_id in fresh:  # matched an object of this call: joins it
                        fresh[result.object_id].tracklets.extend(result.tracklets)
                        self.counts["merged"] += 1
                    else:
                        promoted.append(result)
                        if not result.matched:
                            fresh[result.object_id] = result
                            known[result.object_id] = _orbit(result.fit)
                    break
        self.remove(sorted(gone))
        self.counts["initiated"] += len(fresh)
        self.counts["matched_catalogue"] += len(promoted) - len(fresh)
        self.counts["linked"] += len(gone)
        return promoted

    def _match(self, result: Initiated, catalogue: Mapping[str, OrbitState],
               association: AssociationConfig) -> Initiated:  # fmt: skip
        """Return ``result`` as the catalogued object its fit matches, if any (module doc)."""
        fit = result.fit
        found = match_catalogue(fit.epoch, fit.cartesian, fit.covariance_cartesian, catalogue,
                                association.catalogue, sigma_v=self.config.match_sigma_v,
                                area_to_mass_max=self.config.match_area_to_mass_max,
                                gate_probability=self.config.gate_probability)  # fmt: skip
        if found is None:
            return result
        return replace(result, object_id=found.object_id, matched=True, match=found)

    def _absorb(self, result: Initiated, gone: set[Key],
                sites: Mapping[str, Site], association: AssociationConfig | None
                ) -> list[Key]:  # fmt: skip
        """Return the other pool tracklets that ``core.association`` assigns to ``result``."""
        rest = [key for key in self._entries if key not in gone]
        if not rest:
            return []
        try:
            decisions = associate([self._entries[key].record for key in rest], sites,
                                  {result.object_id: _orbit(result.fit)},
                                  association)  # fmt: skip
        except (AssociationError, ValueError):
            return []
        return [key for key, d in zip(rest, decisions, strict=True) if d.decision == ASSIGNED]

    def _confirm(self, keys: list[Key], sites: Mapping[str, Site]
                 ) -> Initiated | None:  # fmt: skip
        """IOD and confirming fit of one group (module docstring); None if not confirmed."""
        tried = frozenset(keys)
        if tried in self._tried:
            return None
        self._tried.add(tried)
        c = self.config
        records = [self._entries[key].record for key in keys]
        observations = observations_of(records, sites)
        epoch = observations.epochs[-1]
        sample = observations.subset(_iod_sample(records))
        try:
            iod = circular_geo_iod(sample, epoch, self.mu, self.eop_policy)
            if not iod.weighted_rms <= c.iod_rms_max:
                raise EstimationError("circular IOD residuals too large", iod.weighted_rms)
            method = "circular"
        except EstimationError:
            try:
                first = len(records[0].observations)
                iod = admissible_region_iod(sample, range(first), epoch, self.mu, c.region,
                                            self.eop_policy)  # fmt: skip
                method = "admissible_region"
            except EstimationError:
                self.counts["iod_failures"] += 1
                return None
        span = epoch - observations.epochs[0]
        try:
            force = ForceModel.from_spec(observations.epochs[0], c.forces, mass=c.mass,
                                         area=c.area, cr=c.cr, eop_policy=self.eop_policy,
                                         cache_size=force_cache_size(span))  # fmt: skip
            fit = fit_batch(observations, "hybrid", force, epoch, iod.cartesian,
                            BatchSettings(k_sigma=None))  # fmt: skip
        except (EstimationError, ValueError):
            self.counts["iod_failures"] += 1
            return None
        chi_square, dof = residual_chi2(fit)  # no editing (k_sigma None): all observations
        sigma = math.sqrt(float(np.max(np.linalg.eigvalsh(fit.covariance_cartesian[:3, :3]))))
        if not (fit.status == STATUS_OK and dof > 0
                and chi_square <= chi2.ppf(c.gate_probability, dof)
                and sigma <= c.max_position_sigma):  # fmt: skip
            self.counts["fit_rejected"] += 1
            return None
        self.counts[f"iod_{method}"] += 1
        first = records[0]
        return Initiated(f"NEW-{first.site_id}-{first.tracklet_id}", list(keys), fit,
                         chi_square / dof, method)
