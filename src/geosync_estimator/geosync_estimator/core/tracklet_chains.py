"""Candidate groups of track initiation: same-site chains and their pair pre-gate (issue 12).

The cheap half of ``core.track_initiation``: which pooled NEW tracklets may be one object,
before any orbit is fitted.

Chains (same site)
    Tracklets of one site whose mid times are at most ``chain_gap_s`` apart are chained when
    the later one's angles lie within the earlier one's straight-line extrapolation: per
    angle, ``|y_j - (y_i + b_i dt)| <= k sqrt(var) + ANGULAR_ACCELERATION_MAX dt^2 / 2``
    (``core.association``'s bound on the apparent acceleration of a GEO-like object,
    ``var`` the variance of the difference from both attributables, ``k`` the normal
    quantile of ``link_probability`` two-sided). Each tracklet keeps its best successor
    (smallest normalised miss) and is the successor of at most one.
Groups (across sites and nights)
    Two chains from different sites or nights are tried together only if their pseudo
    sub-satellite points (the line of sight cut at the geosynchronous radius ``A``,
    longitude in the Earth-fixed frame) agree within what a near-GEO orbit can do between
    them: ``|d lambda| <= max_drift |dt| + 4.3 max_e + max_i^2 / 2`` (drift, the 2e sin M
    equation of centre at both ends, the parallax of a range off by ``e A`` (<= 0.15 e),
    the inclination's (i^2/4) sin 2u at both ends) and ``|d phi| <= 2 max_i + 0.15 max_e``.

Units: SI; angles rad, rates rad/s; times UTC POSIX ns (``mid_ns``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.stats import norm

from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND, TWO_PI
from geosync_sim_sensor.core.records import TrackletRecord

from .association import ANGULAR_ACCELERATION_MAX

__all__ = ["Key", "PoolEntry", "chains", "compatibility"]

F64 = NDArray[np.float64]
Key = tuple[str, str]  # (site_id, tracklet_id)


@dataclass
class PoolEntry:
    """A pooled tracklet: its attributable, admissibility and pseudo sub-satellite point.

    ``mid_ns``: UTC POSIX ns of its mean observation time; ``values`` (4,) and
    ``covariance`` (4, 4): its attributable (``core.association.attributables``);
    ``longitude``, ``latitude``: rad, Earth-fixed, of the line of sight at radius ``A``.
    """

    record: TrackletRecord
    mid_ns: int
    values: F64
    covariance: F64
    admissible: bool
    longitude: float
    latitude: float


def chains(entries: Mapping[Key, PoolEntry], chain_gap_s: float,
           link_probability: float) -> list[list[Key]]:  # fmt: skip
    """Same-site chains of the admissible ``entries`` (module docstring), each in time order."""
    k = float(norm.ppf(0.5 + 0.5 * link_probability))
    by_site: dict[str, list[Key]] = {}
    for key, e in sorted(entries.items(), key=lambda item: item[1].mid_ns):
        if e.admissible:
            by_site.setdefault(key[0], []).append(key)
    found = []
    for keys in by_site.values():
        successor: dict[Key, tuple[float, Key]] = {}
        for i, ki in enumerate(keys):
            ei = entries[ki]
            for kj in keys[i + 1:]:
                ej = entries[kj]
                dt = (ej.mid_ns - ei.mid_ns) / NANOSECONDS_PER_SECOND
                if dt > chain_gap_s:
                    break
                miss = _miss(ei, ej, dt, k)
                if miss <= 1.0 and miss < successor.get(ki, (math.inf,))[0]:
                    successor[ki] = (miss, kj)
        taken: set[Key] = set()
        for ki in keys:
            if ki in taken:
                continue
            chain = [ki]
            while chain[-1] in successor and successor[chain[-1]][1] not in taken:
                nxt = successor[chain[-1]][1]
                taken.add(nxt)
                chain.append(nxt)
            taken.add(ki)
            found.append(chain)
    return found


def _miss(ei: PoolEntry, ej: PoolEntry, dt: float, k: float) -> float:
    """Largest per-angle miss of the chain gate, in units of the gate (<= 1 passes)."""
    predicted = ei.values[:2] + ei.values[2:] * dt
    diff = ej.values[:2] - predicted
    diff[0] = math.remainder(diff[0], TWO_PI)
    c = ei.covariance
    var = (np.diag(ej.covariance)[:2] + np.diag(c)[:2] + 2 * dt * np.array([c[0, 2], c[1, 3]])
           + dt * dt * np.diag(c)[2:])  # fmt: skip
    bound = k * np.sqrt(var) + 0.5 * ANGULAR_ACCELERATION_MAX * dt * dt
    return float(np.max(np.abs(diff) / bound))


def compatibility(found: list[list[Key]], entries: Mapping[Key, PoolEntry], max_drift: float,
                  max_eccentricity: float, max_inclination: float) -> F64:  # fmt: skip
    """(C, C) pair pre-gate between the chains ``found`` (module docstring), symmetric.

    ``found`` sorted by start time. Chains ``i`` and ``j`` are compared at their nearest
    ends in time: the end of the earlier-starting one and the start of the other. Returns
    the larger of the two misses (longitude, latitude) in units of their bounds: <= 1
    passes; the diagonal is inf. ``max_drift`` rad/s, the others as in
    ``InitiationConfig``.
    """
    ends = np.array([[entries[ch[k]].mid_ns / NANOSECONDS_PER_SECOND,
                      entries[ch[k]].longitude, entries[ch[k]].latitude]
                     for ch in found for k in (0, -1)]).reshape(len(found), 2, 3)
    last, first = ends[:, None, 1], ends[None, :, 0]  # i's end against j's start
    dt = np.abs(first[..., 0] - last[..., 0])
    lon_bound = max_drift * dt + 4.3 * max_eccentricity + 0.5 * max_inclination**2
    lat_bound = 2.0 * max_inclination + 0.15 * max_eccentricity
    d_lon = np.abs(np.remainder(first[..., 1] - last[..., 1] + math.pi, TWO_PI) - math.pi)
    miss = np.maximum(d_lon / lon_bound, np.abs(first[..., 2] - last[..., 2]) / lat_bound)
    upper = np.triu(miss, 1)  # chains are sorted by start: i < j starts first
    result = upper + upper.T
    np.fill_diagonal(result, np.inf)
    return result
