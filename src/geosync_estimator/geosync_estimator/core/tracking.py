"""Per-object, time-ordered store of angles-only observations, split into nights.

The estimator node feeds every incoming observation to :class:`TrackingStore`. The store
validates it (the edge checks of STYLE.md section 2), keeps each object's accepted
observations sorted by epoch (a late arrival is inserted in order and counted), splits them
into nights wherever two consecutive observations are more than ``gap_s`` apart, and hands
out a :class:`Window` (the last ``nights_per_window`` closed nights) each time a night closes.

A night closes when an observation of the same object arrives more than ``gap_s`` after the
night's last one, or on demand (:meth:`TrackingStore.close_nights`, e.g. end of a replay).
Windows slide by one night: with N = 2 the windows are nights (1, 2), (2, 3), ...

Times are core :class:`~geosync_propagator.core.timescales.Epoch` objects; internally the
store keeps SI seconds since the first epoch it accepted (``reference``).
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from dataclasses import dataclass, field

from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi

# Rejection reasons (the keys of ``TrackingStore.rejected``).
REASON_NON_FINITE = "non_finite"
REASON_AZIMUTH_RANGE = "azimuth_out_of_range"
REASON_ELEVATION_RANGE = "elevation_out_of_range"
REASON_SIGMA = "non_positive_sigma"
REASON_EMPTY_ID = "empty_id"
REASON_UNKNOWN_SITE = "unknown_site"
REASON_DUPLICATE = "duplicate"
REASON_FUTURE = "future_stamp"
REASON_STALE = "before_retained_history"
REASON_BAD_STAMP = "bad_stamp"  # counted by the node (a stamp it could not convert)
REASON_EOP = "outside_eop_table"  # counted by the node (no IERS EOP for the stamp)
REASONS = (REASON_NON_FINITE, REASON_AZIMUTH_RANGE, REASON_ELEVATION_RANGE, REASON_SIGMA,
           REASON_EMPTY_ID, REASON_UNKNOWN_SITE, REASON_DUPLICATE, REASON_FUTURE,
           REASON_STALE, REASON_BAD_STAMP, REASON_EOP)  # fmt: skip


class TrackingConfigError(ValueError):
    """An invalid :class:`TrackingConfig` value; ``value`` is the offending value."""

    def __init__(self, message: str, value: object) -> None:
        super().__init__(f"{message}: {value!r}")
        self.value = value


@dataclass(frozen=True)
class TrackingConfig:
    """Options of :class:`TrackingStore`.

    Attributes
    ----------
    gap_s : float
        s, a silence longer than this separates two nights (default 3 h); > 0.
    nights_per_window : int
        Closed nights per fit window (default 2); >= 1.
    max_future_s : float
        s, reject an observation more than this after the newest accepted one of any
        object (default 1 day); > 0.
    duplicate_tol_s : float
        s, two observations of one object and site closer than this are duplicates
        (default 1 microsecond); > 0.

    """

    gap_s: float = 3.0 * 3600.0
    nights_per_window: int = 2
    max_future_s: float = 86_400.0
    duplicate_tol_s: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("gap_s", "max_future_s", "duplicate_tol_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise TrackingConfigError(f"{name} must be a positive number of seconds", value)
        if self.nights_per_window < 1:
            raise TrackingConfigError("nights_per_window must be >= 1", self.nights_per_window)


@dataclass(frozen=True)
class TrackedObservation:
    """One angles-only observation (rad; azimuth from north toward east)."""

    object_id: str
    site_id: str
    epoch: Epoch
    azimuth: float
    elevation: float
    sigma_azimuth: float
    sigma_elevation: float


@dataclass(frozen=True)
class Verdict:
    """Outcome of :meth:`TrackingStore.add`: ``reason`` is empty when accepted."""

    accepted: bool
    reason: str = ""
    out_of_order: bool = False


@dataclass(frozen=True)
class Window:
    """Observations of the last ``len(nights)`` closed nights of one object, time-ordered."""

    object_id: str
    observations: tuple[TrackedObservation, ...]
    night_sizes: tuple[int, ...]
    sequence: int  # 1 for the first window of the object, then 2, 3, ...

    @property
    def start(self) -> Epoch:
        """Epoch of the first observation."""
        return self.observations[0].epoch

    @property
    def end(self) -> Epoch:
        """Epoch of the last observation."""
        return self.observations[-1].epoch


@dataclass
class _Track:
    times: list[float] = field(default_factory=list)  # s since the store's reference
    items: list[TrackedObservation] = field(default_factory=list)
    closed_through: float = -math.inf  # every night ending at or before this is closed
    emitted_nights: int = 0  # closed nights already used as the last night of a window
    windows: int = 0
    horizon: float = -math.inf  # observations before this were pruned

    def nights(self, gap_s: float) -> list[tuple[int, int]]:
        """``[start, stop)`` index ranges of the nights."""
        bounds, start = [], 0
        for k in range(1, len(self.times)):
            if self.times[k] - self.times[k - 1] > gap_s:
                bounds.append((start, k))
                start = k
        if self.times:
            bounds.append((start, len(self.times)))
        return bounds


class TrackingStore:
    """Validate, order and group observations per object (module docstring)."""

    def __init__(self, config: TrackingConfig | None = None) -> None:
        self.config = config or TrackingConfig()
        self.sites: dict[str, Site] = {}
        self.accepted = 0
        self.out_of_order = 0
        self.rejected: Counter[str] = Counter()
        self.reference: Epoch | None = None
        self._newest = -math.inf
        self._tracks: dict[str, _Track] = {}
        self._ready: list[Window] = []

    # --- input ---------------------------------------------------------------------------
    def set_site(self, site_id: str, site: Site) -> None:
        """Register (or replace) the site called ``site_id``."""
        self.sites[site_id] = site

    def count_rejection(self, reason: str) -> Verdict:
        """Count a rejection decided outside the store (e.g. an unconvertible stamp)."""
        self.rejected[reason] += 1
        return Verdict(False, reason)

    def add(self, obs: TrackedObservation) -> Verdict:
        """Validate ``obs`` and insert it in time order; return why it was refused, if so."""
        reason = self._check_values(obs)
        if reason:
            return self.count_rejection(reason)
        if self.reference is None:
            self.reference = obs.epoch
        t = obs.epoch - self.reference
        if self.accepted and t - self._newest > self.config.max_future_s:
            return self.count_rejection(REASON_FUTURE)
        track = self._tracks.setdefault(obs.object_id, _Track())
        if t < track.horizon:
            return self.count_rejection(REASON_STALE)
        k = bisect.bisect_left(track.times, t - self.config.duplicate_tol_s)
        while k < len(track.times) and track.times[k] <= t + self.config.duplicate_tol_s:
            if track.items[k].site_id == obs.site_id:
                return self.count_rejection(REASON_DUPLICATE)
            k += 1
        late = bool(track.times) and t < track.times[-1]
        index = bisect.bisect_right(track.times, t)
        track.times.insert(index, t)
        track.items.insert(index, obs)
        self.accepted += 1
        self.out_of_order += late
        self._newest = max(self._newest, t)
        self._collect(obs.object_id, track)
        return Verdict(True, "", late)

    def _check_values(self, obs: TrackedObservation) -> str:
        values = (obs.azimuth, obs.elevation, obs.sigma_azimuth, obs.sigma_elevation)
        if not all(math.isfinite(v) for v in values):
            return REASON_NON_FINITE
        if not 0.0 <= obs.azimuth < TWO_PI:
            return REASON_AZIMUTH_RANGE
        if not -HALF_PI <= obs.elevation <= HALF_PI:
            return REASON_ELEVATION_RANGE
        if obs.sigma_azimuth <= 0.0 or obs.sigma_elevation <= 0.0:
            return REASON_SIGMA
        if not obs.object_id or not obs.site_id:
            return REASON_EMPTY_ID
        if obs.site_id not in self.sites:
            return REASON_UNKNOWN_SITE
        return ""

    def close_nights(self, object_id: str | None = None) -> None:
        """Close the open night of ``object_id`` (default: of every object) now."""
        ids = list(self._tracks) if object_id is None else [object_id]
        for oid in ids:
            track = self._tracks.get(oid)
            if track is not None and track.times:
                track.closed_through = max(track.closed_through, track.times[-1])
                self._collect(oid, track)

    # --- output --------------------------------------------------------------------------
    def pop_ready(self) -> list[Window]:
        """Return the windows that became ready since the last call (oldest first)."""
        ready, self._ready = self._ready, []
        return ready

    def object_ids(self) -> list[str]:
        """Objects with at least one retained observation."""
        return [oid for oid, track in self._tracks.items() if track.times]

    def nights(self, object_id: str) -> list[tuple[TrackedObservation, ...]]:
        """Retained nights of ``object_id`` (the last one may still be open)."""
        track = self._tracks.get(object_id)
        if track is None:
            return []
        return [tuple(track.items[a:b]) for a, b in track.nights(self.config.gap_s)]

    def _collect(self, object_id: str, track: _Track) -> None:
        """Queue the windows made ready by newly closed nights, then prune old nights."""
        n = self.config.nights_per_window
        bounds = track.nights(self.config.gap_s)
        closed = len(bounds) - 1
        if track.times[-1] <= track.closed_through:
            closed = len(bounds)
        while track.emitted_nights < closed:
            last = track.emitted_nights  # index of the night that just closed
            track.emitted_nights += 1
            if last + 1 < n:
                continue
            a, b = bounds[last + 1 - n][0], bounds[last][1]
            track.windows += 1
            self._ready.append(Window(
                object_id, tuple(track.items[a:b]),
                tuple(stop - start for start, stop in bounds[last + 1 - n:last + 1]),
                track.windows))  # fmt: skip
        # Keep the nights the next window needs (its first is the night after the window
        # just emitted started): drop everything older and refuse later arrivals there.
        drop = track.emitted_nights - n + 1
        if drop > 0:
            cut = bounds[drop][0] if drop < len(bounds) else len(track.times)
            gap = self.config.gap_s
            track.horizon = (track.times[cut] - gap if cut < len(track.times)
                             else track.times[-1] + gap)  # fmt: skip
            del track.times[:cut], track.items[:cut]
            track.emitted_nights -= drop
