"""Tracklets, unlabelled detections, clutter and the detection truth file.

Tracklets
    A tracklet is a run of consecutive observations (``cadence_s`` apart) of one object from
    one site: a survey track, or a whole night when observing continuously. Ids are
    ``<site>-<n>`` (``n`` from 1 in time order per site), so they name no object.
Unlabelled mode (``detections.labelled: false``)
    Every observation and tracklet is issued with ``object_id`` "" (a survey sensor does
    not know what it sees); the truth file says which object (or ``clutter``) each is.
Clutter (``detections.false_per_hour``)
    A GEO survey telescope tracks at the GEO (Earth-fixed) rate, so a star trails at the
    sidereal rate, 15 arcsec/s, through a fixed point of the sky: its detections form a
    tracklet of fixed topocentric direction in RA/Dec (moving ~15 deg/h in az/el). Random
    noise points (independent directions within a tracklet) would also be plausible, but
    nothing links them into a track, so they test nothing a star does not; we simulate
    stars. Per site, the number of clutter tracklets is Poisson with mean ``false_per_hour``
    times the site's observing hours (candidates that are dark, inside the night and its
    tracks and outside the site's gaps, times ``cadence_s``); each starts at a uniformly
    drawn observing candidate from which ``points`` consecutive candidates are observing
    (so it is a whole track, like the real ones; if no run is that long, at any observing
    candidate, cut where the observing time ends). The star's direction is uniform over
    the sky above the elevation mask at the start (azimuth uniform, sine of elevation
    uniform); az/el follow from the site's GCRF -> ENU rotation at each instant (no
    refraction, no aberration: clutter needs no better). The same noise, bias and sigmas as
    real observations; seeded per site (``[seed, site index, 0, 1]``).
Truth file (``detections_truth.csv``)
    ``tracklet_id, site_id, utc, object_id``: one row per observation, time order, the
    object behind it or ``clutter``.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND, TWO_PI
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.records import ObservationRecord, TrackletRecord
from geosync_sim_sensor.core.scenario import Scenario
from geosync_sim_sensor.core.scenario_sections import DEFAULT_CLUTTER_POINTS, DetectionsSpec

__all__ = ["CLUTTER", "Clutter", "clutter_points", "clutter_tracklets", "issued",
           "number_tracklets", "write_detection_truth"]

CLUTTER = "clutter"  # the truth file's object id of a false detection


@dataclass(frozen=True)
class Clutter:
    """One star tracklet: candidate indices, noise-free az/el (K, 2) and RA/Dec, rad.

    ``radec`` is the star's fixed direction (right ascension in [0, 2 pi), declination) in
    the GCRF (a RADEC site reports it in its own frame: clutter needs no frame bias).
    """

    index: NDArray[np.intp]
    azel: NDArray[np.float64]
    radec: tuple[float, float]


def clutter_points(scenario: Scenario) -> int:
    """Return the observations per clutter tracklet (``detections.clutter_points``)."""
    schedule = scenario.schedule
    if scenario.detections.clutter_points:
        return scenario.detections.clutter_points
    if schedule.track_s > 0.0:
        return max(1, math.ceil(schedule.track_s / schedule.cadence_s - 1e-9))
    return DEFAULT_CLUTTER_POINTS


def clutter_tracklets(rng: np.random.Generator, rate_per_hour: float, points: int,
                      stamps_ns: NDArray[np.int64], observing: NDArray[np.bool_],
                      cadence_s: float, gcrf_to_enu: NDArray[np.float64],
                      elevation_mask_rad: float) -> list[Clutter]:
    """Draw one site's clutter tracklets (module docstring), in start order.

    ``stamps_ns`` are the candidates (POSIX ns), ``observing`` marks the site's observing
    ones, ``gcrf_to_enu`` (N, 3, 3) is its rotation at each, ``cadence_s`` (s) their
    spacing and ``elevation_mask_rad`` the lowest start elevation.
    """
    usable = np.flatnonzero(observing)
    hours = usable.size * cadence_s / 3600.0
    count = int(rng.poisson(rate_per_hour * hours)) if usable.size else 0
    padded = np.concatenate([observing, np.zeros(points, dtype=bool)]).astype(np.int64)
    runs = np.lib.stride_tricks.sliding_window_view(padded, points)[:observing.size]
    whole = np.flatnonzero(runs.sum(axis=1) == points)  # a whole track fits from here
    usable = whole if whole.size else usable
    starts = np.sort(rng.choice(usable, size=count)) if count else np.array([], dtype=int)
    tracklets = []
    for start in starts:
        index = np.arange(start, min(start + points, stamps_ns.size))
        run = index[np.cumprod(observing[index]).astype(bool)]  # stop where observing ends
        az = rng.uniform(0.0, TWO_PI)
        el = math.asin(rng.uniform(math.sin(elevation_mask_rad), 1.0))
        enu = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el),
                        math.sin(el)])
        direction = gcrf_to_enu[start].T @ enu  # fixed GCRF direction (a star)
        seen = np.einsum("nij,j->ni", gcrf_to_enu[run], direction)
        azimuth = np.mod(np.arctan2(seen[:, 0], seen[:, 1]), TWO_PI)
        elevation = np.arcsin(np.clip(seen[:, 2], -1.0, 1.0))
        radec = (float(np.mod(math.atan2(direction[1], direction[0]), TWO_PI)),
                 math.asin(float(np.clip(direction[2], -1.0, 1.0))))
        tracklets.append(Clutter(run, np.column_stack([azimuth, elevation]), radec))
    return tracklets


def number_tracklets(runs: Sequence[tuple[str, str, list[ObservationRecord]]]
                     ) -> list[tuple[TrackletRecord, str]]:
    """Give ``(site, truth, observations)`` runs their ids, in time order per site.

    Returns ``(labelled tracklet, truth)`` pairs: the tracklet names its object (clutter has
    ``object_id`` ""), ``truth`` is the object id or :data:`CLUTTER`.
    """
    ordered = sorted(runs, key=lambda run: (run[2][0].stamp_ns, run[0], run[1]))
    numbers: dict[str, int] = {}
    result = []
    for site_id, truth, observations in ordered:
        numbers[site_id] = numbers.get(site_id, 0) + 1
        object_id = "" if truth == CLUTTER else truth
        result.append((TrackletRecord(f"{site_id}-{numbers[site_id]}", object_id, site_id,
                                      tuple(observations)), truth))
    return result


def issued(tracklet: TrackletRecord, spec: DetectionsSpec) -> TrackletRecord:
    """Return ``tracklet`` as the sensor issues it: without object ids when unlabelled."""
    if spec.labelled:
        return tracklet
    return replace(tracklet, object_id="", observations=tuple(
        replace(o, object_id="") for o in tracklet.observations))


def write_detection_truth(path: str | os.PathLike[str],
                          tracklets: Sequence[tuple[TrackletRecord, str]]) -> Path:
    """Write the truth file (module docstring) of ``(tracklet, truth)`` pairs; return it."""
    rows = sorted(((o.stamp_ns, t.site_id, t.tracklet_id, truth) for t, truth in tracklets
                   for o in t.observations))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["tracklet_id", "site_id", "utc", "object_id"])
        for stamp_ns, site_id, tracklet_id, truth in rows:
            sec, nanosec = divmod(stamp_ns, NANOSECONDS_PER_SECOND)
            writer.writerow([tracklet_id, site_id, Epoch.from_utc_posix(sec, nanosec)
                             .utc_iso(9), truth])
    return path
