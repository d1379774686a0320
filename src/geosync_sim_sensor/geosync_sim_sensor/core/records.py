"""Plain-Python observation and site records: the sensor core's view of the messages.

The records mirror ``geosync_msgs/msg/AngularObservation`` and ``geosync_msgs/msg/SensorSite``
field for field (see their ``.msg`` comments for units and frames) without importing any
message package, so that the simulator and the bag I/O stay ROS-free. Time is UTC POSIX
seconds + nanoseconds, exactly as in ``header.stamp``. An observation is azimuth/elevation
(``angle_type`` "AZEL", frame ``<site_id>_enu``) or topocentric right ascension/declination
("RADEC", frame ``gcrf`` or ``eme2000``), with its reduction (``""`` = the type's default,
``geosync_propagator.core.prediction.DEFAULT_REDUCTIONS``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND, TWO_PI
from geosync_propagator.core.prediction import DEFAULT_REDUCTIONS, RADEC_FRAME_IDS
from geosync_propagator.core.reductions import REDUCTIONS

__all__ = [
    "ANGLE_TYPE_CODES",
    "InvalidRecordError",
    "ObservationRecord",
    "SiteRecord",
    "TrackletRecord",
    "angle_type_name",
    "observation_problems",
    "site_problems",
]

_INT32_MAX = 2**31 - 1
#: ``AngularObservation.angle_type`` codes (its ``ANGLE_AZEL`` / ``ANGLE_RADEC`` constants).
ANGLE_TYPE_CODES: dict[str, int] = {"AZEL": 0, "RADEC": 1}


def angle_type_name(code: int) -> str:
    """Return the angle type of ``AngularObservation.angle_type`` ``code``.

    An unknown code gives ``"unknown code <code>"``, which :func:`observation_problems`
    refuses (the message is kept readable, not guessed).
    """
    names = {value: name for name, value in ANGLE_TYPE_CODES.items()}
    return names.get(code, f"unknown code {code}")


class InvalidRecordError(ValueError):
    """A record has an out-of-range field; the record is carried as ``record``."""

    def __init__(self, record: object, problems: list[str]) -> None:
        super().__init__(f"invalid {type(record).__name__} ({'; '.join(problems)}): {record!r}")
        self.record = record
        self.problems = problems


@dataclass(frozen=True)
class ObservationRecord:
    """One azimuth/elevation or RA/Dec observation (``AngularObservation``).

    Attributes
    ----------
    stamp_sec, stamp_nanosec : int
        UTC POSIX time the light was received (``header.stamp``); ``0 <= nanosec < 1e9``.
    object_id, site_id : str
        Observed object ("" = unidentified: a survey sensor does not know it; data
        association decides) and observing site (non-empty).
    azimuth : float
        rad, from north toward east, in [0, 2*pi) (AZEL; 0 for RADEC).
    elevation : float
        rad, in [-pi/2, pi/2] (AZEL; 0 for RADEC).
    sigma_azimuth, sigma_elevation : float
        rad, 1-sigma noise of the angles, > 0 (AZEL; 0 for RADEC).
    frame_id : str
        ``header.frame_id``; defaults to ``"<site_id>_enu"`` (AZEL) or ``"gcrf"`` (RADEC).
    angle_type : str
        "AZEL" (default) or "RADEC" (:data:`ANGLE_TYPE_CODES`).
    reduction : str
        "geometric", "astrometric", "apparent", or "" (the type's default).
    right_ascension : float
        rad, in [0, 2*pi), topocentric, in the frame ``frame_id`` (RADEC; 0 for AZEL).
    declination : float
        rad, in [-pi/2, pi/2] (RADEC; 0 for AZEL).
    sigma_right_ascension, sigma_declination : float
        rad, 1-sigma noise of the angles themselves (not RA cos(dec)), > 0 (RADEC).

    """

    stamp_sec: int
    stamp_nanosec: int
    object_id: str
    site_id: str
    azimuth: float
    elevation: float
    sigma_azimuth: float
    sigma_elevation: float
    frame_id: str = field(default="")
    angle_type: str = "AZEL"
    reduction: str = ""
    right_ascension: float = 0.0
    declination: float = 0.0
    sigma_right_ascension: float = 0.0
    sigma_declination: float = 0.0

    def __post_init__(self) -> None:
        if not self.frame_id:
            frame_id = "gcrf" if self.angle_type == "RADEC" else f"{self.site_id}_enu"
            object.__setattr__(self, "frame_id", frame_id)

    @property
    def effective_reduction(self) -> str:
        """The reduction the angles follow: ``reduction``, or the type's default if ""."""
        return self.reduction or DEFAULT_REDUCTIONS.get(self.angle_type, "")

    @property
    def angles(self) -> tuple[float, float, float, float]:
        """``(angle_1, angle_2, sigma_1, sigma_2)`` of the type: az, el or RA, Dec, rad."""
        if self.angle_type == "RADEC":
            return (self.right_ascension, self.declination, self.sigma_right_ascension,
                    self.sigma_declination)  # fmt: skip
        return self.azimuth, self.elevation, self.sigma_azimuth, self.sigma_elevation

    @property
    def frame(self) -> str:
        """The core frame name of the angles: "GCRF"/"EME2000" for RADEC, "GCRF" for AZEL."""
        return RADEC_FRAME_IDS[self.frame_id] if self.angle_type == "RADEC" else "GCRF"

    @property
    def stamp_ns(self) -> int:
        """UTC POSIX time in integer nanoseconds."""
        return self.stamp_sec * NANOSECONDS_PER_SECOND + self.stamp_nanosec


@dataclass(frozen=True)
class TrackletRecord:
    """A tracklet (``geosync_msgs/Tracklet``): one site's consecutive observations of one object.

    ``object_id`` "" = unidentified; every observation has the tracklet's ``object_id`` and
    ``site_id``; ``tracklet_id`` is unique per sensor (non-empty). Observations oldest first.
    """

    tracklet_id: str
    object_id: str
    site_id: str
    observations: tuple[ObservationRecord, ...]

    @property
    def stamp_ns(self) -> int:
        """UTC POSIX ns of the first observation (the message's ``header.stamp``)."""
        return self.observations[0].stamp_ns


@dataclass(frozen=True)
class SiteRecord:
    """A ground site on the WGS84 ellipsoid (``SensorSite``).

    Attributes
    ----------
    site_id : str
        Unique, non-empty identifier.
    latitude : float
        rad, geodetic, in [-pi/2, pi/2].
    longitude : float
        rad, east, in (-pi, pi].
    height : float
        m, above the ellipsoid.
    elevation_mask : float
        rad, lowest observed elevation (informational).
    stamp_sec, stamp_nanosec : int or None
        UTC POSIX issue time of the description. ``None`` lets the bag writer stamp the site
        with the first observation's time.
    frame_id : str
        ``header.frame_id``; ``"earth"`` (ITRF, REP-105).

    """

    site_id: str
    latitude: float
    longitude: float
    height: float
    elevation_mask: float = 0.0
    stamp_sec: int | None = None
    stamp_nanosec: int = 0
    frame_id: str = "earth"

    @property
    def stamp_ns(self) -> int | None:
        """UTC POSIX issue time in integer nanoseconds, or None if unstamped."""
        if self.stamp_sec is None:
            return None
        return self.stamp_sec * NANOSECONDS_PER_SECOND + self.stamp_nanosec


def _stamp_problems(sec: int | None, nanosec: int) -> list[str]:
    if sec is None:
        return []
    problems = []
    if not 0 <= sec <= _INT32_MAX:
        problems.append(f"stamp sec {sec} outside [0, 2^31)")
    if not 0 <= nanosec < NANOSECONDS_PER_SECOND:
        problems.append(f"stamp nanosec {nanosec} outside [0, 1e9)")
    return problems


def observation_problems(obs: ObservationRecord) -> list[str]:
    """Return the reasons ``obs`` is invalid (empty if it is valid)."""
    problems = _stamp_problems(obs.stamp_sec, obs.stamp_nanosec)
    if not obs.site_id:
        problems.append("empty site_id")
    if obs.angle_type not in ANGLE_TYPE_CODES:
        return [*problems, f"angle_type {obs.angle_type!r} is not one of "
                f"{tuple(ANGLE_TYPE_CODES)}"]
    if obs.reduction and obs.reduction not in REDUCTIONS:
        problems.append(f"reduction {obs.reduction!r} is not one of {REDUCTIONS} or ''")
    if obs.angle_type == "RADEC":
        names = ("right_ascension", "declination", "sigma_right_ascension",
                 "sigma_declination")
        if obs.frame_id not in RADEC_FRAME_IDS:
            problems.append(f"frame_id {obs.frame_id!r} of a RADEC observation is not one of "
                            f"{tuple(RADEC_FRAME_IDS)}")
    else:
        names = ("azimuth", "elevation", "sigma_azimuth", "sigma_elevation")
    values = {name: getattr(obs, name) for name in names}
    finite = {name: math.isfinite(value) for name, value in values.items()}
    problems += [f"{name} is not finite ({values[name]})" for name, ok in finite.items()
                 if not ok]
    first, second, *sigmas = names
    if finite[first] and not 0.0 <= values[first] < TWO_PI:
        problems.append(f"{first} {values[first]} rad outside [0, 2 pi)")
    if finite[second] and abs(values[second]) > math.pi / 2.0:
        problems.append(f"{second} {values[second]} rad outside [-pi/2, pi/2]")
    for name in sigmas:
        if finite[name] and values[name] <= 0.0:
            problems.append(f"{name} {values[name]} rad is not > 0")
    return problems


def site_problems(site: SiteRecord) -> list[str]:
    """Return the reasons ``site`` is invalid (empty if it is valid)."""
    problems = _stamp_problems(site.stamp_sec, site.stamp_nanosec)
    if not site.site_id:
        problems.append("empty site_id")
    values = {"latitude": site.latitude, "longitude": site.longitude, "height": site.height,
              "elevation_mask": site.elevation_mask}
    problems += [f"{name} is not finite ({value})" for name, value in values.items()
                 if not math.isfinite(value)]
    if math.isfinite(site.latitude) and abs(site.latitude) > math.pi / 2.0:
        problems.append(f"latitude {site.latitude} rad outside [-pi/2, pi/2]")
    if math.isfinite(site.longitude) and not -math.pi < site.longitude <= math.pi:
        problems.append(f"longitude {site.longitude} rad outside (-pi, pi]")
    return problems
