"""Per-object, time-ordered store of angles-only observations, split into fit windows.

The estimator node feeds every incoming observation to :class:`TrackingStore`. The store
validates it (the edge checks of STYLE.md section 2), keeps each object's accepted
observations sorted by epoch (a late arrival is inserted in order and counted), groups them
into nights (``window_mode``, below) and hands out a :class:`Window` (the last
``nights_per_window`` closed nights) each time a night closes.

``window_mode = "silence"`` (the default: one site, or sites that share the night). A night
of an object ends wherever two consecutive observations of it are more than ``gap_s``
apart: it closes when an observation of the same object arrives more than ``gap_s`` after
the night's last one, or on demand (:meth:`TrackingStore.close_nights`, e.g. end of a
replay). Windows slide by one night: with N = 2 the windows are nights (1, 2), (2, 3), ...
Any silence between nights (a cloudy night, a week of maintenance) only delays the next
window. The estimate's epoch is the window's last observation.

``window_mode = "fixed"`` (a network). Sites on several continents watch an object around
the clock, so no silence ever separates two of its nights and the silence mode never closes
one. Per-site nights would close, but a window per site night is an orbit from one site
(the weak geometry the network exists to avoid) and one object's site nights overlap, so
windows would not slide cleanly. Fixed windows instead: the time axis is cut into periods
of ``window_period`` seconds (SI) at the boundaries ``ORIGIN + window_alignment + k
window_period`` (``ORIGIN`` = 2000-01-01T00:00:00 UTC; boundaries are SI seconds apart, so
they drift from UTC midnight by the leap seconds since 2000, 5 s in 2017-2026), the same
for every object and site. A window is the last ``nights_per_window`` periods. Period k
(ending at boundary k) closes when

- the caller's clock (:meth:`TrackingStore.advance_clock`, the node's ROS time) passes the
  boundary + ``close_latency``, while that clock is live: no more than
  ``nights_per_window`` periods + ``close_latency`` after the latest observation (enough
  for the clock to close the last window holding data when every site goes silent; a
  replay of old data, whose clock is years ahead, is closed by its stamps instead),
- an observation of ANY object stamped later than the boundary + ``close_latency`` arrives
  (a replay at rate 0 has no useful clock: its stamps are its only clock), or
- on demand (:meth:`TrackingStore.close_nights`: every period up to the one holding the
  latest observation).

When a boundary closes, every object with observations in the window ending there gets its
window, and the estimate's epoch is the boundary itself (:attr:`Window.epoch`): every
window closed at one boundary shares one epoch and one propagation grid, which is what lets
the estimator fit them as one batch. ``close_latency`` is how late an observation may still
come in (sensor reduction and network delays; 30 min by default). A gap of days only
closes the empty periods in one step: no window is made for an object with no observation
in it. A bogus far-future stamp would close every period up to it; with the node's clock,
``max_future_s`` refuses it first, but a replay at rate 0 (no clock) trusts its stamps.

Late observations (stamped in a closed period, ``late_into_closed``) are never dropped
silently: one stamped in a period that a window still to close covers (with N = 2 the
period that just closed) is accepted, counted, and fitted in that next window (the window
already fitted lacked it); an older one is refused as ``before_retained_history``
(counted). The closed boundary is part of the durable state (:class:`Changes`).

"Too far in the future" is judged against the caller's clock (``now``, the node's ROS time),
never against other observations, so one bogus early stamp cannot poison later ones.

Insertion costs O(log n) comparisons (``bisect``; the list insertion itself is one memmove):
each object keeps its night boundaries incrementally (``_Track.breaks``) instead of
rescanning its observations. Retained observations are capped per object and in total.

Observations carry their angle type (``observation.ANGLE_TYPES``: "AZEL" or "RADEC"), the
frame of RA/Dec (``observation.FRAMES``) and the reduction (``reductions.REDUCTIONS``; "" is
resolved to the type's default, ``DEFAULT_REDUCTIONS``, defined with ``RADEC_FRAME_IDS`` in
``geosync_propagator.core.prediction`` and importable from here); only the angles of the
observation's type are validated (RA in [0, 2 pi), Dec in [-pi/2, pi/2], like az/el).

Times are core :class:`~geosync_propagator.core.timescales.Epoch` objects; internally the
store keeps SI seconds since a reference epoch (``reference``: the first epoch it accepted,
or the one restored with :meth:`TrackingStore.restore`).
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

from geosync_propagator.core.constants import HALF_PI, TWO_PI
from geosync_propagator.core.observation import ANGLE_TYPES, FRAMES, Site
from geosync_propagator.core.prediction import DEFAULT_REDUCTIONS as DEFAULT_REDUCTIONS
from geosync_propagator.core.prediction import RADEC_FRAME_IDS as RADEC_FRAME_IDS
from geosync_propagator.core.reductions import REDUCTIONS
from geosync_propagator.core.timescales import Epoch

from .tracking_records import Changes, TrackedObservation, TrackMarks, Verdict, Window

# Rejection reasons (the keys of ``TrackingStore.rejected``).
REASON_NON_FINITE = "non_finite"
REASON_AZIMUTH_RANGE = "azimuth_out_of_range"
REASON_ELEVATION_RANGE = "elevation_out_of_range"
REASON_RA_RANGE = "right_ascension_out_of_range"
REASON_DEC_RANGE = "declination_out_of_range"
REASON_SIGMA = "non_positive_sigma"
REASON_ANGLE_TYPE = "unknown_angle_type"
REASON_FRAME = "unknown_frame"
REASON_REDUCTION = "unknown_reduction"
REASON_EMPTY_ID = "empty_id"
REASON_UNKNOWN_SITE = "unknown_site"
REASON_DUPLICATE = "duplicate"
REASON_FUTURE = "future_stamp"
REASON_STALE = "before_retained_history"
REASON_OBJECT_FULL = "object_full"
REASON_STORE_FULL = "store_full"
REASON_BAD_STAMP = "bad_stamp"  # counted by the node (a stamp it could not convert)
REASON_EOP = "outside_eop_table"  # counted by the node (no IERS EOP for the stamp)
#: ``TrackingConfig.window_mode`` values (module docstring).
WINDOW_MODES = ("silence", "fixed")
#: Origin of the fixed periods' boundaries (plus ``window_alignment``): 2000-01-01T00:00 UTC.
PERIOD_ORIGIN = Epoch.from_utc_iso("2000-01-01T00:00:00Z")
REASONS = (REASON_NON_FINITE, REASON_AZIMUTH_RANGE, REASON_ELEVATION_RANGE, REASON_RA_RANGE,
           REASON_DEC_RANGE, REASON_SIGMA, REASON_ANGLE_TYPE, REASON_FRAME, REASON_REDUCTION,
           REASON_EMPTY_ID, REASON_UNKNOWN_SITE, REASON_DUPLICATE, REASON_FUTURE,
           REASON_STALE, REASON_OBJECT_FULL, REASON_STORE_FULL, REASON_BAD_STAMP,
           REASON_EOP)  # fmt: skip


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
        ``window_mode`` "silence" only.
    nights_per_window : int
        Closed nights (fixed mode: periods) per fit window (default 2); >= 1.
    window_mode : str
        "silence" (default) or "fixed" (``WINDOW_MODES``, module docstring).
    window_period : float
        s, length of a fixed period (default 1 day); > 0. Fixed mode only.
    window_alignment : float
        s, boundaries are at ``PERIOD_ORIGIN + window_alignment + k window_period``
        (default 0: UTC midnights); finite. Fixed mode only.
    close_latency : float
        s, a period closes once the clock or a stamp passes its end by this (default
        1800); >= 0. Fixed mode only.
    max_future_s : float
        s, reject an observation stamped more than this after the caller's clock ``now``
        (default 1 day); > 0.
    duplicate_tol_s : float
        s, two observations of one object and site closer than this are duplicates
        (default 1 microsecond); > 0.
    max_per_object : int
        Most retained observations of one object (default 50,000: two nights of one
        observation per 10 s from 4 sites is 23,040); beyond it ``object_full``; >= 1.
    max_total : int
        Most retained observations of all objects (default 1,000,000);
        beyond it ``store_full``; >= 1. (312 bytes per retained observation measured, so
        about 0.3 GB at the cap.)

    """

    gap_s: float = 3.0 * 3600.0
    nights_per_window: int = 2
    max_future_s: float = 86_400.0
    duplicate_tol_s: float = 1e-6
    max_per_object: int = 50_000
    max_total: int = 1_000_000
    window_mode: str = "silence"
    window_period: float = 86_400.0
    window_alignment: float = 0.0
    close_latency: float = 1800.0

    def __post_init__(self) -> None:
        if self.window_mode not in WINDOW_MODES:
            raise TrackingConfigError(f"window_mode must be one of {WINDOW_MODES}",
                                      self.window_mode)  # fmt: skip
        if not math.isfinite(self.window_alignment):
            raise TrackingConfigError("window_alignment must be finite seconds",
                                      self.window_alignment)  # fmt: skip
        if not (math.isfinite(self.close_latency) and self.close_latency >= 0.0):
            raise TrackingConfigError("close_latency must be >= 0 s", self.close_latency)
        for name in ("gap_s", "max_future_s", "duplicate_tol_s", "window_period"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise TrackingConfigError(f"{name} must be a positive number of seconds", value)
        for name in ("nights_per_window", "max_per_object", "max_total"):
            if getattr(self, name) < 1:
                raise TrackingConfigError(f"{name} must be >= 1", getattr(self, name))

    def window_settings(self) -> dict[str, float]:
        """Return the values saved nights and windows depend on (``state_store``).

        Silence mode: ``night_gap`` and ``nights_per_window`` (what files written before
        fixed windows hold). Fixed mode: ``night_gap`` 0 (no silence splits: a file of
        either mode refuses the other) and the periods' ``window_period`` and
        ``window_alignment``.
        """
        settings = {"night_gap": self.gap_s, "nights_per_window": self.nights_per_window}
        if self.window_mode == "fixed":
            settings.update(night_gap=0.0, window_period=self.window_period,
                            window_alignment=self.window_alignment)
        return settings


@dataclass
class _Track:
    times: list[float] = field(default_factory=list)  # s since the store's reference
    items: list[TrackedObservation] = field(default_factory=list)
    breaks: list[float] = field(default_factory=list)  # first time of every night but one
    marks: TrackMarks = TrackMarks()

    def insert(self, t: float, obs: TrackedObservation, gap_s: float) -> int:
        """Insert ``obs`` at time ``t`` in order, keeping ``breaks``; return its index."""
        index = bisect.bisect_right(self.times, t)
        before = self.times[index - 1] if index else None
        after = self.times[index] if index < len(self.times) else None
        if before is not None and after is not None and after - before > gap_s:
            del self.breaks[bisect.bisect_left(self.breaks, after)]  # t may bridge the gap
        if before is not None and t - before > gap_s:
            bisect.insort(self.breaks, t)
        if after is not None and after - t > gap_s:
            bisect.insort(self.breaks, after)
        self.times.insert(index, t)
        self.items.insert(index, obs)
        return index

    def night_bounds(self, night: int) -> tuple[int, int]:
        """``[start, stop)`` index range of night ``night`` (0 = the first retained)."""
        start = 0 if night == 0 else bisect.bisect_left(self.times, self.breaks[night - 1])
        stop = (bisect.bisect_left(self.times, self.breaks[night]) if night < len(self.breaks)
                else len(self.times))  # fmt: skip
        return start, stop

    def night_count(self) -> int:
        """Retained nights (the last one may still be open)."""
        return len(self.breaks) + 1 if self.times else 0

    def drop_before(self, cut: int) -> None:
        """Forget the observations before index ``cut`` (a night boundary)."""
        if cut < len(self.times):
            del self.breaks[:bisect.bisect_right(self.breaks, self.times[cut])]
        else:
            self.breaks.clear()
        del self.times[:cut], self.items[:cut]


class TrackingStore:
    """Validate, order and group observations per object (module docstring)."""

    def __init__(self, config: TrackingConfig | None = None) -> None:
        self.config = config or TrackingConfig()
        self.sites: dict[str, Site] = {}
        self.accepted = 0
        self.out_of_order = 0
        self.retained = 0
        self.rejected: Counter[str] = Counter()
        self.reference: Epoch | None = None
        #: fixed mode: accepted observations stamped in a closed period (module docstring)
        self.late_into_closed = 0
        #: fixed mode: index k of the latest closed boundary (None before any observation)
        self.closed_boundary: int | None = None
        self._fixed = self.config.window_mode == "fixed"
        # silence mode: the gap that splits nights; fixed mode: none (periods split them)
        self._gap = math.inf if self._fixed else self.config.gap_s
        self._origin_t = 0.0  # fixed mode: s from the reference to boundary 0
        self._latest = -math.inf  # s since the reference of the latest observation
        self._tracks: dict[str, _Track] = {}
        self._ready: list[Window] = []
        self._added: list[tuple[float, TrackedObservation]] = []
        self._touched: set[str] = set()
        self._boundary_changed = False

    # --- input ---------------------------------------------------------------------------
    def set_site(self, site_id: str, site: Site) -> None:
        """Register (or replace) the site called ``site_id``."""
        self.sites[site_id] = site

    def count_rejection(self, reason: str) -> Verdict:
        """Count a rejection decided outside the store (e.g. an unconvertible stamp)."""
        self.rejected[reason] += 1
        return Verdict(False, reason)

    def add(self, obs: TrackedObservation, now: Epoch | None = None) -> Verdict:
        """Validate ``obs`` and insert it in time order; return why it was refused, if so.

        Parameters
        ----------
        obs : TrackedObservation
            The observation.
        now : Epoch | None
            The caller's clock (the node's ROS time); ``obs`` is refused as ``future_stamp``
            when stamped more than ``max_future_s`` after it. None: no such check.

        """
        reason = self._check_values(obs)
        if reason:
            return self.count_rejection(reason)
        if now is not None and obs.epoch - now > self.config.max_future_s:
            return self.count_rejection(REASON_FUTURE)
        reference = obs.epoch if self.reference is None else self.reference
        t = obs.epoch - reference
        track = self._tracks.get(obs.object_id, _Track())
        if t < max(track.marks.horizon, self._fixed_horizon()):
            return self.count_rejection(REASON_STALE)
        k = bisect.bisect_left(track.times, t - self.config.duplicate_tol_s)
        while k < len(track.times) and track.times[k] <= t + self.config.duplicate_tol_s:
            if track.items[k].site_id == obs.site_id:
                return self.count_rejection(REASON_DUPLICATE)
            k += 1
        if len(track.times) >= self.config.max_per_object:
            return self.count_rejection(REASON_OBJECT_FULL)
        if self.retained >= self.config.max_total:
            return self.count_rejection(REASON_STORE_FULL)
        if self.reference is None:
            self._set_reference(reference)
        self._tracks.setdefault(obs.object_id, track)
        late = bool(track.times) and t < track.times[-1]
        track.insert(t, obs, self._gap)
        self.accepted += 1
        self.retained += 1
        self.out_of_order += late
        self._added.append((t, obs))
        self._latest = max(self._latest, t)
        if not self._fixed:
            self._collect(obs.object_id, track)
            return Verdict(True, "", late)
        if self.closed_boundary is not None and t < self._boundary_t(self.closed_boundary):
            self.late_into_closed += 1
        self._advance(t - self.config.close_latency)
        return Verdict(True, "", late)

    def _check_values(self, obs: TrackedObservation) -> str:
        if obs.angle_type not in ANGLE_TYPES:
            return REASON_ANGLE_TYPE
        if obs.frame not in FRAMES:
            return REASON_FRAME
        if obs.reduction not in REDUCTIONS:
            return REASON_REDUCTION
        angle_1, angle_2, sigma_1, sigma_2 = obs.angles
        if not all(math.isfinite(v) for v in obs.angles):
            return REASON_NON_FINITE
        radec = obs.angle_type == "RADEC"
        if not 0.0 <= angle_1 < TWO_PI:
            return REASON_RA_RANGE if radec else REASON_AZIMUTH_RANGE
        if not -HALF_PI <= angle_2 <= HALF_PI:
            return REASON_DEC_RANGE if radec else REASON_ELEVATION_RANGE
        if sigma_1 <= 0.0 or sigma_2 <= 0.0:
            return REASON_SIGMA
        if not obs.object_id or not obs.site_id:
            return REASON_EMPTY_ID
        if obs.site_id not in self.sites:
            return REASON_UNKNOWN_SITE
        return ""

    def advance_clock(self, now: Epoch) -> None:
        """Close the periods whose end + ``close_latency`` is before ``now`` (fixed mode).

        ``now`` is the caller's clock (the node's ROS time); ignored when more than
        ``nights_per_window`` periods + ``close_latency`` after the latest observation (not
        live, module docstring). Silence mode: nothing to do.
        """
        if not self._fixed or self.reference is None:
            return
        t, config = now - self.reference, self.config
        live = config.nights_per_window * config.window_period + config.close_latency
        if t - self._latest <= live:  # module docstring: a replay's clock is not live
            self._advance(t - config.close_latency)

    def close_nights(self, object_id: str | None = None) -> None:
        """Close the open night of ``object_id`` (default: of every object) now.

        Fixed mode: periods are shared, so this closes every period up to the one holding
        the latest observation of any object (``object_id`` must be None).
        """
        if self._fixed:
            if object_id is not None:
                raise ValueError("fixed windows close for every object: object_id must be None")
            latest = [track.times[-1] for track in self._tracks.values() if track.times]
            if latest:
                self._advance(self._boundary_t(self._period_of(max(latest)) + 1))
            return
        ids = list(self._tracks) if object_id is None else [object_id]
        for oid in ids:
            track = self._tracks.get(oid)
            if track is not None and track.times:
                closed = max(track.marks.closed_through, track.times[-1])
                self._mark(oid, track, closed_through=closed)
                self._collect(oid, track)

    def restore(self, reference: Epoch | None, marks: dict[str, TrackMarks],
                observations: Iterable[tuple[float, TrackedObservation]],
                closed_boundary: int | None = None) -> int:
        """Rebuild the state saved from :meth:`pop_changes` (start-up after a restart).

        Restored observations are not validated again and not counted as accepted; their
        sites must be set first. ``closed_boundary``: fixed mode, the last one saved. Call
        on an empty store only. Returns how many were restored.
        """
        if self._tracks or self.reference is not None:
            raise RuntimeError("TrackingStore.restore needs an empty store")
        if reference is not None:
            self._set_reference(reference)
        self.closed_boundary = closed_boundary
        for oid, mark in marks.items():
            self._tracks[oid] = _Track(marks=mark)
        count = 0
        for t, obs in observations:
            track = self._tracks.setdefault(obs.object_id, _Track())
            track.insert(t, obs, self._gap)
            self._latest = max(self._latest, t)
            count += 1
        self.retained += count
        return count

    def cut(self, object_id: str, epoch: Epoch) -> int:
        """Forget the observations of ``object_id`` before ``epoch`` for good (a maneuver).

        The estimator cuts an object's track at the first observation after a detected
        burn, so that no later window mixes pre- and post-burn observations. Later arrivals
        before ``epoch`` are refused as ``before_retained_history``; the nights dropped no
        longer count as emitted. Silence mode: windows after the cut may hold fewer than
        ``nights_per_window`` nights (the post-burn ones, ``TrackMarks.restarted``); fixed
        mode: the next boundaries' windows simply hold no earlier observation. Idempotent
        (a restart applies the saved cut again). Returns the observations dropped.
        """
        track = self._tracks.get(object_id)
        if track is None or self.reference is None:
            return 0
        t = epoch - self.reference
        index = bisect.bisect_left(track.times, t)
        nights = track.night_count()
        track.drop_before(index)
        self.retained -= index
        emitted = max(track.marks.emitted_nights - (nights - track.night_count()), 0)
        if index or track.marks.horizon < t or not track.marks.restarted:
            self._mark(object_id, track, emitted_nights=emitted,
                       horizon=max(track.marks.horizon, t), restarted=True)
        return index

    # --- output --------------------------------------------------------------------------
    def pop_ready(self) -> list[Window]:
        """Return the windows that became ready since the last call (oldest first)."""
        ready, self._ready = self._ready, []
        return ready

    def pop_changes(self) -> Changes:
        """Return what changed since the last call (what a durable copy must write)."""
        changes = Changes(self._added, {oid: self._tracks[oid].marks for oid in self._touched},
                          self.closed_boundary if self._boundary_changed else None)
        self._added, self._touched, self._boundary_changed = [], set(), False
        return changes

    def object_ids(self) -> list[str]:
        """Objects with at least one retained observation."""
        return [oid for oid, track in self._tracks.items() if track.times]

    def nights(self, object_id: str) -> list[tuple[TrackedObservation, ...]]:
        """Retained nights of ``object_id`` (the last one may still be open).

        Fixed mode: the retained periods holding observations of it.
        """
        track = self._tracks.get(object_id)
        if track is None:
            return []
        if self._fixed:
            periods: dict[int, list[TrackedObservation]] = {}
            for t, obs in zip(track.times, track.items, strict=True):
                periods.setdefault(self._period_of(t), []).append(obs)
            return [tuple(night) for night in periods.values()]
        ranges = (track.night_bounds(k) for k in range(track.night_count()))
        return [tuple(track.items[a:b]) for a, b in ranges]

    def _mark(self, object_id: str, track: _Track, **changes: float) -> None:
        track.marks = replace(track.marks, **changes)
        self._touched.add(object_id)

    def _collect(self, object_id: str, track: _Track) -> None:
        """Queue the windows made ready by newly closed nights, then prune old nights."""
        n = self.config.nights_per_window
        nights = track.night_count()
        closed = nights if track.times[-1] <= track.marks.closed_through else nights - 1
        emitted, windows = track.marks.emitted_nights, track.marks.windows
        if emitted >= closed:
            return
        while emitted < closed:
            last = emitted  # index of the night that just closed
            emitted += 1
            if last + 1 < n and not track.marks.restarted:
                continue
            bounds = [track.night_bounds(k) for k in range(max(last + 1 - n, 0), last + 1)]
            windows += 1
            self._ready.append(Window(
                object_id, tuple(track.items[bounds[0][0]:bounds[-1][1]]),
                tuple(stop - start for start, stop in bounds), windows))  # fmt: skip
        # Keep the nights the next window needs (its first is the night after the window
        # just emitted started): drop everything older and refuse later arrivals there.
        drop = emitted - n + 1
        horizon = track.marks.horizon
        if drop > 0:
            cut = track.night_bounds(drop)[0] if drop < nights else len(track.times)
            gap = self.config.gap_s
            horizon = (track.times[cut] - gap if cut < len(track.times)
                       else track.times[-1] + gap)  # fmt: skip
            track.drop_before(cut)
            self.retained -= cut
            emitted -= drop
        self._mark(object_id, track, emitted_nights=emitted, windows=windows, horizon=horizon)

    # --- fixed windows -------------------------------------------------------------------
    def _set_reference(self, reference: Epoch) -> None:
        self.reference = reference
        self._origin_t = (PERIOD_ORIGIN + self.config.window_alignment) - reference

    def _boundary_t(self, k: int) -> float:
        """Return boundary ``k`` (the end of period ``k - 1``), s since the reference."""
        return self._origin_t + k * self.config.window_period

    def _period_of(self, t: float) -> int:
        """Index of the period holding ``t`` (s since the reference): its start boundary."""
        return math.floor((t - self._origin_t) / self.config.window_period)

    def _fixed_horizon(self) -> float:
        """s; fixed mode: observations before it belong to no window still to close."""
        if self.closed_boundary is None:
            return -math.inf
        return self._boundary_t(self.closed_boundary - self.config.nights_per_window + 1)

    def _advance(self, t: float) -> None:
        """Close every boundary at or before ``t`` (s since the reference), oldest first.

        Boundaries whose windows hold no observation of any object are skipped in one step
        (a gap of days costs one pass over the objects, not one per period).
        """
        target = self._period_of(t)
        if self.closed_boundary is None:  # the first observation: earlier periods are empty
            self.closed_boundary, self._boundary_changed = target, True
            return
        while self.closed_boundary < target:
            firsts = [track.times[0] for track in self._tracks.values() if track.times]
            boundary = self.closed_boundary + 1
            if firsts:  # the first boundary whose window holds an observation
                boundary = max(boundary, self._period_of(min(firsts)) + 1)
            if not firsts or boundary > target:
                self.closed_boundary, self._boundary_changed = target, True
                return
            self._close_boundary(boundary)
            self.closed_boundary, self._boundary_changed = boundary, True

    def _close_boundary(self, k: int) -> None:
        """Emit the window ending at boundary ``k`` of every object that has one; prune."""
        n = self.config.nights_per_window
        edges = [self._boundary_t(k - n + j) for j in range(n + 1)]
        epoch = self.reference + edges[-1]
        for oid, track in self._tracks.items():
            cuts = [bisect.bisect_left(track.times, edge) for edge in edges]
            windows = track.marks.windows
            if cuts[-1] > cuts[0]:
                windows += 1
                sizes = tuple(b - a for a, b in itertools.pairwise(cuts))
                self._ready.append(Window(oid, tuple(track.items[cuts[0]:cuts[-1]]), sizes,
                                          windows, epoch))  # fmt: skip
            drop = cuts[1]  # the next window starts at edges[1]
            if drop or windows != track.marks.windows:
                track.drop_before(drop)
                self.retained -= drop
                self._mark(oid, track, windows=windows, horizon=edges[1])
