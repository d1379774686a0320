"""Observation scenarios: sites, objects, schedule and noise, from YAML or code.

A scenario file (``config/default_scenario.yaml`` documents every key with its unit and
default) has the sections ``sites`` (list), ``objects`` (list), ``schedule``, ``noise``,
``model`` and ``detections`` (objects may list ``maneuvers`` and a ``stationkeeping`` policy:
:mod:`.scenario_sections`); every key is optional and defaults to the values below, which
reproduce the paper's TDRS 8 case observed from AMOS (Maui) for two nights. Unknown keys are
refused, so a typo is an error rather than a silently ignored setting.

Defaults
--------
site     AMOS, Maui: 20.7083 deg N, 156.2567 deg W, 3058 m (WGS84); elevation mask 10 deg;
         dark when the Sun is below -12 deg (nautical twilight); measures azimuth/elevation
         (``measurement: AZEL``; ``RADEC`` = topocentric right ascension/declination in
         ``frame`` GCRF or EME2000), ``reduction`` "" = the type's default (geometric for
         AZEL, or apparent when ``model.aberration``; astrometric for RADEC).
object   TDRS 8, the paper's Table 1: osculating Keplerian elements at 2005-07-02 00:00:00
         UTC, a = 42,163.9203 km, e = 0.00027562, i = 2.6491 deg, RAAN = 263.9230 deg,
         argp = 189.3889 deg, M = 12.5343 deg (GCRF); area 65.65 m^2, mass 1733.4973 kg,
         C_r 1.38251; forces twobody,gravity4x4,sun,moon,srp.
schedule two nights (48 h from the object epoch), an observation every 120 s while every
         constraint holds, whole nights, no gaps (a gap {start, end, site} holds for one site,
         e.g. its weather; without ``site`` for every site), fully sunlit object required.
noise    Gaussian, 2 arcsec 1-sigma on each angle (az/el and RA/Dec alike), no bias, seed 1.
model    light time on, aberration off (as the paper and the estimator).
detections labelled (every observation names its object), no clutter.
maneuvers none; no stationkeeping.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from geosync_propagator.core.constants import ARCSEC
from geosync_propagator.core.forces import DEFAULT_AREA, DEFAULT_CR, DEFAULT_FORCES, DEFAULT_MASS
from geosync_propagator.core.observation import ANGLE_TYPES, FRAMES
from geosync_propagator.core.prediction import DEFAULT_REDUCTIONS
from geosync_propagator.core.reductions import REDUCTIONS
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario_fields import ScenarioError, fields_of, parse_epoch
from geosync_sim_sensor.core.scenario_sections import (
    Burn,
    DetectionsSpec,
    StationkeepingSpec,
    burns_from_yaml,
    detections_from_yaml,
    stationkeeping_from_yaml,
)

__all__ = [
    "Burn",
    "DetectionsSpec",
    "Gap",
    "ModelSpec",
    "NoiseSpec",
    "ObjectSpec",
    "Scenario",
    "ScenarioError",
    "ScheduleSpec",
    "SiteSpec",
    "StationkeepingSpec",
    "default_scenario",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "site_reduction",
]



@dataclass(frozen=True)
class Gap:
    """No observations in [start, end) (UTC ISO 8601) at ``site`` ("" = every site)."""

    start: str
    end: str
    site: str = ""  # site id whose weather or downtime this is; "" = all sites


@dataclass(frozen=True)
class SiteSpec:
    """A ground site and its observing constraints."""

    id: str = "AMOS"
    latitude_deg: float = 20.7083  # deg, geodetic (WGS84), north positive
    longitude_deg: float = -156.2567  # deg, east positive
    height_m: float = 3058.0  # m, above the WGS84 ellipsoid
    elevation_mask_deg: float = 10.0  # deg, observe only above this elevation
    sun_altitude_limit_deg: float = -12.0  # deg, observe only while the Sun is below this
    measurement: str = "AZEL"  # "AZEL" (site ENU az/el) or "RADEC" (topocentric RA/Dec)
    reduction: str = ""  # geometric | astrometric | apparent; "" = the type's default
    frame: str = "GCRF"  # RA/Dec frame, "GCRF" or "EME2000" (RADEC only)


@dataclass(frozen=True)
class ObjectSpec:
    """An observed object: osculating GCRF Keplerian elements at ``epoch`` and SRP data."""

    id: str = "TDRS-8"
    epoch: str = "2005-07-02T00:00:00Z"  # UTC ISO 8601
    a_m: float = 42_163_920.3  # m, semimajor axis
    e: float = 0.00027562  # eccentricity
    i_deg: float = 2.6491  # deg, inclination
    raan_deg: float = 263.9230  # deg, right ascension of the ascending node
    argp_deg: float = 189.3889  # deg, argument of perigee
    mean_anomaly_deg: float = 12.5343  # deg
    area_m2: float = DEFAULT_AREA  # m^2, cross-section for SRP
    mass_kg: float = DEFAULT_MASS  # kg
    cr: float = DEFAULT_CR  # SRP reflectivity coefficient
    forces: str = DEFAULT_FORCES  # ForceModel.from_spec spelling
    maneuvers: tuple[Burn, ...] = ()  # impulsive burns, time order (scenario_sections)
    stationkeeping: StationkeepingSpec | None = None  # None = no stationkeeping burns

    @property
    def keplerian(self) -> tuple[float, ...]:
        """(a, e, i, raan, argp, M) in m and rad (``elements`` convention)."""
        return (self.a_m, self.e, math.radians(self.i_deg), math.radians(self.raan_deg),
                math.radians(self.argp_deg), math.radians(self.mean_anomaly_deg))


@dataclass(frozen=True)
class ScheduleSpec:
    """When observations are taken."""

    start: str | None = None  # UTC ISO 8601; None = the first object's epoch
    nights: int = 2  # scenario length = nights x 24 h from start
    cadence_s: float = 120.0  # s, one observation per site and object every cadence
    night_length_h: float | None = None  # h, observe at most this long after dark; None = all
    track_s: float = 0.0  # s, observe in tracks this long (0 = continuously) ...
    track_gap_s: float = 0.0  # s, ... separated by this
    gaps: tuple[Gap, ...] = ()  # intervals without observations
    min_illumination: float = 1.0  # sunlit fraction (shadow model) required, 1 = fully lit
    truth_step_s: float = 60.0  # s, spacing of the truth.csv states


@dataclass(frozen=True)
class NoiseSpec:
    """Measurement errors added to the modelled angles."""

    enabled: bool = True  # False = perfect observations (sigmas still reported)
    sigma_azimuth_arcsec: float = 2.0  # arcsec, 1-sigma of the azimuth angle
    sigma_elevation_arcsec: float = 2.0  # arcsec, 1-sigma of the elevation
    bias_azimuth_arcsec: float = 0.0  # arcsec, constant added to every azimuth
    bias_elevation_arcsec: float = 0.0  # arcsec, constant added to every elevation
    sigma_right_ascension_arcsec: float = 2.0  # arcsec, 1-sigma of RA (the angle, not RA cos dec)
    sigma_declination_arcsec: float = 2.0  # arcsec, 1-sigma of the declination
    bias_right_ascension_arcsec: float = 0.0  # arcsec, constant added to every RA
    bias_declination_arcsec: float = 0.0  # arcsec, constant added to every declination
    seed: int = 1  # random seed: same seed, same noise

    @property
    def sigma_rad(self) -> tuple[float, float]:
        """1-sigma (azimuth, elevation), rad."""
        return self.sigma_azimuth_arcsec * ARCSEC, self.sigma_elevation_arcsec * ARCSEC

    @property
    def bias_rad(self) -> tuple[float, float]:
        """Biases (azimuth, elevation), rad."""
        return self.bias_azimuth_arcsec * ARCSEC, self.bias_elevation_arcsec * ARCSEC

    @property
    def radec_sigma_rad(self) -> tuple[float, float]:
        """1-sigma (right ascension, declination), rad."""
        return (self.sigma_right_ascension_arcsec * ARCSEC,
                self.sigma_declination_arcsec * ARCSEC)

    @property
    def radec_bias_rad(self) -> tuple[float, float]:
        """Biases (right ascension, declination), rad."""
        return (self.bias_right_ascension_arcsec * ARCSEC,
                self.bias_declination_arcsec * ARCSEC)


@dataclass(frozen=True)
class ModelSpec:
    """Measurement model options (``geosync_propagator.core.observation``)."""

    light_time: bool = True  # correct for the light time (paper Sec. IV.A)
    aberration: bool = False  # apply annual + diurnal aberration (off in the paper)
    eop_policy: str = "raise"  # "raise" outside the IERS table, or "zero"


@dataclass(frozen=True)
class Scenario:
    """Everything ``simulate`` needs."""

    sites: tuple[SiteSpec, ...] = (SiteSpec(),)
    objects: tuple[ObjectSpec, ...] = (ObjectSpec(),)
    schedule: ScheduleSpec = field(default_factory=ScheduleSpec)
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    model: ModelSpec = field(default_factory=ModelSpec)
    detections: DetectionsSpec = field(default_factory=DetectionsSpec)

    @property
    def start(self) -> Epoch:
        """Scenario start epoch (schedule.start, else the first object's epoch)."""
        return Epoch.from_utc_iso(self.schedule.start or self.objects[0].epoch)

    @property
    def span_s(self) -> float:
        """Scenario length, s."""
        return self.schedule.nights * 86_400.0


def default_scenario() -> Scenario:
    """Return the default scenario (module docstring)."""
    return Scenario()


def _gaps(items: Any, key: str) -> tuple[Gap, ...]:
    """Validate a YAML list of ``{start, end}`` gaps (``key`` its dotted path)."""
    if not isinstance(items, list | tuple):
        raise ScenarioError(key, items, "must be a list of {start, end}")
    gaps = []
    for k, gap in enumerate(items):
        gap_key = f"{key}[{k}]"
        if not isinstance(gap, Mapping) or not {"start", "end"} <= set(gap) <= {
                "start", "end", "site"}:
            raise ScenarioError(gap_key, gap, "must be a mapping with start, end [, site]")
        start, end = parse_epoch(f"{gap_key}.start", str(gap["start"])), parse_epoch(
            f"{gap_key}.end", str(gap["end"]))
        if not start < end:
            raise ScenarioError(gap_key, gap, "end must be after start")
        gaps.append(Gap(str(gap["start"]), str(gap["end"]), str(gap.get("site") or "")))
    return tuple(gaps)


def _site(data: Any, key: str) -> SiteSpec:
    site = SiteSpec(**fields_of(SiteSpec, data, key))
    if not site.id:
        raise ScenarioError(f"{key}.id", site.id, "must not be empty")
    if abs(site.latitude_deg) > 90.0:
        raise ScenarioError(f"{key}.latitude_deg", site.latitude_deg, "must be in [-90, 90]")
    if not -180.0 < site.longitude_deg <= 180.0:
        raise ScenarioError(f"{key}.longitude_deg", site.longitude_deg,
                            "must be in (-180, 180]")
    if not -1.0e4 < site.height_m < 1.0e5:
        raise ScenarioError(f"{key}.height_m", site.height_m, "must be in (-10 km, 100 km)")
    if not -90.0 <= site.elevation_mask_deg < 90.0:
        raise ScenarioError(f"{key}.elevation_mask_deg", site.elevation_mask_deg,
                            "must be in [-90, 90)")
    if not -90.0 <= site.sun_altitude_limit_deg <= 90.0:
        raise ScenarioError(f"{key}.sun_altitude_limit_deg", site.sun_altitude_limit_deg,
                            "must be in [-90, 90]")
    if site.measurement not in ANGLE_TYPES:
        raise ScenarioError(f"{key}.measurement", site.measurement,
                            f"must be one of {', '.join(ANGLE_TYPES)}")
    if site.reduction and site.reduction not in REDUCTIONS:
        raise ScenarioError(f"{key}.reduction", site.reduction,
                            f"must be one of {', '.join(REDUCTIONS)} or empty")
    if site.frame not in FRAMES:
        raise ScenarioError(f"{key}.frame", site.frame, f"must be one of {', '.join(FRAMES)}")
    return site


def _object(data: Any, key: str) -> ObjectSpec:
    nested = dict(data) if isinstance(data, Mapping) else data
    burns = nested.pop("maneuvers", None) if isinstance(nested, dict) else None
    control = nested.pop("stationkeeping", None) if isinstance(nested, dict) else None
    obj = ObjectSpec(**fields_of(ObjectSpec, nested, key),
                     maneuvers=burns_from_yaml(burns, f"{key}.maneuvers"),
                     stationkeeping=stationkeeping_from_yaml(control, f"{key}.stationkeeping"))
    if not obj.id:
        raise ScenarioError(f"{key}.id", obj.id, "must not be empty")
    parse_epoch(f"{key}.epoch", obj.epoch)
    if not obj.a_m > 6.5e6:
        raise ScenarioError(f"{key}.a_m", obj.a_m, "must be above the Earth's surface (m)")
    if not 0.0 <= obj.e < 0.9:
        raise ScenarioError(f"{key}.e", obj.e, "must be in [0, 0.9)")
    if not 0.0 <= obj.i_deg < 90.0:
        raise ScenarioError(f"{key}.i_deg", obj.i_deg, "must be in [0, 90) (prograde)")
    for name in ("area_m2", "mass_kg", "cr"):
        if not getattr(obj, name) > 0.0:
            raise ScenarioError(f"{key}.{name}", getattr(obj, name), "must be > 0")
    return obj


def _schedule(data: Any, key: str) -> ScheduleSpec:
    values = fields_of(ScheduleSpec, data, key)
    gaps = _gaps(values.pop("gaps", None) or [], f"{key}.gaps")
    schedule = ScheduleSpec(**values, gaps=gaps)
    if schedule.start is not None:
        parse_epoch(f"{key}.start", schedule.start)
    checks = (
        ("nights", 1 <= schedule.nights <= 366, "must be in [1, 366]"),
        ("cadence_s", schedule.cadence_s >= 1.0, "must be >= 1 s"),
        ("night_length_h", schedule.night_length_h is None or schedule.night_length_h > 0.0,
         "must be > 0 h or null"),
        ("track_s", schedule.track_s >= 0.0, "must be >= 0 s"),
        ("track_gap_s", schedule.track_gap_s >= 0.0, "must be >= 0 s"),
        ("min_illumination", 0.0 <= schedule.min_illumination <= 1.0, "must be in [0, 1]"),
        ("truth_step_s", schedule.truth_step_s >= 1.0, "must be >= 1 s"),
    )
    for name, ok, reason in checks:
        if not ok:
            raise ScenarioError(f"{key}.{name}", getattr(schedule, name), reason)
    if schedule.track_gap_s > 0.0 and schedule.track_s <= 0.0:
        raise ScenarioError(f"{key}.track_s", schedule.track_s,
                            "must be > 0 when track_gap_s is set")
    return schedule


def _noise(data: Any, key: str) -> NoiseSpec:
    noise = NoiseSpec(**fields_of(NoiseSpec, data, key))
    for name in ("sigma_azimuth_arcsec", "sigma_elevation_arcsec",
                 "sigma_right_ascension_arcsec", "sigma_declination_arcsec"):
        if not getattr(noise, name) > 0.0:
            raise ScenarioError(f"{key}.{name}", getattr(noise, name),
                                "must be > 0 (it is the reported sigma too)")
    if noise.seed < 0:
        raise ScenarioError(f"{key}.seed", noise.seed, "must be >= 0")
    return noise


def _model(data: Any, key: str) -> ModelSpec:
    model = ModelSpec(**fields_of(ModelSpec, data, key))
    if model.eop_policy not in ("raise", "zero"):
        raise ScenarioError(f"{key}.eop_policy", model.eop_policy, "must be raise or zero")
    return model


def scenario_from_dict(data: Mapping[str, Any] | None) -> Scenario:
    """Build and validate a scenario from its YAML mapping (missing keys take defaults).

    Raises
    ------
    ScenarioError
        Naming the dotted key of the first bad or unknown entry.

    """
    data = dict(data or {})
    sections = {"sites", "objects", "schedule", "noise", "model", "detections"}
    unknown = sorted(set(data) - sections)
    if unknown:
        raise ScenarioError(unknown[0], data[unknown[0]],
                            f"unknown section (known: {', '.join(sorted(sections))})")
    scenario = Scenario()
    for name, build in (("sites", _site), ("objects", _object)):
        items = data.get(name)
        if items is None:
            continue
        if not isinstance(items, list) or not items:
            raise ScenarioError(name, items, "must be a non-empty list")
        built = tuple(build(item, f"{name}[{k}]") for k, item in enumerate(items))
        ids = [item.id for item in built]
        if len(set(ids)) != len(ids):
            raise ScenarioError(name, ids, "ids must be unique")
        scenario = replace(scenario, **{name: built})
    scenario = replace(scenario, schedule=_schedule(data.get("schedule"), "schedule"),
                       noise=_noise(data.get("noise"), "noise"),
                       model=_model(data.get("model"), "model"),
                       detections=detections_from_yaml(data.get("detections"), "detections"))
    _check_burn_times(scenario)
    site_ids = {site.id for site in scenario.sites}
    for k, gap in enumerate(scenario.schedule.gaps):
        if gap.site and gap.site not in site_ids:
            raise ScenarioError(f"schedule.gaps[{k}].site", gap.site,
                                f"not a site of the scenario ({', '.join(sorted(site_ids))})")
    for k, site in enumerate(scenario.sites):
        if (scenario.model.aberration and site.measurement == "AZEL"
                and site.reduction not in ("", "apparent")):
            raise ScenarioError(f"sites[{k}].reduction", site.reduction, "contradicts "
                                "model.aberration true (the apparent reduction); give one")
    return scenario


def _check_burn_times(scenario: Scenario) -> None:
    """Refuse burns before their object's epoch or outside the scenario span."""
    start = scenario.start
    end = start + scenario.span_s
    for k, obj in enumerate(scenario.objects):
        epoch = Epoch.from_utc_iso(obj.epoch)
        for j, burn in enumerate(obj.maneuvers):
            at = Epoch.from_utc_iso(burn.utc)
            if not (at - epoch > 0.0 and at - start >= 0.0 and end - at > 0.0):
                raise ScenarioError(f"objects[{k}].maneuvers[{j}].utc", burn.utc,
                                    f"must lie after the object's epoch {obj.epoch} and in "
                                    f"the scenario span [{start.utc_iso(0)}, "
                                    f"{end.utc_iso(0)})")


def site_reduction(site: SiteSpec, model: ModelSpec) -> str:
    """Return the reduction ``site`` measures with (its own, else its type's default).

    Defaults: AZEL geometric, or apparent when ``model.aberration``; RADEC astrometric.
    """
    if site.reduction:
        return site.reduction
    if site.measurement == "AZEL" and model.aberration:
        return "apparent"
    return DEFAULT_REDUCTIONS[site.measurement]


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read a scenario YAML file (see ``config/default_scenario.yaml``).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ScenarioError
        If it is not valid YAML or has a bad value (the message names the file and key).

    """
    path = Path(path)
    text = path.read_text("utf-8")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ScenarioError(str(path), "", f"not valid YAML: {error}") from None
    if data is not None and not isinstance(data, Mapping):
        raise ScenarioError(str(path), data, "must be a mapping of sections")
    try:
        return scenario_from_dict(data)
    except ScenarioError as error:
        raise ScenarioError(f"{path}: {error.key}", error.value, error.reason) from None


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """Return the YAML mapping of ``scenario`` (round-trips through ``scenario_from_dict``)."""
    data = asdict(scenario)
    data["sites"] = list(data["sites"])
    data["objects"] = [_object_to_dict(obj) for obj in data["objects"]]
    data["schedule"]["gaps"] = list(data["schedule"]["gaps"])
    return data


def _object_to_dict(obj: dict[str, Any]) -> dict[str, Any]:
    """Return an ``asdict`` object entry as YAML: burns as lists; no burns or policy, no key."""
    obj["maneuvers"] = [{"utc": b["utc"], "dv_ric_mps": list(b["dv_ric_mps"])}
                        for b in obj["maneuvers"]]
    for name in ("maneuvers", "stationkeeping"):
        if not obj[name]:
            del obj[name]
    return obj
