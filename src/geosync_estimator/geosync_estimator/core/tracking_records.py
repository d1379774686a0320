"""The records of the tracking store: observations, verdicts, windows, bookkeeping.

What :mod:`~.tracking` hands in and out (and :mod:`~.state_store` saves). Angles in rad,
epochs :class:`~geosync_propagator.core.timescales.Epoch`, times within the store SI seconds
since its reference epoch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from geosync_propagator.core.prediction import DEFAULT_REDUCTIONS
from geosync_propagator.core.timescales import Epoch


@dataclass(frozen=True)
class TrackedObservation:
    """One angles-only observation (rad), azimuth/elevation or right ascension/declination.

    Attributes
    ----------
    object_id, site_id : str
        Observed object and observing site.
    epoch : Epoch
        Reception time.
    azimuth, elevation, sigma_azimuth, sigma_elevation : float
        rad; AZEL only (0 for RADEC): azimuth from north toward east, site ENU, and 1-sigma.
    angle_type : str
        "AZEL" or "RADEC" (``observation.ANGLE_TYPES``).
    reduction : str
        ``reductions.REDUCTIONS``; "" becomes the type's default (``DEFAULT_REDUCTIONS``).
    frame : str
        RA/Dec frame, "GCRF" or "EME2000" (``observation.FRAMES``); "GCRF" for AZEL.
    right_ascension, declination, sigma_right_ascension, sigma_declination : float
        rad; RADEC only (0 for AZEL): topocentric RA/Dec in ``frame`` and their 1-sigma (of
        the angle itself, not RA cos(dec)).

    """

    object_id: str
    site_id: str
    epoch: Epoch
    azimuth: float
    elevation: float
    sigma_azimuth: float
    sigma_elevation: float
    angle_type: str = "AZEL"
    reduction: str = ""
    frame: str = "GCRF"
    right_ascension: float = 0.0
    declination: float = 0.0
    sigma_right_ascension: float = 0.0
    sigma_declination: float = 0.0

    def __post_init__(self) -> None:
        if not self.reduction and self.angle_type in DEFAULT_REDUCTIONS:
            object.__setattr__(self, "reduction", DEFAULT_REDUCTIONS[self.angle_type])

    @property
    def angles(self) -> tuple[float, float, float, float]:
        """``(angle_1, angle_2, sigma_1, sigma_2)`` of the type: az, el or RA, Dec, rad."""
        if self.angle_type == "RADEC":
            return (self.right_ascension, self.declination, self.sigma_right_ascension,
                    self.sigma_declination)  # fmt: skip
        return self.azimuth, self.elevation, self.sigma_azimuth, self.sigma_elevation


@dataclass(frozen=True)
class Verdict:
    """Outcome of :meth:`TrackingStore.add`: ``reason`` is empty when accepted."""

    accepted: bool
    reason: str = ""
    out_of_order: bool = False


@dataclass(frozen=True)
class Window:
    """Observations of the last ``len(night_sizes)`` closed nights of one object, in order.

    ``epoch`` is the epoch of its estimate: the closing boundary in fixed mode; None in
    silence mode, where the estimate is at the last observation (:attr:`fit_epoch`).
    """

    object_id: str
    observations: tuple[TrackedObservation, ...]
    night_sizes: tuple[int, ...]
    sequence: int  # 1 for the first window of the object, then 2, 3, ...
    epoch: Epoch | None = None

    @property
    def fit_epoch(self) -> Epoch:
        """Epoch of the window's estimate: ``epoch``, else the last observation's."""
        return self.observations[-1].epoch if self.epoch is None else self.epoch

    @property
    def start(self) -> Epoch:
        """Epoch of the first observation."""
        return self.observations[0].epoch

    @property
    def end(self) -> Epoch:
        """Epoch of the last observation."""
        return self.observations[-1].epoch


@dataclass(frozen=True)
class TrackMarks:
    """The window bookkeeping of one object (what a restart must restore besides data).

    Attributes
    ----------
    closed_through : float
        s since the store's reference; every night ending at or before it is closed
        (-inf: none closed on demand).
    emitted_nights : int
        Retained closed nights already used as the last night of a window.
    windows : int
        Windows emitted so far (the last window's ``sequence``).
    horizon : float
        s since the reference; observations before it were pruned and later arrivals
        there are refused as ``before_retained_history`` (-inf: nothing pruned).
    restarted : bool
        The track was cut at a detected maneuver (``TrackingStore.cut``): silence mode, a
        window may then hold fewer than ``nights_per_window`` nights (the post-burn ones).

    """

    closed_through: float = -math.inf
    emitted_nights: int = 0
    windows: int = 0
    horizon: float = -math.inf
    restarted: bool = False


@dataclass(frozen=True)
class Changes:
    """What changed in a :class:`TrackingStore` since the last :meth:`~TrackingStore.pop_changes`.

    Attributes
    ----------
    added : list[tuple[float, TrackedObservation]]
        Accepted observations (s since ``reference``, observation), in arrival order.
    marks : dict[str, TrackMarks]
        The current bookkeeping of every object whose bookkeeping changed; observations of
        such an object before ``marks.horizon`` were pruned.
    closed_boundary : int or None
        Fixed mode: the index k of the latest closed boundary, if it changed (else None).

    """

    added: list[tuple[float, TrackedObservation]]
    marks: dict[str, TrackMarks]
    closed_boundary: int | None = None
